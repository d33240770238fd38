"""`esb status` and `esb topic list|echo|hz`: a running system's services and topics, seen from outside."""

from __future__ import annotations

import argparse
import contextlib

from esb_runtime import topics
from esb_runtime.commands import CliError, add_command, command_group, session_for
from esb_tools import status, topic_tools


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


def register(subparsers: argparse._SubParsersAction) -> None:
    add_command(subparsers, "status", _status, "services alive, their status and cycle statistics")

    topic = command_group(subparsers, "topic", "inspect the Zenoh topics")
    p = add_command(topic, "list", _topic_list, "the topic table, and which keys are live")
    p.add_argument("--wait", type=float, default=1.0, metavar="S", help="how long to listen for live keys")
    p.add_argument("--no-live", action="store_true", help="only print the table, do not listen")
    p = add_command(topic, "echo", _topic_echo, "print decoded messages as JSON lines")
    p.add_argument("key", help="topic name (joint_state), key suffix (status/vision) or full key")
    p.add_argument("-n", type=int, metavar="N", help="stop after N messages")
    p.add_argument("--timeout", type=float, metavar="S", help="fail when no message comes for S seconds")
    p = add_command(topic, "hz", _topic_hz, "receive rate and period statistics")
    p.add_argument("key", help="topic name, key suffix or full key")
    p.add_argument("--window", type=float, default=1.0, metavar="S", help="report every S seconds")
    p.add_argument("-n", type=int, metavar="N", help="stop after N reports")
