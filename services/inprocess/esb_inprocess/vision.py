"""The vision service's lockstep frame without its transport: camera calibration and image in, TagDetection out.

As esb_vision.service.VisionService does in lockstep: every image is processed, in order; the calibration is
taken before the image it came with; nothing is detected before a calibration has come. The image's seq (its
attachment's, the camera's frame count) becomes the detection's ``image_seq``, its stamp the detection's.
"""

from __future__ import annotations

import time

from esb_inprocess.wire import Wire
from esb_runtime import topics
from esb_runtime.decode import Drops, Rejected
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.service import Status
from esb_vision.config import VisionConfig
from esb_vision.detector import TagDetector
from esb_vision.frames import Intrinsics, decode_calibration, decode_image, stamp_seconds


class VisionBlock:
    """The tag detector between the camera's payloads and vision/tag on `wire`."""

    def __init__(self, config: VisionConfig, wire: Wire) -> None:
        self.config = config
        self.wire = wire
        self.detector = TagDetector(config.tag_id, config.tag_size, config.backend)
        self.intrinsics: Intrinsics | None = None
        self.counters = dict.fromkeys(("frames", "detections", "not_visible", "dropped_messages"), 0)
        self.detect_s = 0.0  # [s of wall time] in the detector
        self.drops = Drops()  # the payloads dropped at the decode boundary (esb_vision.frames), by reason
        self._seq = 0
        self._last_stamp = 0.0

    def _drop(self, exc: Rejected) -> None:
        self.drops.count(exc)
        self.counters["dropped_messages"] += 1

    def on_calibration(self, payload: bytes, seq: int = 0) -> None:
        try:
            self.intrinsics = decode_calibration(payload)
        except Rejected as exc:
            self._drop(exc)

    def on_image(self, payload: bytes, image_seq: int) -> bytes | None:
        """The detection's payload for one image (None: no calibration yet, or an image that does not decode)."""
        intrinsics = self.intrinsics
        if intrinsics is None:
            return None
        received_ns = time.time_ns()
        try:
            msg, gray = decode_image(payload, intrinsics)
        except Rejected as exc:
            self._drop(exc)
            return None
        t0 = time.perf_counter()
        det = self.detector.detect(gray, intrinsics.K, intrinsics.dist)
        self.detect_s += time.perf_counter() - t0
        stamp = self._last_stamp = stamp_seconds(msg)
        self._seq += 1
        out = pb.TagDetection(tag_id=self.config.tag_id, image_seq=image_seq, source="vision")
        out.header.seq = self._seq
        out.header.stamp = stamp
        out.visible = det is not None
        if det is not None:
            out.position.extend(det.position.tolist())
            out.bearing.extend(det.bearing.tolist())
            out.orientation.extend(det.orientation.tolist())
            out.reprojection_error_px = det.reprojection_error_px
        self.counters["frames"] += 1
        self.counters["detections" if det is not None else "not_visible"] += 1
        wall_ns = time.time_ns()
        out.header.wall_ns = wall_ns
        out.latency_ms = (wall_ns - received_ns) * 1e-6
        return self.wire.put(topics.TAG_DETECTION, out, self._seq, stamp, wall_ns)

    def status(self) -> Status:
        counters: dict[str, float] = {k: float(v) for k, v in self.counters.items()}
        counters.update(self.drops.counters())
        if self.counters["frames"]:
            counters["detect_mean_ms"] = self.detect_s / self.counters["frames"] * 1e3
        return Status("running", "", counters, self._last_stamp)
