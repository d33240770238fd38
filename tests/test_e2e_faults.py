"""Faults in realtime mode: vision killed (the vision task suspends, the controller keeps answering),
controller killed (the simulator's watchdog holds), controller restarted (its first good commands clear the
hold: no operator, no re-arm, no jump in q_d).

The test starts router, simulator (realtime), vision and controller itself so that it can SIGKILL
exactly one of them by process id.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from e2e_system import PAPER_SHORT, Capture, Process, free_port, python_module, service_env, wait_for

from esb_robots import scenario
from esb_runtime import client, topics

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
