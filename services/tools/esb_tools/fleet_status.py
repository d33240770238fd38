"""`esb fleet status [--json]`: every robot of the system file at once: where it runs, what it is, what it does.

For each robot (robots[] of --config, else $ESB_CONFIG): its host (and its controller's, when elsewhere), model
and driver from the file; from the running system its mode (RobotStatus), the controller's stack, the cycle
figures the simulator and controller report in their ServiceStatus (cycles, deadline misses, lateness, solve
times) and the watchdog's holds; which of its services are alive. One Zenoh session, the robots read one after
the other (about 1.2 s each: ServiceStatus comes twice a second)."""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

import zenoh

from esb_config.load import CONFIG_ENV, SystemFileError, load
from esb_config.models import Robot, System
from esb_config.resolve import resolve
from esb_config.service import add_config_argument
from esb_runtime import topics
from esb_runtime.client import alive_services, latest_samples
from esb_runtime.commands import CliError, add_command, command_group, common_options, session_for
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.robot_status import mode_of
from esb_tools.status import SAMPLE_WINDOW_S, decode_sample

SIMULATOR_FIGURES = ("cycles", "deadline_misses", "lateness_ms_max", "holds")
CONTROLLER_FIGURES = ("cycles", "hold_cycles", "solve_us_p50", "solve_us_p99", "qp_failures")


def robot_report(session: zenoh.Session, robot: Robot, system: System) -> dict[str, Any]:
    """One robot's row: the file's facts and what the running system says (None where nothing came)."""
    name = str(robot.name)
    keys = {
        "simulator": topics.service_status_key("simulator", name),
        "controller": topics.service_status_key("controller", name),
        "robot": topics.ROBOT_STATUS.key(name),
        "state": topics.JOINT_STATE.key(name),
        "ctrl": topics.CONTROLLER_STATUS.key(name),
    }
    samples = latest_samples(session, list(keys.values()), SAMPLE_WINDOW_S)
    got = {k: samples.get(key) for k, key in keys.items()}
    sim = decode_sample(topics.SERVICE_STATUS, got["simulator"])
    ctl = decode_sample(topics.SERVICE_STATUS, got["controller"])
    status = decode_sample(topics.ROBOT_STATUS, got["robot"])
    state = decode_sample(topics.JOINT_STATE, got["state"])
    ctrl = decode_sample(topics.CONTROLLER_STATUS, got["ctrl"])
    mode = mode_of(status.mode) if status is not None else None

    def figures(msg: pb.ServiceStatus | None, names: tuple[str, ...]) -> dict[str, float]:
        return {} if msg is None else {n: msg.counters[n] for n in names if n in msg.counters}

    return {
        "robot": name,
        "host": robot.host,
        "controller_host": robot.controller_host or robot.host,
        "model": robot.model,
        "driver": robot.driver,
        "alive": sorted(alive_services(session, name, timeout=0.5)),
        "mode": mode.value if mode is not None else None,
        "holding": None if state is None else bool(state.holding),
        "hold_reason": status.hold_reason if status is not None and state is not None and state.holding else "",
        "stack": None if ctrl is None else (ctrl.stack or "empty"),
        "sim_time_s": None if state is None else round(state.header.stamp, 3),
        "simulator": figures(sim, SIMULATOR_FIGURES),
        "controller": figures(ctl, CONTROLLER_FIGURES),
    }


def _line(row: dict[str, Any]) -> str:
    where = (
        row["host"] if row["controller_host"] == row["host"] else f"{row['host']} (controller {row['controller_host']})"
    )
    if not row["alive"]:
        return f"{row['robot']:<10} {where}  {row['model']} ({row['driver']})  not running"
    hold = "holding" + (f" ({row['hold_reason']})" if row["hold_reason"] else "") if row["holding"] else "running"
    sim, ctl = row["simulator"], row["controller"]
    cycle = "  ".join(
        f"{label} {fig[key]:g}"
        for label, fig, key in (
            ("cycles", sim, "cycles"),
            ("missed", sim, "deadline_misses"),
            ("late max ms", sim, "lateness_ms_max"),
            ("holds", sim, "holds"),
            ("solve p99 us", ctl, "solve_us_p99"),
        )
        if key in fig
    )
    return (
        f"{row['robot']:<10} {where}  {row['model']} ({row['driver']})  mode {row['mode'] or '?'}  {hold}  "
        f"t={row['sim_time_s']} s  stack {row['stack']!r}\n    {cycle or '(no cycle figures yet)'}  "
        f"alive: {', '.join(row['alive'])}"
    )


def _fleet_status(args: argparse.Namespace) -> int:
    system = _system(args.config)
    with session_for(_any_robot(args, system)) as session:
        rows = [robot_report(session, robot, system) for robot in system.robots]
    if args.json:
        print(json.dumps({"hosts": [h.name for h in system.hosts], "robots": rows}, indent=2))
    else:
        print(f"{len(rows)} robot(s) on {len(system.hosts)} host(s): {', '.join(h.name for h in system.hosts)}")
        for row in rows:
            print(_line(row))
    return 0


def _system(path: str | None) -> System:
    """The resolved system of --config, else $ESB_CONFIG, else the built-in default; CliError for a bad file."""
    path = path or os.environ.get(CONFIG_ENV) or None
    try:
        return resolve(load(path) if path else System())
    except SystemFileError as exc:
        raise CliError(f"{len(exc.problems)} problem(s) in the system file:\n{exc}") from None


def _any_robot(args: argparse.Namespace, system: System) -> argparse.Namespace:
    """session_for's arguments: the network is the system's, whichever robot (the first) is named."""
    return argparse.Namespace(config=args.config, robot=str(system.robots[0].name), connect=args.connect)


def register(subparsers: argparse._SubParsersAction) -> None:
    fleet = command_group(subparsers, "fleet", "every robot of the system at once")
    options = common_options(robot_default=None)  # its --robot unused: every robot's
    add_config_argument(options)
    p = add_command(
        fleet, "status", _fleet_status, "each robot: host, model, driver, mode, stack, cycles, holds", options
    )
    p.add_argument("--json", action="store_true", help="one JSON object: hosts and a row per robot")
