"""Regenerates model/tag36h11_0.png, the AprilTag texture of the scene (run once; the PNG is committed).

The image is the tag's 8x8-cell black-bordered marker plus a one-cell white margin, so the textured
face is 10/8 of TAG_SIZE_M wide (esb_robots.mujoco_scene sizes the tag box accordingly).

    python -m esb_simulator.tag_texture
"""

from __future__ import annotations

import cv2
import numpy as np

from esb_robots.mujoco_scene import TAG_TEXTURE
from esb_robots.scene import TAG_ID

CELL_PX = 32
MARKER_CELLS = 8  # tag36h11: 6x6 data cells inside a one-cell black border
MARGIN_CELLS = 1
TEXTURE_PATH = TAG_TEXTURE


def tag_image() -> np.ndarray:
    """Grey image of the tag with its white margin, (MARKER_CELLS + 2 * MARGIN_CELLS) * CELL_PX square."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    marker = cv2.aruco.generateImageMarker(dictionary, TAG_ID, MARKER_CELLS * CELL_PX, borderBits=1)
    margin = MARGIN_CELLS * CELL_PX
    return cv2.copyMakeBorder(marker, margin, margin, margin, margin, cv2.BORDER_CONSTANT, value=255)


def main() -> None:
    cv2.imwrite(str(TEXTURE_PATH), tag_image())
    print(f"wrote {TEXTURE_PATH}")


if __name__ == "__main__":
    main()
