"""What a stack will do at one configuration, in the paper's terms: which of its tasks conflict and which give way.

* Table I (Definitions 6-8) for every pair of the stack's tasks at q: orthogonal, independent or dependent,
  with the angle between their gradients dh/dq (esb_core.analysis.classify_pair).
* The stack's QP solved once, as the controller would in that cycle (the same rows, the same QP kind: ESB's
  QP 13 or the HQP baseline): a task whose slack delta exceeds `delta_tol` is *yielding*, given up by the
  relaxed stack in favour of the tasks above it (or of the safety rows and input bounds, for the top task).
* Prop. 6: the rank condition (24), rank(K_bar Sigma^T dh/dq) >= |I| - 1, at the QP's active set I (velocity
  mode, ESB's prioritized QP only: HQP has no K).

Pure: the controller service uses pair_relations and yielding for its status, `esb stack analyze` the rest.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from esb_core.analysis import ActiveSet, RankCondition, active_set, classify_pair, rank_condition
from esb_core.controller import EsbController
from esb_core.qp import PrioritizedQP
from esb_core.stack import Stack

DELTA_TOL = 1e-3  # a task with delta above this yields (delta is in the units of its row: h per second)
RELATION_TOL = 1e-2  # |cos| below it: orthogonal; |sin| below it: dependent (about 0.6 degrees)
UNDEFINED = "undefined"  # Table I needs non-zero gradients: a task met exactly (h = 0 at its optimum) has none


@dataclass(frozen=True)
class PairRelation:
    """Table I for tasks `first` (the higher priority) and `second` at one configuration."""

    first: str
    second: str
    relation: str  # ORTHOGONAL, INDEPENDENT, DEPENDENT or UNDEFINED
    angle_deg: float  # between dh_first/dq and dh_second/dq, 0..180 (NaN when UNDEFINED)


def pair_relations(gradients: Mapping[str, np.ndarray], tol: float = RELATION_TOL) -> list[PairRelation]:
    """Table I for every pair of `gradients` (name -> dh/dq, 1 x N or N, in priority order)."""
    names = list(gradients)
    flat = {name: np.asarray(g, float).ravel() for name, g in gradients.items()}
    out = []
    for i, first in enumerate(names):
        for second in names[i + 1 :]:
            a, b = flat[first], flat[second]
            na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
            if na < 1e-12 or nb < 1e-12:
                out.append(PairRelation(first, second, UNDEFINED, math.nan))
                continue
            cos = min(max(float(a @ b) / (na * nb), -1.0), 1.0)
            out.append(PairRelation(first, second, classify_pair(a, b, tol), math.degrees(math.acos(cos))))
    return out


def yielding(delta: Mapping[str, float], tol: float = DELTA_TOL) -> list[str]:
    """The tasks whose slack exceeds tol: the ones the relaxed stack gives up (in the mapping's order)."""
    return [name for name, d in delta.items() if d > tol]


@dataclass(frozen=True)
class TaskOutcome:
    """One stack task after the QP: its h, slack delta, and whether its row is active (a u + delta = b)."""

    name: str
    priority: int  # 0 = highest
    h: float
    delta: float
    active: bool
    yielding: bool


@dataclass(frozen=True)
class StackAnalysis:
    """The analysis of one stack at one configuration (q, t); see the module docstring."""

    stack: Stack  # as asked
    t: float
    q: np.ndarray
    tasks: list[TaskOutcome]  # the tasks analysed (the stack less the suspended ones), highest priority first
    suspended: list[str]  # stack tasks unavailable at t (a look-at without a measurement): left out, as live
    relations: list[PairRelation]
    active: ActiveSet | None  # None when the QP failed
    rank: RankCondition | None  # None when (24) does not apply (HQP, torque mode, fewer than two tasks)
    qp_ok: bool
    qp_status: str
    qp_count: int  # QPs solved for the answer (1 for ESB, M + 1 for HQP)
    u: np.ndarray
    delta_tol: float

    @property
    def yielding(self) -> list[str]:
        """Names of the yielding tasks, highest priority first."""
        return [t.name for t in self.tasks if t.yielding]

    def relation(self, a: str, b: str) -> PairRelation | None:
        """The relation of tasks a and b, in either order."""
        return next((r for r in self.relations if {r.first, r.second} == {a, b}), None)

    def sentences(self) -> list[str]:
        """The analysis in plain words, one finding per line."""
        lines = []
        if not self.qp_ok:
            return [f"the stack's QP failed ({self.qp_status}): the controller would command u = 0 and hold q_d"]
        above: list[TaskOutcome] = []
        for task in self.tasks:
            if task.yielding and above:
                why = ", ".join(self._with_relation(task.name, other.name) for other in above)
                lines.append(f"{task.name} conflicts with {why}: {task.name} yields, δ = {task.delta:.3g}")
            elif task.yielding:
                lines.append(
                    f"{task.name} (top priority) yields to the safety rows or input bounds: δ = {task.delta:.3g}"
                )
            else:
                lines.append(f"{task.name} is met: δ = {task.delta:.2g} (h = {task.h:.3g})")
            above.append(task)
        for name in self.suspended:
            lines.append(f"{name} is unavailable now (no fresh measurement) and left out, as the controller does")
        if self.rank is not None:
            verdict = (
                "holds"
                if self.rank.holds
                else "fails here (allowed at isolated configurations: the steady state of two dependent tasks "
                "is one, x* of Example 2)"
            )
            rank, required = self.rank.rank, self.rank.required
            lines.append(f"Prop. 6: rank(K̄ Σᵀ ∂h/∂q) = {rank}, |I| - 1 = {required}: condition (24) {verdict}")
        return lines

    def _with_relation(self, name: str, other: str) -> str:
        r = self.relation(name, other)
        if r is None or r.relation == UNDEFINED:
            return f"{other} (∂h/∂q = 0 for one of them)"
        return f"{other} ({r.relation} at this q, {r.angle_deg:.1f}°)"

    def to_dict(self) -> dict[str, Any]:
        """For --json: every figure above, plain types."""
        return {
            "stack": str(self.stack),
            "t": self.t,
            "q": self.q.tolist(),
            "qp": {"ok": self.qp_ok, "status": self.qp_status, "count": self.qp_count},
            "u": self.u.tolist(),
            "delta_tol": self.delta_tol,
            "tasks": [vars(t) for t in self.tasks],
            "suspended": self.suspended,
            "yielding": self.yielding,
            "relations": [vars(r) for r in self.relations],
            "active_set": None
            if self.active is None
            else {"tasks": self.active.tasks.tolist(), "priorities": self.active.priorities.tolist()},
            "rank_condition": None if self.rank is None else vars(self.rank),
            "sentences": self.sentences(),
        }


def analyze_stack(
    controller: EsbController,
    q: np.ndarray,
    t: float,
    stack: Stack | None = None,
    qd: np.ndarray | None = None,
    delta_tol: float = DELTA_TOL,
    relation_tol: float = RELATION_TOL,
) -> StackAnalysis:
    """Analyse `stack` (default: the controller's) at (q, t) with a fresh QP of the controller's kind; the
    controller's own QPs and transition are left alone (its model is updated to q). StackError for a stack
    the controller cannot run."""
    c = controller
    stack = c.stack if stack is None else stack
    stack.check(c.tasks, c.safety)
    q = np.asarray(q, float)
    suspended = [n for n in stack.tasks if not (c.tasks[n].available(t) and c.tasks[n].can_evaluate())]
    effective = stack.without(suspended)
    rows = c.rows
    if rows.needs_cycle_state:
        available = {n: task for n, task in c.tasks.items() if task.available(t)}
        rows.begin_cycle(c.model, q, np.zeros_like(q) if qd is None else qd, t, available | c.safety)
    c.model.update(q)
    values = {n: c.tasks[n].evaluate(c.model, t) for n in effective.tasks}
    safety = {n: task.evaluate(c.model, t) for n, task in c.safety.items()}
    a, b = rows.task_rows(effective, values, c.tasks)
    safety_a, safety_b = rows.safety_rows(safety, c.safety)
    qp = c.new_stack_qp(len(effective))
    reference = rows.reference()
    if reference is not None:
        qp.set_reference(reference)
    sol = qp.solve(a, b, safety_a, safety_b)
    gradients = {n: values[n].dh_dq[0] for n in effective.tasks}
    relations = pair_relations(gradients, relation_tol)
    active, rank = None, None
    if sol.ok:
        K = qp.K if isinstance(qp, PrioritizedQP) else np.zeros((0, len(effective)))
        Vv = qp.V @ sol.v if isinstance(qp, PrioritizedQP) and qp.n_v else None
        active = active_set(a, b, sol.u, sol.delta, K, Vv)
        if K.shape[0] and rows.mode == "velocity":
            rank = rank_condition(K, np.array([gradients[n] for n in effective.tasks]), active.tasks)
    outcomes = [
        TaskOutcome(
            name,
            i,
            float(values[name].h[0]),
            float(sol.delta[i]),
            bool(active.tasks[i]) if active is not None else False,
            bool(sol.ok and sol.delta[i] > delta_tol),
        )
        for i, name in enumerate(effective.tasks)
    ]
    return StackAnalysis(
        stack,
        t,
        q,
        outcomes,
        suspended,
        relations,
        active,
        rank,
        sol.ok,
        sol.status,
        len(qp.sizes()),
        np.asarray(sol.u, float),
        delta_tol,
    )


__all__ = [
    "DELTA_TOL",
    "RELATION_TOL",
    "UNDEFINED",
    "PairRelation",
    "StackAnalysis",
    "TaskOutcome",
    "analyze_stack",
    "pair_relations",
    "yielding",
]
