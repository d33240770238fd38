"""The resolved system: the defaults that depend on other settings filled in, as `esb config show` prints them
and `esb up` runs them.

* a robot's name: its model's key (iiwa7: iiwa; a description file: the file's stem);
* a robot's scenario: its model's own (iiwa7: paper); a description file has none (None: `esb up` says so);
* run.rt_priority: DEFAULT_RT_PRIORITY in real time, 0 in lockstep (no deadline to keep);
* a controller's tag_source: vision with the camera on, else the simulator's true pose;
* driver franka: no camera (the FR3 driver renders none), so the tag's true pose.
"""

from __future__ import annotations

from pathlib import Path

from esb_config.load import parse
from esb_config.models import DEFAULT_RT_PRIORITY, Robot, System
from esb_robots.catalog import SHIPPED


def resolve(system: System) -> System:
    """`system` with every derived default filled in (an already resolved one comes back equal)."""
    data = system.model_dump(mode="python")
    run = data["run"]
    if run["rt_priority"] is None:
        run["rt_priority"] = 0 if run["lockstep"] else DEFAULT_RT_PRIORITY
    data["robots"] = [_robot(r) for r in system.robots]
    return parse(data)


def _robot(robot: Robot) -> dict:
    data = robot.model_dump(mode="python")
    shipped = SHIPPED.get(robot.model)
    if robot.name is None:
        data["name"] = shipped.robot_key if shipped is not None else Path(robot.model).stem or "robot"
    if robot.scenario is None and shipped is not None:
        data["scenario"] = shipped.default_scenario
    if robot.driver == "franka":
        data["camera"]["enabled"] = False
    if robot.controller.tag_source is None:
        data["controller"]["tag_source"] = "vision" if data["camera"]["enabled"] else "simulator"
    return data
