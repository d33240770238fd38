"""The typed requests (esb.Request: a oneof of one message per command) and the command line's words for them.

The wire carries typed fields only; the one text form left is a task description's params (JSON of the task
type's own fields, checked by that type: esb_core.task_specs). :func:`make_request` turns what an operator
types (``esb stack set "p1 < v"``, ``esb task add --json '{...}'``) into the typed request, raising
:class:`RequestError` with one line on a bad argument, so that a client finds the mistake before sending;
:func:`command_name` names a request's command for replies and counters.

    make_request("stack.set", "p1 < v")                          # StackSet(stack="p1 < v")
    make_request("stack.set", '{"stack": "p1 < v", "at": 2.5}')  # StackSet(stack=..., at=2.5): scheduled
    make_request("task.add", '{"name": "p3", "type": "position", "frame": "ee", "target": [0.3, 0, 0.6]}')
    make_request("task.remove", "p3"), make_request("hold", "reason"), make_request("rearm")
    make_request("obstacle.add", '{"name": "box", "shape": "box", "size": [0.1, 0.1, 0.1], "position": [0.5, 0, 0.5]}')
    make_request("obstacle.move", '{"name": "box", "position": [0.5, 0.1, 0.5]}')  # the fields given replace
    make_request("obstacle.remove", "box"), make_request("obstacle.list")

An obstacle's spec is checked here as the controller checks it (esb_core.obstacles), so a mistake is found
before it is sent; but a mesh's file, which is read where the controller runs: here only its fields are.
"""

from __future__ import annotations

import json
import math
from typing import Any

from esb_core.obstacles import ObstacleError, check_changes, obstacle_from_spec
from esb_core.obstacles import spec_from_json as obstacle_json
from esb_core.task_specs import spec_from_json
from esb_core.tasks.spec import TaskSpecError
from esb_runtime.msgs import esb_pb2 as pb

# command name (the CLI's and the replies') -> the oneof's field
FIELDS = {
    "stack.set": "stack_set",
    "stack.show": "stack_show",
    "task.add": "task_add",
    "task.remove": "task_remove",
    "task.list": "task_list",
    "status": "status",
    "rearm": "rearm",
    "hold": "hold",
    "recover": "recover",
    "obstacle.add": "obstacle_add",
    "obstacle.move": "obstacle_move",
    "obstacle.remove": "obstacle_remove",
    "obstacle.list": "obstacle_list",
}
NAMES = {field: name for name, field in FIELDS.items()}
MAX_TEXT_BYTES = 64 * 1024  # UTF-8 bytes of a request's text (a stack, a name, a reason, a task's params)


class RequestError(ValueError):
    """An argument that makes no request of its command; the message says what was wrong and what to send."""


def command_name(request: pb.Request) -> str:
    """The command a request carries ("stack.set", ...); "" for none."""
    field = request.WhichOneof("command")
    return NAMES.get(field, field) if field else ""


def task_description(spec: dict[str, Any]) -> pb.TaskDescription:
    """A task spec (a JSON object's dict: name, type and the type's params) as its typed description."""
    params = {k: v for k, v in spec.items() if k not in ("name", "type")}
    name, kind = spec.get("name", ""), spec.get("type", "")
    if not isinstance(name, str) or not isinstance(kind, str):
        raise RequestError(f"task.add: name and type must be strings, got {name!r} and {kind!r}")
    return pb.TaskDescription(name=name, type=kind, params=json.dumps(params))


def make_request(command: str, argument: str = "") -> pb.Request:
    """The typed request of `command` with the command line's text `argument`; RequestError otherwise."""
    field = FIELDS.get(command)
    if field is None:
        raise RequestError(f"unknown command {command[:64]!r}; known: {', '.join(FIELDS)}")
    size = len(argument.encode("utf-8", "surrogatepass"))
    if size > MAX_TEXT_BYTES:
        raise RequestError(
            f"{command}: the argument is {size} bytes, more than the {MAX_TEXT_BYTES} a request may carry"
        )
    request = pb.Request()
    if command == "stack.set":
        request.stack_set.CopyFrom(_stack_set(argument))
    elif command == "task.add":
        request.task_add.CopyFrom(task_description(_json_object(argument)))
    elif command == "task.remove":
        request.task_remove.name = argument.strip()
    elif command in ("obstacle.add", "obstacle.move"):
        getattr(request, field).CopyFrom(_obstacle(command, argument))
    elif command == "obstacle.remove":
        request.obstacle_remove.name = argument.strip()
    elif command == "hold":
        request.hold.reason = argument
    else:  # the commands without an argument
        getattr(request, field).SetInParent()
    return request


def _stack_set(argument: str) -> pb.StackSet:
    if not argument.lstrip().startswith("{"):
        return pb.StackSet(stack=argument)
    try:
        value = json.loads(argument)
    except ValueError as exc:
        raise RequestError(f"stack.set: the argument is neither a stack nor valid JSON: {exc}") from None
    if not isinstance(value, dict) or not isinstance(value.get("stack"), str) or set(value) - {"stack", "at"}:
        raise RequestError('stack.set: a JSON argument is {"stack": "p1 < v", "at": <sim seconds>} ("at" optional)')
    out = pb.StackSet(stack=value["stack"])
    at = value.get("at")
    if at is not None:
        if isinstance(at, bool) or not isinstance(at, int | float) or not math.isfinite(at):
            raise RequestError(f'stack.set: "at" must be a finite number of sim seconds, not {at!r}')
        out.at = float(at)
    return out


def obstacle_description(spec: dict[str, Any]) -> pb.ObstacleDescription:
    """An obstacle's spec (or a move's: its name and the fields that change) as its typed description."""
    out = pb.ObstacleDescription(name=spec["name"], shape=spec.get("shape", ""))
    if spec.get("size") is not None:
        out.size.extend(float(v) for v in spec["size"])
    if spec.get("rpy") is not None:
        out.rpy.extend(float(v) for v in spec["rpy"])
    if spec.get("position") is not None:
        out.position = json.dumps(spec["position"])
    if spec.get("mesh") is not None:
        out.mesh = spec["mesh"]
    if spec.get("scale") is not None:
        out.scale = float(spec["scale"])
    return out


def obstacle_spec(description: pb.ObstacleDescription) -> dict[str, Any]:
    """The spec of a typed description: its name and the fields it gives (an empty one is not given);
    RequestError when its position is not JSON."""
    spec: dict[str, Any] = {"name": description.name}
    if description.shape:
        spec["shape"] = description.shape
    if description.size:
        spec["size"] = list(description.size)
    if description.rpy:
        spec["rpy"] = list(description.rpy)
    if description.mesh:
        spec["mesh"] = description.mesh
    if description.HasField("scale"):
        spec["scale"] = description.scale
    if description.position:
        try:
            spec["position"] = json.loads(description.position)
        except ValueError as exc:
            raise RequestError(f"obstacle {description.name!r}: position: not valid JSON ({exc})") from None
    return spec


def _obstacle(command: str, argument: str) -> pb.ObstacleDescription:
    """An obstacle.add's whole obstacle or an obstacle.move's changes, checked (esb_core.obstacles)."""
    try:
        spec = obstacle_json(argument)
        if command == "obstacle.add" and spec.get("shape") != "mesh":
            obstacle_from_spec(spec)
        else:
            check_changes(spec.get("name"), {k: v for k, v in spec.items() if k != "name"})
    except ObstacleError as exc:
        raise RequestError(f"{command}: {exc}") from None
    return obstacle_description(spec)


def _json_object(text: str) -> dict[str, Any]:
    """The task description a command line's JSON text spells (esb_core.task_specs.spec_from_json's checks)."""
    try:
        return spec_from_json(text)
    except TaskSpecError as exc:
        raise RequestError(str(exc)) from None
