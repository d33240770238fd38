"""The FR3 driver over franka-sim, every part a process of its own on loopback (franka-sim on an address of its own
in 127.0.0.0/8, since the FCI's ports are fixed):

* the default FR3 scenario through `esb up --model fr3 --driver franka`: each stack's top task reached, no joint
  beyond its limits, no reflex;
* the controller killed: the driver holds within the watchdog's 5 cycles (+1), and brakes the arm to rest;
* a bad command (NaN) and one beyond the FR3's speed limit: refused and counted, the driver running;
* a provoked reflex (the driver stopped for 0.5 s, franka-sim enforcing the FCI's communication constraints): the
  driver holds with the reason, keeps running, and `esb robot recover` lets the next good command run the robot.

Needs franka-sim's environment (bash scripts/setup-franka-sim.sh, which .ci/run runs).
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import zenoh
from e2e_system import Process, free_port, log_info_json, play, python_module, recorded, service_env, wait_for

import esb_robots
from esb_robots import fr3, scenario
from esb_robots.catalog import load_arm
from esb_runtime import client, topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.session import SessionConfig, open_session
from esb_supervisor import franka_sim_command
from esb_tools.logs.read import LogFile

pytestmark = [
    pytest.mark.integration,
    pytest.mark.slow,
    pytest.mark.skipif(
        not franka_sim_command.DEFAULT_PYTHON.exists(),
        reason="franka-sim is not installed (.venv-franka-sim; it needs Python 3.9 to 3.12): "
        "bash scripts/setup-franka-sim.sh --python python3.12",
    ),
]

ROBOT = "fr3"
WATCHDOG_CYCLES = 5
TOP_H_TOL = 1e-2
STACKS = ["empty", "p1", "p1 < z3", "p1 < p2", "p2 < p1"]


def sim_host() -> str:
    """A loopback address of its own for one franka-sim (its ports are the FCI's fixed ones)."""
    rng = random.Random(os.getpid() ^ time.time_ns())
    return f"127.{rng.randint(1, 254)}.{rng.randint(1, 254)}.{rng.randint(2, 254)}"


def fr3_system_file(folder: Path, endpoint: str, host: str) -> Path:
    """A system file of one FR3 on the driver (`driver: franka`, its address in `franka.ip`) whose router is
    `endpoint`; its scenario has no safety section, so that a controller started with it holds no task until the
    test adds them."""
    (folder / "no_tasks.yaml").write_text("tasks: []\n")
    path = folder / "system.json"
    robot = {"model": "fr3", "driver": "franka", "franka": {"ip": host}, "scenario": str(folder / "no_tasks.yaml")}
    path.write_text(json.dumps({"robots": [robot], "network": {"router": endpoint}}))
    return path


def franka_sim(host: str, tmp, *flags: str) -> Process:
    return Process(python_module("esb_supervisor", "franka-sim", "--host", host, *flags), dict(os.environ), tmp)


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("franka_nominal")
    host, endpoint, log = sim_host(), f"tcp/127.0.0.1:{free_port()}", tmp / "fr3.mcap"
    sim = franka_sim(host, tmp / "franka-sim.log")
    try:
        up = [*python_module("esb_supervisor", "up", "--model", "fr3", "--driver", "franka", "--robot-ip", host)]
        up += ["--rt-priority", "0", "--log", str(log), "--on-failure", "stop", "--connect", endpoint]
        play(up, service_env(endpoint), tmp / "up.log", timeout=600)
    finally:
        sim.stop()
    with LogFile(log) as mcap:
        driver = [m.decoded for m in mcap.messages([topics.service_status_key("franka", ROBOT)]) if m.decoded]
    messages = recorded(log, ROBOT, topics.JOINT_STATE, topics.ROBOT_STATUS)
    states, robot = messages["joint_state"], messages["robot_status"]
    return {"info": log_info_json(log), "states": states, "statuses": driver, "robot": robot}


def test_the_default_scenario_s_top_tasks_are_reached(nominal):
    segments = nominal["info"]["segments"]
    assert [s["stack"] for s in segments] == STACKS
    for segment in segments[1:]:
        top = segment["top_task"]
        assert abs(segment["h_end"][top]) <= TOP_H_TOL, (segment["stack"], top, segment["h_end"])


def test_no_joint_beyond_the_fr3_s_limits_and_no_reflex(nominal):
    arm = load_arm("fr3")
    q = np.array([s.position for s in nominal["states"]])
    dq = np.array([s.velocity for s in nominal["states"]])
    assert len(q) > 1000 and (q > arm.lower).all() and (q < arm.upper).all()
    assert (np.abs(dq) < arm.velocity_limits).all()
    assert all(s["min_safety_h"] > 0 for s in nominal["info"]["segments"])
    driver = nominal["statuses"]
    assert driver and driver[-1].counters["reflexes"] == 0 and not any(s.state == "fault" for s in driver)
    assert nominal["robot"] and not any("robot fault" in r.hold_reason for r in nominal["robot"])


@dataclass
class Capture:
    """The FR3's joint states, commands and the driver's statuses, as they come."""

    endpoint: str
    states: list = field(default_factory=list)
    commands: list = field(default_factory=list)
    statuses: list = field(default_factory=list)
    robot: list = field(default_factory=list)  # the driver's RobotStatus (robot/status)

    def __enter__(self) -> Capture:
        self.session = open_session(SessionConfig(connect=[self.endpoint]))
        self._subs = [
            (topic, self.session.declare_subscriber(key, zenoh.handlers.FifoChannel(200_000)), sink)
            for topic, key, sink in (
                (topics.JOINT_STATE, topics.JOINT_STATE.key(ROBOT), self.states),
                (topics.JOINT_COMMAND, topics.JOINT_COMMAND.key(ROBOT), self.commands),
                (topics.SERVICE_STATUS, topics.service_status_key("franka", ROBOT), self.statuses),
                (topics.ROBOT_STATUS, topics.ROBOT_STATUS.key(ROBOT), self.robot),
            )
        ]
        return self

    def drain(self) -> None:
        for topic, sub, sink in self._subs:
            while (sample := sub.try_recv()) is not None:
                sink.append(topics.decode(topic, sample.payload.to_bytes()))

    def __exit__(self, *exc) -> None:
        for _, sub, _ in self._subs:
            sub.undeclare()
        self.session.close()


class System:
    def __init__(self, tmp) -> None:
        self.tmp = tmp
        self.host = sim_host()
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.env = {**service_env(self.endpoint), "ESB_CONFIG": str(fr3_system_file(tmp, self.endpoint, self.host))}
        self.procs: dict[str, Process] = {}

    def start(self, name: str, args: list[str]) -> Process:
        key = name if name not in self.procs else f"{name}{len(self.procs)}"
        self.procs[key] = proc = Process(args, self.env, self.tmp / f"{key}.log")
        return proc

    def start_controller(self) -> Process:
        self.controller = self.start("controller", python_module("esb_controller", "--tag-source", "simulator"))
        return self.controller

    def stop(self) -> None:
        for proc in reversed(list(self.procs.values())):
            proc.stop()


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    sys_ = System(tmp_path_factory.mktemp("franka_faults"))
    try:
        sys_.start(
            "franka-sim",
            python_module("esb_supervisor", "franka-sim", "--host", sys_.host, "--enforce-comm-constraints"),
        )
        sys_.start("router", python_module("esb_supervisor", "router", "--robot", ROBOT, "--listen", sys_.endpoint))
        with Capture(sys_.endpoint) as capture:
            sys_.driver = sys_.start(
                "franka",
                python_module("esb_franka", "--watchdog-cycles", str(WATCHDOG_CYCLES)),  # the rest: the file's
            )
            sys_.start_controller()
            names = {"franka", "controller"}
            alive = lambda: not (names - client.alive_services(capture.session, ROBOT, timeout=0.5))  # noqa: E731
            assert wait_for(alive, 90), {n: p.output()[-2000:] for n, p in sys_.procs.items()}
            _play_p1(capture)
            sys_.capture = capture
            yield sys_
    finally:
        sys_.stop()


def _play_p1(capture: Capture) -> None:
    key = topics.controller_request_key(ROBOT)
    for spec in scenario.load(esb_robots.scenario_path("fr3")).all_tasks:
        client.command(capture.session, key, "task.add", json.dumps(spec), timeout=10.0)
    client.command(capture.session, key, "stack.set", "p1", timeout=10.0)
    running = lambda: capture.states and not capture.states[-1].holding and len(capture.commands) > 50  # noqa: E731
    assert wait_for(running, 90, capture), "the driver never ran the controller's commands"


def _status(capture: Capture):
    return capture.statuses[-1]


def test_controller_killed_the_driver_holds_within_the_watchdog_and_brakes(system):
    cap = system.capture
    os.killpg(system.controller.popen.pid, signal.SIGKILL)
    system.controller.popen.wait(10)
    assert wait_for(lambda: cap.states[-1].holding, 10, cap), "the driver did not hold"
    last = cap.commands[-1]
    first_hold = next(m for m in cap.states if m.holding and m.header.seq > last.state_seq)
    held_after_ms = (first_hold.header.seq - last.state_seq) * topics.CYCLE_S * 1e3
    assert held_after_ms <= (WATCHDOG_CYCLES + 1) * topics.CYCLE_S * 1e3, f"held {held_after_ms:.0f} ms after"
    reason = next((r.hold_reason for r in cap.robot if r.holding and r.header.seq >= first_hold.header.seq), "")
    assert "fresh command" in reason
    wait_for(lambda: False, 2.0, cap)
    assert np.abs(cap.states[-1].velocity).max() < 0.01  # at rest
    assert system.driver.popen.poll() is None and _status(cap).state == "holding"


def _command(cap: Capture, **fields) -> None:
    """A JointCommand answering the latest state, published as the controller would."""
    seq = cap.states[-1].header.seq
    msg = pb.JointCommand(state_seq=seq, **fields)
    msg.header.seq = 10**6 + seq
    cap.session.put(topics.JOINT_COMMAND.key(ROBOT), msg.SerializeToString())


def test_bad_commands_are_refused_and_the_driver_keeps_holding(system):
    cap = system.capture
    wait_for(lambda: False, 0.5, cap)
    rejected = _status(cap).counters["rejected_commands"]
    q = list(cap.states[-1].position)
    _command(cap, velocity=pb.VelocityCommand(u=[float("nan")] * 7, q_d=q))
    wait_for(lambda: False, 0.3, cap)
    too_fast = [0.0] * 6 + [float(fr3.VELOCITY_LIMITS[6]) + 1.0]
    _command(cap, velocity=pb.VelocityCommand(u=too_fast, q_d=q))
    assert wait_for(lambda: _status(cap).counters["rejected_commands"] >= rejected + 2, 5, cap), _status(cap)
    assert cap.states[-1].holding and system.driver.popen.poll() is None
    assert np.abs(cap.states[-1].velocity).max() < 0.01


def test_a_reflex_holds_with_its_reason_and_recover_runs_the_robot_again(system):
    cap = system.capture
    system.start_controller()
    assert wait_for(lambda: not cap.states[-1].holding, 60, cap), system.controller.output()[-2000:]
    reflexes = _status(cap).counters["reflexes"]
    os.kill(system.driver.popen.pid, signal.SIGSTOP)  # 0.5 s without a command: the FCI's reflex
    time.sleep(0.5)
    os.kill(system.driver.popen.pid, signal.SIGCONT)
    assert wait_for(lambda: _status(cap).state == "fault", 20, cap), system.driver.output()[-2000:]
    assert _status(cap).counters["reflexes"] == reflexes + 1
    assert "communication_constraints_violation" in _status(cap).message, _status(cap).message
    faulted = lambda: cap.states[-1].holding and cap.robot and "robot fault" in cap.robot[-1].hold_reason  # noqa: E731
    assert wait_for(faulted, 5, cap)
    assert cap.robot[-1].state == "fault"
    assert system.driver.popen.poll() is None
    recover = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "robot", "recover", "--robot", ROBOT, "--connect", system.endpoint],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert recover.returncode == 0, recover.stderr
    assert recover.stdout.startswith("recovered from:") and "communication_constraints" in recover.stdout
    assert wait_for(lambda: _status(cap).state == "running" and not cap.states[-1].holding, 30, cap), _status(cap)
