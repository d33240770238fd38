"""The simulated KUKA LBR iiwa 7 R800, esb-stack's own arm: its MJCF, joint names and data-sheet limits, and the
default start. esb_robots.catalog makes it the "iiwa7" Arm.

The MJCF holds the same position and torque limits; pinocchio's MJCF parser reads position/torque limits and
armature but leaves velocity limits inf, and an MJCF cannot state them: the data sheet's are here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MODEL_DIR = Path(__file__).parent / "model"
JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 8))
NV = len(JOINT_NAMES)

POSITION_LIMITS = np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0])  # symmetric, [rad]
TORQUE_LIMITS = np.array([176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0])  # [Nm]
VELOCITY_LIMITS = np.deg2rad([98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0])  # KUKA data sheet, 7 R800 [rad/s]

# Elbow bent, flange pointing slightly down at the tag from about 0.5 m: the tag is near the image centre.
DEFAULT_Q0 = np.array([0.0, 0.15, 0.0, -1.3, 0.0, 0.5, 0.0])

LINK3_BODY = "link3"  # the paper's "third link" (T_z3 controls its height)


def model_path() -> Path:
    """The robot alone: pinocchio.buildModelFromMJCF reads it, esb_robots.mujoco_scene builds the scene on it."""
    return MODEL_DIR / "iiwa7.xml"
