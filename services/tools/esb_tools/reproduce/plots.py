"""Figures of `esb reproduce` (matplotlib Agg): the paper's figure per case, or every series as a fallback.

Arm cases: configurations from light gray to black with the targets as stars, h_i over iterations,
V or v, and u with the transition intervals shaded. Torque cases (Figs. 2, 8, 9) plot over time [s]
and draw the joint torques against the ±u_max bound.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from esb_core.models import PlanarArm
from esb_core.reproduce import CaseResult

DPI = 90
SHADE = dict(color="0.85", zorder=0)


def _arm_points(arm: PlanarArm, q: np.ndarray) -> np.ndarray:
    arm.update(q)
    return np.vstack([np.zeros(2), *(arm.position(f"link{i + 1}") for i in range(arm.nq))])


def _arm_panel(ax, qs: np.ndarray, stars: dict[str, list[float]], title: str, n: int = 12) -> None:
    arm = PlanarArm()
    picks = np.unique(np.linspace(0, len(qs) - 1, n).astype(int))
    for j, k in enumerate(picks):
        gray = 0.85 * (1 - j / max(len(picks) - 1, 1))
        pts = _arm_points(arm, qs[k])
        ax.plot(pts[:, 0], pts[:, 1], "-o", color=str(gray), lw=1.5, ms=2.5, zorder=2 + j)
    for label, (x, y) in stars.items():
        ax.plot(x, y, "*", color="tab:red", ms=12, zorder=50)
        ax.annotate(label, (x, y), xytext=(5, 5), textcoords="offset points", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(-1.6, 1.6)
    ax.set_ylim(-1.6, 1.6)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)


def _shade(ax, windows) -> None:
    for a, b in windows or ():
        ax.axvspan(a, b, **SHADE)


def _lines(
    ax, series: dict[str, np.ndarray], ylabel: str, windows=(), log: bool = False, x: np.ndarray | None = None
) -> None:
    """One line per series over the iteration, or over time x [s] when given."""
    for label, y in series.items():
        y = np.asarray(y, float)
        y = np.abs(y) if log else y
        ax.plot(*((x, y) if x is not None else (y,)), label=label, lw=1.2)
    if log:
        ax.set_yscale("log")
    _shade(ax, windows)
    ax.set_xlabel("t [s]" if x is not None else "iteration")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def _u(ax, u: np.ndarray, windows=()) -> None:
    _lines(ax, {f"u{j + 1}": u[:, j] for j in range(u.shape[1])}, "u = dq/dt [rad/s]", windows)


def _h(result: CaseResult, names=None) -> dict[str, np.ndarray]:
    return {k[2:]: v for k, v in result.series.items() if k.startswith("h/") and (names is None or k[2:] in names)}


def _targets(result: CaseResult) -> dict[str, list[float]]:
    return {name: xy for name, (_, xy) in result.summary["params"]["targets"].items()}


def _single_stack(result: CaseResult, third: tuple[str, np.ndarray]) -> plt.Figure:
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    _arm_panel(axes[0], result.series["q"], _targets(result), result.summary["case"])
    _lines(axes[1], _h(result), "h_i")
    label, data = third
    if data.ndim == 1:
        _lines(axes[2], {label: data}, label, log=True)
    else:
        _lines(axes[2], {f"{label}{j + 1}": data[:, j] for j in range(data.shape[1])}, label)
    _u(axes[3], result.series["u"])
    return fig


def _independent(result: CaseResult) -> plt.Figure:
    return _single_stack(result, ("V (31)", result.series["V"]))


def _relaxed(result: CaseResult) -> plt.Figure:
    return _single_stack(result, ("v", result.series["v"]))


def _segments(result: CaseResult) -> list[tuple[int, int]]:
    p = result.summary["params"]
    bounds = [0, *map(int, p["switch_at"]), int(p["iterations"])]
    return list(itertools.pairwise(bounds))


def _switching(result: CaseResult) -> plt.Figure:
    p, s = result.summary["params"], result.series
    segs = _segments(result)
    windows = result.summary["transitions"]
    fig = plt.figure(figsize=(15, 7))
    n = len(segs)
    grid = fig.add_gridspec(2, 2 * n)  # n configuration panels above, h and u (n columns each) below
    for i, ((a, b), stack) in enumerate(zip(segs, p["stacks"], strict=True)):
        _arm_panel(fig.add_subplot(grid[0, 2 * i : 2 * i + 2]), s["q"][a : b + 1], _targets(result), stack)
    _lines(fig.add_subplot(grid[1, :n]), _h(result), "h_i", windows)
    _u(fig.add_subplot(grid[1, n:]), s["u"], windows)
    return fig


def _insertion(result: CaseResult) -> plt.Figure:
    p, s = result.summary["params"], result.series
    segs = _segments(result)
    windows = result.summary["transitions"]
    fig = plt.figure(figsize=(15, 7))
    stars = {"position": p["position"], "look-at point": p["look_at"]}
    for i, ((a, b), stack) in enumerate(zip(segs, p["stacks"], strict=True)):
        ax = fig.add_subplot(2, 2, i + 1)
        _arm_panel(ax, s["q"][a : b + 1], stars, stack)
        x, y = p["position"]
        if i == 0:  # the desired orientation through the desired position
            d = np.array([np.cos(p["angle"]), np.sin(p["angle"])])
        else:
            d = np.subtract(p["look_at"], p["position"]) / np.linalg.norm(np.subtract(p["look_at"], p["position"]))
        ax.plot([x - 2 * d[0], x + 2 * d[0]], [y - 2 * d[1], y + 2 * d[1]], "--", color="0.6", lw=1)
    h = _h(result)
    tasks = {k: v for k, v in h.items() if k in ("pos", "ori", "look")}
    limits = {f"h{k[0]}{k[1:]}": v for k, v in h.items() if k[0] in "+-"}
    ax = fig.add_subplot(2, 2, 3)
    _lines(ax, {**{f"h_{k}": v for k, v in tasks.items()}, **limits}, "h (tasks and joint limits)", windows)
    ax.legend(fontsize=6, ncol=3)
    _u(fig.add_subplot(2, 2, 4), s["u"], windows)
    return fig


def _example2(result: CaseResult) -> plt.Figure:
    s, k = result.series, result.summary.get("rank_loss_iteration")
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    axes[0].step(np.arange(len(s["rank"])), s["rank"], where="post", label="rank")
    axes[0].set_ylabel("rank(K̄ Σᵀ ∂h/∂q), tol 5e-3")
    axes[0].set_xlabel("iteration")
    axes[0].grid(alpha=0.3)
    _lines(axes[1], _h(result), "h_i")
    _lines(axes[2], {"u_x": s["u"][:, 0], "u_y": s["u"][:, 1]}, "u [m/s]")
    for ax in axes:
        if k is not None:
            ax.axvline(k, ls=":", color="k", lw=1)
    at = result.summary.get("rank_loss_at")
    if at is not None:
        axes[0].set_title(f"rank drops at iteration {k}, x = [{at[0]:.4f}, {at[1]:.1f}]", fontsize=9)
    return fig


def _torques(ax, t: np.ndarray, tau: np.ndarray, u_max: float, windows=(), title: str = "") -> None:
    _lines(ax, {f"τ{j + 1}": tau[:, j] for j in range(tau.shape[1])}, "τ [Nm]", windows, x=t)
    for sign in (1, -1):
        ax.axhline(sign * u_max, color="k", lw=2, ls="--", label="±u_max" if sign > 0 else None)
    ax.set_ylim(-1.2 * u_max, 1.4 * u_max)  # room for the legend above +u_max
    ax.legend(fontsize=7, loc="upper right", ncol=4)
    ax.set_title(title, fontsize=9)


def _swap_parts(result: CaseResult) -> tuple[dict, list[tuple[float, float]], np.ndarray]:
    """Targets as stars, the shaded transition and the masks of the two halves of the swap (VI-E, VI-F)."""
    p, t = result.summary["params"], result.series["t"]
    stars = {"T1": p["target_top"], "T2": p["target_bottom"]}
    return stars, [(p["T"] / 2, p["T"] / 2 + p["transition_time"])], t < p["T"] / 2


def _torque(result: CaseResult) -> plt.Figure:
    s, p = result.series, result.summary["params"]
    stars, windows, first = _swap_parts(result)
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    _arm_panel(axes[0, 0], s["q"][first], stars, "(a) T1 < T2, first half")
    _arm_panel(axes[0, 1], s["q"][~first], stars, "(b) T2 < T1, second half")
    h = {k: s[k] for k in ("h1", "h2", "h1_prime", "h2_prime")}
    _lines(axes[1, 0], {k.replace("_prime", "'"): v for k, v in h.items()}, "h, h' (48)", windows, x=s["t"])
    axes[1, 0].set_title("(c) CBFs; the top task's h and h' go to 0", fontsize=9)
    _torques(axes[1, 1], s["t"], s["tau"], p["u_max"], windows, "(d) joint torques, integral CBF |τ| ≤ u_max")
    return fig


def _du(tau: np.ndarray) -> np.ndarray:
    return np.abs(np.diff(tau, axis=0)).max(axis=1)


def _saturation(result: CaseResult) -> plt.Figure:
    s, summary = result.series, result.summary
    u_max, t = summary["params"]["u_max"], s["t"]
    stars = {"target": summary["params"]["target"]}
    # The bound is active only while the arm swings out; zoom the torque rows on that part of the run.
    busy = [t[1:][_du(s[f"tau_{label}"]) > 0.01 * u_max] for label in ("saturated", "integral")]
    zoom = min(t[-1], 1.5 * max((b[-1] for b in busy if len(b)), default=t[-1]))
    fig, axes = plt.subplots(4, 2, figsize=(12, 14), height_ratios=[1.3, 1, 1, 0.8])
    for col, (label, title) in enumerate((("saturated", "a-posteriori saturation"), ("integral", "integral CBF on τ"))):
        _arm_panel(axes[0, col], s[f"q_{label}"], stars, title)
        _lines(axes[1, col], {"h1": s[f"h1_{label}"], "h1'": s[f"h1_prime_{label}"]}, "h, h'", x=t)
        run = summary[label]
        _torques(
            axes[2, col],
            t,
            s[f"tau_{label}"],
            u_max,
            title=f"first {zoom:.2f} s (whole run: max |Δτ| per cycle "
            f"{run['max_du']:.1f} Nm, total variation {run['total_variation']:.0f} Nm)",
        )
        _lines(axes[3, col], {"max_j |Δτ_j| per cycle": _du(s[f"tau_{label}"])}, "|Δτ| [Nm]", log=True, x=t[1:])
        for ax in axes[2:, col]:
            ax.set_xlim(0, zoom)
    for row in (1, 2, 3):  # shared scales, so the two columns compare at a glance
        lo = min(ax.get_ylim()[0] for ax in axes[row])
        hi = max(ax.get_ylim()[1] for ax in axes[row])
        for ax in axes[row]:
            ax.set_ylim(lo, hi)
    return fig


def _hqp(result: CaseResult) -> plt.Figure:
    s, summary = result.series, result.summary
    stars, windows, first = _swap_parts(result)
    fig = plt.figure(figsize=(18, 8.5))
    grid = fig.add_gridspec(2, 4)
    for row, (label, name) in enumerate((("esb", "ESB (50)"), ("hqp", "HQP"))):
        q = s[f"q_{label}"]
        _arm_panel(fig.add_subplot(grid[row, 0]), q[first], stars, f"{name}: T1 < T2")
        _arm_panel(fig.add_subplot(grid[row, 1]), q[~first], stars, f"{name}: T2 < T1")
        _torques(
            fig.add_subplot(grid[row, 2]),
            s["t"],
            s[f"tau_{label}"],
            summary["params"]["u_max"],
            windows,
            f"{name}: joint torques",
        )
    labels = ("ESB", "HQP")
    bars = (
        (
            "QPs per cycle in the transition (max)",
            [summary[k]["qp_per_cycle"]["max_in_transition"] for k in ("esb", "hqp")],
        ),
        (
            "median cycle time in the transition [µs]",
            [summary[k]["cycle_us_median_transition"] for k in ("esb", "hqp")],
        ),
    )
    for row, (title, values) in enumerate(bars):
        ax = fig.add_subplot(grid[row, 3])
        drawn = ax.bar(labels, values, color=["tab:blue", "tab:orange"], width=0.5)
        ax.bar_label(drawn, fmt="%.0f", fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    return fig


def _generic(result: CaseResult) -> plt.Figure:
    """Every series: 1-D as a line, 2-D as one line per column."""
    items = [(k, np.asarray(v, float)) for k, v in result.series.items() if np.asarray(v).ndim in (1, 2)]
    n = max(len(items), 1)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3.2 * rows), squeeze=False)
    for ax, (name, y) in zip(axes.flat, items, strict=False):
        if y.ndim == 1:
            ax.plot(y, lw=1.2, label=name)
        else:
            for j in range(y.shape[1]):
                ax.plot(y[:, j], lw=1.2, label=f"{name}[{j}]")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(items) :]:
        ax.axis("off")
    return fig


PLOTS: dict[str, Callable[[CaseResult], plt.Figure]] = {
    "independent": _independent,
    "independent-auto": _relaxed,
    "dependent": _relaxed,
    "switching": _switching,
    "insertion": _insertion,
    "example2": _example2,
    "torque": _torque,
    "saturation": _saturation,
    "hqp": _hqp,
}


def plot_case(name: str, result: CaseResult, path: str | Path) -> None:
    fig = PLOTS.get(name, _generic)(result)
    claims = result.summary.get("claims", {})
    failed = [k for k, ok in claims.items() if not ok]
    fig.suptitle(f"{name}: " + ("all claims hold" if not failed else f"FAILED: {', '.join(failed)}"), fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
