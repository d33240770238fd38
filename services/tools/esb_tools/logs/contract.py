"""Reading logs of either wire contract: the narrow one (esb.RobotStatus beside a lean esb.JointState; a
JointCommand's command a oneof of velocity or torque) and the one before it (hold_reason, lockstep, mode and
wrong_mode_commands on every JointState; a JointCommand's repeated velocity, position and torque keyed by a string
mode).

The `esb log` commands decode each message with the schema stored in its file (esb_tools.logs.read), so a
log of the earlier contract gives messages that still have those fields; these helpers read a field where the
message has it, and the hold reasons from wherever the log keeps them.
"""

from __future__ import annotations

import bisect
from typing import Any

from esb_runtime import kinds

ROBOT_STATUS = "esb.RobotStatus"


def has_field(msg: Any, name: str) -> bool:
    """Whether the message's schema (the one its log was written with) has the field `name`."""
    return name in msg.DESCRIPTOR.fields_by_name


def field(msg: Any, name: str, default: Any) -> Any:
    """The field `name` of msg, or `default` where its schema has no such field (another contract's log)."""
    return getattr(msg, name) if has_field(msg, name) else default


class HoldReasons:
    """The robot's hold reasons by state seq: from its RobotStatus messages, published at the state they are
    about (and after it), or, in a log of the earlier contract, from each JointState's own hold_reason."""

    def __init__(self) -> None:
        self._seqs: list[int] = []
        self._reasons: list[str] = []

    def add(self, msg: Any) -> None:
        """Note a RobotStatus (or an earlier contract's JointState) of the log."""
        seq = msg.header.seq
        i = bisect.bisect_right(self._seqs, seq)
        self._seqs.insert(i, seq)
        self._reasons.insert(i, msg.hold_reason)

    def at(self, seq: int) -> str:
        """The hold reason in force at the state `seq` ("" when none is known)."""
        i = bisect.bisect_right(self._seqs, seq)
        return self._reasons[i - 1] if i else ""


def state_hold_reason(msg: Any, reasons: HoldReasons) -> str:
    """Why the robot held at the JointState msg ("" when it did not, or no reason is known)."""
    if not msg.holding:
        return ""
    return field(msg, "hold_reason", "") or reasons.at(msg.header.seq)


def command_values(msg: Any) -> tuple[str, tuple[float, ...]]:
    """(mode, values) of a JointCommand of either contract: u [rad/s] in velocity mode, tau - g(q) [Nm] in torque
    mode; ("", ()) for a command that carries none (a hold may)."""
    if has_field(msg, "mode"):  # the earlier contract: "" was velocity (before torque mode)
        mode = msg.mode or "velocity"
        return mode, tuple(msg.torque if mode == "torque" else msg.velocity)
    kind = msg.WhichOneof("command")
    if kind == "torque":
        return kind, tuple(msg.torque.tau)
    if kind == "velocity":
        return kind, tuple(msg.velocity.u)
    return "", ()


def word(msg: Any, name: str) -> str:
    """A kind's word ("task_added", "dependent", "torque") of either contract: the enum's word in a narrow log, the
    string itself in an earlier one."""
    field = msg.DESCRIPTOR.fields_by_name.get(name)
    if field is None:
        return ""
    if field.enum_type is not None:
        return kinds.word(field.enum_type, getattr(msg, name))
    return str(getattr(msg, name))
