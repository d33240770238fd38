"""Plays a scenario against a running system: adds its tasks, then sets each stack on simulation time.

Two ways to set the stacks. Ahead (`esb up`, ScenarioPlayer(ahead=True)): schedule_timeline() sends every
stack change at once with its effective time (stack.set {"stack": ..., "at": t}), and the controller applies
each at the first cycle at or after t, wherever and whenever the request arrived: in lockstep, with the
tasks and the timeline sent before the simulator's first state, a run is bit for bit repeatable. Polling (the
default, `esb scenario run` against any controller): each change is sent when simulation time passes it,
so where it lands depends on the wall-clock timing of the request.

Simulation time is the header stamp of the latest joint_state, so a scenario follows the simulator
whether it runs in real time or in lockstep with the controller. Any session may publish on that key, so
a state's clock is taken only when it follows the stream the player has been following (SimClock): one
forged state (stamp 1e12, say) must not apply every remaining stack change at once and end `esb up`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

import zenoh

from esb_robots.scenario import EMPTY_STACK, Scenario, StackChange, TimelineCursor
from esb_runtime import client, decode, topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.session import latest_value_subscriber
from esb_runtime.topics import CYCLE_S

STALL_WARNING_S = 5.0
REBASELINE_STATES = 20  # consistent states that make a new baseline (a restarted simulator)
STAMP_SLACK_S = 1e-4  # [s] absolute slack on a stamp's advance, beyond half a period per cycle
MAX_STEP_S = 0.03  # [s] simulation time may always advance this much per accepted state (10 cycles) ...
MAX_RATE = 20.0  # ... plus this many times the wall time since the last one (lockstep runs faster than real time)
IGNORED_REPORT_S = 1.0  # [s] after the first ignored state, the count is reported once


class SimClock:
    """Simulation time from (header.seq, header.stamp) of joint states, taking only plausible ones.

    A state is plausible against the baseline (the last accepted state) when its seq is greater and its
    stamp advanced by (seq difference) x period, within half a period per cycle plus STAMP_SLACK_S, and by
    no more than MAX_STEP_S + MAX_RATE x the wall time since the baseline. Other states are ignored unless
    REBASELINE_STATES of them in a row are consistent with each other (a restarted simulator, counting
    again from seq 1 and stamp 0, or the first states seen): that run becomes the new baseline, if it
    does not move simulation time forward beyond the same bound.
    """

    def __init__(
        self,
        period_s: float = CYCLE_S,
        rebaseline_states: int = REBASELINE_STATES,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.period_s = period_s
        self.rebaseline_states = rebaseline_states
        self.ignored = 0  # implausible states (forged or out of order)
        self.restarts = 0  # new baselines after the first
        self._clock = clock
        self._last: tuple[int, float] | None = None  # (seq, stamp) of the baseline
        self._last_wall = 0.0
        self._run: list[tuple[int, float]] = []  # consecutive consistent states that do not follow the baseline

    @property
    def time(self) -> float | None:
        return None if self._last is None else self._last[1]

    def _follows(self, prev: tuple[int, float], seq: int, stamp: float) -> bool:
        cycles = seq - prev[0]
        if cycles <= 0:
            return False
        advance = stamp - prev[1]
        return abs(advance - cycles * self.period_s) <= 0.5 * self.period_s * cycles + STAMP_SLACK_S

    def _within_bound(self, stamp: float, now: float) -> bool:
        assert self._last is not None
        return stamp - self._last[1] <= MAX_STEP_S + MAX_RATE * max(now - self._last_wall, 0.0)

    def accept(self, seq: int, stamp: float) -> float | None:
        """The simulation time this state sets, or None when it is ignored (or still only a candidate)."""
        now = self._clock()
        if self._last is not None and (seq, stamp) == self._last:
            return None  # the same state again: nothing new, nothing wrong
        if self._last is not None and self._follows(self._last, seq, stamp) and self._within_bound(stamp, now):
            self._take(seq, stamp, now)
            return stamp
        if self._run and self._follows(self._run[-1], seq, stamp):
            self._run.append((seq, stamp))
        else:
            self._drop_run()
            self._run = [(seq, stamp)]
        if len(self._run) >= self.rebaseline_states:
            if self._last is None or stamp < self._last[1] or self._within_bound(stamp, now):
                self.restarts += self._last is not None
                self._run = []
                self._take(seq, stamp, now)
                return stamp
            self._drop_run()  # a consistent run that would jump ahead: forged, not a restart
        return None

    def _take(self, seq: int, stamp: float, now: float) -> None:
        self._drop_run()
        self._last, self._last_wall = (seq, stamp), now

    def _drop_run(self) -> None:
        if self._last is not None:  # before the first baseline nothing is being followed, nothing ignored
            self.ignored += len(self._run)
        self._run = []


def task_names(listing: Any) -> set[str]:
    """Names in a task.list result: a list of names or of specs, or a mapping keyed by name."""
    if isinstance(listing, dict):
        listing = listing.get("tasks", listing)
    if isinstance(listing, dict):
        return set(listing)
    if isinstance(listing, list):
        return {item["name"] if isinstance(item, dict) else str(item) for item in listing}
    return set()


class ScenarioPlayer:
    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        scenario: Scenario,
        until: float | None = None,
        emit: Callable[[str], None] = print,
        ahead: bool = False,
    ) -> None:
        self.scenario = scenario
        self.ahead = ahead  # the timeline is sent ahead (schedule_timeline); step() only reports it
        self.until = scenario.until if until is None else until
        self.rejected: list[StackChange] = []
        self.sim_time: float | None = None
        self.dropped_messages = 0
        self._session = session
        self._key = topics.controller_request_key(robot)
        self._state_key = topics.JOINT_STATE.key(robot)
        self._state = latest_value_subscriber(session, self._state_key)
        self._cursor = TimelineCursor(scenario.timeline)
        self._emit = emit
        self._last_state = time.monotonic()
        self._warned = False
        self.clock = SimClock()
        self._first_ignored: float | None = None  # time.monotonic() when a state was first ignored
        self._ignored_reported = False

    def close(self) -> None:
        self._state.undeclare()

    def install_obstacles(self) -> None:
        """Adds the scenario's obstacles (before its tasks, which name them); one the controller holds already
        (its start-up world, or an earlier run's) is moved to the scenario's spec."""
        if not self.scenario.obstacles:
            return
        listing = client.command(self._session, self._key, "obstacle.list")
        present = {o["name"] for o in listing.get("obstacles", [])} if isinstance(listing, dict) else set()
        for spec in self.scenario.obstacles:
            command = "obstacle.move" if spec["name"] in present else "obstacle.add"
            client.command(self._session, self._key, command, json.dumps(spec))
        self._emit(f"obstacles: {', '.join(o['name'] for o in self.scenario.obstacles)}")

    def install_tasks(self) -> None:
        """Adds the scenario's obstacles, then its tasks, replacing same-named ones left by an earlier run. Tasks
        the controller holds as fixed (its start-up safety configuration, `esb_controller --safety`) are left as
        they are."""
        self.install_obstacles()
        listing = client.command(self._session, self._key, "task.list")
        fixed = set(listing.get("fixed", [])) if isinstance(listing, dict) else set()
        present = task_names(listing)
        specs = [t for t in self.scenario.all_tasks if t["name"] not in fixed]
        clashes = [t["name"] for t in specs if t["name"] in present]
        if clashes:
            client.command(self._session, self._key, "stack.set", EMPTY_STACK)
            for name in clashes:
                client.command(self._session, self._key, "task.remove", name)
            self._emit(f"replaced task(s) from an earlier run: {', '.join(clashes)}")
        for spec in specs:
            client.command(self._session, self._key, "task.add", json.dumps(spec))
        kept = [t["name"] for t in self.scenario.all_tasks if t["name"] in fixed]
        self._emit(
            f"added {len(specs)} task(s): {', '.join(t['name'] for t in specs)}"
            + (f"; fixed at controller start-up: {', '.join(kept)}" if kept else "")
        )

    def schedule_timeline(self, after: float | None = None) -> None:
        """Sends the stack changes up to `until` (those later than `after` [s], all by default) with their
        effective times; the controller applies each by the first cycle at or after its time."""
        for change in self.scenario.timeline:
            if change.time > self.until or (after is not None and change.time <= after):
                continue
            argument = json.dumps({"stack": change.stack, "at": change.time})
            reply: pb.Reply = client.request(self._session, self._key, "stack.set", argument)
            if not reply.ok:
                self.rejected.append(change)
                self._emit(f"stack {change.stack!r} at {change.time:g} s: REJECTED: {reply.error or 'no reason given'}")

    def _poll_time(self) -> None:
        sample = self._state.try_recv()
        if sample is None:
            if not self._warned and time.monotonic() - self._last_state > STALL_WARNING_S:
                self._emit(f"waiting for {self._state_key} (is the simulator running?)")
                self._warned = True
            return
        try:
            state = decode.receive(topics.JOINT_STATE, sample.payload.to_bytes())
        except topics.DecodeError:
            self.dropped_messages += 1
            return
        self._last_state, self._warned = time.monotonic(), False
        restarts = self.clock.restarts
        stamp = self.clock.accept(state.header.seq, state.header.stamp)
        if stamp is not None:
            self.sim_time = stamp
            if self.clock.restarts > restarts:
                self._emit(f"simulation clock restarted at t={stamp:.3f} s")
        self._report_ignored()

    def _report_ignored(self) -> None:
        if self._ignored_reported or not self.clock.ignored:
            return
        now = time.monotonic()
        if self._first_ignored is None:
            self._first_ignored = now
        elif now - self._first_ignored >= IGNORED_REPORT_S:
            self._emit(
                f"ignored {self.clock.ignored} joint states whose clock did not follow the simulator's "
                "(forged or out of order)"
            )
            self._ignored_reported = True

    def _apply(self, change: StackChange) -> None:
        if self.ahead:  # sent by schedule_timeline: the controller applied it by the cycle at change.time
            if change not in self.rejected:
                self._emit(
                    f"t={self.sim_time:7.3f} s  stack {change.stack!r}: applied (scheduled at {change.time:g} s)"
                )
            return
        reply: pb.Reply = client.request(self._session, self._key, "stack.set", change.stack)
        at = f"t={self.sim_time:7.3f} s (due {change.time:g} s)"
        if reply.ok:
            self._emit(f"{at}  stack {change.stack!r}: applied")
        else:
            self.rejected.append(change)
            self._emit(f"{at}  stack {change.stack!r}: REJECTED: {reply.error or 'no reason given'}")

    def step(self) -> bool:
        """Applies the changes that have come due; True once simulation time reaches the end."""
        self._poll_time()
        if self.sim_time is None:
            return False
        for change in self._cursor.due(self.sim_time):
            self._apply(change)
        return self.sim_time >= self.until

    def run(self, poll_s: float = 0.005) -> None:
        while not self.step():
            time.sleep(poll_s)
        self._emit(f"t={self.sim_time:7.3f} s  scenario {self.scenario.name!r} finished (until {self.until:g} s)")
