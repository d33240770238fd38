"""The controller's cycle in torque mode (Section V) on the real iiwa model, closed in-process with the
simulator's physics in torque mode: commands carry tau - g(q), the status tau, its bounds, margins and active
rows; the torque stays within the robot's limits; a hold restarts the torque bound's dynamic extension."""

import numpy as np
import pytest

from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_core.torque import TorqueRows
from esb_robots import iiwa7 as iiwa
from esb_robots import scenario_path
from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request
from esb_simulator.robot import SimulatedRobot
from esb_simulator.true_tag import TrueTag


@pytest.fixture()
def setup():
    config = ControllerServiceConfig(tasks_file=scenario_path("paper_short"), solver="osqp", mode=Mode.TORQUE)
    controller = build_controller(config)
    robot = SimulatedRobot(np.array(iiwa.DEFAULT_Q0), mode=Mode.TORQUE)
    return ControlCycle(controller, config), RequestHandler(controller, config.vision_max_age), robot


def test_the_torque_controller_is_section_v_with_the_robot_s_bounds(setup):
    cycle, _, _ = setup
    rows = cycle.controller.rows
    assert isinstance(rows, TorqueRows) and rows.mode == "torque"
    np.testing.assert_array_equal(rows.config.u_max, iiwa.TORQUE_LIMITS)


def test_at_rest_with_no_task_the_command_is_zero_on_top_of_gravity(setup):
    cycle, _, robot = setup
    out = cycle.on_state(robot.joint_state())
    cmd, status = out.command, out.status
    assert cmd.WhichOneof("command") == "torque" and len(cmd.torque.tau) == 7
    np.testing.assert_allclose(cmd.torque.tau, 0.0, atol=1e-6)  # tau = g(q): the robot adds g itself
    np.testing.assert_allclose(status.torque, robot.physics.gravity(), atol=1e-3)  # pinocchio's g = MuJoCo's
    assert status.mode == pb.JOINT_MODE_TORQUE
    np.testing.assert_array_equal(status.torque_limit, iiwa.TORQUE_LIMITS)
    np.testing.assert_allclose(status.torque_margin, iiwa.TORQUE_LIMITS - np.abs(status.torque))
    assert list(status.torque_bound_active) == [False] * 7


def test_the_top_task_converges_in_the_closed_loop_within_the_torque_bounds(setup):
    """p1 over z3: as in the paper's stacks, the lower task's slack bounds the top one's (eq. 14)."""
    cycle, handler, robot = setup
    handler.handle(make_request("stack.set", "p1 < z3"), 0.0)
    worst_margin, h = np.inf, []
    for _ in range(3000):  # 9 s: the paper's first segment
        out = cycle.on_state(robot.joint_state())
        status = out.status
        worst_margin = min(worst_margin, min(status.torque_margin))
        h.append(next(t.h for t in status.tasks if t.name == "p1"))
        robot.cycle(out.command)
    assert robot.watchdog.rejected_commands == 0 and not robot.watchdog.holding
    assert abs(h[-1]) < 1e-3 < abs(h[0]), (h[0], h[-1])
    assert worst_margin > 0.0


def test_a_bound_row_is_reported_active_when_the_integral_cbf_changes_the_torque(setup):
    cycle, _, robot = setup
    rows = cycle.controller.rows
    rows.config.u_max = np.where(np.arange(7) == 1, 10.0, iiwa.TORQUE_LIMITS)  # joint 2 cannot hold its ~20 Nm
    out = cycle.on_state(robot.joint_state())
    robot.cycle(out.command)
    out = cycle.on_state(robot.joint_state())
    status = out.status
    assert list(status.torque_bound_active) == [False, True] + [False] * 5
    assert abs(status.torque[1]) <= 10.0 + 1e-9 and status.torque_margin[1] == pytest.approx(10 - abs(status.torque[1]))


def test_a_hold_restarts_the_dynamic_extension_from_the_next_qp_torque(setup):
    cycle, _, robot = setup
    out = cycle.on_state(robot.joint_state())
    robot.cycle(out.command)
    rows = cycle.controller.rows
    assert rows.tau is not None
    held = robot.joint_state()
    held.holding = True
    out = cycle.on_state(held)
    assert [e.kind for e in out.events] == ["resync"]
    np.testing.assert_allclose(out.status.torque, rows.tau)  # restarted from this cycle's QP torque


def test_a_look_at_task_whose_tag_goes_stale_blends_out_without_a_crash(setup):
    """A stale v is still evaluated while the previous stack blends out: its row needs the drift term too
    (it raised KeyError 'v' in the live torque controller, and the service's restart held the robot 4.5 s)."""
    cycle, handler, robot = setup
    handler.handle(make_request("stack.set", "p1 < v"), 0.0)
    tag = TrueTag(robot.physics.model, 320, 240)
    for k in range(300):  # one detection, then none: v goes stale after vision_max_age (0.25 s)
        if k == 0:
            cycle.on_detection(tag.detection(robot.snapshot()))
        out = cycle.on_state(robot.joint_state())
        robot.cycle(out.command)
    status = out.status
    assert status.qp_failures == 0 and not status.holding
    assert next(t for t in status.tasks if t.name == "v").suspended
