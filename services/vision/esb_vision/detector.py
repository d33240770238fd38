"""AprilTag detection and pose estimation on one image (pure: no Zenoh, no state between frames).

Corner order is OpenCV ArUco's: the tag's top-left, top-right, bottom-right, bottom-left as the
marker image is drawn (``cv2.aruco.generateImageMarker``). The tag frame is the one
``SOLVEPNP_IPPE_SQUARE`` expects: origin at the tag centre, x to the right of the drawn marker, y up,
z out of the tag face (towards a camera that sees it). Poses are in the camera optical frame
(x right, y down, z forward). The backend's corners are refined by esb_vision.edges before solvePnP.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from esb_robots.scene import TAG_ID, TAG_SIZE_M
from esb_vision.edges import refine_corners


class Backend(Enum):
    ARUCO = "aruco"  # OpenCV ArucoDetector with CORNER_REFINE_SUBPIX (default: fastest)
    PUPIL = "pupil"  # pupil-apriltags (AprilTag 3 C library): finds very close tags ArUco misses


@dataclass(frozen=True)
class Detection:
    """A tag pose in the camera frame."""

    tag_id: int
    position: np.ndarray  # tag centre [m]
    bearing: np.ndarray  # position / |position|
    orientation: np.ndarray  # tag frame rotation, quaternion (x, y, z, w)
    reprojection_error_px: float  # RMS over the four corners
    corners: np.ndarray  # 4x2 detected corners [px], ArUco order


def object_corners(tag_size: float) -> np.ndarray:
    """Tag corners in the tag frame, in the order SOLVEPNP_IPPE_SQUARE requires."""
    h = tag_size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def to_gray(image: np.ndarray) -> np.ndarray:
    """uint8 gray from HxW gray or HxWx3 RGB (channel order barely matters for a black-and-white tag)."""
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    raise ValueError(f"expected an HxW or HxWx3 image, got shape {image.shape}")


def _release_pupil(detector) -> None:
    """Free a pupil-apriltags detector before its tag family (pupil's own __del__ frees the family
    first and then reads it again, a use-after-free that sometimes segfaults at exit)."""
    ptr, detector.tag_detector_ptr = detector.tag_detector_ptr, None  # disarms pupil's __del__
    if ptr is None:
        return
    detector.libc.apriltag_detector_destroy.restype = None
    detector.libc.apriltag_detector_destroy(ptr)
    for family, handle in detector.tag_families.items():
        destroy = getattr(detector.libc, f"{family}_destroy")
        destroy.restype = None
        destroy(handle)


class TagDetector:
    """Finds one tag id and estimates its pose; keep one instance per process (detectors are costly)."""

    def __init__(self, tag_id: int = TAG_ID, tag_size: float = TAG_SIZE_M, backend: Backend = Backend.ARUCO):
        if tag_size <= 0:
            raise ValueError(f"tag size must be positive, got {tag_size}")
        self.tag_id = tag_id
        self.tag_size = tag_size
        self.backend = backend
        self._object = object_corners(tag_size)
        if backend is Backend.ARUCO:
            params = cv2.aruco.DetectorParameters()
            params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
            dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
            self._aruco = cv2.aruco.ArucoDetector(dictionary, params)
        else:
            import pupil_apriltags  # optional backend: imported only when asked for

            self._pupil = pupil_apriltags.Detector(families="tag36h11", nthreads=1, quad_decimate=1.0)
            weakref.finalize(self, _release_pupil, self._pupil)

    def find_corners(self, gray: np.ndarray) -> np.ndarray | None:
        """4x2 corners of the largest tag with our id as the backend finds them, or None."""
        candidates = []
        if self.backend is Backend.ARUCO:
            corners, ids, _ = self._aruco.detectMarkers(gray)
            if ids is not None:
                candidates = [c.reshape(4, 2) for c, i in zip(corners, ids.ravel(), strict=True) if i == self.tag_id]
        else:
            # pupil lists the marker's top-right, top-left, bottom-left, bottom-right corner
            candidates = [d.corners[[1, 0, 3, 2]] for d in self._pupil.detect(gray) if d.tag_id == self.tag_id]
        if not candidates:
            return None
        return max(candidates, key=lambda c: cv2.contourArea(c.astype(np.float32))).astype(np.float64)

    def detect(self, image: np.ndarray, K: np.ndarray, dist: np.ndarray | None = None) -> Detection | None:
        """The tag's pose in the camera frame, or None when it is not visible."""
        gray = to_gray(image)
        corners = self.find_corners(gray)
        if corners is None:
            return None
        corners = refine_corners(gray, corners)
        dist = np.zeros(5) if dist is None else np.asarray(dist, dtype=np.float64)
        ok, rvec, tvec = cv2.solvePnP(self._object, corners, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        # an absurd calibration (K or D of 1e308) gives a non-finite pose: no detection, not an exception
        if not ok or not (np.isfinite(rvec).all() and np.isfinite(tvec).all() and np.linalg.norm(tvec) > 0):
            return None
        projected, _ = cv2.projectPoints(self._object, rvec, tvec, K, dist)
        error = float(np.sqrt(np.mean(np.sum((projected.reshape(4, 2) - corners) ** 2, axis=1))))
        position = tvec.ravel()
        rotation, _ = cv2.Rodrigues(rvec)
        return Detection(
            tag_id=self.tag_id,
            position=position,
            bearing=position / np.linalg.norm(position),
            orientation=Rotation.from_matrix(rotation).as_quat(),
            reprojection_error_px=error,
            corners=corners,
        )
