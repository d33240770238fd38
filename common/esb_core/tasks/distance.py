"""Clearance from one obstacle: h_i = d_i(q, t) - d_min for each of the arm's collision bodies i (or those on the
given links) against a sphere, box, capsule, cylinder or plane, possibly moving (the position is a trajectory, as
a target is). dh/dq = -n^T J_i(p_i), dh/dt = n^T dc/dt with n the normal from the body to the obstacle, p_i the
body's witness point and c the obstacle's position (esb_core.models.collision).

The obstacle is one of the world's, by name (`obstacle: box`, esb_core.obstacles: looked up at each evaluation, so a
move applies at once), or the task's own, given inline (shape, size, position, rpy: the obstacle's fields, read and
checked by esb_core.obstacles.Obstacle) and named after the task."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.models.collision import PRIMITIVES, Closest, PairDistances
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.tasks.base import TaskSpecError
from esb_core.tasks.collision import CollisionTask
from esb_core.tasks.fields import Names, param
from esb_core.tasks.trajectory import Trajectory

if TYPE_CHECKING:
    from esb_core.obstacles import Obstacle

INLINE = ("shape", "position", "size", "rpy")  # the fields of an obstacle given inline


class DistanceTask(CollisionTask, type_name="distance"):
    """h_i = d_i - d_min [m] between the arm's bodies and one obstacle (module docstring); hard rows by default."""

    obstacle: str | None = param(default=None, doc="the world's obstacle to keep away from (esb obstacle list)")
    shape: str | None = param(default=None, doc="an obstacle of the task's own: its shape", choices=PRIMITIVES)
    position: Trajectory | None = param(
        default=None, doc="an obstacle of the task's own: its centre [m], a list or {type: linear|sine, ...}", size=3
    )
    size: np.ndarray | None = param(
        default=None,
        doc="an obstacle of the task's own: [m] sphere [r], box [half x, y, z], capsule, cylinder [r, half length]",
        positive=True,
    )
    rpy: np.ndarray | None = param(default=None, doc="an obstacle of the task's own: [roll, pitch, yaw] [rad]", size=3)
    links: Names | None = param(default=None, doc="the links whose bodies count (default: every moving one)")

    def __post_init__(self) -> None:
        """Either `obstacle` or an obstacle of its own (shape and position, its checks esb_core.obstacles')."""
        super().__post_init__()
        from esb_core.obstacles import Obstacle, ObstacleError  # esb_core.obstacles reads its fields as tasks do

        given = [key for key in INLINE if getattr(self, key) is not None]
        self._own: Obstacle | None = None
        if self.obstacle is not None:
            if given:
                raise TaskSpecError(
                    f"give the world's obstacle or one of the task's own ({', '.join(given)}), not both",
                    (given[0],),
                    self.name,
                )
        elif self.shape is None or self.position is None:
            missing = "shape" if self.shape is None else "position"
            raise TaskSpecError(
                "missing; give `obstacle` (a name from esb obstacle list) or the task's own shape and position",
                (missing,),
                self.name,
            )
        else:
            try:
                self._own = Obstacle(
                    self.name,
                    shape=self.shape,
                    position=self.position,
                    size=self.size,
                    rpy=np.zeros(3) if self.rpy is None else self.rpy,
                )
            except ObstacleError as exc:
                raise TaskSpecError(exc.reason, exc.path, self.name) from None
        self._bodies: list[int] = []
        self._names: list[str] = []
        self._distances: PairDistances | None = None  # the pairs' C++ path, made again for a new obstacle

    def body(self, model: RobotModel) -> Obstacle:
        """The obstacle now: the task's own, or the world's of that name (TaskSpecError when it has none)."""
        if self._own is not None:
            return self._own
        obstacles = getattr(model, "obstacles", None)
        found = None if obstacles is None or self.obstacle not in obstacles else obstacles.get(self.obstacle)
        if found is None:
            known = ", ".join(obstacles.names()) if obstacles is not None else ""
            raise TaskSpecError(
                f"no obstacle named {self.obstacle!r}; the obstacles: {known or 'none'} (esb obstacle add)",
                ("obstacle",),
                self.name,
            )
        return found

    def validate(self, model: RobotModel) -> None:
        """The model has collision bodies, on the links named (default: every body a joint moves), and the
        obstacle named."""
        self.body(model)
        geometry = self.geometry(model)
        try:
            bodies = geometry.indices(self.links)
        except ValueError as exc:
            raise TaskSpecError(str(exc), ("links",), self.name) from None
        self._bodies = [i for i in bodies if self.links is not None or geometry.joints[i] != 0]
        self._names = [geometry.names[i] for i in self._bodies]
        self._distances = None

    def pair_values(self, model: PinocchioModel, t: float) -> list[tuple[Closest, np.ndarray, float, str, str]]:
        if not self._bodies:
            self.validate(model)
        geometry = self.geometry(model)
        body = self.body(model)  # once per evaluation: a move between cycles is seen whole
        pairs = self._distances
        if pairs is None or pairs.geometry is not geometry or pairs.world is not body.body:  # a new obstacle
            pairs = self._distances = PairDistances(
                geometry, [(i, PairDistances.WORLD) for i in self._bodies], body.body
            )
        transform, velocity = body.transform(t), body.position.rate(t)
        d, p1, p2, n = pairs.distances(model.model, model.data, transform)
        far = d > self.detect
        dd_dq = pairs.gradients(model.data, model.stamp, p1, p2, n)  # -n^T J_i(p1): the obstacle's part is zero
        dd_dt = n @ velocity
        d = np.where(far, self.detect, d)  # a far pair: CollisionTask.far's row, d = detect and no gradient
        dd_dq[far], dd_dt[far] = 0.0, 0.0
        return [
            (Closest(float(d[k]), p1[k], p2[k], n[k]), dd_dq[k], float(dd_dt[k]), name, body.name)
            for k, name in enumerate(self._names)
        ]

    def pair_names(self) -> list[str]:
        other = self.obstacle or self.name
        return [f"{name}|{other}" for name in self._names]
