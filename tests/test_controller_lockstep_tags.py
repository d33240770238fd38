"""esb_controller.lockstep_tags: a frame's detection is applied exactly `delay` cycles after the frame, whenever it
arrives; waits are bounded and a missing vision does not make the run crawl."""

import collections
import inspect
import time

import pytest

from esb_controller.lockstep_tags import LockstepTags
from esb_runtime.msgs import esb_pb2 as pb

DELAY = 3


EVERY = 5  # a frame of every 5th state (esb_runtime.frames: the schedule both sides read from the system file)


def _state(seq: int) -> pb.JointState:
    msg = pb.JointState()
    msg.header.seq, msg.header.stamp = seq, 0.003 * seq
    return msg


def _detection(seq: int) -> pb.TagDetection:
    msg = pb.TagDetection(visible=True, image_seq=seq)
    # the stamp as an image carries it: through integer nanoseconds, so not always the same double
    msg.header.stamp = round(0.003 * seq * 1e9) / 1e9
    return msg


def _run(tags: LockstepTags, arrivals: dict[int, list[int]], cycles: int) -> dict[int, list[int]]:
    """Feed states 1..cycles (a frame at every 5th); `arrivals[n]`: frames whose detection arrives while state n is
    answered (through the poll, or else by the loop after it). Returns the frames applied at each state."""
    inbox: collections.deque[pb.TagDetection] = collections.deque()
    applied = {}
    for n in range(1, cycles + 1):
        inbox.extend(_detection(f) for f in arrivals.get(n, []))
        tags.on_state(_state(n))
        got = tags.due(n, lambda: inbox.popleft() if inbox else None)
        if got:
            applied[n] = [round(m.header.stamp / 0.003) for m in got]
        while inbox:  # what the service's loop polls between states
            tags.on_detection(inbox.popleft())
    return applied


def test_each_detection_is_applied_delay_cycles_after_its_frame_however_early_or_late_it_arrives():
    early = {5: [5], 10: [10], 15: [15]}  # at once
    late = {8: [5], 13: [10], 18: [15]}  # just in time: while the due state is being answered
    for arrivals in (early, late):
        tags = LockstepTags(DELAY, timeout_s=1.0, camera_every=EVERY)
        assert _run(tags, arrivals, 20) == {8: [5], 13: [10], 18: [15]}


@pytest.mark.realtime
def test_a_missing_detection_is_given_up_after_the_timeout_and_not_waited_for_again_until_one_arrives():
    tags = LockstepTags(DELAY, timeout_s=0.05, camera_every=EVERY)
    start = time.perf_counter()
    applied = _run(tags, {17: [15]}, 20)  # frames 5 and 10 never come; 15 comes while its state is answered
    assert applied == {18: [15]}
    assert tags.late == 1  # frame 5 timed out; frame 10 was not waited for (vision silent since)
    assert "no longer deterministic" in tags.message and "t=0.015 s" in tags.message
    assert time.perf_counter() - start < 1.0
    assert tags.waited_s == pytest.approx(0.05, abs=0.04)


def test_each_frame_is_waited_for_whether_or_not_a_task_uses_the_tag():
    # (the gate no longer asks: waiting only while a task used the tag let vision fall behind and drop frames)
    assert "wanted" not in inspect.signature(LockstepTags.due).parameters
    tags = LockstepTags(DELAY, timeout_s=5.0, camera_every=EVERY)
    assert _run(tags, {8: [5], 13: [10], 18: [15]}, 20) == {8: [5], 13: [10], 18: [15]} and tags.late == 0


def test_a_delay_below_one_cycle_is_refused():
    with pytest.raises(ValueError, match="at least 1 cycle"):
        LockstepTags(0, timeout_s=1.0, camera_every=EVERY)
