"""The vision service loop: newest camera image in, esb.TagDetection out, for every processed frame.

It polls latest-value subscribers and never blocks on Zenoh. Frames that arrive while one is being
processed, or faster than ``max_rate_hz``, are overwritten in the subscriber's ring and counted as
skipped from the gaps in the images' attachment sequence numbers. On the ticks of a lockstep run (its clock,
esb_runtime.clock) every frame is processed, in order, however fast frames come: images queue in a ring and
no rate limit applies, because the controller waits for the detection of each frame
(esb_controller.lockstep_tags). Nothing is published on the
tag topic until a camera calibration has arrived.
"""

from __future__ import annotations

import collections
import time

import numpy as np

from esb_runtime import topics
from esb_runtime.decode import Drops, Rejected
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.service import Service, Status
from esb_runtime.session import declare_publisher, latest_value_subscriber
from esb_vision.config import SERVICE, VisionConfig
from esb_vision.detector import Detection, TagDetector
from esb_vision.frames import Intrinsics, decode_calibration, decode_image, stamp_seconds

_IDLE_S = 0.001  # [s] the loop's sleep with nothing to do
_TICKS_IDLE_S = 0.0001  # [s] the same on ticks: the lockstep controller may be waiting for the next detection
_IMAGES_KEPT = 16  # images queued on ticks (a frame every 11 cycles: the controller waits for each one's detection)
_LATENCY_WINDOW = 300  # frames behind the mean / p99 in the status (10 s at 30 Hz)


class VisionService:
    """The detector between the camera topics and vision/tag, on the session of `service`."""

    def __init__(self, config: VisionConfig, service: Service):
        self.config = config
        self.detector = TagDetector(config.tag_id, config.tag_size, config.backend)
        robot, session = config.robot, service.session
        self._service = service
        image_key = topics.CAMERA_IMAGE.key(robot)
        self.clock = clock = config.clock
        self._image_sub = clock.in_order(session, image_key, _IMAGES_KEPT)
        self._idle_s = clock.pick(wall=_IDLE_S, ticks=_TICKS_IDLE_S)
        # on ticks every frame is processed, however fast they come: no rate limit [s between frames]
        self._min_frame_interval_s = clock.pick(wall=1.0 / config.max_rate_hz, ticks=0.0)
        self._calib_sub = latest_value_subscriber(session, topics.CAMERA_CALIBRATION.key(robot))
        self._tag_pub = declare_publisher(
            session, topics.TAG_DETECTION, topics.TAG_DETECTION.key(robot), lossless=clock.lossless
        )
        self.intrinsics: Intrinsics | None = None
        self.counters = dict.fromkeys(("frames", "detections", "not_visible", "dropped_messages", "skipped_frames"), 0)
        self._latency_ms: collections.deque[float] = collections.deque(maxlen=_LATENCY_WINDOW)
        self._detect_ms: collections.deque[float] = collections.deque(maxlen=_LATENCY_WINDOW)
        self._seq = 0
        self._last_image_seq: int | None = None
        self._last_drop = ""
        self.drops = Drops()  # every payload goes through the decode boundary (esb_runtime.decode)
        self._last_stamp = 0.0  # sim time of the newest processed image, stamps the status
        self._next_frame = 0.0

    def run(self) -> None:
        """Process frames until the service is asked to stop."""
        stop, status = self._service.stop, self._service.status
        while not stop.is_set():
            now = time.monotonic()
            self._poll_calibration()
            worked = self.intrinsics is not None and now >= self._next_frame and self._poll_image(now)
            status.maybe_publish(now, self._status)
            if not worked:
                time.sleep(self._idle_s)

    def _drop(self, exc: Rejected) -> None:
        self.drops.count(exc)
        self.counters["dropped_messages"] += 1
        self._last_drop = f"last dropped: {exc}"

    def _poll_calibration(self) -> None:
        sample = self._calib_sub.try_recv()
        if sample is None:
            return
        try:
            self.intrinsics = decode_calibration(sample.payload.to_bytes())
        except Rejected as exc:
            self._drop(exc)

    def _poll_image(self, now: float) -> bool:
        intrinsics = self.intrinsics
        if intrinsics is None:  # no calibration yet: the image waits (run() does not poll before one)
            return False
        sample = self._image_sub.try_recv()
        if sample is None:
            return False
        received_ns = time.time_ns()
        self._next_frame = now + self._min_frame_interval_s
        attached = sample.attachment.to_bytes() if sample.attachment is not None else None
        meta = topics.parse_attachment(attached)
        image_seq = meta[0] if meta else 0
        self._count_skipped(image_seq)
        try:
            msg, gray = decode_image(sample.payload.to_bytes(), intrinsics)
        except Rejected as exc:
            self._drop(exc)
            return True
        t0 = time.perf_counter()
        det = self.detector.detect(gray, intrinsics.K, intrinsics.dist)
        self._detect_ms.append((time.perf_counter() - t0) * 1e3)
        self._last_stamp = stamp_seconds(msg)
        self._publish_detection(det, self._last_stamp, image_seq, received_ns)
        return True

    def _count_skipped(self, image_seq: int) -> None:
        if not image_seq:
            return  # no attachment: gaps cannot be known
        last = self._last_image_seq
        if last is not None and image_seq > last + 1:
            self.counters["skipped_frames"] += image_seq - last - 1
        self._last_image_seq = image_seq  # also when it went back (the simulator restarted)

    def _publish_detection(self, det: Detection | None, stamp: float, image_seq: int, received_ns: int) -> None:
        self._seq += 1
        msg = pb.TagDetection(tag_id=self.config.tag_id, image_seq=image_seq, source="vision")
        msg.header.seq = self._seq
        msg.header.stamp = stamp
        msg.visible = det is not None
        if det is not None:
            msg.position.extend(det.position.tolist())
            msg.bearing.extend(det.bearing.tolist())
            msg.orientation.extend(det.orientation.tolist())
            msg.reprojection_error_px = det.reprojection_error_px
        self.counters["frames"] += 1
        self.counters["detections" if det is not None else "not_visible"] += 1
        wall_ns = time.time_ns()
        msg.header.wall_ns = wall_ns
        msg.latency_ms = (wall_ns - received_ns) * 1e-6
        self._tag_pub.put(msg.SerializeToString(), attachment=topics.attachment(self._seq, stamp, wall_ns))
        self._latency_ms.append(msg.latency_ms)

    def _status(self) -> Status:
        waiting = self.intrinsics is None
        counters = {k: float(v) for k, v in self.counters.items()}
        counters.update(self.drops.counters())
        for name, window in (("latency", self._latency_ms), ("detect", self._detect_ms)):
            if window:
                values = np.fromiter(window, dtype=float)
                counters[f"{name}_mean_ms"] = float(values.mean())
                counters[f"{name}_p99_ms"] = float(np.percentile(values, 99))
        return Status(
            "waiting" if waiting else "running",
            "waiting for camera calibration" if waiting else self._last_drop,
            counters,
            self._last_stamp,
        )


def main(argv: list[str] | None = None) -> int:
    config = VisionConfig.from_args(argv)
    service = Service.open(SERVICE, config.robot, config.session, status_period_s=config.status_period_s)
    if service is None:
        return 1
    with service:
        VisionService(config, service).run()
    return 0
