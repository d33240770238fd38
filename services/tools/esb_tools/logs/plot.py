"""`esb log plot`: PNG figures of a run in the style of the paper's Figs. 11-13.

Time is the simulation time of each message (header.stamp). Light grey bands mark stack
transitions (ControllerStatus.transition_progress < 1), as in the paper. A torque-mode log
(ControllerStatus.mode "torque") gets one more figure: each joint's torque against its bounds.
Any number of joints: the per-joint figures get one panel per joint, two a row, titled with the joint's
name from the JointState messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from esb_runtime.commands import CliError
from esb_tools.logs.contract import word
from esb_tools.logs.read import LogFile, make_output_directory

DPI = 100
POSITIONS_FIGURE = "fig12b_joint_positions.png"  # one panel per joint, two columns, as many rows as needed
POSITION_PANEL_HEIGHT_IN = 2.0  # per row of panels [in]
# file name -> size in inches (pixels = inches * DPI); the joint positions' height follows the number of
# joints (positions_figure_size): this is a 7-joint arm's.
FIGURES: dict[str, tuple[float, float]] = {
    "fig11a_joint_limit_cbfs.png": (10, 6),
    "fig11b_task_cbfs.png": (10, 4.5),
    "fig12a_joint_velocity.png": (10, 4.5),
    POSITIONS_FIGURE: (10, 8),
    "fig13_slack_variables.png": (10, 6),
}
# Torque mode only (ControllerStatus.mode "torque"): one panel per joint, two columns, as many rows as needed.
TORQUE_FIGURE = "fig14_joint_torques.png"
TORQUE_PANEL_HEIGHT_IN = 1.8  # per row of panels [in]


@dataclass
class Series:
    """Controller status and joint state samples of one log, as arrays over time."""

    t: list[float] = field(default_factory=list)
    joint_limit_h: list[list[float]] = field(default_factory=list)
    u: list[list[float]] = field(default_factory=list)
    q_desired: list[list[float]] = field(default_factory=list)
    progress: list[float] = field(default_factory=list)
    task_h: dict[str, dict[int, float]] = field(default_factory=dict)  # task -> sample index -> h
    task_delta: dict[str, dict[int, float]] = field(default_factory=dict)
    v: list[list[float]] = field(default_factory=list)
    state_t: list[float] = field(default_factory=list)
    q: list[list[float]] = field(default_factory=list)
    joint_names: list[str] = field(default_factory=list)  # JointState.names, the first message that has them
    torque_mode: bool = False  # some status has mode "torque"
    torque: list[list[float]] = field(default_factory=list)  # tau [Nm], gravity included
    torque_limit: list[list[float]] = field(default_factory=list)  # u_max per joint [Nm]

    def column(self, values: dict[int, float]) -> np.ndarray:
        out = np.full(len(self.t), np.nan)
        for i, value in values.items():
            out[i] = value
        return out

    def ragged(self, rows: list[list[float]]) -> np.ndarray:
        """Rows of varying length as a NaN-padded matrix (e.g. v grows with the stack)."""
        width = max((len(r) for r in rows), default=0)
        out = np.full((len(rows), width), np.nan)
        for i, row in enumerate(rows):
            out[i, : len(row)] = row
        return out


def read_series(log: LogFile) -> Series:
    s = Series()
    for m in log.messages():
        msg = m.decoded
        if m.schema == "esb.ControllerStatus" and msg is not None:
            i = len(s.t)
            s.t.append(msg.header.stamp)
            s.joint_limit_h.append(list(msg.joint_limit_h))
            s.u.append(list(msg.velocity))
            s.q_desired.append(list(msg.position_desired))
            s.progress.append(msg.transition_progress)
            s.v.append(list(msg.v))
            s.torque_mode = s.torque_mode or word(msg, "mode") == "torque"
            s.torque.append(list(msg.torque))
            s.torque_limit.append(list(msg.torque_limit))
            for task in msg.tasks:
                s.task_h.setdefault(task.name, {})[i] = task.h
                s.task_delta.setdefault(task.name, {})[i] = task.delta
        elif m.schema == "esb.JointState" and msg is not None:
            s.state_t.append(msg.header.stamp)
            s.q.append(list(msg.position))
            if not s.joint_names and msg.names:
                s.joint_names = list(msg.names)
    return s


def n_joints(s: Series) -> int:
    """Joints of the log: the widest of its joint names, measured and desired positions and commands."""
    widths = [len(s.joint_names)] + [s.ragged(rows).shape[1] for rows in (s.q, s.q_desired, s.u)]
    return max(widths)


def joint_title(s: Series, j: int) -> str:
    """A joint's panel title: its name in the JointState messages, else "joint j+1"."""
    return s.joint_names[j] if j < len(s.joint_names) else f"joint {j + 1}"


def transition_intervals(t: list[float], progress: list[float]) -> list[tuple[float, float]]:
    intervals, start = [], None
    for ti, p in zip(t, progress, strict=True):
        if p < 1.0 and start is None:
            start = ti
        elif p >= 1.0 and start is not None:
            intervals.append((start, ti))
            start = None
    if start is not None:
        intervals.append((start, t[-1]))
    return intervals


def _decorate(ax: Axes, s: Series, ylabel: str, title: str, legend: bool = True) -> None:
    for a, b in transition_intervals(s.t, s.progress):
        ax.axvspan(a, b, color="0.85", zorder=0, label="_transition")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize="small", ncol=4)


def _joint_limits(s: Series, fig: plt.Figure) -> None:
    h = s.ragged(s.joint_limit_h)
    upper, lower = fig.subplots(2, 1, sharex=True)
    for j in range(h.shape[1] // 2):
        upper.plot(s.t, h[:, 2 * j], label=f"$h_{{{j + 1}}}^+$")
        lower.plot(s.t, h[:, 2 * j + 1], label=f"$h_{{{j + 1}}}^-$")
    _decorate(upper, s, "$h_j^+$ [rad]", "Joint-limit CBFs, upper limits")
    _decorate(lower, s, "$h_j^-$ [rad]", "Joint-limit CBFs, lower limits")
    lower.set_xlabel("time [s]")


def _task_cbfs(s: Series, fig: plt.Figure) -> None:
    ax = fig.subplots()
    for name, values in sorted(s.task_h.items()):
        ax.plot(s.t, s.column(values), label=f"$h$ {name}")
    _decorate(ax, s, "$h(\\sigma)$", "ESB task CBFs (shaded: stack transitions)")
    ax.set_xlabel("time [s]")


def _joint_velocity(s: Series, fig: plt.Figure) -> None:
    ax = fig.subplots()
    u = s.ragged(s.u)
    for j in range(u.shape[1]):
        ax.plot(s.t, u[:, j], label=f"$u_{{{j + 1}}}$")
    _decorate(ax, s, "$u$ [rad/s]", "Joint velocity commands")
    ax.set_xlabel("time [s]")


def positions_figure_size(joints: int) -> tuple[float, float]:
    """Size [in] of the joint-position figure for this many joints: two panels per row."""
    return 10, POSITION_PANEL_HEIGHT_IN * max(math.ceil(joints / 2), 1)


def _panels(fig: plt.Figure, n: int) -> list[Axes]:
    """n panels, two a row, sharing the time axis; the spare panel of an odd n is hidden, and the last panel
    of each column shows the time axis."""
    axes = list(fig.subplots(max(math.ceil(n / 2), 1), 2, sharex=True, squeeze=False).ravel())
    for ax in axes[n:]:
        ax.axis("off")
    for ax in axes[max(n - 2, 0) : n]:  # the last panel of each column, whatever is below it
        ax.set_xlabel("time [s]")
        ax.tick_params(labelbottom=True)
    return axes[:n]


def _joint_positions(s: Series, fig: plt.Figure) -> None:
    q_d, q = s.ragged(s.q_desired), s.ragged(s.q)
    for j, ax in enumerate(_panels(fig, n_joints(s))):
        if j < q_d.shape[1]:
            ax.plot(s.t, q_d[:, j], "--", label="desired $q_d$")
        if j < q.shape[1]:
            ax.plot(s.state_t, q[:, j], label="measured $q$", alpha=0.8)
        _decorate(ax, s, f"$q_{{{j + 1}}}$ [rad]", joint_title(s, j), legend=j == 0)
    fig.suptitle("Desired and measured joint positions")


def _slacks(s: Series, fig: plt.Figure) -> None:
    top, bottom = fig.subplots(2, 1, sharex=True)
    for name, values in sorted(s.task_delta.items()):
        top.plot(s.t, s.column(values), label=f"$\\delta$ {name}")
    v = s.ragged(s.v)
    for k in range(v.shape[1]):
        bottom.plot(s.t, v[:, k], label=f"$v_{{{k + 1}}}$")
    _decorate(top, s, "$\\delta$", "Task relaxations $\\delta$")
    _decorate(bottom, s, "$v$", "Prioritisation relaxations $v$")
    bottom.set_xlabel("time [s]")


def torque_figure_size(n_joints: int) -> tuple[float, float]:
    """Size [in] of the torque figure for this many joints: two panels per row."""
    return 10, TORQUE_PANEL_HEIGHT_IN * math.ceil(n_joints / 2) + 0.6


def torque_joints(s: Series) -> int:
    """Joints the torque figure has a panel for: the widest torque row (0: no torques in the log)."""
    return s.ragged(s.torque).shape[1] if s.torque_mode else 0


def _joint_torques(s: Series, fig: plt.Figure) -> None:
    n = torque_joints(s)
    tau, limit = s.ragged(s.torque), s.ragged(s.torque_limit)
    for j, ax in enumerate(_panels(fig, n)):
        line = ax.plot(s.t, tau[:, j], label="$\\tau$")[0]
        if j < limit.shape[1]:  # the bounds of the integral CBFs, u_max per joint
            ax.plot(s.t, limit[:, j], "--", color=line.get_color(), alpha=0.7, label="$\\pm u_{max}$")
            ax.plot(s.t, -limit[:, j], "--", color=line.get_color(), alpha=0.7, label="_lower bound")
        _decorate(ax, s, f"$\\tau_{{{j + 1}}}$ [Nm]", joint_title(s, j), legend=j == 0)
    fig.suptitle("Joint torques (gravity included) and their bounds $\\pm u_{max}$")


_DRAW = {
    "fig11a_joint_limit_cbfs.png": _joint_limits,
    "fig11b_task_cbfs.png": _task_cbfs,
    "fig12a_joint_velocity.png": _joint_velocity,
    POSITIONS_FIGURE: _joint_positions,
    "fig13_slack_variables.png": _slacks,
}


def plot_log(log: LogFile, directory: Path) -> list[Path]:
    series = read_series(log)
    if not series.t:
        raise CliError(f"{log.path}: no esb.ControllerStatus messages, nothing to plot")
    make_output_directory(directory)
    sizes = {**FIGURES, POSITIONS_FIGURE: positions_figure_size(n_joints(series))}
    figures = [(name, sizes[name], draw) for name, draw in _DRAW.items()]
    if n_torques := torque_joints(series):
        figures.append((TORQUE_FIGURE, torque_figure_size(n_torques), _joint_torques))
    written = []
    for name, size, draw in figures:
        fig = plt.figure(figsize=size, dpi=DPI, layout="constrained")
        try:
            draw(series, fig)
            path = directory / name
            fig.savefig(path, dpi=DPI)
        finally:
            plt.close(fig)
        written.append(path)
    return written
