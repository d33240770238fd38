"""Which hard rows make a QP infeasible: a minimal set of safety rows that, with the input bounds, no u satisfies.

The safety rows a u >= b (eq. 7 without slack, one per safety task row) and the bounds lo <= u <= hi are hard: when
they conflict (two obstacles squeeze the arm, an obstacle comes faster than the arm can retreat), no QP of eq.
(13) has a solution and the controller holds. To say why, a deletion filter: start from every row, drop each row
whose removal leaves the rest infeasible; what remains is an irreducible infeasible subset (every row of it is
needed for the conflict). One LP per row, solved only when a QP has just failed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import linprog

FEASIBILITY_TOLERANCE = 1e-9  # rows may be violated by this much and still count as met (the QP's own is ~1e-6)


def feasible(a: np.ndarray, b: np.ndarray, lo: np.ndarray | None, hi: np.ndarray | None) -> bool:
    """Whether some u meets a u >= b within lo <= u <= hi (None: unbounded)."""
    n = a.shape[1]
    bounds = [(None if lo is None else lo[j], None if hi is None else hi[j]) for j in range(n)]
    if a.shape[0] == 0:
        return lo is None or hi is None or bool(np.all(np.asarray(lo) <= np.asarray(hi)))
    res = linprog(np.zeros(n), A_ub=-a, b_ub=-b + FEASIBILITY_TOLERANCE, bounds=bounds, method="highs")
    return bool(res.status == 0)


def conflicting_rows(
    a: np.ndarray, b: np.ndarray, labels: Sequence[str], lo: np.ndarray | None = None, hi: np.ndarray | None = None
) -> list[str]:
    """The labels of an irreducible set of rows of a u >= b that, with lo <= u <= hi, cannot all hold; [] when
    they can (the QP failed for another reason)."""
    if feasible(a, b, lo, hi):
        return []
    keep = list(range(a.shape[0]))
    for k in list(keep):
        rest = [i for i in keep if i != k]
        if not feasible(a[rest], b[rest], lo, hi):
            keep = rest
    return [labels[i] for i in keep]
