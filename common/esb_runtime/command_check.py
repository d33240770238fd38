"""What the robot accepts as a joint command: the check every esb.JointCommand passes before the watchdog
takes it (esb_runtime.watchdog), independent of the controller.

A command is refused, and never applied, when it
* answers no recent state: ``state_seq`` is 0 (none), newer than the latest published state (e.g. 2^63,
  or a command from an earlier run), older than the command in force, or more than ``max_age`` cycles old;
* (unless it asks to hold) has the wrong number of entries, NaN or inf in u or q_d, a q_d beyond a joint's
  position limit or a u beyond a joint's velocity limit (the arm's: esb_robots.catalog; the iiwa's are the KUKA
  data sheet's);
* in torque mode (unless it asks to hold): a torque of the wrong length, NaN or inf in it, or a torque beyond
  a joint's torque limit (the command is added to gravity compensation; the sum is clipped to the limit too).

A command of the other mode is refused by the watchdog before this check (esb_runtime.watchdog).

A command with ``hold`` set only has to be fresh: it asks for less than any motion command.

The bounds are the robot's, not the controller's: the paper's scenario keeps the iiwa's q within +-165/+-115 deg
(the robot's are +-170/+-120/+-175), q_d within the controller's ``max_tracking_error`` (0.2 rad) of q and u well
below the speed limits, so its commands are never refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from esb_robots import iiwa7 as iiwa
from esb_robots.arm import Arm
from esb_runtime.msgs import esb_pb2 as pb


def _vector(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=float).copy()


@dataclass(frozen=True, eq=False)
class CommandLimits:
    """The robot's bounds on a command: lower_i <= q_d_i <= upper_i [rad] and |u_i| <= velocity_i [rad/s]
    (velocity mode), |tau_i| <= torque_i [Nm] (torque mode)."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray  # [Nm]
    names: tuple[str, ...]
    middle: np.ndarray = field(init=False, repr=False)  # of each position range [rad]
    both: np.ndarray = field(init=False, repr=False)  # half ranges then velocity: one comparison for a command

    @classmethod
    def for_arm(cls, arm: Arm) -> CommandLimits:
        """The arm's own limits."""
        v = _vector
        return cls(v(arm.lower), v(arm.upper), v(arm.velocity_limits), v(arm.torque_limits), arm.joint_names)

    def __post_init__(self) -> None:
        object.__setattr__(self, "middle", 0.5 * (self.lower + self.upper))
        object.__setattr__(self, "both", np.concatenate((0.5 * (self.upper - self.lower), self.velocity)))


IIWA7_LIMITS = CommandLimits(
    -iiwa.POSITION_LIMITS, iiwa.POSITION_LIMITS, iiwa.VELOCITY_LIMITS, iiwa.TORQUE_LIMITS, iiwa.JOINT_NAMES
)


def _beyond(
    what: str, values: np.ndarray, lower: np.ndarray, upper: np.ndarray, unit: str, names: tuple[str, ...]
) -> str | None:
    over = np.flatnonzero((values < lower) | (values > upper))
    if over.size == 0:
        return None

    def limit(i: int) -> str:
        return f"limit ±{upper[i]:.3f}" if lower[i] == -upper[i] else f"limits {lower[i]:.3f} .. {upper[i]:.3f}"

    joints = ", ".join(f"{names[i]} {values[i]:.3f} {unit} ({limit(i)})" for i in over.tolist())
    return f"{what} beyond the robot's limit: {joints}"


def command_problem(
    command: pb.JointCommand,
    latest_seq: int,
    max_age: int,
    in_force_seq: int = 0,
    limits: CommandLimits = IIWA7_LIMITS,
    torque: bool = False,
) -> str | None:
    """Why the robot refuses ``command``, or None when it takes it.

    latest_seq: header.seq of the latest published JointState; max_age: how many cycles old the state it
    answers may be; in_force_seq: the state_seq of the command in force (0: none); torque: the robot runs in
    torque mode (the command's torque is checked, not its u and q_d).
    """
    answered = command.state_seq
    if answered == 0:
        return "command answers no state (state_seq 0)"
    if answered > latest_seq:
        return f"command answers state {answered}, newer than the latest state {latest_seq}"
    if latest_seq - answered > max_age:
        return f"stale command: answers state {answered}, {latest_seq - answered} cycles old"
    if answered < in_force_seq:
        return f"out-of-order command: answers state {answered}, older than the command in force ({in_force_seq})"
    if command.hold:
        return None
    n = len(limits.names)
    if torque:
        return _torque_problem(command, limits)
    u, q_d = command.velocity.u, command.velocity.q_d
    if len(u) != n or len(q_d) != n:
        return f"invalid command: {len(u)} velocities and {len(q_d)} positions, expected {n} each"
    values = np.array([*q_d, *u], dtype=float)
    values[:n] -= limits.middle
    if (np.abs(values) <= limits.both).all():  # the common case, in four calls: NaN compares False, so it fails
        return None
    if not np.isfinite(values).all():
        return "invalid command: NaN or inf in velocity or position"
    q_d = values[:n] + limits.middle
    return _beyond("q_d", q_d, limits.lower, limits.upper, "rad", limits.names) or _beyond(
        "u", values[n:], -limits.velocity, limits.velocity, "rad/s", limits.names
    )


def _torque_problem(command: pb.JointCommand, limits: CommandLimits) -> str | None:
    tau = np.array([*command.torque.tau], dtype=float)
    n = len(limits.torque)
    if tau.size != n:
        return f"invalid torque command: {tau.size} torques, expected {n}"
    if (np.abs(tau) <= limits.torque).all():
        return None
    if not np.isfinite(tau).all():
        return "invalid torque command: NaN or inf in the torque"
    return _beyond("torque", tau, -limits.torque, limits.torque, "Nm", limits.names)
