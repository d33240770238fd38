"""`esb log compare A.mcap B.mcap -o DIR`: two runs side by side, e.g. one scenario under ESB and under HQP.

Figures (simulation time on x; shaded: run A's stack transitions): every task's h, the joint velocity
commands, QPs solved per cycle, and the controller's step time per cycle. A table of summary figures
(summary.md, summary.json, printed): cycles, failures and holds, QPs per cycle and step time settled and in
transitions, the largest per-cycle command change, and each stack segment's outcome (every stacked task's h
at the segment's end, the top task's |h|). Read from ControllerStatus only. `esb log compare` adds a video of the
two runs side by side (compare.mp4, esb_tools.logs.video.write_side_by_side).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from esb_runtime.commands import CliError
from esb_tools.logs.plot import transition_intervals
from esb_tools.logs.read import LogFile, make_output_directory, open_log

DPI = 100
STYLES = ("-", "--")  # run A, run B


@dataclass
class Run:
    """One run's ControllerStatus series over simulation time."""

    label: str
    controller: str = ""
    t: list[float] = field(default_factory=list)
    stack: list[str] = field(default_factory=list)
    progress: list[float] = field(default_factory=list)
    u: list[list[float]] = field(default_factory=list)
    qp_count: list[int] = field(default_factory=list)
    step_us: list[float] = field(default_factory=list)  # solve_us: the whole ESB step of the cycle
    qp_solve_us: list[float] = field(default_factory=list)  # inside the QP solvers
    h: dict[str, dict[int, float]] = field(default_factory=dict)
    failures: int = 0
    holding: int = 0

    def column(self, name: str) -> np.ndarray:
        out = np.full(len(self.t), np.nan)
        for i, value in self.h.get(name, {}).items():
            out[i] = value
        return out


def read_run(log: LogFile, label: str) -> Run:
    """The ControllerStatus series of one log; CliError when it has none."""
    run = Run(label)
    topics = [c.topic for c in log.channels if log.schema_name(c) == "esb.ControllerStatus"]
    for m in log.messages(topics) if topics else ():
        msg = m.decoded
        if msg is None or (not msg.stack and not msg.tasks):
            continue
        i = len(run.t)
        run.t.append(msg.header.stamp)
        run.stack.append(msg.stack)
        run.progress.append(msg.transition_progress)
        run.u.append(list(msg.velocity))
        run.qp_count.append(msg.qp_count)
        run.step_us.append(msg.solve_us)
        run.qp_solve_us.append(getattr(msg, "qp_solve_us", 0.0))
        run.failures = max(run.failures, msg.qp_failures)
        run.holding += bool(msg.holding)
        run.controller = getattr(msg, "controller", "") or run.controller
        for task in msg.tasks:
            if task.priority >= 0 or task.type != "joint_limits":
                run.h.setdefault(task.name, {})[i] = task.h
    if not run.t:
        raise CliError(f"{log.path}: no esb.ControllerStatus messages, nothing to compare")
    run.controller = run.controller or "esb"
    return run


def _percentile(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q)) if values.size else None


def segments(run: Run) -> list[tuple[str, int, int]]:
    """(stack, first index, last index) of each stretch of one stack in the run."""
    out: list[tuple[str, int, int]] = []
    for i, stack in enumerate(run.stack):
        if out and out[-1][0] == stack:
            out[-1] = (stack, out[-1][1], i)
        else:
            out.append((stack, i, i))
    return out


def summary(run: Run) -> dict[str, Any]:
    """The run's summary figures (see the module docstring)."""
    t = np.array(run.t)
    moving = np.array(run.progress) < 1.0
    qps = np.array(run.qp_count, float)
    step = np.array(run.step_us)
    qp_solve = np.array(run.qp_solve_us)
    u = np.array([row for row in run.u if row] or [[0.0]])
    du = np.abs(np.diff(u, axis=0)).max(axis=1) if len(u) > 1 and len(u) == len(run.t) else np.zeros(0)
    du_moving = moving[1:] if du.size else np.zeros(0, bool)
    out: dict[str, Any] = {
        "label": run.label,
        "controller": run.controller,
        "sim_s": float(t[-1] - t[0]) if t.size else 0.0,
        "cycles": len(run.t),
        "qp_failures": run.failures,
        "holding_cycles": run.holding,
        "qps_per_cycle_settled": float(qps[~moving].mean()) if (~moving).any() else None,
        "qps_per_cycle_transition": float(qps[moving].mean()) if moving.any() else None,
        "qps_per_cycle_max": int(qps.max()),
        "step_us_p50_settled": _percentile(step[~moving], 50),
        "step_us_p99_settled": _percentile(step[~moving], 99),
        "step_us_p50_transition": _percentile(step[moving], 50),
        "step_us_p99_transition": _percentile(step[moving], 99),
        "qp_solve_us_p50_transition": _percentile(qp_solve[moving], 50),
        "max_command_change_transition": float(du[du_moving].max()) if du_moving.any() else None,
        "max_command_change_settled": float(du[~du_moving].max()) if (~du_moving).any() else None,
        "segments": [],
    }
    for stack, first, last in segments(run):
        names = [n.strip() for n in stack.split("<")] if stack and stack != "empty" else []
        h_end = {n: run.h.get(n, {}).get(last, float("nan")) for n in names}
        out["segments"].append(
            {
                "stack": stack,
                "start": run.t[first],
                "end": run.t[last],
                "h_end": h_end,
                "top_abs_h_end": abs(h_end[names[0]]) if names else None,
            }
        )
    return out


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


ROWS = (
    ("controller", "controller"),
    ("sim_s", "simulated [s]"),
    ("cycles", "cycles"),
    ("qp_failures", "QP failures"),
    ("holding_cycles", "cycles holding"),
    ("qps_per_cycle_settled", "QPs per cycle, settled"),
    ("qps_per_cycle_transition", "QPs per cycle, in transitions"),
    ("qps_per_cycle_max", "QPs per cycle, most"),
    ("step_us_p50_settled", "step p50 settled [us]"),
    ("step_us_p99_settled", "step p99 settled [us]"),
    ("step_us_p50_transition", "step p50 in transitions [us]"),
    ("step_us_p99_transition", "step p99 in transitions [us]"),
    ("qp_solve_us_p50_transition", "in the QP solvers p50, transitions [us]"),
    ("max_command_change_settled", "largest per-cycle change of u, settled [rad/s]"),
    ("max_command_change_transition", "largest per-cycle change of u, transitions [rad/s]"),
)


def table(a: dict[str, Any], b: dict[str, Any]) -> str:
    """The two summaries as a Markdown table, then each segment's outcome."""
    lines = [f"| | {a['label']} | {b['label']} |", "|---|---|---|"]
    lines += [f"| {title} | {_fmt(a[key])} | {_fmt(b[key])} |" for key, title in ROWS]
    by_stack_b = {(s["stack"], round(s["start"])): s for s in b["segments"]}
    for seg in a["segments"]:
        other = by_stack_b.get((seg["stack"], round(seg["start"])))
        for name, h in seg["h_end"].items():
            hb = other["h_end"].get(name) if other else None
            lines.append(
                f"| h of {name} at the end of {seg['stack']!r} ({seg['end']:.1f} s) | {_fmt(h)} | {_fmt(hb)} |"
            )
    return "\n".join(lines)


def _shade(ax: plt.Axes, run: Run) -> None:
    for x0, x1 in transition_intervals(run.t, run.progress):
        ax.axvspan(x0, x1, color="0.88", zorder=0)
    ax.grid(True, alpha=0.3)


def _figures(a: Run, b: Run, directory: Path) -> list[Path]:
    written = []
    names = sorted(set(a.h) | set(b.h))

    def save(fig: plt.Figure, name: str) -> None:
        path = directory / name
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        written.append(path)

    fig, axes = plt.subplots(max(len(names), 1), 1, figsize=(10, 2.2 * max(len(names), 1)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=False):
        for run, style in zip((a, b), STYLES, strict=True):
            ax.plot(run.t, run.column(name), style, label=run.label)
        ax.set_ylabel(f"h {name}")
        _shade(ax, a)
    axes[0, 0].legend(loc="lower right", fontsize="small")
    axes[0, 0].set_title("task CBFs h (shaded: stack transitions)")
    axes[-1, 0].set_xlabel("simulation time [s]")
    fig.tight_layout()
    save(fig, "compare_task_values.png")

    n_joints = max(len(a.u[0]) if a.u else 0, 1)
    fig, axes = plt.subplots(n_joints, 1, figsize=(10, 1.6 * n_joints), sharex=True, squeeze=False)
    for run, style in zip((a, b), STYLES, strict=True):
        u = np.array([row if len(row) == n_joints else [np.nan] * n_joints for row in run.u])
        for j in range(n_joints):
            axes[j, 0].plot(run.t, u[:, j], style, label=run.label, linewidth=0.8)
    for j in range(n_joints):
        axes[j, 0].set_ylabel(f"u{j + 1} [rad/s]")
        _shade(axes[j, 0], a)
    axes[0, 0].legend(loc="upper right", fontsize="small")
    axes[0, 0].set_title("joint velocity commands")
    axes[-1, 0].set_xlabel("simulation time [s]")
    fig.tight_layout()
    save(fig, "compare_commands.png")

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for run, style in zip((a, b), STYLES, strict=True):
        top.step(run.t, run.qp_count, style, where="post", label=run.label)
        bottom.plot(run.t, run.step_us, style, label=run.label, linewidth=0.6)
    top.set_ylabel("QPs per cycle")
    bottom.set_ylabel("step time [us]")
    bottom.set_yscale("log")
    bottom.set_xlabel("simulation time [s]")
    for ax in (top, bottom):
        _shade(ax, a)
        ax.legend(loc="upper right", fontsize="small")
    top.set_title("QPs solved and controller step time per cycle")
    fig.tight_layout()
    save(fig, "compare_qps_and_solve_time.png")
    return written


@dataclass(frozen=True)
class Compared:
    """What compare() wrote: the files, the summary table, and each run's label (A's, B's)."""

    written: list[Path]
    table: str
    labels: tuple[str, str]


def compare(path_a: Path, path_b: Path, directory: Path) -> Compared:
    """Write the figures and summary files into directory (the side-by-side video is esb_tools.logs.video's
    write_side_by_side)."""
    runs = []
    for path in (path_a, path_b):
        with open_log(path) as log:
            runs.append(read_run(log, path.stem))
    a, b = runs
    if a.label == b.label:
        a.label, b.label = f"A: {a.label}", f"B: {b.label}"
    a.label, b.label = f"{a.label} ({a.controller})", f"{b.label} ({b.controller})"
    make_output_directory(directory)
    written = _figures(a, b, directory)
    sa, sb = summary(a), summary(b)
    text = table(sa, sb)
    (directory / "summary.md").write_text(text + "\n")
    (directory / "summary.json").write_text(json.dumps({"a": sa, "b": sb}, indent=2) + "\n")
    written += [directory / "summary.md", directory / "summary.json"]
    return Compared(written, text, (a.label, b.label))
