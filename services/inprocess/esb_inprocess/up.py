"""`esb up --in-process`: the launcher's options, run by the in-process system instead of processes."""

from __future__ import annotations

import signal
import sys

from esb_inprocess.system import InProcessError, InProcessSystem
from esb_robots import scenario
from esb_runtime.commands import CliError
from esb_supervisor.launcher import UpOptions


def _say(line: str) -> None:
    print(f"esb up: {line}", flush=True)


def _interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def up(opts: UpOptions, sc: scenario.Scenario) -> int:
    """Play `sc` to opts.until in one process, recording to opts.log; CliError for what cannot run. Ctrl-C,
    SIGTERM and SIGHUP end the run with its log closed (summary and index written)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)  # even when started with SIGINT ignored (a script's &)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    try:
        system = InProcessSystem(opts, sc, emit=_say)
    except (InProcessError, OSError, ValueError, RuntimeError) as exc:  # RuntimeError: no GL for the camera, say
        raise CliError(f"--in-process: cannot start: {exc}") from None
    robot = opts.robot_section
    camera = "camera and vision" if opts.camera else "no camera"
    _say(
        f"in-process: {robot.model}, {robot.mode} mode, controller {robot.controller.kind}, {camera}, "
        f"until {opts.until:g} s"
    )
    try:
        result = system.run()
    except KeyboardInterrupt:
        print("esb up: interrupted; the recording is closed", file=sys.stderr, flush=True)
        return 130
    _say(
        f"reached t={result.sim_s:.3f} s (until {opts.until:g} s) in {result.wall_s:.1f} s of wall time, "
        f"{result.speed:.2f}x real time ({result.cycles} cycles)" + (f"; log {opts.log}" if opts.log else "")
    )
    if result.rejected:
        raise CliError(f"{len(result.rejected)} stack change(s) rejected by the controller (see above)")
    return 0
