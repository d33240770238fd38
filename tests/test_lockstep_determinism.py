"""Lockstep is deterministic: the same scenario, played twice by `esb up --lockstep`, records bit-identical
joint states, joint commands, controller statuses and tag detections once the wall-clock fields are cleared.

The scenario is paper_short's with its timeline compressed to 5 s, the look-at task included: with the camera
and vision (each frame's detection applied 10 cycles after the frame, esb_controller.lockstep_tags), and with
--no-camera (the simulator's true tag pose, the same way).

Messages are matched by header.seq. In lockstep no topic drops on congestion (esb_runtime.session.declare_publisher's
`lossless`), so each run's recording holds every message: none may be missing, even on a loaded machine (where
the recorder, dropped to, once kept 283 of 2,773 states).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from determinism_support import STATES, TAGS, assert_same_bits, recorded_bits
from e2e_system import compressed_paper_short, free_port, lockstep_up

UNTIL = 5.0  # [s] simulation time compared (about 1,700 cycles)


def _run(scenario: Path, log: Path, camera: bool) -> dict[str, dict[int, bytes]]:
    result = subprocess.run(
        lockstep_up(scenario, UNTIL, log, f"tcp/127.0.0.1:{free_port()}", *([] if camera else ["--no-camera"])),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    out, looking = recorded_bits(log, (*STATES, TAGS[camera]), UNTIL)
    # From 1 s on v is in every stack, and it is only suspended without a recent detection.
    assert looking > 0.9 * (UNTIL - 1.1) / 0.003, f"the look-at task steered in only {looking} cycles"
    return out


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.parametrize("camera", [True, False], ids=["camera_and_vision", "no_camera"])
def test_two_lockstep_runs_record_the_same_bits(tmp_path, camera):
    scenario = compressed_paper_short(tmp_path, UNTIL)
    first = _run(scenario, tmp_path / "first.mcap", camera)
    second = _run(scenario, tmp_path / "second.mcap", camera)
    assert_same_bits(first, second, (*STATES, TAGS[camera]), UNTIL)
