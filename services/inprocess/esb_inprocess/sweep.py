"""`esb sweep SCENARIO --set NAME=V1,V2,... [--set ...] [--jobs N] -o DIR`: a scenario run in-process for every
combination of the values, in parallel; a log per run in DIR, summary.md, summary.json and h.png.

Each run is `esb up --in-process` with the run's flags (esb_inprocess.system; the names and values:
esb_inprocess.sweep_grid), its scenario file written beside its log (DIR/run-NN.yaml, attached to the log);
the runs go to N worker processes (multiprocessing, "spawn": fresh interpreters), a progress bar on stderr shows
the simulation time done. The figures are read from the logs (esb_inprocess.sweep_report). Every --set is
checked, and every run's `esb up` flags with it, before the first run starts.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import queue
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import yaml

from esb_inprocess.sweep_grid import GridError, RunSpec, grid, parse_setting, scenario_data
from esb_robots import scenario
from esb_runtime.commands import CliError

BAR_WIDTH = 30
_progress: Any = None  # the worker's queue to the parent: (run index, simulation time reached [s])


def _up_argv(sc_path: Path, run: RunSpec, log: Path | None, args: argparse.Namespace) -> list[str]:
    argv = ["up", "--in-process", "--scenario", str(sc_path), *run.up_flags]
    argv += ["--log", str(log)] if log is not None else ["--no-log"]
    if args.until is not None:
        argv += ["--until", repr(args.until)]
    if args.no_camera:
        argv.append("--no-camera")
    for flag in ("mode", "controller"):
        if getattr(args, flag) is not None and f"--{flag}" not in run.up_flags:
            argv += [f"--{flag}", getattr(args, flag)]
    return argv


def _system_of(argv: list[str], run_folder: Path) -> Any:
    """The in-process system `esb up` would run for argv (its parser, system resolution, arm and scenario checks):
    its options (the run's system file beside its log, else in run_folder) and scenario."""
    from esb_supervisor.cli import build_parser  # this module is one of its commands: imported when used
    from esb_supervisor.launcher import options, system_of

    args = build_parser().parse_args(argv)
    args.lockstep = True  # as `esb up --in-process` resolves it
    opts = options(system_of(args), run_folder)
    try:
        sc = scenario.load(opts.scenario)
    except scenario.ScenarioError as exc:
        raise CliError(str(exc)) from exc
    return opts, sc


def _init_worker(progress: Any) -> None:
    global _progress
    _progress = progress


def _run_one(index: int, argv: list[str], controller_flags: list[str], run_folder: Path) -> dict[str, Any]:
    """In a worker: one run, and its figures (or its error)."""
    from esb_inprocess.sweep_report import run_figures
    from esb_inprocess.system import InProcessSystem

    started = time.perf_counter()
    try:
        opts, sc = _system_of(argv, run_folder)
        system = InProcessSystem(opts, sc, controller_flags, emit=lambda _line: None)
        result = system.run(progress=lambda t: _progress.put((index, t)) if _progress is not None else None)
        out: dict[str, Any] = {
            "ok": not result.rejected,
            "error": f"{len(result.rejected)} stack change(s) rejected" if result.rejected else "",
            "sim_s": result.sim_s,
            "wall_s": time.perf_counter() - started,
            "speed": result.speed,
            "cycles": result.cycles,
        }
        if opts.log is not None:
            out.update(run_figures(opts.log))
        return out
    except Exception as exc:  # one run's failure is that run's row, not the sweep's end
        traceback.print_exc(file=sys.stderr)
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"[:300], "wall_s": time.perf_counter() - started}
    finally:
        if _progress is not None:
            _progress.put((index, None))


def _bar(done_s: float, total_s: float, finished: int, runs: int, started: float) -> str:
    share = min(done_s / total_s, 1.0) if total_s > 0 else 1.0
    filled = int(share * BAR_WIDTH)
    return (
        f"\resb sweep: [{'#' * filled}{'.' * (BAR_WIDTH - filled)}] {share:4.0%}  {finished}/{runs} runs  "
        f"{time.perf_counter() - started:5.0f} s"
    )


def run_sweep(args: argparse.Namespace) -> int:
    try:
        sc = scenario.load(args.scenario)
    except scenario.ScenarioError as exc:
        raise CliError(str(exc)) from exc
    try:
        runs = grid([parse_setting(option, sc) for option in args.set])
    except GridError as exc:
        raise CliError(str(exc)) from None
    if args.jobs < 1:
        raise CliError(f"--jobs {args.jobs}: at least 1")
    out: Path = args.output
    if out.exists() and any(out.glob("run-*.mcap")):
        raise CliError(f"{out} already holds a sweep's logs: give a new -o DIR")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    jobs = []
    for run in runs:  # each run's scenario and `esb up` flags checked before any runs
        sc_path = out / f"{run.name}.yaml"
        sc_path.write_text(yaml.safe_dump(scenario_data(sc, run), sort_keys=False))
        argv = _up_argv(sc_path, run, out / f"{run.name}.mcap", args)
        try:
            opts, _ = _system_of(argv, out)
        except CliError as exc:
            for r in runs:  # nothing ran: nothing is left behind
                (out / f"{r.name}.yaml").unlink(missing_ok=True)
            if created:
                out.rmdir()
            raise CliError(f"{run.name} ({run.label}): {exc}") from None
        jobs.append((run, argv, opts.until))
    total_s = sum(until for _, _, until in jobs)
    print(f"esb sweep: {len(runs)} run(s) of {sc.name} on {min(args.jobs, len(runs))} worker(s) into {out}", flush=True)
    ctx = mp.get_context("spawn")
    progress = ctx.Queue()
    reached: dict[int, float] = {}
    results: dict[int, dict[str, Any]] = {}
    started = time.perf_counter()
    tty = sys.stderr.isatty()
    with ctx.Pool(min(args.jobs, len(runs)), initializer=_init_worker, initargs=(progress,)) as pool:
        pending = {
            run.index: pool.apply_async(_run_one, (run.index, argv, list(run.controller_flags), out))
            for run, argv, _ in jobs
        }
        last_line = 0.0
        while pending:
            try:
                index, t = progress.get(timeout=0.2)
                if t is not None:
                    reached[index] = t
            except queue.Empty:
                pass
            for index in [i for i, r in pending.items() if r.ready()]:
                results[index] = pending.pop(index).get()
                reached[index] = next(u for run, _, u in jobs if run.index == index)
            now = time.perf_counter()
            if tty or now - last_line > 10 or not pending:
                bar = _bar(sum(reached.values()), total_s, len(results), len(runs), started)
                print(bar if tty else bar.lstrip("\r"), end="" if tty else "\n", file=sys.stderr, flush=True)
                last_line = now
    if tty:
        print(file=sys.stderr)
    from esb_inprocess.sweep_report import write_summary

    rows = []
    for run, _, until in jobs:
        rows.append(
            {
                "run": run.name,
                "label": run.label,
                "values": run.values,
                "log": f"{run.name}.mcap",
                "until_s": until,
                **results[run.index],
            }
        )
    write_summary(out, rows, {"scenario": sc.name, "until_s": max(u for _, _, u in jobs), "jobs": args.jobs})
    failed = [row for row in rows if not row["ok"]]
    print(f"esb sweep: {len(rows) - len(failed)} of {len(rows)} run(s) ok; {out / 'summary.md'}", flush=True)
    for row in failed:
        print(f"esb sweep: {row['run']} ({row['label']}) failed: {row['error']}", file=sys.stderr)
    return 1 if failed else 0


def register(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a scenario in-process for every combination of parameter values, in parallel",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("scenario", metavar="SCENARIO", help="a scenario file or a shipped scenario's name")
    p.add_argument(
        "--set",
        action="append",
        required=True,
        metavar="NAME=V1,V2,...",
        help="values of one parameter (repeatable; every combination runs): kappa, l_delta, l_v, transition_time, "
        "TASK.gain or another number of a scenario task (p1.gain, z3.k), model, mode, controller",
    )
    p.add_argument("--jobs", "-j", type=int, default=max(1, (os.cpu_count() or 2) // 2), help="worker processes")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR", help="folder of the logs and summary")
    p.add_argument("--until", type=float, metavar="S", help="simulation time of each run (default: the scenario's)")
    p.add_argument("--no-camera", action="store_true", help="no camera and no vision (esb up --no-camera)")
    p.add_argument("--mode", choices=("velocity", "torque"), help="esb up --mode, for every run")
    p.add_argument("--controller", choices=("esb", "hqp"), help="esb up --controller, for every run")
    p.set_defaults(func=run_sweep)
