"""A quiet stop: a normal end of `esb up` prints no ERROR line from Zenoh.

A controller that closed its session with its subscribers still declared went on receiving the simulator's
states for a moment, and Zenoh logged an ERROR ("Received Data for unknown expr_id") for each; in real time
(a state every 3 ms) most stops printed one or more.
"""

from __future__ import annotations

import sys

import pytest
from e2e_system import free_port, play, up_env


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.parametrize("lockstep", [False, True], ids=["realtime", "lockstep"])
def test_a_normal_stop_prints_no_error_line(tmp_path, lockstep):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    flags = ["--lockstep"] if lockstep else []
    command = [sys.executable, "-m", "esb_supervisor", "up", *flags, "--no-camera", "--until", "3", "--no-log"]
    output = tmp_path / "up.txt"
    play([*command, "--connect", endpoint], up_env(), output)
    text = output.read_text()
    assert "stopping" in text  # it ran to its end and stopped as usual
    errors = [line for line in text.splitlines() if "ERROR" in line]
    assert not errors, "\n".join(errors[:5])
