"""The simulated wrist camera: its name in the MuJoCo scene, its field of view and its pinhole intrinsics."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CAMERA_NAME = "wrist"  # the MuJoCo <camera> at the CAMERA_SITE optical frame
CAMERA_FOVY_DEG = 42.5  # RealSense D435 colour stream at 640x480 (fy ~ 617 px)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in OpenCV convention (pixel centres at integer coordinates)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float = CAMERA_FOVY_DEG) -> CameraIntrinsics:
        # MuJoCo renders a symmetric frustum with square pixels: the optical axis hits the image centre,
        # which is (w - 1) / 2 when pixel i spans [i - 0.5, i + 0.5].
        f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
