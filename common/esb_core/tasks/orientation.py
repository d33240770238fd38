"""Orientation tasks.

Planar: h = -1/2 k wrap(theta(q) - theta_d)^2 for the frame's absolute angle.
3-D: alignment of a frame axis a (in the frame) with a world direction d: h = -1/2 k |R(q) a - d|^2;
d/dt (R a) = omega x (R a), so dh/dq = -k (R a - d)^T (-[R a]_x J_omega).
"""

from __future__ import annotations

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.tasks.base import Task, TaskSpecError, TaskValue, scalar
from esb_core.tasks.fields import param


def skew(v: np.ndarray) -> np.ndarray:
    """[v]_x, the cross-product matrix of a 3-vector: skew(a) @ b = a x b."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def wrap_angle(a: float) -> float:
    """a [rad] wrapped into [-pi, pi)."""
    return float((a + np.pi) % (2 * np.pi) - np.pi)


class OrientationTask(Task, type_name="orientation"):
    """Planar: h = -1/2 k wrap(theta - theta_d)^2 (angle [rad]); 3-D: h = -1/2 k |R a - d|^2 (axis a of the frame
    along the world direction d, both normalised). k > 0, gain the class-K gamma [1/s]."""

    frame: str = param(doc="the frame")
    k: float = param(default=1.0, doc="the task's weight", positive=True)
    angle: float | None = param(default=None, doc="theta_d [rad], planar robots", also={"angle_deg": np.deg2rad})
    axis: np.ndarray | None = param(default=None, doc="a, an axis of the frame, 3-D robots", size=3, nonzero=True)
    direction: np.ndarray | None = param(default=None, doc="d, a world direction, 3-D robots", size=3, nonzero=True)

    def __post_init__(self) -> None:
        """angle, or axis and direction (both normalised)."""
        super().__post_init__()
        if self.angle is None and (self.axis is None or self.direction is None):
            raise TaskSpecError("give `angle` (planar) or `axis` and `direction` (3-D)", (), self.name)
        if self.axis is not None:
            self.axis = self.axis / np.linalg.norm(self.axis)
        if self.direction is not None:
            self.direction = self.direction / np.linalg.norm(self.direction)

    def validate(self, model: RobotModel) -> None:
        """The frame exists; planar robots need `angle`, 3-D ones `axis` and `direction`."""
        model.check_frame(self.frame)
        if model.dim == 2 and self.angle is None:
            raise TaskSpecError("missing; a planar robot needs `angle`", ("angle",), self.name)
        if model.dim == 3 and self.axis is None:
            raise TaskSpecError("missing; a 3-D robot needs `axis` and `direction`", ("axis",), self.name)

    def evaluate(self, model: RobotModel, t: float) -> TaskValue:
        """h, dh/dq = -k e dtheta/dq (planar) or -k (R a - d)^T (-[R a]_x J_omega) (3-D); dh/dt = 0."""
        if model.dim == 2:
            R = model.rotation(self.frame)
            e = wrap_angle(np.arctan2(R[1, 0], R[0, 0]) - self.angle)
            return scalar(-0.5 * self.k * e * e, -self.k * e * model.angular_jacobian(self.frame)[0])
        a = model.rotation(self.frame) @ self.axis
        e = a - self.direction
        da_dq = -skew(a) @ model.angular_jacobian(self.frame)
        return scalar(-0.5 * self.k * float(e @ e), -self.k * e @ da_dq)
