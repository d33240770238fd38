"""`esb up --in-process` is the lockstep system: the same scenario played by `esb up --lockstep` (every service a
process, over Zenoh) and by `esb up --in-process` records the same joint states, joint commands, controller
statuses, tag detections and controller events, field by field, once the wall-clock fields are cleared
(esb_inprocess.compare.WALL_FIELDS: JointState.command_latency_us; ControllerStatus solve_us, receive_us, cycle_us,
qp_solve_us; TagDetection.latency_ms; every header.wall_ns), and the same topics with the same schemas.

With the camera and vision (each frame rendered, detected and applied 10 cycles after it), without the camera (the
simulator's true tag pose), and in torque mode. The scenario is paper_short's tasks with its timeline compressed to
5 s (four stack changes, as in test_lockstep_determinism).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from e2e_system import compressed_paper_short, free_port, in_process_up, lockstep_up

from esb_inprocess.compare import CYCLE_TOPICS, compare
from esb_runtime import topics
from esb_tools.logs.read import LogFile

pytestmark = [pytest.mark.integration, pytest.mark.slow]

UNTIL = 5.0  # [s] of simulation time played
COMPARED_UNTIL = UNTIL - 0.1  # [s] the lockstep run's last cycles race its stop: compared before
CASES = {
    "camera_and_vision": (),
    "no_camera": ("--no-camera",),
    "torque_no_camera": ("--no-camera", "--mode", "torque"),
}


def _run(command: list[str]) -> None:
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]


def _channels(log: Path) -> dict[str, str]:
    """topic -> schema name, without the service statuses (the in-process system writes each block's once, at the
    end; the processes twice a second, and the router's too)."""
    with LogFile(log) as mcap:
        return {c.topic: mcap.schema_name(c) for c in mcap.channels if "/status/" not in c.topic}


@pytest.mark.parametrize("case", list(CASES))
def test_in_process_records_what_the_lockstep_processes_record(tmp_path, case):
    flags = CASES[case]
    scenario = compressed_paper_short(tmp_path, UNTIL)
    distributed, in_process = tmp_path / "lockstep.mcap", tmp_path / "in_process.mcap"
    _run(lockstep_up(scenario, UNTIL, distributed, f"tcp/127.0.0.1:{free_port()}", *flags))
    _run(in_process_up(scenario, UNTIL, in_process, *flags))
    assert _channels(in_process) == _channels(distributed)
    tag = topics.TRUE_TAG if "--no-camera" in flags else topics.TAG_DETECTION
    wanted = (*CYCLE_TOPICS, tag, topics.CONTROLLER_EVENT)
    result = compare(distributed, in_process, topics.DEFAULT_ROBOT, wanted, COMPARED_UNTIL)
    cycles = int(COMPARED_UNTIL / 0.003)
    for topic in wanted:
        r = result[topic.name]
        print(f"{topic.name}: {r.compared} messages compared")
        assert r.identical, (topic.name, r)
        # every cycle's, every frame's (30 Hz: one in 11 cycles), and the 4 tasks added, 4 stacks and the start-up
        expected = cycles if topic in CYCLE_TOPICS else cycles // 11 if topic is tag else 9
        assert r.compared >= expected, (topic.name, r.compared, expected)
