"""OSQP (the paper's solver): CSC pattern fixed at setup, A's values and bounds updated in place, warm start.

Real-time budget: ADMM converges slowly on the relaxed-priority rows once kappa is large (K and V span
kappa^-1..kappa^(M-3)). Warm-started, it needs a handful of iterations in a steady stack but thousands
for much of a Prop. 7 transition, although a cold solve of the same data needs a few dozen. So each
solve gets a bounded `max_iter` and a solution counts only if its polished active set has multipliers
of the right signs; otherwise the caller's exact fallback answers, and ``warm_start`` restarts ADMM from
that answer, which keeps the next cycles short.
"""

from __future__ import annotations

import io
import sys

import numpy as np
import osqp
import scipy.sparse as sp

from esb_core.solvers.base import QPResult, QPSolver

# ADMM to eps 1e-4, then polishing solves the KKT system of the detected active set exactly: DAQP's
# solution to rounding, in far fewer iterations than a tight eps without polish. An unpolished solution
# is not returned as exact (see solve).
SETTINGS = dict(
    verbose=False,
    eps_abs=1e-4,
    eps_rel=1e-4,
    polishing=True,
    polish_refine_iter=5,
    max_iter=200,
    warm_starting=True,
    adaptive_rho=True,
    check_termination=5,
)
PROBE_ITER = 25  # budget of the solve after a failed one (see OsqpSolver._set_budget)
SIGN_TOL = 1e-6  # a multiplier this large marks its constraint as active


class _Discard(io.TextIOBase):
    def write(self, text: str) -> int:
        return len(text)


_DISCARD = _Discard()


_OSQP_INF = 1e30  # OSQP_INFTY
_POLISH_OK = 1  # info.status_polish: 1 successful, -1 unsuccessful, 0 not performed
_RETRY = (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE)


class OsqpSolver(QPSolver):
    """OSQP with SETTINGS (overridable by keyword); see the module docstring for when a solution counts."""

    name = "osqp"

    def __init__(self, **settings):
        self.settings = {**SETTINGS, **settings}
        self._solver: osqp.OSQP | None = None

    def setup(self, P: np.ndarray, pattern: np.ndarray) -> None:
        self._P = sp.csc_matrix(np.triu(P))
        self._P_inv = np.linalg.inv(np.array(P, float))
        # CSC with every pattern entry stored (explicit zeros included) so the structure never changes.
        rows, cols = np.nonzero(pattern.T)  # column-major order
        cols, rows = rows, cols
        self._rows, self._cols = rows, cols
        m, n = pattern.shape
        indptr = np.searchsorted(cols, np.arange(n + 1))
        self._A = sp.csc_matrix((np.ones(len(rows)), rows, indptr), shape=(m, n))
        self._m, self._n = m, n
        self._solver = None  # created by prepare, or by the first solve

    def prepare(self, c: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        self._A.data[:] = A[self._rows, self._cols]
        self._create(c, np.maximum(lo, -_OSQP_INF), np.minimum(hi, _OSQP_INF))

    def _create(self, c, lo, hi) -> None:
        # algebra named: the default probes for CUDA and MKL builds first, two failed imports per set-up
        self._solver = osqp.OSQP(algebra="builtin")
        self._solver.setup(P=self._P, q=c, A=self._A, l=lo, u=hi, **self.settings)
        self._ext = self._solver._solver  # the compiled solver behind the wrapper
        self._budget = self.settings["max_iter"]

    def solve(self, c: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> QPResult:
        result = self._solve(c, A, lo, hi)
        self._set_budget(PROBE_ITER if not result.ok else self.settings["max_iter"])
        return result

    def _set_budget(self, max_iter: int) -> None:
        """After a failure the next solve only probes: warm-started from the fallback's exact answer, OSQP
        either converges within a few dozen iterations or not within the full budget either."""
        if self._solver is not None and max_iter != self._budget:
            self._solver.update_settings(max_iter=max_iter)
            self._budget = max_iter

    def _solve(self, c: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> QPResult:
        self._A.data[:] = A[self._rows, self._cols]
        lo, hi = np.maximum(lo, -_OSQP_INF), np.minimum(hi, _OSQP_INF)
        if self._solver is None:
            self._create(c, lo, hi)
        else:
            # The extension object directly: the Python wrapper's update/solve add bookkeeping to every cycle.
            self._ext.update_data_vec(q=c, l=lo, u=hi)
            self._ext.update_data_mat(P_x=None, P_i=None, A_x=self._A.data, A_i=None)
        status = self._run()
        if status in _RETRY:
            # Tight tolerances can make OSQP report a false infeasibility from a warm start once the
            # residuals are tiny; a cold solver on the same data tells the two apart.
            self._create(c, lo, hi)
            status = self._run()
        info = self._ext.info
        if status != osqp.SolverStatus.OSQP_SOLVED:
            return QPResult(None, False, info.status, info.iter)
        if info.status_polish == _POLISH_OK:
            x, y = np.array(self._ext.solution.x), np.array(self._ext.solution.y)
            problem = self._wrong_signs(A, lo, hi, x, y)
            if problem:
                return QPResult(None, False, f"polished, but {problem}", info.iter)
            return QPResult(x, True, info.status, info.iter, y)
        # No active set to polish on: then the unconstrained minimiser is the exact optimum if it is feasible.
        x = self._P_inv @ -c
        Ax = A @ x
        if np.all(Ax >= lo - 1e-9) and np.all(Ax <= hi + 1e-9):
            return QPResult(x, True, "solved (no active constraint)", info.iter)
        return QPResult(None, False, "solved, but not polished (solution only eps-accurate)", info.iter)

    def _wrong_signs(self, A, lo, hi, x, y) -> str:
        """Polishing solves the KKT system of a guessed active set and succeeds when the residuals (OSQP
        checks stationarity) improve; a wrong guess can still pass, with a multiplier of the wrong sign: a
        suboptimal point. So the signs are checked here."""
        Ax, slack = A @ x, 1e-7 * max(1.0, np.abs(y).max() if y.size else 0.0)
        if (((y > SIGN_TOL) & (Ax < hi - slack)) | ((y < -SIGN_TOL) & (Ax > lo + slack))).any():
            return "a multiplier has the wrong sign (wrong active set)"
        return ""

    def warm_start(self, x: np.ndarray, duals: np.ndarray | None) -> None:
        if self._solver is not None:
            self._ext.warm_start(
                x=np.ascontiguousarray(x, float),
                y=np.ascontiguousarray(duals if duals is not None else np.zeros(self._m), float),
            )

    def _run(self) -> int:
        # OSQP prints "Polishing not needed ..." through Python's sys.stdout whatever `verbose` says.
        saved, sys.stdout = sys.stdout, _DISCARD
        try:
            self._ext.solve()
        finally:
            sys.stdout = saved
        return self._ext.info.status_val
