"""Frame position reaching: h = -1/2 k |p(q) - p_d(t)|^2 (2-D or 3-D, any frame), and one coordinate of it."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.tasks.base import Task, TaskSpecError, TaskValue, scalar
from esb_core.tasks.fields import param
from esb_core.tasks.trajectory import Trajectory


class PositionTask(Task, type_name="position"):
    """h = -1/2 k |p(q) - p_d(t)|^2: frame `frame` at the target p_d [m] (a constant or a trajectory), k > 0
    (h in k m^2), gain the class-K gamma [1/s]. The paper's p1 and p2 (Section VI-G, k_p = 1)."""

    frame: str = param(doc="the frame to place")
    target: Trajectory = param(doc="p_d [m]: a list, or {type: linear|sine, ...}")
    k: float = param(default=1.0, doc="the task's weight k_p", positive=True)

    def validate(self, model: RobotModel) -> None:
        """The frame exists and the target has the workspace's dimension."""
        model.check_frame(self.frame)
        if self.target.size != model.dim:
            raise TaskSpecError(
                f"has {self.target.size} entries, this robot's workspace is {model.dim}-D", ("target",), self.name
            )

    def evaluate(self, model: RobotModel, t: float) -> TaskValue:
        """h, dh/dq = -k e^T J, dh/dt = k e^T dp_d/dt with e = p(q) - p_d(t)."""
        e = model.position(self.frame) - self.target.value(t)
        h = -0.5 * self.k * float(e @ e)
        dh_dq = -self.k * e @ model.jacobian(self.frame)
        dh_dt = self.k * float(e @ self.target.rate(t))
        return scalar(h, dh_dq, dh_dt)

    def drift(self, model: RobotModel, qd: np.ndarray, t: float) -> float | None:
        """d/dt of hdot at zero joint acceleration (torque mode's q'^T grad^2 h q' term and time terms)."""
        acc = model.drift(self.frame, qd)
        if acc is None:
            return None
        e = model.position(self.frame) - self.target.value(t)
        v = model.jacobian(self.frame) @ qd - self.target.rate(t)
        return -self.k * float(v @ v + e @ (acc - self.target.acceleration(t)))


class CoordinateTask(Task, type_name="coordinate"):
    """One coordinate of a frame: h = -1/2 k (p_axis(q) - z_d(t))^2 [z_d in m] (e.g. the paper's z3, the height
    of link 3, k_z = 100)."""

    AXES: ClassVar[dict[str, int]] = {"x": 0, "y": 1, "z": 2}

    frame: str = param(doc="the frame")
    target: Trajectory = param(doc="z_d [m]: a number, or {type: linear|sine, ...} of one entry", size=1)
    axis: str = param(default="z", doc="the world axis of the coordinate", choices=("x", "y", "z"))
    k: float = param(default=1.0, doc="the task's weight k_z", positive=True)

    def validate(self, model: RobotModel) -> None:
        """The frame exists and so does the axis in this workspace."""
        model.check_frame(self.frame)
        if self.AXES[self.axis] >= model.dim:
            raise TaskSpecError(f"{self.axis} does not exist in a {model.dim}-D workspace", ("axis",), self.name)

    def evaluate(self, model: RobotModel, t: float) -> TaskValue:
        """h, dh/dq = -k e J_axis, dh/dt = k e dz_d/dt with e = p_axis(q) - z_d(t)."""
        i = self.AXES[self.axis]
        e = float(model.position(self.frame)[i] - self.target.value(t)[0])
        dh_dq = -self.k * e * model.jacobian(self.frame)[i]
        return scalar(-0.5 * self.k * e * e, dh_dq, self.k * e * float(self.target.rate(t)[0]))

    def drift(self, model: RobotModel, qd: np.ndarray, t: float) -> float | None:
        """d/dt of hdot at zero joint acceleration (torque mode, eq. 48)."""
        acc = model.drift(self.frame, qd)
        if acc is None:
            return None
        i = self.AXES[self.axis]
        e = float(model.position(self.frame)[i] - self.target.value(t)[0])
        v = float(model.jacobian(self.frame)[i] @ qd - self.target.rate(t)[0])
        return -self.k * (v * v + e * float(acc[i] - self.target.acceleration(t)[0]))
