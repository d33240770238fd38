"""The controller service's lockstep cycle without its transport: ControlCycle, RequestHandler, LockstepTags.

Set up as the service's run() does before the first state: a warm-up on a throwaway controller of the same configuration
(esb_controller.warm_up) and every QP prepared ahead (EsbController.prepare_step); between states, one piece of
preparation, as the service does in its idle time (a prepared QP answers exactly as one set up in the cycle). Every
payload goes through the decode boundary (esb_runtime.decode, by esb_inprocess.wire.decode), drops counted by topic and
reason. Per joint state, in esb_controller.service.ControllerService's order: the tag detections due at it (each frame's
detection ``lockstep_tag_delay`` cycles after its frame, esb_controller.lockstep_tags), the stack changes scheduled at
or before its stamp (esb_controller.requests), the cycle's step (esb_controller.cycle), then the command, the status and
the events out, numbered as the service numbers them. Requests (the scenario's tasks and timeline) are esb.Request
payloads answered with esb.Reply payloads, as over the controller's queryable.
"""

from __future__ import annotations

import collections
import time
from typing import Any

from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle, MalformedMessageError
from esb_controller.lockstep_tags import LockstepTags
from esb_controller.requests import Event, RequestHandler
from esb_controller.service import build_controller
from esb_controller.warm_up import warm_up
from esb_inprocess.wire import Wire, take
from esb_runtime import kinds, topics
from esb_runtime.decode import Drops, Rejected, parse_request, rejected_reply
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.service import Status


class ControllerBlock:
    """The controller of `config` (a lockstep one) answering on `wire`."""

    def __init__(self, config: ControllerServiceConfig, wire: Wire) -> None:
        self.config = config
        self.wire = wire
        self.controller = build_controller(config)  # raises on bad input (a task file, a model's frame)
        self.cycle = ControlCycle(self.controller, config)
        self.requests = RequestHandler(self.controller, config.vision_max_age, self.summary)
        self.tags = LockstepTags(config.lockstep_tag_delay, config.lockstep_tag_timeout, config.camera_every)
        self._tag_inbox: collections.deque[bytes] = collections.deque()  # tag payloads not yet taken
        self.counters = dict.fromkeys(("dropped_messages", "requests", "rejected_requests", "skipped_states"), 0)
        self.drops = Drops()
        self._tag_topic = topics.TRUE_TAG if config.tag_source == "simulator" else topics.TAG_DETECTION
        self.step_s = 0.0  # [s of wall time] answering states
        self._event_seq = 0
        self._last_state_seq: int | None = None
        self._last_status: pb.ControllerStatus | None = None
        self._last_drop = ""
        warm_up(build_controller(config), config)  # as the service's run() does before the first state
        while self.controller.prepare_step():
            pass

    def prepare(self) -> bool:
        """One piece of QP preparation ahead of need (the service's idle time); False when nothing is left."""
        return self.controller.prepare_step()

    def _receive(self, topic: topics.Topic, payload: bytes) -> Any:
        """The validated message, or None: dropped and counted by topic and reason (the service's _receive)."""
        msg = take(self.drops, topic, payload, joints=self.cycle.nq)
        if msg is None:
            self._drop(self.drops.last)
        return msg

    def _drop(self, why: str) -> None:
        self.counters["dropped_messages"] += 1
        self._last_drop = why

    # --- inputs -------------------------------------------------------------------------------
    def request(self, payload: bytes) -> bytes:
        """Answer one esb.Request payload with an esb.Reply payload (the event it causes is published)."""
        self.counters["requests"] += 1
        event: Event | None = None
        try:
            request = parse_request(payload)
        except Rejected as exc:
            self.drops.count(exc)
            self._drop(str(exc))
            reply = rejected_reply(exc)
        else:
            reply, event = self.requests.handle(request, self.cycle.t or 0.0)
        if not reply.ok:
            self.counters["rejected_requests"] += 1
        if event is not None:
            self._publish_event(event)
        return reply.SerializeToString()

    def on_tag(self, payload: bytes, seq: int = 0) -> None:
        """A tag detection arrived (vision/tag, or simulator/tag without the camera): kept until its frame is due."""
        self._tag_inbox.append(payload)

    def _next_tag(self) -> pb.TagDetection | None:
        while self._tag_inbox:
            if (msg := self._receive(self._tag_topic, self._tag_inbox.popleft())) is not None:
                return msg
        return None

    def on_state(self, payload: bytes) -> bytes | None:
        """Answer one JointState payload: the command's payload (None for a state that does not decode)."""
        start = time.perf_counter()
        taken_ns = time.time_ns()
        while (msg := self._next_tag()) is not None:  # the service takes each as it arrives
            self.tags.on_detection(msg)
        due: list[Event] = []
        state = self._receive(topics.JOINT_STATE, payload)
        if state is None:
            return None
        try:
            self.tags.on_state(state)
            for msg in self.tags.due(state.header.seq, self._next_tag):
                self._apply_tag(msg)
            due = self.requests.apply_due(state.header.stamp)
            out = self.cycle.on_state(state)
        except MalformedMessageError as exc:
            self._drop(str(exc))
            for event in due:
                self._publish_event(event)
            return None
        wall_ns = time.time_ns()
        out.command.header.wall_ns = wall_ns
        command = self.wire.put(topics.JOINT_COMMAND, out.command, out.command.header.seq, state.header.stamp, wall_ns)
        status = out.status
        status.receive_us = (taken_ns - state.header.wall_ns) / 1e3
        status.cycle_us = (wall_ns - taken_ns) / 1e3
        seq = state.header.seq
        if self._last_state_seq is not None and seq > self._last_state_seq + 1:
            self.counters["skipped_states"] += seq - self._last_state_seq - 1
        self._last_state_seq = seq
        status.dropped_messages = self.counters["dropped_messages"]
        status.header.wall_ns = time.time_ns()
        self.wire.put(topics.CONTROLLER_STATUS, status, status.header.seq, status.header.stamp, status.header.wall_ns)
        self._last_status = status
        for event in [*due, *out.events]:
            self._publish_event(event)
        self.step_s += time.perf_counter() - start
        return command

    def _apply_tag(self, msg: pb.TagDetection) -> None:
        try:
            self.cycle.on_detection(msg, self.requests.vision_tasks())
        except MalformedMessageError as exc:
            self._drop(str(exc))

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
        self.wire.put(topics.CONTROLLER_EVENT, msg, self._event_seq, msg.header.stamp, msg.header.wall_ns)

    # --- reports ------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """The `status` request's result (the service's fields that the in-process system has)."""
        c, s = self.controller, self._last_status
        return {
            "stack": str(c.stack),
            "sim_time": self.cycle.t,
            "state_seq": s.state_seq if s else None,
            "cycles": self.cycle.cycles,
            "qp_failures": c.qp_failures,
            "solver": self.config.solver,
            "counters": dict(self.counters),
        }

    def status(self) -> Status:
        s = self._last_status
        state = "waiting" if s is None else ("holding" if s.holding else "running")
        counters: dict[str, float] = dict(
            self.counters,
            cycles=self.cycle.cycles,
            qp_failures=self.controller.qp_failures,
            hold_cycles=self.cycle.holds,
            resyncs=self.cycle.resyncs,
            late_tags=self.tags.late,
            tag_wait_s=self.tags.waited_s,
        )
        counters.update(self.drops.counters())
        if self.cycle.cycles:
            counters["cycle_us_mean"] = self.step_s / self.cycle.cycles * 1e6
        message = "; ".join(m for m in (self._last_drop, self.tags.message) if m)
        return Status(state, message, counters, self.cycle.t or 0.0)
