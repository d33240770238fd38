"""The joint interface's two modes, shared by the simulator, the controller and `esb up` (robots[].mode).

* velocity: the controller commands u = qdot and q_d (its integral); the simulator's FRI-like law of eq. 55
  turns them into torques.
* torque: the controller solves Section V's torque QP and commands tau - g(q); the simulator applies it on
  top of its own gravity compensation, as KUKA's FRI torque mode and libfranka do.
"""

from __future__ import annotations

from enum import StrEnum


class Mode(StrEnum):
    """A joint interface mode; the value is what JointState.mode, JointCommand.mode and the CLI carry."""

    VELOCITY = "velocity"
    TORQUE = "torque"


MODES = tuple(m.value for m in Mode)


def parse_mode(value: str) -> Mode:
    """The Mode named `value` (any case); ValueError naming the known modes otherwise."""
    try:
        return Mode(value.strip().lower())
    except ValueError:
        raise ValueError(f"unknown mode {value!r}: use one of {', '.join(MODES)}") from None


def command_mode(value: str) -> Mode | None:
    """The mode a JointCommand carries: "" is velocity (commands from before torque mode), None if unknown."""
    if not value:
        return Mode.VELOCITY
    try:
        return Mode(value)
    except ValueError:
        return None
