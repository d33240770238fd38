"""The controller service loop: every esb.JointState answered with an esb.JointCommand and a ControllerStatus.

Everything is polled from one thread (latest-value ring channels for joint_state and vision/tag, or
simulator/tag with --tag-source simulator; on the ticks of a lockstep run, its clock (esb_runtime.clock), a
ring keeping every tag detection, which esb_controller.lockstep_tags applies a fixed number of cycles after
its frame; a FIFO-handled queryable for requests); nothing blocks and no Python callback runs. Requests are
applied between cycles at the sim time of the latest state; a stack.set with an effective time is applied by
the first cycle at or after it (esb_controller.requests), before that cycle's step.

Waiting (esb_controller.schedule): the loop spins, yielding the CPU, from just before the next state
is due and sleeps otherwise: a sleep wakes up later than asked, a spinning loop takes the state as
soon as it arrives (bench/loop.py compares the two); spinning costs some CPU time.
"""

from __future__ import annotations

import collections
import os
import sys
import time
from typing import Any

import numpy as np
import zenoh

from esb_controller.config import SERVICE, ControllerServiceConfig
from esb_controller.cycle import ControlCycle, CycleOutput, MalformedMessageError
from esb_controller.lockstep_tags import ArrivalTags, LockstepTags, TagGate
from esb_controller.requests import Event, RequestHandler
from esb_controller.schedule import StateSchedule
from esb_controller.warm_up import warm_up
from esb_core.controller import ControllerConfig, EsbController
from esb_core.hqp import hqp_torque_controller, hqp_velocity_controller
from esb_core.limits.joint_velocity import JointVelocityLimit
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.obstacles import obstacle_from_spec
from esb_core.task_specs import add_from_spec
from esb_core.tasks import TAG, TaskSpecError, load_task_modules
from esb_core.torque import TorqueBound, TorqueConfig, torque_controller
from esb_robots.pinocchio_arm import arm_geometry, arm_model
from esb_robots.scenario_file import load_scenario_obstacles, load_scenario_specs
from esb_runtime import kinds, topics
from esb_runtime.decode import Drops, Rejected, parse_request, rejected_reply
from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.service import Service, Status
from esb_runtime.session import declare_publisher, latest_value_subscriber

ARM_VELOCITY_LIMITS = "arm_velocity_limits"  # the input limit build_controller adds from the arm's description
_SOLVE_WINDOW = 1000  # cycles behind the solve-time figures of the ServiceStatus
TAGS_KEPT = 64  # detections queued on ticks, each until its frame is due
PREPARE_MIN_IDLE_S = 1e-3  # [s] prepare QPs only this long before the next state is due: a piece must fit


def build_controller(config: ControllerServiceConfig) -> EsbController:
    """The ESB controller (or, with config.controller "hqp", the HQP baseline) with the configured model,
    weights, cap on tasks (max_tasks) and start-up tasks and limits (the tasks file), after importing the task
    types of $ESB_TASK_MODULES; raises on bad input."""
    load_task_modules()
    model = PinocchioModel(arm_model(config.arm), geometry=arm_geometry(config.arm), home=config.arm.q0)
    core = ControllerConfig(config.prioritization, config.weights, config.transition_time, config.solver)
    controller: EsbController
    if config.mode is Mode.TORQUE:  # Section V: the same stacks and transitions, rows from h' (eqs. 48-50)
        torque = TorqueConfig(
            **vars(core),
            gain2=config.torque_gain2,
            bound=TorqueBound.INTEGRAL,
            u_max=np.array(config.arm.torque_limits, dtype=float),
            damping=config.torque_damping,
        )
        build = hqp_torque_controller if config.controller == "hqp" else torque_controller
        controller = build(model, config=torque)
    elif config.controller == "hqp":  # the baseline: same rows, stacks and transitions, a hierarchy per stack
        controller = hqp_velocity_controller(model, config=core)
    else:
        controller = EsbController(model, config=core)
    controller.max_tasks = config.max_tasks
    if controller.rows.velocity_limits_apply:
        # The description's speed limits bound u = qdot, fixed like the safety section (and counted in max_tasks):
        # the robot refuses a faster command (esb_runtime.command_check), so the QP never asks for one.
        # Torque mode has no such rows: its input is a torque.
        controller.add_limit(JointVelocityLimit(ARM_VELOCITY_LIMITS, max=config.arm.velocity_limits))
    files = [(config.safety_file, ("safety",)), (config.tasks_file, ("safety", "tasks"))]
    # the world's obstacles before the tasks that name them: the system file's, then each file's
    obstacles = [obstacle_from_spec(spec) for spec in config.obstacles]
    for path, _ in files:
        obstacles += [] if path is None else load_scenario_obstacles(path)
    for obstacle in obstacles:
        if obstacle.name not in model.obstacles:  # both files may be the same scenario
            model.obstacles.add(obstacle)
    for path, sections in files:
        if path is None:
            continue
        for spec in load_scenario_specs(path, sections):
            try:
                add_from_spec(controller, spec, {TAG: config.vision_max_age})
            except TaskSpecError as exc:
                raise TaskSpecError(f"{path}: {exc}") from None
    return controller


class ControllerService:
    """The control loop around `controller`, on the session of `service`."""

    def __init__(self, config: ControllerServiceConfig, service: Service, controller: EsbController):
        self.config = config
        self.service = service
        self.session = session = service.session
        self.controller = controller
        self.cycle = ControlCycle(controller, config)
        self.requests = RequestHandler(controller, config.vision_max_age, self.summary)
        robot = config.robot
        self._state_sub = latest_value_subscriber(session, topics.JOINT_STATE.key(robot))
        tag_key = (topics.TRUE_TAG if config.tag_source == "simulator" else topics.TAG_DETECTION).key(robot)
        self.clock = clock = config.clock
        # On ticks every detection is kept until its frame is due: none may be overwritten.
        on_arrival: TagGate = ArrivalTags()
        in_frame_order: TagGate = LockstepTags(
            config.lockstep_tag_delay, config.lockstep_tag_timeout, config.camera_every
        )
        self.tags = clock.pick(wall=on_arrival, ticks=in_frame_order)
        self._tag_sub = clock.in_order(session, tag_key, TAGS_KEPT)
        # Ticks: the next state comes as soon as the simulator has stepped, or later when it waits for its
        # camera: any idle sleep would delay the answer, which is the run's pace; the loop spins, yielding.
        self._schedule = StateSchedule(idle_poll_s=clock.pick(wall=config.poll_s, ticks=0.0))
        self._queryable = session.declare_queryable(
            topics.controller_request_key(robot), zenoh.handlers.FifoChannel(64)
        )
        self._command_pub, self._status_pub, self._event_pub = (
            declare_publisher(session, t, t.key(robot), lossless=clock.lossless)
            for t in (topics.JOINT_COMMAND, topics.CONTROLLER_STATUS, topics.CONTROLLER_EVENT)
        )
        # Undeclared when the service closes, newest first: what brings data in (the states every 3 ms) before
        # the publishers and the session. A session closed with its subscribers declared still receives their
        # data for a moment, and Zenoh logs an ERROR ("Received Data for unknown expr_id") for each sample.
        for entity in (self._command_pub, self._status_pub, self._event_pub, self._queryable, self._tag_sub):
            service.register(entity)
        service.register(self._state_sub)  # the newest: undeclared first
        self.counters = dict.fromkeys(("dropped_messages", "requests", "rejected_requests", "skipped_states"), 0)
        self.drops = Drops()  # every payload goes through the decode boundary (esb_runtime.decode)
        self._tag_topic = topics.TRUE_TAG if config.tag_source == "simulator" else topics.TAG_DETECTION
        self._solve_us: collections.deque[float] = collections.deque(maxlen=_SOLVE_WINDOW)
        self._last_state_seq: int | None = None
        self._last_status: pb.ControllerStatus | None = None
        self._last_drop = ""
        self._event_seq = 0

    # --- loop -------------------------------------------------------------------------------
    def run(self) -> None:
        """Answer states and requests until the service is asked to stop."""
        stop, service_status = self.service.stop, self.service.status
        warm_up(build_controller(self.config), self.config)  # the first cycles' one-off costs, paid now
        while self.controller.prepare_step():  # before the first state: no cycle has to set one up
            pass
        while not stop.is_set():
            worked = self._poll_state()  # first: a tag detection can wait a cycle, the state cannot
            worked = self._poll_tag() or worked
            worked = self._poll_requests() or worked
            service_status.maybe_publish(time.monotonic(), self._service_status)
            if not worked and self._schedule.due_in_s(time.time_ns()) > PREPARE_MIN_IDLE_S:
                worked = self.controller.prepare_step()  # a piece at a time, in the idle part of the period
            if not worked:
                delay = self._schedule.sleep_for(time.time_ns())
                if delay > 0:
                    time.sleep(delay)
                else:  # spinning: yield, or a Zenoh thread of equal SCHED_FIFO priority on this CPU waits
                    os.sched_yield()

    def _drop(self, why: str) -> None:
        self.counters["dropped_messages"] += 1
        self._last_drop = why

    def _receive(self, topic: topics.Topic, payload: bytes) -> Any:
        """The validated message (esb_runtime.decode), or None: dropped and counted by topic and reason."""
        msg = self.drops.take(topic, payload, joints=self.cycle.nq)
        if msg is None:
            self._drop(self.drops.last)
        return msg

    def _poll_tag(self) -> bool:
        sample = self._tag_sub.try_recv()
        if sample is None:
            return False
        msg = self._receive(self._tag_topic, sample.payload.to_bytes())
        if msg is None:
            return True
        for now in self.tags.on_detection(msg):  # on ticks none: applied when its frame is due (_apply_due_tags)
            self._apply_tag(now)
        return True

    def _next_tag(self) -> pb.TagDetection | None:
        """The next decodable detection received, or None (lockstep_tags' poll)."""
        while (sample := self._tag_sub.try_recv()) is not None:
            if (msg := self._receive(self._tag_topic, sample.payload.to_bytes())) is not None:
                return msg
        return None

    def _apply_tag(self, msg: pb.TagDetection) -> None:
        try:
            self.cycle.on_detection(msg, self.requests.vision_tasks())
        except MalformedMessageError as exc:
            self._drop(str(exc))

    def _apply_due_tags(self, state: pb.JointState) -> None:
        """Lockstep: the detections due at this state, in frame order, before it is answered."""
        gate = self.tags
        gate.on_state(state)
        for msg in gate.due(state.header.seq, self._next_tag):
            self._apply_tag(msg)

    def _poll_state(self) -> bool:
        sample = self._state_sub.try_recv()
        if sample is None:
            return False
        taken_ns = time.time_ns()
        due: list[Event] = []
        state = self._receive(topics.JOINT_STATE, sample.payload.to_bytes())
        if state is None:
            return True
        try:
            self._schedule.observe(state.header.wall_ns, taken_ns)
            self._apply_due_tags(state)
            due = self.requests.apply_due(state.header.stamp)  # stack changes effective at this cycle's stamp
            out = self.cycle.on_state(state)
        except MalformedMessageError as exc:
            self._drop(str(exc))
            for event in due:
                self._publish_event(event)
            return True
        out.events[:0] = due
        self._publish_cycle(state, out, taken_ns)
        return True

    def _publish_cycle(self, state: pb.JointState, out: CycleOutput, taken_ns: int) -> None:
        wall_ns = time.time_ns()
        out.command.header.wall_ns = wall_ns
        self._command_pub.put(
            out.command.SerializeToString(),
            attachment=topics.attachment(out.command.header.seq, state.header.stamp, wall_ns),
        )
        out.status.receive_us = (taken_ns - state.header.wall_ns) / 1e3
        out.status.cycle_us = (wall_ns - taken_ns) / 1e3
        seq = state.header.seq
        if self._last_state_seq is not None and seq > self._last_state_seq + 1:
            self.counters["skipped_states"] += seq - self._last_state_seq - 1
        self._last_state_seq = seq
        status = out.status
        status.dropped_messages = self.counters["dropped_messages"]
        status.header.wall_ns = time.time_ns()
        self._status_pub.put(
            status.SerializeToString(),
            attachment=topics.attachment(status.header.seq, status.header.stamp, status.header.wall_ns),
        )
        self._last_status = status
        if status.solve_us:
            self._solve_us.append(status.solve_us)
        for event in out.events:
            self._publish_event(event)

    def _publish_event(self, event: Event) -> None:
        self._event_seq += 1
        msg = pb.ControllerEvent(
            kind=kinds.event_kind(event.kind),
            stack=event.stack,
            previous_stack=event.previous_stack,
            detail=event.detail,
        )
        msg.header.seq = self._event_seq
        msg.header.stamp = self.cycle.t or 0.0
        msg.header.wall_ns = time.time_ns()
        self._event_pub.put(
            msg.SerializeToString(), attachment=topics.attachment(self._event_seq, msg.header.stamp, msg.header.wall_ns)
        )

    # --- requests ---------------------------------------------------------------------------
    def _poll_requests(self) -> bool:
        query = self._queryable.try_recv()
        if query is None:
            return False
        with query:  # the final reply goes out when the query is dropped
            self.counters["requests"] += 1
            try:
                request = parse_request(query.payload.to_bytes() if query.payload is not None else None)
            except Rejected as exc:
                self.drops.count(exc)
                self._drop(str(exc))
                reply, event = rejected_reply(exc), None
            else:
                reply, event = self.requests.handle(request, self.cycle.t or 0.0)
            if not reply.ok:
                self.counters["rejected_requests"] += 1
            query.reply(query.key_expr, reply.SerializeToString())
        if event is not None:
            self._publish_event(event)
        return True

    def summary(self) -> dict[str, Any]:
        """The `status` request's result."""
        c, s = self.controller, self._last_status
        return {
            "stack": str(c.stack),
            "previous_stack": s.previous_stack if s else "",
            "transition_progress": s.transition_progress if s else 1.0,
            "sim_time": self.cycle.t,
            "state_seq": s.state_seq if s else None,
            "holding": bool(s.holding) if s else False,
            "hold_reason": s.hold_reason if s else "",
            "cycles": self.cycle.cycles,
            "qp_failures": c.qp_failures,
            "infeasible_episodes": self.cycle.infeasible_episodes,
            "solver": self.config.solver,
            "tasks": {
                t.name: {"h": t.h, "delta": t.delta, "priority": t.priority, "suspended": t.suspended}
                for t in (s.tasks if s else [])
            },
            "counters": dict(self.counters),
        }

    # --- service status ---------------------------------------------------------------------
    def _service_status(self) -> Status:
        s = self._last_status
        if s is None:
            state, message = "waiting", f"waiting for {topics.JOINT_STATE.key(self.config.robot)}"
        elif s.holding:
            state, message = "holding", s.hold_reason
        else:
            state, message = "running", self._last_drop
        gate = self.tags
        if gate.message:
            message = f"{message}; {gate.message}" if message else gate.message
        counters: dict[str, float] = dict(
            self.counters,
            cycles=self.cycle.cycles,
            qp_failures=self.controller.qp_failures,
            infeasible_episodes=self.cycle.infeasible_episodes,
            hold_cycles=self.cycle.holds,
            resyncs=self.cycle.resyncs,
        )
        counters.update(self.drops.counters())
        counters.update(gate.counters())
        if self._solve_us:
            values = np.fromiter(self._solve_us, dtype=float)
            counters["solve_us_p50"] = float(np.percentile(values, 50))
            counters["solve_us_p99"] = float(np.percentile(values, 99))
        return Status(state, message, counters, self.cycle.t or 0.0)


def main(argv: list[str] | None = None) -> int:
    config = ControllerServiceConfig.from_args(argv)
    try:
        controller = build_controller(config)
    except (OSError, ValueError) as exc:  # TaskSpecError and UnknownFrameError are ValueErrors
        print(f"esb_controller: error: {exc}", file=sys.stderr)
        return 2
    service = Service.open(
        SERVICE, config.robot, config.session, config.rt_priority, status_period_s=config.status_period_s
    )
    if service is None:
        return 1
    with service:
        print(
            f"esb_controller: robot {config.robot}, model {config.arm.name} ({config.arm.nv} joints), "
            f"solver {config.solver}, kappa {config.weights.kappa:g}, "
            f"l_delta {config.weights.l_delta:g}, l_v {config.weights.l_v:g}, T {config.transition_time:g} s, "
            f"{len(controller.task_names())} task(s) loaded",
            flush=True,
        )
        if config.tag_source == "simulator":
            print(
                f"esb_controller: tag source: the simulator's true tag pose ({topics.TRUE_TAG.key(config.robot)}), "
                "not vision",
                flush=True,
            )
        loop = ControllerService(config, service, controller)
        service.enter_realtime()
        loop.run()
    return 0


__all__ = ["ControllerService", "build_controller", "main"]
