"""The targets of the position tasks a run holds, and the obstacles of its distance tasks, where they are at a
simulation time: what the scene (live and in the log, esb_recorder.scene_publisher) and `esb log video` draw.

The tasks come from the scenario (its `tasks:` list, from the file the recorder attaches) and from the controller's
events (task_added: the spec as JSON; task_removed: the name); the world's obstacles (esb_core.obstacles) from the
scenario's `obstacles:` list and the events obstacle_added, obstacle_moved (the spec as JSON) and obstacle_removed
(the name). A distance task that names a world obstacle draws nothing of its own. A position task's target p_d(t)
[m, world frame] is a constant or a trajectory of simulation time (esb_core.tasks.trajectory), as the controller
evaluates it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from esb_core.tasks.spec import TaskSpecError
from esb_core.tasks.trajectory import Trajectory, trajectory_from_spec

POSITION_TYPE = "position"
DISTANCE_TYPE = "distance"


@dataclass(frozen=True)
class PositionTarget:
    """A position task's name, the frame it moves and its target p_d(t)."""

    name: str
    frame: str
    target: Trajectory

    @property
    def moving(self) -> bool:
        return self.target.kind != "constant"

    def at(self, t: float) -> np.ndarray:
        """p_d(t) [m] in the world frame, 3 entries (a planar target at z = 0)."""
        p = np.asarray(self.target.value(t), float)
        return np.pad(p, (0, 3 - p.size)) if p.size < 3 else p[:3]


OBSTACLE_EVENTS = ("obstacle_added", "obstacle_moved", "obstacle_removed")
TARGET_EVENTS = ("task_added", "task_removed", *OBSTACLE_EVENTS)  # the events that change what the scene draws


@dataclass(frozen=True)
class ObstacleTarget:
    """An obstacle: the world's (its name) or a distance task's own (the task's name), its shape and size (MuJoCo's
    sizes [m]), orientation [roll, pitch, yaw] [rad] and its centre's trajectory [m, world frame]."""

    name: str
    shape: str
    size: np.ndarray
    rpy: np.ndarray
    position: Trajectory
    offset: np.ndarray | None = None  # [m, world-aligned] from the position to the drawn centre (a mesh's box)

    @property
    def moving(self) -> bool:
        return self.position.kind != "constant"

    def at(self, t: float) -> np.ndarray:
        """The drawn centre [m] at simulation time t."""
        p = np.asarray(self.position.value(t), float)
        return p if self.offset is None else p + self.offset


def obstacle_target(spec: Any) -> ObstacleTarget | None:
    """The obstacle of a world obstacle's spec (esb_core.obstacles: no type) or of a distance task's own; None for
    another task, a distance task naming a world obstacle or a spec that does not parse (the controller refuses
    those)."""
    if not isinstance(spec, dict) or not isinstance(spec.get("name"), str):
        return None
    from esb_core.obstacles import Obstacle, obstacle_from_spec  # the obstacle's own reading and checks

    obstacle: Obstacle | None
    try:
        if "type" not in spec:
            obstacle = obstacle_from_spec(spec)
        elif spec["type"] == DISTANCE_TYPE:
            from esb_core.tasks import task_from_spec

            obstacle = getattr(task_from_spec(spec), "_own", None)
        else:
            return None
    except TaskSpecError:
        return None
    if obstacle is None:
        return None
    if obstacle.shape == "mesh":  # drawn as its convex hull's bounding box
        centre, half = obstacle.local_box()
        rpy = np.asarray(obstacle.rpy, float)
        return ObstacleTarget(obstacle.name, "box", half, rpy, obstacle.position, obstacle.rotation @ centre)
    size = obstacle.size
    return ObstacleTarget(
        obstacle.name,
        obstacle.shape,
        np.zeros(0) if size is None else np.asarray(size, float),
        np.asarray(obstacle.rpy, float),
        obstacle.position,
    )


def position_target(spec: Any) -> PositionTarget | None:
    """The target of a task spec ({name, type: position, frame, target}); None for another type or a spec that
    does not parse (the controller refuses those)."""
    if not isinstance(spec, dict) or spec.get("type") != POSITION_TYPE:
        return None
    name, frame = spec.get("name"), spec.get("frame")
    if not isinstance(name, str) or not isinstance(frame, str):
        return None
    try:
        return PositionTarget(name, frame, trajectory_from_spec(spec.get("target"), name))
    except TaskSpecError:
        return None


def scenario_task_specs(text: str) -> list[dict]:
    """The `tasks:`, `safety:` and `obstacles:` entries of a scenario's YAML text (an obstacle's has no type); []
    when it is not a scenario."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    if not isinstance(data, dict):
        return []
    specs = []
    for section in ("tasks", "safety", "obstacles"):
        entries = data.get(section)
        specs += [t for t in entries if isinstance(t, dict)] if isinstance(entries, list) else []
    return specs


class TaskTargets:
    """The position targets and the obstacles held now, in the order they came."""

    def __init__(self, specs: list[dict] | None = None) -> None:
        self._targets: dict[str, PositionTarget] = {}
        self._obstacles: dict[str, ObstacleTarget] = {}
        for spec in specs or []:
            self.add(spec)

    def add(self, spec: Any) -> bool:
        """Take a task's or a world obstacle's spec; True when it is a position target or an obstacle (one of the
        same name is replaced)."""
        target = position_target(spec)
        if target is not None:
            self._targets.pop(target.name, None)
            self._targets[target.name] = target
            return True
        obstacle = obstacle_target(spec)
        if obstacle is None:
            return False
        self._obstacles.pop(obstacle.name, None)
        self._obstacles[obstacle.name] = obstacle
        return True

    def remove(self, name: str) -> bool:
        gone = self._obstacles.pop(name, None) is not None
        return self._targets.pop(name, None) is not None or gone

    def apply_event(self, kind: str, detail: str) -> bool:
        """A ControllerEvent's task_added, obstacle_added or obstacle_moved (detail: the spec as JSON), or
        task_removed or obstacle_removed (detail: the name); True when the targets changed."""
        if kind == "task_removed":
            return self.remove(detail.strip())
        if kind == "obstacle_removed":
            return self._obstacles.pop(detail.strip(), None) is not None
        if kind in ("task_added", "obstacle_added", "obstacle_moved"):
            try:
                return self.add(json.loads(detail))
            except ValueError:
                return False
        return False

    @property
    def targets(self) -> list[PositionTarget]:
        return list(self._targets.values())

    @property
    def obstacles(self) -> list[ObstacleTarget]:
        return list(self._obstacles.values())

    @property
    def moving(self) -> bool:
        return any(t.moving for t in self._targets.values()) or any(o.moving for o in self._obstacles.values())
