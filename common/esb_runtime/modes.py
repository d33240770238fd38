"""The joint interface's two modes, shared by the simulator, the controller and `esb up` (robots[].mode).

* velocity: the controller commands u = qdot and q_d (its integral); the simulator's FRI-like law of eq. 55
  turns them into torques.
* torque: the controller solves Section V's torque QP and commands tau - g(q); the simulator applies it on
  top of its own gravity compensation, as KUKA's FRI torque mode and libfranka do.
"""

from __future__ import annotations

from enum import StrEnum

from esb_runtime.msgs import esb_pb2 as pb


class Mode(StrEnum):
    """A joint interface mode; the value is what robots[].mode and the CLI say, and the name of the JointCommand
    oneof's field that carries a command of this mode."""

    VELOCITY = "velocity"
    TORQUE = "torque"


MODES = tuple(m.value for m in Mode)


def parse_mode(value: str) -> Mode:
    """The Mode named `value` (any case); ValueError naming the known modes otherwise."""
    try:
        return Mode(value.strip().lower())
    except ValueError:
        raise ValueError(f"unknown mode {value!r}: use one of {', '.join(MODES)}") from None


def command_mode(command: pb.JointCommand) -> Mode | None:
    """The mode of the command a JointCommand carries (the field set of its oneof, named as the mode); None when
    it carries none (a hold may)."""
    kind = command.WhichOneof("command")
    return Mode(kind) if kind else None
