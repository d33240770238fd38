"""When the controller loop polls for the next joint state: spin just before it is due, sleep otherwise.

A Python callback costs a thread hop and a GIL hand-over per sample (about 150 us of the round trip on
the project's VM), so the loop polls its ring channels itself. The schedule follows the simulator's
publication times (JointState.header.wall_ns), not the controller's receipt times, so a state taken late
does not push the wait for the next one later too; where the two clocks disagree (another host) it falls
back to receipt times. The interval is learnt (3 ms in realtime, the answer time in lockstep), and so is the
delay from publication to receipt (the router's hop): the spin starts SPIN_EARLY_S before the state is expected
to arrive, not before it is published. A spin costs real-time budget: under Docker's real-time override the
controller's cgroup has a budget per 100 ms, and a period that exceeds it stalls the controller until the next
one (holds; docs/docker.md).
"""

from __future__ import annotations

from dataclasses import dataclass

SPIN_EARLY_S = 200e-6  # start spinning this long before the next state is expected to arrive
SPIN_WINDOW_S = 2e-3  # and keep at it this long after, before falling back to the idle poll
CLOCK_AGREEMENT_NS = 20_000_000  # receipt within this of publication: the clocks agree
PAUSE_NS = 100_000_000  # a longer gap between states is a pause, not an interval
ARRIVAL_RISE_NS = 1_000  # the learnt delay follows a longer one up by this much per state (a shorter one at once)


@dataclass
class StateSchedule:
    idle_poll_s: float = 2e-3  # longest sleep while no state is due
    interval_ns: int = 3_000_000  # smoothed interval between states
    next_ns: int = 0  # when the next state is due (wall clock); 0: unknown, spin
    arrival_ns: int = 0  # the shortest recent publication -> receipt delay [ns]; 0 when the clocks disagree

    def __post_init__(self) -> None:
        self._last_ns = 0

    def observe(self, published_ns: int, taken_ns: int) -> None:
        """A state published at published_ns (its header.wall_ns; 0 if missing) was taken at taken_ns."""
        agree = published_ns > 0 and 0 <= taken_ns - published_ns < CLOCK_AGREEMENT_NS
        reference = published_ns if agree else taken_ns
        # The shortest recent delay: a state taken late (the loop busy or asleep) must not push the spin later.
        delay = taken_ns - published_ns if agree else 0
        self.arrival_ns = min(delay, self.arrival_ns + ARRIVAL_RISE_NS) if self._last_ns else delay
        gap = reference - self._last_ns
        if 0 < gap < PAUSE_NS:
            self.interval_ns += (gap - self.interval_ns) // 10
        self._last_ns = reference
        self.next_ns = reference + self.interval_ns

    def due_in_s(self, now_ns: int) -> float:
        """Seconds until the next state is due; 0.0 while that is unknown (no state yet) or past."""
        return max(self.next_ns - now_ns, 0) / 1e9 if self.next_ns else 0.0

    def sleep_for(self, now_ns: int) -> float:
        """Seconds to sleep before polling again; 0.0: spin (poll, yield, poll)."""
        early = (self.next_ns + self.arrival_ns - now_ns) / 1e9 - SPIN_EARLY_S
        if early > 0:
            return min(early, self.idle_poll_s)
        return 0.0 if -early < SPIN_WINDOW_S else self.idle_poll_s
