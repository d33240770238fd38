"""The ESB QPs over x = [u, delta, v] (u: input, delta: task slacks, v: priority relaxation).

  eq. (7)  unprioritized:  min ||u||^2 + l ||delta||^2         s.t. a_i u + delta_i >= b_i
  eq. (12) fixed:          ... and K delta <= 0
  eq. (13) relaxed:        min ||u||^2 + l_delta ||delta||^2 + l_v ||v||^2  s.t. ...  K delta <= V v
Safety rows a_s u >= b_s are hard; lo <= u <= hi are input bounds. Rows come from the caller
(kinematic or dynamic model), so one assembly serves both. Set up once per stack (fixed sparsity), ahead
of its first solve when the caller has the time (StackQP.prepare_step), updated in place each cycle; every
solution is checked against the constraints before it is returned.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import Enum

import numpy as np

from esb_core.solvers import QPResult, QPSolver, make_solver
from esb_core.stack import prioritization_matrix, relaxation_matrix

CONSTRAINT_TOL = 1e-6


class Prioritization(Enum):
    """Which of the paper's QPs a PrioritizedQP solves."""

    NONE = "none"  # eq. (7)
    FIXED = "fixed"  # eq. (12)
    RELAXED = "relaxed"  # eq. (13)


@dataclass
class QPWeights:
    """Cost weights of QPs (7), (12) and (13), and kappa of K (eq. 14) and V (eq. 15)."""

    l: float = 1e3  # slack weight of eqs. (7) and (12)
    l_delta: float = 10.0  # slack weight of eq. (13)
    l_v: float = 1.0  # relaxation weight of eq. (13); priorities hold when l_v kappa^2 >> l_delta
    kappa: float = 100.0


@dataclass
class QPSolution:
    """One stack's answer: the input u, the task slacks delta (one per stack task, in stack order) and the
    prioritisation relaxation v of eq. (13); ok False (with u = 0) when no checked solution was found."""

    u: np.ndarray
    delta: np.ndarray
    v: np.ndarray
    ok: bool
    status: str
    max_violation: float


class StackQP(ABC):
    """The QP interface the controller drives, once per stack and cycle: the ESB QP (PrioritizedQP) and the
    strict-hierarchy baseline (esb_core.hqp.HierarchicalQP) both implement it.

    Rows: task_a (M, n_u) u + delta >= task_b, one per stack task in priority order; safety_a (S, n_u)
    u >= safety_b, hard. The input cost is |u - u_ref|^2 (u_ref = 0 unless set_reference is called)."""

    n_u: int

    @abstractmethod
    def solve(
        self,
        task_a: np.ndarray,
        task_b: np.ndarray,
        safety_a: np.ndarray | None = None,
        safety_b: np.ndarray | None = None,
    ) -> QPSolution:
        """Solve at these rows; never raises for bad numbers (ok False with the reason in status)."""

    @abstractmethod
    def set_reference(self, u_ref: np.ndarray) -> None:
        """Make the input cost |u - u_ref|^2 from the next solve on (torque mode: u_ref = tau_n)."""

    @abstractmethod
    def sizes(self) -> list[tuple[int, int]]:
        """(variables, constraints) of each QP one solve() solves; box bounds count as constraints."""

    def prepare_step(self) -> bool:
        """Do one piece of the set-up the first solve would otherwise do (one solver's structures, or its
        set-up and factorization); False once nothing is left. For a real-time caller's idle time: a QP
        prepared ahead answers its first solve as fast as any later one, and exactly as an unprepared one
        would (the pieces use no cycle data)."""
        return False

    @property
    def prepared(self) -> bool:
        """True when prepare_step has nothing left to do."""
        return True


class PrioritizedQP(StackQP):
    """QP (7), (12) or (13) of one stack over x = [u, delta, v], set up once (fixed sparsity) and updated in
    place each cycle. Every solution is checked against the constraints (CONSTRAINT_TOL, relative) before it
    is returned; a solution the primary solver cannot deliver goes to an exact active-set fallback (DAQP)."""

    def __init__(
        self,
        n_u: int,
        n_tasks: int,
        n_safety: int,
        prioritization: Prioritization,
        weights: QPWeights,
        u_lower=None,
        u_upper=None,
        solver: str | QPSolver = "osqp",
        K: np.ndarray | None = None,
        u_weight=None,
        fallback: str | None = "daqp",
    ):
        self.n_u, self.M, self.S = n_u, n_tasks, n_safety
        self.mode, self.weights = prioritization, weights
        M = n_tasks
        self.K = np.zeros((0, M))
        self.V = np.zeros((0, 0))
        if prioritization is not Prioritization.NONE and M > 1:
            self.K = prioritization_matrix(M, weights.kappa) if K is None else np.asarray(K, float)
            if prioritization is Prioritization.RELAXED:
                self.V = relaxation_matrix(M, weights.kappa)
        self.n_v = self.V.shape[0]
        n = n_u + M + self.n_v
        l_delta = weights.l_delta if prioritization is Prioritization.RELAXED else weights.l
        w_u = np.ones(n_u) if u_weight is None else np.asarray(u_weight, float)
        self.P = 2.0 * np.diag(np.concatenate([w_u, np.full(M, l_delta), np.full(self.n_v, weights.l_v)]))
        self.has_bounds = u_lower is not None or u_upper is not None
        lo_u = np.full(n_u, -np.inf) if u_lower is None else np.asarray(u_lower, float)
        hi_u = np.full(n_u, np.inf) if u_upper is None else np.asarray(u_upper, float)
        nk = self.K.shape[0]
        m = M + n_safety + nk + (n_u if self.has_bounds else 0)
        self.A = np.zeros((m, n))
        pattern = np.zeros((m, n), dtype=bool)
        pattern[: M + n_safety, :n_u] = True  # task and safety gradients
        pattern[np.arange(M), n_u + np.arange(M)] = True
        self.A[np.arange(M), n_u + np.arange(M)] = 1.0
        r = M + n_safety
        self.A[r : r + nk, n_u : n_u + M] = self.K
        if self.n_v:
            self.A[r : r + nk, n_u + M :] = -self.V
        pattern[r : r + nk, n_u:] = self.A[r : r + nk, n_u:] != 0
        if self.has_bounds:
            self.A[r + nk :, :n_u] = np.eye(n_u)
            pattern[r + nk :, :n_u] = np.eye(n_u, dtype=bool)
        self.lo = np.full(m, -np.inf)
        self.hi = np.full(m, np.inf)
        self.hi[r : r + nk] = 0.0
        if self.has_bounds:
            self.lo[r + nk :], self.hi[r + nk :] = lo_u, hi_u
        self.c = np.zeros(n)
        self._pattern = pattern
        self.solver = make_solver(solver) if isinstance(solver, str) else solver
        # A second, exact active-set solver for the rare problems the first cannot solve (OSQP at tight
        # tolerance on ill-conditioned priority rows): handled, reported, never commanded blind.
        self.fallback = None
        if fallback and fallback != self.solver.name:
            self.fallback = make_solver(fallback)
        self.fallbacks = 0
        self._sizes = [(n, m)]
        self._pending = [self._set_up, self._factorize]  # prepare_step's pieces, in order

    @property
    def prepared(self) -> bool:
        return not self._pending

    def prepare_step(self) -> bool:
        if not self._pending:
            return False
        self._pending.pop(0)()
        return True

    def _set_up(self) -> None:
        """The solvers' structures (the fixed sparsity pattern of A, P's factors)."""
        self.solver.setup(self.P, self._pattern)
        if self.fallback is not None:
            self.fallback.setup(self.P, self._pattern)

    def _factorize(self) -> None:
        """The primary solver's set-up on placeholder data (QPSolver.prepare: a zero linear cost, 1 wherever a
        row may have an entry, the structural bounds), never this cycle's: the first solve then costs what any
        other does, and answers the same whenever the preparation ran."""
        placeholder = np.where(self._pattern, np.where(self.A != 0, self.A, 1.0), 0.0)
        self.solver.prepare(np.zeros_like(self.c), placeholder, self.lo, self.hi)

    def set_reference(self, u_ref: np.ndarray) -> None:
        n = self.n_u
        self.c[:n] = -self.P[:n, :n] @ u_ref

    def sizes(self) -> list[tuple[int, int]]:
        return self._sizes

    def solve(
        self,
        task_a: np.ndarray,
        task_b: np.ndarray,
        safety_a: np.ndarray | None = None,
        safety_b: np.ndarray | None = None,
    ) -> QPSolution:
        """Rows: task_a (M, n_u) u + delta >= task_b; safety_a (S, n_u) u >= safety_b."""
        while self._pending:  # not prepared ahead: the same set-up, now
            self.prepare_step()
        M, S, n_u = self.M, self.S, self.n_u
        A, lo = self.A, self.lo
        if M:
            A[:M, :n_u] = task_a
            lo[:M] = task_b
        if S:
            A[M : M + S, :n_u] = safety_a
            lo[M : M + S] = safety_b
        if not (np.isfinite(A).all() and np.isfinite(lo[: M + S]).all()):
            return self._failed("non-finite constraint data")
        sol, _ = self._solve_with(self.solver)
        if not sol.ok and self.fallback is not None:
            self.fallbacks += 1
            second, res = self._solve_with(self.fallback)
            second.status = f"{sol.status}; fallback {second.status}"
            if second.ok and res is not None and res.x is not None:
                self.solver.warm_start(res.x, res.duals)  # the next cycle starts from the exact answer
            sol = second
        return sol

    def _solve_with(self, solver: QPSolver) -> tuple[QPSolution, QPResult | None]:
        n_u, M, A, lo = self.n_u, self.M, self.A, self.lo
        res = solver.solve(self.c, A, lo, self.hi)
        x = res.x
        if not res.ok or x is None:  # x is None unless ok (QPResult); a solution without x is none
            return self._failed(f"{solver.name}: {res.status}"), None
        Ax = A @ x
        violation = max(float((lo - Ax).max(initial=0.0)), float((Ax - self.hi).max(initial=0.0)))
        scale = max(1.0, float(np.abs(lo[np.isfinite(lo)]).max(initial=1.0)))
        if violation > CONSTRAINT_TOL * scale:
            return self._failed(f"{solver.name}: solution violates constraints by {violation:.2e}"), None
        return (
            QPSolution(x[:n_u], x[n_u : n_u + M], x[n_u + M :], True, f"{solver.name}: {res.status}", violation),
            res,
        )

    def _failed(self, status: str) -> QPSolution:
        return QPSolution(np.zeros(self.n_u), np.zeros(self.M), np.zeros(self.n_v), False, status, np.inf)
