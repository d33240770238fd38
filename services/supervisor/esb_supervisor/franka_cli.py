"""The Franka commands of `esb`: `esb franka-sim` (the simulation server on loopback) and `esb robot recover`
(libfranka's error recovery, through the driver)."""

from __future__ import annotations

import argparse
import signal
import subprocess

from esb_runtime import client, topics
from esb_runtime.commands import CliError
from esb_supervisor import franka_sim_command as sim_command
from esb_supervisor.system_cli import common_options, session_for


def _franka_sim(args: argparse.Namespace) -> int:
    try:
        command = sim_command.command(args.host, args.enforce_motion_limits, args.enforce_comm_constraints, args.python)
    except sim_command.FrankaSimError as exc:
        raise CliError(str(exc)) from None
    print(
        f"esb franka-sim: serving the FR3 on {args.host}; the driver: esb up --model fr3 --driver franka "
        f"--robot-ip {args.host}; Ctrl-C stops it",
        flush=True,
    )
    with subprocess.Popen(command, stdin=subprocess.DEVNULL) as server:
        # SIGTERM as Ctrl-C: the server goes with this command, not left behind serving the FCI's ports
        signal.signal(signal.SIGTERM, lambda *_: _interrupt())
        try:
            return server.wait()
        except KeyboardInterrupt:
            server.terminate()
            server.wait(20)
            return 130


def _interrupt() -> None:
    raise KeyboardInterrupt


DRIVER = topics.FRANKA_SERVICE
DRIVER_WAIT_S = 3.0  # [s] for the driver's token, before the request: no driver is a quick one-line error
RECOVER_TIMEOUT_S = 30.0  # [s] libfranka's automatic error recovery can take seconds


def _recover(args: argparse.Namespace) -> int:
    with session_for(args) as session:
        if client.wait_alive(session, args.robot, {DRIVER}, timeout=DRIVER_WAIT_S):
            raise CliError(
                f"no FR3 driver is alive for robot {args.robot!r} ({topics.liveliness_key(DRIVER, args.robot)} not "
                f"seen in {DRIVER_WAIT_S:g} s): start it with `esb up --model fr3 --driver franka`, or give --robot "
                "and --connect of the running system"
            )
        result = client.command(session, topics.simulator_request_key(args.robot), "recover", timeout=RECOVER_TIMEOUT_S)
    recovered = result.get("recovered", "") if isinstance(result, dict) else ""
    print(f"recovered from: {recovered}" if recovered else "no fault to recover from")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    sim = subparsers.add_parser(
        "franka-sim",
        help="serve a simulated Franka FR3 (franka-sim) on loopback, for esb up --driver franka",
        description="franka-sim, a simulation server speaking the FR3's network protocol, with esb-stack's FR3 "
        f"model, on a loopback address (installed by {sim_command.SETUP_HINT})",
    )
    sim.add_argument("--host", default="127.0.0.1", help="loopback address to serve on (default %(default)s)")
    sim.add_argument("--enforce-motion-limits", action="store_true", help="abort a motion that breaks a limit")
    sim.add_argument(
        "--enforce-comm-constraints", action="store_true", help="abort a motion after 20 lost commands (a reflex)"
    )
    sim.add_argument(
        "--python",
        metavar="PATH",
        help="franka-sim's interpreter (default: the checkout's .venv-franka-sim/bin/python, made by "
        f"{sim_command.SETUP_HINT})",
    )
    sim.set_defaults(func=_franka_sim)
    robot = subparsers.add_parser("robot", help="the real robot's driver (esb_franka): recover")
    robot_sub = robot.add_subparsers(dest="robot_command", metavar="COMMAND", required=True)
    recover = robot_sub.add_parser(
        "recover",
        parents=[common_options()],  # --config, --robot (default: the system file's robot), --connect
        help="run libfranka's error recovery after a reflex; the next good command runs the robot again",
    )
    recover.set_defaults(func=_recover)
