"""What the collision tasks share (esb_core.tasks.distance, esb_core.tasks.self_collision): h = d(q, t) - d_min per
pair of bodies, hard rows (safety, one per pair) or one stackable row (stability, the closest pair), and the
current closest pair for the status.

As safety (``hard: true``, the default) each pair is a row dh/dq u + dh/dt + gain h >= 0 (eq. 7 without slack): a
pair far away gives a row the QP never meets, and the rows do not switch when the closest pair does. Inside a
stack (``hard: false``) the task is one row, h = min over the pairs, whose gradient is the closest pair's (h is
continuous where the closest pair switches, its gradient jumps there). A pair farther apart than `detect` gives
h = detect - d_min, constant, below its true h, with no gradient (mink's detection distance plays the same part):
a row the QP never meets. Every pair's distance comes from one C++ call per task and cycle
(esb_core.models.collision.PairDistances). gamma(h) = gain h keeps h >= 0 forward
invariant: d never goes below d_min while the rows are feasible.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.models.collision import Closest, CollisionGeometry
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.tasks.base import Task, TaskKind, TaskSpecError, TaskValue
from esb_core.tasks.fields import param


@dataclass(frozen=True)
class PairDistance:
    """The closest pair at the last evaluation: its distance d [m] and the two bodies' names."""

    d: float
    body: str
    other: str


class CollisionTask(Task):
    """h_k = d_k(q, t) - d_min [m] for each pair k (a subclass says which: pair_values)."""

    kind = TaskKind.SAFETY  # as `hard` is by default; an instance with hard false is a stability task

    gain: float = param(default=5.0, doc="the class-K gain gamma [1/s]", positive=True, kw_only=False)
    d_min: float = param(default=0.02, doc="the least distance allowed [m]")
    hard: bool = param(default=True, doc="true: safety rows, one per pair; false: one row to put in a stack")
    detect: float = param(
        default=0.25,
        doc="[m] a pair farther apart gives h = detect - d_min and no gradient (a row that never binds)",
        positive=True,
    )

    def __post_init__(self) -> None:
        """d_min >= 0; the kind follows `hard`."""
        super().__post_init__()
        if self.d_min < 0.0:
            raise TaskSpecError(f"must be at least 0 [m], got {self.d_min:g}", ("d_min",), self.name)
        if self.detect <= self.d_min:
            raise TaskSpecError(
                f"must be more than d_min ({self.d_min:g} m), got {self.detect:g}", ("detect",), self.name
            )
        # the kind is the class's for every other task type; a collision task is either (`hard`)
        object.__setattr__(self, "kind", TaskKind.SAFETY if self.hard else TaskKind.STABILITY)
        self.closest: PairDistance | None = None  # the last evaluation's closest pair (the status reports it)

    def geometry(self, model: RobotModel) -> CollisionGeometry:
        """The model's collision bodies; TaskSpecError when it has none."""
        collision = getattr(model, "collision", None) if isinstance(model, PinocchioModel) else None
        if collision is None or len(collision) == 0:
            raise TaskSpecError(
                "this robot model has no collision bodies (its description gives none); a collision task needs them",
                (),
                self.name,
            )
        return cast(CollisionGeometry, collision)

    def pair_values(self, model: PinocchioModel, t: float) -> list[tuple[Closest, np.ndarray, float, str, str]]:
        """Each pair's (closest points, dd/dq (nq,), dd/dt, body, other body) at the model's q and time t; a pair
        farther apart than `detect` as d = detect with no gradient."""
        raise NotImplementedError

    def evaluate(self, model: RobotModel, t: float) -> TaskValue:
        """h = d - d_min per pair (hard) or of the closest pair (not hard), dh/dq and dh/dt from the witness
        points (esb_core.models.collision)."""
        pairs = self.pair_values(cast(PinocchioModel, model), t)
        k = int(np.argmin([p[0].d for p in pairs]))
        c, _, _, body, other = pairs[k]
        self.closest = PairDistance(c.d, body, other)
        if not self.hard:
            return TaskValue(np.array([c.d - self.d_min]), pairs[k][1][None, :], np.array([pairs[k][2]]))
        h = np.array([p[0].d for p in pairs]) - self.d_min
        return TaskValue(h, np.array([p[1] for p in pairs]), np.array([p[2] for p in pairs]))

    def pair_names(self) -> list[str]:
        """ "body|other" per pair, in row order (after validate)."""
        raise NotImplementedError

    def row_labels(self) -> list[str]:
        """A name per row, "task[body|other]" (hard) or the task's (not hard): what a report of the rows that made
        a QP infeasible names."""
        return [f"{self.name}[{pair}]" for pair in self.pair_names()] if self.hard else [self.name]
