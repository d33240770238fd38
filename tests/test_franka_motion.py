"""The driver's 1 ms shaping (esb_franka.motion), without a robot: an ideal joint-velocity robot integrates the
command, and every command stays inside the FR3's limits: speed (the guard and the FCI's position-based envelope),
acceleration and jerk; a hold brakes to rest and stays put; torque mode keeps the torque rate and clears the
client's torque where it would drive a joint past its range."""

from __future__ import annotations

import numpy as np
import pytest

from esb_franka.motion import LIMIT_FRACTION, STEP_S, TorqueShaper, VelocityShaper
from esb_robots import fr3
from esb_runtime.watchdog import Setpoint

Q0 = fr3.DEFAULT_Q0.copy()


def run(shaper: VelocityShaper, setpoint_at, q0: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """q and the commanded velocity of an ideal robot (q += v dt) over `steps` ms; setpoint_at(k, q) gives the
    setpoint in force at step k (a new one every 3 steps, as the watchdog's)."""
    q, qs, vs = q0.copy(), [], []
    setpoint = setpoint_at(0, q)
    for k in range(steps):
        if k % 3 == 0:
            setpoint = setpoint_at(k, q)
        v = shaper.step(setpoint, q, (k % 3) * STEP_S)
        q = q + v * STEP_S
        qs.append(q.copy())
        vs.append(v)
    return np.array(qs), np.array(vs)


def check_limits(v: np.ndarray, q: np.ndarray) -> None:
    a = np.diff(v, axis=0) / STEP_S
    jerk = np.diff(a, axis=0) / STEP_S
    assert (np.abs(a) <= LIMIT_FRACTION * fr3.ACCELERATION_LIMITS + 1e-9).all()
    assert (np.abs(jerk) <= LIMIT_FRACTION * fr3.JERK_LIMITS + 1e-6).all()
    low, high = zip(*(fr3.velocity_envelope(qk) for qk in q), strict=True)
    assert (v[1:] >= np.array(low)[:-1] - 1e-9).all() and (v[1:] <= np.array(high)[:-1] + 1e-9).all()
    assert (q > fr3.POSITION_LOWER).all() and (q < fr3.POSITION_UPPER).all()


def test_a_steady_command_is_tracked_within_the_limits():
    u = np.array([0.2, -0.1, 0.15, 0.1, -0.3, 0.2, 0.5])
    q, v = run(VelocityShaper(), lambda k, q: Setpoint(u, Q0 + u * k * STEP_S), Q0, 1500)
    check_limits(v, q)
    # tracked once the ramp is over, up to eq. 55's pull (k_q / k_u)(q_d - q) onto the ramp's lag
    np.testing.assert_allclose(v[-1], u, atol=1e-2)
    assert np.abs(v[1] - v[0]).max() < 0.01  # no step at the start


def test_a_command_beyond_a_joint_s_range_stops_short_of_it():
    """u drives joint 4 up into its upper end (-0.15 rad) at 1 rad/s: the guard and the envelope brake it."""
    u = np.zeros(7)
    u[3] = 1.0
    q, v = run(VelocityShaper(), lambda k, q: Setpoint(u, q), Q0, 4000)
    check_limits(v, q)
    assert q[-1, 3] < fr3.POSITION_UPPER[3] and abs(v[-1, 3]) < 1e-3


def test_a_hold_brakes_within_the_limits_and_stays_put():
    shaper = VelocityShaper()
    u = np.full(7, 0.4)
    q, v = run(shaper, lambda k, q: Setpoint(u, Q0 + u * k * STEP_S), Q0, 600)  # moving at 0.4 rad/s
    held = q[-1].copy()
    q2, v2 = run(shaper, lambda k, q: Setpoint.hold(held), held, 1500)
    check_limits(np.vstack((v, v2)), np.vstack((q, q2)))
    assert np.abs(v2[-1]).max() < 5e-3  # creeping back onto the held position at (k_q / k_u) 0.36 /s
    assert np.abs(q2[-1] - held).max() < 0.05  # braked from 0.4 rad/s at 5 rad/s^2 and crept back


def test_a_jump_of_the_target_is_spread_over_the_acceleration_and_jerk_limits():
    u = np.zeros(7)
    u[0] = 2.0  # from rest to 2 rad/s in one command
    q, v = run(VelocityShaper(), lambda k, q: Setpoint(u, q), Q0, 1000)
    check_limits(v, q)
    assert v[-1, 0] == pytest.approx(2.0, abs=1e-2)


def test_torque_mode_keeps_the_torque_rate_and_holds_by_impedance():
    shaper = TorqueShaper()
    mass, coriolis = np.eye(7), np.zeros(7)
    wanted = np.array([10.0, -10.0, 5.0, 0.0, 2.0, -2.0, 1.0])
    taus = [shaper.step(Setpoint(np.zeros(7), Q0, wanted), Q0, np.zeros(7), mass, coriolis) for _ in range(30)]
    rate = np.abs(np.diff(np.vstack((np.zeros(7), taus)), axis=0)) / STEP_S
    assert (rate <= LIMIT_FRACTION * fr3.TORQUE_RATE_LIMITS + 1e-6).all()
    np.testing.assert_allclose(taus[-1], wanted)  # reached within 30 ms at 500 Nm/s
    held = Q0 + 0.01
    for _ in range(100):
        tau = shaper.step(Setpoint.hold(held), Q0, np.zeros(7), mass, coriolis)
    assert (np.sign(tau) == 1).all()  # pulls towards the held position


def test_torque_mode_brakes_a_joint_driven_at_its_range_s_end():
    shaper = TorqueShaper()
    q = Q0.copy()
    q[3] = fr3.POSITION_UPPER[3] - 0.01  # 0.6 deg from the end of joint 4's range
    dq = np.zeros(7)
    dq[3] = 1.0
    push = np.zeros(7)
    push[3] = 20.0
    for _ in range(50):
        tau = shaper.step(Setpoint(np.zeros(7), q, push), q, dq, np.eye(7), np.zeros(7))
    assert tau[3] < 0 and shaper.guarded > 0
