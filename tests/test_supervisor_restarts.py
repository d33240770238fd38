"""`esb up` supervision with the real services: a service killed while the system runs is restarted and the run
goes on (`--on-failure restart`, the default), or the whole system stops (`--on-failure stop`)."""

from __future__ import annotations

import importlib.util
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from supervisor_support import free_port

from esb_runtime import topics
from esb_runtime.session import SessionConfig, open_session
from esb_tools.logs.read import LogFile
from esb_tools.logs.recover import recover

SYSTEM_READY = all(
    importlib.util.find_spec(f"{m}.__main__") for m in ("esb_simulator", "esb_vision", "esb_controller", "esb_recorder")
)
pytestmark = [
    pytest.mark.integration,
    pytest.mark.slow,
    pytest.mark.skipif(not SYSTEM_READY, reason="the services are not all built"),
    pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="finds the services in /proc"),
]

MODULES = {
    "router": "esb_supervisor router",
    "simulator": "esb_simulator",
    "vision": "esb_vision",
    "controller": "esb_controller",
    "recorder": "esb_recorder",
}


class Up:
    """`esb up` as a process in its own group, its output collected line by line (with the arrival time)."""

    def __init__(self, *args: str, endpoint: str) -> None:
        self.endpoint = endpoint
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "esb_supervisor", "up", "--connect", endpoint, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        self.lines: list[tuple[float, str]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.popen.stdout:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    @property
    def output(self) -> str:
        return "\n".join(line for _, line in self.lines)

    def wait_line(self, pattern: str, timeout: float = 120.0) -> float:
        """Arrival time of the first line matching the regex `pattern`."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for at, line in list(self.lines):
                if re.search(pattern, line):
                    return at
            if self.popen.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f"no line matching {pattern!r}; output:\n{self.output[-6000:]}")

    def service_pid(self, name: str) -> int:
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
                cmdline = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except (OSError, ValueError):
                continue
            if ppid == self.popen.pid and f"-m {MODULES[name]} " in cmdline:
                return int(stat.parent.name)
        raise AssertionError(f"no {name} process under esb up {self.popen.pid}")

    def kill(self, name: str, sig: signal.Signals = signal.SIGKILL) -> float:
        os.kill(self.service_pid(name), sig)
        return time.monotonic()

    def finish(self, timeout: float = 240.0) -> int:
        try:
            code = self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.popen.pid, signal.SIGINT)
            self.popen.wait(60)
            raise AssertionError(f"esb up still running after {timeout} s:\n{self.output[-6000:]}") from None
        self._reader.join(10)
        return code

    def close(self) -> None:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGINT)
            try:
                self.popen.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


LOCKSTEP = ("--lockstep", "--scenario", "paper_short")


def test_killed_vision_is_restarted_and_the_run_ends_normally(tmp_path, endpoint):
    log = tmp_path / "run.mcap"
    up = Up(*LOCKSTEP, "--until", "20", "--log", str(log), endpoint=endpoint)
    try:
        up.wait_line(r"stack 'p1 < v': applied")
        up.kill("vision")
        assert up.finish() == 0, up.output[-6000:]
    finally:
        up.close()
    out = up.output
    assert "esb up: vision exited (signal 9, SIGKILL); restarting in 0.5 s (restart 1)" in out, out[-6000:]
    assert re.search(r"esb up: vision is back, [0-9.]+ s after it died \(restart 1\)", out), out[-6000:]
    assert "esb up: reached t=" in out
    assert "stack 'p1 < p2 < v': applied" in out  # the scenario went on after the restart (due at 17 s)
    # The restart is in the log: esb.ServiceStatus on esb/<robot>/status/supervisor.
    with LogFile(log) as recorded:
        key = topics.service_status_key("supervisor")
        events = [(m.decoded.state, m.decoded.message) for m in recorded.messages([key])]
    assert ("restarting", "vision exited (signal 9, SIGKILL); restarting in 0.5 s (restart 1)") in events, events
    assert any(state == "running" and message.startswith("vision restarted") for state, message in events), events


def _resumed(states: list[tuple[float, bool, str]], since: float) -> float | None:
    """Arrival of the first state that does not hold after one that did, after `since`."""
    held = False
    for at, holding, _ in list(states):
        if at > since:
            if holding:
                held = True
            elif held:
                return at
    return None


def test_killed_controller_is_restarted_the_robot_held_meanwhile_and_resumed(tmp_path, endpoint):
    """Real time (the watchdog holds within 15 ms): held while the controller is away, resumed by the restarted
    controller without an operator, the scenario's tasks and stack back in it."""
    up = Up("--scenario", "paper_short", "--until", "20", "--rt-priority", "0", "--no-log", endpoint=endpoint)
    states: list[tuple[float, bool, str]] = []  # (arrival, holding, hold reason)
    controller: list[tuple[float, str, str]] = []  # the controller's ServiceStatus: (arrival, state, message)

    def on_state(sample: zenoh.Sample) -> None:
        msg = topics.decode(topics.JOINT_STATE, sample.payload.to_bytes())
        states.append((time.monotonic(), msg.holding, ""))  # why: on robot/status (the print below)

    def on_status(sample: zenoh.Sample) -> None:
        msg = topics.decode(topics.SERVICE_STATUS, sample.payload.to_bytes())
        controller.append((time.monotonic(), msg.state, msg.message))

    robot: list[tuple[float, str]] = []  # the robot's RobotStatus: (arrival, hold reason)

    def on_robot(sample: zenoh.Sample) -> None:
        msg = topics.decode(topics.ROBOT_STATUS, sample.payload.to_bytes())
        robot.append((time.monotonic(), msg.hold_reason))

    try:
        up.wait_line(r"stack 'p1 < v': applied")
        with open_session(SessionConfig(connect=[endpoint])) as session:
            subs = [
                session.declare_subscriber(topics.JOINT_STATE.key(), on_state),
                session.declare_subscriber(topics.service_status_key("controller"), on_status),
                session.declare_subscriber(topics.ROBOT_STATUS.key(), on_robot),
            ]
            time.sleep(1.0)
            killed = up.kill("controller")
            back = up.wait_line(r"esb up: controller is back")
            up.wait_line(r"controller: stack '.*' set again: applied", timeout=30)
            deadline = time.monotonic() + 20
            while (resumed := _resumed(states, killed)) is None and time.monotonic() < deadline:
                time.sleep(0.1)
            time.sleep(1.5)  # a few more controller status reports (2 Hz)
            for sub in subs:
                sub.undeclare()
        assert up.finish() == 0, up.output[-6000:]
    finally:
        up.close()
    out = up.output
    assert "esb up: controller exited (signal 9, SIGKILL); restarting in 0.5 s (restart 1)" in out, out[-6000:]
    assert resumed is not None, "the robot did not resume after the controller's restart (or never held)"
    held = [reason for at, holding, reason in states if killed < at < resumed and holding]
    reasons = [r for at, r in robot if killed < at < resumed and r]
    assert held, "the simulator did not hold while the controller was away"
    later = [state for at, state, _ in controller if at > resumed + 0.6]
    assert later and later[-1] == "running", controller[-5:]
    assert out.count("esb up: added 4 task(s)") == 2  # the scenario's tasks again (joint_limits stays: fixed)
    print(
        f"\nkill -> controller back: {back - killed:.2f} s; kill -> robot resumed: {resumed - killed:.2f} s; "
        f"held by: {reasons[0] if reasons else '?'!r}"
    )


def test_killed_recorder_continues_in_a_second_file(tmp_path, endpoint):
    log = tmp_path / "run.mcap"
    up = Up(*LOCKSTEP, "--until", "20", "--log", str(log), endpoint=endpoint)
    try:
        up.wait_line(r"stack 'p1 < v': applied")
        time.sleep(1.5)  # the recorder flushes every 0.2 s: something of the run is in the first file
        up.kill("recorder")
        assert up.finish() == 0, up.output[-6000:]
    finally:
        up.close()
    second = tmp_path / "run.1.mcap"
    out = up.output
    assert f"esb up: recorder: the log continues in {second} (the first part is {log})" in out, out[-6000:]
    with LogFile(second) as recorded:  # complete: stopped cleanly at the end of the run
        channels = {c.topic for c in recorded.channels}
        assert topics.JOINT_STATE.key() in channels
        reports = [m.decoded for m in recorded.messages([topics.service_status_key("supervisor")])]
    # The supervisor's status (repeated twice a second) in the new file says so.
    assert reports and reports[-1].message.startswith("recorder restarted"), reports[-1:]
    assert reports[-1].counters["restarts_recorder"] == 1
    # The first file was cut by SIGKILL (no summary): what was flushed is there, as `esb log recover` finds it.
    fixed = tmp_path / "fixed.mcap"
    report = recover(log, fixed)
    assert report.messages > 0, report.describe()
    with LogFile(fixed) as recorded:
        assert topics.JOINT_STATE.key() in {c.topic for c in recorded.channels}


def test_on_failure_stop_stops_the_system_when_a_service_dies(endpoint):
    up = Up(*LOCKSTEP, "--until", "20", "--no-log", "--on-failure", "stop", endpoint=endpoint)
    try:
        up.wait_line(r"stack 'p1 < v': applied")
        up.kill("vision")
        code = up.finish()
    finally:
        up.close()
    out = up.output
    assert code != 0, out[-6000:]
    assert "service vision died (exit code -9); stopped the others" in out, out[-6000:]
    assert "restarting" not in out and "reached t=" not in out
