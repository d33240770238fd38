"""Another arm under `docker compose`: a system file whose robot is the UR5 (ESB_SYSTEM) runs it with its own
default scenario (paper_ur5), under its own key namespace (esb/ur5/...), and the recording names the model."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from docker_support import Stack, build_image

from esb_robots.catalog import load_arm
from esb_runtime import topics
from esb_tools.logs.read import LogFile

pytestmark = [pytest.mark.docker, pytest.mark.slow, pytest.mark.timeout(1200)]

UNTIL = 10.0  # [s] of paper_ur5's 33 played (run.until): its first two stacks (tests/test_e2e_arms.py plays it all)
SCENARIO_TIMEOUT_S = 240


def test_esb_model_runs_the_ur5_with_its_own_scenario_keys_and_log(tmp_path):
    build_image()
    arm = load_arm("ur5")
    stack = Stack(
        tmp_path, {"robots": [{"model": "ur5"}], "run": {"lockstep": True, "rt_priority": 50, "until": UNTIL}}
    )
    recorder = ""  # its output, for a second log file's reason (CI 2026-12-22: a recorder restarted after 16 s)
    try:
        stack.compose("up", "-d", timeout=300)
        stack.wait_healthy()
        assert stack.wait_exit("supervisor", SCENARIO_TIMEOUT_S) == 0, stack.compose("logs", "supervisor")
        played = stack.compose("logs", "supervisor")
        assert "stack 'p1 < z3 < v': applied" in played, played
        assert "robot ur5, model ur5 (6 joints)" in stack.compose("logs", "controller")
        assert "robot ur5, model ur5 (6 joints" in stack.compose("logs", "simulator")
    finally:
        recorder = stack.compose("logs", "recorder", check=False)
        stack.down()
    logs = sorted(stack.logs.glob("*.mcap"))
    assert len(logs) == 1, (logs, recorder[-4000:])
    with LogFile(logs[0]) as log:  # raises unless the MCAP file is complete
        recorded = {c.topic for c in log.channels}
    info = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "log", "info", str(logs[0]), "--json"], capture_output=True, text=True
    )
    assert json.loads(info.stdout)["model"] == "ur5", info.stdout + info.stderr
    assert topics.JOINT_STATE.key(arm.robot_key) in recorded and topics.JOINT_STATE.key() not in recorded
