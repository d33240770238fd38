"""Torque mode (paper Section V): ESB tasks on the dynamic model D(q) qdd + C qd + Fv qd + g(q) = tau.

State x = [q, qd], input u = tau (eqs. 44-46). A task CBF h(q, t) has relative degree 2, so its QP row
comes from the auxiliary CBF h' = hdot + gamma h (eqs. 48-49):

    hdot  = dh/dq qd + dh/dt
    hddot = r + dh/dq qdd,     qdd = D^-1 (tau - C qd - Fv qd - g)
    r     = qd' d2h/dq2 qd + 2 d2h/dqdt qd + d2h/dt2   (drift of hdot along the motion)

and hdot' + gamma' h' >= -delta (QP 50) becomes the row a tau + delta >= b with

    a = dh/dq D^-1,    b = -(r + dh/dq D^-1 (-C qd - Fv qd - g) + gamma hdot + gamma' h').

r is a central difference of the analytic gradient along the direction (qd, 1) in (q, t). Safety rows
are the same without delta. The stack, Prop. 7 transitions and the QPs are the ESB controller's
(esb_core.controller); only the rows differ: TorqueRows is the row model it takes. The cost is
|tau - tau_n|^2 with the nominal torque tau_n = g(q) - damping qd, i.e. (50)'s |u|^2 for the input
u = tau - tau_n: with the literal |tau|^2 (gravity_compensation off, damping 0) the directions no task
constrains get no torque and the arm falls freely along them.
Torque bounds (Section V-B, VI-E):

* INTEGRAL: the dynamic extension tau_dot = u' (eq. 54) with the integral CBF h_u = u_max^2 - |tau|^2
  (Ames et al. [47]). u' = phi + v, phi = -k_u (tau - tau_qp) drives tau towards the QP solution and v
  is the minimal correction. We enforce the sampled-data form h_u(k+1) >= (1 - gamma_u dt) h_u(k), whose
  first-order expansion is -2 tau' u' + gamma_u h_u >= 0 and which, unlike that expansion, keeps
  |tau| <= u_max exactly at any dt; its feasible set is a ball, so the minimal v is a projection. With a
  bound per joint (u_max a vector: a real robot's torque limits) there is one such CBF per joint,
  h_u,i = u_max,i^2 - tau_i^2, and the feasible set is a box.
* SATURATE: a-posteriori clipping of each joint torque to +-u_max (the comparison of Fig. 2).
* NONE: tau = the QP solution.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import Enum

import numpy as np

from esb_core.controller import ControllerConfig, EsbController
from esb_core.models.base import DynamicModel, RobotModel
from esb_core.rows import RowModel
from esb_core.stack import Stack
from esb_core.tasks.base import Task, TaskValue

FD_STEP = 1e-5  # length of the (q, t) step of the drift's central difference


class TorqueBound(Enum):
    """How the commanded torque is kept within u_max (Section V-B)."""

    NONE = "none"
    SATURATE = "saturate"
    INTEGRAL = "integral"


@dataclass
class TorqueConfig(ControllerConfig):
    """ControllerConfig plus the torque-mode gains and bounds of Section V."""

    gain2: float = 4.0  # gamma' of  hdot' + gamma' h' >= -delta
    bound: TorqueBound = TorqueBound.INTEGRAL
    # [Nm]: a number bounds |tau| (2-norm) for INTEGRAL and each joint for SATURATE; a vector (one entry per
    # joint) bounds each joint, for both
    u_max: float | np.ndarray = 60.0
    bound_gain: float = 50.0  # gamma_u of the integral CBF [1/s]
    tracking_gain: float = 100.0  # k_u of phi = -k_u (tau - tau_qp) [1/s]
    gravity_compensation: bool = True  # tau_n includes g(q)
    damping: float = 0.0  # tau_n includes -damping qd [Nm s/rad]


@dataclass(frozen=True)
class BoundReport:
    """The torque bound this cycle: u_max per joint [Nm], the margin u_max - |tau| [Nm], and per joint whether
    the bound changed the QP's torque (the integral CBF's correction v, or the clipping)."""

    limit: np.ndarray
    margin: np.ndarray
    active: np.ndarray  # bool per joint


@dataclass
class _Dynamics:
    q: np.ndarray
    qd: np.ndarray
    D_inv: np.ndarray
    bias: np.ndarray  # -C qd - Fv qd - g
    nominal: np.ndarray  # tau_n


class TorqueRows(RowModel):
    """u = tau [Nm] on a DynamicModel: the rows of QP (50) from h' (eqs. 48-49), the nominal torque tau_n as
    the QPs' reference, and the torque bound (TorqueConfig.bound) applied to the blended QP torque."""

    mode = "torque"
    needs_cycle_state = True

    def __init__(self, model: RobotModel, config: TorqueConfig):
        if not isinstance(model, DynamicModel):
            raise TypeError(f"torque mode needs a model with dynamics; {type(model).__name__} has none")
        self.model = model
        self.dynamics: DynamicModel = model
        self.config = config
        self.tau: np.ndarray | None = None  # state of the dynamic extension (INTEGRAL)
        self.report: BoundReport | None = None  # the last command's bound (output)
        self._t_prev = 0.0
        self._dyn: _Dynamics | None = None
        self._drift: dict[str, np.ndarray] = {}
        self._row_cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def begin_cycle(
        self, model: RobotModel, q: np.ndarray, qd: np.ndarray | None, t: float, tasks: Mapping[str, Task]
    ) -> None:
        if qd is None:
            raise ValueError("torque mode needs the joint velocities qd in every step")
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        dyn, cfg = self.dynamics, self.config
        self._drift = self._drifts(q, qd, t, tasks)
        nominal = (dyn.gravity(q) if cfg.gravity_compensation else np.zeros(dyn.nq)) - cfg.damping * qd
        self._dyn = _Dynamics(
            q, qd, np.linalg.inv(dyn.mass_matrix(q)), -dyn.nonlinear_effects(q, qd) - dyn.friction * qd, nominal
        )
        self._row_cache = {}

    # --- rows of QP (50) ----------------------------------------------------------------------
    def task_rows(
        self, stack: Stack, values: Mapping[str, TaskValue], tasks: Mapping[str, Task]
    ) -> tuple[np.ndarray, np.ndarray]:
        rows = [self._task_row(name, values[name], tasks[name].gain) for name in stack.tasks]
        if not rows:
            return np.zeros((0, self.model.nq)), np.zeros(0)
        return np.vstack([r[0] for r in rows]), np.concatenate([r[1] for r in rows])

    def _task_row(self, name: str, val: TaskValue, gain: float) -> tuple[np.ndarray, np.ndarray]:
        """A task's row, computed once per cycle however many stacks (transitions) use it."""
        row = self._row_cache.get(name)
        if row is None:
            row = self._row_cache[name] = self._rows(val, self._drift[name], gain)
        return row

    def safety_rows(self, values: Mapping[str, TaskValue], safety: Mapping[str, Task]) -> tuple[np.ndarray, np.ndarray]:
        rows = [self._rows(v, self._drift[name], safety[name].gain) for name, v in values.items()]
        if not rows:
            return np.zeros((0, self.model.nq)), np.zeros(0)
        return np.vstack([r[0] for r in rows]), np.concatenate([r[1] for r in rows])

    def _rows(self, val: TaskValue, drift: np.ndarray, gain: float) -> tuple[np.ndarray, np.ndarray]:
        dyn = self._cycle()
        h_dot, h_prime = auxiliary_cbf(val, dyn.qd, gain)
        a = val.dh_dq @ dyn.D_inv
        b = -(drift + a @ dyn.bias + gain * h_dot + self.config.gain2 * h_prime)
        return a, b

    def _cycle(self) -> _Dynamics:
        if self._dyn is None:
            raise RuntimeError("TorqueRows used before begin_cycle")
        return self._dyn

    def reference(self) -> np.ndarray:
        return self._cycle().nominal

    def auxiliary(
        self, values: Mapping[str, TaskValue], tasks: Mapping[str, Task]
    ) -> tuple[dict[str, float], dict[str, float]]:
        qd = self._cycle().qd
        h_dot, h_prime = {}, {}
        for name, val in values.items():
            hd, hp = auxiliary_cbf(val, qd, tasks[name].gain)
            h_dot[name], h_prime[name] = float(hd[0]), float(hp[0])
        return h_dot, h_prime

    def _drifts(self, q: np.ndarray, qd: np.ndarray, t: float, tasks: Mapping[str, Task]) -> dict[str, np.ndarray]:
        """r of every task: d/de [dh/dq(q + e qd, t + e) qd + dh/dt(q + e qd, t + e)] at e = 0."""
        self.model.update(q)
        drifts: dict[str, np.ndarray] = {}
        for name, task in tasks.items():  # analytic where the task and the model can (J-dot qd)
            r = task.drift(self.model, qd, t)
            if r is not None:
                drifts[name] = np.atleast_1d(np.asarray(r, float))
        numeric = {name: task for name, task in tasks.items() if name not in drifts}
        if numeric:  # the rest by a central difference of the analytic gradient along (qd, 1)
            eps = FD_STEP / np.sqrt(1.0 + float(qd @ qd))
            rates = []
            for sign in (1.0, -1.0):
                self.model.update(q + sign * eps * qd)
                rates.append(
                    {name: h_rate(task.evaluate(self.model, t + sign * eps), qd) for name, task in numeric.items()}
                )
            drifts |= {name: (rates[0][name] - rates[1][name]) / (2.0 * eps) for name in numeric}
        return drifts

    # --- the command: torque bounds -------------------------------------------------------------
    def output(self, u: np.ndarray, ok: bool, t: float) -> tuple[np.ndarray, np.ndarray]:
        tau_qp = u if ok else self.dynamics.gravity(self._cycle().q)  # a failed QP holds the arm against gravity
        tau, active = self._bound(tau_qp, t)
        self.report = self._report(tau, active)
        return tau_qp, tau

    def reset(self) -> None:
        """Forget the dynamic extension's torque: the next command starts from that cycle's QP solution (after
        a hold, when the robot's torque was not this controller's)."""
        self.tau = None

    def bound_report(self) -> BoundReport | None:
        return self.report

    def _bound(self, tau_qp: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The bounded torque and, per joint, whether the bound changed it."""
        cfg = self.config
        if cfg.bound is TorqueBound.NONE:
            return tau_qp, np.zeros(len(tau_qp), bool)
        if cfg.bound is TorqueBound.SATURATE:
            tau = np.clip(tau_qp, -cfg.u_max, cfg.u_max)
            return tau, tau != tau_qp
        if self.tau is None:  # the extension starts at the first QP solution, inside the bound
            nominal = tau_qp
            self.tau = project_to_bound(tau_qp, cfg.u_max)
        else:
            dt = max(t - self._t_prev, 0.0)
            nominal = tracking_step(self.tau, tau_qp, dt, cfg.tracking_gain)
            self.tau = integral_cbf_projection(self.tau, nominal, dt, cfg.u_max, cfg.bound_gain)
        self._t_prev = t
        scale = np.maximum(np.broadcast_to(np.asarray(cfg.u_max, float), self.tau.shape), 1.0)
        return self.tau.copy(), np.abs(self.tau - nominal) > 1e-9 * scale  # v != 0: tau left the path phi

    def _report(self, tau: np.ndarray, active: np.ndarray) -> BoundReport:
        cfg, n = self.config, self.model.nq
        limit = np.broadcast_to(np.asarray(cfg.u_max, float), (n,)).copy()
        if np.ndim(cfg.u_max) == 0 and cfg.bound is TorqueBound.INTEGRAL:  # one bound on the 2-norm
            margin = np.full(n, float(cfg.u_max) - float(np.linalg.norm(tau)))
        else:
            margin = limit - np.abs(tau)
        return BoundReport(limit, margin, active)


def torque_controller(
    model: RobotModel, tasks: Iterable[Task] = (), config: TorqueConfig | None = None
) -> EsbController:
    """The ESB controller in torque mode (Section V): TorqueRows on the model's dynamics; step() needs qd."""
    config = config or TorqueConfig()
    return EsbController(model, tasks, config, rows=TorqueRows(model, config))


def auxiliary_cbf(val: TaskValue, qd: np.ndarray, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """(hdot, h') with h' = hdot + gain h, the auxiliary CBF of eq. (48)."""
    h_dot = h_rate(val, qd)
    return h_dot, h_dot + gain * val.h


def h_rate(val: TaskValue, qd: np.ndarray) -> np.ndarray:
    """hdot = dh/dq qd + dh/dt."""
    return val.dh_dq @ qd + val.dh_dt


def project_to_ball(x: np.ndarray, radius: float) -> np.ndarray:
    """The point of the ball |x| <= radius nearest to x (x itself when inside)."""
    norm = float(np.linalg.norm(x))
    return x if norm <= radius else x * (radius / norm)


def project_to_bound(x: np.ndarray, u_max: float | np.ndarray) -> np.ndarray:
    """The nearest point of the ball |x| <= u_max (a number) or of the box |x_i| <= u_max_i (a vector)."""
    if np.ndim(u_max) == 0:
        return project_to_ball(x, float(u_max))
    return np.clip(x, -u_max, u_max)


def integral_cbf_step(
    tau: np.ndarray, tau_qp: np.ndarray, dt: float, u_max: float | np.ndarray, gamma_u: float, k_u: float
) -> np.ndarray:
    """One step of tau_dot = phi + v: phi tracks tau_qp, v is the smallest change keeping
    h_u(tau_next) >= (1 - gamma_u dt) h_u(tau), i.e. |tau_next| <= sqrt(u_max^2 - (1 - gamma_u dt) h_u(tau)).

    u_max a number: h_u = u_max^2 - |tau|^2, a ball. u_max a vector [Nm]: one CBF per joint,
    h_u,i = u_max,i^2 - tau_i^2, each |tau_i| within its own radius (a box: the projection is a clip)."""
    return integral_cbf_projection(tau, tracking_step(tau, tau_qp, dt, k_u), dt, u_max, gamma_u)


def tracking_step(tau: np.ndarray, tau_qp: np.ndarray, dt: float, k_u: float) -> np.ndarray:
    """tau + dt phi, phi = -k_u (tau - tau_qp): the extension's step towards the QP torque, before v."""
    return tau + min(k_u * dt, 1.0) * (tau_qp - tau)


def integral_cbf_projection(
    tau: np.ndarray, nominal: np.ndarray, dt: float, u_max: float | np.ndarray, gamma_u: float
) -> np.ndarray:
    """The point nearest to `nominal` that keeps h_u(next) >= (1 - gamma_u dt) h_u(tau) (integral_cbf_step)."""
    decay = max(1.0 - gamma_u * dt, 0.0)
    if np.ndim(u_max) == 0:
        h_u = u_max**2 - float(tau @ tau)
        return project_to_ball(nominal, float(np.sqrt(max(u_max**2 - decay * h_u, 0.0))))
    u_max = np.asarray(u_max, float)
    radius = np.sqrt(np.maximum(u_max**2 - decay * (u_max**2 - tau**2), 0.0))
    return np.clip(nominal, -radius, radius)


def rk4_step(
    model: DynamicModel, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate eq. (44) over dt with tau held (zero-order hold), classic Runge-Kutta 4."""

    def f(x_q, x_qd):
        return x_qd, model.forward_dynamics(x_q, x_qd, tau)

    k1 = f(q, qd)
    k2 = f(q + 0.5 * dt * k1[0], qd + 0.5 * dt * k1[1])
    k3 = f(q + 0.5 * dt * k2[0], qd + 0.5 * dt * k2[1])
    k4 = f(q + dt * k3[0], qd + dt * k3[1])
    return (q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]), qd + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))
