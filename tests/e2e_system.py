"""Helpers of the end-to-end tests: the real services as processes on loopback, and a capture over Zenoh."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from esb_runtime import topics
from esb_runtime.session import SessionConfig, open_session

REPO = Path(__file__).resolve().parents[1]
PAPER_SHORT = REPO / "services" / "supervisor" / "esb_supervisor" / "scenarios" / "paper_short.yaml"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def service_env(endpoint: str) -> dict[str, str]:
    env = dict(os.environ, ESB_ZENOH_CONNECT=endpoint, PYTHONUNBUFFERED="1", MUJOCO_GL="egl")
    env.pop("ESB_ZENOH_LISTEN", None)
    return env


def lockstep_up(scenario: str | Path, until: float, log: Path, endpoint: str, *extra: str) -> list[str]:
    """The command line of `esb up --lockstep` playing `scenario` to `until` [s of simulation] into `log` on
    `endpoint`, stopping every service when one dies (a test wants the failure, not a restart); `extra` flags
    (--mode, --no-camera, ...) are added."""
    return [
        sys.executable,
        "-m",
        "esb_supervisor",
        "up",
        "--lockstep",
        "--scenario",
        str(scenario),
        "--until",
        str(until),
        "--log",
        str(log),
        "--on-failure",
        "stop",
        *extra,
        "--connect",
        endpoint,
    ]


class Process:
    """A child process in its own group; stop() sends SIGINT, then SIGKILL, to that group only."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path):
        self.log = log
        self._out = log.open("w")
        self.popen = subprocess.Popen(
            args,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=self._out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            cwd=REPO,
        )

    def kill(self) -> None:
        os.killpg(self.popen.pid, signal.SIGKILL)
        self.popen.wait(10)

    def stop(self, timeout: float = 15.0) -> None:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(5)
        self._out.close()

    def output(self) -> str:
        self._out.flush()
        return self.log.read_text()


def python_module(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


@dataclass
class Capture:
    """Every controller status, joint state, command, tag detection and controller event, decoded."""

    endpoint: str
    statuses: list = field(default_factory=list)
    states: list = field(default_factory=list)
    commands: list = field(default_factory=list)
    tags: list = field(default_factory=list)
    events: list = field(default_factory=list)

    def __enter__(self) -> Capture:
        self.session = open_session(SessionConfig(connect=[self.endpoint]))
        self._subs = []
        for topic, sink in (
            (topics.CONTROLLER_STATUS, self.statuses),
            (topics.JOINT_STATE, self.states),
            (topics.JOINT_COMMAND, self.commands),
            (topics.TAG_DETECTION, self.tags),
            (topics.CONTROLLER_EVENT, self.events),
        ):
            sub = self.session.declare_subscriber(topic.key(), zenoh.handlers.FifoChannel(200_000))
            self._subs.append((topic, sub, sink))
        return self

    def drain(self) -> None:
        for topic, sub, sink in self._subs:
            while (sample := sub.try_recv()) is not None:
                sink.append((time.monotonic_ns(), topics.decode(topic, sample.payload.to_bytes())))

    def __exit__(self, *exc) -> None:
        self.drain()
        for _, sub, _ in self._subs:
            sub.undeclare()
        self.session.close()


def wait_for(predicate, timeout: float, capture: Capture | None = None, poll: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if capture is not None:
            capture.drain()
        if predicate():
            return True
        time.sleep(poll)
    return False


def series(statuses, field_name: str) -> np.ndarray:
    return np.array([list(getattr(msg, field_name)) for _, msg in statuses], dtype=float)


def stamps(messages) -> np.ndarray:
    return np.array([msg.header.stamp for _, msg in messages], dtype=float)


def task_h(statuses, name: str) -> np.ndarray:
    return np.array([next((t.h for t in msg.tasks if t.name == name), np.nan) for _, msg in statuses])
