"""What the driver sends libfranka every millisecond, from the setpoint the watchdog holds for a 3 ms cycle.

No robot and no clock here: each call is one 1 ms step, given the measured state; the driver's loop
(esb_franka.service) calls it between libfranka's readOnce and writeOnce.

Velocity mode (:class:`VelocityShaper`): eq. 55 is a velocity servo, tau = k_u (r - qdot) + g with
r = u + (k_q / k_u)(q_d - q) the joint velocity it steers to (esb_runtime.fri). The driver commands that r to
libfranka's joint-velocity interface (whose own joint impedance tracks it), with q_d carried forward by u between
two 3 ms commands (q_d + u t, t the time since the command took effect, up to a cycle), after bounding it

* by the simulator's joint guard (esb_runtime.fri.JointGuard at the FR3's own limits): 0.9 of the speed limit,
  braking before each end of range;
* by the FCI's position-based speed envelope (esb_robots.fr3.velocity_envelope);

both taken where the joints will be 2 tau_v ahead at the commanded velocity (the shaping lags by about tau_v);

and then shaping it so that the acceleration and the jerk stay within ``fraction`` (0.5) of the FR3's limits
(10 rad/s^2, 5000 rad/s^3): the acceleration towards the bounded r is (r - v) / tau_v, clipped to the
acceleration bound, and reached at the jerk bound. A hold (u = 0, q_d = q_held) is the same law: the arm
brakes within those limits and servos onto the held position.

Torque mode (:class:`TorqueShaper`): libfranka compensates gravity itself, so the client's torque goes through
as it is, inside the simulator's torque-mode guard (esb_runtime.fri.guarded_torque, with libfranka's mass
matrix and Coriolis torques) and the FR3's torque-rate limit (``fraction`` of 1000 Nm/s). A hold in torque mode
is a joint impedance onto the held position with the gains of libfranka's joint-impedance example
(:data:`HOLD_STIFFNESS`, :data:`HOLD_DAMPING`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from esb_robots import fr3
from esb_runtime.fri import PAPER_GAINS, FriGains, JointGuard, guarded_torque
from esb_runtime.watchdog import Setpoint

STEP_S = 0.001  # [s] libfranka's control period
LIMIT_FRACTION = 0.5  # of the FR3's acceleration, jerk and torque-rate limits
VELOCITY_TIME_CONSTANT_S = 0.02  # [s] tau_v: how fast the commanded velocity closes on its target
LOOKAHEAD_TIME_CONSTANTS = 2.0  # the bounds are taken where the joints will be this many tau_v ahead
HOLD_STIFFNESS = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])  # [Nm/rad], libfranka's example
HOLD_DAMPING = np.array([50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0])  # [Nm s/rad]


def fr3_guard(speed_fraction: float = 0.9) -> JointGuard:
    """The simulator's joint guard at the FR3's data-sheet ranges and speed limits, its speed bound
    `speed_fraction` of them (0.9, the simulator's)."""
    limits = (fr3.POSITION_LOWER.copy(), fr3.POSITION_UPPER.copy(), fr3.VELOCITY_LIMITS.copy())
    return JointGuard(*limits, speed_fraction=speed_fraction)


@dataclass
class VelocityShaper:
    """Velocity mode, one 1 ms step at a time (module docstring). ``v`` and ``a`` are the last commanded joint
    velocity [rad/s] and its rate [rad/s^2]; start from the robot at rest."""

    guard: JointGuard = field(default_factory=fr3_guard)
    gains: FriGains = PAPER_GAINS
    fraction: float = LIMIT_FRACTION
    time_constant_s: float = VELOCITY_TIME_CONSTANT_S
    v: np.ndarray = field(default_factory=lambda: np.zeros(7))
    a: np.ndarray = field(default_factory=lambda: np.zeros(7))
    bounded: int = 0  # steps in which the guard or the envelope cut the target

    def __post_init__(self) -> None:
        self._accel = self.fraction * fr3.ACCELERATION_LIMITS
        self._jerk_step = self.fraction * fr3.JERK_LIMITS * STEP_S

    def reset(self, dq: np.ndarray) -> None:
        """Start a new motion from the measured joint velocity dq [rad/s] (libfranka starts from rest)."""
        self.v = np.array(dq, float)
        self.a = np.zeros_like(self.v)

    def target(self, setpoint: Setpoint, q: np.ndarray, since_s: float) -> np.ndarray:
        """Eq. 55's steered-to velocity r [rad/s] at q [rad], q_d carried forward by u for since_s [s]."""
        q_d = setpoint.q_d + setpoint.u * min(since_s, 0.003)
        return setpoint.u + (self.gains.k_q / self.gains.k_u) * (q_d - q)

    def step(self, setpoint: Setpoint, q: np.ndarray, since_s: float) -> np.ndarray:
        """The joint velocity [rad/s] to command this millisecond."""
        r = self.target(setpoint, q, since_s)
        # The bounds where the joints will be once the shaped velocity has caught up with them: it lags its
        # target by about tau_v, so bounds at q alone were overrun while braking towards a range's end.
        ahead = q + self.v * (LOOKAHEAD_TIME_CONSTANTS * self.time_constant_s)
        low, high = self.guard.bounds(ahead)
        env_low, env_high = fr3.velocity_envelope(ahead)
        low, high = np.maximum(low, env_low), np.minimum(high, env_high)
        r_safe = np.minimum(np.maximum(r, low), high)
        self.bounded += int(not np.array_equal(r_safe, r))
        wanted = np.clip((r_safe - self.v) / self.time_constant_s, -self._accel, self._accel)
        self.a = self.a + np.clip(wanted - self.a, -self._jerk_step, self._jerk_step)
        self.v = self.v + self.a * STEP_S
        return self.v.copy()


@dataclass
class TorqueShaper:
    """Torque mode, one 1 ms step at a time (module docstring). ``tau`` is the last commanded torque [Nm]
    (without gravity: libfranka adds it)."""

    guard: JointGuard = field(default_factory=fr3_guard)
    fraction: float = LIMIT_FRACTION
    tau: np.ndarray = field(default_factory=lambda: np.zeros(7))
    guarded: int = 0  # steps in which the guard replaced the client's torque

    def __post_init__(self) -> None:
        self._rate_step = self.fraction * fr3.TORQUE_RATE_LIMITS * STEP_S

    def reset(self) -> None:
        """Start a new motion from zero torque (libfranka's torque command excludes gravity)."""
        self.tau = np.zeros(7)

    def step(
        self, setpoint: Setpoint, q: np.ndarray, dq: np.ndarray, mass: np.ndarray, coriolis: np.ndarray
    ) -> np.ndarray:
        """The joint torque [Nm] to command this millisecond; mass is M(q) [kg m^2], coriolis C(q, dq) dq [Nm]
        (libfranka's model)."""
        if setpoint.torque is None:  # a hold: joint impedance onto the held position
            wanted = HOLD_STIFFNESS * (setpoint.q_d - q) - HOLD_DAMPING * dq
            wanted = np.clip(wanted, -fr3.TORQUE_LIMITS, fr3.TORQUE_LIMITS)
        else:
            wanted, guarded = guarded_torque(
                setpoint.torque,
                q,
                dq,
                np.zeros(7),  # gravity: libfranka's
                coriolis,
                lambda accel: mass @ accel,
                lambda torque: np.linalg.solve(mass, torque),
                fr3.TORQUE_LIMITS,
                self.guard,
            )
            self.guarded += int(guarded)
        self.tau = self.tau + np.clip(wanted - self.tau, -self._rate_step, self._rate_step)
        return self.tau.copy()
