"""The scenario player's simulation clock follows the simulator's joint states and no forged one."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from esb_robots import scenario
from esb_runtime.msgs import esb_pb2 as pb
from esb_supervisor import player as player_mod
from esb_supervisor.player import CYCLE_S, REBASELINE_STATES, ScenarioPlayer, SimClock

FORGED = 1e12


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def stream(clock: SimClock, wall: FakeClock, seqs: range, t0: float = 0.0) -> list[float | None]:
    """Feeds states seq, stamp (seq - first) x period + t0, one period of wall time apart."""
    out = []
    for seq in seqs:
        wall.now += CYCLE_S
        out.append(clock.accept(seq, t0 + (seq - seqs[0]) * CYCLE_S))
    return out


def following(n: int = 30) -> tuple[SimClock, FakeClock]:
    wall = FakeClock()
    clock = SimClock(clock=wall)
    got = stream(clock, wall, range(1, n + 1))
    assert got[: REBASELINE_STATES - 1] == [None] * (REBASELINE_STATES - 1)  # the first baseline takes K states
    assert got[-1] == pytest.approx((n - 1) * CYCLE_S)
    return clock, wall


def test_normal_stream_is_followed_with_gaps():
    clock, wall = following()
    wall.now += 0.05
    assert clock.accept(40, 39 * CYCLE_S) == pytest.approx(39 * CYCLE_S)  # states missed between polls
    assert clock.accept(41, 40 * CYCLE_S) == pytest.approx(40 * CYCLE_S)
    assert clock.accept(41, 40 * CYCLE_S) is None  # the same state again
    assert clock.ignored == 0 and clock.restarts == 0


def test_forged_state_in_the_middle_is_ignored():
    clock, _wall = following()
    t = clock.time
    assert clock.accept(1, FORGED) is None
    assert clock.accept(31, FORGED) is None  # the next seq, but not the next stamp
    assert clock.time == t
    assert clock.accept(31, 30 * CYCLE_S) == pytest.approx(30 * CYCLE_S)
    assert clock.ignored == 2


def test_twenty_forged_states_with_the_same_seq_are_ignored():
    clock, wall = following()
    for _ in range(20):
        wall.now += 0.01
        assert clock.accept(1, FORGED) is None
    assert clock.time == pytest.approx(29 * CYCLE_S)
    assert clock.accept(31, 30 * CYCLE_S) == pytest.approx(30 * CYCLE_S)
    assert clock.ignored == 20 and clock.restarts == 0


def test_consistent_forged_run_far_ahead_is_ignored():
    clock, wall = following()
    got = stream(clock, wall, range(10**6, 10**6 + 3 * REBASELINE_STATES), t0=FORGED)
    assert got == [None] * len(got)
    assert clock.time == pytest.approx(29 * CYCLE_S)


def test_consistent_jump_ahead_is_bounded():
    clock, wall = following()
    wall.now += 0.005
    assert clock.accept(30 + 10_000, 29 * CYCLE_S + 10_000 * CYCLE_S) is None  # 30 s in one 5 ms poll
    assert clock.time == pytest.approx(29 * CYCLE_S)


def test_restarted_simulator_is_followed_after_k_states():
    clock, wall = following(400)
    got = stream(clock, wall, range(1, 2 * REBASELINE_STATES))
    assert got[: REBASELINE_STATES - 1] == [None] * (REBASELINE_STATES - 1)
    assert got[REBASELINE_STATES - 1] == pytest.approx((REBASELINE_STATES - 1) * CYCLE_S)
    assert got[-1] == pytest.approx((2 * REBASELINE_STATES - 2) * CYCLE_S)
    assert clock.restarts == 1 and clock.ignored == 0


class FakeSubscriber:
    def __init__(self) -> None:
        self.samples: list[bytes] = []

    def try_recv(self):
        return SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: self.samples.pop(0))) if self.samples else None

    def undeclare(self) -> None:
        pass


def test_player_ignores_a_forged_state(monkeypatch):
    sub = FakeSubscriber()
    session = SimpleNamespace(declare_subscriber=lambda key, handler: sub)
    applied = []
    monkeypatch.setattr(
        player_mod.client, "request", lambda session, key, command, arg: applied.append(arg) or pb.Reply(ok=True)
    )
    lines: list[str] = []
    p = ScenarioPlayer(session, "iiwa", scenario.load("paper"), emit=lines.append)
    for seq in range(1, 31):
        sub.samples.append(pb.JointState(header=pb.Header(seq=seq, stamp=(seq - 1) * CYCLE_S)).SerializeToString())
        assert not p.step()
    assert applied == ["empty"]
    for _ in range(20):
        sub.samples.append(pb.JointState(header=pb.Header(seq=1, stamp=FORGED)).SerializeToString())
        assert not p.step()  # not the end of the scenario
    assert p.sim_time == pytest.approx(29 * CYCLE_S)
    assert applied == ["empty"]


def test_player_ahead_sends_the_timeline_with_effective_times_and_then_only_reports(monkeypatch):
    sub = FakeSubscriber()
    session = SimpleNamespace(declare_subscriber=lambda key, handler: sub)
    sent = []
    monkeypatch.setattr(
        player_mod.client,
        "request",
        lambda session, key, command, arg: sent.append((command, arg)) or pb.Reply(ok=True),
    )
    lines: list[str] = []
    p = ScenarioPlayer(session, "iiwa", scenario.load("paper_short"), until=10, emit=lines.append, ahead=True)
    p.schedule_timeline()
    assert [(c, json.loads(a)) for c, a in sent] == [
        ("stack.set", {"stack": "empty", "at": 0}),
        ("stack.set", {"stack": "p1 < v", "at": 1}),
        ("stack.set", {"stack": "p1 < z3 < v", "at": 9}),
    ]  # 17 s and later are past until
    sent.clear()
    for seq in range(1, 400):
        sub.samples.append(pb.JointState(header=pb.Header(seq=seq, stamp=(seq - 1) * CYCLE_S)).SerializeToString())
        p.step()
    assert sent == [] and any("stack 'p1 < v': applied (scheduled at 1 s)" in line for line in lines)
    p.schedule_timeline(after=1.0)  # a restarted controller: only what is still to come
    assert [json.loads(a)["at"] for _, a in sent] == [9]
