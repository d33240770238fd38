"""One control cycle: a joint state (and the latest tag detection) in, the command and status out.

No Zenoh here, so the safety rules are testable on their own:

* q_d is the integral of the commanded u over the states' sim stamps, clamped to within
  ``max_tracking_error`` of the measured q; it is re-synchronised to the measured q at start-up,
  after a jump in the stamps, while the simulator holds and after the controller's own hold, so a
  resumed robot never jumps. The simulator's holds for missing or late commands, and the hold this
  controller asks for, clear themselves with the next good command (esb_runtime.watchdog), so the
  controller never re-arms the simulator: only an operator does, for the hold an operator asked for.
* NaN/inf in the state or in a tag measurement: refuse to command motion (hold=True with the
  reason, q_d frozen) until the data are finite again.
* A failed QP (ControlStep.ok False): u = 0 and q_d frozen for that cycle, counted; the loop goes on. The first
  cycle of each run of failures gives an "infeasible" event (detail: JSON of the conflicting safety rows, the QP's
  status and the hold), not every cycle.
* A tag detection goes to every task that declares the TAG measurement, with the robot model at the
  image's stamp (from the recent joint states), so a look-at holds the tag fixed in the world between
  camera frames instead of stepping u.
* Torque mode (the controller's row model is esb_core.torque.TorqueRows): the command is the bounded torque
  of Section V less the model's gravity g(q), which the robot adds itself (esb_runtime.modes); there is no
  q_d. Where velocity mode re-synchronises q_d, torque mode restarts the torque bound's dynamic extension
  (RowModel.reset), so a resumed robot starts from that cycle's QP torque, not from one before the hold.
"""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from esb_controller.config import ControllerServiceConfig
from esb_controller.conflicts import ConflictReport
from esb_controller.requests import Event
from esb_core.controller import ControlStep, EsbController
from esb_core.models.base import DynamicModel
from esb_core.tasks import TAG, Measured, tasks_measuring
from esb_core.tasks.collision import PairDistance
from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.robot_status import joint_mode

ROBOT_HOLDING = "robot holding (its reason: esb topic echo robot_status)"


class MalformedMessageError(ValueError):
    """A message that decoded but does not fit this robot (wrong lengths): dropped and counted."""


@dataclass
class CycleOutput:
    """The command, and the status built on first access: the service sends the command before it pays for
    the status (the tasks outside the stacks, a few dozen protobuf fields), so the status costs the round
    trip nothing. Built late, it puts the model back to this cycle's q first; the stack fields are the
    controller's at build time."""

    command: pb.JointCommand
    build_status: Callable[[], pb.ControllerStatus]
    events: list[Event] = field(default_factory=list)
    _status: pb.ControllerStatus | None = field(default=None, repr=False)

    @property
    def status(self) -> pb.ControllerStatus:
        """The status, built on first access."""
        if self._status is None:
            self._status = self.build_status()
        return self._status


class ControlCycle:
    """The control cycle of the controller service: joint states and measurements in, commands and statuses
    out, with the safety rules of this module."""

    def __init__(self, controller: EsbController, config: ControllerServiceConfig):
        self.controller = controller
        self.config = config
        self.nq = controller.model.nq
        self.mode = Mode(controller.rows.mode)
        self._dynamics: DynamicModel | None = None  # torque mode: g(q), taken off the command
        if self.mode is Mode.TORQUE:
            if not isinstance(controller.model, DynamicModel):
                raise TypeError(f"torque mode needs a model with dynamics; {type(controller.model).__name__} has none")
            self._dynamics = controller.model
        self.q_d: np.ndarray | None = None
        self.u = np.zeros(self.nq)  # last commanded u (integrated into q_d over the next state interval)
        self.t: float | None = None  # sim time of the last state
        self.hold_reason = ""  # the controller's own hold
        self.cycles = 0
        self.holds = 0  # cycles answered with hold=True
        self.infeasible_episodes = 0  # runs of cycles whose QP failed (one "infeasible" event each)
        self._infeasible = False  # the last cycle's QP failed
        self.resyncs = 0
        self._sim_holding = False
        self._bad_measurement: tuple[float, str] | None = None  # (stamp, why) of a non-finite detection
        self._seq = 0
        self._recent: deque[tuple[float, np.ndarray]] = deque(maxlen=200)  # (stamp, q): 0.6 s at 3 ms
        self.conflicts = ConflictReport(config.conflict_tol)  # the status's yielding tasks and Table I relations

    # --- inputs -----------------------------------------------------------------------------
    def on_detection(self, msg: pb.TagDetection, vision_tasks: list[Measured] | None = None) -> None:
        """Feed a tag detection (position [m] in the camera frame) to the tasks that take it: vision_tasks, or
        by default every task declaring the TAG measurement. MalformedMessageError for a wrong-size position."""
        if vision_tasks is None:
            vision_tasks = tasks_measuring(self.controller.tasks.values(), TAG)
        stamp = msg.header.stamp
        if not msg.visible:
            for task in vision_tasks:
                task.set_measurement(None, stamp)
            return
        p = np.array(msg.position, dtype=float)
        if p.size != 3:
            raise MalformedMessageError(f"tag detection with {p.size} position entries, expected 3")
        if not (np.isfinite(p).all() and np.isfinite(stamp)):
            self._bad_measurement = (
                stamp if np.isfinite(stamp) else (self.t or 0.0),
                "non-finite tag position from vision",
            )
            for task in vision_tasks:
                task.set_measurement(None, stamp)
            return
        self._bad_measurement = None
        q_image = self._q_at(stamp)
        model = None
        if q_image is not None and vision_tasks:
            model = self.controller.model  # updated to the current q again by the next step
            model.update(q_image)
        for task in vision_tasks:
            try:
                task.set_measurement(p, stamp, model)
            except ValueError as exc:  # e.g. a zero vector: unusable, the task suspends
                task.set_measurement(None, stamp)
                raise MalformedMessageError(str(exc)) from None

    def on_state(self, state: pb.JointState) -> CycleOutput:
        """Answer one joint state: the command, and the status (built when first read); MalformedMessageError
        for a state of the wrong size."""
        q = np.array([*state.position], dtype=float)  # [*field]: numpy's path for a protobuf field is slower
        if q.size != self.nq:
            raise MalformedMessageError(f"joint state with {q.size} positions, this robot has {self.nq} joints")
        qdot = np.array([*state.velocity], dtype=float)
        t = state.header.stamp
        self.cycles += 1
        problem = self._problem(q, qdot, t)
        if problem:
            return self._hold(state, problem)
        self._recent.append((t, q))
        return self._control(state, q, qdot, t)

    def _q_at(self, stamp: float) -> np.ndarray | None:
        """The measured q at a sim stamp (the latest state at or before it), if still in the history."""
        for t, q in reversed(self._recent):
            if t <= stamp + 1e-9:
                return q
        return None

    # --- the two answers --------------------------------------------------------------------
    def _problem(self, q: np.ndarray, qdot: np.ndarray, t: float) -> str:
        if not (np.isfinite(q).all() and np.isfinite(qdot).all() and np.isfinite(t)):
            return "non-finite joint state (NaN/inf in q, qdot or stamp)"
        if self._bad_measurement is not None:
            stamp, why = self._bad_measurement
            if t - stamp <= self.config.vision_max_age:
                return why
            self._bad_measurement = None  # aged out: the vision task is simply unavailable now
        return ""

    def _hold(self, state: pb.JointState, reason: str) -> CycleOutput:
        events = [] if self.hold_reason else [Event("hold", str(self.controller.stack), "", reason)]
        self.hold_reason = reason
        self.holds += 1
        self.u = np.zeros(self.nq)
        cmd = self._command(state, None if self._dynamics else self.u, hold=True, reason=reason)

        def status() -> pb.ControllerStatus:
            msg = self._status_base(state, cmd)
            msg.holding, msg.hold_reason = True, reason
            return msg

        return CycleOutput(cmd, status, events)

    def _control(self, state: pb.JointState, q: np.ndarray, qdot: np.ndarray, t: float) -> CycleOutput:
        events: list[Event] = []
        resync = self._resync_reason(state, t)
        torque_mode = self._dynamics is not None
        if resync:
            if not (resync == "simulator holding" and self._sim_holding):
                events.append(Event("resync", str(self.controller.stack), "", resync))
                self.resyncs += 1
            self.q_d, self.u = q.copy(), np.zeros(self.nq)
            self.hold_reason = ""
            self.controller.rows.reset()
        elif self.q_d is None or self.t is None:  # _resync_reason answers "start-up" for these
            raise RuntimeError("no q_d to integrate before the first state")
        elif not torque_mode:
            self.q_d = self.q_d + self.u * (t - self.t)
        self._sim_holding = state.holding
        self.t = t
        t0 = time.perf_counter()
        # the rest is evaluated for the status; qdot only where the rows need it (torque mode)
        step = self.controller.step(q, t, qd=qdot if torque_mode else None, evaluate_all=False)
        solve_us = (time.perf_counter() - t0) * 1e6
        if not step.ok and not self._infeasible:  # once per episode: the rows change little while it holds
            self.infeasible_episodes += 1
            hold = "the torque rows' output of a failed QP" if torque_mode else "u = 0, q_d kept"
            detail = {"rows": list(step.conflict), "status": step.status, "hold": hold}
            events.append(Event("infeasible", str(self.controller.stack), "", json.dumps(detail)))
        self._infeasible = not step.ok
        if self._dynamics is not None:
            cmd = self._command(state, torque=step.command - self._dynamics.gravity(q))
        else:
            if step.ok:
                self.u = step.u
                err = self.config.max_tracking_error
                self.q_d = np.minimum(np.maximum(self.q_d, q - err), q + err)  # not np.clip: slower dispatch
            else:
                self.u = np.zeros(self.nq)  # q_d stays where it is (frozen) until the QP succeeds again
            cmd = self._command(state, self.u)

        def status() -> pb.ControllerStatus:
            if not np.array_equal(self.controller.model.q, q):  # built late (after another input): back to q
                self.controller.model.update(q)
            msg = self._status_base(state, cmd)
            self._fill_tasks(msg, step, t)
            self._fill_torque(msg, step)
            msg.solve_us = solve_us
            msg.holding = state.holding
            # why the robot holds is on its robot/status (esb.RobotStatus), at a low rate: not read here, so that a
            # lockstep run's statuses do not depend on when that message arrives
            msg.hold_reason = ROBOT_HOLDING if state.holding else ""
            return msg

        return CycleOutput(cmd, status, events)

    def _resync_reason(self, state: pb.JointState, t: float) -> str:
        if self.q_d is None or self.t is None:  # both are set by the first state
            return "start-up: q_d from the measured q"
        if self.hold_reason:
            return f"resuming after hold ({self.hold_reason})"
        if state.holding:
            return "simulator holding"
        if t <= self.t or t - self.t > self.config.resync_gap:
            return f"state stamps jumped from {self.t:.3f} s to {t:.3f} s"
        return ""

    # --- messages ---------------------------------------------------------------------------
    def _command(
        self,
        state: pb.JointState,
        u: np.ndarray | None = None,
        hold: bool = False,
        reason: str = "",
        torque: np.ndarray | None = None,
    ) -> pb.JointCommand:
        """The command answering `state`: u [rad/s] and q_d in velocity mode, torque (tau - g) [Nm] in torque
        mode; a hold carries neither in torque mode."""
        self._seq += 1
        cmd = pb.JointCommand(state_seq=state.header.seq, hold=hold, reason=reason)
        cmd.header.seq = self._seq
        cmd.header.stamp = state.header.stamp
        if torque is not None:
            cmd.torque.tau.extend(torque.tolist())
        if u is not None:
            cmd.velocity.u.extend(u.tolist())
            if self.q_d is not None:
                cmd.velocity.q_d.extend(self.q_d.tolist())
        return cmd

    def _status_base(self, state: pb.JointState, cmd: pb.JointCommand) -> pb.ControllerStatus:
        c = self.controller
        previous = c.transition.source
        status = pb.ControllerStatus(
            stack=str(c.stack),
            previous_stack="" if previous is None else str(previous),
            qp_failures=c.qp_failures,
            state_seq=state.header.seq,
        )
        status.header.seq = cmd.header.seq
        status.header.stamp = state.header.stamp
        status.mode = joint_mode(self.mode)
        status.velocity.extend(cmd.velocity.u)
        status.position_desired.extend(cmd.velocity.q_d)
        return status

    def _fill_torque(self, status: pb.ControllerStatus, step: ControlStep) -> None:
        """Torque mode: tau (gravity included) [Nm], and each joint's bound, margin and whether it acted."""
        if self._dynamics is None:
            return
        report = self.controller.rows.bound_report()
        status.torque.extend(np.asarray(step.command, float).tolist())
        if report is not None:
            status.torque_limit.extend(report.limit.tolist())
            status.torque_margin.extend(report.margin.tolist())
            status.torque_bound_active.extend(report.active.tolist())

    def _fill_tasks(self, status: pb.ControllerStatus, step: ControlStep, t: float) -> None:
        c = self.controller
        status.transition_progress = step.progress
        status.qp_status = step.status
        status.qp_count = len(step.qp_sizes)  # QPs, not stacks: HQP solves M + 1 per stack
        status.qp_solve_us = step.solve_s * 1e6
        status.controller = self.config.controller
        self.conflicts.fill(status, step, c.transition.target, t)
        status.v.extend(np.asarray(step.v, float).tolist())
        stacked = c.stack.tasks
        values = c.evaluate_rest(step, t)
        for name, task in c.tasks.items():
            value = values.get(name)
            status.tasks.add(
                name=name,
                type=task.type_name,
                h=float(value.h[0]) if value else float("nan"),
                delta=step.delta.get(name, 0.0),
                priority=stacked.index(name) if name in stacked else -1,
                suspended=name in step.suspended or value is None,
            )
        for name, value in step.safety.items():
            task = c.safety[name]
            status.tasks.add(name=name, type=task.type_name, h=float(np.min(value.h)), priority=-1, safety=True)
            if task.joint_limit_margins and not status.joint_limit_h:
                status.joint_limit_h.extend(value.h.tolist())
        status.ee_position.extend(c.model.position(self.config.ee_frame).tolist())
        for name, task in (*c.tasks.items(), *c.safety.items()):
            closest = getattr(task, "closest", None)  # a collision task's, at its last evaluation (this cycle's)
            if isinstance(closest, PairDistance):
                status.clearances.add(task=name, distance=closest.d, body=closest.body, other=closest.other,
                                      d_min=getattr(task, "d_min", 0.0))  # fmt: skip
        status.infeasible_rows.extend(step.conflict)
