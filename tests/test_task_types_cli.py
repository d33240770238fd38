"""`esb task types [--json]`: every registered task and limit type with its parameters, the types of
$ESB_TASK_MODULES included (this folder's test_task_type_plugin defines `posture`)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def esb_task_types(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, ESB_TASK_MODULES="test_task_type_plugin")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(HERE), env.get("PYTHONPATH", "")]))
    return subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "task", "types", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_json_lists_the_collision_types_their_parameters_and_a_plugins_type():
    out = esb_task_types("--json")
    assert out.returncode == 0, out.stderr
    types = json.loads(out.stdout)
    tasks = {t["type"]: t for t in types["tasks"]}
    assert {"distance", "self_collision", "position", "joint_limits", "posture"} <= set(tasks)
    assert [t["type"] for t in types["limits"]] == ["joint_velocity_limits"]
    distance = {p["name"]: p for p in tasks["distance"]["parameters"]}
    assert distance["obstacle"]["type"] == "string"  # the world's obstacle it names, or one of its own:
    assert distance["shape"]["default"] is None and distance["shape"]["choices"][:2] == ["sphere", "box"]
    assert distance["d_min"]["default"] == 0.02 and distance["position"]["type"] == "trajectory"
    assert tasks["distance"]["what"] == "task (safety by default)"
    assert tasks["posture"]["module"] == "test_task_type_plugin"
    pairs = {p["name"]: p for p in tasks["self_collision"]["parameters"]}["pairs"]
    assert pairs["type"] == "list of names" and pairs["default"] is None


def test_text_names_each_type_and_parameter_on_a_line():
    out = esb_task_types()
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert "distance: task (safety by default), esb_core.tasks.distance" in lines
    assert any(
        line.startswith("  shape (string, one of sphere, box, capsule, cylinder, plane, default null)")
        for line in lines
    )
    assert any(line.startswith("  lower or lower_deg (list of numbers, required)") for line in lines)
