"""The conflict fields of the controller status: which tasks yield this cycle and, refreshed every few cycles,
the Table I relations of the target stack (esb_core.stack_analysis), so `esb status`, the recorder and
`esb log info` can say which tasks conflict and which one gives way.

Yielding comes from the slacks the controller's own QP returned this cycle (nothing is solved again); the
relations from the gradients the step already evaluated, recomputed every RELATIONS_PERIOD cycles and at once
when the target stack changes, and carried in every status with the sim time they were computed at.
"""

from __future__ import annotations

from esb_core.controller import ControlStep
from esb_core.stack import Stack
from esb_core.stack_analysis import PairRelation, pair_relations, yielding
from esb_runtime import kinds
from esb_runtime.msgs import esb_pb2 as pb

RELATIONS_PERIOD = 100  # cycles between two Table I evaluations (0.3 s at 3 ms)


class ConflictReport:
    """Fills ControllerStatus.yielding, conflict_tol, relations and relations_stamp, cycle after cycle."""

    def __init__(self, conflict_tol: float):
        self.conflict_tol = conflict_tol
        self._relations: list[PairRelation] = []
        self._stamp = 0.0
        self._stack: Stack | None = None
        self._age = 0  # cycles since the relations were computed

    def fill(self, status: pb.ControllerStatus, step: ControlStep, target: Stack, t: float) -> None:
        """step: this cycle's; target: the stack being blended in (its tasks, in priority order, are step.delta's)."""
        status.conflict_tol = self.conflict_tol
        status.yielding.extend(yielding(step.delta, self.conflict_tol))
        self._age += 1
        if target != self._stack or self._age >= RELATIONS_PERIOD:
            gradients = {n: step.values[n].dh_dq[0] for n in target.tasks if n in step.values}
            self._relations, self._stamp, self._stack, self._age = pair_relations(gradients), t, target, 0
        for r in self._relations:
            status.relations.add(
                first=r.first,
                second=r.second,
                relation=kinds.relation(r.relation),
                angle_deg=r.angle_deg,
            )
        status.relations_stamp = self._stamp
