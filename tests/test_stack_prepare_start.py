"""A clean start: the controller answers the simulator's very first state, and nothing holds the robot before the
scenario's first stack (a short real-time `esb up`, read back from its recording)."""

from __future__ import annotations

import sys

import pytest
from e2e_system import free_port, log_info_json, play, recorded, service_env

from esb_runtime import topics


@pytest.mark.integration
@pytest.mark.slow
def test_the_first_state_is_answered_and_nothing_holds_before_the_first_stack(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log = tmp_path / "run.mcap"
    up = [sys.executable, "-m", "esb_supervisor", "up", "--no-camera", "--scenario", "paper_short", "--until", "2"]
    play([*up, "--log", str(log), "--on-failure", "stop", "--connect", endpoint], service_env(endpoint), tmp_path / "o")
    messages = recorded(log, "iiwa", topics.JOINT_STATE, topics.JOINT_COMMAND)
    first = min(s.header.seq for s in messages[topics.JOINT_STATE.name])
    assert first == 1  # the recording has the simulator's first state...
    assert 1 in {c.state_seq for c in messages[topics.JOINT_COMMAND.name]}  # ...and the controller answered it
    info = log_info_json(log)
    first_stack = next(s["start_s"] for s in info["timeline"]["segments"] if s["stack"] != "empty")
    early = [h for h in info["cycles"]["holds"] if h["t"] < first_stack]
    assert not early, early
