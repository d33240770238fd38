"""The clock a service runs on: the wall clock (real time) or the simulator's ticks (lockstep, run.lockstep).

A service is given one clock (its config's `clock`) and asks it, instead of asking "lockstep?" itself:

* how its cycle is paced (esb_runtime.pacing): every period of wall time, or as soon as the answer to the
  last state came;
* how it receives the samples of a topic it polls: on the wall clock the newest one wins (a late sample is
  worth nothing), on ticks every one is kept, in order, in a ring (each is one tick's, none may be lost);
* whether its publishers of the 3 ms loop wait for a slow reader (`lossless`) or drop;
* how long it may wait for a peer (a camera frame, a detection): never on the wall clock, up to `timeout_s`
  of wall time on ticks, after which the run goes on without it;
* any other value that differs between the two (`pick`), named where it is used.

So the difference between a real-time and a lockstep run is written down here and in the values each
service picks, not spread over the services' loops.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import zenoh

from esb_runtime.pacing import LockstepPacer, Pacer, RealtimePacer
from esb_runtime.session import PolledLatest, StampedLatest, latest_value_subscriber

T = TypeVar("T")


@dataclass(frozen=True)
class WallClock:
    """Real time: cycles every period of wall time; the newest sample wins; nothing waits for a slow peer."""

    lockstep = False  # reported as such (RobotStatus.lockstep, `esb status`)
    lossless = False  # the loop's publishers drop on congestion (esb_runtime.session.declare_publisher)
    timeout_s = 0.0  # [s wall time] the longest wait for a peer: none

    def pacer(self, period_s: float) -> Pacer:
        """Cycles every `period_s` of wall time; a cycle more than a period late is a deadline miss."""
        return RealtimePacer(period_s)

    def newest(self, session: zenoh.Session, key: str) -> StampedLatest:
        """The newest sample on `key` and when it arrived (a callback stamps it as it comes)."""
        return StampedLatest(session, key)

    def in_order(self, session: zenoh.Session, key: str, depth: int) -> zenoh.Subscriber:
        """The samples on `key` a loop polls: on the wall clock only the newest is kept (`depth` is unused)."""
        return latest_value_subscriber(session, key)

    def pick(self, *, wall: T, ticks: T) -> T:
        """`wall`: the value of something that differs between the two clocks, on this one."""
        return wall


@dataclass(frozen=True)
class TickClock:
    """Lockstep: the simulator steps when the controller has answered its last state; every sample is kept, in
    order; a peer is waited for up to `timeout_s` of wall time (then the run goes on, no longer deterministic,
    and says so), so that a dead peer cannot stop the run."""

    timeout_s: float  # [s wall time] the longest wait for a peer's answer (robots[].simulator.lockstep_timeout)
    lockstep = True
    lossless = True  # a slow reader slows the run down rather than losing a tick's sample

    def pacer(self, period_s: float) -> Pacer:
        """A cycle as soon as the command answering the last state came, or after `timeout_s` (a miss)."""
        return LockstepPacer(self.timeout_s)

    def newest(self, session: zenoh.Session, key: str) -> PolledLatest:
        """The newest sample on `key`, taken by polling (no callback waiting for a loop that polls without
        pause); stamped when taken."""
        return PolledLatest(session, key)

    def in_order(self, session: zenoh.Session, key: str, depth: int) -> zenoh.Subscriber:
        """The samples on `key` a loop polls, every one, oldest first: a ring of `depth` (a ring never blocks the
        session's receiving thread, as a full FIFO would)."""
        return session.declare_subscriber(key, zenoh.handlers.RingChannel(depth))

    def pick(self, *, wall: T, ticks: T) -> T:
        """`ticks`: the value of something that differs between the two clocks, on this one."""
        return ticks


Clock = WallClock | TickClock


def clock_for(lockstep: bool, timeout_s: float) -> Clock:
    """The clock of a system whose run.lockstep is `lockstep`; `timeout_s` [s wall time] bounds a lockstep wait."""
    return TickClock(timeout_s) if lockstep else WallClock()
