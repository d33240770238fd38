"""The simulated robot without any transport: gravity-compensated hold, velocity tracking, determinism, and the
robot refusing commands beyond its limits."""

import numpy as np
import pytest

from esb_robots import iiwa7 as iiwa
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.topics import CYCLE_S
from esb_simulator.robot import SimulatedRobot


def test_hold_keeps_q_still_under_gravity():
    robot = SimulatedRobot(iiwa.DEFAULT_Q0)
    for _ in range(500):  # 1.5 s without a controller: WAITING holds the start
        robot.cycle(None)
    state = robot.joint_state()
    np.testing.assert_allclose(state.position, iiwa.DEFAULT_Q0, atol=1e-6)
    np.testing.assert_allclose(state.velocity, 0, atol=1e-6)
    assert state.header.seq == 501 and abs(state.header.stamp - 1.5) < 1e-9
    assert not state.holding and np.abs(state.effort).max() > 1.0  # it does carry its weight


def run_velocity_command(robot: SimulatedRobot, u: np.ndarray, cycles: int) -> list[pb.JointState]:
    """A controller that integrates q_d from u and answers every state."""
    q_d = np.array(robot.joint_state().position)
    states = []
    for _ in range(cycles):
        state = robot.joint_state()
        q_d = q_d + u * CYCLE_S
        cmd = pb.JointCommand(state_seq=state.header.seq, velocity=pb.VelocityCommand(u=u, q_d=q_d))
        cmd.header.seq = state.header.seq
        robot.cycle(cmd)
        states.append(robot.joint_state())
    return states


def test_velocity_command_moves_the_joint():
    robot = SimulatedRobot(iiwa.DEFAULT_Q0)
    u = np.zeros(7)
    u[3] = 0.4
    states = run_velocity_command(robot, u, 334)  # ~1 s
    q = np.array(states[-1].position)
    assert abs(q[3] - iiwa.DEFAULT_Q0[3] - 0.4) < 0.01
    np.testing.assert_allclose(np.delete(q, 3), np.delete(iiwa.DEFAULT_Q0, 3), atol=0.01)
    assert abs(states[-1].velocity[3] - 0.4) < 0.01
    assert states[-1].last_command_seq == states[-1].header.seq - 1 and not states[-1].holding


def test_stopping_commands_holds_in_place():
    robot = SimulatedRobot(iiwa.DEFAULT_Q0, watchdog_cycles=5)
    u = np.full(7, 0.2)
    run_velocity_command(robot, u, 50)
    for _ in range(6):
        robot.cycle(None)
    held = robot.joint_state()
    assert held.holding and "no fresh command" in robot.robot_status(camera_every=0).hold_reason
    for _ in range(600):
        robot.cycle(None)
    final = robot.joint_state()
    # it brakes from 0.2 rad/s and is pulled back onto the position measured when the hold engaged
    np.testing.assert_allclose(final.position_desired, held.position_desired)
    np.testing.assert_allclose(final.position, held.position_desired, atol=5e-3)  # k_u/k_q = 2.8 s creep
    np.testing.assert_allclose(final.velocity, 0, atol=2e-3)


def test_same_commands_give_identical_states():
    u = np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.5, 0.2])
    runs = [
        [s.SerializeToString() for s in run_velocity_command(SimulatedRobot(iiwa.DEFAULT_Q0), u, 100)] for _ in range(2)
    ]
    assert runs[0] == runs[1]


@pytest.mark.parametrize("u_joints", [(1, 3), tuple(range(7))])
def test_the_testers_commands_are_refused_and_the_robot_stays_in_its_limits(u_joints):
    """The outside tester's commands against `esb up`: q_d = 2.6 rad on joints 2 and 4 and u = 3 rad/s, each
    answering the current state. Before: speeds up to 4.6 rad/s, joints 2 and 4 at 121.3 deg."""
    robot = SimulatedRobot(iiwa.DEFAULT_Q0, watchdog_cycles=5)
    beyond, speed = 0, 0.0
    for _ in range(600):
        state = robot.joint_state()
        q_d = np.array(state.position)
        q_d[[1, 3]] = 2.6
        u = np.zeros(7)
        u[list(u_joints)] = 3.0
        cmd = pb.JointCommand(state_seq=state.header.seq, velocity=pb.VelocityCommand(u=u, q_d=q_d))
        cmd.header.seq = state.header.seq
        robot.cycle(cmd)
        s = robot.joint_state()
        beyond += int(np.any(np.abs(s.position) > iiwa.POSITION_LIMITS))
        speed = max(speed, float(np.max(np.abs(s.velocity) / iiwa.VELOCITY_LIMITS)))
    assert beyond == 0 and speed <= 1.0
    assert robot.watchdog.rejected_commands == 600
    assert "q_d beyond the robot's limit: joint2 2.600 rad" in robot.watchdog.last_rejection
    np.testing.assert_allclose(robot.joint_state().position, iiwa.DEFAULT_Q0, atol=1e-4)  # never applied
