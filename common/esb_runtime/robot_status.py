"""The robot's status at a low rate (esb.RobotStatus): what the cycle-rate JointState no longer carries.

A robot (the simulator, a driver) keeps one RobotStatusPublisher and offers it its status after each JointState:
it is published when a field other than the header changed (a hold, its reason, a refused command) and
otherwise every ``period_s`` of the robot's own clock (the state's stamp), so that a lockstep run publishes the
same statuses at the same cycles whatever the wall clock.
"""

from __future__ import annotations

from collections.abc import Callable

from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb

PERIOD_S = 0.5  # [s of the robot's clock] between two statuses without a change (about 2 Hz)

JOINT_MODES = {Mode.VELOCITY: pb.JOINT_MODE_VELOCITY, Mode.TORQUE: pb.JOINT_MODE_TORQUE}


def joint_mode(mode: Mode) -> pb.JointMode:
    """The wire enum of a mode."""
    return JOINT_MODES[mode]


def mode_of(value: pb.JointMode) -> Mode | None:
    """The mode of a wire enum value; None for unspecified or unknown."""
    return next((m for m, v in JOINT_MODES.items() if v == value), None)


class RobotStatusPublisher:
    """Publishes `msg` through `put` when its content changed or period_s of robot time passed."""

    def __init__(self, put: Callable[[pb.RobotStatus], None], period_s: float = PERIOD_S) -> None:
        self._put = put
        self.period_s = period_s
        self._last: pb.RobotStatus | None = None
        self._last_stamp = 0.0
        self.published = 0

    def offer(self, msg: pb.RobotStatus) -> bool:
        """Publish `msg` (its header that of the latest JointState) if due; whether it was."""
        body = pb.RobotStatus()
        body.CopyFrom(msg)
        body.ClearField("header")
        changed = self._last is None or body != self._last
        if not changed and msg.header.stamp - self._last_stamp < self.period_s - 1e-9:
            return False
        self._last, self._last_stamp = body, msg.header.stamp
        self._put(msg)
        self.published += 1
        return True
