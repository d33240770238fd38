"""The system file's loader (esb_config.load): typed fields, one line per problem with its path, nothing but
SystemFileError for bad input (property-based, hypothesis), and the resolved default's round trip."""

from __future__ import annotations

import json
import re
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from esb_config.load import SystemFileError, load, override, parse, parse_text, to_json
from esb_config.models import System
from esb_config.resolve import resolve

SECTIONS = set(System.model_fields)
# A problem line: a path (dotted keys, [index]) or "(top)", then ": ".
INDEX = r"\[(\d+|'(?:[^'\\]|\\.)*'|\"(?:[^\"\\]|\\.)*\")\]"
PATH_LINE = re.compile(rf"^(\(top\)|([A-Za-z_]\w*|{INDEX})(\.[A-Za-z_]\w*|{INDEX})*): \S")


def problems(data: Any) -> list[str]:
    with pytest.raises(SystemFileError) as info:
        parse(data)
    return info.value.problems


def test_the_default_system_is_todays_esb_up():
    system = resolve(System())
    (robot,) = system.robots
    assert (robot.name, robot.model, robot.scenario, robot.mode) == ("iiwa", "iiwa7", "paper", "velocity")
    assert robot.controller.weights.kappa == 1e4 and robot.controller.transition_time == 1.5
    assert robot.controller.tag_source == "vision" and robot.simulator.watchdog_cycles == 5
    assert system.network.router == "tcp/127.0.0.1:7447" and system.run.rt_priority == 50
    assert resolve(System.model_validate({"run": {"lockstep": True}})).run.rt_priority == 0


def test_the_paths_example_of_the_issue():
    assert problems({"robots": [{"controller": {"weights": {"kappa": -5}}}]}) == [
        "robots[0].controller.weights.kappa: must be > 1, got -5"
    ]


def test_every_problem_is_reported_on_its_own_line():
    lines = problems(
        {
            "robots": [{"camera": {"width": 5, "bogus": 1}, "controller": {"solver": "gurobi", "max_tasks": "64"}}],
            "run": {"until": -1},
            "extra": {},
        }
    )
    assert sorted(lines) == sorted(
        [
            "robots[0].camera.width: must be >= 16, got 5",
            "robots[0].camera.bogus: unknown key (a typo? `esb config show` lists every key)",
            "robots[0].controller.solver: must be one of 'osqp' or 'daqp', got 'gurobi'",
            "robots[0].controller.max_tasks: must be a valid integer, got '64'",
            "run.until: must be >= 0, got -1",
            "extra: unknown key (a typo? `esb config show` lists every key)",
        ]
    )


def test_references_between_sections_are_checked():
    assert problems({"robots": [{"host": "far"}]}) == [
        "robots[0].host: must be one of hosts[].name ['local'], got 'far'"
    ]
    assert problems({"robots": [{"name": "a"}, {"name": "a"}]}) == [
        "robots[1].name: a second robot of that name, got 'a'"
    ]
    assert problems({"robots": [{"camera": {"enabled": False}, "controller": {"tag_source": "vision"}}]}) == [
        "robots[0].controller.tag_source: 'vision' needs camera.enabled (without a camera: 'simulator', or leave it "
        "out), got 'vision'"
    ]


def test_bad_yaml_and_missing_files_are_one_line(tmp_path):
    with pytest.raises(SystemFileError) as info:
        parse_text("robots: [}")
    assert info.value.problems[0].startswith("not valid YAML at line 1")
    with pytest.raises(SystemFileError) as info:
        load(tmp_path / "none.yaml")
    assert str(info.value) == f"{tmp_path / 'none.yaml'}: no such file"
    assert parse_text("") == System()


def test_the_resolved_default_reads_back_as_itself(tmp_path):
    system = resolve(System())
    path = tmp_path / "system.json"
    path.write_text(to_json(system))
    assert load(path) == system and resolve(load(path)) == system


def test_override_checks_the_new_values_again():
    system = override(System(), {"run.lockstep": True, "robots.0.mode": "torque"})
    assert system.run.lockstep and system.robots[0].mode == "torque"
    with pytest.raises(SystemFileError, match=r"robots\[0\]\.mode: must be one of"):
        override(System(), {"robots.0.mode": "position"})


# Property-based: whatever the input, the loader answers with a System or a SystemFileError whose lines carry paths.

scalars = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
keys = st.sampled_from([*SECTIONS, "robots", "controller", "weights", "kappa", "name", "camera", "x"]) | st.text(
    max_size=6
)
values = st.recursive(
    scalars, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(keys, inner, max_size=4), max_leaves=20
)


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(st.text(max_size=200))
def test_any_text_gives_a_system_or_the_loaders_error(text):
    try:
        parse_text(text)
    except SystemFileError as exc:
        assert exc.problems and all(line and "\n" not in line for line in exc.problems)


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(st.dictionaries(keys, values, max_size=5) | values)
def test_any_mapping_gives_a_system_or_lines_with_paths(data):
    try:
        parse(data)
    except SystemFileError as exc:
        for line in exc.problems:
            assert PATH_LINE.match(line), line
            head = re.split(r"[.\[:]", line, maxsplit=1)[0]
            assert head in ("(top)", "") or head in SECTIONS or head in data, line


def _leaves(node: Any, path: tuple = ()) -> list[tuple]:
    if isinstance(node, dict):
        return [leaf for k, v in node.items() for leaf in _leaves(v, (*path, k))]
    if isinstance(node, list):
        return [leaf for i, v in enumerate(node) for leaf in _leaves(v, (*path, i))]
    return [path]


DEFAULT = json.loads(to_json(resolve(System())))
LEAVES = _leaves(DEFAULT)


def _dotted(path: tuple) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else ("." if i else "") + p for i, p in enumerate(path))


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(LEAVES), scalars | st.lists(scalars, max_size=2))
def test_a_bad_value_is_reported_at_its_own_path(path, value):
    data = json.loads(json.dumps(DEFAULT))
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    try:
        parse(data)
    except SystemFileError as exc:
        # At its own path; or, where the value is fine alone but not with another setting (camera.enabled false
        # beside the resolved tag_source 'vision'), at the other setting's path, naming this one.
        assert any(
            line.startswith(_dotted(path) + ":")
            or line.startswith(_dotted(path) + "[")
            or (len(path) > 1 and f" {_dotted(path[-2:])}" in line)
            for line in exc.problems
        ), exc.problems


def test_a_yaml_file_with_comments_loads(tmp_path):
    path = tmp_path / "system.yaml"
    path.write_text(yaml.safe_dump({"robots": [{"model": "panda", "mode": "torque"}]}) + "# a comment\n")
    (robot,) = resolve(load(path)).robots
    assert (robot.name, robot.scenario, robot.mode) == ("panda", "paper_panda", "torque")
