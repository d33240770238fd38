"""`esb config show [-f FILE] [--json]` and `esb config check FILE`: the system file (esb_config)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

import yaml

from esb_config.load import CONFIG_ENV, SystemFileError, load
from esb_config.models import System
from esb_config.resolve import resolve
from esb_runtime.commands import CliError


def system_from(path: str | None) -> System:
    """The resolved system of `path` (None: $ESB_CONFIG, else the built-in default, as `esb up`); CliError
    listing every problem, one line each."""
    path = path or os.environ.get(CONFIG_ENV) or None
    try:
        return resolve(System() if path is None else load(path))
    except SystemFileError as exc:
        raise CliError(f"{len(exc.problems)} problem(s) in the system file:\n{exc}") from None


def _show(args: argparse.Namespace) -> int:
    data = system_from(args.file).model_dump(mode="json")
    print(json.dumps(data, indent=2) if args.json else yaml.safe_dump(data, sort_keys=False).rstrip())
    return 0


def _check(args: argparse.Namespace) -> int:
    try:
        system = resolve(load(args.file))
    except SystemFileError as exc:
        for line in str(exc).splitlines():
            print(line, file=sys.stderr)
        return 1
    robots = ", ".join(f"{r.name} ({r.model}, {r.driver}, on {r.host})" for r in system.robots)
    print(f"{args.file}: ok: {len(system.robots)} robot(s): {robots}; router {system.network.router}")
    return 0


def register(subparsers: Any) -> None:
    config = subparsers.add_parser("config", help="show or check a system file", description=__doc__)
    config.set_defaults(func=lambda _a: config.print_help() or 2)
    sub = config.add_subparsers(metavar="COMMAND")
    show = sub.add_parser(
        "show",
        help="print the resolved system with every default filled in",
        description="print the resolved system with every default filled in (no -f: $ESB_CONFIG, else the "
        "built-in default: what `esb up` runs without a file)",
    )
    show.add_argument("-f", "--file", metavar="FILE", help="system file (YAML or JSON)")
    show.add_argument("--json", action="store_true", help="JSON instead of YAML")
    show.set_defaults(func=_show)
    check = sub.add_parser("check", help="validate a system file: one line per problem, with its path; exit 1 if any")
    check.add_argument("file", metavar="FILE", help="system file (YAML or JSON)")
    check.set_defaults(func=_check)
