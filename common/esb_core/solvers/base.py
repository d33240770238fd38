"""The QP solver interface: min 1/2 x'Px + c'x  s.t.  lo <= A x <= hi, with a fixed sparsity pattern.

A solver is set up once per problem structure and then updated in place each cycle.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass
class QPResult:
    """A solve's outcome: x (None unless ok), the solver's status text and iteration count, the duals."""

    x: np.ndarray | None
    ok: bool
    status: str
    iterations: int = 0
    duals: np.ndarray | None = None  # constraint multipliers (> 0: upper bound active, < 0: lower)


class QPSolver(ABC):
    """A QP solver behind the interface above: setup() once per structure, then solve() every cycle."""

    name: str

    @abstractmethod
    def setup(self, P: np.ndarray, pattern: np.ndarray) -> None:
        """P: dense symmetric cost; pattern: bool mask (m x n) of the entries of A that may be non-zero."""

    @abstractmethod
    def solve(self, c: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> QPResult:
        """A is dense (m x n); entries outside the pattern must be zero."""

    def prepare(self, c: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        """Do ahead of the first solve what it would otherwise do first (OSQP: its set-up and the KKT
        factorization), on placeholder data of the pattern's structure: every solve updates the data and
        OSQP scales and factorizes again on update, so the answers do not depend on the placeholder. Solvers
        without state ignore it."""

    def warm_start(self, x: np.ndarray, duals: np.ndarray | None) -> None:
        """Start the next solve from this solution (e.g. the fallback's); solvers without state ignore it."""
