"""The FRI torque law and the watchdog state machine, on their own."""

import numpy as np
import pytest

from esb_runtime.fri import FriGains, fri_torque
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.watchdog import Watchdog, WatchdogState

Q0 = np.linspace(-0.3, 0.3, 7)


def command(state_seq: int, u=0.1, q=0.2, seq: int = 1, hold: bool = False, n: int = 7) -> pb.JointCommand:
    msg = pb.JointCommand(state_seq=state_seq, velocity=pb.VelocityCommand(u=[u] * n, q_d=[q] * n), hold=hold)
    msg.header.seq = seq
    return msg


def test_fri_torque_is_eq_55_plus_gravity_clipped():
    limits = np.full(7, 50.0)
    u, qd, q, qdot, g = (np.full(7, v) for v in (0.1, 0.3, 0.2, 0.05, 2.0))
    tau = fri_torque(u, qd, q, qdot, g, limits)
    np.testing.assert_allclose(tau, 100 * 0.05 + 36 * 0.1 + 2.0)
    big = fri_torque(u + 10, qd, q, qdot, g, limits)
    np.testing.assert_allclose(big, limits)
    np.testing.assert_allclose(fri_torque(-u - 10, qd, q, qdot, g, limits), -limits)
    np.testing.assert_allclose(fri_torque(u, qd, q, qdot, g, limits, FriGains(k_u=0, k_q=0)), g)


def test_waiting_holds_start_until_a_fresh_command_then_runs():
    wd = Watchdog(Q0)
    for cycle in range(1, 20):  # no controller yet: not a fault
        sp = wd.step(cycle, Q0 + 0.01, None)
        assert wd.state is WatchdogState.WAITING
        np.testing.assert_allclose(sp.q_d, Q0)
        np.testing.assert_allclose(sp.u, 0)
    sp = wd.step(20, Q0, command(20, seq=7))
    assert wd.state is WatchdogState.RUNNING and wd.last_command_seq == 7
    np.testing.assert_allclose(sp.u, 0.1)
    np.testing.assert_allclose(sp.q_d, 0.2)


def test_waiting_with_every_command_stale_holds_and_says_why():
    """A controller too far away (a 20 ms link each way): every command answers a state 14 cycles old. The robot
    must not wait silently: it holds, the reason naming the rejection; fresh commands then run it."""
    wd = Watchdog(Q0, timeout_cycles=5)
    for cycle in range(20, 24):  # fewer than N rejected commands: still waiting (a stray message is no fault)
        wd.step(cycle, Q0, command(cycle - 14))
        assert wd.state is WatchdogState.WAITING
    wd.step(24, Q0, command(10))
    assert wd.state is WatchdogState.WAITING  # N rejected, but only 4 cycles since the first
    wd.step(25, Q0, command(11))
    assert wd.holding and wd.holds == 1
    assert wd.hold_reason == "6 commands, all rejected, the last: stale command: answers state 11, 14 cycles old"
    wd.step(26, Q0, command(26))
    assert wd.state is WatchdogState.RUNNING


def test_a_few_stray_commands_while_waiting_do_not_hold():
    wd = Watchdog(Q0, timeout_cycles=5)
    wd.step(1, Q0, command(0))  # answers no state
    for cycle in range(2, 40):
        wd.step(cycle, Q0, command(cycle + 5) if cycle % 10 == 0 else None)  # now and then one newer than any
    assert wd.state is WatchdogState.WAITING and wd.rejected_commands == 4 and wd.holds == 0


def test_no_fresh_command_for_n_cycles_holds_measured_position():
    wd = Watchdog(Q0, timeout_cycles=5)
    wd.step(10, Q0, command(10))
    for cycle in range(11, 15):  # the last command is used for fewer than N cycles after the state it answered
        assert wd.step(cycle, Q0, None).u[0] == 0.1
    q_now = Q0 + 0.05
    sp = wd.step(15, q_now, None)  # N cycles (N x 3 ms) without a fresh command
    assert wd.holding and "no fresh command" in wd.hold_reason and wd.holds == 1
    np.testing.assert_allclose(sp.q_d, q_now)
    np.testing.assert_allclose(sp.u, 0)


@pytest.mark.parametrize(
    ("cmd", "reason"),
    [
        (command(4), "stale"),
        (command(11), "newer than the latest state"),
        (command(2**63), "newer than the latest state"),
        (command(0), "answers no state"),
        (command(8), "older than the command in force"),
        (command(10, u=float("nan")), "NaN"),
        (command(10, q=float("inf")), "NaN or inf"),
        (command(10, n=6), "expected 7"),
        (command(10, q=2.6), "q_d beyond the robot's limit: joint2 2.600 rad (limit ±2.094), joint4"),
        (command(10, u=3.0), "u beyond the robot's limit: joint1 3.000 rad/s (limit ±1.710)"),
        (command(4, hold=True), "stale"),  # a hold request must answer a recent state too
    ],
)
def test_bad_commands_are_rejected_and_dropped_and_the_command_in_force_stays(cmd, reason):
    wd = Watchdog(Q0, timeout_cycles=5)
    wd.step(9, Q0, command(9, u=0.05, q=0.1, seq=3))
    sp = wd.step(10, Q0 + 0.1, cmd)
    assert wd.state is WatchdogState.RUNNING and not wd.holding and wd.hold_reason == ""
    assert wd.rejected_commands == 1 and reason in wd.last_rejection and wd.last_command_seq == 3
    assert reason in wd.status_message
    np.testing.assert_allclose(sp.u, 0.05)  # never applied: the good command before it is still in force
    np.testing.assert_allclose(sp.q_d, 0.1)


def test_controller_hold_request_holds_without_rejecting():
    wd = Watchdog(Q0)
    msg = command(3, hold=True)
    msg.reason = "QP infeasible"
    wd.step(3, Q0, msg)
    assert wd.holding and "QP infeasible" in wd.hold_reason and wd.rejected_commands == 0


def test_operator_hold_ends_only_on_rearm_and_then_the_next_fresh_command_takes_over():
    wd = Watchdog(Q0)
    wd.step(1, Q0, command(1))
    wd.hold(Q0 + 0.2, "operator hold: requested")
    assert wd.holding and wd.state is WatchdogState.OPERATOR_HOLD
    for cycle in range(2, 10):  # fresh, valid commands do not end an operator's hold
        sp = wd.step(cycle, Q0, command(cycle, seq=cycle))
        assert wd.state is WatchdogState.OPERATOR_HOLD
        np.testing.assert_allclose(sp.q_d, Q0 + 0.2)
    assert wd.ignored_commands == 8 and wd.rejected_commands == 0
    assert wd.rearm() == "operator hold: requested"
    assert wd.state is WatchdogState.WAITING and wd.hold_reason == ""
    np.testing.assert_allclose(wd.step(10, Q0, None).q_d, Q0 + 0.2)  # still holding in place
    sp = wd.step(11, Q0, command(11, u=0.3, seq=11))
    assert wd.state is WatchdogState.RUNNING and wd.last_command_seq == 11
    np.testing.assert_allclose(sp.u, 0.3)
    assert wd.rearm() == "" and wd.state is WatchdogState.RUNNING  # nothing to re-arm while running


def test_operator_hold():
    wd = Watchdog(Q0)
    wd.step(1, Q0, command(1))
    wd.hold(Q0 + 0.3, "operator hold")
    assert wd.holding and wd.hold_reason == "operator hold"
    np.testing.assert_allclose(wd.step(2, Q0, command(2)).q_d, Q0 + 0.3)
    for cycle in range(3, 30):  # no timeout, no command and no hold request ends it
        wd.step(cycle, Q0, command(cycle, hold=cycle % 2 == 0) if cycle < 20 else None)
    assert wd.state is WatchdogState.OPERATOR_HOLD and wd.holds == 1


def test_watchdog_hold_clears_itself_when_fresh_good_commands_come():
    wd = Watchdog(Q0, timeout_cycles=3)
    wd.step(1, Q0, command(1))
    for cycle in range(2, 6):
        wd.step(cycle, Q0 + 0.05, None)
    assert wd.state is WatchdogState.HOLDING and "no fresh command" in wd.hold_reason
    np.testing.assert_allclose(wd.setpoint.q_d, Q0 + 0.05)
    sp = wd.step(6, Q0, command(6, u=0.2, q=0.3, seq=6))  # no re-arm: the good command takes over
    assert wd.state is WatchdogState.RUNNING and not wd.holding and wd.hold_reason == ""
    np.testing.assert_allclose(sp.u, 0.2)
    np.testing.assert_allclose(sp.q_d, 0.3)
    assert wd.holds == 1


def test_rejected_commands_lead_at_most_to_the_watchdog_hold_which_says_why_and_clears_itself():
    wd = Watchdog(Q0, timeout_cycles=3)
    wd.step(1, Q0, command(1))
    for cycle in range(2, 10):  # every state answered, every answer refused
        bad = command(cycle, seq=cycle)
        bad.velocity.q_d[1] = 2.6
        wd.step(cycle, Q0, bad)
        assert wd.holding == (cycle >= 4)  # the good command answered state 1: in force for cycles 2 and 3
    assert wd.rejected_commands == 8 and wd.holds == 1
    assert wd.hold_reason.startswith("no fresh command for 3 cycles")  # the controller re-syncs on this
    assert "rejected" in wd.hold_reason and "joint2 2.600 rad (limit ±2.094)" in wd.hold_reason
    wd.step(10, Q0, command(10, seq=10))
    assert wd.state is WatchdogState.RUNNING and wd.rejected_commands == 8


def test_controller_hold_request_lasts_while_it_keeps_asking_and_ends_with_its_first_good_command():
    wd = Watchdog(Q0)
    wd.step(1, Q0, command(1, seq=1))
    for cycle in range(2, 40):  # longer than the watchdog: it keeps asking, so it keeps holding
        msg = command(cycle, seq=cycle, hold=True, n=0)  # a hold request needs no u or q_d
        msg.reason = "non-finite joint state"
        sp = wd.step(cycle, Q0 + 0.01 * (cycle > 2), msg)
        assert wd.state is WatchdogState.HOLDING and "non-finite joint state" in wd.hold_reason
        np.testing.assert_allclose(sp.q_d, Q0)  # the position when the hold engaged
        np.testing.assert_allclose(sp.u, 0)
    assert wd.holds == 1 and wd.rejected_commands == 0 and wd.last_command_seq == 39
    sp = wd.step(40, Q0, command(40, seq=40, u=0.1))
    assert wd.state is WatchdogState.RUNNING and not wd.holding  # no re-arm needed
    np.testing.assert_allclose(sp.u, 0.1)


def test_hold_requests_that_stop_leave_the_robot_holding_until_a_good_command():
    wd = Watchdog(Q0, timeout_cycles=3)
    wd.step(1, Q0, command(1))
    wd.step(2, Q0, command(2, hold=True))
    for cycle in range(3, 20):
        wd.step(cycle, Q0, None)
        assert wd.state is WatchdogState.HOLDING
    wd.step(20, Q0, command(20))
    assert wd.state is WatchdogState.RUNNING


@pytest.mark.parametrize("kind", ["nan", "wrong_length", "future", "stale", "beyond_limit", "too_fast", "hold"])
def test_a_single_bad_message_among_good_ones_never_needs_an_operator(kind):
    wd = Watchdog(Q0, timeout_cycles=5)
    held = []
    for cycle in range(1, 40):
        msg = command(cycle, seq=cycle)
        if cycle == 20:
            msg = {
                "nan": command(cycle, u=float("nan")),
                "wrong_length": command(cycle, n=6),
                "future": command(2**63),
                "stale": command(cycle - 10),
                "beyond_limit": command(cycle, q=2.6),
                "too_fast": command(cycle, u=3.0),
                "hold": command(cycle, hold=True),
            }[kind]
        wd.step(cycle, Q0, msg)
        held.append(wd.holding)
    assert held == [cycle == 20 and kind == "hold" for cycle in range(1, 40)]
    assert wd.state is WatchdogState.RUNNING and wd.rejected_commands == (0 if kind == "hold" else 1)


def test_operator_hold_during_a_watchdog_hold_keeps_its_position_and_latches():
    wd = Watchdog(Q0, timeout_cycles=2)
    wd.step(1, Q0, command(1))
    for cycle in range(2, 5):
        wd.step(cycle, Q0 + 0.1, None)
    assert wd.state is WatchdogState.HOLDING
    wd.hold(Q0 + 0.2, "operator hold: requested")
    assert wd.state is WatchdogState.OPERATOR_HOLD and wd.holds == 1
    np.testing.assert_allclose(wd.setpoint.q_d, Q0 + 0.1)
    wd.step(5, Q0, command(5))
    assert wd.state is WatchdogState.OPERATOR_HOLD
