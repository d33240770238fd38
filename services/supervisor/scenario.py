"""Scenario files: the tasks of an experiment and the timeline of stack changes (simulation seconds).

A scenario is YAML (or TOML) with ``tasks`` and ``safety`` (lists of task specs, each a mapping with
at least ``name`` and ``type``; the rest are parameters passed through to the controller as JSON),
a ``timeline`` of ``{time, stack}`` entries in ascending time, and ``until`` (the end time).
Stack text is the controller's ("p1 < z3 < v", or "empty"); here only the task names it mentions
are checked against the scenario's tasks.
"""

from __future__ import annotations

import importlib
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

SCENARIO_DIR = Path(__file__).parent / "scenarios"
DEFAULT_SCENARIO = SCENARIO_DIR / "paper.yaml"
EMPTY_STACK = "empty"
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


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

    @property
    def all_tasks(self) -> tuple[dict[str, Any], ...]:
        return self.safety + self.tasks


def resolve(path_or_name: str | Path) -> Path:
    """A file path, or the name of a shipped scenario ("paper", "paper_short.yaml")."""
    path = Path(path_or_name)
    if path.exists():
        return path
    for candidate in (SCENARIO_DIR / path.name, SCENARIO_DIR / f"{path.name}.yaml"):
        if candidate.exists():
            return candidate
    shipped = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml")))
    raise ScenarioError(f"{path_or_name}: no such file (shipped scenarios: {shipped})")


def stack_task_names(stack: str) -> list[str]:
    """Task names that stack text mentions ("p1 < z3 < v" -> [p1, z3, v]; "empty" -> [])."""
    text = stack.strip()
    return [] if text == EMPTY_STACK else _NAME.findall(text)


def _spec_validator():
    """task_from_spec of the core library, once it exists (it owns the task-description keys)."""
    try:
        registry = importlib.import_module("esb_common.tasks.registry")
    except ModuleNotFoundError as exc:
        if exc.name != "esb_common.tasks.registry":
            raise
        return None
    return getattr(registry, "task_from_spec", None)


def validate_task_spec(spec: Any, where: str) -> dict[str, Any]:
    """Checks the keys every task needs, then the core library's own validation when available."""
    if not isinstance(spec, dict):
        raise ScenarioError(f"{where}: a task must be a mapping with name and type, got {spec!r}")
    for key in ("name", "type"):
        if not isinstance(spec.get(key), str) or not spec[key]:
            raise ScenarioError(f"{where}: task needs a string {key!r}")
    if not _NAME.fullmatch(spec["name"]) or spec["name"] == EMPTY_STACK:
        raise ScenarioError(f"{where}: task name {spec['name']!r} must be an identifier other than 'empty'")
    validator = _spec_validator()
    if validator is not None:
        try:
            validator(dict(spec))
        except Exception as exc:  # the registry's own error types; any of them means an invalid spec
            raise ScenarioError(f"{where}: task {spec['name']!r}: {exc}") from exc
    return dict(spec)


def _read(path: Path) -> Any:
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from exc
    try:
        if path.suffix == ".toml":
            return tomllib.loads(text)
        return yaml.safe_load(text)
    except (yaml.YAMLError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{path}: not valid {'TOML' if path.suffix == '.toml' else 'YAML'}: "
                            f"{' '.join(str(exc).split())}") from exc


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
        raise ScenarioError(f"{where}: expected a non-negative number of seconds, got {value!r}")
    return float(value)


def _task_list(data: dict, section: str, path: Path) -> list[dict[str, Any]]:
    entries = data.get(section, [])
    if not isinstance(entries, list):
        raise ScenarioError(f"{path}: '{section}' must be a list of task specs")
    return [validate_task_spec(spec, f"{path}: {section}[{i}]") for i, spec in enumerate(entries)]


def _timeline(data: dict, path: Path, stack_tasks: set[str]) -> list[StackChange]:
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
            raise ScenarioError(f"{where}: time {time:g} s is not after the previous entry "
                                f"({changes[-1].time:g} s); times must be ascending")
        stack = entry["stack"]
        if not isinstance(stack, str) or not stack.strip():
            raise ScenarioError(f"{where}: stack must be text like 'p1 < v' or 'empty', got {stack!r}")
        unknown = [n for n in stack_task_names(stack) if n not in stack_tasks]
        if unknown:
            raise ScenarioError(f"{where}: stack {stack!r} names {', '.join(unknown)}, not in 'tasks' "
                                f"(defined: {', '.join(sorted(stack_tasks)) or 'none'})")
        changes.append(StackChange(time, stack.strip()))
    return changes


def load(path_or_name: str | Path) -> Scenario:
    path = resolve(path_or_name)
    data = _read(path)
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: expected a mapping with tasks, timeline and until")
    unknown = set(data) - {"name", "description", "tasks", "safety", "timeline", "until"}
    if unknown:
        raise ScenarioError(f"{path}: unknown section(s) {', '.join(sorted(unknown))}")
    tasks = _task_list(data, "tasks", path)
    safety = _task_list(data, "safety", path)
    names = [t["name"] for t in safety + tasks]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ScenarioError(f"{path}: task name(s) defined twice: {', '.join(duplicates)}")
    timeline = _timeline(data, path, {t["name"] for t in tasks})
    if "until" not in data:
        raise ScenarioError(f"{path}: 'until' (end time in simulation seconds) is missing")
    until = _number(data["until"], f"{path}: until")
    if until < timeline[-1].time:
        raise ScenarioError(f"{path}: until {until:g} s is before the last timeline entry "
                            f"({timeline[-1].time:g} s)")
    name = str(data.get("name", path.stem))
    return Scenario(name, path, tuple(tasks), tuple(safety), tuple(timeline), until)


class TimelineCursor:
    """Which stack changes have come due as simulation time advances."""

    def __init__(self, timeline: tuple[StackChange, ...]) -> None:
        self._pending = list(timeline)

    def due(self, sim_time: float) -> list[StackChange]:
        ready = [c for c in self._pending if c.time <= sim_time]
        self._pending = self._pending[len(ready):]
        return ready

    @property
    def done(self) -> bool:
        return not self._pending
