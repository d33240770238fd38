"""How a service finds its part of the system: `--config FILE` (default: $ESB_CONFIG, else the built-in
default system) and `--robot NAME` (the robot of that name, else the file's only robot, which then takes the
name). `esb up` starts every service with `--config <the run's resolved system.json> --robot NAME`; a service's
own flags override the file's values for standalone use.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from esb_config.load import CONFIG_ENV, SystemFileError, load, override, problem_line
from esb_config.models import Robot, System
from esb_config.resolve import resolve

M = TypeVar("M", bound=BaseModel)


@dataclass(frozen=True)
class ServiceSettings:
    """The resolved system a service runs in and its robot; `path` is the file (None: the built-in default)."""

    system: System
    robot: Robot
    path: str | None

    @property
    def from_file(self) -> bool:
        """Whether a system file was given: then `esb up`'s derived settings (rt priority, safety scenario)
        apply; a service started by hand without one keeps its standalone defaults (normal scheduling...)."""
        return self.path is not None


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    """--config FILE: the system file the service takes its section from."""
    parser.add_argument(
        "--config",
        metavar="FILE",
        help=f"system file (esb config show) whose robot section this service runs (default: ${CONFIG_ENV}, else "
        "the built-in default system); its own flags override the file's values",
    )


def settings_for(argv: Sequence[str] | None) -> ServiceSettings:
    """The system and robot that `--config` and `--robot` in argv (None: sys.argv) name; SystemFileError."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config")
    pre.add_argument("--robot")
    known, _ = pre.parse_known_args(argv)
    return settings_named(known.config, known.robot)


def settings_named(config: str | None, robot: str | None) -> ServiceSettings:
    """The system in the file `config` (None: $ESB_CONFIG, else the built-in default) and its robot `robot`
    (None, or a name the file's only robot does not have: that robot, under that name); SystemFileError."""
    path = config or os.environ.get(CONFIG_ENV) or None
    system = resolve(load(path) if path else System())
    named = [i for i, r in enumerate(system.robots) if r.name == robot]
    if named:
        index = named[0]
    elif len(system.robots) == 1:
        index = 0
        if robot:  # the only robot, under the name asked for
            system = resolve(override(system, {"robots.0.name": robot}))
    else:
        names = ", ".join(str(r.name) for r in system.robots)
        raise SystemFileError([f"robots: no robot {robot!r} (robots: {names}); give --robot NAME"], path or "")
    return ServiceSettings(system, system.robots[index], path)


def check_flags(model: type[M], values: Mapping[str, Any], flags: Mapping[str, str] | None = None) -> M:
    """`model` built from flag values, checked by its own field definitions; SystemFileError whose lines name
    the flag (`--kappa: must be > 1, got 0.5`): `flags` maps a field's dotted path to its flag where the
    flag is not --<field-with-dashes>."""
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        lines = []
        for error in exc.errors():
            dotted = ".".join(str(p) for p in error["loc"])
            flag = (flags or {}).get(dotted) or "--" + str(error["loc"][-1]).replace("_", "-")
            lines.append(flag + problem_line(error).removeprefix(_path_of(error)))
        raise SystemFileError(lines) from None


def _path_of(error: Any) -> str:
    line = problem_line({**error, "msg": "", "type": "missing"})  # "<path>: required"
    return line.removesuffix(": required")
