"""The simulator's pacers: when a cycle runs and which command it gets."""

import time

import pytest

from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.pacing import LockstepPacer, RealtimePacer

PERIOD = 0.003


class Controller:
    """A command channel: the answer to state_seq becomes available answer_after_s after creation (None: never)."""

    def __init__(self, answer_after_s: float | None, state_seq: int):
        self.start = time.perf_counter()
        self.answer_after_s, self.state_seq = answer_after_s, state_seq
        self.polls: list[float] = []
        self.sent = False

    def poll(self) -> pb.JointCommand | None:
        now = time.perf_counter() - self.start
        self.polls.append(now)
        if self.answer_after_s is not None and not self.sent and now >= self.answer_after_s:
            self.sent = True
            return pb.JointCommand(state_seq=self.state_seq)
        return None


@pytest.mark.realtime
def test_realtime_runs_on_the_period_with_the_newest_command():
    pacer = RealtimePacer(PERIOD)
    ctl = Controller(answer_after_s=0.0, state_seq=7)
    wake = pacer.wait(ctl.poll, 7)
    elapsed = time.perf_counter() - ctl.start
    assert wake.command is not None and wake.command.state_seq == 7 and not wake.missed
    assert PERIOD * 0.9 < elapsed < PERIOD + 0.002  # on the period, not at the answer
    wake = pacer.wait(Controller(answer_after_s=None, state_seq=8).poll, 8)
    assert wake.command is None and not wake.missed  # nothing new: the watchdog decides what that means


@pytest.mark.realtime
def test_realtime_a_late_cycle_is_a_miss_and_the_schedule_restarts():
    pacer = RealtimePacer(PERIOD)
    time.sleep(2.5 * PERIOD)
    wake = pacer.wait(Controller(None, 1).poll, 1)
    assert wake.missed and wake.lateness_s > PERIOD
    assert not pacer.wait(Controller(None, 2).poll, 2).missed


@pytest.mark.realtime
def test_lockstep_runs_as_soon_as_the_answer_comes_or_misses_after_the_timeout():
    pacer = LockstepPacer(timeout_s=0.05)
    ctl = Controller(answer_after_s=0.002, state_seq=5)
    wake = pacer.wait(ctl.poll, 5)
    assert wake.command.state_seq == 5 and not wake.missed
    assert time.perf_counter() - ctl.start < 0.02
    wake = pacer.wait(Controller(None, 6).poll, 6)
    assert wake.missed and wake.command is None and wake.lateness_s >= 0.05
