"""The robot's own check of a joint command (esb_runtime.command_check): freshness, shape, the robot's limits."""

import numpy as np
import pytest

from esb_robots import iiwa7 as iiwa
from esb_robots.catalog import load_arm
from esb_runtime.command_check import IIWA7_LIMITS, CommandLimits, command_problem
from esb_runtime.msgs import esb_pb2 as pb

CONTROLLER_LIMITS = np.deg2rad([165, 115, 165, 115, 165, 115, 165])  # the paper scenario's joint_limits task


def command(state_seq=10, u=None, q_d=None, hold=False):
    u = np.zeros(7) if u is None else u
    q_d = np.zeros(7) if q_d is None else q_d
    return pb.JointCommand(state_seq=state_seq, velocity=pb.VelocityCommand(u=list(u), q_d=list(q_d)), hold=hold)


def test_the_limits_are_the_robot_description_s():
    np.testing.assert_array_equal(IIWA7_LIMITS.upper, iiwa.POSITION_LIMITS)
    np.testing.assert_array_equal(IIWA7_LIMITS.lower, -iiwa.POSITION_LIMITS)
    np.testing.assert_array_equal(IIWA7_LIMITS.velocity, iiwa.VELOCITY_LIMITS)
    assert np.all(IIWA7_LIMITS.upper > CONTROLLER_LIMITS)
    arm = CommandLimits.for_arm(load_arm("iiwa7"))
    for field in ("lower", "upper", "velocity", "torque"):
        np.testing.assert_array_equal(getattr(arm, field), getattr(IIWA7_LIMITS, field))


def test_an_asymmetric_range_is_checked_on_both_sides():
    """The Panda's joint 4 moves in [-3.0718, -0.0698] rad: 0 is beyond its upper limit."""
    limits = CommandLimits.for_arm(load_arm("panda"))
    q = load_arm("panda").q0.copy()
    assert command_problem(command(u=np.zeros(7), q_d=q), 10, 5, limits=limits) is None
    q[3] = 0.0
    problem = command_problem(command(u=np.zeros(7), q_d=q), 10, 5, limits=limits)
    assert problem == "q_d beyond the robot's limit: panda_joint4 0.000 rad (limits -3.072 .. -0.070)"
    q[3] = -3.1
    assert "panda_joint4 -3.100 rad" in (command_problem(command(u=np.zeros(7), q_d=q), 10, 5, limits=limits) or "")


def test_the_testers_command_is_refused_naming_joint_value_and_limit():
    q_d = iiwa.DEFAULT_Q0.copy()
    q_d[[1, 3]] = 2.6
    problem = command_problem(command(u=np.full(7, 3.0), q_d=q_d), 10, 5)
    assert problem == "q_d beyond the robot's limit: joint2 2.600 rad (limit ±2.094), joint4 2.600 rad (limit ±2.094)"
    u = np.zeros(7)
    u[[1, 3]] = 3.0
    problem = command_problem(command(u=u, q_d=iiwa.DEFAULT_Q0), 10, 5)
    assert problem == "u beyond the robot's limit: joint2 3.000 rad/s (limit ±1.710), joint4 3.000 rad/s (limit ±2.269)"


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_bounds_are_inclusive_and_anything_beyond_is_refused(sign):
    at_limit = command(u=sign * iiwa.VELOCITY_LIMITS, q_d=sign * iiwa.POSITION_LIMITS)
    assert command_problem(at_limit, 10, 5) is None
    for j in range(7):
        q_d = sign * iiwa.POSITION_LIMITS.copy()
        q_d[j] = np.nextafter(q_d[j], sign * np.inf)
        assert f"joint{j + 1} " in command_problem(command(q_d=q_d), 10, 5)
        u = np.zeros(7)
        u[j] = sign * iiwa.VELOCITY_LIMITS[j] * 1.0001
        assert f"u beyond the robot's limit: joint{j + 1} " in command_problem(command(u=u), 10, 5)


def test_what_the_controller_sends_in_the_paper_scenario_passes():
    """q within the scenario's +-165/+-115 deg, q_d within max_tracking_error (0.2 rad) of it, u of a few
    tenths of a rad/s: the robot's check never refuses it."""
    rng = np.random.default_rng(3)
    for _ in range(2000):
        q = rng.uniform(-CONTROLLER_LIMITS, CONTROLLER_LIMITS)
        q_d = q + rng.uniform(-0.08, 0.08, 7)  # the tracking error a blocked joint builds within ~5 deg
        u = rng.uniform(-0.5, 0.5, 7)
        assert command_problem(command(u=u, q_d=q_d), 10, 5) is None


@pytest.mark.parametrize(
    ("state_seq", "latest", "in_force", "reason"),
    [
        (0, 10, 0, "answers no state"),
        (11, 10, 0, "newer than the latest state 10"),
        (2**63, 10, 0, "newer than the latest state 10"),
        (2**64 - 1, 10, 0, "newer than the latest state 10"),
        (4, 10, 0, "stale command: answers state 4, 6 cycles old"),
        (7, 10, 8, "older than the command in force"),
    ],
)
def test_a_command_must_answer_a_recent_state(state_seq, latest, in_force, reason):
    assert reason in command_problem(command(state_seq), latest, 5, in_force)
    assert reason in command_problem(command(state_seq, hold=True), latest, 5, in_force)


@pytest.mark.parametrize(("latest", "in_force"), [(10, 0), (15, 10), (10, 10)])
def test_fresh_commands_pass(latest, in_force):
    assert command_problem(command(10), latest, 5, in_force) is None


def test_a_fresh_hold_request_needs_no_valid_motion():
    msg = pb.JointCommand(state_seq=10, velocity=pb.VelocityCommand(u=[float("nan")]), hold=True)
    assert command_problem(msg, 10, 5) is None


@pytest.mark.parametrize(
    ("u", "q_d", "reason"),
    [
        ([0.0] * 6, [0.0] * 7, "6 velocities and 7 positions, expected 7 each"),
        ([0.0] * 7, [], "7 velocities and 0 positions"),
        ([0.0] * 6 + [float("nan")], [0.0] * 7, "NaN or inf"),
        ([0.0] * 7, [float("-inf")] + [0.0] * 6, "NaN or inf"),
    ],
)
def test_malformed_commands_are_refused(u, q_d, reason):
    msg = pb.JointCommand(state_seq=10, velocity=pb.VelocityCommand(u=u, q_d=q_d))
    assert reason in command_problem(msg, 10, 5)
