"""The recorder's camera video channel, esb/<robot>/camera/video (foxglove.CompressedVideo, H.264): the wrist
camera's raw frames encoded as a video stream beside the still images of esb/<robot>/camera/image, which Foxglove's
Image and 3D panels and Rerun play.

It is the recorder's own channel, as its scene is (esb_recorder.scene_publisher), written when asked
(`esb record --camera-video`, `esb up --camera-video`, the system file's recorder.camera_video). Each published
frame becomes one message with the frame's timestamp and frame_id, holding exactly that frame's H.264 access
unit in Annex B form, as Foxglove's schema asks: libx264 with no B-frames and no look-ahead (tune zerolatency),
so that every frame in gives one frame out at once, and a key frame (IDR, with its SPS and PPS in band) every
KEYFRAME_EVERY frames, so that a viewer seeking into the log finds one within a second of the camera's 30 Hz.

Why from the raw frames and not the stored JPEGs: encoding the published pixels once, rather than decoding a
JPEG to encode it again, keeps the video free of JPEG's blocks and costs one encode per frame (some 1 ms for a
320x240 frame with preset veryfast).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from esb_runtime import decode, topics
from esb_runtime.images import ImageError, pixels

VIDEO_SUFFIX = "camera/video"  # the channel esb/<robot>/camera/video
FORMAT = "h264"  # CompressedVideo.format: Annex B H.264
KEYFRAME_EVERY = 30  # frames between two key frames: one a second at the camera's 30 Hz
CRF = 23  # libx264's constant rate factor (its default): the tag's edges stay sharp at 320x240
RATE_HZ = 30  # the encoder's nominal frame rate (rate control only: the messages carry the frames' own times)


def video_key(robot: str) -> str:
    return f"esb/{robot}/{VIDEO_SUFFIX}"


class VideoUnavailableError(RuntimeError):
    """PyAV (the `video` extra) is not installed: the message says how to install it."""


def check_available() -> None:
    """VideoUnavailableError unless PyAV with libx264 is importable (at start-up, before anything is recorded)."""
    try:
        import av
    except ImportError:
        raise VideoUnavailableError(
            "--camera-video needs PyAV (libx264): pip install 'esb-stack[video]' (or av)"
        ) from None
    try:
        av.codec.Codec("libx264", "w")
    except Exception as exc:  # av's UnknownCodecError and its kin
        raise VideoUnavailableError(f"--camera-video needs libx264 in PyAV's FFmpeg: {exc}") from None


def describe() -> str:
    """The recorder metadata's camera_video entry."""
    return f"{FORMAT} on {VIDEO_SUFFIX}, a key frame every {KEYFRAME_EVERY} frames, crf {CRF}"


@dataclass
class CameraVideo:
    """Encodes the camera's published frames: encode() each esb/<robot>/camera/image payload, write what it returns."""

    robot: str = topics.DEFAULT_ROBOT
    frames: int = 0  # frames encoded
    unreadable: int = 0  # payloads left out (not a RawImage this encoder reads)
    _codec: Any = field(default=None, repr=False)  # av.VideoCodecContext, opened by the first frame
    _size: tuple[int, int] | None = field(default=None, repr=False)

    @property
    def key(self) -> str:
        return video_key(self.robot)

    def encode(self, payload: bytes) -> bytes | None:
        """The CompressedVideo payload of one published camera payload; None when it is left out (unreadable, or
        of another size than the first frame: one stream has one size)."""
        try:
            raw = decode.receive(topics.CAMERA_IMAGE, payload)  # the decode boundary
            bgr = pixels(raw)
        except (topics.DecodeError, ImageError):
            self.unreadable += 1
            return None
        rgb = _rgb(bgr)
        size = (rgb.shape[1] // 2 * 2, rgb.shape[0] // 2 * 2)  # yuv420p: even sides (an odd last row/column goes)
        if self._codec is None:
            if min(size) < 2:
                self.unreadable += 1
                return None
            self._codec, self._size = _open_codec(size), size
        if size != self._size:
            self.unreadable += 1
            return None
        data = self._encode(np.ascontiguousarray(rgb[: size[1], : size[0]]))
        if not data:  # the encoder holds frames back only with look-ahead, which zerolatency turns off
            return None
        self.frames += 1
        return _message(raw, data).SerializeToString()

    def _encode(self, rgb: np.ndarray) -> bytes:
        import av

        frame = av.VideoFrame.from_ndarray(rgb, format="rgb24").reformat(format="yuv420p")
        frame.pts = self.frames
        return b"".join(bytes(packet) for packet in self._codec.encode(frame))

    def close(self) -> None:
        """Free the encoder (nothing is held back: every frame went out when it came)."""
        self._codec = None


def _rgb(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2:  # mono8
        return np.repeat(image[..., None], 3, axis=-1)
    return image[..., ::-1]  # pixels() gives OpenCV's BGR


def _open_codec(size: tuple[int, int]) -> Any:
    import av

    codec = av.CodecContext.create("libx264", "w")
    codec.width, codec.height = size
    codec.pix_fmt = "yuv420p"
    codec.time_base = Fraction(1, RATE_HZ)
    codec.framerate = Fraction(RATE_HZ, 1)
    # Annex B with SPS/PPS before every IDR: libx264 repeats the headers in band unless a container asks for them
    # globally, and none does here. No B-frames, no look-ahead: one access unit out per frame in.
    codec.options = {
        "preset": "veryfast",
        "tune": "zerolatency",
        "crf": str(CRF),
        "x264-params": f"keyint={KEYFRAME_EVERY}:min-keyint={KEYFRAME_EVERY}:scenecut=0:bframes=0",
    }
    codec.open()
    return codec


def _message(raw: RawImage, data: bytes) -> CompressedVideo:
    video = CompressedVideo(frame_id=raw.frame_id, data=data, format=FORMAT)
    video.timestamp.CopyFrom(raw.timestamp)
    return video
