"""FRI-like joint torque law of the paper's experiment (eq. 55) plus gravity compensation, and the robot's
own joint guard around it.

    tau = k_u (u - qdot) + k_q (q_d - q) + g(q),  clipped to the joint torque limits

u is the commanded joint velocity (the QP solution) and q_d its integral, both from the controller.
The simulator evaluates it at every physics step (1 ms) with the latest command (held for a 3 ms cycle).

Eq. 55 is a velocity servo: with r = u + (k_q / k_u)(q_d - q) it reads tau = k_u (r - qdot) + g, so r is the
joint velocity the law steers towards. The guard (:class:`JointGuard`, :func:`guarded_fri_torque`) bounds r
per joint, which is how a robot's safety controller keeps its joints inside their position and velocity
limits whatever the client sends (KUKA's Sunrise safety, libfranka's reflexes):

* speed: |r_i| <= speed_fraction * velocity_limits_i (0.9), so |qdot_i| stays below the arm's limit;
* position: towards a limit, r_i <= min(sqrt(2 a d), d / T) with d the distance left to a stop point
  ``stop_margin`` (1 deg) inside the limit: the joint brakes at a deceleration a that its torque affords
  and creeps onto the stop point; beyond it (d < 0) r_i pushes it back.

While any joint's r or qdot is outside its bounds, the whole arm tracks the bounded r by inverse dynamics
(M and the bias forces of the MuJoCo model, torques scaled into their limits) instead of eq. 55 joint by
joint: a heavy joint braking at full torque was otherwise carried past its speed limit by the reaction
torques of the others. The applied torque is always clipped to the arm's torque limits.

Torque mode (:func:`guarded_torque`): the client's torque is applied on top of the robot's own gravity
compensation, tau = tau_c + g(q), as KUKA's FRI torque mode and libfranka do: gravity is the robot's job at its
own rate (every physics step), so a client's model error in g never lets the arm sag, and a zero command holds
it where it is. The guard is the same, with r the velocity the torque is carrying the joints to over the
guard's brake time, r = qdot + brake_time M^-1 (tau - bias): where r or qdot leaves the bounds the arm is
servoed onto them instead, and where they stay inside the applied torque is the client's bit for bit
(M (r - qdot) / brake_time + bias = tau, so the switch is continuous).

Why a torque-side guard rather than MuJoCo's joint limits alone: MuJoCo's limit is a soft constraint that
gives way in proportion to the force against it (joints 2 and 4 driven into their ranges at full torque
reached 121.3 deg against 120 deg), and a stiffer one only shrinks that, while the guard brakes before the
limit as a real robot does. The MJCF's joint ranges stay behind it as the mechanical end stop (with a stiff
``solreflimit``, esb_robots/model/iiwa7.xml). Where every r and qdot is inside its bounds the guard changes
nothing, the torque is eq. 55 bit for bit; the controller's commands (q within its own tighter limits, q_d
within ``max_tracking_error`` of q, small u) stay there.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from esb_robots import iiwa7 as iiwa
from esb_robots.arm import Arm


@dataclass(frozen=True)
class FriGains:
    """Gains of eq. 55: k_u on the velocity error [Nm s/rad], k_q on the position error [Nm/rad]."""

    k_u: float = 100.0  # [Nm s/rad]
    k_q: float = 36.0  # [Nm/rad]


PAPER_GAINS = FriGains()


def fri_torque(
    u: np.ndarray,
    q_d: np.ndarray,
    q: np.ndarray,
    qdot: np.ndarray,
    gravity: np.ndarray,
    torque_limits: np.ndarray,
    gains: FriGains = PAPER_GAINS,
) -> np.ndarray:
    """Eq. 55 plus gravity, unguarded: joint torques [Nm] from u [rad/s], q_d, q [rad], qdot [rad/s] and
    g(q) [Nm], clipped to +-torque_limits [Nm]."""
    tau = gains.k_u * (u - qdot) + gains.k_q * (q_d - q) + gravity
    return np.clip(tau, -torque_limits, torque_limits)


def _vector(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=float).copy()


@dataclass(frozen=True, eq=False)
class JointGuard:
    """The robot's own bounds on the velocity eq. 55 steers towards (see the module docstring).

    lower, upper: joint position limits [rad]; velocity_limits: joint speed limits [rad/s]; stop_margin: how far
    inside a position limit the guard stops a joint [rad]; speed_fraction: the guard's speed bound as a fraction
    of velocity_limits; deceleration: the braking a joint is planned to [rad/s^2]; approach_time: time constant
    of the final creep onto the stop point [s]; brake_time: time constant of the inverse-dynamics servo onto the
    bounds while the guard acts [s] (a few physics steps).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity_limits: np.ndarray
    stop_margin: float = np.deg2rad(1.0)
    speed_fraction: float = 0.9
    deceleration: float = 4.0
    approach_time: float = 0.05
    brake_time: float = 0.005
    # Derived in __post_init__ (not parameters): the stop points [rad], the speed bound [rad/s], the middle of
    # each range [rad] and how far from it [rad] the envelope allows the full speed both ways.
    _low_stop: np.ndarray = field(init=False, repr=False)
    _high_stop: np.ndarray = field(init=False, repr=False)
    _speed: np.ndarray = field(init=False, repr=False)
    _middle: np.ndarray = field(init=False, repr=False)
    _within: np.ndarray = field(init=False, repr=False)  # speed, speed, open half-width: within()'s bounds

    @classmethod
    def for_arm(cls, arm: Arm) -> JointGuard:
        """The guard at an arm's own position and speed limits."""
        return cls(_vector(arm.lower), _vector(arm.upper), _vector(arm.velocity_limits))

    def __post_init__(self) -> None:
        if not (
            0 < self.speed_fraction <= 1
            and self.deceleration > 0
            and self.approach_time > 0
            and self.brake_time > 0
            and 0 <= 2 * self.stop_margin < float(np.min(self.upper - self.lower))
        ):
            raise ValueError(f"unusable joint guard {self}")
        speed = self.speed_fraction * self.velocity_limits
        object.__setattr__(self, "_low_stop", self.lower + self.stop_margin)
        object.__setattr__(self, "_high_stop", self.upper - self.stop_margin)
        object.__setattr__(self, "_speed", speed)
        middle = 0.5 * (self.lower + self.upper)
        object.__setattr__(self, "_middle", middle)
        # within this of the middle the envelope allows the full speed both ways (the common case, checked cheaply)
        room = np.maximum(speed**2 / (2.0 * self.deceleration), speed * self.approach_time)
        open_half = self._high_stop - middle - room
        object.__setattr__(self, "_within", np.concatenate((speed, speed, open_half)))

    def allowed(self, distance: np.ndarray) -> np.ndarray:
        """The largest velocity [rad/s] allowed towards a stop point ``distance`` [rad] ahead (negative:
        beyond it, and the result is negative: back)."""
        braking = np.sqrt(2.0 * self.deceleration * np.maximum(distance, 0.0))
        return np.minimum(np.minimum(self._speed, braking), distance / self.approach_time)

    def within(self, q: np.ndarray, qdot: np.ndarray, r: np.ndarray) -> bool:
        """True when the steered-to velocity r and qdot [rad/s] are within the bounds at q [rad] for sure,
        without evaluating them: every q_i where the envelope is open and |r_i|, |qdot_i| below the speed."""
        return bool((np.abs(np.concatenate((r, qdot, q - self._middle))) <= self._within).all())  # every step

    def bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bound [rad/s] on the steered-to velocity at joint positions q [rad]."""
        return -self.allowed(q - self._low_stop), self.allowed(self._high_stop - q)


IIWA7_GUARD = JointGuard(-iiwa.POSITION_LIMITS, iiwa.POSITION_LIMITS, iiwa.VELOCITY_LIMITS)


def guarded_fri_torque(
    u: np.ndarray,
    q_d: np.ndarray,
    q: np.ndarray,
    qdot: np.ndarray,
    gravity: np.ndarray,
    bias: np.ndarray,
    mul_inertia: Callable[[np.ndarray], np.ndarray],
    torque_limits: np.ndarray,
    guard: JointGuard = IIWA7_GUARD,
    gains: FriGains = PAPER_GAINS,
) -> tuple[np.ndarray, bool]:
    """Eq. 55 plus gravity inside the guard's bounds: joint torques [Nm], clipped to +-torque_limits [Nm], and
    whether the guard acted.

    Units as :func:`fri_torque`; bias is the model's C(q, qdot) qdot + g(q) [Nm] and mul_inertia(a) the
    joint-space inertia times a joint acceleration a [rad/s^2], giving [Nm]. Where the steered-to velocity r
    and the measured qdot of every joint are within the guard's bounds, this is eq. 55 bit for bit.
    Otherwise the whole arm is servoed onto the bounded r by inverse dynamics,
    tau = bias + s M (r_safe - qdot) / brake_time, with the largest s <= 1 that keeps every torque within its
    limit: the joints are decoupled (with eq. 55 per joint, the others' reaction torques carried a braking
    heavy joint past its speed limit) and a joint beyond its bound always decelerates.
    """
    error = q_d - q
    tau = gains.k_u * (u - qdot) + gains.k_q * error + gravity
    r = u + (gains.k_q / gains.k_u) * error
    return _guarded(tau, r, q, qdot, bias, mul_inertia, torque_limits, guard)


def guarded_torque(
    tau_c: np.ndarray,
    q: np.ndarray,
    qdot: np.ndarray,
    gravity: np.ndarray,
    bias: np.ndarray,
    mul_inertia: Callable[[np.ndarray], np.ndarray],
    solve_inertia: Callable[[np.ndarray], np.ndarray],
    torque_limits: np.ndarray,
    guard: JointGuard = IIWA7_GUARD,
) -> tuple[np.ndarray, bool]:
    """Torque mode inside the guard's bounds: the client's torque tau_c [Nm] on top of gravity compensation
    g(q) [Nm], clipped to +-torque_limits [Nm], and whether the guard acted (module docstring).

    bias and mul_inertia as :func:`guarded_fri_torque`; solve_inertia(tau) is M(q)^-1 tau [rad/s^2]."""
    tau = tau_c + gravity
    r = qdot + guard.brake_time * solve_inertia(tau - bias)
    return _guarded(tau, r, q, qdot, bias, mul_inertia, torque_limits, guard)


def _guarded(
    tau: np.ndarray,
    r: np.ndarray,
    q: np.ndarray,
    qdot: np.ndarray,
    bias: np.ndarray,
    mul_inertia: Callable[[np.ndarray], np.ndarray],
    torque_limits: np.ndarray,
    guard: JointGuard,
) -> tuple[np.ndarray, bool]:
    """tau [Nm] where the velocity r it steers to [rad/s] and qdot are within the guard's bounds at q, else the
    inverse-dynamics servo onto the bounded r; clipped to +-torque_limits either way."""
    if guard.within(q, qdot, r):
        return np.minimum(np.maximum(tau, -torque_limits), torque_limits), False
    lower, upper = guard.bounds(q)
    r_safe = np.minimum(np.maximum(r, lower), upper)  # not np.clip: slower dispatch
    if np.array_equal(r_safe, r) and np.all(qdot <= upper) and np.all(qdot >= lower):
        return np.minimum(np.maximum(tau, -torque_limits), torque_limits), False
    inertial = mul_inertia((r_safe - qdot) / guard.brake_time)
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(inertial > 0, torque_limits - bias, -torque_limits - bias) / inertial
    scale = float(np.clip(np.nanmin(np.where(inertial != 0, room, np.inf)), 0.0, 1.0))
    tau = bias + scale * inertial
    return np.minimum(np.maximum(tau, -torque_limits), torque_limits), True
