"""The controller's request protocol: esb.Request in, esb.Reply out, one ControllerEvent per applied change.

Commands (the fields of esb.Request's oneof; esb_runtime.requests makes them from the command line's words):
stack.show, stack.set (StackSet: a stack such as "p1 < z3 < v" or "empty", and optionally the sim time `at`),
task.list, task.add (TaskDescription: type, name and the type's params as JSON), task.remove (a name), status,
obstacle.add, obstacle.move (ObstacleDescription: a whole obstacle, or a move's name and the fields that change),
obstacle.remove (a name: refused while a distance task names it), obstacle.list.
A rejected request changes nothing and its `error` says why.

A move replaces the obstacle in the model's ObstacleSet between two cycles, in one assignment: the distance
tasks naming it see the old obstacle up to one cycle and the new one from the next (esb_core.obstacles).

A plain stack.set applies at once, between two cycles, at the sim time of the latest state (its reply's
`applied_at`, the stamp of its event), with the QPs the next cycle needs prepared first (EsbController.set_stack:
that cycle only solves). With an effective time (`at`, sim
seconds) the stack is checked on arrival and applied by the first cycle whose state stamp is at or after `at`
(apply_due, called before each cycle), its Prop. 7 transition starting at `at`: wherever and whenever the
request arrives before that cycle, the change lands in the same cycle with the same blend, so a scenario sent
ahead (the player of `esb up`) plays deterministically in lockstep; its QPs are reserved on arrival and prepared
in the loop's idle time before it is due (EsbController.reserve). One that arrives after its time (the
cycle at or after `at` has passed) is applied by the next cycle, its transition starting there.

What a request may carry is checked before it is parsed: an argument of at most MAX_ARGUMENT_BYTES, a spec
nested at most MAX_SPEC_DEPTH levels, finite gains in (0, MAX_GAIN], numeric targets, names the stack syntax
parses (not "empty"), and at most the controller's max_tasks tasks and limits (--max-tasks). The safety tasks
and input limits loaded at start-up are the robot's hard limits: no request removes them.
"""

from __future__ import annotations

import json
import math
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

from esb_core.controller import EsbController
from esb_core.obstacles import ObstacleError, ObstacleSet, check_changes, obstacle_from_spec
from esb_core.stack import StackError, parse_stack
from esb_core.task_specs import add_from_spec, spec_from_json
from esb_core.tasks import TAG, Measured, TaskSpecError, tasks_measuring
from esb_core.tasks.spec import MAX_SPEC_BYTES
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import NAMES, RequestError, command_name, obstacle_spec

MAX_ARGUMENT_BYTES = MAX_SPEC_BYTES  # a request's argument (a spec, a stack, a name) [UTF-8 bytes]
MAX_SCHEDULED = 256  # stack changes waiting for their effective time (a guard against runaway requests)


@dataclass(frozen=True)
class ScheduledStack:
    """A stack.set with an effective time: applied by the first cycle at or after `at` [s]."""

    at: float
    stack: str
    on_time: bool  # arrived before the cycle at or after `at`: the transition starts at `at`


@dataclass(frozen=True)
class Event:
    """An applied change, published as an esb.ControllerEvent."""

    kind: str  # "stack", "task_added", "task_removed", "obstacle_added", ... (esb.EventKind's words)
    stack: str
    previous_stack: str
    detail: str


class RequestRejectedError(Exception):
    """A request that cannot be applied; the message is the reply's error."""


class RequestHandler:
    """Applies requests to the controller. vision_max_age [s]: the max_age given to a task measuring the tag
    that names none. The safety tasks and input limits the controller holds when the handler is made are its
    start-up configuration (the robot's hard limits): fixed, task.remove refuses them."""

    def __init__(self, controller: EsbController, vision_max_age: float, status: Callable[[], dict[str, Any]] = dict):
        self.controller = controller
        self.max_ages = {TAG: vision_max_age}  # per measurement
        self.fixed = frozenset([*controller.safety, *controller.limits])
        self._status = status
        self.scheduled: list[ScheduledStack] = []  # in order of effective time, then of arrival
        self._cycle_t: float | None = None  # stamp of the latest cycle apply_due saw
        # by the field of esb.Request's oneof: each takes that field's message
        self._commands: dict[str, Callable[[Any, float], tuple[Any, Event | None]]] = {
            "stack_show": self._stack_show,
            "stack_set": self._stack_set,
            "task_list": self._task_list,
            "task_add": self._task_add,
            "task_remove": self._task_remove,
            "status": self._status_cmd,
            "obstacle_add": self._obstacle_add,
            "obstacle_move": self._obstacle_move,
            "obstacle_remove": self._obstacle_remove,
            "obstacle_list": self._obstacle_list,
        }

    def handle(self, request: pb.Request, t: float) -> tuple[pb.Reply, Event | None]:
        """Apply one request at sim time t; never raises: anything unexpected is an error reply that names the
        exception (and its traceback goes to stderr), so a request cannot stop the control loop."""
        field = request.WhichOneof("command")
        name = command_name(request)
        command = self._commands.get(field) if field else None
        if command is None:
            known = ", ".join(NAMES[f] for f in self._commands)
            what = f"command {name!r}" if name else "request without a command"
            return pb.Reply(ok=False, error=f"{what} is not the controller's; it knows: {known}"), None
        size = request.ByteSize()
        if size > MAX_ARGUMENT_BYTES:
            return pb.Reply(
                ok=False,
                error=f"{name}: the argument is {size} bytes, more than the {MAX_ARGUMENT_BYTES} a request may carry",
            ), None
        try:
            result, event = command(getattr(request, field), t)
            return pb.Reply(ok=True, result=json.dumps(result)), event
        except RequestRejectedError as exc:
            return pb.Reply(ok=False, error=str(exc)), None
        except Exception as exc:  # a bug, or input no check foresaw: an answer, not a dead controller
            traceback.print_exc(file=sys.stderr)
            return pb.Reply(ok=False, error=f"{name} failed: internal error {type(exc).__name__}: {exc}"[:1000]), None

    def apply_due(self, t: float) -> list[Event]:
        """Apply the scheduled stack changes due at the cycle of state stamp t (those at or before t), in
        order; called before the cycle's step. One that no longer fits the tasks (one was removed meanwhile)
        is dropped with a "stack_rejected" event."""
        if not math.isfinite(t):
            return []
        self._cycle_t = t
        events: list[Event] = []
        while self.scheduled and self.scheduled[0].at <= t:
            item = self.scheduled.pop(0)
            c = self.controller
            before = str(c.stack)
            try:
                stack = c.set_stack(item.stack, item.at if item.on_time else t)
            except StackError as exc:
                events.append(
                    Event("stack_rejected", before, before, f"scheduled {item.stack!r} at {item.at:g} s: {exc}")
                )
                continue
            events.append(Event("stack", str(stack), before, f"scheduled {item.stack!r} at {item.at:g} s"))
        return events

    def vision_tasks(self) -> list[Measured]:
        """The tasks fed by the vision service's tag detection (those that declare the TAG measurement)."""
        return tasks_measuring(self.controller.tasks.values(), TAG)

    # --- commands --------------------------------------------------------------------------
    def _stack_show(self, _arg: pb.StackShow, t: float) -> tuple[Any, None]:
        c = self.controller
        previous = c.transition.source
        return {
            "stack": str(c.stack),
            "previous": None if previous is None else str(previous),
            "progress": c.transition.progress(t),
            "scheduled": [{"stack": s.stack, "at": s.at} for s in self.scheduled],
        }, None

    def _stack_set(self, request: pb.StackSet, t: float) -> tuple[Any, Event | None]:
        c = self.controller
        arg = request.stack
        if request.HasField("at"):
            if not math.isfinite(request.at):
                raise RequestRejectedError(f"stack.set: at must be a finite number of sim seconds, not {request.at}")
            return self._schedule(arg, request.at), None
        before = str(c.stack)
        try:
            stack = c.set_stack(arg, t)
        except StackError as exc:
            raise RequestRejectedError(str(exc)) from None
        # applied_at: the sim time its transition starts at, the stamp of the event too
        reply = {"stack": str(stack), "previous": before, "applied_at": t}
        return reply, Event("stack", str(stack), before, f"requested {arg!r}")

    def _schedule(self, arg: str, at: float) -> dict[str, Any]:
        c = self.controller
        if len(self.scheduled) >= MAX_SCHEDULED:
            raise RequestRejectedError(
                f"{MAX_SCHEDULED} stack changes are already scheduled, the most the controller holds"
            )
        try:
            stack = parse_stack(arg)
            stack.check(c.tasks, c.safety)
        except StackError as exc:
            raise RequestRejectedError(str(exc)) from None
        c.reserve(stack)  # its QPs are prepared in the loop's idle time, before it is due
        on_time = self._cycle_t is None or at > self._cycle_t
        item = ScheduledStack(at, str(stack), on_time)
        index = len(self.scheduled)
        while index and self.scheduled[index - 1].at > at:  # stable: same times keep their arrival order
            index -= 1
        self.scheduled.insert(index, item)
        return {"stack": str(stack), "at": at, "scheduled": len(self.scheduled), "late": not on_time}

    def _task_list(self, _arg: pb.TaskList, _t: float) -> tuple[Any, None]:
        c = self.controller
        groups = (("stability", c.tasks), ("safety", c.safety), ("limits", c.limits))
        tasks = [entry.spec() for _, group in groups for entry in group.values()]
        kinds = {name: kind for kind, group in groups for name in group}
        return {"tasks": tasks, "kinds": kinds, "fixed": sorted(self.fixed), "stack": str(c.stack)}, None

    def _task_add(self, task: pb.TaskDescription, _t: float) -> tuple[Any, Event]:
        c = self.controller
        try:
            spec = add_from_spec(c, _spec(task), self.max_ages)
        except TaskSpecError as exc:
            raise RequestRejectedError(str(exc)) from None
        return {"added": spec}, Event("task_added", str(c.stack), str(c.stack), json.dumps(spec))

    def _task_remove(self, request: pb.TaskRemove, _t: float) -> tuple[Any, Event]:
        c = self.controller
        name = request.name.strip()
        if name in self.fixed:
            raise RequestRejectedError(
                f"{name!r} is one of the robot's hard limits, fixed at start-up (the controller's --safety or --tasks "
                "file): a request cannot remove or relax it; only the start-up configuration can change it"
            )
        remove = c.remove_limit if name in c.limits else c.remove_task
        try:
            remove(name)
        except TaskSpecError as exc:
            raise RequestRejectedError(str(exc)) from None
        return {"removed": name}, Event("task_removed", str(c.stack), str(c.stack), name)

    def _status_cmd(self, _arg: pb.ControllerSummary, _t: float) -> tuple[Any, None]:
        return self._status(), None

    def _obstacles(self) -> ObstacleSet:
        obstacles = getattr(self.controller.model, "obstacles", None)
        if obstacles is None:
            raise RequestRejectedError("this robot model has no world to put obstacles in (a 3-D arm's has)")
        return cast(ObstacleSet, obstacles)

    def _obstacle_users(self, name: str) -> list[str]:
        """The tasks that keep the arm away from the obstacle `name`."""
        c = self.controller
        return [t.name for group in (c.safety, c.tasks) for t in group.values() if getattr(t, "obstacle", None) == name]

    def _obstacle_add(self, request: pb.ObstacleDescription, _t: float) -> tuple[Any, Event]:
        obstacles = self._obstacles()
        try:
            obstacle = obstacle_from_spec(obstacle_spec(request))
            obstacles.add(obstacle)
        except (ObstacleError, RequestError) as exc:
            raise RequestRejectedError(f"obstacle.add: {exc}") from None
        spec = obstacle.spec()
        return {"added": spec}, self._event("obstacle_added", json.dumps(spec))

    def _obstacle_move(self, request: pb.ObstacleDescription, _t: float) -> tuple[Any, Event]:
        obstacles = self._obstacles()
        try:
            changes = obstacle_spec(request)
            name = changes.pop("name")
            moved = obstacles.get(name).replaced(check_changes(name, changes))
            obstacles.replace(moved)
        except (ObstacleError, RequestError) as exc:
            raise RequestRejectedError(f"obstacle.move: {exc}") from None
        spec = moved.spec()
        return {"moved": spec}, self._event("obstacle_moved", json.dumps(spec))

    def _obstacle_remove(self, request: pb.ObstacleRemove, _t: float) -> tuple[Any, Event]:
        obstacles = self._obstacles()
        name = request.name.strip()
        users = self._obstacle_users(name)
        if users:
            raise RequestRejectedError(
                f"obstacle.remove: {name!r} is kept away from by {', '.join(users)}; remove those tasks first"
            )
        try:
            obstacles.remove(name)
        except ObstacleError as exc:
            raise RequestRejectedError(f"obstacle.remove: {exc}") from None
        return {"removed": name}, self._event("obstacle_removed", name)

    def _obstacle_list(self, _arg: pb.ObstacleList, _t: float) -> tuple[Any, None]:
        obstacles = self._obstacles()
        return {
            "obstacles": [o.spec() for o in obstacles],
            "used_by": {o.name: self._obstacle_users(o.name) for o in obstacles},
        }, None

    def _event(self, kind: str, detail: str) -> Event:
        stack = str(self.controller.stack)
        return Event(kind, stack, stack, detail)


def _spec(task: pb.TaskDescription) -> dict[str, Any]:
    """The task spec of a typed description: its name and type, and its params (a JSON object of the type's own
    fields, size and nesting checked before it is parsed: spec_from_json)."""
    params = spec_from_json(task.params or "{}")
    for key in ("name", "type"):
        if key in params:
            raise TaskSpecError(f"task.add: {key!r} is a field of the request's task, not of its params")
    spec: dict[str, Any] = {}
    if task.name:
        spec["name"] = task.name
    if task.type:
        spec["type"] = task.type
    return {**spec, **params}
