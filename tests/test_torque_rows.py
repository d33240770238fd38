"""Torque mode: h' and its derivative against finite differences of a simulated trajectory; the integral CBF."""

import numpy as np
import pytest

from esb_core.limits import JointVelocityLimit
from esb_core.models import PlanarArm
from esb_core.qp import Prioritization
from esb_core.tasks import TaskSpecError
from esb_core.tasks.joint_limits import JointLimitTask
from esb_core.tasks.position import PositionTask
from esb_core.tasks.trajectory import Trajectory
from esb_core.torque import TorqueBound, TorqueConfig, integral_cbf_step, project_to_ball, rk4_step, torque_controller

GAIN, GAIN2 = 2.0, 3.0


def _controller():
    arm = PlanarArm()
    moving = Trajectory(np.array([0.5, 1.0]), np.array([0.05, -0.02]), np.array([0.1, 0.05]), 0.3, 0.2, "sine")
    tasks = [
        PositionTask("p", GAIN, frame="ee", target=moving),
        JointLimitTask("limits", GAIN, lower=-np.full(3, 2.5), upper=np.full(3, 2.5)),
    ]
    ctl = torque_controller(
        arm, tasks, TorqueConfig(bound=TorqueBound.NONE, gain2=GAIN2, prioritization=Prioritization.NONE)
    )
    ctl.set_stack("p", 0.0, duration=0.0)
    return arm, tasks, ctl


def _h_and_h_prime(arm, task, q, qd, t):
    arm.update(q)
    v = task.evaluate(arm, t)
    return v.h, v.dh_dq @ qd + v.dh_dt + GAIN * v.h


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rows_predict_the_simulated_derivative_of_h_prime(seed):
    arm, tasks, ctl = _controller()
    rng = np.random.default_rng(seed)
    q, qd, tau, t = rng.uniform(-1, 1, 3), rng.normal(size=3), rng.normal(size=3) * 5, 0.7
    step = ctl.step(q, t, qd)
    a, b = ctl.rows.task_rows(ctl.stack, step.values, ctl.tasks)
    sa, sb = ctl.rows.safety_rows(step.safety, ctl.safety)
    dt = 1e-5
    q_p, qd_p = rk4_step(arm, q, qd, tau, dt)
    q_m, qd_m = rk4_step(arm, q, qd, tau, -dt)
    for task, rows_a, rows_b in ((tasks[0], a, b), (tasks[1], sa, sb)):
        h_prime = _h_and_h_prime(arm, task, q, qd, t)[1]
        ahead = _h_and_h_prime(arm, task, q_p, qd_p, t + dt)[1]
        behind = _h_and_h_prime(arm, task, q_m, qd_m, t - dt)[1]
        # a tau - b = dh'/dt + gamma' h'
        np.testing.assert_allclose(
            rows_a @ tau - rows_b - GAIN2 * h_prime, (ahead - behind) / (2 * dt), rtol=1e-6, atol=1e-6
        )
    # the reported h' is eq. (48), and its h part is the kinematic h
    _, hp = _h_and_h_prime(arm, tasks[0], q, qd, t)
    assert step.h_prime["p"] == pytest.approx(float(hp[0]))


def test_hdot_matches_the_trajectory():
    arm, tasks, ctl = _controller()
    q, qd, t, dt = np.array([0.3, -0.4, 0.9]), np.array([0.7, -1.1, 0.4]), 0.2, 1e-5
    step = ctl.step(q, t, qd)
    q_p, qd_p = rk4_step(arm, q, qd, np.zeros(3), dt)
    q_m, qd_m = rk4_step(arm, q, qd, np.zeros(3), -dt)
    fd = _h_and_h_prime(arm, tasks[0], q_p, qd_p, t + dt)[0] - _h_and_h_prime(arm, tasks[0], q_m, qd_m, t - dt)[0]
    assert step.h_dot["p"] == pytest.approx(float(fd[0]) / (2 * dt), rel=1e-6)


def test_integral_cbf_keeps_the_torque_norm_bounded_and_tracks_inside():
    rng = np.random.default_rng(3)
    u_max, dt = 60.0, 1e-3
    tau = np.zeros(3)
    norms = []
    for k in range(3000):
        # a slowly rotating target far outside the bound, then noise well inside it
        far = 200.0 * np.array([np.cos(k / 100), np.sin(k / 100), 0.5])
        target = far if k < 2000 else rng.normal(size=3) * 5.0
        prev = tau
        tau = integral_cbf_step(tau, target, dt, u_max, gamma_u=50.0, k_u=100.0)
        norms.append(np.linalg.norm(tau))
        h_prev, h_next = u_max**2 - prev @ prev, u_max**2 - tau @ tau
        assert h_next >= (1 - 50.0 * dt) * h_prev - 1e-9  # the sampled-data integral CBF condition
    assert max(norms) <= u_max + 1e-12
    assert max(norms[:2000]) > 0.95 * u_max  # the bound was actually active
    inside = integral_cbf_step(np.ones(3), np.full(3, 2.0), dt, u_max, 50.0, 100.0)
    np.testing.assert_allclose(inside, 1.0 + 0.1 * np.ones(3))  # v = 0 well inside: tau' = phi


def test_saturation_clips_each_joint_and_projection_scales():
    np.testing.assert_allclose(project_to_ball(np.array([3.0, 4.0]), 1.0), [0.6, 0.8])
    arm = PlanarArm()
    task = PositionTask("p", 30.0, frame="ee", target=Trajectory(np.array([0.0, -1.4]), np.zeros(2), np.zeros(2)))
    ctl = torque_controller(arm, [task], TorqueConfig(bound=TorqueBound.SATURATE, gain2=30.0, u_max=5.0))
    ctl.set_stack("p", 0.0)
    step = ctl.step(np.array([0.5, 0.3, 0.3]), 0.0, np.zeros(3))
    assert np.abs(step.u).max() > 5.0
    np.testing.assert_allclose(step.command, np.clip(step.u, -5.0, 5.0))


def test_joint_velocity_limits_are_refused_in_torque_mode():
    ctl = torque_controller(PlanarArm(), [], TorqueConfig())
    with pytest.raises(TaskSpecError, match="torque mode"):
        ctl.add_limit(JointVelocityLimit("qdot", max=np.ones(3)))
    assert not ctl.limits
