"""Torque mode in the live system (Section V at 3 ms): the paper's scenario played by
`esb up --in-process --mode torque` (simulator, camera, vision, controller and recorder stepped as a lockstep run
steps them, in one process: the same recording as `esb up --lockstep`'s, tests/test_inprocess_identical.py), judged
from its recording; and the controller killed in a real-time torque run over Zenoh (processes), where the
simulator's watchdog holds the arm (a damped joint impedance) and its joint speeds decay.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from e2e_system import (
    Capture,
    Process,
    free_port,
    in_process_env,
    in_process_up,
    log_info_json,
    play,
    python_module,
    recorded,
    service_env,
    wait_for,
)

from esb_robots import iiwa7 as iiwa
from esb_robots import scenario, scenario_path
from esb_runtime import client, topics
from esb_runtime.msgs import esb_pb2 as pb

pytestmark = [pytest.mark.integration, pytest.mark.slow]

UNTIL = 33.0  # paper_short's whole timeline
TOP_H_TOL = 1e-2  # the bound on the top task's |h| at each segment's end
WATCHDOG_CYCLES = 5
CYCLE_S = 0.003


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("torque")
    log = tmp / "torque.mcap"
    play(in_process_up("paper_short", UNTIL, log, "--mode", "torque"), in_process_env(), tmp / "esb_up.out")
    messages = recorded(log, topics.DEFAULT_ROBOT, topics.CONTROLLER_STATUS, topics.JOINT_STATE, topics.ROBOT_STATUS)
    statuses, states = messages[topics.CONTROLLER_STATUS.name], messages[topics.JOINT_STATE.name]
    robot = messages[topics.ROBOT_STATUS.name]
    return {"info": log_info_json(log), "statuses": statuses, "states": states, "robot": robot}


def test_the_run_was_in_torque_mode_without_a_hold(lockstep_run):
    info, statuses, states = lockstep_run["info"], lockstep_run["statuses"], lockstep_run["states"]
    assert info["mode"] == "torque" and {s.mode for s in statuses} == {pb.JOINT_MODE_TORQUE}
    robot = lockstep_run["robot"]
    assert {r.mode for r in robot} == {pb.JOINT_MODE_TORQUE} and max(r.wrong_mode_commands for r in robot) == 0
    assert info["cycles"]["holds"] == [] and not any(s.holding for s in states)
    assert [s["stack"] for s in info["segments"]] == ["empty", "p1 < v", "p1 < z3 < v", "p1 < p2 < v", "p2 < p1 < v"]


def test_the_top_task_of_every_stack_reaches_its_set_by_the_segment_s_end(lockstep_run):
    for segment in lockstep_run["info"]["segments"][1:]:
        top = segment["top_task"]
        assert abs(segment["h_end"][top]) <= TOP_H_TOL, (segment["stack"], top, segment["h_end"])


def test_the_torque_never_exceeds_its_bound_and_no_joint_its_limit(lockstep_run):
    statuses, states = lockstep_run["statuses"], lockstep_run["states"]
    tau = np.array([s.torque for s in statuses])
    limits = np.array([s.torque_limit for s in statuses])
    np.testing.assert_array_equal(limits, np.tile(iiwa.TORQUE_LIMITS, (len(tau), 1)))
    assert (np.abs(tau) <= iiwa.TORQUE_LIMITS + 1e-9).all(), np.abs(tau).max(axis=0)
    applied = np.array([s.effort for s in states])
    assert (np.abs(applied) <= iiwa.TORQUE_LIMITS + 1e-9).all()
    q = np.array([s.position for s in states])
    assert (np.abs(q) < iiwa.POSITION_LIMITS).all()
    assert all(segment["min_safety_h"] > 0 for segment in lockstep_run["info"]["segments"])  # the scenario's limits


def test_the_torque_is_continuous_through_the_transitions(lockstep_run):
    statuses = [s for s in lockstep_run["statuses"] if s.header.stamp > 1.2]  # after the first blend's start
    tau = np.array([s.torque for s in statuses])
    step = np.abs(np.diff(tau, axis=0)).max(axis=1)  # the largest per-cycle change of any joint [Nm]
    blending = np.array([s.transition_progress < 1.0 for s in statuses[1:]])
    assert blending.sum() > 1000  # three 1.5 s blends: 1,500 cycles
    assert step[blending].max() <= 2.0 * step[~blending].max(), (step[blending].max(), step[~blending].max())


@pytest.fixture(scope="module")
def realtime_torque(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("torque_rt")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = service_env(endpoint)
    procs: dict[str, Process] = {}
    try:
        procs["router"] = Process(
            python_module("esb_supervisor", "router", "--listen", endpoint), env, tmp / "router.log"
        )
        with Capture(endpoint) as capture:
            args = ("--mode", "torque", "--camera-hz", "0", "--watchdog-cycles", str(WATCHDOG_CYCLES))
            procs["simulator"] = Process(python_module("esb_simulator", *args), env, tmp / "simulator.log")
            procs["controller"] = Process(python_module("esb_controller", "--mode", "torque"), env, tmp / "ctl.log")
            names = {"simulator", "controller"}
            assert wait_for(
                lambda: not names - client.alive_services(capture.session, topics.DEFAULT_ROBOT, timeout=0.5), 90
            ), {n: p.output()[-2000:] for n, p in procs.items()}
            key = topics.controller_request_key()
            for spec in scenario.load(scenario_path("paper_short")).all_tasks:
                client.command(capture.session, key, "task.add", json.dumps(spec), timeout=5.0)
            client.command(capture.session, key, "stack.set", "p1 < z3", timeout=5.0)  # raises when rejected
            yield capture, procs, endpoint
    finally:
        for proc in reversed(list(procs.values())):
            proc.stop()


def test_killing_the_controller_in_a_torque_run_holds_the_arm_and_its_speeds_decay(realtime_torque):
    capture, procs, endpoint = realtime_torque
    assert wait_for(lambda: capture.states and np.abs(capture.states[-1][1].velocity).max() > 0.05, 20, capture)
    assert not capture.states[-1][1].holding
    status = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "status", "--connect", endpoint],
        capture_output=True,
        text=True,
        env=service_env(endpoint),
        timeout=60,
    )
    assert "mode torque" in status.stdout and "  torque [Nm]: " in status.stdout, status.stdout + status.stderr
    assert "bounds acting: none" in status.stdout
    procs["controller"].kill()
    assert wait_for(lambda: capture.states[-1][1].holding, 5, capture), "the simulator did not hold"
    last_cmd = capture.commands[-1][1]
    assert last_cmd.WhichOneof("command") == "torque" and len(last_cmd.torque.tau) == 7
    first_hold = next(m for _, m in capture.states if m.holding and m.header.seq > last_cmd.state_seq)
    held_after = (first_hold.header.seq - last_cmd.state_seq) * CYCLE_S
    assert held_after <= (WATCHDOG_CYCLES + 1) * CYCLE_S, f"held {held_after * 1e3:.0f} ms after the last command"
    assert "fresh command" in capture.hold_reason(first_hold)
    speed_at_hold = np.abs(first_hold.velocity).max()
    wait_for(lambda: False, 1.0, capture)  # one second of the hold
    later = [m for _, m in capture.states if m.header.seq > first_hold.header.seq]
    assert later and all(m.holding for m in later)
    q = np.array([m.position for m in later])
    assert (np.abs(q) < iiwa.POSITION_LIMITS).all()
    final_speed = np.abs(later[-1].velocity).max()
    assert final_speed < 0.1 * max(speed_at_hold, 0.05), (speed_at_hold, final_speed)
