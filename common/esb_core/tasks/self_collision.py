"""Self-collision: h_k = d_k(q) - d_min for pairs of the arm's own collision bodies, dh/dq = n^T (J_j(p_j) -
J_i(p_i)) from the witness points p_i, p_j and the normal n from body i to body j (esb_core.models.collision).
The pairs: those named (by link), or every pair on non-adjacent links the model does not exclude (its default
list: the arm's links that touch in every posture are excluded where the arm is built, esb_robots)."""

from __future__ import annotations

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.models.collision import Closest, PairDistances
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.tasks.base import TaskSpecError
from esb_core.tasks.collision import CollisionTask
from esb_core.tasks.fields import Names, param


class SelfCollisionTask(CollisionTask, type_name="self_collision"):
    """h_k = d_k - d_min [m] for pairs of the arm's bodies (module docstring); hard rows by default."""

    d_min: float = param(default=0.01, doc="the least distance allowed [m]")
    pairs: Names | None = param(default=None, doc='link pairs "link_a:link_b" (default: the arm\'s list)')

    def __post_init__(self) -> None:
        """Each pair names two links."""
        super().__post_init__()
        for k, pair in enumerate(self.pairs or ()):
            a, sep, b = pair.partition(":")
            if not sep or not a or not b or a == b:
                raise TaskSpecError(f'must be "link_a:link_b" of two links, got {pair!r}', ("pairs", k), self.name)
        self._pairs: list[tuple[int, int]] = []
        self._names: list[str] = []
        self._distances: PairDistances | None = None  # the pairs' C++ path, made at the first evaluation

    def validate(self, model: RobotModel) -> None:
        """The model has collision bodies, on the links the pairs name; at least one pair."""
        geometry = self.geometry(model)
        if self.pairs is None:
            pairs = geometry.self_pairs()
        else:
            pairs = []
            for k, pair in enumerate(self.pairs):
                a, _, b = pair.partition(":")
                try:
                    pairs += [(i, j) for i in geometry.indices([a]) for j in geometry.indices([b])]
                except ValueError as exc:
                    raise TaskSpecError(str(exc), ("pairs", k), self.name) from None
        if not pairs:
            raise TaskSpecError("no pair of bodies to keep apart", ("pairs",), self.name)
        self._pairs = pairs
        self._distances = None
        self._names = [f"{geometry.names[i]}|{geometry.names[j]}" for i, j in pairs]

    def pair_values(self, model: PinocchioModel, t: float) -> list[tuple[Closest, np.ndarray, float, str, str]]:
        """Every pair's distance in one C++ call and the gradients as arrays (PairDistances); a pair farther apart
        than `detect` is the constant far row all the same."""
        if not self._pairs:
            self.validate(model)
        geometry = self.geometry(model)
        if self._distances is None or self._distances.geometry is not geometry:
            self._distances = PairDistances(geometry, self._pairs)
        pairs = self._distances
        d, p1, p2, n = pairs.distances(model.model, model.data)
        far = d > self.detect
        grads = pairs.gradients(model.data, model.stamp, p1, p2, n)
        d = np.where(far, self.detect, d)  # a far pair: CollisionTask.far's row, d = detect and no gradient
        grads[far] = 0.0
        names = geometry.names
        return [
            (Closest(float(d[k]), p1[k], p2[k], n[k]), grads[k], 0.0, names[i], names[j])
            for k, (i, j) in enumerate(self._pairs)
        ]

    def pair_names(self) -> list[str]:
        return list(self._names)
