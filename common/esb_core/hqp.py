"""The HQP baseline (paper VI-F, after Kim et al., RA-L 2019 [23]): a strict hierarchy, one QP per level.

For a stack T1 < T2 < ... < TM with rows a_i u + w_i >= b_i, level k solves

    min |w_k|^2 + rho_k |u - u_ref|^2   s.t.  a_k u + w_k >= b_k,
                                      a_i u >= b_i - w_i*   (i < k, optimal slacks frozen),
                                      safety rows a_s u >= b_s,  u_lower <= u <= u_upper  (hard)

and a last level minimises |u - u_ref|^2 (u_ref: the nominal torque) subject to every frozen row:
M + 1 QPs per stack. A lower level can never degrade a higher one (up to the solver tolerance).

rho_1 = eps only makes the top QP strictly convex (DAQP needs it): the top task is met exactly when it
can be, its slack biased by O(eps). The lower levels are damped, rho_k = damping (k > 1), as in damped
HQP: a task that conflicts with the frozen rows above it trades its slack against the input, as ESB's
QP does. With rho_k = eps such a level is almost an LP in u: its optimum sits on a vertex of the frozen
and safety rows, jumps between vertices as the rows move (bursts of tens of Nm per cycle), and the
frozen row it leaves makes the next level's feasible set degenerate (DAQP then reports it infeasible).

Continuous transition: the controller solves the hierarchies of both stacks and blends their inputs as
in Prop. 7 (u = s u_1 + (1 - s) u_2), so a swap costs 2 (M + 1) QPs per cycle. Kim et al. use
activation parameters inside one hierarchy instead; blending keeps the two methods' transitions
identical so the comparison isolates the cost of the hierarchy itself.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

import numpy as np

from esb_core.controller import ControllerConfig, EsbController, QPFactory
from esb_core.models.base import RobotModel
from esb_core.qp import Prioritization, PrioritizedQP, QPSolution, QPWeights, StackQP
from esb_core.tasks.base import Task
from esb_core.torque import TorqueBound, TorqueConfig, TorqueRows

REGULARISATION = 1e-6  # eps
DAMPING = 1.0  # rho_k of the levels below the top: |w|^2 and |u - u_ref|^2 weighted as in ESB's QP with l_delta = 1
FREEZE_TOL = 1e-7  # frozen rows are loosened by this (relative) so solver round-off cannot make them infeasible


class HierarchicalQP(StackQP):
    """The M + 1 QPs of one stack's strict hierarchy (levels, then the last level); a StackQP, so the ESB
    controller runs it in place of the ESB QP."""

    def __init__(
        self,
        n_u: int,
        n_levels: int,
        n_safety: int,
        u_lower=None,
        u_upper=None,
        solver: str = "osqp",
        damping: float = DAMPING,
    ):
        self.n_u, self.M, self.S = n_u, n_levels, n_safety
        self.levels = [
            PrioritizedQP(
                n_u,
                1,
                n_safety + k,
                Prioritization.NONE,
                QPWeights(l=1.0),
                u_lower,
                u_upper,
                solver,
                u_weight=np.full(n_u, damping if k else REGULARISATION),
            )
            for k in range(n_levels)
        ]
        self.final = PrioritizedQP(
            n_u, 0, n_safety + n_levels, Prioritization.NONE, QPWeights(), u_lower, u_upper, solver
        )

    def set_reference(self, u_ref: np.ndarray) -> None:
        for qp in (*self.levels, self.final):
            qp.set_reference(u_ref)

    def sizes(self) -> list[tuple[int, int]]:
        return [size for qp in (*self.levels, self.final) for size in qp.sizes()]

    def prepare_step(self) -> bool:
        """One piece of one level's set-up (StackQP.prepare_step), the levels in order."""
        return any(qp.prepare_step() for qp in (*self.levels, self.final))

    @property
    def prepared(self) -> bool:
        return all(qp.prepared for qp in (*self.levels, self.final))

    def solve(
        self,
        task_a: np.ndarray,
        task_b: np.ndarray,
        safety_a: np.ndarray | None = None,
        safety_b: np.ndarray | None = None,
    ) -> QPSolution:
        hard_a = np.zeros((0, self.n_u)) if safety_a is None else np.asarray(safety_a, float)
        hard_b = np.zeros(0) if safety_b is None else np.asarray(safety_b, float)
        slacks = np.zeros(self.M)
        for k, qp in enumerate(self.levels):
            sol = qp.solve(task_a[k : k + 1], task_b[k : k + 1], hard_a, hard_b)
            if not sol.ok:
                return self._failed(f"level {k + 1}: {sol.status}")
            slacks[k] = max(float(sol.delta[0]), 0.0)
            frozen_b = task_b[k] - slacks[k] - FREEZE_TOL * (1.0 + abs(task_b[k]))
            hard_a, hard_b = np.vstack([hard_a, task_a[k]]), np.append(hard_b, frozen_b)
        sol = self.final.solve(np.zeros((0, self.n_u)), np.zeros(0), hard_a, hard_b)
        if not sol.ok:
            return self._failed(f"last level: {sol.status}")
        return QPSolution(sol.u, slacks, np.zeros(0), True, sol.status, sol.max_violation)

    def _failed(self, status: str) -> QPSolution:
        return QPSolution(np.zeros(self.n_u), np.zeros(self.M), np.zeros(0), False, status, np.inf)


def hierarchy_factory(solver: str = "osqp", damping: float = DAMPING, box: np.ndarray | None = None) -> QPFactory:
    """A QP factory (EsbController's qp_factory) giving every stack the strict hierarchy of HierarchicalQP.

    Velocity mode (box None): each level has the controller's input bounds (the joint velocity limits),
    as the ESB QP does. Torque mode: box is |u_j| <= box_j in every level, whatever bounds the controller
    passes. damping: rho_k of the lower levels, 1 / l_delta to weigh slack and input as ESB's QP (13)."""

    def hierarchy(n_u: int, size: int, n_safety: int, lo: np.ndarray | None, hi: np.ndarray | None) -> StackQP:
        if box is not None:
            lo, hi = -box, box
        return HierarchicalQP(n_u, size, n_safety, lo, hi, solver, damping)

    return hierarchy


def hqp_velocity_controller(
    model: RobotModel, tasks: Iterable[Task] = (), config: ControllerConfig | None = None
) -> EsbController:
    """The kinematic rows (u = qdot, as the live system runs) solved by HQP: the baseline of `esb up
    --controller hqp`. The lower levels' damping is 1 / l_delta of config.weights, as in torque mode."""
    config = config or ControllerConfig()
    factory = hierarchy_factory(config.solver, 1.0 / config.weights.l_delta)
    return EsbController(model, tasks, config, qp_factory=factory)


def hqp_torque_controller(
    model: RobotModel, tasks: Iterable[Task] = (), config: TorqueConfig | None = None
) -> EsbController:
    """The torque-mode rows (TorqueRows) solved by HQP, torque bounds as hard boxes |tau_j| <= u_max in every
    level (so no bound is applied afterwards: a blend of two points of the box stays inside it).

    The lower levels' damping is 1 / l_delta: their slack and the torque are weighted as in ESB's QP (13).
    """
    # The boxes in every level are its torque bound: nothing is applied after the QPs, whatever config.bound says.
    config = replace(config or TorqueConfig(), bound=TorqueBound.NONE)
    hierarchy = hierarchy_factory(config.solver, 1.0 / config.weights.l_delta, np.full(model.nq, config.u_max))
    return EsbController(model, tasks, config, rows=TorqueRows(model, config), qp_factory=hierarchy)
