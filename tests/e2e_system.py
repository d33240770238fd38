"""Helpers of the end-to-end tests: the real services as processes on loopback, and a capture over Zenoh."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
import zenoh

from esb_controller.config import ControllerServiceConfig
from esb_core.controller import ControllerConfig, EsbController
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.tasks import task_from_spec
from esb_robots import scenario, scenario_path
from esb_runtime import topics
from esb_runtime.session import SessionConfig, open_session
from esb_tools.logs.read import LogFile

REPO = Path(__file__).resolve().parents[1]
PAPER_SHORT = REPO / "common" / "esb_robots" / "scenarios" / "paper_short.yaml"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def system_file(endpoint: str) -> Path:
    """A system file whose router is `endpoint`, in a temporary folder. Its robot's scenario has no safety
    section: a controller started with it holds no task until the test adds them (as a controller started
    without a file), where a system's scenario would give it its hard limits at start."""
    folder = Path(tempfile.mkdtemp(prefix="esb-test-"))
    (folder / "no_tasks.yaml").write_text("tasks: []\n")
    path = folder / "system.json"
    path.write_text(
        json.dumps({"robots": [{"scenario": str(folder / "no_tasks.yaml")}], "network": {"router": endpoint}})
    )
    return path


def service_env(endpoint: str) -> dict[str, str]:
    """The environment of services and `esb` commands started by hand on `endpoint`: ESB_CONFIG names a system
    file whose network.router it is (`esb up` gives its services their own --config)."""
    return dict(os.environ, ESB_CONFIG=str(system_file(endpoint)), PYTHONUNBUFFERED="1", MUJOCO_GL="egl")


def up_env() -> dict[str, str]:
    """The environment of an `esb up` a test starts: no ESB_CONFIG of the caller's (`esb up` would run that
    system; its flags, --connect among them, say what the test runs)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1", MUJOCO_GL="egl")
    env.pop("ESB_CONFIG", None)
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


def in_process_env() -> dict[str, str]:
    """The environment of an `esb up --in-process` child: no Zenoh endpoint to name, headless GL, and no
    ESB_CONFIG of the caller's (up_env)."""
    return up_env()


def in_process_up(scenario: str | Path, until: float, log: Path, *extra: str) -> list[str]:
    """The command line of `esb up --in-process` playing `scenario` to `until` [s of simulation] into `log`: the
    same system as lockstep_up's, in one process (esb_inprocess); `extra` flags (--mode, --no-camera, ...)."""
    return [
        sys.executable,
        "-m",
        "esb_supervisor",
        "up",
        "--in-process",
        "--scenario",
        str(scenario),
        "--until",
        str(until),
        "--log",
        str(log),
        *extra,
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
    """Every controller status, joint state, robot status, command, tag detection and controller event, decoded."""

    endpoint: str
    statuses: list = field(default_factory=list)
    states: list = field(default_factory=list)
    commands: list = field(default_factory=list)
    tags: list = field(default_factory=list)
    events: list = field(default_factory=list)
    robot: list = field(default_factory=list)  # RobotStatus: at once on a change, just after its state

    def hold_reason(self, state) -> str:
        """Why the robot holds at `state` (a JointState captured): its RobotStatus of that state or later."""
        return next((r.hold_reason for _, r in self.robot if r.holding and r.header.seq >= state.header.seq), "")

    def __enter__(self) -> Capture:
        self.session = open_session(SessionConfig(connect=[self.endpoint]))
        self._subs = []
        for topic, sink in (
            (topics.CONTROLLER_STATUS, self.statuses),
            (topics.JOINT_STATE, self.states),
            (topics.JOINT_COMMAND, self.commands),
            (topics.TAG_DETECTION, self.tags),
            (topics.CONTROLLER_EVENT, self.events),
            (topics.ROBOT_STATUS, self.robot),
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


def capture_from_log(log: Path, robot: str = topics.DEFAULT_ROBOT) -> Capture:
    """What a Capture of the run would hold, read from its recording (the log time as the arrival time)."""
    capture = Capture("")
    sinks = {
        topics.CONTROLLER_STATUS: capture.statuses,
        topics.JOINT_STATE: capture.states,
        topics.JOINT_COMMAND: capture.commands,
        topics.TAG_DETECTION: capture.tags,
        topics.CONTROLLER_EVENT: capture.events,
        topics.ROBOT_STATUS: capture.robot,
    }
    keys = {t.key(robot): sink for t, sink in sinks.items()}
    with LogFile(log) as mcap:
        for m in mcap.messages(list(keys)):
            if m.decoded is not None:
                keys[m.topic].append((m.log_time, m.decoded))
    return capture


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


def hard_switch_jump(
    model: PinocchioModel, scenario_file: str | Path, states, tags, t0: float, old: str, new: str, solver: str = "osqp"
) -> float:
    """|u_new - u_old| [rad/s] at the measured q and tag of the switch instant t0 [s]: the jump an instant switch
    from stack `old` to `new` makes, from the controller's own QPs (the service's weights) on `model` with the
    scenario's tasks. `states` and `tags` are recorded JointState and TagDetection messages, in time order."""
    controller = EsbController(model, config=ControllerConfig(weights=ControllerServiceConfig().weights, solver=solver))
    for spec in scenario.load(scenario_file).all_tasks:
        controller.add_task(task_from_spec(json.loads(json.dumps(spec))))
    state = next(m for m in states if m.header.stamp >= t0)
    tag = [m for m in tags if m.header.stamp <= t0 and m.visible][-1]
    q, t = np.array(state.position), state.header.stamp
    controller.tasks["v"].set_measurement(np.array(tag.position), t)
    controller.set_stack(old, t, duration=0.0)
    u_old = controller.step(q, t).u
    controller.set_stack(new, t, duration=0.0)
    u_new = controller.step(q, t).u
    return float(np.abs(u_new - u_old).max())


def play(command: list[str], env: dict[str, str], output: Path, timeout: float = 400) -> None:
    """Run an `esb up` command line to its end; AssertionError with its output's end unless it exits 0."""
    up = Process(command, env, output)
    try:
        assert wait_for(lambda: up.popen.poll() is not None, timeout), up.output()[-3000:]
        assert up.popen.returncode == 0, up.output()[-3000:]
    finally:
        up.stop()


def log_info_json(log: Path) -> dict:
    """`esb log info LOG --json`, parsed."""
    info = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "log", "info", str(log), "--json"], capture_output=True, text=True
    )
    assert info.returncode == 0, info.stderr
    return json.loads(info.stdout)


def recorded(log: Path, robot: str, *wanted: topics.Topic) -> dict[str, list]:
    """The decodable messages of each wanted topic of `robot` in the recording, by topic name, in log order."""
    keys = {t.key(robot): t.name for t in wanted}
    messages: dict[str, list] = {t.name: [] for t in wanted}
    with LogFile(log) as mcap:
        for m in mcap.messages(list(keys)):
            if m.decoded is not None:
                messages[keys[m.topic]].append(m.decoded)
    return messages


def compressed_paper_short(tmp_path: Path, until: float) -> Path:
    """paper_short with its stack changes in the first 5 s (empty, p1 < v at 1 s, p1 < z3 < v at 2.5 s,
    p1 < p2 < v at 4 s), played until `until` [s of simulation]: the scenario two runs are compared on."""
    paper = yaml.safe_load(scenario_path("paper_short").read_text())
    paper["name"] = "paper_short_in_5_s"
    paper["timeline"] = [
        {"time": 0, "stack": "empty"},
        {"time": 1, "stack": "p1 < v"},
        {"time": 2.5, "stack": "p1 < z3 < v"},
        {"time": 4, "stack": "p1 < p2 < v"},
    ]
    paper["until"] = until
    path = tmp_path / "paper_5s.yaml"
    path.write_text(yaml.safe_dump(paper))
    return path
