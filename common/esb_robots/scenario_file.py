"""A scenario file's contents: YAML, or TOML for a file named *.toml; read the same way by the supervisor
(the whole scenario) and the controller (its tasks and safety sections, checked by esb_core.task_specs)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import yaml

from esb_core.obstacles import Obstacle, ObstacleError, scenario_obstacles
from esb_core.task_specs import SECTIONS, scenario_specs
from esb_core.tasks.spec import MAX_SPEC_DEPTH, TaskSpecError, nesting_depth
from esb_robots import scenario_path


class ScenarioFileError(ValueError):
    """A scenario file that cannot be read or parsed; the message names the file and says why."""


def read_scenario(path: str | Path) -> Any:
    """The parsed contents of the file at path (YAML, or TOML for *.toml); ScenarioFileError otherwise."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioFileError(f"{path}: cannot read: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioFileError(f"{path}: not a text file ({exc.reason} at byte {exc.start})") from exc
    depth = nesting_depth(text)  # counted before parsing: both parsers recurse once per level
    if depth > MAX_SPEC_DEPTH:
        raise ScenarioFileError(
            f"{path}: nested {depth} levels deep ([ and {{), more than the {MAX_SPEC_DEPTH} a scenario may have"
        )
    try:
        if path.suffix == ".toml":
            return tomllib.loads(text)
        return yaml.safe_load(text)
    except (yaml.YAMLError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioFileError(f"{path}: not valid {_kind(path)}: {' '.join(str(exc).split())}") from exc
    except RecursionError:  # nesting by indentation, which nesting_depth does not count
        raise ScenarioFileError(f"{path}: nested too deeply to be read as {_kind(path)}") from None


def _kind(path: Path) -> str:
    return "TOML" if path.suffix == ".toml" else "YAML"


def load_scenario_specs(path_or_name: str | Path, sections: tuple[str, ...] = SECTIONS) -> list[dict[str, Any]]:
    """The task and limit specs of these sections (default: safety, then the stability tasks) of a scenario
    file or shipped scenario's name, each checked; TaskSpecError names the file, the entry and the parameter:
    ``paper.yaml: tasks[2].gain (task 'p1'): must be a positive number of at most 1e+06, got -1``."""
    path = scenario_path(path_or_name) or Path(path_or_name)
    try:
        return scenario_specs(read_scenario(path), sections)
    except ScenarioFileError as exc:
        raise TaskSpecError(str(exc)) from None
    except TaskSpecError as exc:
        raise TaskSpecError(f"{path}: {exc}") from None


def load_scenario_obstacles(path_or_name: str | Path) -> list[Obstacle]:
    """The obstacles of a scenario file's (or shipped scenario's) `obstacles:` list, each checked; ObstacleError
    names the file and the entry: ``obstacle.yaml: obstacle 'box': obstacles[0].size: ...``."""
    path = scenario_path(path_or_name) or Path(path_or_name)
    try:
        return scenario_obstacles(read_scenario(path))
    except ScenarioFileError as exc:
        raise ObstacleError(str(exc)) from None
    except ObstacleError as exc:
        raise ObstacleError(f"{path}: {exc}") from None
