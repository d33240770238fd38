"""The `esb stack analyze` command's arguments (esb_tools.stack_analyze runs it). Apart, so that building the
`esb` parser does not load the controller, OSQP and scipy (about a second on this machine) for every command."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import get_args

from esb_config.models import ControllerSettings
from esb_runtime.commands import STACK_GROUP, add_command, command_group

CONTROLLERS = get_args(ControllerSettings.model_fields["kind"].annotation)  # esb, hqp


def _run(args: argparse.Namespace) -> int:
    from esb_tools.stack_analyze import run

    return run(args)


def register(subparsers: argparse._SubParsersAction) -> None:
    """`esb stack analyze`, in the `esb stack` group the supervisor's `stack show|set` are in."""
    text = "which tasks of a stack conflict and which yield: Table I, Prop. 6, the slacks of its QP solved once"
    p = add_command(command_group(subparsers, *STACK_GROUP), "analyze", _run, text)
    p.add_argument("stack", nargs="?", help='stack, e.g. "p1 < p2 < v" (default: the active one)')
    p.add_argument("--q", metavar="Q1,...", help="joint values [rad] instead of the live robot's (tasks: --scenario)")
    p.add_argument("--log", type=Path, metavar="FILE", help="take the configuration from a recording, at --at T")
    p.add_argument("--at", type=float, metavar="T", help="simulation time [s] (with --log; with --q the task time)")
    p.add_argument("--scenario", metavar="FILE", help="the tasks (default: the log's attachment, or paper.yaml)")
    p.add_argument(
        "--controller",
        choices=CONTROLLERS,
        help="esb or hqp (default: the one that ran, or esb)",
    )
    p.add_argument(
        "--delta-tol",
        type=float,
        help="slack above which a task counts as yielding (default: esb_core.stack_analysis.DELTA_TOL)",
    )
    p.add_argument("--json", action="store_true", help="the analysis as JSON")
