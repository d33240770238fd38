"""The conflict lines of `esb status`: which tasks yield now and the Table I relations of the active stack."""

from __future__ import annotations

from typing import Any

from esb_tools.logs.contract import word


def conflict_lines(status: Any) -> list[str]:
    """Lines for a ControllerStatus: the yielding tasks with their slack, then the relations (when recorded)."""
    if not status.stack or status.stack == "empty":
        return []
    delta = {t.name: t.delta for t in status.tasks}
    if status.yielding:
        giving = ", ".join(f"{name} (δ {delta.get(name, float('nan')):.3g})" for name in status.yielding)
        lines = [f"conflicts: yielding {giving}; tolerance δ > {status.conflict_tol:g}"]
    else:
        lines = [f"conflicts: none (every task of {status.stack!r} has δ <= {status.conflict_tol:g})"]
    if status.relations:
        pairs = ", ".join(f"{r.first}-{r.second} {word(r, 'relation')} ({r.angle_deg:.0f}°)" for r in status.relations)
        lines.append(f"Table I at t={status.relations_stamp:.3f} s: {pairs}")
    return lines
