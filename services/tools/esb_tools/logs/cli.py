"""`esb record` (the recorder service, esb_recorder) and the `esb log` commands (info, plot, compare, export, cat,
video, snapshot, recover)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import NoReturn

from esb_runtime.commands import CliError
from esb_tools.logs import video


def run_recorder(args: list[str]) -> NoReturn:
    """Become the recorder service with these arguments (exec: its signals and exit code are esb record's)."""
    os.execv(sys.executable, [sys.executable, "-m", "esb_recorder", *args])


def register(subparsers: argparse._SubParsersAction) -> None:
    # `esb record ARGS` is the recorder service itself (`python -m esb_recorder ARGS`, its own --help): esb's main
    # hands the arguments over unparsed (esb_supervisor.cli), so that no tool imports a service's modules.
    rec = subparsers.add_parser(
        "record",
        help="record every esb/** sample to an MCAP file (the recorder service; `esb record --help`)",
        add_help=False,
    )
    rec.set_defaults(func=lambda _args: run_recorder([]))

    log = subparsers.add_parser("log", help="inspect recorded MCAP logs")
    sub = log.add_subparsers(dest="log_command", metavar="SUBCOMMAND")
    info = sub.add_parser("info", help="duration, channels, gaps, cycle statistics, stack timeline")
    info.add_argument("file", type=Path)
    info.add_argument(
        "--json", action="store_true", help="the summary and the stack segments (sim time) as one JSON object"
    )
    info.set_defaults(func=_info)

    plot = sub.add_parser("plot", help="PNG figures of CBFs, commands, joint positions and slacks")
    plot.add_argument("file", type=Path)
    plot.add_argument("-o", "--output", type=Path, required=True, metavar="DIR")
    plot.set_defaults(func=_plot)

    compare = sub.add_parser("compare", help="two runs side by side: task values, commands, QPs and step time")
    compare.add_argument("a", type=Path, metavar="A.mcap")
    compare.add_argument("b", type=Path, metavar="B.mcap")
    compare.add_argument("-o", "--output", type=Path, required=True, metavar="DIR")
    video.add_compare_arguments(compare)
    compare.set_defaults(func=_compare)

    export = sub.add_parser("export", help="one CSV per topic with decoded fields flattened")
    export.add_argument("file", type=Path)
    export.add_argument("--csv", type=Path, required=True, metavar="DIR")
    export.set_defaults(func=_export)

    cat = sub.add_parser("cat", help="decoded messages as JSON lines")
    cat.add_argument("file", type=Path)
    cat.add_argument("--topic", action="append", metavar="KEY", help="key or topic name (repeatable)")
    cat.add_argument("--limit", type=int, metavar="N", help="stop after N messages")
    cat.set_defaults(func=_cat)

    video.add_arguments(sub)

    recover = sub.add_parser("recover", help="rewrite a truncated or damaged MCAP file into a valid one")
    recover.add_argument("file", type=Path)
    recover.add_argument(
        "-o", "--output", type=Path, metavar="OUT", help="output file (default: FILE with .recovered.mcap)"
    )
    recover.set_defaults(func=_recover)
    log.set_defaults(func=lambda _args: (log.print_help(), 2)[1])


def _info(args: argparse.Namespace) -> int:
    from esb_tools.logs.conflicts import conflicts, format_conflicts
    from esb_tools.logs.info import format_info, summarize
    from esb_tools.logs.read import open_log

    with open_log(args.file) as log:
        if args.json:
            from esb_tools.logs.info_json import dumps, info_object
            from esb_tools.logs.segments import read_segments

            print(dumps(info_object(summarize(log), *read_segments(log))))
        else:
            print(format_info(summarize(log)))
            print("\n".join(format_conflicts(conflicts(log))))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from esb_tools.logs.plot import plot_log
    from esb_tools.logs.read import open_log

    with open_log(args.file) as log:
        written = plot_log(log, args.output)
    for path in written:
        print(path)
    return 0


def _compare(args: argparse.Namespace) -> int:
    from esb_tools.logs.compare import compare

    sizes = video.compare_video_size(args) if not args.no_video else None  # a bad --video-size before any work
    done = compare(args.a, args.b, args.output)
    print(done.table)
    for path in done.written:
        print(path)
    made = video.compare_video(args, done.labels, sizes) if sizes is not None else None
    if made is not None:
        print(made)
    return 0


def _export(args: argparse.Namespace) -> int:
    from esb_tools.logs.export import export_csv
    from esb_tools.logs.read import open_log

    with open_log(args.file) as log:
        for path, rows in export_csv(log, args.csv):
            print(f"{path}: {rows} rows")
    return 0


def _cat(args: argparse.Namespace) -> int:
    from esb_tools.logs.export import cat_json_lines
    from esb_tools.logs.read import open_log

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
    from esb_tools.logs.recover import recover

    output = args.output or args.file.with_suffix(".recovered.mcap")
    report = recover(args.file, output)
    print(report.describe())
    return 0
