"""What every `esb` command shares, the supervisor's and the tools' alike: the one-line user error, the system
the command talks to, the --config/--robot/--connect options, a session of the one connection helper, and the
command groups (`esb stack ...`) that more than one package adds subcommands to.

Imports nothing beyond the standard library at module level: `esb` (esb_supervisor.cli) imports CliError before it
can tell a user that an extra is missing (a core-only install has no zenoh, pydantic or mujoco)."""

from __future__ import annotations

import argparse
import contextlib
import weakref
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import zenoh

    from esb_config.service import ServiceSettings


class CliError(Exception):
    """A user error: printed as one line, exit code 2, no traceback."""


def settings(path: str | None = None, robot: str | None = None) -> ServiceSettings:
    """The system the `esb` commands talk to: --config, else $ESB_CONFIG, else the built-in default; and its
    robot `robot` (None: its only one)."""
    from esb_config.load import SystemFileError
    from esb_config.service import settings_named

    try:
        return settings_named(path, robot)
    except SystemFileError as exc:
        raise CliError(f"{len(exc.problems)} problem(s) in the system file:\n{exc}") from None


class DefaultRobot(str):
    """--robot's value when not given: the system file's robot, settled by choose_robot() once --config is known
    (several robots and none given: an error naming them)."""


def robot_names(path: str | None) -> list[str] | None:
    """The robots of the system in `path` (None: $ESB_CONFIG, else the built-in default); None for a bad file
    (reported when the command reads it)."""
    import os

    from esb_config.load import CONFIG_ENV, SystemFileError, load
    from esb_config.models import System
    from esb_config.resolve import resolve

    path = path or os.environ.get(CONFIG_ENV) or None
    try:
        system = resolve(load(path) if path else System())
    except SystemFileError:
        return None
    return [str(r.name) for r in system.robots]


def default_robot() -> str:
    """The robot of $ESB_CONFIG's system (else the default's, iiwa), as a DefaultRobot; with several robots their
    names (choose_robot refuses it); a bad file is reported when used."""
    from esb_runtime import topics

    names = robot_names(None)
    return DefaultRobot(topics.DEFAULT_ROBOT if names is None else ", ".join(names))


def choose_robot(args: argparse.Namespace) -> None:
    """Settle a --robot left out: the system file's (--config, else $ESB_CONFIG) only robot; CliError naming
    them when it has several. A --robot given, or a command without one, is left as it is."""
    robot = getattr(args, "robot", None)
    if not isinstance(robot, DefaultRobot):
        return
    names = robot_names(getattr(args, "config", None))
    if names is None:
        return
    if len(names) > 1:
        raise CliError(f"the system has {len(names)} robots ({', '.join(names)}): give --robot NAME")
    args.robot = names[0]


def common_options(robot_default: str | None = "") -> argparse.ArgumentParser:
    """--config, --robot and --connect; `robot_default` "" is the system file's robot (default_robot), None
    leaves it to the command (`esb up` takes its system's)."""
    from esb_config.service import add_config_argument

    parent = argparse.ArgumentParser(add_help=False)
    if robot_default == "":
        add_config_argument(parent)
    parent.add_argument(
        "--robot",
        default=default_robot() if robot_default == "" else robot_default,
        help="robot name in the keys esb/<robot>/... (default: the system file's robot, %(default)s)",
    )
    parent.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="endpoint(s) to connect to (default: the system file's network.router, tcp/127.0.0.1:7447)",
    )
    return parent


def zenoh_reason(exc: Exception) -> str:
    """The readable part of a zenoh error (without the Rust source locations and wrappers)."""
    text = str(exc)
    if (start := text.find('msg: "')) >= 0:
        text = text[start + 6 :]
    return text.split(" at /")[0].rstrip('"')


@contextlib.contextmanager
def session_for(args: argparse.Namespace) -> Iterator[zenoh.Session]:
    """A session of the one connection helper: --connect over the system file's network section."""
    import zenoh

    from esb_runtime.session import open_session, session_config

    config = session_config(args, settings(getattr(args, "config", None), getattr(args, "robot", None)).system.network)
    try:
        session = open_session(config)
    except zenoh.ZError as exc:
        raise CliError(
            f"cannot open a Zenoh session (connect {', '.join(config.connect)}): {zenoh_reason(exc)}"
        ) from exc
    with session:
        yield session


def add_command(
    parent: Any, name: str, func: Any, help: str, options: argparse.ArgumentParser | None = None, **kw: Any
) -> argparse.ArgumentParser:
    """A subcommand `name` of `parent` (the top level or a group) that runs `func(args) -> exit code`, with
    `options` (default: common_options()) as its shared options."""
    parser: argparse.ArgumentParser = parent.add_parser(
        name, parents=[options or common_options()], help=help, description=help, **kw
    )
    parser.set_defaults(func=func)
    return parser


# The groups the supervisor and the tools both add to (`esb stack set` / `analyze`, `esb task add` / `types`).
STACK_GROUP = ("stack", "show, set or analyze the controller's task stack")
TASK_GROUP = ("task", "list, add or remove the controller's tasks; the task types there are")
# The top-level subparsers -> its groups by name -> each group's subparsers. Weak keys, not id(subparsers): a
# parser built again after the first was freed may get the freed one's id, and found that parser's group, whose
# commands it then added a second time ("conflicting subparser: show", in a test calling main() repeatedly).
_GROUPS: weakref.WeakKeyDictionary[argparse._SubParsersAction, dict[str, Any]] = weakref.WeakKeyDictionary()


def command_group(subparsers: argparse._SubParsersAction, name: str, help: str) -> Any:
    """The subcommands of group `name` (`esb stack ...`), made on first use: the supervisor and the tools each add
    theirs to the same group (`stack set` and `stack analyze`)."""
    groups = _GROUPS.setdefault(subparsers, {})
    if name not in groups:
        parser = subparsers.add_parser(name, help=help, description=help)
        parser.set_defaults(func=lambda _a: parser.print_help() or 2)
        groups[name] = parser.add_subparsers(metavar="COMMAND")
    return groups[name]
