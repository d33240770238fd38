"""The robot protects itself in the physics: the joint guard around eq. 55 (esb_runtime.fri) keeps every joint
inside its position and speed limits whatever setpoint it is given, and changes nothing for the commands the
controller sends."""

import numpy as np
import pytest

import esb_simulator.physics as physics
from esb_robots import iiwa7 as iiwa
from esb_robots.catalog import load_arm
from esb_robots.mujoco_scene import scene_model
from esb_runtime.fri import IIWA7_GUARD, fri_torque, guarded_fri_torque
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.watchdog import Setpoint
from esb_simulator.physics import CYCLE_S, Simulation
from esb_simulator.robot import SimulatedRobot

L, V, T = iiwa.POSITION_LIMITS, iiwa.VELOCITY_LIMITS, iiwa.TORQUE_LIMITS


class Worst:
    """The largest |q_i| / limit_i, |qdot_i| / limit_i and |tau_i| / limit_i seen, and states beyond a limit."""

    def __init__(self) -> None:
        self.position = self.speed = self.torque = 0.0
        self.beyond = 0

    def see(self, q, qdot, tau) -> None:
        q, qdot, tau = (np.abs(np.asarray(v, dtype=float)) for v in (q, qdot, tau))
        self.position = max(self.position, float(np.max(q / L)))
        self.speed = max(self.speed, float(np.max(qdot / V)))
        self.torque = max(self.torque, float(np.max(tau / T)))
        self.beyond += int(np.any(q > L))


def drive(q0, setpoint, cycles: int, worst: Worst) -> Simulation:
    sim = Simulation(np.asarray(q0, dtype=float))
    for k in range(cycles):
        sim.step(setpoint(k))
        worst.see(sim.data.qpos, sim.data.qvel, sim.effort)
    assert sim.guard_steps > 0  # these setpoints do need it
    return sim


def test_the_guard_is_eq_55_bit_for_bit_within_its_bounds():
    rng = np.random.default_rng(11)

    def never(_):
        raise AssertionError("inverse dynamics used within the bounds")

    for _ in range(2000):
        q = rng.uniform(-0.5 * L, 0.5 * L)
        q_d = q + rng.uniform(-0.2, 0.2, 7)
        u, qdot = rng.uniform(-0.3, 0.3, 7), rng.uniform(-0.3, 0.3, 7)
        g = rng.uniform(-50, 50, 7)
        expected = fri_torque(u, q_d, q, qdot, g, T)
        tau, guarded = guarded_fri_torque(u, q_d, q, qdot, g, g, never, T)
        np.testing.assert_array_equal(tau, expected)
        assert not guarded


def test_the_guard_s_velocity_bounds():
    lower, upper = IIWA7_GUARD.bounds(np.zeros(7))
    np.testing.assert_allclose(upper, 0.9 * V)
    np.testing.assert_allclose(lower, -0.9 * V)
    stop = L - IIWA7_GUARD.stop_margin
    lower, upper = IIWA7_GUARD.bounds(stop)
    np.testing.assert_allclose(upper, 0, atol=1e-12)  # no speed left towards the limit at the stop point
    np.testing.assert_allclose(lower, -0.9 * V)
    lower, upper = IIWA7_GUARD.bounds(stop + 0.005)
    assert np.all(upper < 0)  # beyond it: back


def test_commands_the_controller_sends_move_the_robot_exactly_as_eq_55(monkeypatch):
    """A run of small velocity commands (what the paper's scenario sends) gives the same states bit for bit
    with the guard as with the plain law."""

    def states():
        robot = SimulatedRobot(iiwa.DEFAULT_Q0)
        u = np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.5, 0.2])
        q_d = iiwa.DEFAULT_Q0.copy()
        out = []
        for k in range(300):
            q_d = q_d + u * np.cos(k / 50) * CYCLE_S
            cmd = pb.JointCommand(state_seq=robot.seq, velocity=pb.VelocityCommand(u=u * np.cos(k / 50), q_d=q_d))
            robot.cycle(cmd)
            out.append(robot.joint_state().SerializeToString())
        assert robot.physics.guard_steps == 0
        return out

    guarded = states()
    monkeypatch.setattr(
        physics,
        "guarded_fri_torque",
        lambda u, q_d, q, qdot, g, bias, mul, limits, guard, gains: (
            fri_torque(u, q_d, q, qdot, g, limits, gains),
            False,
        ),
    )
    assert states() == guarded


@pytest.mark.parametrize("seed", [0, 1])
def test_a_setpoint_just_inside_the_limits_at_full_speed_stops_short_of_them(seed):
    """q_d a hair inside each limit and u just under each speed limit, from anywhere: the setpoints a
    check cannot refuse and eq. 55 alone would drive through the limits (with the position error's push)."""
    rng = np.random.default_rng(seed)
    worst = Worst()
    for _ in range(4):
        sign = rng.choice([-1.0, 1.0], 7)
        setpoint = Setpoint(0.999 * V * sign, (L - 1e-4) * sign)
        sim = drive(rng.uniform(-0.3 * L, 0.3 * L), lambda _, sp=setpoint: sp, 1200, worst)
        np.testing.assert_allclose(np.abs(sim.data.qpos), L - IIWA7_GUARD.stop_margin, atol=2e-3)  # at the stop
    assert worst.beyond == 0 and worst.position < 1.0
    assert worst.speed <= 1.0 and worst.torque <= 1.0


def test_the_largest_tracking_error_cannot_drive_a_joint_past_its_limit_or_speed():
    worst = Worst()
    for sign in (1.0, -1.0):
        s = sign * np.array([1, -1, 1, -1, 1, -1, 1])
        setpoint = Setpoint(np.zeros(7), (L - 1e-4) * s)  # from one end of the range to the other
        drive(-0.95 * L * s, lambda _, sp=setpoint: sp, 900, worst)
    assert worst.beyond == 0 and worst.speed <= 1.0


def test_full_speed_reversals_of_every_joint_never_exceed_a_speed_limit():
    """Every joint reversed at full speed and full tracking error every 80 cycles: with eq. 55 per joint the
    arm's inertia coupling carried joint 2 to 1.16 times its speed limit while it braked at full torque."""
    rng = np.random.default_rng(4)
    worst = Worst()
    for period in (40, 80):
        sign = rng.choice([-1.0, 1.0], 7)

        def reversing(k, sign=sign, period=period):
            d = sign * (1.0 if (k // period) % 2 == 0 else -1.0)
            return Setpoint(0.999 * V * d, (L - 1e-4) * d)

        drive(rng.uniform(-0.5 * L, 0.5 * L), reversing, 800, worst)
    assert worst.beyond == 0 and worst.speed <= 1.0 and worst.torque <= 1.0


def test_random_setpoints_within_the_command_limits_stay_within_the_robot_limits():
    rng = np.random.default_rng(5)
    worst = Worst()
    drive(np.zeros(7), lambda _: Setpoint(rng.uniform(-V, V), rng.uniform(-L, L)), 1500, worst)
    assert worst.beyond == 0 and worst.speed <= 1.0 and worst.torque <= 1.0


def test_the_mjcf_joint_ranges_are_the_robot_s_limits_and_a_stiff_end_stop():
    model = scene_model(load_arm("iiwa7"))
    assert model.jnt_limited.all()
    np.testing.assert_allclose(model.jnt_range[:, 1], L, atol=1e-7)
    np.testing.assert_allclose(model.jnt_range[:, 0], -L, atol=1e-7)
    np.testing.assert_allclose(model.jnt_solref, [[0.002, 1.0]] * 7)  # MuJoCo's default is 0.02 s
