"""Compose lockstep is deterministic: the same lockstep system under `docker compose up`, twice, records
bit-identical joint states, joint commands, controller statuses and tag detections (wall-clock fields cleared),
as `esb up --lockstep` does (tests/test_lockstep_determinism.py).

What makes it so (docker-compose.yml): vision and the controller run in their lockstep modes (the system file's
run.lockstep: the one clock, esb_runtime.clock), and the simulator's first start waits for the supervisor's
scenario player to have installed the tasks and the whole timeline (`esb scenario run --ahead`, its
alive/scenario token), so that the first state meets the scenario in place, with the recorder already recording.
"""

from __future__ import annotations

import pytest
from determinism_support import STATES, TAGS, assert_same_bits, recorded_bits
from docker_support import Stack, build_image

pytestmark = [pytest.mark.docker, pytest.mark.slow, pytest.mark.timeout(1800)]

UNTIL = 4.0  # [s] of simulation time played (run.until) and compared: the empty stack, then p1 < v from 1 s
SYSTEM = {"robots": [{"scenario": "paper_short"}], "run": {"lockstep": True, "rt_priority": 50, "until": UNTIL}}
COMPARED = (*STATES, TAGS[True])


def _record(workdir) -> dict[str, dict[int, bytes]]:
    stack = Stack(workdir, SYSTEM)
    played = ""
    try:
        stack.compose("up", "-d", timeout=300)
        code = stack.wait_exit("supervisor", 300)
        played = stack.compose("logs", "supervisor")
        assert code == 0, played
    finally:
        stack.down()
    assert "stack 'p1 < v': applied" in played, played
    logs = sorted(stack.logs.glob("*.mcap"))
    assert len(logs) == 1, logs
    out, looking = recorded_bits(logs[0], COMPARED, UNTIL)
    assert looking > 0.8 * (UNTIL - 1.1) / 0.003, f"the look-at task steered in only {looking} cycles"
    return out


def test_two_compose_lockstep_runs_record_the_same_bits(tmp_path_factory):
    build_image()
    first = _record(tmp_path_factory.mktemp("first"))
    second = _record(tmp_path_factory.mktemp("second"))
    assert_same_bits(first, second, COMPARED, UNTIL)
