"""The camera as H.264 in the log (esb_recorder.camera_video, `esb up --camera-video`): one foxglove.CompressedVideo
message per camera frame, each one Annex B access unit that decodes to exactly that frame (no B-frames, nothing
held back), a key frame with its SPS every KEYFRAME_EVERY frames; in a run's log beside the JPEG images, with their
timestamps, frame and seq, decoding to the same pictures; bad payloads are left out, never raised."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from e2e_system import in_process_env, in_process_up, play
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from hypothesis import given, settings
from hypothesis import strategies as st

from esb_recorder.camera_video import KEYFRAME_EVERY, VIDEO_SUFFIX, CameraVideo
from esb_runtime import topics
from esb_tools.logs.read import LogFile

av = pytest.importorskip("av", reason="the camera video needs the video extra (PyAV)")
cv2 = pytest.importorskip("cv2")

SPS, IDR = 7, 5  # H.264 NAL unit types


def short_scenario(tmp_path: Path, until: float) -> Path:
    """One position task, stacked at 0.2 s, played to `until` [s]: the camera's frames change as the arm moves."""
    path = tmp_path / "short.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "name": "camera_video_test",
                "model": "iiwa7",
                "tasks": [{"name": "p1", "type": "position", "frame": "ee", "target": [0.2, 0.35, 0.6], "k": 5.0}],
                "timeline": [{"time": 0, "stack": "empty"}, {"time": 0.2, "stack": "p1"}],
                "until": until,
            }
        )
    )
    return path


def nal_types(data: bytes) -> list[int]:
    """The NAL unit types of an Annex B access unit (after each 00 00 01 start code)."""
    return [data[m.end()] & 0x1F for m in re.finditer(b"\x00\x00\x01", data)]


def picture(k: int, size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """Frame k of a test sequence: a bright bar moving right over a gradient, RGB."""
    w, h = size
    image = np.tile(np.linspace(0, 120, w, dtype=np.uint8)[None, :, None], (h, 1, 3))
    x = (7 * k) % (w - 40)
    image[:, x : x + 40] = (230, 120, 40)
    return image


def raw_payload(image: np.ndarray, stamp: float, encoding: str = "rgb8") -> bytes:
    h, w = image.shape[:2]
    raw = RawImage(width=w, height=h, encoding=encoding, step=image.strides[0], data=image.tobytes(), frame_id="camera")
    raw.timestamp.seconds, raw.timestamp.nanos = int(stamp), round((stamp % 1) * 1e9)
    return raw.SerializeToString()


def test_every_frame_is_one_access_unit_that_decodes_to_that_frame() -> None:
    video = CameraVideo("iiwa")
    count = 2 * KEYFRAME_EVERY + 5
    messages = [CompressedVideo.FromString(video.encode(raw_payload(picture(k), k / 30)) or b"") for k in range(count)]
    assert video.frames == count and all(m.format == "h264" and m.frame_id == "camera" for m in messages)
    assert [m.timestamp.seconds + m.timestamp.nanos * 1e-9 for m in messages] == pytest.approx(
        [k / 30 for k in range(count)], abs=1e-6
    )
    keys = [k for k, m in enumerate(messages) if IDR in nal_types(m.data)]
    assert keys == list(range(0, count, KEYFRAME_EVERY))
    assert all(SPS in nal_types(messages[k].data) for k in keys)  # each key frame carries its SPS in band
    decoder = av.CodecContext.create("h264", "r")
    for k, m in enumerate(messages):
        frames = decoder.decode(av.Packet(m.data))
        assert len(frames) == 1, f"message {k} gave {len(frames)} frames"  # no B-frames, no look-ahead
        shown = frames[0].to_ndarray(format="rgb24").astype(int)
        assert shown.shape == (240, 320, 3)
        assert np.abs(shown - picture(k)).mean() < 6, k
    # a viewer seeking to the second key frame decodes from it alone
    fresh = av.CodecContext.create("h264", "r")
    assert len(fresh.decode(av.Packet(messages[keys[1]].data))) == 1


def test_mono_and_odd_sized_frames_are_encoded_and_another_size_is_left_out() -> None:
    video = CameraVideo("iiwa")
    mono = np.ascontiguousarray(picture(0, (321, 241))[..., 0])
    assert video.encode(raw_payload(mono, 0.0, "mono8")) is not None  # cropped to 320x240
    assert video.encode(raw_payload(picture(1, (160, 120)), 0.1)) is None  # one stream has one size
    assert (video.frames, video.unreadable) == (1, 1)


@settings(max_examples=200, deadline=None)
@given(
    st.one_of(
        st.binary(max_size=2000),
        st.builds(
            lambda w, h, enc, step, data: RawImage(
                width=w, height=h, encoding=enc, step=step, data=data
            ).SerializeToString(),
            st.integers(0, 64),
            st.integers(0, 64),
            st.sampled_from(["rgb8", "bgr8", "mono8", "rgba8", "16UC1", ""]),
            st.integers(0, 300),
            st.binary(max_size=12_288),
        ),
    )
)
def test_any_payload_is_encoded_or_left_out_never_raised(payload: bytes) -> None:
    video = CameraVideo("iiwa")
    out = video.encode(payload)
    assert (out is None) == (video.unreadable == 1)
    if out is not None:
        assert CompressedVideo.FromString(out).format == "h264"


@pytest.mark.integration
@pytest.mark.slow
def test_a_runs_log_holds_the_camera_as_video_beside_its_images(tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    play(in_process_up(short_scenario(tmp_path, 1.5), 1.5, log, "--camera-video"), in_process_env(),
         tmp_path / "up.txt")  # fmt: skip
    image_key, video_key = topics.CAMERA_IMAGE.key(), f"esb/{topics.DEFAULT_ROBOT}/{VIDEO_SUFFIX}"
    images, videos = [], []
    with LogFile(log) as mcap:
        schemas = {c.topic: mcap.schema_name(c) for c in mcap.channels}
        assert schemas[video_key] == "foxglove.CompressedVideo"
        assert "h264" in mcap.metadata()["recorder"]["camera_video"]
        for m in mcap.messages([image_key, video_key]):
            (images if m.topic == image_key else videos).append((m.sequence, m.decoded))
    assert len(videos) == len(images) > 40  # 30 Hz for 1.5 s
    decoder = av.CodecContext.create("h264", "r")
    for (seq_i, image), (seq_v, video) in zip(images, videos, strict=True):
        stamps = [(m.timestamp.seconds, m.timestamp.nanos) for m in (image, video)]
        assert seq_v == seq_i and stamps[0] == stamps[1] and video.frame_id == image.frame_id
        assert image.format == "jpeg"
        jpeg = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1].astype(int)
        (frame,) = decoder.decode(av.Packet(video.data))
        assert np.abs(frame.to_ndarray(format="rgb24").astype(int) - jpeg).mean() < 8


@pytest.mark.integration
@pytest.mark.slow
def test_without_the_option_there_is_no_video_channel(tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    play(in_process_up(short_scenario(tmp_path, 0.3), 0.3, log), in_process_env(), tmp_path / "up.txt")
    with LogFile(log) as mcap:
        assert not [c.topic for c in mcap.channels if c.topic.endswith(VIDEO_SUFFIX)]
        assert mcap.metadata()["recorder"]["camera_video"] == "off"
