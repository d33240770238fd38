"""Cycle statistics of the 3 ms loop from a log's joint states and joint commands.

Period and lateness come from the publisher wall clock of each JointState (its attachment);
a state misses its deadline when no command answering it (JointCommand.state_seq) was published
within one period; a watchdog hold is a JointState.holding transition from false to true. The robot's
own view comes from each JointState's command_state_seq / command_latency_us: the round trip of the
command it applied, and whether state N + 1 applied the answer to state N.

The hold at stop is apart from the holds during the run: `esb up` stops the controller first, so a
recording that goes on to the simulator's stop ends in a hold. It is the last hold when it lasts to the
end of the log and no command answered a state from its start on (the controller had stopped for good).
Likewise the deadlines: the states after the last one a command answered (the controller had stopped) are
counted apart (missed_at_stop), not as deadlines the run missed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NOMINAL_PERIOD_S = 0.003


@dataclass(frozen=True)
class StateSample:
    t: float  # receive time since the start of the log [s]
    seq: int
    stamp: float  # simulation time [s]
    publish_ns: int
    holding: bool
    hold_reason: str
    command_state_seq: int = 0  # the state the applied command answered (0: none arrived)
    command_latency_us: float = 0.0  # that command's round trip, as the simulator saw it


@dataclass(frozen=True)
class Hold:
    t: float  # since the start of the log [s]
    reason: str
    duration_s: float | None  # None when still holding at the end of the log
    sim_t: float = 0.0  # simulation time of its first state [s]: a scenario's end is on this clock


@dataclass
class CycleStats:
    states: int
    period_median_ms: float
    period_p99_ms: float
    period_max_ms: float
    sim_period_ms: float
    lateness_p99_ms: float  # wall period beyond the nominal period
    lateness_max_ms: float
    late_cycles: int  # wall period > 1.5 nominal periods
    lost_states: int  # gaps in JointState.header.seq
    answered: int  # states with a command answering them
    response_median_ms: float | None  # state published -> command published
    response_p99_ms: float | None
    missed_deadlines: int  # states up to the last answered one with no answer within one nominal period
    robot_round_trip_median_ms: float | None = None  # JointState.command_latency_us
    robot_round_trip_p99_ms: float | None = None
    not_applied_next_cycle: int = 0  # states N whose answer state N + 1 did not apply
    holds: list[Hold] = field(default_factory=list)  # during the run
    stop_hold: Hold | None = None  # the hold at stop (module docstring), None when the log has none
    missed_at_stop: int = 0  # states after the last answered one (the controller had stopped)
    missed_deadlines_percent: float = 0.0  # of the states up to the last answered one [%]


def _holds(states: list[StateSample]) -> list[tuple[Hold, int]]:
    holds: list[tuple[Hold, int]] = []
    start: StateSample | None = None
    was_holding = False
    for s in states:
        if s.holding and not was_holding:
            start = s
        elif was_holding and not s.holding and start is not None:
            holds.append((Hold(start.t, start.hold_reason, s.t - start.t, start.stamp), start.seq))
            start = None
        was_holding = s.holding
    if start is not None:
        holds.append((Hold(start.t, start.hold_reason, None, start.stamp), start.seq))
    return holds


def _split_stop_hold(holds: list[tuple[Hold, int]], answers_ns: dict[int, int]) -> tuple[list[Hold], Hold | None]:
    """(the holds during the run, the hold at stop or None) of (hold, seq of its first state): see the module
    docstring."""
    run = [hold for hold, _ in holds]
    if holds and holds[-1][0].duration_s is None and max(answers_ns, default=0) < holds[-1][1]:
        return run[:-1], run[-1]
    return run, None


def cycle_stats(
    states: list[StateSample], answers_ns: dict[int, int], period_s: float = NOMINAL_PERIOD_S
) -> CycleStats | None:
    """``answers_ns``: state seq -> publish time of the first command answering it."""
    if len(states) < 2:
        return None
    states = sorted(states, key=lambda s: s.seq)
    publish_ns = np.array([s.publish_ns for s in states], dtype=np.int64)
    wall = np.diff(publish_ns) / 1e6
    sim = np.diff(np.array([s.stamp for s in states])) * 1e3
    late = np.maximum(wall - period_s * 1e3, 0.0)
    responses = np.array([(answers_ns[s.seq] - s.publish_ns) / 1e6 for s in states if s.seq in answers_ns])
    last_answered = max((s.seq for s in states if s.seq in answers_ns), default=0)
    # a log with no answer at all is a run the controller never served, not a stop
    run = [s for s in states if s.seq <= last_answered] if last_answered else states
    missed = sum(1 for s in run if s.seq not in answers_ns or answers_ns[s.seq] - s.publish_ns > period_s * 1e9)
    seqs = np.array([s.seq for s in states], dtype=np.int64)
    by_seq = {s.seq: s for s in states}
    round_trips = np.array([s.command_latency_us / 1e3 for s in states if s.command_state_seq])
    judged = [q for q in by_seq if q + 1 in by_seq and (q <= last_answered or not last_answered)]
    reported = bool(len(round_trips))  # logs from before these fields carry none
    run_holds, stop_hold = _split_stop_hold(_holds(states), answers_ns)
    return CycleStats(
        states=len(states),
        period_median_ms=float(np.median(wall)),
        period_p99_ms=float(np.percentile(wall, 99)),
        period_max_ms=float(wall.max()),
        sim_period_ms=float(np.median(sim)),
        lateness_p99_ms=float(np.percentile(late, 99)),
        lateness_max_ms=float(late.max()),
        late_cycles=int(np.sum(wall > 1.5 * period_s * 1e3)),
        lost_states=int(np.sum(np.maximum(np.diff(seqs) - 1, 0))),
        answered=len(responses),
        response_median_ms=float(np.median(responses)) if len(responses) else None,
        response_p99_ms=float(np.percentile(responses, 99)) if len(responses) else None,
        missed_deadlines=missed,
        robot_round_trip_median_ms=float(np.median(round_trips)) if reported else None,
        robot_round_trip_p99_ms=float(np.percentile(round_trips, 99)) if reported else None,
        not_applied_next_cycle=sum(1 for q in judged if by_seq[q + 1].command_state_seq != q) if reported else 0,
        holds=run_holds,
        stop_hold=stop_hold,
        missed_at_stop=len(states) - len(run),
        missed_deadlines_percent=100.0 * missed / len(run) if run else 0.0,
    )
