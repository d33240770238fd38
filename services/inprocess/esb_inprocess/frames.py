"""The camera's frames rendered and detected beside the control cycles, as the camera and vision processes do.

In a lockstep run over Zenoh the camera process renders a frame and vision detects the tag in it while the
controller and the simulator go on cycling; the controller needs the detection only ``lockstep_tag_delay``
cycles after the frame (esb_controller.lockstep_tags). Here one worker thread owns the camera (its renderer's
GL context is current in that thread only) and runs the frame's whole way: the CameraStream's calibration,
transforms and image onto the Wire, whose readers (the vision block, then the controller's tag inbox) run in
that thread too. MuJoCo's rendering and OpenCV's detection release the GIL, so they overlap the cycles.

Determinism does not rest on the thread's speed: before the controller answers the state at which a frame's
detection is due, the runner waits for that frame (wait_due), however long it takes.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

from esb_simulator.camera_stream import CameraStream
from esb_simulator.physics import Snapshot


class FrameWorker:
    """Renders snapshots in order in a thread of its own; `make_camera` builds the CameraStream in that thread."""

    def __init__(self, make_camera: Callable[[], CameraStream]) -> None:
        self._jobs: queue.Queue[tuple[int, Snapshot] | None] = queue.Queue()
        self._done = threading.Condition()
        self._finished = 0  # frames whose whole way (render, detect, hand-over) is done
        self._submitted = 0
        self._due: list[tuple[int, int]] = []  # (state seq their detection is due at, frame number), in order
        self._error: BaseException | None = None
        self.camera: CameraStream | None = None
        ready = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(make_camera, ready), name="esb-frames", daemon=True)
        self._thread.start()
        ready.wait()
        if self._error is not None:
            raise self._error

    def _run(self, make_camera: Callable[[], CameraStream], ready: threading.Event) -> None:
        try:
            self.camera = make_camera()
        except BaseException as exc:  # surfaced by the constructor (e.g. no GL)
            self._error = exc
            ready.set()
            return
        ready.set()
        try:
            while (job := self._jobs.get()) is not None:
                self.camera.submit(job[1])
                with self._done:
                    self._finished += 1
                    self._done.notify_all()
        except BaseException as exc:  # surfaced by wait_due
            with self._done:
                self._error = exc
                self._done.notify_all()
        finally:
            self.camera.close()

    def submit(self, snapshot: Snapshot, due_seq: int) -> None:
        """Render `snapshot` (and hand its frame on) before the state `due_seq` is answered."""
        self._submitted += 1
        self._due.append((due_seq, self._submitted))
        self._jobs.put((snapshot.seq, snapshot))

    def wait_due(self, seq: int) -> None:
        """Wait until every frame due at or before the state `seq` has gone its whole way."""
        last = 0
        while self._due and self._due[0][0] <= seq:
            last = self._due.pop(0)[1]
        if last:
            self._wait(last)

    def _wait(self, frames: int) -> None:
        with self._done:
            while self._finished < frames and self._error is None:
                self._done.wait()
        if self._error is not None:
            raise RuntimeError(f"the camera's frame failed: {self._error}") from self._error

    def close(self) -> None:
        """Finish the frames submitted, then stop the thread (it releases the renderer)."""
        self._jobs.put(None)
        self._thread.join()
