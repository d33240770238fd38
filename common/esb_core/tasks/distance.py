"""Clearance from one obstacle: h_i = d_i(q, t) - d_min for each of the arm's collision bodies i (or those on the
given links) against a sphere, box, capsule, cylinder or plane, possibly moving (the position is a trajectory, as
a target is). dh/dq = -n^T J_i(p_i), dh/dt = n^T dc/dt with n the normal from the body to the obstacle, p_i the
body's witness point and c the obstacle's position (esb_core.models.collision)."""

from __future__ import annotations

import coal
import numpy as np

from esb_core.models.base import RobotModel
from esb_core.models.collision import SHAPE_SIZES, SHAPES, Closest, bounding_sphere, rpy_rotation, shape_geometry
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.tasks.base import TaskSpecError
from esb_core.tasks.collision import CollisionTask
from esb_core.tasks.fields import Names, param
from esb_core.tasks.trajectory import Trajectory


class DistanceTask(CollisionTask, type_name="distance"):
    """h_i = d_i - d_min [m] between the arm's bodies and one obstacle (module docstring); hard rows by default."""

    shape: str = param(doc="the obstacle's shape", choices=SHAPES)
    position: Trajectory = param(doc="the obstacle's centre [m]: a list, or {type: linear|sine, ...}", size=3)
    size: np.ndarray | None = param(
        default=None,
        doc="[m] sphere [r], box [half x, y, z], capsule and cylinder [r, half length]; none for a plane",
        positive=True,
    )
    rpy: np.ndarray = param(default=[0.0, 0.0, 0.0], doc="the obstacle's orientation [roll, pitch, yaw] [rad]", size=3)
    links: Names | None = param(default=None, doc="the links whose bodies count (default: every moving one)")

    def __post_init__(self) -> None:
        """size has the shape's entries; the obstacle's body is made."""
        super().__post_init__()
        need = SHAPE_SIZES[self.shape]
        got = 0 if self.size is None else self.size.size
        if got != need:
            what = "takes no size" if need == 0 else f"needs a size of {need} entr{'y' if need == 1 else 'ies'} [m]"
            raise TaskSpecError(f"a {self.shape} {what}, got {got}", ("size",), self.name)
        self._body = shape_geometry(self.shape, np.zeros(0) if self.size is None else self.size)
        self._sphere = bounding_sphere(self._body)
        self._rotation = rpy_rotation(self.rpy)
        self._bodies: list[int] = []
        self._names: list[str] = []

    def validate(self, model: RobotModel) -> None:
        """The model has collision bodies, on the links named (default: every body a joint moves)."""
        geometry = self.geometry(model)
        try:
            bodies = geometry.indices(self.links)
        except ValueError as exc:
            raise TaskSpecError(str(exc), ("links",), self.name) from None
        self._bodies = [i for i in bodies if self.links is not None or geometry.joints[i] != 0]
        self._names = [geometry.names[i] for i in self._bodies]

    def obstacle_transform(self, t: float) -> coal.Transform3s:
        """The obstacle's placement in the world at time t."""
        return coal.Transform3s(self._rotation, self.position.value(t))

    def pair_values(self, model: PinocchioModel, t: float) -> list[tuple[Closest, np.ndarray, float, str, str]]:
        if not self._bodies:
            self.validate(model)
        geometry = self.geometry(model)
        geometry.placements(model.data, model.stamp)
        obstacle, velocity = self.obstacle_transform(t), self.position.rate(t)
        centre = self._rotation @ self._sphere[0] + self.position.value(t)
        out = []
        for i, name in zip(self._bodies, self._names, strict=True):
            if geometry.lower_bound(i, centre, self._sphere[1]) > self.detect:
                out.append(self.far(geometry.centre(i), centre, name, self.name, model.nq))
                continue
            c = geometry.distance(geometry.shapes[i], geometry.transform(i), self._body, obstacle)
            dd_dq = -geometry.point_gradient(model.data, i, c.p1, c.n)
            out.append((c, dd_dq, float(c.n @ velocity), name, self.name))
        return out

    def pair_names(self) -> list[str]:
        return [f"{name}|{self.name}" for name in self._names]
