"""`esb sweep`'s grid: the --set NAME=V1,V2,... options, checked, and every combination of their values as a run.

A name is one of
* a controller weight or the transition time (esb_controller.config's flags): kappa, l_delta, l_v,
  transition_time [s]; positive numbers (transition_time >= 0);
* a number of a named task of the scenario, TASK.FIELD (p1.gain, z3.k, v.max_age): the task's spec with that field
  set, the field one the spec has, or its class-K gain ("gain");
* model (a shipped arm or a description file), mode (velocity, torque) or controller (esb, hqp): `esb up`'s flags.

Every problem is found before anything runs and raised as a GridError of one line.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from typing import Any

import yaml

from esb_core.tasks import TaskSpecError, task_from_spec
from esb_robots import scenario
from esb_runtime.modes import MODES

WEIGHTS = {"kappa": "--kappa", "l_delta": "--l-delta", "l_v": "--l-v", "transition_time": "--transition-time"}
CHOICES = {"mode": MODES, "controller": ("esb", "hqp")}
UP_FLAGS = ("model", "mode", "controller")  # names that are `esb up` flags of their own


class GridError(ValueError):
    """A --set that cannot run; the message (one line) says which and what to do."""


@dataclass(frozen=True)
class Setting:
    name: str
    values: tuple[Any, ...]  # floats for numbers, strings for model, mode and controller


@dataclass(frozen=True)
class RunSpec:
    """One combination: its values by name, the controller's extra flags, `esb up` flags and task changes."""

    index: int  # 1, 2, ...
    values: dict[str, Any]
    controller_flags: tuple[str, ...]
    up_flags: tuple[str, ...]
    tasks: dict[str, dict[str, float]]  # task name -> field -> value

    @property
    def name(self) -> str:
        return f"run-{self.index:02d}"

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={_show(v)}" for k, v in self.values.items())


def _show(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def known_names(sc: scenario.Scenario) -> list[str]:
    tasks = [f"{t['name']}.gain" for t in sc.tasks]
    return [*WEIGHTS, *tasks, "TASK.FIELD", *UP_FLAGS]


def _number(option: str, text: str, minimum_inclusive: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise GridError(f"--set {option}: {text!r} is not a number") from None
    if not math.isfinite(value) or value < 0 or (value == 0 and not minimum_inclusive):
        raise GridError(f"--set {option}: {text!r} must be a finite number {'>= 0' if minimum_inclusive else '> 0'}")
    return value


def parse_setting(option: str, sc: scenario.Scenario) -> Setting:
    """One --set NAME=V1,V2,...; GridError for an unknown name or a value that does not fit it."""
    name, eq, listed = option.partition("=")
    name = name.strip()
    texts = [v.strip() for v in listed.split(",")]
    if not eq or not name or not all(texts):
        raise GridError(f"--set {option!r}: expected NAME=V1,V2,... (e.g. kappa=1e2,1e4)")
    if name in WEIGHTS:
        return Setting(name, tuple(_number(option, t, name == "transition_time") for t in texts))
    if name in CHOICES:
        for t in texts:
            if t not in CHOICES[name]:
                raise GridError(f"--set {option}: {name} {t!r} is not one of {', '.join(CHOICES[name])}")
        return Setting(name, tuple(texts))
    if name == "model":
        return Setting(name, tuple(texts))  # checked with the scenario by the caller (esb up's own check)
    task, dot, field = name.partition(".")
    if dot:
        specs = {t["name"]: t for t in sc.tasks}
        if task not in specs:
            raise GridError(
                f"--set {option}: the scenario {sc.name!r} has no task {task!r}; its tasks: {', '.join(specs)}"
            )
        spec = specs[task]
        if field != "gain" and not isinstance(spec.get(field), int | float):
            numbers = sorted({"gain", *(k for k, v in spec.items() if isinstance(v, int | float) and k != "name")})
            raise GridError(f"--set {option}: task {task!r} has no number {field!r}; its numbers: {', '.join(numbers)}")
        values = tuple(_number(option, t, False) for t in texts)
        for value in values:
            try:
                task_from_spec(json.loads(json.dumps({**spec, field: value})))
            except TaskSpecError as exc:
                raise GridError(f"--set {option}: {exc}") from None
        return Setting(name, values)
    raise GridError(f"--set {option}: unknown name {name!r}; known: {', '.join(known_names(sc))}")


def grid(settings: list[Setting]) -> list[RunSpec]:
    """Every combination of the settings' values, the first setting varying slowest."""
    names = [s.name for s in settings]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise GridError(f"--set {twice[0]} is given twice: give its values once, comma-separated")
    runs = []
    for index, combo in enumerate(itertools.product(*(s.values for s in settings)), start=1):
        values = dict(zip(names, combo, strict=True))
        controller: list[str] = []
        up: list[str] = []
        tasks: dict[str, dict[str, float]] = {}
        for name, value in values.items():
            if name in WEIGHTS:
                controller += [WEIGHTS[name], repr(value)]
            elif name in UP_FLAGS:
                up += [f"--{name}", str(value)]
            else:
                task, _, field = name.partition(".")
                tasks.setdefault(task, {})[field] = value
        runs.append(RunSpec(index, values, tuple(controller), tuple(up), tasks))
    return runs


def scenario_data(sc: scenario.Scenario, run: RunSpec) -> dict[str, Any]:
    """The scenario file's content for `run`: its tasks with the run's values set (a YAML or JSON file: YAML
    reads both)."""
    data = yaml.safe_load(sc.path.read_text())
    if not isinstance(data, dict):
        raise GridError(f"{sc.path}: not a scenario mapping")
    for spec in data.get("tasks", []):
        spec.update(run.tasks.get(spec.get("name"), {}))
    if run.label:
        data["description"] = f"{data.get('description', sc.name)} (esb sweep: {run.label})"
    return data
