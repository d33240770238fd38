"""`esb task add` and scenario files: what the supervisor checks in a spec before anything is sent."""

from __future__ import annotations

import json

import pytest

from esb_robots import scenario
from esb_supervisor.cli import main

NOWHERE = "tcp/127.0.0.1:1"  # never reached: the specs are refused before a session is opened


def test_a_deeply_nested_json_is_a_clear_error_not_a_recursion_error(capsys):
    deep = '{"name": "p", "type": "position", "frame": "ee", "target": ' + "[" * 2000 + "]" * 2000 + "}"
    code = main(["task", "add", "--json", deep, "--connect", NOWHERE])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("esb: error: --json is nested 2001 levels deep") and "Traceback" not in err


@pytest.mark.parametrize(
    ("spec", "why"),
    [
        ({"name": "empty", "type": "position", "frame": "ee", "target": [0, 0, 1]}, "'empty' is reserved"),
        ({"name": "p", "type": "position", "frame": "ee", "target": [True, False, True]}, "list of numbers"),
        ({"name": "p", "type": "position", "frame": "ee", "target": [0, 0, 1], "k": 1e300}, "at most 1e+06"),
    ],
)
def test_bad_specs_are_refused_before_they_are_sent(capsys, spec, why):
    assert main(["task", "add", "--json", json.dumps(spec), "--connect", NOWHERE]) == 2
    assert why in capsys.readouterr().err


def test_joint_velocity_limits_are_still_valid_in_a_scenarios_safety_list():
    spec = {"name": "slow", "type": "joint_velocity_limits", "max_deg_s": [90] * 7}
    assert scenario.validate_task_spec(spec, "here") == spec
    with pytest.raises(scenario.ScenarioError, match=r"^here: max \(task 'slow'\): missing; give max or max_deg_s"):
        scenario.validate_task_spec({"name": "slow", "type": "joint_velocity_limits"}, "here")
