"""How the recorder stores the camera's images: compressed (foxglove.CompressedImage, JPEG or PNG) or as
published (foxglove.RawImage), every frame or at most a chosen rate.

The simulator publishes raw rgb8 frames (vision works on them in memory, at full rate); a raw frame of
the 320x240 wrist camera is 230 kB, 30 frames a second, which made the images almost all of a log.
Compressed, Foxglove's Image panel still shows them. Only the recorder's copy changes: what is on the
network is untouched. A payload that is not a RawImage it can read is stored as it came (and `esb log
info` counts it as malformed, as for any other channel).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

import cv2
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.message import Message

from esb_config.models import RecorderSettings
from esb_runtime import decode, topics

FORMATS = ("jpeg", "png", "raw")
DEFAULT_FORMAT = RecorderSettings().images  # jpeg: smaller than png, in the payload and in the file (docs/logs.md)
DEFAULT_JPEG_QUALITY = RecorderSettings().jpeg_quality  # libjpeg's 0..100 scale
# Channels per encoding, and whether the bytes are RGB order (OpenCV encodes BGR).
_LAYOUT = {"rgb8": (3, True), "bgr8": (3, False), "mono8": (1, False)}


class ImageError(ValueError):
    """A camera payload that cannot be compressed (stored as it came)."""


@dataclass
class ImageStorage:
    """The recorder's choice for esb/<robot>/camera/image: `format` jpeg (with `quality`), png or raw, and
    at most `rate_hz` frames per second of simulation time (None: every frame)."""

    format: str = DEFAULT_FORMAT
    quality: int = DEFAULT_JPEG_QUALITY
    rate_hz: float | None = None
    skipped: int = 0  # frames left out by the rate
    unreadable: int = 0  # payloads stored as they came
    _next_stamp: float | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise ValueError(f"image format {self.format!r}: use one of {', '.join(FORMATS)}")
        if not 0 <= self.quality <= 100:
            raise ValueError(f"JPEG quality {self.quality}: use 0..100")
        if self.rate_hz is not None and self.rate_hz <= 0:
            raise ValueError(f"image rate {self.rate_hz}: use a positive number of frames per second")

    def describe(self) -> str:
        """One line for the recording's metadata: e.g. "jpeg quality 85, every frame"."""
        what = f"jpeg quality {self.quality}" if self.format == "jpeg" else self.format
        return f"{what}, {'every frame' if self.rate_hz is None else f'at most {self.rate_hz:g} Hz'}"

    def handles(self, key: str) -> bool:
        """Whether samples on `key` go through store() (the camera images, unless raw at every frame)."""
        return topics.topic_for_key(key) is topics.CAMERA_IMAGE and (self.format != "raw" or self.rate_hz is not None)

    @property
    def message(self) -> type[Message]:
        """The message type stored on the camera's channel."""
        return RawImage if self.format == "raw" else CompressedImage

    def store(self, payload: bytes) -> bytes | None:
        """The payload to record for one published camera payload, or None when the rate leaves it out."""
        try:
            raw = decode.receive(topics.CAMERA_IMAGE, payload)  # the decode boundary; a bad one is kept as sent
        except topics.DecodeError:
            self.unreadable += 1
            return payload
        if self.rate_hz is not None and not self._due(raw.timestamp.seconds + raw.timestamp.nanos * 1e-9):
            self.skipped += 1
            return None
        if self.format == "raw":
            return payload
        try:
            return compress(raw, self.format, self.quality).SerializeToString()
        except ImageError:
            self.unreadable += 1
            return payload

    def _due(self, stamp: float) -> bool:
        period = 1.0 / self.rate_hz if self.rate_hz else 0.0
        due = self._next_stamp
        if due is not None and due - period - 1e-9 <= stamp < due - 1e-9:
            return False  # within the period of the last frame kept
        # Slots one period apart, so that the rate does not drift; the first frame, one after a gap or
        # one earlier than the last kept (the simulator restarted) starts them again.
        self._next_stamp = due + period if due is not None and due - 1e-9 <= stamp < due + period else stamp + period
        return True


def pixels(raw: RawImage) -> np.ndarray:
    """The image of a RawImage as an array in OpenCV's channel order (BGR or gray); ImageError if unreadable."""
    layout = _LAYOUT.get(raw.encoding)
    if layout is None:
        raise ImageError(f"unsupported encoding {raw.encoding!r}, expected one of {list(_LAYOUT)}")
    channels, is_rgb = layout
    w, h = raw.width, raw.height
    step = raw.step or w * channels
    if w == 0 or h == 0 or step < w * channels or len(raw.data) < step * h:
        raise ImageError(f"{len(raw.data)} bytes with step {step} do not hold {w}x{h} {raw.encoding}")
    rows = np.frombuffer(raw.data, dtype=np.uint8, count=step * h).reshape(h, step)
    image = rows[:, : w * channels].reshape(h, w, channels) if channels > 1 else rows[:, :w]
    return image[..., ::-1] if is_rgb else image


def compress(raw: RawImage, image_format: str, quality: int = DEFAULT_JPEG_QUALITY) -> CompressedImage:
    """A RawImage as a foxglove.CompressedImage (same timestamp and frame) in `image_format` jpeg or png."""
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if image_format == "jpeg" else []
    ok, encoded = cv2.imencode(".jpg" if image_format == "jpeg" else ".png", np.ascontiguousarray(pixels(raw)), params)
    if not ok:
        raise ImageError(f"OpenCV could not encode the image as {image_format}")
    return CompressedImage(timestamp=raw.timestamp, frame_id=raw.frame_id, data=encoded.tobytes(), format=image_format)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--images, --jpeg-quality, --image-rate of `esb record` / `python -m esb_recorder`."""
    parser.add_argument(
        "--images",
        choices=FORMATS,
        help="how camera images are stored: jpeg or png (foxglove.CompressedImage), raw (as published, "
        f"foxglove.RawImage) (default: the system file's recorder.images, {DEFAULT_FORMAT})",
    )
    parser.add_argument(
        "--jpeg-quality",
        type=int,
        metavar="Q",
        help=f"JPEG quality 0..100 (default: recorder.jpeg_quality, {DEFAULT_JPEG_QUALITY})",
    )
    parser.add_argument(
        "--image-rate",
        type=float,
        metavar="HZ",
        help="store at most this many camera frames per second of simulation time (default: every frame)",
    )


def from_arguments(args: argparse.Namespace, settings: RecorderSettings | None = None) -> ImageStorage:
    """The ImageStorage of parsed arguments over the system file's recorder section (None: the default);
    ValueError with the reason for a bad value."""
    s = settings or RecorderSettings()
    return ImageStorage(
        s.images if args.images is None else args.images,
        s.jpeg_quality if args.jpeg_quality is None else args.jpeg_quality,
        s.image_rate if args.image_rate is None else args.image_rate,
    )
