"""Test helpers of the fleet tests: `esb up` of a system file in the background, its output watched, and each
robot's holds read from its log (esb_tools.logs.info.summarize). bench/fleet.py uses them too."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from esb_tools.logs.info import summarize
from esb_tools.logs.read import LogFile

# Three hosts (an operator's, the robots' cell, the brain across a link from the cell) and two robots of
# different arms, the left one's controller on the brain: the fleet's partition test, bench and config tests.
THREE_HOSTS = """\
hosts:
  - name: ops
  - name: cell
  - name: brain
robots:
  - name: left
    model: iiwa7
    host: cell
    controller_host: brain
  - name: right
    model: panda
    host: cell
"""


def three_hosts_system(port: int) -> str:
    """THREE_HOSTS with its router on this machine's `port`."""
    return THREE_HOSTS + f"network:\n  router: tcp/127.0.0.1:{port}\n"


class Up:
    """`esb up -f FILE ...` running in its own process group, its output read by a thread."""

    def __init__(self, *words: str, cwd: Path | None = None) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "esb_supervisor", "up", *words],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
            cwd=cwd,
        )
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def text(self) -> str:
        return "".join(self.lines)

    def wait_for(self, pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if m := re.search(pattern, line):
                    return m
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"no {pattern!r} in esb up's output:\n{self.text[-4000:]}")

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout)
        finally:
            self.stop()

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)


@dataclass(frozen=True)
class RobotHolds:
    """A robot's watchdog holds during a run, from its log: each (start [ns wall time], duration [s] or None)."""

    holds: list[tuple[int, float | None]]
    missed_deadlines_percent: float
    round_trip_p50_us: float | None
    round_trip_p99_us: float | None
    states: int


def robot_holds(log: Path) -> RobotHolds:
    with LogFile(log) as recorded:
        info = summarize(recorded)
    c = info.cycles
    if c is None:
        return RobotHolds([], 100.0, None, None, 0)
    holds = [(info.start_ns + int(h.t * 1e9), h.duration_s) for h in c.holds]
    us = lambda ms: None if ms is None else round(ms * 1e3, 1)  # noqa: E731
    return RobotHolds(
        holds,
        round(c.missed_deadlines_percent, 3),  # up to the last answered state (the stop apart)
        us(c.robot_round_trip_median_ms),
        us(c.robot_round_trip_p99_ms),
        c.states,
    )


def link(namespace: str, device: str, up: bool) -> int:
    """The link `device` in `namespace` up or down; the wall time [ns] just before."""
    now = time.time_ns()
    subprocess.run(["ip", "-n", namespace, "link", "set", device, "up" if up else "down"], check=True)
    return now
