"""Camera images in the log: compressed by the recorder (foxglove.CompressedImage, jpeg or png) or kept raw,
at every frame or at a chosen rate; the `esb log` commands read both kinds of log (the raw one is
test_log_recorder's recording)."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from mcap.reader import make_reader
from test_log_recorder import esb, free_port, publish_run, start_recorder

from esb_runtime.images import ImageStorage, compress, pixels
from esb_runtime.session import SessionConfig, open_session
from esb_testing.synthetic_log import SyntheticRun

IMAGE_KEY = "esb/iiwa/camera/image"


def frame(seq: int = 3, t: float = 1.5):
    return SyntheticRun().image(seq, t)


def test_png_is_lossless_and_jpeg_close_and_smaller():
    raw = frame()
    rgb = np.frombuffer(raw.data, np.uint8).reshape(raw.height, raw.width, 3)
    png = compress(raw, "png")
    assert png.format == "png" and png.frame_id == "camera" and png.timestamp == raw.timestamp
    assert np.array_equal(cv2.imdecode(np.frombuffer(png.data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1], rgb)
    jpeg = compress(raw, "jpeg", 90)
    decoded = cv2.imdecode(np.frombuffer(jpeg.data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1].astype(int)
    assert jpeg.format == "jpeg" and decoded.shape == rgb.shape
    assert np.abs(decoded - rgb).mean() < 8  # lossy, but the same picture
    assert len(compress(raw, "jpeg", 50).data) < len(jpeg.data) < len(raw.data)


def test_the_rate_keeps_one_frame_per_period_of_simulation_time():
    storage = ImageStorage("jpeg", rate_hz=10.0)
    kept = [storage.store(frame(i, i / 30).SerializeToString()) is not None for i in range(90)]  # 3 s at 30 Hz
    assert sum(kept) == 30 and storage.skipped == 60 and kept[:6] == [True, False, False, True, False, False]
    again = storage.store(frame(0, 0.0).SerializeToString())  # the simulator restarted: its time went back
    assert again is not None


def test_a_payload_it_cannot_read_is_stored_as_it_came():
    storage = ImageStorage("png")
    odd = frame()
    odd.encoding = "yuv422"
    for payload in (b"\x08\x96\x01 not an image \xff", odd.SerializeToString()):
        assert storage.store(payload) == payload
    assert storage.unreadable == 2
    with pytest.raises(ValueError, match="use one of jpeg, png, raw"):
        ImageStorage("gif")
    short = frame()
    short.data = short.data[:100]
    with pytest.raises(ValueError, match="do not hold 320x240 rgb8"):
        pixels(short)


@pytest.mark.integration
def test_recorder_stores_jpeg_frames_that_the_log_commands_read(tmp_path: Path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    path = tmp_path / "jpeg.mcap"
    with open_session(SessionConfig(mode="router", listen=[endpoint], connect=[])):
        proc = start_recorder(path, endpoint)  # the defaults: jpeg, every frame
        try:
            sent = publish_run(endpoint, 1.5)
            time.sleep(0.5)
        finally:
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    with path.open("rb") as f:
        reader = make_reader(f)
        schemas = {
            c.topic: reader.get_summary().schemas[c.schema_id].name
            for c in reader.get_summary().channels.values()
            if c.schema_id
        }
        frames = [CompressedImage.FromString(m.data) for _, _, m in reader.iter_messages(topics=[IMAGE_KEY])]
        recorder_meta = next(m for m in reader.iter_metadata() if m.name == "recorder").metadata
    assert schemas[IMAGE_KEY] == "foxglove.CompressedImage" and schemas["esb/iiwa/joint_state"] == "esb.JointState"
    assert len(frames) == sent[IMAGE_KEY] and {f.format for f in frames} == {"jpeg"}
    assert cv2.imdecode(np.frombuffer(frames[0].data, np.uint8), cv2.IMREAD_COLOR).shape == (240, 320, 3)
    assert recorder_meta["images"] == "jpeg quality 85, every frame"

    info = esb("log", "info", str(path))
    assert info.returncode == 0, info.stderr
    row = next(line for line in info.stdout.splitlines() if line.startswith(IMAGE_KEY))
    assert "foxglove.CompressedImage" in row and row.count(" MB") == 2, row
    assert "MB of message payload" in info.stdout
    cat = esb("log", "cat", str(path), "--topic", "camera_image", "--limit", "1")
    image = json.loads(cat.stdout)
    assert image["schema"] == "foxglove.CompressedImage" and image["message"]["format"] == "jpeg", image
    # Each topic's share of the file: the shares add up to the stored size of the chunks.
    from esb_tools.logs.info import summarize
    from esb_tools.logs.read import LogFile

    with LogFile(path) as log:
        summary = summarize(log)
        stored = sum(c.compressed_size for c in log.summary.chunk_indexes)
    assert sum(c.file_bytes or 0 for c in summary.channels) == pytest.approx(stored, rel=1e-6)
    images = next(c for c in summary.channels if c.topic == IMAGE_KEY)
    assert images.payload_bytes == sum(len(f.SerializeToString()) for f in frames)
    assert (images.file_bytes or 0) > 0 and summary.file_bytes == path.stat().st_size
    export = esb("log", "export", str(path), "--csv", str(tmp_path / "csv"))
    assert export.returncode == 0, export.stderr
    assert len((tmp_path / "csv" / "esb_iiwa_camera_image.csv").read_text().splitlines()) == 1 + len(frames)
