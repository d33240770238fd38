"""Which states a camera frame is taken of: a schedule both sides derive from the system file.

The simulator takes a frame of every state whose seq is a multiple of ``camera_every`` (robots[].camera.rate_hz
turned into cycles of topics.CYCLE_S); in lockstep the controller applies that frame's detection a fixed number
of cycles later (esb_controller.lockstep_tags). Both read the same setting, so no per-message flag is needed.
"""

from __future__ import annotations

from esb_runtime.topics import CYCLE_S


def camera_every(rate_hz: float) -> int:
    """Cycles between camera frames for a camera at `rate_hz` [Hz of simulation time] (30 Hz -> every 11 cycles,
    30.3 Hz); 0 for no camera (rate_hz <= 0)."""
    return max(1, round(1.0 / (rate_hz * CYCLE_S))) if rate_hz > 0 else 0


def is_frame(seq: int, every: int) -> bool:
    """Whether a frame is taken of the state numbered `seq` (every: camera_every(), 0 for none)."""
    return every > 0 and seq % every == 0
