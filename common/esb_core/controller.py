"""The ESB controller: tasks, the active stack, Prop. 7 transitions and one QP per stack, every cycle.

Pure computation: the controller service and `esb reproduce` drive it. What depends on the dynamics
comes from a row model (esb_core.rows): KinematicRows (u = qdot, the default) or
esb_core.torque.TorqueRows (u = tau, Section V). What QP a stack gets comes from a QP factory: the ESB QP
of eq. (13) by default, or the strict-hierarchy baseline (esb_core.hqp). A task that is temporarily
unavailable (a measured target missing or stale) is blended out of the stack and back in when it
returns, so u never jumps.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from esb_core.infeasibility import conflicting_rows
from esb_core.limits import InputLimit
from esb_core.models.base import RobotModel, UnknownFrameError
from esb_core.qp import Prioritization, PrioritizedQP, QPWeights, StackQP
from esb_core.rows import KinematicRows, RowModel
from esb_core.stack import Stack, StackError, parse_stack
from esb_core.tasks.base import Task, TaskKind, TaskSpecError, TaskValue
from esb_core.transition import StackTransition


@dataclass
class ControllerConfig:
    """The QP (which prioritization, its weights, the solver) and the Prop. 7 transition time T [s]."""

    prioritization: Prioritization = Prioritization.RELAXED
    weights: QPWeights = field(default_factory=QPWeights)
    transition_time: float = 1.5
    solver: str = "osqp"


@dataclass
class ControlStep:
    """One cycle's result: the blended QP input u (Prop. 7), the command to send (u itself in velocity mode,
    the bounded torque in torque mode), the tasks' values and slacks, and what the QPs cost."""

    u: np.ndarray
    ok: bool
    status: str
    qp_count: int
    values: dict[str, TaskValue]  # evaluated at this q: the blended stacks' tasks (evaluate_all: every available one)
    suspended: set[str]  # tasks of the requested stack that are unavailable now
    safety: dict[str, TaskValue]  # every safety task, evaluated at this q
    delta: dict[str, float]  # slack of each task in the target stack
    v: np.ndarray  # prioritisation relaxation of the target stack
    stack: Stack  # the requested stack
    previous: Stack | None  # the stack being blended out
    progress: float  # 1.0 when no transition runs
    command: np.ndarray  # what the robot gets: u [rad/s] (velocity mode) or the bounded torque [Nm]
    qp_sizes: list[tuple[int, int]]  # (variables, constraints) of every QP solved this cycle
    solve_s: float  # wall time inside the QP solvers this cycle [s]
    h_dot: dict[str, float] = field(default_factory=dict)  # torque mode: hdot of each evaluated task
    h_prime: dict[str, float] = field(default_factory=dict)  # torque mode: h' of eq. (48)
    conflict: tuple[str, ...] = ()  # a QP failed: the safety rows that together admit no input (esb_core.infeasibility)

    def h(self, name: str) -> float:
        """h of a stability task evaluated this cycle, NaN if it was not evaluated."""
        return float(self.values[name].h[0]) if name in self.values else float("nan")


SPARE_QPS = 2  # per stack size: the two stacks of a transition can have the same size

#: builds one stack's QP: (n_u, stack size, safety rows, u_lower, u_upper) -> StackQP
QPFactory = Callable[[int, int, int, "np.ndarray | None", "np.ndarray | None"], StackQP]


class EsbController:
    """The ESB controller of the paper: stability tasks in a priority stack (K of eq. 14, V of eq. 15), safety
    tasks as hard rows, input limits as boxes, one QP (eq. 13) per stack solved every cycle, and stack changes
    blended over T (Prop. 7). What the rows and the command are comes from the row model (velocity or torque)."""

    def __init__(
        self,
        model: RobotModel,
        tasks: Iterable[Task] = (),
        config: ControllerConfig | None = None,
        rows: RowModel | None = None,
        qp_factory: QPFactory | None = None,
    ):
        """model: the robot; rows: the dynamics (default KinematicRows, u = qdot); qp_factory: each stack's QP
        (default the ESB QP of config.prioritization)."""
        self.model = model
        self.config = config or ControllerConfig()
        self.rows = rows or KinematicRows(model.nq)
        self._qp_factory = qp_factory or self._esb_qp
        self.tasks: dict[str, Task] = {}
        self.safety: dict[str, Task] = {}
        self.limits: dict[str, InputLimit] = {}  # the QP's input bounds, not tasks (esb_core.limits)
        self.stack = Stack(())  # as requested
        self.transition = StackTransition(Stack(()), self.config.transition_time)
        self._qps: dict[Stack, StackQP] = {}
        self._spares: dict[int, list[StackQP]] = {}  # never-solved QPs by stack size (prepare_step)
        self._reserved: dict[Stack, None] = {}  # stacks to keep a prepared QP for, in order (reserve)
        self.qp_failures = 0
        self._conflict: tuple[str, ...] | None = None  # of the failure under way (None: no failure, or not found yet)
        for task in tasks:
            self.add_task(task)

    # --- definition -------------------------------------------------------------------------
    max_tasks: int = 64  # most tasks and limits together (a guard against runaway requests); per instance too

    def add_task(self, task: Task) -> None:
        """Add a stability task (stackable) or a safety task (always enforced); TaskSpecError if the name is
        taken, the cap max_tasks is reached or the task does not fit the robot."""
        self._check_new(task.name)
        try:
            task.validate(self.model)
        except UnknownFrameError as exc:
            raise TaskSpecError(f"task {task.name!r}: {exc}") from None
        if task.kind is TaskKind.SAFETY:
            self.safety[task.name] = task
            self._forget_qps()
        else:
            self.tasks[task.name] = task

    def add_limit(self, limit: InputLimit) -> None:
        """Add input bounds (esb_core.limits); TaskSpecError as add_task. Every QP is set up again."""
        self._check_new(limit.name)
        if not self.rows.velocity_limits_apply:
            raise TaskSpecError(
                f"{limit.name!r}: joint velocity limits bound u = qdot; in {self.rows.mode} mode the "
                "input is not a velocity (torque bounds are TorqueConfig's)"
            )
        limit.validate(self.model)
        self.limits[limit.name] = limit
        self._forget_qps()

    def _check_new(self, name: str) -> None:
        if name in self.tasks or name in self.safety or name in self.limits:
            raise TaskSpecError(f"a task named {name!r} already exists; remove it first")
        defined = len(self.tasks) + len(self.safety) + len(self.limits)
        if defined >= self.max_tasks:
            raise TaskSpecError(
                f"cannot add {name!r}: the controller holds {defined} tasks and limits, the most "
                f"it takes (max_tasks = {self.max_tasks}); remove one first"
            )

    def remove_task(self, name: str) -> None:
        """Remove a task that no stack in use names; TaskSpecError otherwise."""
        if name in self.stack.tasks or any(name in s.tasks for s in self.transition.stacks()):
            raise TaskSpecError(f"task {name!r} is in the stack {self.stack}; take it out of the stack first")
        for group in (self.tasks, self.safety):
            if name in group:
                del group[name]
                self._reserved = {s: None for s in self._reserved if name not in s.tasks}
                self._forget_qps()
                return
        raise TaskSpecError(f"no task named {name!r}; defined: {', '.join(self.task_names()) or 'none'}")

    def remove_limit(self, name: str) -> None:
        """Remove an input limit; TaskSpecError if there is none of that name."""
        if name not in self.limits:
            raise TaskSpecError(f"no limit named {name!r}; defined: {', '.join(self.limits) or 'none'}")
        del self.limits[name]
        self._forget_qps()

    def task_names(self) -> list[str]:
        """Every defined name: stability tasks, safety tasks and input limits."""
        return [*self.tasks, *self.safety, *self.limits]

    def set_stack(self, stack: Stack | str, t: float, duration: float | None = None) -> Stack:
        """Validate and start the transition to `stack`, its QPs prepared (prepare_now: a spare, most often) and
        its variants reserved; raises StackError and changes nothing on error."""
        if isinstance(stack, str):
            stack = parse_stack(stack)
        stack.check(self.tasks, self.safety)
        self.reserve(stack)
        self.stack = stack
        self.transition.request(self._effective(stack, t), t, duration)
        self.prepare_now(self.transition.stacks())  # set between cycles: the next one only solves
        return stack

    # --- one cycle --------------------------------------------------------------------------
    def step(self, q: np.ndarray, t: float, qd: np.ndarray | None = None, evaluate_all: bool = True) -> ControlStep:
        """One cycle at (q, t) (qd: the joint velocities, which torque mode needs). evaluate_all=False evaluates
        only the tasks of the blended stacks (the QPs need no more); the service evaluates the others for its
        status after the command is out (evaluate_rest)."""
        rows = self.rows
        if rows.needs_cycle_state:
            # every task that may give a row: the available ones, and those that can still be evaluated on old
            # data, which a transition blends out (a look-at whose tag went stale, still in the previous stack)
            rows.begin_cycle(
                self.model,
                q,
                qd,
                t,
                {name: task for name, task in self.tasks.items() if task.available(t) or task.can_evaluate()}
                | self.safety,
            )
        self.model.update(q)
        effective = self._effective(self.stack, t)
        if effective != self.transition.target:
            self.transition.request(effective, t)  # a task became (un)available: blend, do not jump
        self.transition.advance(t)
        stacks = self.transition.stacks()
        needed = {name for stack in stacks for name in stack.tasks}
        values = {
            name: task.evaluate(self.model, t)
            for name, task in self.tasks.items()
            if (name in needed or (evaluate_all and task.available(t))) and task.can_evaluate()
        }
        safety = {name: task.evaluate(self.model, t) for name, task in self.safety.items()}
        safety_a, safety_b = rows.safety_rows(safety, self.safety)
        reference = rows.reference()
        solutions = {}
        sizes: list[tuple[int, int]] = []
        solve_s = 0.0
        for stack in stacks:
            a, b = rows.task_rows(stack, values, self.tasks)
            qp = self._qp(stack)
            if reference is not None:
                qp.set_reference(reference)
            start = time.perf_counter()
            solutions[stack] = qp.solve(a, b, safety_a, safety_b)
            solve_s += time.perf_counter() - start
            sizes.extend(qp.sizes())
        failed = [f"{s}: {sol.status}" for s, sol in solutions.items() if not sol.ok]
        target = solutions[self.transition.target]
        if failed:
            self.qp_failures += 1
            u = np.zeros(self.model.nq)
            if self._conflict is None:  # once per failure: the rows change little while the robot holds
                self._conflict = self.conflicting_rows(safety, safety_a, safety_b)
            if self._conflict:
                failed.append(f"the safety rows {', '.join(self._conflict)} admit no input; holding")
        else:
            self._conflict = None
            u = self.transition.combine(t, {s: sol.u for s, sol in solutions.items()})
        u, command = rows.output(u, not failed, t)
        h_dot, h_prime = rows.auxiliary(values, self.tasks)
        return ControlStep(
            u=u,
            ok=not failed,
            status="; ".join(failed) if failed else target.status,
            qp_count=len(solutions),
            values=values,
            safety=safety,
            suspended={name for name in self.stack.tasks if not self.tasks[name].available(t)},
            delta={name: float(d) for name, d in zip(self.transition.target.tasks, target.delta, strict=True)},
            v=target.v,
            stack=self.stack,
            previous=self.transition.source,
            progress=self.transition.progress(t),
            command=command,
            qp_sizes=sizes,
            solve_s=solve_s,
            h_dot=h_dot,
            h_prime=h_prime,
            conflict=(self._conflict or ()) if failed else (),
        )

    def conflicting_rows(self, safety: dict[str, TaskValue], a: np.ndarray, b: np.ndarray) -> tuple[str, ...]:
        """The labels of the safety rows (a u >= b, with the input bounds) that no input meets together: "task" for
        a one-row task, the task's own row labels (a collision task: "task[body|other]") or "task[i]" otherwise."""
        labels: list[str] = []
        for name, value in safety.items():
            own = getattr(self.safety[name], "row_labels", None)
            rows = value.h.size
            named = own() if callable(own) else []
            labels += named if len(named) == rows else ([name] if rows == 1 else [f"{name}[{i}]" for i in range(rows)])
        lo, hi = self._input_bounds() if self.rows.velocity_limits_apply else (None, None)
        return tuple(conflicting_rows(a, b, labels, lo, hi))

    def evaluate_rest(self, step: ControlStep, t: float) -> dict[str, TaskValue]:
        """step.values plus every other available task, at the model's current q (call it before the next
        step or model update): what step(evaluate_all=True) would have returned."""
        values = dict(step.values)
        for name, task in self.tasks.items():
            if name not in values and task.available(t) and task.can_evaluate():
                values[name] = task.evaluate(self.model, t)
        return values

    # --- QPs ----------------------------------------------------------------------------------
    def _input_bounds(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(lo, hi) on u, the tightest of every limit per joint; (None, None) without limits."""
        if not self.limits:
            return None, None
        lows, highs = zip(*(limit.bounds() for limit in self.limits.values()), strict=True)
        return np.max(lows, axis=0), np.min(highs, axis=0)

    def n_safety_rows(self) -> int:
        """Rows the safety tasks give (the joint limits: two per joint)."""
        return sum(task.evaluate(self.model, 0.0).h.size for task in self.safety.values())

    def reserve(self, stack: Stack) -> None:
        """Keep QPs prepared for `stack` and for it less its measured tasks (a look-at whose tag goes out of
        view), ahead of need: a stack scheduled for later, or one about to be set (prepare_step does the work)."""
        measured = [n for n in stack.tasks if getattr(self.tasks.get(n), "measurement", None) is not None]
        variants = [stack, *(stack.without([n]) for n in measured), stack.without(measured)]
        for variant in variants:
            self._reserved.setdefault(variant, None)
            if variant not in self._qps and self._spares.get(len(variant)):
                self._qps[variant] = self._take(len(variant))  # a spare: prepared already, most often

    def ready(self, stack: Stack) -> bool:
        """True when the QP of `stack` is prepared: its first solve costs no set-up."""
        qp = self._qps.get(stack)
        return qp is not None and qp.prepared

    def prepare_step(self) -> bool:
        """Do one piece of QP preparation ahead of need (one StackQP.prepare_step); False when nothing is left.
        For a real-time caller's idle time: a stack change, a scheduled one or a task turning unavailable or
        available again, then solves prepared QPs instead of setting them up in the very cycle that first
        needs them. In order: the QPs of the stacks solved or reserved (reserve),
        then SPARE_QPS spares per stack size (0 to the number of stability tasks). Preparation uses no cycle
        data: a prepared QP answers exactly as one set up in the cycle that needs it."""
        for stack in self._reserved:
            if stack not in self._qps:
                self._qps[stack] = self._take(len(stack))
                return True
        if any(qp.prepare_step() for qp in self._qps.values()):
            return True
        for size in range(len(self.tasks) + 1):
            spares = self._spares.setdefault(size, [])
            if any(qp.prepare_step() for qp in spares):
                return True
            if len(spares) < SPARE_QPS:
                spares.append(self._new_qp(size))
                return True
        return False

    def stack_qps(self) -> dict[Stack, StackQP]:
        """The QP of every stack solved or reserved so far (read-only use: sizes, fallback counts)."""
        return dict(self._qps)

    def _qp(self, stack: Stack) -> StackQP:
        qp = self._qps.get(stack)
        if qp is None:
            qp = self._qps[stack] = self._take(len(stack))
        return qp

    def _take(self, size: int) -> StackQP:
        """A spare of that size (the most prepared one), or a new QP."""
        spares = self._spares.get(size)
        return spares.pop(0) if spares else self._new_qp(size)

    def new_stack_qp(self, size: int) -> StackQP:
        """A fresh QP of the kind this controller solves (its factory, bounds and safety rows) for a stack of
        `size` tasks, not one of the controller's own: for solving a stack once (esb_core.stack_analysis)."""
        return self._new_qp(size)

    def _new_qp(self, size: int) -> StackQP:
        lo, hi = self._input_bounds() if self.rows.velocity_limits_apply else (None, None)
        return self._qp_factory(self.model.nq, size, self.n_safety_rows(), lo, hi)

    def _esb_qp(self, n_u: int, size: int, n_safety: int, lo: np.ndarray | None, hi: np.ndarray | None) -> StackQP:
        """The ESB QP of config.prioritization (eq. 7, 12 or 13) for one stack."""
        return PrioritizedQP(
            n_u, size, n_safety, self.config.prioritization, self.config.weights, lo, hi, self.config.solver
        )

    def _forget_qps(self) -> None:
        """The safety rows or input bounds changed: every QP, spares included, has the wrong shape now (the
        reserved stacks stay reserved: prepare_step sets them up again). The stacks in use get theirs at once
        (prepare_now): a request changes this between cycles, and the next cycle sets nothing up."""
        self._qps.clear()
        self._spares.clear()
        self.prepare_now(self.transition.stacks())

    def prepare_now(self, stacks: Iterable[Stack]) -> None:
        """Prepare the QPs of `stacks` completely, now: for a change applied between two cycles (a live request),
        so that the next cycle only solves. A spare of the size is taken when there is one (prepared already)."""
        for stack in stacks:
            qp = self._qp(stack)
            while qp.prepare_step():
                pass

    def _effective(self, stack: Stack, t: float) -> Stack:
        return stack.without(name for name in stack.tasks if not self.tasks[name].available(t))


__all__ = ["ControlStep", "ControllerConfig", "EsbController", "StackError"]
