"""`python -m esb_vision` as a real process behind a Zenoh router, fed synthetic frames over Zenoh."""

import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh

from esb_runtime import topics
from esb_runtime.session import SessionConfig, open_session
from esb_testing.tag_images import (
    calibration_message,
    look_rotation,
    raw_image_message,
    realsense_like_intrinsics,
    render_tag,
)

pytestmark = pytest.mark.integration

W, H = 320, 240
K = realsense_like_intrinsics(W, H)
TAG_POSITION = np.array([0.04, -0.02, 0.6])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Collector:
    """Zenoh callback that only stores decoded messages (no Zenoh calls inside)."""

    def __init__(self, topic: topics.Topic):
        self.topic, self.messages, self.lock = topic, [], threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        msg = topics.decode(self.topic, sample.payload.to_bytes())
        with self.lock:
            self.messages.append(msg)

    def wait_for(self, predicate, timeout: float, feed=None):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                found = [m for m in self.messages if predicate(m)]
            if found:
                return found[-1]
            if feed:
                feed()
            time.sleep(0.05)
        raise AssertionError(f"no matching {self.topic.name} message within {timeout} s")


@pytest.fixture
def system():
    port = _free_port()
    robot = f"vt{os.getpid()}"
    router = open_session(SessionConfig(mode="router", listen=[f"tcp/127.0.0.1:{port}"], connect=[]))
    env = dict(os.environ)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "esb_vision",
            "--connect",
            f"tcp/127.0.0.1:{port}",
            "--robot",
            robot,
            "--max-rate",
            "50",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield router, robot, proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        router.close()


def test_service_end_to_end(system):
    router, robot, proc = system
    detections, status = Collector(topics.TAG_DETECTION), Collector(topics.SERVICE_STATUS)
    router.declare_subscriber(topics.TAG_DETECTION.key(robot), detections)
    router.declare_subscriber(topics.service_status_key("vision", robot), status)
    image_pub = router.declare_publisher(topics.CAMERA_IMAGE.key(robot))
    calib_pub = router.declare_publisher(topics.CAMERA_CALIBRATION.key(robot))
    seq = 0

    def send_image(payload: bytes, stamp: float) -> None:
        nonlocal seq
        seq += 1
        image_pub.put(payload, attachment=topics.attachment(seq, stamp, time.time_ns()))

    status.wait_for(lambda m: m.message == "waiting for camera calibration", timeout=30)
    tag = render_tag(K, look_rotation(0.3, -0.2), TAG_POSITION, W, H, noise_sigma=2.0)
    send_image(raw_image_message(tag, 1.0).SerializeToString(), 1.0)  # before calibration: ignored
    time.sleep(0.3)
    assert not detections.messages
    calibration = calibration_message(K, W, H).SerializeToString()

    def feed_tag() -> None:
        calib_pub.put(calibration)
        send_image(raw_image_message(tag, 2.5).SerializeToString(), 2.5)

    seen = detections.wait_for(lambda m: m.visible and m.header.stamp == pytest.approx(2.5), timeout=20, feed=feed_tag)
    assert seen.tag_id == 0 and seen.header.seq >= 1
    assert np.linalg.norm(np.array(seen.position) - TAG_POSITION) < 0.01
    np.testing.assert_allclose(seen.bearing, TAG_POSITION / np.linalg.norm(TAG_POSITION), atol=1e-3)
    assert len(seen.orientation) == 4 and seen.reprojection_error_px < 1.0
    assert seen.image_seq >= 2
    assert seen.latency_ms > 0

    seq += 4  # as if four frames had been lost on the way: counted as skipped
    blank = raw_image_message(np.full((H, W, 3), 110, np.uint8), 3.0).SerializeToString()
    gone = detections.wait_for(
        lambda m: not m.visible and m.header.stamp == pytest.approx(3.0),
        timeout=10,
        feed=lambda: send_image(blank, 3.0),
    )
    assert not gone.position and gone.image_seq > seen.image_seq

    send_image(b"\x08\x96\x01 definitely not a RawImage \xff\xff", 3.5)
    send_image(raw_image_message(np.zeros((H, W, 4), np.uint8), 3.6, "rgba8").SerializeToString(), 3.6)
    counted = status.wait_for(lambda m: m.counters["dropped_messages"] >= 1 and m.state == "running", timeout=10)
    assert counted.counters["frames"] >= 2 and counted.counters["detections"] >= 1
    assert counted.counters["not_visible"] >= 1 and counted.counters["skipped_frames"] >= 4
    assert "latency_p99_ms" in counted.counters
    assert list(router.liveliness().get(topics.liveliness_key("vision", robot), timeout=2.0))
    assert proc.poll() is None  # still alive after the garbage

    # and it still works after the garbage
    again = detections.wait_for(
        lambda m: m.visible and m.header.stamp == pytest.approx(4.0),
        timeout=10,
        feed=lambda: send_image(raw_image_message(tag, 4.0).SerializeToString(), 4.0),
    )
    assert np.linalg.norm(np.array(again.position) - TAG_POSITION) < 0.01

    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0
    assert "Traceback" not in proc.stderr.read()
