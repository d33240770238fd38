"""The world's obstacles the simulator shows (visual only, esb_robots.obstacle_geoms): those it starts with, then
the controller's changes.

At start: the system file's robots[].obstacles and, under a system file, its scenario's obstacles and distance tasks'
own ones (which the controller loads at its start: no event tells of them). Then each ControllerEvent the controller
publishes: obstacle_added, obstacle_moved, obstacle_removed, and task_added / task_removed of a distance task with an
obstacle of its own (esb_robots.scene_targets.TaskTargets, which the recorder's 3D scene reads the same way).
"""

from __future__ import annotations

import contextlib

from esb_config.models import Robot
from esb_robots import scenario_path
from esb_robots.scene_targets import TaskTargets, scenario_task_specs
from esb_runtime import kinds, topics
from esb_runtime.decode import Drops
from esb_runtime.msgs import esb_pb2 as pb


def start_specs(robot: Robot, from_file: bool) -> tuple[dict, ...]:
    """The obstacle and task specs the simulator's world starts with (module docstring)."""
    specs: list[dict] = [o.spec() for o in robot.obstacles]
    path = scenario_path(robot.scenario) if from_file and robot.scenario else None
    if path is not None:
        with contextlib.suppress(OSError, UnicodeDecodeError):  # the controller, reading it too, says what is wrong
            specs += scenario_task_specs(path.read_text())
    return tuple(specs)


def take_event(world: TaskTargets, drops: Drops, payload: bytes) -> bool:
    """Apply one ControllerEvent payload to the world; True when its obstacles changed."""
    event = drops.take(topics.CONTROLLER_EVENT, payload)
    if not isinstance(event, pb.ControllerEvent):
        return False
    return world.apply_event(kinds.word(pb.EventKind.DESCRIPTOR, event.kind), event.detail)
