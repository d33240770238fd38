"""Hard distance rows in the ESB controller: reaching into a box the arm stops at d = d_min, and when two
walls squeeze it the QP becomes infeasible: the controller names the rows, holds (u = 0) and d never went below
d_min before."""

from __future__ import annotations

import numpy as np
import pytest

from esb_core.controller import EsbController
from esb_core.limits import JointVelocityLimit
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.tasks import task_from_spec
from esb_core.torque import TorqueConfig, torque_controller
from esb_robots.catalog import load_arm
from esb_robots.pinocchio_arm import arm_geometry, arm_model

DT = 0.01  # [s] kinematic integration step q += u dt
D_MIN = 0.03  # [m]


@pytest.fixture
def arm():
    arm = load_arm("iiwa7")
    return arm, PinocchioModel(arm_model(arm), geometry=arm_geometry(arm), home=arm.q0)


def controller(model: PinocchioModel, arm, *tasks: dict) -> EsbController:
    ctrl = EsbController(model)
    ctrl.add_task(task_from_spec({"name": "limits", "type": "joint_limits", "lower": arm.lower.tolist(),
                                  "upper": arm.upper.tolist(), "k": 4.0}))  # fmt: skip
    ctrl.add_limit(JointVelocityLimit("speed", max=np.full(model.nq, 1.0)))
    for spec in tasks:
        ctrl.add_task(task_from_spec(spec))
    return ctrl


def test_reaching_into_a_box_stops_at_d_min(arm):
    """The target is inside the box: the hand comes to rest against the hard rows, d = d_min, never below."""
    arm, model = arm
    model.update(arm.q0)
    target = model.position("ee") + np.array([0.0, 0.3, 0.0])
    box = {"name": "box", "type": "distance", "shape": "box", "size": [0.1, 0.05, 0.1], "d_min": D_MIN,
           "position": target.tolist()}  # fmt: skip
    reach = {"name": "p", "type": "position", "frame": "ee", "target": target.tolist(), "gain": 5.0}
    ctrl = controller(model, arm, box, reach)
    ctrl.set_stack("p", 0.0)
    q, distances = arm.q0.copy(), []
    for k in range(800):
        step = ctrl.step(q, k * DT)
        assert step.ok, step.status
        distances.append(float(step.safety["box"].h.min()) + D_MIN)
        q = q + DT * step.command
    assert min(distances) >= D_MIN - 1e-3
    assert distances[-1] < D_MIN + 5e-3  # it went as close as the rows let it
    assert ctrl.safety["box"].closest.d == pytest.approx(distances[-1])


def test_two_walls_squeezing_the_arm_name_the_rows_and_hold(arm):
    arm, model = arm
    model.update(arm.q0)
    elbow = model.position("link4")
    # the walls keep off the forearm and the hand (a wall at the base would be a conflict of one row: the base
    # cannot get out of the way)
    walls = [
        {"name": f"wall_{side}", "type": "distance", "shape": "box", "size": [1.0, 0.02, 1.0], "d_min": D_MIN,
         "links": ["link4", "link5", "link6", "link7"],
         "position": {"type": "linear", "start": (elbow + np.array([0.0, sign * 0.3, 0.0])).tolist(),
                      "velocity": [0.0, -sign * 0.1, 0.0]}}
        for side, sign in (("left", 1.0), ("right", -1.0))
    ]  # fmt: skip
    ctrl = controller(model, arm, *walls)
    ctrl.set_stack("empty", 0.0)
    q = arm.q0.copy()
    for k in range(600):
        step = ctrl.step(q, k * DT)
        if not step.ok:
            break
        assert min(float(step.safety[w["name"]].h.min()) for w in walls) >= -1e-3
        q = q + DT * step.command
    else:
        pytest.fail("the walls closed in and the QP never became infeasible")
    assert np.all(step.command == 0.0)  # holds
    named = {label.split("[")[0] for label in step.conflict}
    assert named == {"wall_left", "wall_right"}, step.conflict
    assert "admit no input; holding" in step.status
    assert ctrl.step(q, (k + 1) * DT).conflict == step.conflict  # reported while it lasts, found once


def test_torque_mode_keeps_the_distance(arm):
    """The same box in torque mode (Section V, the auxiliary CBF of eq. 48 on h = d - d_min): the arm, driven by
    torques through its dynamics, stops short of the box."""
    arm, model = arm
    model.update(arm.q0)
    target = model.position("ee") + np.array([0.0, 0.3, 0.0])
    box = task_from_spec({"name": "box", "type": "distance", "shape": "box", "size": [0.1, 0.05, 0.1],
                          "d_min": D_MIN, "position": target.tolist()})  # fmt: skip
    reach = task_from_spec({"name": "p", "type": "position", "frame": "ee", "target": target.tolist(), "gain": 5.0})
    ctrl = torque_controller(model, [box, reach], TorqueConfig(gain2=10.0, damping=5.0))
    ctrl.set_stack("p", 0.0)
    q, qd, dt, distances = arm.q0.copy(), np.zeros(model.nq), 0.002, []
    for k in range(1500):
        step = ctrl.step(q, k * dt, qd)
        assert step.ok, step.status
        distances.append(float(step.safety["box"].h.min()) + D_MIN)
        qd = qd + dt * model.forward_dynamics(q, qd, step.command)
        q = q + dt * qd
    assert min(distances) >= D_MIN - 1e-3
    assert distances[-1] < distances[0] - 0.1  # it did move toward the box
