"""When the controller applies a tag detection: on arrival (the wall clock, ArrivalTags) or, in lockstep, at a fixed
cycle after its frame (LockstepTags), so that a run does not depend on timing. The controller's clock
(esb_runtime.clock) picks one; both have the same interface.

In realtime a detection is applied when it arrives. In lockstep that would make the run depend on how fast
vision happens to be: the simulator does not wait for vision, so a detection could land one cycle or
another. Here the frames follow a schedule both sides read from the system file (a frame of every state
whose seq is a multiple of ``camera_every``, esb_runtime.frames), and the
detection of that frame (the TagDetection whose header.stamp is that state's stamp, to the microsecond: an
image's stamp went through integer nanoseconds) is applied just
before the controller answers the state `delay_cycles` later, waiting for it if it has not arrived yet.
So a lockstep run models a camera pipeline of exactly `delay_cycles` x 3 ms latency, whatever the wall clock.

Every frame's detection is waited for, whether or not a task uses the tag at that moment: waiting only while one
did let vision fall behind in between (under compose, 22 ms per detection against frames every 11 fast cycles)
until its queue dropped frames, and a dropped frame a task then needed cost the timeout, and the run its
determinism (tests/test_docker_lockstep.py). Waiting keeps vision at most a frame behind.
A detection still missing after `timeout_s` of wall time (vision down, or a frame lost) is given up: the
cycle goes on without it, it is counted (`late`), the reason is kept (`message`), and no further frame is
waited for until a detection arrives again (a run without vision must not crawl); from then on the run is
no longer deterministic, which `message` says.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable
from typing import Protocol

from esb_runtime import frames
from esb_runtime.msgs import esb_pb2 as pb

Poll = Callable[[], pb.TagDetection | None]  # the next detection received (decoded), or None; never blocks


class TagGate(Protocol):
    """When detections are applied: on_state before each state is answered, on_detection as one arrives (the
    detections to apply at once), due (those to apply before answering state `seq`), a message and counters for
    the status."""

    message: str

    def on_state(self, state: pb.JointState) -> None: ...

    def on_detection(self, msg: pb.TagDetection) -> list[pb.TagDetection]: ...

    def due(self, seq: int, poll: Poll) -> list[pb.TagDetection]: ...

    def counters(self) -> dict[str, float]: ...


class ArrivalTags:
    """The wall clock's: each detection applied as it arrives; nothing is ever due later or waited for."""

    message = ""  # nothing to report

    def on_state(self, state: pb.JointState) -> None:
        """Nothing: no frame is waited for."""

    def on_detection(self, msg: pb.TagDetection) -> list[pb.TagDetection]:
        """The detections to apply now: this one."""
        return [msg]

    def due(self, seq: int, poll: Poll) -> list[pb.TagDetection]:
        """None: every detection was applied on arrival."""
        return []

    def counters(self) -> dict[str, float]:
        """Nothing to count."""
        return {}


def _frame(stamp: float) -> int:
    """A frame's key: its sim stamp in whole microseconds (stamps are multiples of the 1 ms physics step)."""
    return round(stamp * 1e6)


class LockstepTags:
    """The frames whose detections are due, and the detections received for them."""

    def __init__(self, delay_cycles: int, timeout_s: float, camera_every: int, poll_interval_s: float = 50e-6) -> None:
        if delay_cycles < 1:
            raise ValueError(f"lockstep tag delay {delay_cycles}: must be at least 1 cycle")
        self.camera_every = camera_every  # [cycles] a frame of each state whose seq is a multiple; 0: no camera
        self.delay_cycles = delay_cycles
        self.timeout_s = timeout_s
        self.poll_interval_s = poll_interval_s
        self.late = 0  # frames whose detection did not come within timeout_s
        self.waited_s = 0.0  # wall time spent waiting for detections
        self.message = ""
        self._pending: collections.deque[tuple[int, int]] = collections.deque()  # (due seq, frame key)
        self._received: dict[int, pb.TagDetection] = {}  # by frame key
        self._waiting = True  # False after a detection did not come, until one arrives again

    def on_state(self, state: pb.JointState) -> None:
        """Note the frame taken of `state`, if any (its detection is due delay_cycles later)."""
        if frames.is_frame(state.header.seq, self.camera_every):
            self._pending.append((state.header.seq + self.delay_cycles, _frame(state.header.stamp)))

    def on_detection(self, msg: pb.TagDetection) -> list[pb.TagDetection]:
        """Keep a received detection until its frame is due: none to apply now."""
        self._waiting = True
        self._received[_frame(msg.header.stamp)] = msg
        if len(self._received) > 64:  # detections of no pending frame (a restarted simulator): the oldest go
            del self._received[min(self._received)]
        return []

    def counters(self) -> dict[str, float]:
        """Detections given up (`late_tags`) and the wall time spent waiting for them [s] (`tag_wait_s`)."""
        return {"late_tags": self.late, "tag_wait_s": self.waited_s}

    def due(self, seq: int, poll: Poll) -> list[pb.TagDetection]:
        """The detections to apply, oldest first, before answering the state `seq`; waits (polling) for those
        not yet received (module docstring)."""
        out: list[pb.TagDetection] = []
        while self._pending and self._pending[0][0] <= seq:
            _, frame = self._pending.popleft()
            msg = self._received.pop(frame, None)
            if msg is None and self._waiting:
                msg = self._wait(frame, poll)
            if msg is not None:
                out.append(msg)
        for frame in [f for f in self._received if self._pending and f < self._pending[0][1]]:
            del self._received[frame]  # older than any frame still due: from frames not announced to us
        return out

    def _wait(self, frame: int, poll: Poll) -> pb.TagDetection | None:
        start = time.perf_counter()
        try:
            while time.perf_counter() - start < self.timeout_s:
                msg = poll()
                if msg is None:
                    time.sleep(self.poll_interval_s)
                    continue
                self.on_detection(msg)
                if frame in self._received:
                    return self._received.pop(frame)
        finally:
            self.waited_s += time.perf_counter() - start
        self.late += 1
        self._waiting = False
        self.message = (
            f"no tag detection of the frame at t={frame / 1e6:.3f} s within {self.timeout_s:g} s (is vision running?): "
            "went on without it, so this lockstep run is no longer deterministic"
        )
        return None
