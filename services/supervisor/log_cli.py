"""`esb record` and `esb log info|plot|export|cat|recover`."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from esb_common import topics
from esb_supervisor.cli import CliError


def register(subparsers: argparse._SubParsersAction) -> None:
    rec = subparsers.add_parser("record", help="record every esb/** sample to an MCAP file")
    where = rec.add_mutually_exclusive_group()
    where.add_argument("--log", metavar="FILE.mcap", type=Path, help="file to write (must not exist)")
    where.add_argument("--dir", metavar="DIR", type=Path, help="directory for a time-stamped file (default: logs/)")
    rec.add_argument(
        "--robot", default=os.environ.get("ESB_ROBOT", topics.DEFAULT_ROBOT), help="robot name for the status keys"
    )
    rec.add_argument(
        "--connect",
        metavar="ENDPOINT",
        action="append",
        help="Zenoh endpoint to connect to (default: ESB_ZENOH_CONNECT or the local router)",
    )
    rec.add_argument(
        "--config-json",
        metavar="FILE",
        type=Path,
        action="append",
        default=[],
        help="JSON object stored as MCAP metadata named after the file (repeatable)",
    )
    rec.add_argument(
        "--attach",
        metavar="FILE",
        type=Path,
        action="append",
        default=[],
        help="file stored as an MCAP attachment, e.g. scenario, tasks, MJCF (repeatable)",
    )
    rec.add_argument(
        "--foxglove",
        metavar="PORT",
        type=int,
        nargs="?",
        const=8765,
        help="also serve the channels live to Foxglove on this WebSocket port (default 8765)",
    )
    rec.set_defaults(func=_record)

    log = subparsers.add_parser("log", help="inspect recorded MCAP logs")
    sub = log.add_subparsers(dest="log_command", metavar="SUBCOMMAND")
    info = sub.add_parser("info", help="duration, channels, gaps, cycle statistics, stack timeline")
    info.add_argument("file", type=Path)
    info.set_defaults(func=_info)

    plot = sub.add_parser("plot", help="PNG figures of CBFs, commands, joint positions and slacks")
    plot.add_argument("file", type=Path)
    plot.add_argument("-o", "--output", type=Path, required=True, metavar="DIR")
    plot.set_defaults(func=_plot)

    export = sub.add_parser("export", help="one CSV per topic with decoded fields flattened")
    export.add_argument("file", type=Path)
    export.add_argument("--csv", type=Path, required=True, metavar="DIR")
    export.set_defaults(func=_export)

    cat = sub.add_parser("cat", help="decoded messages as JSON lines")
    cat.add_argument("file", type=Path)
    cat.add_argument("--topic", action="append", metavar="KEY", help="key or topic name (repeatable)")
    cat.add_argument("--limit", type=int, metavar="N", help="stop after N messages")
    cat.set_defaults(func=_cat)

    recover = sub.add_parser("recover", help="rewrite a truncated or damaged MCAP file into a valid one")
    recover.add_argument("file", type=Path)
    recover.add_argument(
        "-o", "--output", type=Path, metavar="OUT", help="output file (default: FILE with .recovered.mcap)"
    )
    recover.set_defaults(func=_recover)
    log.set_defaults(func=lambda _args: (log.print_help(), 2)[1])


def _read_json_object(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise CliError(f"--config-json {path}: no such file") from exc
    except (OSError, ValueError) as exc:
        raise CliError(f"--config-json {path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise CliError(f"--config-json {path}: expected a JSON object, got {type(data).__name__}")
    return data


def _record(args: argparse.Namespace) -> int:
    from esb_common.zenoh_session import SessionConfig, stop_on_signals
    from esb_supervisor.recorder import Recorder, RecorderConfig, default_log_path

    path = args.log or default_log_path(args.dir or Path("logs"), args.robot)
    if path.exists():
        raise CliError(f"{path} already exists; choose another --log file")
    for attached in args.attach:
        if not attached.is_file():
            raise CliError(f"--attach {attached}: no such file")
    config = RecorderConfig(
        path=path,
        robot=args.robot,
        session=SessionConfig.from_env(connect=args.connect),
        config_json={p.stem: _read_json_object(p) for p in args.config_json},
        attachments=list(args.attach),
        command_line=list(sys.argv),
        foxglove_port=args.foxglove,
    )
    stop = stop_on_signals()
    try:
        recorder = Recorder(config)
    except OSError as exc:
        raise CliError(f"cannot create {path}: {exc.strerror or exc}") from exc
    print(f"recording esb/** to {path} (Ctrl-C to stop)", file=sys.stderr, flush=True)
    try:
        counters = recorder.run(stop)
    except RuntimeError as exc:
        raise CliError(str(exc)) from exc
    print(
        f"wrote {path}: {int(counters['messages'])} messages, {int(counters['bytes'])} bytes, "
        f"{int(counters['dropped_messages'])} dropped, {int(counters['unknown_keys'])} unknown keys",
        file=sys.stderr,
    )
    return 0


def _info(args: argparse.Namespace) -> int:
    from esb_supervisor.log_info import format_info, summarize
    from esb_supervisor.log_read import open_log

    with open_log(args.file) as log:
        print(format_info(summarize(log)))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from esb_supervisor.log_plot import plot_log
    from esb_supervisor.log_read import open_log

    with open_log(args.file) as log:
        written = plot_log(log, args.output)
    for path in written:
        print(path)
    return 0


def _export(args: argparse.Namespace) -> int:
    from esb_supervisor.log_export import export_csv
    from esb_supervisor.log_read import open_log

    with open_log(args.file) as log:
        for path, rows in export_csv(log, args.csv):
            print(f"{path}: {rows} rows")
    return 0


def _cat(args: argparse.Namespace) -> int:
    from esb_supervisor.log_export import cat_json_lines
    from esb_supervisor.log_read import open_log

    if args.limit is not None and args.limit < 0:
        raise CliError("--limit must be zero or positive")
    with open_log(args.file) as log:
        selected = log.resolve_topics(args.topic) if args.topic else None
        try:
            for line in cat_json_lines(log, selected, args.limit):
                sys.stdout.write(line + "\n")
        except BrokenPipeError:  # e.g. piped into head
            sys.stderr.close()
    return 0


def _recover(args: argparse.Namespace) -> int:
    from esb_supervisor.log_recover import recover

    output = args.output or args.file.with_suffix(".recovered.mcap")
    report = recover(args.file, output)
    print(report.describe())
    return 0
