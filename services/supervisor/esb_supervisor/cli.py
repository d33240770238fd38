"""The `esb` command. Each feature area registers its own subcommands (see COMMAND_MODULES)."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from esb_runtime.commands import CliError, choose_robot

# module -> provides register(subparsers); each sets args.func(args) -> int exit code.
# The supervisor's (launching and operating a system) and the tools' (logs, reproduce, analysis, topics):
# the `esb` command is the one place that lists the tools, which import nothing of the supervisor's.
COMMAND_MODULES = (
    "esb_tools.reproduce.cli",
    "esb_supervisor.system_cli",
    "esb_supervisor.obstacle_cli",
    "esb_tools.live_cli",
    "esb_tools.fleet_status",
    "esb_tools.stack_analyze_cli",
    "esb_tools.task_types",
    "esb_tools.logs.cli",
    "esb_tools.models_cli",
    "esb_tools.config_cli",
    "esb_supervisor.franka_cli",
    "esb_inprocess.sweep",
)


FULL_INSTALL = 'pip install "esb-stack[all]"'  # the extras `esb` needs beyond the core (docs/install.md)


def _missing_dependency(exc: ModuleNotFoundError) -> str | None:
    """The third-party module an import failed on (zenoh, mujoco, ...), or None when it is one of ours: a
    core-only install (`pip install esb-stack`, no extras) lacks what the commands import."""
    top = (exc.name or "").partition(".")[0]
    return top if top and not top.startswith("esb_") else None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="esb", description="esb-stack: extended set-based task control")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue  # feature not built yet
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        return _run(argv)
    except ModuleNotFoundError as exc:
        missing = _missing_dependency(exc)
        if missing is None:
            raise
        print(
            f"esb: the esb command needs esb-stack's extras (no module named {missing!r}): {FULL_INSTALL}",
            file=sys.stderr,
        )
        return 2


def _run(argv: list[str] | None) -> int:
    words = sys.argv[1:] if argv is None else argv
    if words[:1] == ["record"]:  # the recorder's own command line, passed on as it is
        from esb_tools.logs.cli import run_recorder

        return run_recorder(words[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        choose_robot(args)
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f"esb: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `esb topic echo ... | head`: the reader left, not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
