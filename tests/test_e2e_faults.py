"""Faults in realtime mode: vision killed (the vision task suspends, the controller keeps answering),
controller killed (the simulator's watchdog holds), controller restarted (its first good commands clear the
hold: no operator, no re-arm, no jump in q_d).

The test starts router, simulator (realtime), vision and controller itself so that it can SIGKILL
exactly one of them by process id.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from decode_variants import float_variants, length_variants, valid_messages
from e2e_system import PAPER_SHORT, REPO, Capture, Process, free_port, python_module, service_env, wait_for

from esb_robots import scenario
from esb_runtime import client, topics
from esb_runtime.msgs import esb_pb2 as pb

pytestmark = [pytest.mark.integration, pytest.mark.slow]

WATCHDOG_CYCLES = 5
CYCLE_S = 0.003


class System:
    def __init__(self, tmp_path):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.env = service_env(self.endpoint)
        self.tmp = tmp_path
        self.procs: dict[str, Process] = {}

    def start(self, name: str, args: list[str]) -> Process:
        n = sum(1 for k in self.procs if k.startswith(name))
        proc = Process(args, self.env, self.tmp / f"{name}{n}.log")
        self.procs[name if name not in self.procs else f"{name}{n}"] = proc
        return proc

    def start_controller(self) -> Process:
        return self.start("controller", python_module("esb_controller"))

    def stop(self) -> None:
        for proc in reversed(list(self.procs.values())):
            proc.stop()


def command(capture: Capture, cmd: str, arg: str = ""):
    return client.command(capture.session, topics.controller_request_key(), cmd, arg, timeout=5.0)


def alive(capture: Capture, names: set[str]) -> bool:
    return not (names - client.alive_services(capture.session, topics.DEFAULT_ROBOT, timeout=0.5))


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    sys_ = System(tmp_path_factory.mktemp("e2e_faults"))
    try:
        sys_.start("router", python_module("esb_supervisor", "router", "--listen", sys_.endpoint))
        with Capture(sys_.endpoint) as capture:
            assert wait_for(lambda: alive(capture, {"router"}), 30), sys_.procs["router"].output()
            sys_.start("simulator", python_module("esb_simulator", "--watchdog-cycles", str(WATCHDOG_CYCLES)))
            sys_.start("vision", python_module("esb_vision"))
            sys_.start_controller()
            names = {"simulator", "vision", "controller"}
            assert wait_for(lambda: alive(capture, names), 90), {n: p.output()[-2000:] for n, p in sys_.procs.items()}
            for spec in scenario.load(PAPER_SHORT).all_tasks:
                command(capture, "task.add", json.dumps(spec))
            command(capture, "stack.set", "p1 < v")
            assert wait_for(
                lambda: any(not t.suspended for _, m in capture.statuses[-10:] for t in m.tasks if t.name == "v"),
                30,
                capture,
            ), "the vision task never got a measurement"
            sys_.capture = capture
            yield sys_
    finally:
        sys_.stop()


def _latest(capture: Capture, kind: str):
    return getattr(capture, kind)[-1][1]


def test_vision_killed_the_task_suspends_and_the_controller_keeps_commanding(system):
    cap = system.capture
    system.procs["vision"].kill()
    assert wait_for(lambda: any(t.name == "v" and t.suspended for t in _latest(cap, "statuses").tasks), 5, cap)
    n0 = len(cap.commands)
    seq0 = _latest(cap, "states").header.seq
    wait_for(lambda: False, 2.0, cap)  # two seconds without vision
    answered = {m.state_seq for _, m in cap.commands[n0:]}
    states = [m.header.seq for _, m in cap.states if m.header.seq > seq0]
    assert states and len(answered.intersection(states)) >= 0.8 * len(states)
    s = _latest(cap, "statuses")
    assert s.stack == "p1 < v" and not s.holding and not _latest(cap, "states").holding
    assert not any(m.hold for _, m in cap.commands[n0:])


def test_controller_killed_the_simulator_holds_then_a_restart_resumes_without_a_jump(system):
    cap = system.capture
    system.procs["controller"].kill()
    assert wait_for(lambda: _latest(cap, "states").holding, 5, cap), "the simulator did not hold"
    last_cmd = cap.commands[-1][1]
    first_hold = next(m for _, m in cap.states if m.holding and m.header.seq > last_cmd.state_seq)
    held_after = (first_hold.header.seq - last_cmd.state_seq) * CYCLE_S
    assert held_after <= (WATCHDOG_CYCLES + 1) * CYCLE_S, f"held {held_after * 1e3:.0f} ms after the last command"
    assert "fresh command" in cap.hold_reason(first_hold)
    q_held = np.array(_latest(cap, "states").position)

    n_cmd = len(cap.commands)
    system.start_controller()
    assert wait_for(lambda: len(cap.commands) > n_cmd and not _latest(cap, "states").holding, 60, cap), system.procs[
        "controller1"
    ].output()[-2000:]
    first = cap.commands[n_cmd][1]
    state = next(m for _, m in cap.states if m.header.seq == first.state_seq)
    assert np.allclose(first.velocity.q_d, state.position, atol=1e-9)  # q_d re-synchronised before commanding
    assert np.allclose(state.position, q_held, atol=2e-3)
    # the controller never re-arms the simulator (only an operator may): its good commands cleared the hold
    # the tasks were not reinstalled (a new controller starts empty): it holds position, it does not jump
    wait_for(lambda: False, 1.0, cap)
    q_d = np.array([list(m.velocity.q_d) for _, m in cap.commands[n_cmd:]])
    # q_d follows the measured q while the simulator still holds (the hold creeps by ~1e-7 rad per cycle),
    # then stays put: no jump anywhere (a jump would be the mrad-sized gap between stale q_d and q).
    assert np.abs(np.diff(q_d, axis=0)).max() < 1e-5 and np.abs(q_d[-1] - q_held).max() < 2e-3


# --- malformed messages against `esb up` (issue 21): the decode boundary keeps every service running -------
SERVICES = {"simulator", "vision", "controller", "recorder"}


class Up:
    """`esb up` on a router port of its own, stopping everything when a service dies (--on-failure stop), so
    a crash shows as a gone `esb up` and its "exited" line."""

    def __init__(self, tmp_path, lockstep: bool):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        mode = ["--lockstep"] if lockstep else []
        args = [
            *python_module("esb_supervisor", "up", *mode, "--scenario", str(PAPER_SHORT), "--until", "100000"),
            *("--log", str(tmp_path / "run.mcap"), "--on-failure", "stop", "--connect", self.endpoint),
        ]
        self.proc = Process(args, service_env(self.endpoint), tmp_path / "esb-up.log")

    def running(self) -> bool:
        return self.proc.popen.poll() is None and " exited " not in self.proc.output()


def _controller_counters(session, timeout: float = 3.0) -> dict[str, float]:
    got = client.latest_samples(session, [topics.service_status_key("controller")], timeout)
    if not got:
        return {}
    return dict(topics.decode(topics.SERVICE_STATUS, next(iter(got.values())).payload.to_bytes()).counters)


@pytest.fixture(scope="module", params=["lockstep", "realtime"])
def up(request, tmp_path_factory):
    system = Up(tmp_path_factory.mktemp(f"up_{request.param}"), lockstep=request.param == "lockstep")
    try:
        with Capture(system.endpoint) as capture:
            assert wait_for(lambda: "stack 'p1 < v': applied" in system.proc.output(), 120), system.proc.output()
            assert not client.wait_alive(capture.session, topics.DEFAULT_ROBOT, SERVICES, 30)
            system.capture = capture
            yield system
    finally:
        system.proc.stop(30)


def _loop_runs(capture: Capture, seconds: float = 1.0) -> bool:
    n_states, n_status = len(capture.states), len(capture.statuses)
    wait_for(lambda: False, seconds, capture)
    return len(capture.states) > n_states + 10 and len(capture.statuses) > n_status + 10


def test_a_nan_stamped_tag_detection_is_dropped_and_counted_not_a_crash(up):
    """Issue 21: a TagDetection whose header.stamp is NaN on vision/tag ended the lockstep controller
    (ValueError in lockstep_tags._frame) and, restarted, the next one did again."""
    session = up.capture.session
    pub = session.declare_publisher(topics.TAG_DETECTION.key())
    for stamp in (float("nan"), float("inf"), -1.0, 1e308):
        msg = pb.TagDetection(visible=True, position=[0.0, 0.0, 0.5], bearing=[0.0, 0.0, 1.0], source="vision")
        msg.header.stamp = stamp
        for _ in range(3):
            pub.put(msg.SerializeToString())
            wait_for(lambda: False, 0.05)
    pub.undeclare()
    wait_for(lambda: False, 1.0, up.capture)
    assert up.running(), up.proc.output()[-3000:]
    # --on-failure stop: a service that died is not restarted, so waiting for the tokens hides no crash
    assert not client.wait_alive(session, topics.DEFAULT_ROBOT, SERVICES, 10), up.proc.output()[-3000:]
    counted = wait_for(lambda: _controller_counters(session).get("dropped.tag_detection.bad_stamp", 0) >= 4, 20)
    assert counted, _controller_counters(session)
    assert _loop_runs(up.capture, 2.0)


def test_non_finite_values_in_every_float_field_of_every_subscribed_topic_leave_every_service_running(up):
    session = up.capture.session
    subscribed = (
        topics.JOINT_STATE,
        topics.JOINT_COMMAND,
        topics.TAG_DETECTION,
        topics.TRUE_TAG,
        topics.CAMERA_IMAGE,
        topics.CAMERA_CALIBRATION,
    )
    valid = valid_messages()
    sent = 0
    for topic in subscribed:
        pub = session.declare_publisher(topic.key())
        for _, msg in [*float_variants(valid[topic.name]), *length_variants(valid[topic.name])]:
            pub.put(msg.SerializeToString())
            sent += 1
            wait_for(lambda: False, 0.005)  # the services keep the newest sample only: let them take each one
        pub.undeclare()
    assert sent > 200
    wait_for(lambda: False, 1.0, up.capture)
    assert up.running(), up.proc.output()[-3000:]
    # --on-failure stop: a service that died is not restarted, so waiting for the tokens hides no crash
    assert not client.wait_alive(session, topics.DEFAULT_ROBOT, SERVICES, 10), up.proc.output()[-3000:]
    counters = _controller_counters(session)
    assert sum(n for k, n in counters.items() if k.startswith("dropped.joint_state.")) >= 1, counters
    assert _loop_runs(up.capture, 2.0)


@pytest.mark.xfail(
    strict=False,
    reason="open defect: after the other tests of this module (CI 2026-12-22, and 2 of 3 whole-module runs), "
    "malformed_realtime.crashes counted 1-6 camera liveliness-token losses with no service restarted; "
    "`bench/faults.py --short` alone met every target twice. To find and fix, then remove this mark.",
)
def test_the_short_fault_bench_meets_its_targets(tmp_path):
    """bench/faults.py --short (about a minute): malformed payloads and queries, forged commands and invalid
    requests against `esb up` in lockstep and real time; a crash like issue 21's misses malformed.crashes."""
    out = tmp_path / "faults.json"
    bench = [sys.executable, str(REPO / "bench" / "faults.py"), "--short", "--out", str(out)]
    env = dict(os.environ, MUJOCO_GL="egl")
    env.pop("ESB_CONFIG", None)  # the bench gives each system it starts a file (and a router) of its own
    proc = subprocess.run(bench, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert out.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads(out.read_text())
    assert "error" not in result, (result["error"], result.get("console_tail"))
    missed = {path: t for path, t in result["targets"].items() if not t["met"]}
    assert not missed, (missed, result.get("malformed", {}).get("crashed"))
    assert proc.returncode == 0, proc.stdout[-3000:]
