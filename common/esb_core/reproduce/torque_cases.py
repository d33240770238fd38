"""Torque-mode cases: `torque` (VI-E, Fig. 8), `saturation` (Example 3, Fig. 2) and `hqp` (VI-F, Fig. 9).

The planar 3-link arm (PlanarArm dynamics, gravity in the plane) is integrated with RK4 at the control
period, the torque held between cycles. Series keys: t, q, tau (applied), tau_qp (QP 50 / blended),
h1, h2, h1_prime, h2_prime, u_bound, cycle_us, qp_count (per run; the comparison cases prefix them with
the run's label). The summary follows base.py; `saturation` has no transition, so no max_du_* keys.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from esb_core.controller import EsbController
from esb_core.hqp import hqp_torque_controller
from esb_core.models import DynamicModel, PlanarArm
from esb_core.qp import Prioritization, QPWeights
from esb_core.reproduce import Case, CaseResult, register
from esb_core.tasks.base import Task
from esb_core.tasks.joint_limits import JointLimitTask
from esb_core.tasks.position import PositionTask
from esb_core.tasks.trajectory import trajectory_from_spec
from esb_core.torque import TorqueBound, TorqueConfig, rk4_step, torque_controller

_COMMON: dict[str, Any] = {
    "dt": 1e-3,  # control period = integration step [s]
    "T": 10.0,  # duration [s]
    "u_max": 60.0,  # [Nm]
    "gain": 2.0,  # gamma of h' = hdot + gamma h
    "gain2": 2.0,  # gamma' of hdot' + gamma' h' >= -delta
    "bound_gain": 50.0,  # gamma_u of the integral CBF [1/s]
    "tracking_gain": 100.0,  # k_u: tau follows the QP solution [1/s]
    # At rest every row reads delta_i = gamma gamma' |h_i|, so K delta <= 0 leaves |h_top| ~ |h_low| / kappa
    # (Remark 5): kappa = 1e3 as in VI-B; a small slack weight keeps the torques of the conflict moderate.
    "l": 1.0,
    "l_delta": 1.0,
    "l_v": 1.0,
    "kappa": 1e3,
    "masses": [1.0, 1.0, 1.0],  # [kg], uniform rods of 0.5 m
    "friction": [0.5, 0.5, 0.5],  # viscous Fv [Nm s/rad]
    "damping": 2.0,  # joint damping of the nominal torque tau_n = g(q) - damping qd [Nm s/rad]
    "q0": [0.5, 0.3, 0.3],
    "solver": "daqp",
}
# Joint limits of VI-D as a hard safety task (h' >= 0 rows), so min_safety_h is a real outcome.
_LIMITS = {"upper": [np.pi, 2 / 3 * np.pi, 2 / 3 * np.pi], "limit_gain": 4.0}
_TOP, _BOTTOM = [0.8, 0.8], [0.8, -0.8]  # targets above and below the start (Fig. 8)
H_TOL = 5e-3  # |h| below this counts as reached: |e| < 10 cm with h = -|e|^2 / 2
H_PRIME_TOL = 1e-2


def _arm(p: dict) -> PlanarArm:
    return PlanarArm(masses=p["masses"], friction=p["friction"])


def _config(p: dict, bound: TorqueBound) -> TorqueConfig:
    return TorqueConfig(
        prioritization=Prioritization(p.get("prioritization", "relaxed")),
        weights=QPWeights(p["l"], p["l_delta"], p["l_v"], p["kappa"]),
        transition_time=p.get("transition_time", 1.0),
        solver=p["solver"],
        gain2=p["gain2"],
        bound=bound,
        u_max=p["u_max"],
        bound_gain=p["bound_gain"],
        tracking_gain=p["tracking_gain"],
        damping=p["damping"],
    )


def _tasks(p: dict, targets: list) -> list[Task]:
    tasks: list[Task] = [
        PositionTask(f"h{i + 1}", p["gain"], frame="ee", target=trajectory_from_spec(target, f"h{i + 1}"))
        for i, target in enumerate(targets)
    ]
    if p.get("upper"):
        upper = np.asarray(p["upper"], float)
        tasks.append(JointLimitTask("limits", p["limit_gain"], lower=-upper, upper=upper))
    return tasks


def simulate(controller: EsbController, p: dict, schedule: list[tuple[float, str, float]]) -> dict[str, np.ndarray]:
    """Run the closed loop; schedule: (time, stack, transition duration) requests, the first at t = 0."""
    model = controller.model
    if not isinstance(model, DynamicModel):
        raise TypeError(f"{type(model).__name__} has no dynamics to integrate")
    n = round(p["T"] / p["dt"])
    q, qd = np.asarray(p["q0"], float), np.zeros(model.nq)
    names = sorted(controller.tasks)
    rec: dict[str, list] = {
        k: []
        for k in (
            "t",
            "q",
            "tau",
            "tau_qp",
            "cycle_us",
            "solve_us",
            "qp_count",
            "min_safety_h",
            "ok",
            "v_norm",
            *names,
            *(f"{k}_prime" for k in names),
        )
    }
    pending = list(schedule)
    for k in range(n):
        t = k * p["dt"]
        while pending and pending[0][0] <= t + 1e-12:
            _, stack, duration = pending.pop(0)
            controller.set_stack(stack, t, duration)
        start = time.perf_counter()
        step = controller.step(q, t, qd)
        rec["cycle_us"].append((time.perf_counter() - start) * 1e6)
        rec["solve_us"].append(step.solve_s * 1e6)
        rec["qp_count"].append(len(step.qp_sizes))
        safety = step.safety
        rec["min_safety_h"].append(min((float(v.h.min()) for v in safety.values()), default=np.nan))
        for key, value in (
            ("t", t),
            ("q", q),
            ("tau", step.command),
            ("tau_qp", step.u),
            ("ok", step.ok),
            ("v_norm", np.linalg.norm(step.v)),
        ):
            rec[key].append(value)
        for name in names:
            rec[name].append(step.h(name))
            rec[f"{name}_prime"].append(step.h_prime.get(name, np.nan))
        q, qd = rk4_step(model, q, qd, step.command, p["dt"])
        if not np.all(np.isfinite(q)):
            break
    series = {k: np.asarray(v, float) for k, v in rec.items()}
    series["u_bound"] = np.full(len(series["t"]), p["u_max"])
    series["q_final"] = q
    return series


def _max_step(tau: np.ndarray, mask: np.ndarray) -> float:
    """Largest per-cycle torque change |tau_k - tau_{k-1}|_inf over the cycles k in mask."""
    du = np.abs(np.diff(tau, axis=0)).max(axis=1)
    return float(du[mask[1:]].max(initial=0.0))


def _stats(values: np.ndarray) -> tuple[float, float]:
    return float(np.median(values)), float(np.percentile(values, 99))


def _min_or_none(values: np.ndarray) -> float | None:
    return None if np.all(np.isnan(values)) else float(np.nanmin(values))


def _qp_per_cycle(s: dict, window: np.ndarray | None) -> dict[str, Any]:
    """Same shape as the kinematic cases: mean over the run, max over the transition (None without one)."""
    count = s["qp_count"]
    return {
        "mean": float(np.mean(count)),
        "max_in_transition": int(count[window].max()) if window is not None and window.any() else None,
    }


def _summary(name: str, p: dict, s: dict, ctl: EsbController, window: np.ndarray | None) -> dict[str, Any]:
    med, p99 = _stats(s["solve_us"])
    tasks = sorted(ctl.tasks)
    return {
        "case": name,
        "params": p,
        "q_final": s["q_final"].tolist(),
        "tasks": tasks,
        "h_final": [float(s[k][-1]) for k in tasks],
        "v_final_norm": float(s["v_norm"][-1]),
        "min_safety_h": _min_or_none(s["min_safety_h"]),
        "u_max_abs": float(np.abs(s["tau"]).max()),
        "tau_norm_max": float(np.linalg.norm(s["tau"], axis=1).max()),
        "qp_per_cycle": _qp_per_cycle(s, window),
        "solve_us_median": med,
        "solve_us_p99": p99,
        "cycle_us_median": _stats(s["cycle_us"])[0],
        "qp_failures": int(np.sum(s["ok"] == 0)),
        "iterations": len(s["t"]),
    }


# --- torque (VI-E) ------------------------------------------------------------------------------

TORQUE_DEFAULTS = {
    **_COMMON,
    **_LIMITS,
    "transition_time": 1.0,
    "prioritization": "relaxed",
    "target_top": _TOP,
    "target_bottom": _BOTTOM,
}


def _swap_schedule(p: dict, duration: float) -> list[tuple[float, str, float]]:
    return [(0.0, "h1 < h2", 0.0), (p["T"] / 2, "h2 < h1", duration)]


def _run_swap(p: dict, controller_type=torque_controller, bound=TorqueBound.INTEGRAL, duration=None):
    ctl = controller_type(_arm(p), _tasks(p, [p["target_top"], p["target_bottom"]]), _config(p, bound))
    s = simulate(ctl, p, _swap_schedule(p, p["transition_time"] if duration is None else duration))
    return ctl, s


def _halves(p: dict, s: dict) -> dict[str, float]:
    """|h| and |h'| of each half's top task at the end of that half."""
    end1 = int(np.searchsorted(s["t"], p["T"] / 2)) - 1
    return {
        "h1_end_first_half": float(s["h1"][end1]),
        "h1_prime_end_first_half": float(s["h1_prime"][end1]),
        "h2_end_first_half": float(s["h2"][end1]),
        "h2_end_second_half": float(s["h2"][-1]),
        "h2_prime_end_second_half": float(s["h2_prime"][-1]),
        "h1_end_second_half": float(s["h1"][-1]),
    }


def _top_task_claims(h: dict[str, Any]) -> dict[str, bool]:
    return {
        "top_task_reached_first_half": abs(h["h1_end_first_half"]) < H_TOL
        and abs(h["h1_prime_end_first_half"]) < H_PRIME_TOL,
        "top_task_reached_second_half": abs(h["h2_end_second_half"]) < H_TOL
        and abs(h["h2_prime_end_second_half"]) < H_PRIME_TOL,
    }


def _window(p: dict, s: dict) -> np.ndarray:
    t_s = p["T"] / 2
    return (s["t"] >= t_s - 0.5 * p["dt"]) & (s["t"] <= t_s + p["transition_time"] + p["dt"])


def run_torque(p: dict) -> CaseResult:
    """VI-E, Fig. 8: h1 < h2 swapped at T/2 in a Prop. 7 transition, torque mode (QP 50) with the integral-CBF
    bound |tau| <= u_max [N m]; compared with an instantaneous switch."""
    ctl, s = _run_swap(p)
    _, hard = _run_swap(p, duration=0.0)
    window = _window(p, s)
    summary = _summary("torque", p, s, ctl, window)
    h = _halves(p, s)
    summary |= h | {
        "max_du_transition": _max_step(s["tau"], window),
        "max_du_hard_switch": _max_step(hard["tau"], window),
        "max_du_qp_transition": _max_step(s["tau_qp"], window),
        "max_du_qp_hard_switch": _max_step(hard["tau_qp"], window),
        "max_du_outside_transition": _max_step(s["tau"], ~window),
    }
    summary["claims"] = {
        **_top_task_claims(h),
        "lower_task_not_reached": min(abs(h["h2_end_first_half"]), abs(h["h1_end_second_half"])) > 10 * H_TOL,
        "torque_within_bound": summary["tau_norm_max"] <= p["u_max"] + 1e-9,
        "torque_continuous": summary["max_du_transition"] < summary["max_du_hard_switch"]
        and summary["max_du_qp_transition"] < 0.1 * summary["max_du_qp_hard_switch"],
        "safety_kept": summary["min_safety_h"] >= 0.0,
        "no_qp_failures": summary["qp_failures"] == 0,
    }
    series = {k: v for k, v in s.items() if k != "q_final"}
    series |= {"tau_hard_switch": hard["tau"], "h1_hard_switch": hard["h1"], "h2_hard_switch": hard["h2"]}
    return CaseResult(summary, series)


# --- saturation (Example 3, Fig. 2) -------------------------------------------------------------

SATURATION_DEFAULTS = {**_COMMON, "T": 5.0, "gain": 12.0, "gain2": 12.0, "target": _BOTTOM}


def _variation(tau: np.ndarray) -> tuple[float, float]:
    du = np.abs(np.diff(tau, axis=0))
    return float(du.max()), float(du.sum())


def run_saturation(p: dict) -> CaseResult:
    """Example 3, Fig. 2: one end-effector task with the torque bound enforced by saturation vs by the integral
    CBF h_u = u_max^2 - |tau|^2 on the extension tau_dot = u' (eq. 54)."""
    runs = {}
    for label, bound in (("saturated", TorqueBound.SATURATE), ("integral", TorqueBound.INTEGRAL)):
        ctl = torque_controller(_arm(p), _tasks(p, [p["target"]]), _config(p, bound))
        runs[label] = (ctl, simulate(ctl, p, [(0.0, "h1", 0.0)]))
    ctl, s = runs["integral"]
    summary = _summary("saturation", p, s, ctl, None)
    per_run = {}
    for label, (_, r) in runs.items():
        max_du, tv = _variation(r["tau"])
        per_run[label] = {
            "h_final": float(r["h1"][-1]),
            "h_prime_final": float(r["h1_prime"][-1]),
            "u_max_abs": float(np.abs(r["tau"]).max()),
            "tau_norm_max": float(np.linalg.norm(r["tau"], axis=1).max()),
            "qp_torque_max_abs": float(np.abs(r["tau_qp"]).max()),
            "max_du": max_du,
            "total_variation": tv,
        }
    summary |= per_run
    sat, icbf = per_run["saturated"], per_run["integral"]
    summary["claims"] = {
        "bound_active": sat["qp_torque_max_abs"] > p["u_max"],  # else the comparison shows nothing
        "saturated_reaches_target": abs(sat["h_final"]) < H_TOL,
        "integral_reaches_target": abs(icbf["h_final"]) < H_TOL,
        "integral_within_bound": icbf["tau_norm_max"] <= p["u_max"] + 1e-9,
        "integral_smoother": icbf["max_du"] < sat["max_du"] and icbf["total_variation"] < sat["total_variation"],
    }
    series = {"t": s["t"], "u_bound": s["u_bound"]}
    for label, (_, r) in runs.items():
        series |= {
            f"tau_{label}": r["tau"],
            f"h1_{label}": r["h1"],
            f"h1_prime_{label}": r["h1_prime"],
            f"q_{label}": r["q"],
        }
    return CaseResult(summary, series)


# --- hqp (VI-F) ---------------------------------------------------------------------------------


def run_hqp(p: dict) -> CaseResult:
    """VI-F, Fig. 9: the swap of `torque` by ESB and by the HQP baseline: QPs per cycle, their sizes, solve
    times [us] and each half's top task."""
    esb_ctl, esb = _run_swap(p)
    hqp_ctl, hqp = _run_swap(p, hqp_torque_controller, TorqueBound.NONE)
    _, hard = _run_swap(p, duration=0.0)
    window = _window(p, esb)
    summary = _summary("hqp", p, esb, esb_ctl, window)
    summary |= {
        "max_du_transition": _max_step(esb["tau"], window),
        "max_du_hard_switch": _max_step(hard["tau"], window),
    }
    figures: dict[str, dict[str, Any]] = {}
    for label, ctl, s in (("esb", esb_ctl, esb), ("hqp", hqp_ctl, hqp)):
        sizes = sorted({size for qp in ctl.stack_qps().values() for size in qp.sizes()})
        figures[label] = {
            "qp_per_cycle": _qp_per_cycle(s, window),
            "qp_sizes": [{"variables": v, "constraints": c} for v, c in sizes],
            "solve_us_median": _stats(s["solve_us"])[0],
            "solve_us_p99": _stats(s["solve_us"])[1],
            "solve_us_median_transition": _stats(s["solve_us"][window])[0],
            "cycle_us_median": _stats(s["cycle_us"])[0],
            "cycle_us_p99": _stats(s["cycle_us"])[1],
            "cycle_us_median_transition": _stats(s["cycle_us"][window])[0],
            "u_max_abs": float(np.abs(s["tau"]).max()),
            "max_du_transition": _max_step(s["tau"], window),
            "qp_failures": int(np.sum(s["ok"] == 0)),
            **_halves(p, s),
        }
    summary |= figures
    e, h = figures["esb"], figures["hqp"]
    summary["claims"] = {
        "esb_top_task_each_half": all(_top_task_claims(e).values()),
        "hqp_top_task_each_half": all(_top_task_claims(h).values()),
        "esb_fewer_qps_in_transition": e["qp_per_cycle"]["max_in_transition"] < h["qp_per_cycle"]["max_in_transition"],
        # QP solve time per cycle (the paper's argument); whole cycles share the model evaluation, so their
        # gap is narrower and load noise can hide it: bench/controller.py measures both, on a quiet machine.
        "esb_cheaper_per_cycle": e["solve_us_median_transition"] < h["solve_us_median_transition"],
        "hqp_within_box": h["u_max_abs"] <= p["u_max"] + 1e-6,
    }
    series = {"t": esb["t"], "u_bound": esb["u_bound"]}
    for label, s in (("esb", esb), ("hqp", hqp)):
        series |= {
            f"q_{label}": s["q"],
            f"tau_{label}": s["tau"],
            f"h1_{label}": s["h1"],
            f"h2_{label}": s["h2"],
            f"cycle_us_{label}": s["cycle_us"],
            f"qp_count_{label}": s["qp_count"],
        }
    return CaseResult(summary, series)


register(
    Case(
        "torque",
        "VI-E: dependent tasks swapped, torque control, integral CBF |tau| <= u_max (Fig. 8)",
        TORQUE_DEFAULTS,
        run_torque,
    ),
    Case(
        "saturation",
        "Example 3: a-posteriori saturation vs integral CBF torque bound (Fig. 2)",
        SATURATION_DEFAULTS,
        run_saturation,
    ),
    Case(
        "hqp",
        "VI-F: HQP baseline (strict levels, box torque bounds) vs ESB on the torque swap (Fig. 9)",
        TORQUE_DEFAULTS,
        run_hqp,
    ),
)
