"""The simulator in torque mode (FRI's torque mode): the command's torque on top of the robot's own gravity
compensation, the mode contract (a command of the other mode is refused and the robot holds), and the joint
guard, which keeps the robot inside its limits whatever torque it is sent."""

import numpy as np
import pytest

from esb_robots import iiwa7 as iiwa
from esb_runtime.fri import IIWA7_GUARD, guarded_torque
from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.watchdog import Setpoint, Watchdog, WatchdogState
from esb_simulator.physics import Simulation
from esb_simulator.robot import SimulatedRobot

L, V, T = iiwa.POSITION_LIMITS, iiwa.VELOCITY_LIMITS, iiwa.TORQUE_LIMITS
Q0 = np.linspace(-0.3, 0.3, 7)


def torque_command(state_seq: int, tau, seq: int = 1) -> pb.JointCommand:
    msg = pb.JointCommand(state_seq=state_seq, torque=pb.TorqueCommand(tau=list(np.broadcast_to(tau, 7))))
    msg.header.seq = seq
    return msg


def velocity_command(state_seq: int, seq: int = 1) -> pb.JointCommand:
    msg = pb.JointCommand(state_seq=state_seq, velocity=pb.VelocityCommand(u=[0.1] * 7, q_d=[0.2] * 7))
    msg.header.seq = seq
    return msg


# --- the mode contract (esb_runtime.watchdog) -------------------------------------------------------------
def test_a_torque_command_runs_the_torque_robot_and_carries_its_torque():
    wd = Watchdog(Q0, mode=Mode.TORQUE)
    setpoint = wd.step(1, Q0, torque_command(1, 2.5))
    assert wd.state is WatchdogState.RUNNING and wd.rejected_commands == 0
    np.testing.assert_array_equal(setpoint.torque, np.full(7, 2.5))


@pytest.mark.parametrize(
    "robot_mode, cmd, carried",
    [
        (Mode.VELOCITY, torque_command(1, 1.0), "torque"),
        (Mode.TORQUE, velocity_command(1), "velocity"),
    ],
)
def test_a_command_of_the_other_mode_is_refused_counted_and_the_robot_holds(robot_mode, cmd, carried):
    wd = Watchdog(Q0, mode=robot_mode)
    wd.step(1, Q0, pb.JointCommand(state_seq=1, **_good(robot_mode)))
    assert wd.state is WatchdogState.RUNNING
    cmd.state_seq, cmd.header.seq = 2, 2
    q = Q0 + 0.01
    setpoint = wd.step(2, q, cmd)
    assert wd.state is WatchdogState.HOLDING and wd.holding
    assert (wd.wrong_mode_commands, wd.rejected_commands) == (1, 1)
    assert f"command in {carried} mode refused: the robot runs in {robot_mode.value} mode" in wd.hold_reason
    assert setpoint.torque is None and np.array_equal(setpoint.q_d, q) and not setpoint.u.any()  # damped hold at q
    # a good command of the robot's mode ends the hold
    setpoint = wd.step(3, q, pb.JointCommand(state_seq=3, **_good(robot_mode)))
    assert wd.state is WatchdogState.RUNNING


def _good(mode: Mode) -> dict:
    if mode is Mode.TORQUE:
        return {"torque": pb.TorqueCommand(tau=[0.0] * 7)}
    return {"velocity": pb.VelocityCommand(u=[0.0] * 7, q_d=list(Q0))}


@pytest.mark.parametrize(
    "tau, reason",
    [
        ([1.0] * 6, "6 torques, expected 7"),
        ([float("nan")] + [0.0] * 6, "NaN or inf"),
        ([0.0] * 5 + [40.5, 0.0], "torque beyond the robot's limit: joint6 40.500 Nm (limit ±40.000)"),
    ],
)
def test_bad_torque_commands_are_rejected_and_dropped(tau, reason):
    wd = Watchdog(Q0, mode=Mode.TORQUE)
    wd.step(1, Q0, torque_command(1, 0.5))
    msg = torque_command(2, 0.0, seq=2)
    del msg.torque.tau[:]
    msg.torque.tau.extend(tau)
    setpoint = wd.step(2, Q0, msg)
    assert wd.rejected_commands == 1 and wd.wrong_mode_commands == 0 and reason in wd.last_rejection
    np.testing.assert_array_equal(setpoint.torque, np.full(7, 0.5))  # the command in force stays
    assert wd.state is WatchdogState.RUNNING


def test_a_stale_command_of_the_other_mode_is_only_rejected():
    wd = Watchdog(Q0, mode=Mode.TORQUE)
    wd.step(10, Q0, torque_command(10, 0.0))
    wd.step(11, Q0, velocity_command(3, seq=2))  # answers a state 8 cycles old
    assert wd.wrong_mode_commands == 0 and wd.rejected_commands == 1 and "stale" in wd.last_rejection


# --- the physics ----------------------------------------------------------------------------------------------
def test_zero_torque_holds_the_arm_still_on_gravity_compensation():
    sim = Simulation(Q0)
    for _ in range(300):  # 0.9 s
        sim.step(Setpoint(np.zeros(7), Q0.copy(), np.zeros(7)))
    assert np.abs(sim.q - Q0).max() < 1e-6 and np.abs(sim.qdot).max() < 1e-5
    assert sim.guard_steps == 0


def test_a_small_torque_accelerates_the_joint_it_is_applied_to():
    sim = Simulation(Q0)
    tau = np.zeros(7)
    tau[3] = 2.0  # [Nm] on joint 4
    for _ in range(50):  # 0.15 s
        sim.step(Setpoint(np.zeros(7), Q0.copy(), tau))
    assert sim.qdot[3] > 0.05 and sim.guard_steps == 0
    np.testing.assert_allclose(sim.effort - sim.gravity(), tau, atol=1e-9)  # on top of the gravity compensation


def test_within_its_bounds_the_guard_applies_the_torque_bit_for_bit():
    rng = np.random.default_rng(5)

    def never(_):
        raise AssertionError("inverse dynamics used within the bounds")

    for _ in range(2000):
        q = rng.uniform(-0.5 * L, 0.5 * L)
        qdot = rng.uniform(-0.3, 0.3, 7)
        tau_c, g = rng.uniform(-5, 5, 7), rng.uniform(-0.8, 0.8, 7) * (T - 5)  # the sum within the limits
        tau, guarded = guarded_torque(tau_c, q, qdot, g, g, never, lambda t: t * 0.01, T)
        np.testing.assert_array_equal(tau, tau_c + g)
        assert not guarded


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_forged_full_torque_commands_never_move_a_joint_past_its_limits_or_speeds(seed):
    """The tester's attack in torque mode: every cycle a command at the robot's torque limits, signs at random
    and held for a while, for 10 s: the guard keeps every joint within its position limit and speed."""
    rng = np.random.default_rng(seed)
    robot = SimulatedRobot(np.array(iiwa.DEFAULT_Q0), mode=Mode.TORQUE)
    worst_q = worst_v = 0.0
    signs = rng.choice([-1.0, 1.0], 7)
    for k in range(3333):
        if k % 100 == 0:
            signs = rng.choice([-1.0, 1.0], 7)
        robot.cycle(torque_command(robot.seq, signs * T, seq=k + 1))
        worst_q = max(worst_q, float(np.max(np.abs(robot.physics.q) / L)))
        worst_v = max(worst_v, float(np.max(np.abs(robot.physics.qdot) / V)))
    assert robot.watchdog.rejected_commands == 0 and robot.physics.guard_steps > 0
    assert worst_q < 1.0, f"a joint reached {worst_q:.4f} of its position limit"
    assert worst_v <= IIWA7_GUARD.speed_fraction + 0.02, f"a joint reached {worst_v:.3f} of its speed limit"


def test_the_robot_status_says_the_mode_and_counts_wrong_mode_commands():
    robot = SimulatedRobot(np.array(iiwa.DEFAULT_Q0), mode=Mode.TORQUE)
    robot.cycle(velocity_command(robot.seq))
    state, status = robot.joint_state(), robot.robot_status(camera_every=11)
    assert state.holding and status.holding and status.header.seq == state.header.seq
    assert status.mode == pb.JOINT_MODE_TORQUE and status.wrong_mode_commands == 1 and status.camera_every == 11
