"""The controller loop's wait schedule: spin just before a state is due, follow the publisher's clock."""

from esb_controller.schedule import ARRIVAL_RISE_NS, SPIN_EARLY_S, SPIN_WINDOW_S, StateSchedule

MS = 1_000_000


def test_sleeps_until_just_before_the_next_state_then_spins_then_idles():
    s = StateSchedule(idle_poll_s=2e-3)
    assert s.sleep_for(123) == 0.0  # nothing seen yet: poll at once
    s.observe(published_ns=100 * MS, taken_ns=100 * MS)
    assert s.next_ns == 103 * MS
    assert s.sleep_for(100 * MS + 500_000) == 2e-3  # far from due: at most the idle poll
    assert abs(s.sleep_for(102 * MS) - (1e-3 - SPIN_EARLY_S)) < 1e-9
    assert s.sleep_for(103 * MS - 100_000) == 0.0  # within SPIN_EARLY_S: spin
    spin_end = 103 * MS + int((SPIN_WINDOW_S - SPIN_EARLY_S) * 1e9)  # the window runs from the spin's start
    assert s.sleep_for(spin_end - 100_000) == 0.0
    assert s.sleep_for(spin_end + 100_000) == 2e-3  # overdue for long (the simulator stopped?): idle poll


def test_due_in_counts_down_to_the_next_state_and_is_zero_when_unknown_or_past():
    s = StateSchedule()
    assert s.due_in_s(5 * MS) == 0.0  # no state yet
    s.observe(published_ns=100 * MS, taken_ns=100 * MS + 200_000)
    assert abs(s.due_in_s(101 * MS) - 2e-3) < 1e-12
    assert s.due_in_s(104 * MS) == 0.0


def test_a_state_taken_late_does_not_delay_the_wait_for_the_next():
    s = StateSchedule()
    s.observe(100 * MS, 100 * MS + 200_000)
    s.observe(103 * MS, 104 * MS + 500_000)  # taken 1.5 ms late
    assert s.next_ns == 106 * MS  # still due on the publisher's schedule


def test_learns_the_interval_and_ignores_pauses_and_disagreeing_clocks():
    s = StateSchedule()
    t = 0
    for _ in range(60):  # lockstep: a state every 0.8 ms
        t += 800_000
        s.observe(t, t + 100_000)
    assert abs(s.interval_ns - 800_000) < 20_000
    s.observe(t + 5_000 * MS, t + 5_000 * MS + 100_000)  # a 5 s pause
    assert abs(s.interval_ns - 800_000) < 20_000
    s.observe(published_ns=1, taken_ns=50_000 * MS)  # another host's clock: fall back to receipt times
    assert s.next_ns == 50_000 * MS + s.interval_ns


def test_spins_from_just_before_the_state_arrives_after_the_shortest_recent_delay():
    s = StateSchedule(idle_poll_s=2e-3)
    s.observe(published_ns=100 * MS, taken_ns=100 * MS + 400_000)  # 0.4 ms through the router
    arrive = 103 * MS + 400_000
    assert abs(s.sleep_for(103 * MS - 100_000) - (0.5e-3 - SPIN_EARLY_S)) < 1e-9  # not yet spinning at the due time
    assert s.sleep_for(arrive - 100_000) == 0.0
    s.observe(published_ns=103 * MS, taken_ns=104 * MS + 900_000)  # taken 1.9 ms late: the loop was busy
    assert s.arrival_ns == 400_000 + ARRIVAL_RISE_NS  # a late take moves the spin by the rise alone
    s.observe(published_ns=106 * MS, taken_ns=106 * MS + 300_000)
    assert s.arrival_ns == 300_000  # a shorter delay at once
    s.observe(published_ns=1, taken_ns=50_000 * MS)  # clocks that disagree: no delay to learn
    assert s.arrival_ns == 0
