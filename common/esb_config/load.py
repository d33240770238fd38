"""Reading a system file: YAML (or JSON, a subset) into an esb_config.models.System, every problem as one line.

    load(path) -> System        a file
    parse(data) -> System       a mapping (what yaml.safe_load gives)
    override(system, changes)   the same System with dotted-path changes (`esb up` flags), checked again

Each problem reads `path: message, got X`, e.g. `robots[0].controller.weights.kappa: must be > 1, got -5`.
Nothing but SystemFileError leaves these functions for bad input.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from esb_config.models import System

CONFIG_ENV = "ESB_CONFIG"  # the system file a service reads its section from (docker; `esb up` passes --config)
PLAIN_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
GOT_CHARS = 60  # the longest value quoted in a problem line


class SystemFileError(ValueError):
    """A system description that cannot be used: `problems` holds one line per problem, each with its path."""

    def __init__(self, problems: list[str], source: str = "") -> None:
        self.problems = problems
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__("\n".join(prefix + p for p in problems))


def load(path: str | os.PathLike[str]) -> System:
    """The System a YAML or JSON file describes; SystemFileError for a missing, unreadable or invalid file."""
    source = str(path)
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise SystemFileError(["no such file"], source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SystemFileError([f"cannot read it ({exc})"], source) from None
    return parse_text(text, source)


def parse_text(text: str, source: str = "") -> System:
    """The System a YAML document describes (an empty document: the default system)."""
    try:
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise SystemFileError([f"not valid YAML{where}: {exc.problem or exc}"], source) from None
    except (yaml.YAMLError, ValueError, OverflowError, RecursionError) as exc:  # a bad date or number, deep nesting
        raise SystemFileError([f"not valid YAML: {_short(str(exc) or type(exc).__name__)}"], source) from None
    return parse({} if data is None else data, source)


def parse(data: object, source: str = "") -> System:
    """The System a mapping describes; SystemFileError with one line per problem."""
    if not isinstance(data, Mapping):
        raise SystemFileError(
            [f"(top): must be a mapping of sections (robots, network, ...), got {_got(data)}"], source
        )
    try:
        return System.model_validate(data)
    except ValidationError as exc:
        raise SystemFileError([line for e in exc.errors() for line in problem_line(e).split("\n")], source) from None
    except RecursionError:
        raise SystemFileError(["(top): nested too deeply"], source) from None


def override(system: System, changes: Mapping[str, Any]) -> System:
    """`system` with each dotted path (`run.lockstep`, `robots.0.mode`) set to its value, validated again."""
    data = system.model_dump(mode="python")
    for dotted, value in changes.items():
        node: Any = data
        *parents, last = dotted.split(".")
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node[key]
        node[int(last) if isinstance(node, list) else last] = value
    return parse(data)


def to_json(system: System) -> str:
    """The description as JSON (every field, defaults included), which load() reads back as the same System."""
    return system.model_dump_json(indent=2)


def problem_line(error: Mapping[str, Any]) -> str:
    """One pydantic error as `path: message, got X`."""
    path = _path(error.get("loc", ()))
    kind, ctx, value = error.get("type", ""), error.get("ctx") or {}, error.get("input")
    if kind == "extra_forbidden":
        return f"{path}: unknown key (a typo? `esb config show` lists every key)"
    if kind == "missing":
        return f"{path}: required"
    bounds = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}
    if kind in bounds:
        limit = next(iter(ctx.values()), "?")
        message = (
            f"must be {bounds[kind]} {limit:g}" if isinstance(limit, int | float) else f"must be {bounds[kind]} {limit}"
        )
    elif kind == "string_pattern_mismatch":
        message = f"must match {ctx.get('pattern', '?')}"
    elif kind == "literal_error":
        message = f"must be one of {ctx.get('expected', '?')}"
    elif kind == "value_error":
        message = str(ctx.get("error", error.get("msg", "")))
        return message if path == "(top)" else f"{path}: {message}"
    else:
        message = str(error.get("msg", "invalid")).replace("Input should", "must", 1)
    return f"{path}: {message}, got {_got(value)}"


def _path(loc: Any) -> str:
    """`robots[0].controller.kappa`; a key that is not a plain name is quoted, `network['a b']`."""
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        elif isinstance(part, str) and PLAIN_KEY.match(part):
            text += ("." if text else "") + part
        else:
            text += f"[{part!r}]"
    return text or "(top)"


def _got(value: object) -> str:
    return _short(repr(value))


def _short(text: str) -> str:
    return text if len(text) <= GOT_CHARS else text[: GOT_CHARS - 3] + "..."
