"""Camera frames, calibration and frame transforms at the camera rate, without stalling the 3 ms loop.

Realtime: a worker thread with its own renderer and MjData takes the newest snapshot; if it is still
busy with the previous one the older snapshot is skipped (counted). Lockstep: the same work runs
synchronously in the loop, so runs stay deterministic.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import mujoco
from google.protobuf.message import Message

from esb_common import topics
from esb_simulator.camera import CameraRenderer, calibration, frame_transforms, raw_image
from esb_simulator.physics import Snapshot

Publish = Callable[[topics.Topic, Message, int, float], None]  # topic, message, seq, sim stamp
CALIBRATION_PERIOD_S = 1.0  # of simulation time; also sent with the first frame


class CameraStream:
    def __init__(self, model: mujoco.MjModel, width: int, height: int, publish: Publish, threaded: bool):
        self._model, self._size, self._publish = model, (width, height), publish
        self.frames = 0
        self.skipped = 0
        self.errors = 0
        self._last_calibration: float | None = None
        self._threaded = threaded
        if not threaded:
            self._renderer = CameraRenderer(model, width, height)
            return
        self._pending: Snapshot | None = None
        self._stop = False
        self._wake = threading.Condition()
        self._ready = threading.Event()
        self._startup_error: Exception | None = None
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._startup_error is not None:
            raise self._startup_error

    def submit(self, snapshot: Snapshot) -> None:
        if not self._threaded:
            self._emit(self._renderer, snapshot)
            return
        with self._wake:
            if self._pending is not None:
                self.skipped += 1
            self._pending = snapshot
            self._wake.notify()

    def close(self) -> None:
        if not self._threaded:
            self._renderer.close()
            return
        with self._wake:
            self._stop = True
            self._wake.notify()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        try:  # the GL context belongs to the thread that creates it
            renderer = CameraRenderer(self._model, *self._size)
        except Exception as exc:
            self._startup_error = exc
            self._ready.set()
            return
        self._ready.set()
        while True:
            with self._wake:
                while self._pending is None and not self._stop:
                    self._wake.wait()
                if self._stop:
                    break
                snapshot, self._pending = self._pending, None
            try:
                self._emit(renderer, snapshot)
            except Exception:  # a failed frame must not end the stream; it is counted
                self.errors += 1
        renderer.close()

    def _emit(self, renderer: CameraRenderer, snapshot: Snapshot) -> None:
        renderer.load(snapshot)
        self.frames += 1
        stamp = snapshot.stamp
        if self._last_calibration is None or stamp - self._last_calibration >= CALIBRATION_PERIOD_S:
            self._publish(topics.CAMERA_CALIBRATION, calibration(renderer.intrinsics, stamp), self.frames, stamp)
            self._last_calibration = stamp
        self._publish(topics.TRANSFORMS, frame_transforms(renderer.model, renderer.data, stamp), self.frames, stamp)
        self._publish(topics.CAMERA_IMAGE, raw_image(renderer.render(), stamp), self.frames, stamp)
