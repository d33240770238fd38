"""Joint velocity bounds |u_j| <= max_j [rad/s]: box constraints on the kinematic QP's input u = qdot."""

from __future__ import annotations

import numpy as np

from esb_core.limits.base import InputLimit
from esb_core.tasks.fields import param


class JointVelocityLimit(InputLimit, type_name="joint_velocity_limits"):
    """-max_j <= u_j <= max_j, max_j > 0 [rad/s] for each joint."""

    max: np.ndarray = param(doc="max_j [rad/s], one per joint", positive=True, also={"max_deg_s": np.deg2rad})

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(-max, max) [rad/s]."""
        return -self.max, self.max
