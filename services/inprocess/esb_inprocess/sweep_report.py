"""`esb sweep`'s figures of one run, read from its log, and the summary and plots across the runs.

Per run (summary.json, summary.md): per stack segment its top task's h at the segment's end and the time [s
since the segment's start] from which |h| stayed within SETTLED_H (None if it never did); the largest slack δ
of a stack task; the QP failures; the smallest h of a safety task; the holds (the robot's watchdog holding,
counted as entries into a hold); the wall time of the run. Plot: each stack task's h over simulation time, one
panel per task, one line per run (h.png).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from esb_tools.logs.read import LogFile
from esb_tools.logs.segments import (
    CONTROLLER_EVENT,
    CONTROLLER_STATUS,
    JOINT_COMMAND,
    JOINT_STATE,
    SegmentInputs,
    stack_segments,
)

SETTLED_H = 1e-2  # |h| of the top task counted as reached (the issue's bound)
DPI = 100


def _finite(value: float | None) -> float | None:
    return value if value is not None and math.isfinite(value) else None


def run_figures(log: Path) -> dict[str, Any]:
    """The figures of one run's recording (see the module docstring), and its h series for the plots."""
    inputs = SegmentInputs()
    max_delta, qp_failures, holds, holding = 0.0, 0, 0, False
    wanted = {JOINT_STATE, JOINT_COMMAND, CONTROLLER_STATUS, CONTROLLER_EVENT}
    with LogFile(log) as mcap:
        for m in mcap.messages([c.topic for c in mcap.channels if mcap.schema_name(c) in wanted]):
            inputs.add(m)
            msg = m.decoded
            if msg is None:
                continue
            if m.schema == CONTROLLER_STATUS:
                deltas = [t.delta for t in msg.tasks if t.priority >= 0 and math.isfinite(t.delta)]
                max_delta = max([max_delta, *deltas])
                qp_failures = max(qp_failures, msg.qp_failures)
            elif m.schema == JOINT_STATE:
                holds += int(msg.holding and not holding)
                holding = msg.holding
    segments = []
    for seg in stack_segments(inputs):
        rows = [r for r in inputs.statuses if seg.start <= r.stamp < seg.end or r.stamp == seg.end == seg.start]
        top = seg.top_task
        settled = None
        if top is not None and rows:
            h = [r.stacked_h.get(top, math.nan) for r in rows]
            if abs(h[-1]) <= SETTLED_H:
                i = len(h)
                while i > 0 and abs(h[i - 1]) <= SETTLED_H:
                    i -= 1
                settled = rows[i].stamp - seg.start
        segments.append(
            {
                "stack": seg.stack,
                "start_s": seg.start,
                "end_s": seg.end,
                "top_task": top,
                "top_h_end": _finite(seg.h_end.get(top)) if top else None,
                "top_settled_after_s": settled,
            }
        )
    safety = inputs.safety_tasks()
    safety_h = [r.unstacked_h[n] for r in inputs.statuses for n in safety if n in r.unstacked_h]
    series: dict[str, list[tuple[float, float]]] = {}
    for r in inputs.statuses:
        for name, value in {**r.unstacked_h, **r.stacked_h}.items():
            if name not in safety:
                series.setdefault(name, []).append((r.stamp, value))
    return {
        "segments": segments,
        "max_delta": max_delta,
        "qp_failures": qp_failures,
        "min_safety_h": _finite(min(safety_h)) if safety_h else None,
        "holds": holds,
        "_h": series,
    }


def _cell(value: Any, digits: str = ".3g") -> str:
    if value is None:
        return "-"
    return format(value, digits) if isinstance(value, float) else str(value)


def write_summary(directory: Path, runs: list[dict[str, Any]], header: dict[str, Any]) -> None:
    """summary.json (every figure), summary.md (a table per run and per segment) and h.png."""
    plain = [{k: v for k, v in r.items() if not k.startswith("_")} for r in runs]
    (directory / "summary.json").write_text(json.dumps({**header, "runs": plain}, indent=2, allow_nan=False) + "\n")
    lines = [f"# esb sweep {header['scenario']}", "", f"{len(runs)} run(s), until {header['until_s']:g} s.", ""]
    lines += ["| run | values | ok | wall s | speed | QP failures | holds | max δ | min safety h |"]
    lines += ["|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        lines.append(
            f"| {r['run']} | {r['label'] or '-'} | {'yes' if r['ok'] else 'NO: ' + r['error']} | "
            f"{_cell(r.get('wall_s'), '.1f')} | {_cell(r.get('speed'), '.2f')} | {_cell(r.get('qp_failures'))} | "
            f"{_cell(r.get('holds'))} | {_cell(r.get('max_delta'))} | {_cell(r.get('min_safety_h'))} |"
        )
    lines += ["", f"Per stack segment: the top task's h at the segment's end, and when |h| got within {SETTLED_H:g}"]
    lines += ["for good (s after the segment's start; - : not by its end).", ""]
    lines += ["| run | segment | stack | top task | h at end | within after [s] |", "|---|---|---|---|---|---|"]
    for r in runs:
        for i, seg in enumerate(r.get("segments", [])):
            lines.append(
                f"| {r['run']} | {i} | {seg['stack']} | {seg['top_task'] or '-'} | {_cell(seg['top_h_end'])} | "
                f"{_cell(seg['top_settled_after_s'], '.2f')} |"
            )
    (directory / "summary.md").write_text("\n".join(lines) + "\n")
    _plot(directory / "h.png", runs)


def _plot(path: Path, runs: list[dict[str, Any]]) -> None:
    names = sorted({name for r in runs for name in r.get("_h", {})})
    if not names:
        return
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 2.2 * len(names)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        for r in runs:
            points = r.get("_h", {}).get(name)
            if points:
                ax.plot([p[0] for p in points], [p[1] for p in points], lw=1, label=f"{r['run']}: {r['label']}")
        ax.set_ylabel(f"h {name}")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="lower right")
    axes[-1, 0].set_xlabel("simulation time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
