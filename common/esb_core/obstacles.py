"""Obstacles: named bodies in the arm's world (a shape, its size, its orientation and its centre's trajectory), the
one definition the scenario's and the system file's `obstacles:` lists, `esb obstacle add|move`, the controller's
distance tasks, the simulator's scene and the recorder's 3D view all read.

    {name: box, shape: box, size: [0.04, 0.02, 0.04], position: [0.574, 0.15, 0.637]}
    {name: ball, shape: sphere, size: [0.05], position: {type: sine, center: [0.5, 0, 0.5], amplitude: [0, 0.4, 0],
     frequency_hz: 0.1}}

Sizes are MuJoCo's [m] (esb_core.models.collision.shape_geometry). An obstacle's spec is a task spec's form without a
type: its fields are read and checked by esb_core.tasks.fields, errors name the obstacle and the field
(``obstacle 'box': size: a box needs a size of 3 entries [m], got 1``).

The controller holds them in an ObstacleSet (its model's `obstacles`): a distance task names the obstacle it keeps
the arm away from and looks it up at each evaluation, so replacing an obstacle between two cycles (`esb obstacle
move`) changes what every such task sees at once, with no cycle in between that lacks it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from typing import Any

import coal
import numpy as np

from esb_core.models.collision import SHAPE_SIZES, SHAPES, mesh_geometry, rpy_rotation, shape_geometry
from esb_core.tasks.fields import Declared, param, spec_fields
from esb_core.tasks.spec import TaskSpecError, check_spec_text, format_path, short
from esb_core.tasks.trajectory import Trajectory

MAX_OBSTACLES = 64  # most obstacles a controller holds (a guard against runaway requests)
FIELDS = ("name", "shape", "size", "position", "rpy", "mesh", "scale")  # the keys of an obstacle's spec
NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")  # an obstacle's name (the system file's Name)


class ObstacleError(TaskSpecError):
    """An obstacle's spec or request that cannot be applied, in one line naming the obstacle."""

    def __str__(self) -> str:
        where = format_path(self.path)
        if self.task is not None:
            where = f"obstacle {self.task!r}: {where}" if where else f"obstacle {self.task!r}"
        return f"{where}: {self.reason}" if where else self.reason


class Obstacle(Declared):
    """A rigid body in the world: its shape and size [m], its orientation [rad] and its centre's trajectory [m],
    with the coal body the distance tasks measure against (built once; a move makes a new Obstacle)."""

    shape: str = param(doc="the obstacle's shape", choices=SHAPES)
    position: Trajectory = param(doc="the obstacle's centre [m]: a list, or {type: linear|sine, ...}", size=3)
    size: np.ndarray | None = param(
        default=None,
        doc="[m] sphere [r], box [half x, y, z], capsule and cylinder [r, half length]; none for a plane",
        positive=True,
    )
    rpy: np.ndarray = param(default=[0.0, 0.0, 0.0], doc="the obstacle's orientation [roll, pitch, yaw] [rad]", size=3)
    mesh: str | None = param(default=None, doc="shape mesh: the file (STL, OBJ, ...) whose convex hull it is")
    scale: float | None = param(
        default=None, doc="shape mesh: its vertices' factor (0.001: mm to m; none: 1)", positive=True
    )

    def __post_init__(self) -> None:
        """Each field checked, size has the shape's entries; the coal body is made."""
        if not NAME.fullmatch(self.name):
            raise ObstacleError(f"must be 1 to 64 letters, digits, '_' or '-', got {short(self.name, 80)}", ("name",))
        try:
            super().__post_init__()
        except TaskSpecError as exc:
            raise ObstacleError(exc.reason, exc.path, self.name) from None
        need = SHAPE_SIZES[self.shape]
        got = 0 if self.size is None else self.size.size
        if got != need:
            what = "takes no size" if need == 0 else f"needs a size of {need} entr{'y' if need == 1 else 'ies'} [m]"
            raise ObstacleError(f"a {self.shape} {what}, got {got}", ("size",), self.name)
        if self.scale is not None and self.mesh is None:
            raise ObstacleError("only a mesh takes a scale", ("scale",), self.name)
        if (self.shape == "mesh") != (self.mesh is not None):
            what = "a mesh needs `mesh`, its file" if self.mesh is None else f"a {self.shape} takes no `mesh` file"
            raise ObstacleError(what, ("mesh",), self.name)
        if self.mesh is not None:
            try:
                self.body = mesh_geometry(self.mesh, 1.0 if self.scale is None else self.scale)
            except ValueError as exc:
                raise ObstacleError(str(exc), ("mesh",), self.name) from None
        else:
            self.body = shape_geometry(self.shape, np.zeros(0) if self.size is None else self.size)
        self.rotation = rpy_rotation(self.rpy)

    @property
    def moving(self) -> bool:
        return self.position.kind != "constant"

    def transform(self, t: float) -> coal.Transform3s:
        """The obstacle's placement in the world at sim time t [s]."""
        return coal.Transform3s(self.rotation, self.position.value(t))

    def local_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(centre [m] in its own frame, half extents [m]) of its local bounding box (what a view draws of a mesh)."""
        self.body.computeLocalAABB()
        lo, hi = np.array(self.body.aabb_local.min_), np.array(self.body.aabb_local.max_)
        return (lo + hi) / 2, (hi - lo) / 2

    def spec(self) -> dict[str, Any]:
        """Its spec (obstacle_from_spec of it gives the same obstacle)."""
        return {"name": self.name, **self.params()}

    def replaced(self, changes: dict[str, Any]) -> Obstacle:
        """The obstacle with the given fields replaced (a move: position, rpy; or shape and size); ObstacleError
        for a bad one."""
        if "name" in changes and changes["name"] != self.name:
            raise ObstacleError("a move keeps the obstacle's name", ("name",), self.name)
        spec = {**self.spec(), **changes}
        if "shape" in changes and "size" not in changes:
            spec.pop("size", None)
        if changes.get("shape", "mesh") != "mesh":  # a mesh made a primitive
            spec.pop("mesh", None)
            spec.pop("scale", None)
        return obstacle_from_spec(spec)


def obstacle_from_spec(spec: Any) -> Obstacle:
    """The obstacle a spec (a mapping: name, shape, position, size, rpy) describes; ObstacleError in one line."""
    if not isinstance(spec, dict):
        raise ObstacleError(f"an obstacle is a mapping of {', '.join(FIELDS)}, got {type(spec).__name__}")
    name = spec.get("name")
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise ObstacleError(f"must be 1 to 64 letters, digits, '_' or '-', got {short(name, 80)}", ("name",))
    params = {k: v for k, v in spec.items() if k != "name"}
    try:
        obstacle = Obstacle.from_spec(name, params)
    except ObstacleError:
        raise
    except TaskSpecError as exc:
        raise ObstacleError(exc.reason, exc.path, name) from None
    if params:
        unknown = ", ".join(sorted(short(k, 40) for k in params))
        raise ObstacleError(f"unknown key(s) {unknown}; an obstacle has {', '.join(FIELDS)}", (), name)
    return obstacle


def check_changes(name: Any, changes: dict[str, Any]) -> dict[str, Any]:
    """A move's changes (some of shape, size, position, rpy), each field checked as an obstacle's (a shape's size
    count is checked with the obstacle they apply to); ObstacleError for a bad name, none or an unknown field."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise ObstacleError(f"must be 1 to 64 letters, digits, '_' or '-', got {short(name, 80)}", ("name",))
    unknown = sorted(short(k, 40) for k in changes if k not in FIELDS[1:])
    if unknown:
        raise ObstacleError(f"unknown key(s) {', '.join(unknown)}; a move gives {', '.join(FIELDS[1:])}", (), name)
    if not changes:
        raise ObstacleError(f"nothing to change; give some of {', '.join(FIELDS[1:])}", (), name)
    for f in spec_fields(Obstacle):
        if f.name in changes:
            try:
                f.parse(changes[f.name])
            except TaskSpecError as exc:
                raise ObstacleError(exc.reason, (f.name, *exc.path), name) from None
    return changes


def spec_from_json(text: str) -> dict[str, Any]:
    """An obstacle's spec (or a move's) from JSON text, its size and nesting checked before it is parsed;
    ObstacleError for text that is no JSON object."""
    try:
        check_spec_text(text, "the obstacle")
        spec = json.loads(text)
    except TaskSpecError as exc:
        raise ObstacleError(exc.reason) from None
    except ValueError as exc:
        where = f" ({exc.msg} at char {exc.pos})" if isinstance(exc, json.JSONDecodeError) else ""
        raise ObstacleError(
            f'the obstacle is not valid JSON{where}; send e.g. {{"name": "box", "shape": "sphere", "size": [0.05], '
            '"position": [0.5, 0, 0.5]}'
        ) from None
    if not isinstance(spec, dict):
        raise ObstacleError(f"an obstacle is a JSON object, got {type(spec).__name__}")
    return spec


def scenario_obstacles(data: Any) -> list[Obstacle]:
    """The obstacles of a scenario's (or system file's robot's) `obstacles:` list; ObstacleError names the entry."""
    entries = data.get("obstacles") or [] if isinstance(data, dict) else []
    if not isinstance(entries, list):
        raise ObstacleError("must be a list of obstacles", ("obstacles",))
    out: list[Obstacle] = []
    for i, entry in enumerate(entries):
        try:
            out.append(obstacle_from_spec(entry))
        except ObstacleError as exc:
            raise ObstacleError(exc.reason, ("obstacles", i, *exc.path), exc.task) from None
    names = [o.name for o in out]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ObstacleError(f"obstacle name(s) given twice: {', '.join(twice)}", ("obstacles",))
    return out


class ObstacleSet:
    """The obstacles a controller holds, by name, in the order they came (at most MAX_OBSTACLES)."""

    def __init__(self, obstacles: list[Obstacle] | None = None) -> None:
        self._items: dict[str, Obstacle] = {}
        for obstacle in obstacles or []:
            self.add(obstacle)

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[Obstacle]:
        return iter(list(self._items.values()))

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def names(self) -> list[str]:
        return list(self._items)

    def get(self, name: str) -> Obstacle:
        """The obstacle of that name; ObstacleError naming those there are."""
        obstacle = self._items.get(name)
        if obstacle is None:
            raise ObstacleError(f"no obstacle named {name!r}; the obstacles: {', '.join(self._items) or 'none'}")
        return obstacle

    def add(self, obstacle: Obstacle) -> None:
        """A new obstacle; ObstacleError when its name is taken or MAX_OBSTACLES are held."""
        if obstacle.name in self._items:
            raise ObstacleError(f"an obstacle named {obstacle.name!r} already exists; move or remove it")
        if len(self._items) >= MAX_OBSTACLES:
            raise ObstacleError(f"cannot add {obstacle.name!r}: {MAX_OBSTACLES} obstacles are held, the most")
        self._items[obstacle.name] = obstacle

    def replace(self, obstacle: Obstacle) -> None:
        """Put `obstacle` in place of the one of its name (one assignment: whoever looks it up next sees it)."""
        self.get(obstacle.name)
        self._items[obstacle.name] = obstacle

    def remove(self, name: str) -> None:
        self.get(name)
        del self._items[name]
