"""The system side of `esb`: router, up, stack, task, sim and scenario commands (the tools: esb_tools)."""

from __future__ import annotations

import argparse
import contextlib
import json
from pathlib import Path
from typing import Any

import yaml

from esb_config.models import MAX_LINK_DELAY_MS
from esb_core.tasks.spec import TaskSpecError, check_spec_text
from esb_robots import scenario
from esb_runtime import client, topics
from esb_runtime.commands import (
    STACK_GROUP,
    TASK_GROUP,
    CliError,
    add_command,
    command_group,
    common_options,
    session_for,
    settings,
)
from esb_runtime.session import parse_endpoints
from esb_supervisor import launcher, router
from esb_supervisor.player import ScenarioPlayer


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
    found = settings(args.config, args.robot)
    sc = load_scenario(args.file or found.robot.scenario or str(scenario.DEFAULT_SCENARIO))
    with session_for(args) as session:
        until = args.until if args.until is not None else found.system.run.until
        player = ScenarioPlayer(session, args.robot, sc, until=until, ahead=args.ahead)
        token = None
        try:
            player.install_tasks()
            if args.ahead:
                player.schedule_timeline()
                # installed: a simulator waiting for the scenario may start (docker/healthcheck.py --first-start)
                token = session.liveliness().declare_token(topics.liveliness_key(topics.SCENARIO_TOKEN, args.robot))
            with contextlib.suppress(KeyboardInterrupt):
                player.run()
        finally:
            if token is not None:
                token.undeclare()
            player.close()
    if player.rejected:
        raise CliError(f"{len(player.rejected)} stack change(s) rejected by the controller (see above)")
    return 0


def _router(args: argparse.Namespace) -> int:
    found = settings(args.config, args.robot)
    system = found.system
    config = router.router_config(parse_endpoints(args.listen), parse_endpoints(args.connect) or [], system)
    priority = router.router_priority(system, found.from_file)
    return router.run_router(config, args.robot, args.name, priority, args.link_delay_ms)


def _delay_ms(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 <= value <= MAX_LINK_DELAY_MS:
        raise argparse.ArgumentTypeError(f"a delay of 0 to {MAX_LINK_DELAY_MS:g} ms, got {text!r}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    command = add_command

    def group(name: str, help: str) -> Any:
        return command_group(subparsers, name, help)

    p = command(subparsers, "router", _router, "run the Zenoh router (a zenoh-python session in router mode)")
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint(s) to listen on (default: the $ESB_ZENOH_CONFIG file's, or {router.DEFAULT_LISTEN})",
    )
    p.add_argument(
        "--name",
        default="router",
        help="its service name, in its liveliness token and status (default: %(default)s; esb up names each "
        "host's router router-<host>)",
    )
    p.add_argument(
        "--link-delay-ms",
        type=_delay_ms,
        default=0.0,
        metavar="MS",
        help="the routers it connects to are this far away: every chunk delayed MS each way by a relay in this "
        "process (hosts[].link_delay_ms; default: none)",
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

    stack = group(*STACK_GROUP)
    command(stack, "show", lambda a: _controller(a, "stack.show"), "print the active stack")
    p = command(
        stack,
        "set",
        lambda a: _controller(a, "stack.set", a.stack),
        'set the stack, e.g. "p1 < z3 < v" (highest priority first) or "empty"',
    )
    p.add_argument("stack")

    task = group(*TASK_GROUP)
    command(task, "list", lambda a: _controller(a, "task.list"), "list the defined tasks")
    p = command(task, "add", _task_add, "add task(s) from a YAML/JSON file or --json")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("file", nargs="?", help="file with one task spec or a list of them")
    source.add_argument("--json", help='a task spec, e.g. \'{"name": "p3", "type": "position", ...}\'')
    p = command(task, "remove", lambda a: _controller(a, "task.remove", a.name), "remove a task by name")
    p.add_argument("name")

    sim = group("sim", "commands to the simulator")
    for name, help in (
        ("rearm", "release the hold an operator asked for (esb sim hold)"),
        ("hold", "hold the current position until esb sim rearm"),
    ):
        command(sim, name, _simulator, help).set_defaults(sim_command=name)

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
    p.add_argument(
        "--until",
        type=float,
        metavar="S",
        help="stop at this simulation time (default: the system file's run.until, else the scenario file's)",
    )
    p.add_argument(
        "--ahead",
        action="store_true",
        help="send the whole timeline at once, each stack change with its time (as esb up does: in lockstep, "
        "bit for bit repeatable), then declare esb/<robot>/alive/scenario while playing; default: each change "
        "sent when simulation time passes it",
    )
