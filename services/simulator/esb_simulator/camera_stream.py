"""Camera frames, calibration and frame transforms of one snapshot at a time, with their counters.

Used by the camera process (esb_simulator.camera_process), which renders each snapshot the simulator hands it,
in realtime and in lockstep runs alike.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import mujoco
from google.protobuf.message import Message

from esb_runtime import topics
from esb_simulator.camera import CameraRenderer, calibration, frame_transforms, raw_image
from esb_simulator.physics import Snapshot

Publish = Callable[[topics.Topic, Message, int, float], None]  # topic, message, seq, sim stamp
CALIBRATION_PERIOD_S = 1.0  # of simulation time; also sent with the first frame


class CameraStream:
    alive = True  # it runs in the caller's loop (CameraProcess has the same counters and a real one)
    restarts = 0  # nor is it ever restarted
    message = ""  # why the camera is down: never

    def __init__(self, model: mujoco.MjModel, width: int, height: int, publish: Publish, seq_offset: int = 0) -> None:
        """`seq_offset`: frames published before this stream (by a camera process that died), so that the
        messages' seq goes on where it stopped."""
        self._renderer = CameraRenderer(model, width, height)
        self._publish = publish
        self._seq_offset = seq_offset
        self.frames = 0  # seq_offset + frames is the seq of the published messages: gaps mean transport drops
        self.skipped = 0  # snapshots superseded before they were rendered (camera process only)
        self.errors = 0
        self.render_ms_max = 0.0
        self._render_ms_sum = 0.0
        self._last_calibration: float | None = None

    @property
    def render_ms_mean(self) -> float:
        return self._render_ms_sum / self.frames if self.frames else 0.0

    def warm_up(self) -> None:
        """One render, not published nor counted: the renderer's first frame (its GL set-up: 2.5 s once in a
        container) is then not a frame a lockstep run waits for, past its timeouts."""
        self._renderer.render()

    def submit(self, snapshot: Snapshot) -> None:
        try:
            self._emit(snapshot)
        except Exception:  # a failed frame must not end the stream; it is counted
            self.errors += 1

    def close(self) -> None:
        self._renderer.close()

    def _emit(self, snapshot: Snapshot) -> None:
        renderer, stamp = self._renderer, snapshot.stamp
        start = time.perf_counter()
        renderer.load(snapshot)
        rgb = renderer.render()
        ms = (time.perf_counter() - start) * 1e3
        self.frames += 1
        self._render_ms_sum += ms
        self.render_ms_max = max(self.render_ms_max, ms)
        seq = self._seq_offset + self.frames
        if self._last_calibration is None or stamp - self._last_calibration >= CALIBRATION_PERIOD_S:
            self._publish(topics.CAMERA_CALIBRATION, calibration(renderer.intrinsics, stamp), seq, stamp)
            self._last_calibration = stamp
        self._publish(topics.TRANSFORMS, frame_transforms(renderer.model, renderer.data, stamp), seq, stamp)
        self._publish(topics.CAMERA_IMAGE, raw_image(rgb, stamp), seq, stamp)
