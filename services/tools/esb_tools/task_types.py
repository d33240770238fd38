"""`esb task types [--json]`: the registered task and limit types (the shipped ones and those of
$ESB_TASK_MODULES) with their parameters, read from the types' declared fields (esb_core.tasks.fields)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from typing import Any

import numpy as np

from esb_core.limits.base import LIMIT_TYPES
from esb_core.tasks.base import TASK_TYPES, TaskKind
from esb_core.tasks.fields import Names, spec_fields
from esb_core.tasks.spec import TaskSpecError, TypeRegistry
from esb_core.tasks.trajectory import Trajectory
from esb_runtime.commands import TASK_GROUP, command_group

_KIND_NAMES = {float: "number", int: "integer", bool: "boolean", str: "string", np.ndarray: "list of numbers",
               Trajectory: "trajectory", Names: "list of names"}  # fmt: skip


def describe(registry: TypeRegistry[Any], what: str) -> list[dict[str, Any]]:
    """One entry per type: its name, what it is (task or limit; a task's kind), its docstring's first line and
    its parameters (key, value type, required or the default, doc, alternative keys)."""
    out = []
    for name in registry.names():
        cls = registry.get(name)
        assert cls is not None  # names() lists registered types only
        defaults = {f.name: f for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else {}
        params = []
        for f in spec_fields(cls) if dataclasses.is_dataclass(cls) else ():
            entry: dict[str, Any] = {"name": f.name, "type": _KIND_NAMES.get(f.kind, str(f.kind)), "doc": f.param.doc}
            if f.required:
                entry["required"] = True
            else:
                field = defaults[f.name]
                default = field.default_factory() if field.default_factory is not dataclasses.MISSING else field.default
                entry["default"] = f.dump(default) if default is not None else None
            if f.param.choices:
                entry["choices"] = list(f.param.choices)
            if f.param.also:
                entry["also"] = list(f.param.also)
            params.append(entry)
        kind = getattr(cls, "kind", None)
        doc = (cls.__doc__ or "").strip().split("\n\n")[0]
        out.append({
            "type": name,
            "what": what if not isinstance(kind, TaskKind) else f"{what} ({kind.value} by default)",
            "module": cls.__module__,
            "doc": " ".join(doc.split()),
            "parameters": params,
        })  # fmt: skip
    return out


def run(args: argparse.Namespace) -> int:
    """Print every type, as text or (--json) as one JSON object {tasks: [...], limits: [...]}."""
    try:
        types = {"tasks": describe(TASK_TYPES, "task"), "limits": describe(LIMIT_TYPES, "limit")}
    except TaskSpecError as exc:  # an $ESB_TASK_MODULES module that does not import
        print(f"esb task types: {exc}")
        return 2
    if args.json:
        print(json.dumps(types, indent=2))
        return 0
    for entries in types.values():
        for t in entries:
            print(f"{t['type']}: {t['what']}, {t['module']}")
            if t["doc"]:
                print(f"  {t['doc']}")
            for p in t["parameters"]:
                given = "required" if p.get("required") else f"default {json.dumps(p['default'])}"
                keys = " or ".join([p["name"], *p.get("also", [])])
                choices = f", one of {', '.join(p['choices'])}" if p.get("choices") else ""
                print(f"  {keys} ({p['type']}{choices}, {given}): {p['doc']}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """`esb task types`, in the `esb task` group the supervisor's `task list|add|remove` are in."""
    parser = command_group(subparsers, *TASK_GROUP).add_parser(
        "types",
        help="the task and limit types there are, with their parameters",
        description="the task and limit types there are (with $ESB_TASK_MODULES'), with their parameters",
    )
    parser.add_argument("--json", action="store_true", help="print the types as JSON")
    parser.set_defaults(func=run)
