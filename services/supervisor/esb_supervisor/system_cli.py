"""The system side of `esb`: router, up, stack, task, sim, status, topic and scenario commands."""

from __future__ import annotations

import argparse
import contextlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml
import zenoh

from esb_config.load import SystemFileError
from esb_config.service import ServiceSettings, add_config_argument, settings_named
from esb_core.tasks.spec import TaskSpecError, check_spec_text
from esb_runtime import topics
from esb_runtime.session import open_session, parse_endpoints, session_config
from esb_supervisor import client, launcher, router, scenario, stack_analyze, status, task_types, topic_tools
from esb_supervisor.cli import CliError
from esb_supervisor.player import ScenarioPlayer


def _settings(path: str | None = None) -> ServiceSettings:
    """The system the `esb` commands talk to: --config, else $ESB_CONFIG, else the built-in default."""
    try:
        return settings_named(path, None)
    except SystemFileError as exc:
        raise CliError(f"{len(exc.problems)} problem(s) in the system file:\n{exc}") from None


def _default_robot() -> str:
    """The robot of $ESB_CONFIG's system (else the default's, iiwa); a bad file is reported when used."""
    try:
        return str(settings_named(None, None).robot.name)
    except SystemFileError:
        return topics.DEFAULT_ROBOT


def common_options(robot_default: str | None = "") -> argparse.ArgumentParser:
    """--config, --robot and --connect; `robot_default` "" is the system file's robot (_default_robot), None
    leaves it to the command (`esb up` takes its system's)."""
    parent = argparse.ArgumentParser(add_help=False)
    if robot_default == "":
        add_config_argument(parent)
    parent.add_argument(
        "--robot",
        default=_default_robot() if robot_default == "" else robot_default,
        help="robot name in the keys esb/<robot>/... (default: the system file's robot, %(default)s)",
    )
    parent.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="endpoint(s) to connect to (default: the system file's network.router, tcp/127.0.0.1:7447)",
    )
    return parent


@contextlib.contextmanager
def session_for(args: argparse.Namespace) -> Iterator[zenoh.Session]:
    """A session of the one connection helper: --connect over the system file's network section."""
    config = session_config(args, _settings(getattr(args, "config", None)).system.network)
    try:
        session = open_session(config)
    except zenoh.ZError as exc:
        raise CliError(
            f"cannot open a Zenoh session (connect {', '.join(config.connect)}): {client.zenoh_reason(exc)}"
        ) from exc
    with session:
        yield session


def _show(result: Any) -> None:
    if result is not None:
        print(result if isinstance(result, str) else json.dumps(result, indent=2))


def _controller(args: argparse.Namespace, command: str, argument: str = "") -> int:
    with session_for(args) as session:
        _show(client.command(session, topics.controller_request_key(args.robot), command, argument))
    return 0


def _simulator(args: argparse.Namespace) -> int:
    with session_for(args) as session:
        _show(client.command(session, topics.simulator_request_key(args.robot), args.sim_command))
    return 0


def _task_specs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Specs from --json or a YAML/JSON file holding one spec or a list of them."""
    if args.json is not None:
        source, text = "--json", args.json
    else:
        source = args.file
        try:
            text = Path(args.file).read_text()
        except OSError as exc:
            raise CliError(f"{args.file}: cannot read: {exc.strerror}") from exc
    try:
        check_spec_text(text, source)  # before the parser, which recurses once per level of nesting
    except TaskSpecError as exc:
        raise CliError(str(exc)) from exc
    try:
        data = yaml.safe_load(text)  # YAML is a superset of JSON
    except yaml.YAMLError as exc:
        raise CliError(f"{source}: not valid YAML/JSON: {' '.join(str(exc).split())}") from exc
    try:
        if not isinstance(data, list):
            return [scenario.validate_task_spec(data, source)]
        return [scenario.validate_task_spec(s, source, i) for i, s in enumerate(data)]
    except scenario.ScenarioError as exc:
        raise CliError(str(exc)) from exc


def _task_add(args: argparse.Namespace) -> int:
    specs = _task_specs(args)
    with session_for(args) as session:
        for spec in specs:
            client.command(session, topics.controller_request_key(args.robot), "task.add", json.dumps(spec))
            print(f"added task {spec['name']!r} ({spec['type']})")
    return 0


def _status(args: argparse.Namespace) -> int:
    with session_for(args) as session:
        lines, alive = status.report(session, args.robot)
    print("\n".join(lines))
    if not alive:
        raise CliError(f"no service alive on {topics.liveliness_key('**', args.robot)}: is `esb up` running?")
    return 0


def _topic_list(args: argparse.Namespace) -> int:
    live = None
    if not args.no_live:
        with session_for(args) as session:
            live = topic_tools.live_keys(session, args.robot, args.wait)
    print(topic_tools.format_table(topic_tools.table(args.robot, live)))
    return 0


def _topic_echo(args: argparse.Namespace) -> int:
    topic, key = topic_tools.resolve(args.key, args.robot)
    with session_for(args) as session, contextlib.suppress(KeyboardInterrupt):
        topic_tools.echo(session, topic, key, args.n, args.timeout)
    return 0


def _topic_hz(args: argparse.Namespace) -> int:
    _, key = topic_tools.resolve(args.key, args.robot)
    with session_for(args) as session, contextlib.suppress(KeyboardInterrupt):
        topic_tools.hz(session, key, args.window, args.n)
    return 0


def load_scenario(path: str) -> scenario.Scenario:
    try:
        return scenario.load(path)
    except scenario.ScenarioError as exc:
        raise CliError(str(exc)) from exc


def _scenario_check(args: argparse.Namespace) -> int:
    sc = load_scenario(args.file)
    print(
        f"{sc.path}: ok: scenario {sc.name!r}, {len(sc.tasks)} task(s) + {len(sc.safety)} safety, "
        f"{len(sc.timeline)} stack change(s), until {sc.until:g} s"
    )
    for change in sc.timeline:
        print(f"  {change.time:7.2f} s  {change.stack}")
    return 0


def _scenario_run(args: argparse.Namespace) -> int:
    found = _settings(args.config)
    sc = load_scenario(args.file or found.robot.scenario or str(scenario.DEFAULT_SCENARIO))
    with session_for(args) as session:
        player = ScenarioPlayer(session, args.robot, sc, until=args.until)
        try:
            player.install_tasks()
            with contextlib.suppress(KeyboardInterrupt):
                player.run()
        finally:
            player.close()
    if player.rejected:
        raise CliError(f"{len(player.rejected)} stack change(s) rejected by the controller (see above)")
    return 0


def _router(args: argparse.Namespace) -> int:
    system = _settings(args.config).system
    config = router.router_config(parse_endpoints(args.listen), parse_endpoints(args.connect) or [], system)
    return router.run_router(config, args.robot)


def register(subparsers: argparse._SubParsersAction) -> None:
    common = common_options()

    def command(
        parent: Any, name: str, func: Any, help: str, options: argparse.ArgumentParser | None = None, **kw: Any
    ) -> argparse.ArgumentParser:
        parser = parent.add_parser(name, parents=[options or common], help=help, description=help, **kw)
        parser.set_defaults(func=func)
        return parser

    def group(name: str, help: str) -> Any:
        parser = subparsers.add_parser(name, help=help, description=help)
        parser.set_defaults(func=lambda _a: parser.print_help() or 2)
        return parser.add_subparsers(metavar="COMMAND")

    p = command(subparsers, "router", _router, "run the Zenoh router (a zenoh-python session in router mode)")
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint(s) to listen on (default: the $ESB_ZENOH_CONFIG file's, or {router.DEFAULT_LISTEN})",
    )

    launcher.register(
        command(
            subparsers,
            "up",
            launcher.run_up,
            "start the whole system and play a scenario (default: the arm's own, for the iiwa 7 the paper's "
            "experiment)",
            common_options(robot_default=None),  # its own --robot action: the default follows --model
        )
    )

    stack = group("stack", "show or set the controller's task stack")
    command(stack, "show", lambda a: _controller(a, "stack.show"), "print the active stack")
    p = command(
        stack,
        "set",
        lambda a: _controller(a, "stack.set", a.stack),
        'set the stack, e.g. "p1 < z3 < v" (highest priority first) or "empty"',
    )
    p.add_argument("stack")
    stack_analyze.register(stack, common)

    task = group("task", "list, add or remove the controller's tasks")
    command(task, "list", lambda a: _controller(a, "task.list"), "list the defined tasks")
    p = command(task, "add", _task_add, "add task(s) from a YAML/JSON file or --json")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("file", nargs="?", help="file with one task spec or a list of them")
    source.add_argument("--json", help='a task spec, e.g. \'{"name": "p3", "type": "position", ...}\'')
    p = command(task, "remove", lambda a: _controller(a, "task.remove", a.name), "remove a task by name")
    p.add_argument("name")
    task_types.register(
        task.add_parser(
            "types",
            help="the task and limit types there are, with their parameters",
            description="the task and limit types there are (with $ESB_TASK_MODULES'), with their parameters",
        )
    )

    sim = group("sim", "commands to the simulator")
    for name, help in (
        ("rearm", "release the hold an operator asked for (esb sim hold)"),
        ("hold", "hold the current position until esb sim rearm"),
    ):
        command(sim, name, _simulator, help).set_defaults(sim_command=name)

    command(subparsers, "status", _status, "services alive, their status and cycle statistics")

    topic = group("topic", "inspect the Zenoh topics")
    p = command(topic, "list", _topic_list, "the topic table, and which keys are live")
    p.add_argument("--wait", type=float, default=1.0, metavar="S", help="how long to listen for live keys")
    p.add_argument("--no-live", action="store_true", help="only print the table, do not listen")
    p = command(topic, "echo", _topic_echo, "print decoded messages as JSON lines")
    p.add_argument("key", help="topic name (joint_state), key suffix (status/vision) or full key")
    p.add_argument("-n", type=int, metavar="N", help="stop after N messages")
    p.add_argument("--timeout", type=float, metavar="S", help="fail when no message comes for S seconds")
    p = command(topic, "hz", _topic_hz, "receive rate and period statistics")
    p.add_argument("key", help="topic name, key suffix or full key")
    p.add_argument("--window", type=float, default=1.0, metavar="S", help="report every S seconds")
    p.add_argument("-n", type=int, metavar="N", help="stop after N reports")

    sc = group("scenario", "check or play scenario files")
    p = command(sc, "check", _scenario_check, "parse and validate a scenario file")
    p.add_argument("file", help="scenario file (YAML or TOML) or a shipped name (paper, paper_short)")
    p = command(sc, "run", _scenario_run, "play a scenario against the running system")
    p.add_argument(
        "file",
        nargs="?",
        help="scenario file (YAML or TOML) or a shipped name (paper, paper_short); default: the system file's "
        "robots[0].scenario",
    )
    p.add_argument("--until", type=float, metavar="S", help="stop at this simulation time (default: the file's)")
