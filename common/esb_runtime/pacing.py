"""When a robot's next cycle may run: the realtime clock or the lockstep handshake (same loop, two waits; the
service's clock, esb_runtime.clock, gives it the one of its run).

wait() returns the newest command received (or None) once the cycle is due, plus whether the
cycle missed its deadline and how late it started.
* Realtime: cycles start every 3 ms of wall time; a cycle starting more than a period late is a
  deadline miss, and the schedule restarts from now rather than bursting to catch up.
* Lockstep: a cycle starts as soon as the command answering the latest state arrives; after
  `timeout_s` of wall time without it the cycle counts as missed and runs anyway, so the watchdog
  still trips and a dead controller cannot deadlock the simulation. It polls yielding the CPU for the
  first `spin_s` (a controller's answer normally comes within it: a sleep would wake up later than the
  answer, bench/lockstep.py), then sleeping between polls.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from esb_runtime.msgs import esb_pb2 as pb

Poll = Callable[[], pb.JointCommand | None]  # newest command since the last poll, never blocks


@dataclass(frozen=True)
class Wake:
    command: pb.JointCommand | None
    missed: bool
    lateness_s: float


class Pacer(Protocol):
    """What a cycle loop waits on: start() once the first state is out, then wait() before each cycle."""

    def start(self) -> None: ...

    def wait(self, poll: Poll, state_seq: int) -> Wake: ...


class RealtimePacer:
    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._next = time.perf_counter() + period_s

    def start(self) -> None:
        """The schedule starts now (the first state's publication): the next cycle is due a period later,
        not at once because setting up took longer than a period (two states at once, the first one
        overwritten before the controller could answer it)."""
        self._next = time.perf_counter() + self.period_s

    def wait(self, poll: Poll, state_seq: int) -> Wake:
        delay = self._next - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        now = time.perf_counter()
        lateness = now - self._next
        missed = lateness > self.period_s
        self._next = now + self.period_s if missed else self._next + self.period_s
        return Wake(poll(), missed, max(lateness, 0.0))


class LockstepPacer:
    def __init__(self, timeout_s: float, poll_interval_s: float = 50e-6, spin_s: float = 2e-3) -> None:
        self.timeout_s = timeout_s
        self.poll_interval_s = poll_interval_s
        self.spin_s = spin_s

    def start(self) -> None:
        """Nothing to do: every cycle waits for the answer to the state before it."""

    def wait(self, poll: Poll, state_seq: int) -> Wake:
        start = time.perf_counter()
        latest = None
        while True:
            latest = poll() or latest
            if latest is not None and latest.state_seq == state_seq:
                return Wake(latest, False, 0.0)
            waited = time.perf_counter() - start
            if waited >= self.timeout_s:
                return Wake(latest, True, waited)
            if waited < self.spin_s:
                os.sched_yield()
            else:
                time.sleep(self.poll_interval_s)
