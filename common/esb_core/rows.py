"""Row models: how a task's CBF becomes a QP row, and what the controller commands, for one kind of dynamics.

The ESB controller (esb_core.controller) is the same for every robot model; a row model supplies what
depends on the input u:

* KinematicRows (this module): u = qdot. A stability task gives dh/dq u + delta >= -gain h - dh/dt
  (eq. 7 with f = 0, g = I), a safety task the same row without delta; joint velocity limits are boxes
  on u; the command is u.
* esb_core.torque.TorqueRows: u = tau on the dynamic model (Section V, QP 50); rows from the auxiliary
  CBF h' = hdot + gamma h (eqs. 48-49); torque bounds as an integral CBF on the command.

A row model holds its own per-cycle state (begin_cycle), so one cycle's rows are built once however
many stacks a Prop. 7 transition solves.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.stack import Stack
from esb_core.tasks.base import Task, TaskValue

if TYPE_CHECKING:  # esb_core.torque imports this module
    from esb_core.torque import BoundReport


class RowModel(ABC):
    """How tasks become QP rows a u + delta >= b (safety: a u >= b) and how the QP's u becomes a command."""

    #: the dynamics' name, as the services and the status report it ("velocity", "torque")
    mode: str
    #: whether joint velocity limits (boxes on u = qdot) mean anything for this input
    velocity_limits_apply: bool = False
    #: whether begin_cycle must run (it gets the tasks that may give rows, which costs a pass over them)
    needs_cycle_state: bool = False

    def begin_cycle(
        self, model: RobotModel, q: np.ndarray, qd: np.ndarray | None, t: float, tasks: Mapping[str, Task]
    ) -> None:
        """Per-cycle state, before the model is updated to q: tasks are the ones that may give rows this
        cycle (the stability tasks that are available or can still be evaluated, and every safety task). The
        kinematic rows need none."""

    @abstractmethod
    def task_rows(
        self, stack: Stack, values: Mapping[str, TaskValue], tasks: Mapping[str, Task]
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) of the stack's tasks in priority order: a (M, n_u), b (M,)."""

    @abstractmethod
    def safety_rows(self, values: Mapping[str, TaskValue], safety: Mapping[str, Task]) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) of every safety task's rows, stacked: a (S, n_u), b (S,)."""

    def reference(self) -> np.ndarray | None:
        """u_ref of the QPs' input cost |u - u_ref|^2 this cycle; None: u_ref = 0."""
        return None

    def output(self, u: np.ndarray, ok: bool, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(u as reported, command) from the blended QP input u (zeros when a QP failed, ok False)."""
        return u, u

    def auxiliary(
        self, values: Mapping[str, TaskValue], tasks: Mapping[str, Task]
    ) -> tuple[dict[str, float], dict[str, float]]:
        """(hdot, h') of each evaluated stability task, where the dynamics define them (torque mode)."""
        return {}, {}

    def reset(self) -> None:
        """Forget the state the commands carry from cycle to cycle (torque mode's dynamic extension), after
        the robot held: the next command starts afresh. The kinematic rows carry none."""

    def bound_report(self) -> BoundReport | None:
        """The bound on the last command, where the row model has one (torque mode); None otherwise."""
        return None


class KinematicRows(RowModel):
    """u = qdot [rad/s]: the row of eq. (7) with f = 0, g = I; the command is u itself."""

    mode = "velocity"
    velocity_limits_apply = True

    def __init__(self, nq: int):
        self.nq = nq
        self._no_rows = (np.zeros((0, nq)), np.zeros(0))

    def task_rows(
        self, stack: Stack, values: Mapping[str, TaskValue], tasks: Mapping[str, Task]
    ) -> tuple[np.ndarray, np.ndarray]:
        a = np.empty((len(stack), self.nq))
        b = np.empty(len(stack))
        for i, name in enumerate(stack.tasks):
            val, gain = values[name], tasks[name].gain
            a[i] = val.dh_dq[0]
            b[i] = -gain * val.h[0] - val.dh_dt[0]
        return a, b

    def safety_rows(self, values: Mapping[str, TaskValue], safety: Mapping[str, Task]) -> tuple[np.ndarray, np.ndarray]:
        rows = [(v.dh_dq, -safety[name].gain * v.h - v.dh_dt) for name, v in values.items()]
        if not rows:
            return self._no_rows
        if len(rows) == 1:  # the usual case (joint limits only): no copy
            return rows[0]
        return np.vstack([r[0] for r in rows]), np.concatenate([r[1] for r in rows])
