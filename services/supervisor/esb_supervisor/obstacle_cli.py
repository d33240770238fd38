"""`esb obstacle add|move|remove|list`: the controller's world at run time (esb_core.obstacles).

    esb obstacle add ball --shape sphere --size 0.05 --position 0.5 0.2 0.5
    esb obstacle add --json '{"name": "ball", "shape": "sphere", "size": [0.05], "position": {"type": "sine", ...}}'
    esb obstacle move ball --position 0.5 0.1 0.5          # the fields given replace the obstacle's, atomically
    esb obstacle remove ball                               # refused while a distance task names it
    esb obstacle list

Each request is checked before it is sent (esb_runtime.client.command, esb_runtime.requests.make_request): a bad
shape, size, number or name is a one-line error and nothing is sent. A distance task keeps the arm away from an
obstacle it names:
``esb task add --json '{"name": "ball_clear", "type": "distance", "obstacle": "ball", "d_min": 0.03}'``.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from esb_runtime import client, topics
from esb_runtime.commands import CliError, add_command, command_group, session_for

GROUP = ("obstacle", "add, move, remove or list the obstacles of the controller's world")


def _numbers(values: list[str] | None, flag: str) -> list[float] | None:
    if values is None:
        return None
    try:
        return [float(v) for v in values]
    except ValueError:
        raise CliError(f"{flag}: expected numbers, got {' '.join(values)!r}") from None


def _position(values: list[str] | None) -> Any:
    """--position X Y Z, or one JSON value: [x, y, z] or a trajectory {type: linear|sine, ...}."""
    if values is not None and len(values) == 1 and values[0].lstrip()[:1] in "[{":
        try:
            return json.loads(values[0])
        except ValueError as exc:
            raise CliError(f"--position: not valid JSON ({exc})") from None
    return _numbers(values, "--position")


def _spec(args: argparse.Namespace) -> str:
    """The request's JSON: --json as given, else the name and the flags given."""
    if args.json is not None:
        flags = ("shape", "size", "position", "rpy", "mesh", "scale")
        if args.name is not None or any(getattr(args, k) is not None for k in flags):
            raise CliError("give --json or a name and flags, not both")
        return str(args.json)
    if args.name is None:
        raise CliError("give the obstacle's name (or --json)")
    spec: dict[str, Any] = {"name": args.name}
    fields = {
        "shape": args.shape,
        "size": _numbers(args.size, "--size"),
        "position": _position(args.position),
        "rpy": _numbers(args.rpy, "--rpy"),
        "mesh": args.mesh,
        "scale": args.scale,
    }
    spec.update({k: v for k, v in fields.items() if v is not None})
    return json.dumps(spec)


def _send(args: argparse.Namespace, command: str, argument: str = "") -> int:
    """The request, checked before anything is sent (client.command: a CliError in one line), and its reply."""
    with session_for(args) as session:
        result = client.command(session, topics.controller_request_key(args.robot), command, argument)
    print(json.dumps(result, indent=2))
    return 0


def _list(args: argparse.Namespace) -> int:
    return _send(args, "obstacle.list")


def _remove(args: argparse.Namespace) -> int:
    return _send(args, "obstacle.remove", args.name)


def _add_fields(p: argparse.ArgumentParser, move: bool) -> None:
    what = "replace the obstacle's " if move else "the obstacle's "
    p.add_argument("name", nargs="?", help="the obstacle's name")
    p.add_argument("--shape", help=what + "shape: sphere, box, capsule, cylinder or plane")
    p.add_argument("--size", nargs="+", metavar="M", help=what + "size [m] (MuJoCo's: a sphere's radius, ...)")
    p.add_argument(
        "--position", nargs="+", metavar="X", help=what + "centre [m]: X Y Z, or JSON of a trajectory {type: sine, ...}"
    )
    p.add_argument("--rpy", nargs=3, metavar="RAD", help=what + "orientation [roll, pitch, yaw] [rad]")
    p.add_argument("--mesh", metavar="FILE", help=what + "mesh file (STL, OBJ, ...; --shape mesh): its convex hull")
    p.add_argument("--scale", type=float, metavar="F", help=what + "mesh's scale (0.001: a file in mm)")
    p.add_argument("--json", help="the whole request as JSON" + (" (name and the fields to change)" if move else ""))


def register(subparsers: argparse._SubParsersAction) -> None:
    group = command_group(subparsers, *GROUP)
    add_command(group, "list", _list, "the obstacles and the distance tasks that name them")
    p = add_command(group, "add", lambda a: _send(a, "obstacle.add", _spec(a)), "add an obstacle")
    _add_fields(p, move=False)
    p = add_command(
        group, "move", lambda a: _send(a, "obstacle.move", _spec(a)), "move or change an obstacle (fields given)"
    )
    _add_fields(p, move=True)
    p = add_command(group, "remove", _remove, "remove an obstacle no distance task names")
    p.add_argument("name")
