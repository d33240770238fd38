"""Scenario files: the tasks of an experiment and the timeline of stack changes (simulation seconds).

A scenario is YAML (or TOML) with ``tasks`` and ``safety`` (lists of task specs, each a mapping with
at least ``name`` and ``type``; the rest are parameters passed through to the controller as JSON),
``obstacles`` (the world's obstacles, esb_core.obstacles: the distance tasks name them),
a ``timeline`` of ``{time, stack}`` entries in ascending time, ``until`` (the end time) and, for a scenario
written for one arm (targets in its workspace, one joint limit per joint), ``model``: the shipped arm's name
(esb_robots.catalog).
Task specs and stack text ("p1 < z3 < v", or "empty") are checked at load time with the same
core-library code the controller uses (esb_core.task_specs, esb_core.stack); the file is read as the
controller reads it (esb_robots.scenario_file).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import esb_robots
from esb_core.obstacles import ObstacleError, scenario_obstacles
from esb_core.stack import EMPTY, StackError, parse_stack
from esb_core.task_specs import build_spec
from esb_core.tasks.spec import TaskSpecError
from esb_robots.catalog import SHIPPED
from esb_robots.scenario_file import ScenarioFileError, read_scenario

SCENARIO_DIR = esb_robots.SCENARIO_DIR
DEFAULT_SCENARIO = SCENARIO_DIR / "paper.yaml"
EMPTY_STACK = EMPTY
PER_JOINT_KEYS = ("lower", "upper", "lower_deg", "upper_deg", "max", "max_deg_s")  # one value per joint


class ScenarioError(ValueError):
    """A scenario file that cannot be read or is not valid; the message names the file and entry."""


@dataclass(frozen=True)
class StackChange:
    time: float  # simulation time [s]
    stack: str


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path
    tasks: tuple[dict[str, Any], ...]  # stack tasks (stability kind)
    safety: tuple[dict[str, Any], ...]  # always-active tasks (joint limits, ...)
    timeline: tuple[StackChange, ...]
    until: float
    model: str | None = None  # the shipped arm it is written for; None: any arm
    obstacles: tuple[dict[str, Any], ...] = ()  # the world's obstacles (esb_core.obstacles specs)

    @property
    def all_tasks(self) -> tuple[dict[str, Any], ...]:
        return self.safety + self.tasks


def resolve(path_or_name: str | Path) -> Path:
    """A file path, or the name of a shipped scenario ("paper", "paper_short.yaml")."""
    path = esb_robots.scenario_path(path_or_name)
    if path is not None:
        return path
    shipped = ", ".join(esb_robots.shipped_scenarios())
    raise ScenarioError(f"{path_or_name}: no such file (shipped scenarios: {shipped})")


def validate_task_spec(spec: Any, source: str, *path: str | int) -> dict[str, Any]:
    """The task (or input limit) spec as a dict, or ScenarioError saying what is wrong and where: source (a
    file, --json) and the entry's path in it, e.g. ("tasks", 2): ``s.yaml: tasks[2].gain (task 'p1'): ...``."""
    try:
        build_spec(spec)
    except TaskSpecError as exc:
        raise ScenarioError(f"{source}: {exc.at(*path)}") from exc
    return dict(spec)


def _read(path: Path) -> Any:
    try:
        return read_scenario(path)
    except ScenarioFileError as exc:
        raise ScenarioError(str(exc)) from exc


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
        raise ScenarioError(f"{where}: expected a non-negative number of seconds, got {value!r}")
    return float(value)


def _task_list(data: dict, section: str, path: Path) -> list[dict[str, Any]]:
    entries = data.get(section, [])
    if not isinstance(entries, list):
        raise ScenarioError(f"{path}: '{section}' must be a list of task specs")
    return [validate_task_spec(spec, str(path), section, i) for i, spec in enumerate(entries)]


def _timeline(data: dict, path: Path, stack_tasks: set[str], safety_tasks: set[str]) -> list[StackChange]:
    entries = data.get("timeline")
    if not isinstance(entries, list) or not entries:
        raise ScenarioError(f"{path}: 'timeline' must be a non-empty list of {{time, stack}} entries")
    changes: list[StackChange] = []
    for i, entry in enumerate(entries):
        where = f"{path}: timeline[{i}]"
        if not isinstance(entry, dict) or set(entry) != {"time", "stack"}:
            raise ScenarioError(f"{where}: expected {{time: SECONDS, stack: TEXT}}, got {entry!r}")
        time = _number(entry["time"], f"{where}.time")
        if changes and time <= changes[-1].time:
            raise ScenarioError(
                f"{where}: time {time:g} s is not after the previous entry "
                f"({changes[-1].time:g} s); times must be ascending"
            )
        stack = entry["stack"]
        if not isinstance(stack, str):
            raise ScenarioError(f"{where}: stack must be text like 'p1 < v' or 'empty', got {stack!r}")
        try:
            parse_stack(stack).check(stack_tasks, safety_tasks)
        except StackError as exc:
            raise ScenarioError(f"{where}: {exc}") from exc
        changes.append(StackChange(time, stack.strip()))
    return changes


def load(path_or_name: str | Path) -> Scenario:
    path = resolve(path_or_name)
    data = _read(path)
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: expected a mapping with tasks, timeline and until")
    unknown = set(data) - {"name", "description", "model", "obstacles", "tasks", "safety", "timeline", "until"}
    if unknown:
        raise ScenarioError(f"{path}: unknown section(s) {', '.join(sorted(unknown))}")
    try:
        obstacles = tuple(o.spec() for o in scenario_obstacles(data))
    except ObstacleError as exc:
        raise ScenarioError(f"{path}: {exc}") from exc
    tasks = _task_list(data, "tasks", path)
    safety = _task_list(data, "safety", path)
    names = [t["name"] for t in safety + tasks]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ScenarioError(f"{path}: task name(s) defined twice: {', '.join(duplicates)}")
    timeline = _timeline(data, path, {t["name"] for t in tasks}, {t["name"] for t in safety})
    if "until" not in data:
        raise ScenarioError(f"{path}: 'until' (end time in simulation seconds) is missing")
    until = _number(data["until"], f"{path}: until")
    if until < timeline[-1].time:
        raise ScenarioError(f"{path}: until {until:g} s is before the last timeline entry ({timeline[-1].time:g} s)")
    name = str(data.get("name", path.stem))
    model = data.get("model")
    if model is not None and model not in SHIPPED:
        raise ScenarioError(f"{path}: model {model!r} is not a shipped arm ({', '.join(SHIPPED)})")
    return Scenario(name, path, tuple(tasks), tuple(safety), tuple(timeline), until, model, obstacles)


def joint_count_problem(sc: Scenario, joints: int) -> str | None:
    """What in the scenario is written for another number of joints (a joint_limits task's lists), or None."""
    for spec in sc.all_tasks:
        for key, value in spec.items():
            if key in PER_JOINT_KEYS and isinstance(value, list) and len(value) != joints:
                return f"task {spec['name']!r} gives {len(value)} values in {key!r}"
    return None


class TimelineCursor:
    """Which stack changes have come due as simulation time advances."""

    def __init__(self, timeline: tuple[StackChange, ...]) -> None:
        self._pending = list(timeline)

    def due(self, sim_time: float) -> list[StackChange]:
        ready = [c for c in self._pending if c.time <= sim_time]
        self._pending = self._pending[len(ready) :]
        return ready

    @property
    def done(self) -> bool:
        return not self._pending
