"""The Franka Research 3 (FR3), driven through libfranka (esb_franka) or simulated: its description, its data-sheet
limits and the start esb-stack uses. esb_robots.catalog makes it the "fr3" Arm.

The limits are those of Franka's FR3 data sheet ("Robot and interface specifications", FCI documentation): the
joint ranges are a little inside the URDF's (which libfranka's own checks use), the velocity, acceleration, jerk,
torque and torque-rate limits are the FCI's. On top of the fixed speed limits the FCI bounds each joint's speed
by how far it is from its range's end (``position_based_velocity_limits`` in the URDF):

    dq_max(q) = min(v_max, max(0, sqrt(2 a_dec (q_max - q)) - v_offset))   (and mirrored towards q_min)

:func:`velocity_envelope` gives it; the driver keeps its commands inside it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MODEL_DIR = Path(__file__).parent / "model"
JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 8))

# Data sheet [rad]: the joint ranges.
POSITION_LOWER = np.array([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])
POSITION_UPPER = np.array([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
VELOCITY_LIMITS = np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])  # [rad/s]
ACCELERATION_LIMITS = np.full(7, 10.0)  # [rad/s^2]
JERK_LIMITS = np.full(7, 5000.0)  # [rad/s^3]
TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])  # [Nm]
TORQUE_RATE_LIMITS = np.full(7, 1000.0)  # [Nm/s]
# The URDF's position_based_velocity_limits: deceleration a_dec [rad/s^2] and offset v_offset [rad/s] per joint.
ENVELOPE_DECELERATION = np.array([6.0, 2.585, 3.5, 4.0, 17.0, 5.5, 17.0])
ENVELOPE_OFFSET = np.array([0.30, 0.20, 0.20, 0.30, 0.35, 0.35, 0.35])
# [kg m^2] the reflected motor inertia both models give each joint (the data sheet has none): franka-sim's
# velocity servo (450 Nm s/rad on joint 1, 200 on joint 7, stepped at 1 ms) chattered and drifted on the mesh-less
# model with 0.1 (joint 7's own inertia is 6e-7); with 0.5 it tracks a commanded velocity cleanly.
ARMATURE = 0.5

# franka-sim's start (and a common FR3 start): elbow up, flange pointing down, 0.3 m in front of the base.
DEFAULT_Q0 = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])


def model_path() -> Path:
    """The arm without hand or meshes (common/esb_robots/model/fr3.urdf, derived from franka-sim's)."""
    return MODEL_DIR / "fr3.urdf"


def velocity_envelope(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The FCI's position-based joint speed bounds at q [rad]: (lower, upper) [rad/s], lower <= 0 <= upper
    (module docstring; with the data sheet's ranges, which lie inside the URDF's)."""
    up = np.sqrt(2.0 * ENVELOPE_DECELERATION * np.maximum(POSITION_UPPER - q, 0.0)) - ENVELOPE_OFFSET
    down = np.sqrt(2.0 * ENVELOPE_DECELERATION * np.maximum(q - POSITION_LOWER, 0.0)) - ENVELOPE_OFFSET
    return -np.clip(down, 0.0, VELOCITY_LIMITS), np.clip(up, 0.0, VELOCITY_LIMITS)
