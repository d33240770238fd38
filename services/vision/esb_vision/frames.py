"""Foxglove RawImage / CameraCalibration messages -> numpy arrays, with every check a bad message needs."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from esb_runtime import decode, topics

_CHANNELS = {"mono8": 1, "rgb8": 3, "bgr8": 3}
_DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)  # what OpenCV's pinhole model accepts
_PINHOLE_MODELS = ("", "plumb_bob", "rational_polynomial")
MAX_INTRINSIC = 1e6  # |K| [px] and |D| beyond this (NaN included) is no camera: 1e308 made solvePnP's pose NaN


class FrameError(decode.Rejected):
    """A message that passed the decode boundary but whose content vision cannot use (encoding, size,
    intrinsics): counted as dropped.<topic>.unusable. `message` is "<topic>: <what is wrong>"."""

    def __init__(self, message: str) -> None:
        topic, _, detail = message.partition(": ")
        super().__init__(topic, "unusable", detail)


@dataclass(frozen=True)
class Intrinsics:
    K: np.ndarray  # 3x3
    dist: np.ndarray  # OpenCV order (k1, k2, p1, p2, k3, ...)
    width: int  # 0: not given, any image size is accepted
    height: int


def intrinsics_from_calibration(msg: CameraCalibration) -> Intrinsics:
    if len(msg.K) != 9:
        raise FrameError(f"camera_calibration: K has {len(msg.K)} values, expected 9")
    K = np.array(msg.K, dtype=np.float64).reshape(3, 3)  # row-major
    if not (np.all(np.abs(K) <= MAX_INTRINSIC) and K[0, 0] > 0 and K[1, 1] > 0 and K[2, 2] == 1.0):
        raise FrameError(f"camera_calibration: K is not a camera matrix: {list(msg.K)}")
    if msg.distortion_model not in _PINHOLE_MODELS:
        raise FrameError(f"camera_calibration: unsupported distortion model {msg.distortion_model!r}")
    if len(msg.D) not in _DISTORTION_LENGTHS or not np.all(np.abs(msg.D) <= MAX_INTRINSIC):
        raise FrameError(
            f"camera_calibration: D has {len(msg.D)} values, expected one of {_DISTORTION_LENGTHS} finite values"
        )
    dist = np.array(msg.D, dtype=np.float64) if len(msg.D) else np.zeros(5)
    return Intrinsics(K=K, dist=dist, width=msg.width, height=msg.height)


def gray_from_raw(msg: RawImage, intrinsics: Intrinsics) -> np.ndarray:
    """HxW uint8 gray image; FrameError when the encoding, sizes or data length are wrong."""
    channels = _CHANNELS.get(msg.encoding)
    if channels is None:
        raise FrameError(f"camera_image: unsupported encoding {msg.encoding!r}, expected one of {list(_CHANNELS)}")
    w, h = msg.width, msg.height
    if w == 0 or h == 0:
        raise FrameError(f"camera_image: empty image {w}x{h}")
    if intrinsics.width and (w, h) != (intrinsics.width, intrinsics.height):
        raise FrameError(f"camera_image: {w}x{h} does not match the calibration {intrinsics.width}x{intrinsics.height}")
    step = msg.step or w * channels
    if step < w * channels or len(msg.data) < step * (h - 1) + w * channels:
        raise FrameError(
            f"camera_image: {len(msg.data)} bytes with step {step} is too short for {w}x{h} {msg.encoding}"
        )
    rows = np.frombuffer(msg.data, dtype=np.uint8, count=min(len(msg.data), step * h))
    rows = np.pad(rows, (0, step * h - rows.size)).reshape(h, step)  # the last row may omit its padding
    pixels = rows[:, : w * channels].reshape(h, w, channels)
    if channels == 1:
        return pixels[:, :, 0]
    code = cv2.COLOR_RGB2GRAY if msg.encoding == "rgb8" else cv2.COLOR_BGR2GRAY
    return cv2.cvtColor(pixels, code)


def decode_calibration(payload: bytes) -> Intrinsics:
    """Raises decode.Rejected (FrameError included) for anything unusable."""
    return intrinsics_from_calibration(decode.receive(topics.CAMERA_CALIBRATION, payload))


def decode_image(payload: bytes, intrinsics: Intrinsics) -> tuple[RawImage, np.ndarray]:
    """The message and its gray image; raises decode.Rejected (FrameError included) for anything unusable."""
    msg = decode.receive(topics.CAMERA_IMAGE, payload)
    return msg, gray_from_raw(msg, intrinsics)


def stamp_seconds(msg: RawImage) -> float:
    return msg.timestamp.seconds + msg.timestamp.nanos * 1e-9
