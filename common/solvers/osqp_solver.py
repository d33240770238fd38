"""OSQP (the paper's solver): CSC pattern fixed at setup, A's values and bounds updated in place, warm start."""

from __future__ import annotations

import os
import sys

import numpy as np
import osqp
import scipy.sparse as sp

from esb_common.solvers.base import QPResult, QPSolver

# Polishing recovers the exact active-set solution (measured: 3e-12 from DAQP's); eps bounds the rest.
SETTINGS = dict(verbose=False, eps_abs=1e-6, eps_rel=1e-6, polishing=True, polish_refine_iter=5,
                max_iter=20000, warm_starting=True, adaptive_rho=True, check_termination=5)


def quiet_native_output() -> None:
    """Send C-level stdout (OSQP prints "Polishing not needed ..." regardless of verbose) to /dev/null,
    keeping Python's sys.stdout on the original stream. For service and CLI processes, not libraries."""
    if getattr(quiet_native_output, "done", False):
        return
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)
    sys.stdout = os.fdopen(saved, "w", buffering=1)
    quiet_native_output.done = True


class OsqpSolver(QPSolver):
    name = "osqp"

    def __init__(self, **settings):
        self.settings = {**SETTINGS, **settings}
        self._solver: osqp.OSQP | None = None

    def setup(self, P: np.ndarray, pattern: np.ndarray) -> None:
        self._P = sp.csc_matrix(np.triu(P))
        # CSC with every pattern entry stored (explicit zeros included) so the structure never changes.
        rows, cols = np.nonzero(pattern.T)  # column-major order
        cols, rows = rows, cols
        self._rows, self._cols = rows, cols
        m, n = pattern.shape
        indptr = np.searchsorted(cols, np.arange(n + 1))
        self._A = sp.csc_matrix((np.ones(len(rows)), rows, indptr), shape=(m, n))
        self._m, self._n = m, n
        self._solver = None  # created on first solve with real data

    def _create(self, c, lo, hi) -> None:
        self._solver = osqp.OSQP()
        self._solver.setup(P=self._P, q=c, A=self._A, l=lo, u=hi, **self.settings)

    def solve(self, c: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> QPResult:
        self._A.data[:] = A[self._rows, self._cols]
        if self._solver is None:
            self._create(c, lo, hi)
        else:
            self._solver.update(q=c, l=lo, u=hi, Ax=self._A.data)
        res = self._solver.solve(raise_error=False)
        ok = res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
        if not ok and res.info.status_val in (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
                                              osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
                                              osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
                                              osqp.SolverStatus.OSQP_SOLVED_INACCURATE):
            # Tight tolerances can make OSQP report a false infeasibility from a warm start once the
            # residuals are tiny; a cold solver on the same data tells the two apart.
            self._create(c, lo, hi)
            res = self._solver.solve(raise_error=False)
            ok = res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
        return QPResult(res.x.copy() if ok else None, ok, res.info.status, res.info.iter)
