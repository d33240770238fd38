"""The whole system under `docker compose`: built offline, secured by the router's ACL, fault-tested.

One compose project (unique name, temporary secrets and logs) runs through the tests of this module in
order: it starts with a logs folder the services' user cannot write (as `mkdir -p logs` by root makes it),
with the real-time override where the host needs it (docker_support.RT_GROUP_SCHED); the short scenario
completes, the router, the simulator and the controller report SCHED_FIFO, sessions without rights are refused, a
vision network cut and a controller kill are survived, and `down` leaves nothing running and a complete
log. A second, small project without the recorder's credentials shows that `docker compose up` prints why
a service cannot start.
"""

from __future__ import annotations

import os
import subprocess
import threading
import time

import numpy as np
import pytest
from docker_support import Stack, build_image, finish, run

from esb_robots.iiwa7 import POSITION_LIMITS
from esb_runtime import topics
from esb_tools.logs.read import LogFile

pytestmark = [pytest.mark.docker, pytest.mark.slow, pytest.mark.timeout(1800)]

SCENARIO_TIMEOUT_S = 240  # paper_short is 33 s of simulation time


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    build_image()
    # Lockstep: the simulator waits for each command, so a busy CI machine does not trip the watchdog by
    # being late; a dead controller still makes it hold (each cycle then runs as a miss after 1 s).
    # logs_mode 0o755: the folder of whoever runs the tests (root in CI), not writable by uid 1000.
    system = {"robots": [{"scenario": "paper_short"}], "run": {"lockstep": True, "rt_priority": 50}}
    s = Stack(tmp_path_factory.mktemp("docker"), system, logs_mode=0o755)
    try:
        s.compose("up", "-d", timeout=300)
        yield s
    finally:
        s.down()


def test_up_every_service_healthy_and_the_scenario_completes(stack):
    stack.wait_healthy()
    assert stack.wait_exit("supervisor", SCENARIO_TIMEOUT_S) == 0, stack.compose("logs", "supervisor")
    played = stack.compose("logs", "supervisor")
    assert "stack 'p2 < p1 < v': applied" in played, played
    stack.wait_healthy()  # the others keep running after the scenario


def test_a_logs_folder_the_services_user_cannot_write_is_handed_to_it(stack):
    owner = os.stat(stack.logs)
    assert (owner.st_uid, owner.st_gid) == (1000, 1000), (owner.st_uid, owner.st_gid)
    if os.geteuid() != 1000:  # the folder was not the containers' user's: the entrypoint said what it did
        assert "its owner is now 1000:1000" in stack.compose("logs", "recorder")


def test_the_loop_and_the_router_report_sched_fifo_and_the_others_normal_scheduling(stack):
    status = stack.compose("run", "--rm", "supervisor", "esb", "status", timeout=120)
    rows = {line.split()[0]: line for line in status.splitlines() if line.split()[:1] and "  " in line}
    for service, priority in (("router", 52), ("simulator", 51), ("controller", 50)):
        assert f"SCHED_FIFO {priority}" in rows[service], status
    for service in ("vision", "recorder"):
        assert "normal" in rows[service], status
    assert "esb_controller: SCHED_FIFO 50 on" in stack.compose("logs", "controller")


def test_sessions_without_rights_are_refused(stack):
    watcher = stack.watch(12)
    anonymous = stack.probe("trespass", credentials=None)
    vision = stack.probe("trespass", credentials="vision")
    supervisor = stack.probe("trespass", credentials="supervisor")
    seen = finish(watcher)
    assert anonymous["open"] is False, anonymous  # no user/password: the router refuses the session
    assert vision["open"] and supervisor["open"]
    assert seen["commands"] > 0, "the watcher saw no joint commands at all: the test proves nothing"
    assert seen["impostor_commands"] == 0, seen  # only the controller may command the robot
    assert vision["stack_replies"] == 0, vision  # only the supervisor may change the stack...
    assert supervisor["stack_replies"] == 1, supervisor  # ...and it can


def _suspended(status: dict) -> bool:
    return "v" in status["suspended"]


def test_vision_network_cut_suspends_and_resumes_the_vision_task(stack):
    vision = stack.container("vision")
    # Cut once the probe watches: on a loaded CI host its container took more than 8 s to subscribe.
    watcher = stack.watch(28)
    time.sleep(2)
    cut = time.time_ns()
    run(["docker", "network", "disconnect", stack.network, vision])
    time.sleep(8)
    back = time.time_ns()
    run(["docker", "network", "connect", "--alias", "vision", stack.network, vision])
    seen = finish(watcher)
    statuses = seen["statuses"]
    before = [s for s in statuses if s["t"] < cut]
    during = [s for s in statuses if cut + 3e9 < s["t"] < back]
    after = [s for s in statuses if s["t"] > back + 8e9]
    assert before and during and after, (len(before), len(during), len(after))
    # At the cut the task steered. CI 2026-12-22 saw a suspension in the 8 s before it, cause not found (the
    # scenario had ended; the arm holds its last stack): this test is about the cut, not about that.
    assert not _suspended(before[-1]), "vision task suspended at the cut"
    assert all(_suspended(s) for s in during), "vision task not suspended while vision was cut off"
    assert not _suspended(after[-1]), "vision task still suspended after the reconnect"
    # The controller went on through the cut: its statuses kept coming. Usually the largest gap is a few tens
    # of ms; in 1 of 3 runs all traffic through the router stopped once for about the 1 s lease, while the
    # router gives up on the dead link: one such stall is allowed, not two. This is a lockstep run, paced by
    # the machine: on a loaded CI host fourteen 0.1-0.2 s gaps came in the 8 s of the cut, so a stall here
    # is one of over 0.5 s.
    stamps = np.array([s["t"] for s in statuses if cut < s["t"] < back]) / 1e9
    gaps = np.diff(stamps)
    assert len(stamps) > 100 and gaps.max() < 1.5 and np.sum(gaps > 0.5) <= 1, np.sort(gaps)[-3:]


def test_controller_kill_holds_the_robot_and_start_resumes_without_a_jump(stack):
    watcher = stack.watch(30)
    time.sleep(1)
    killed = time.time_ns()
    stack.compose("kill", "controller")
    time.sleep(10)
    started = time.time_ns()
    stack.compose("start", "controller")
    seen = finish(watcher)
    states = seen["states"]
    q = np.array([s["q"] for s in states])
    assert np.all(np.abs(q) <= POSITION_LIMITS), "a joint limit was exceeded"
    held = [s for s in states if killed < s["t"] < started and s["holding"]]
    assert held, "the simulator did not hold while the controller was dead"
    resumed = [s for s in states if s["t"] > started and not s["holding"]]
    assert resumed, "the simulator did not resume after the controller came back"
    # No jump in q_d across the resume: consecutive desired positions stay close.
    q_d = np.array([s["q_d"] for s in states if s["t"] > killed])
    assert np.abs(np.diff(q_d, axis=0)).max() < 0.02, np.abs(np.diff(q_d, axis=0)).max()


def test_down_leaves_no_container_and_a_complete_log(stack):
    stack.down()
    assert stack.project_containers() == []
    logs = sorted(stack.logs.glob("*.mcap"))
    assert len(logs) == 1, logs
    with LogFile(logs[0]) as log:  # raises unless the MCAP file is complete (summary written on SIGTERM)
        recorded = {c.topic for c in log.channels}
    for topic in topics.TOPICS:
        if topic not in (topics.SERVICE_STATUS, topics.TRUE_TAG):  # the true tag only without a camera
            assert topic.key() in recorded, f"{topic.key()} missing from the log"
    for service in ("router", "simulator", "camera", "vision", "controller", "recorder"):
        assert topics.service_status_key(service) in recorded


def test_a_service_that_cannot_start_says_why_in_the_output_of_compose_up(tmp_path):
    build_image()
    s = Stack(tmp_path, realtime=False)
    (s.secrets / "recorder" / "zenoh.json5").unlink()  # as if the credentials step had not been run
    up = subprocess.Popen(
        [*s.base, "up", "router", "recorder"], env=s.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    seen: list[str] = []
    reader = threading.Thread(target=lambda: seen.extend(up.stdout or ()), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not any("no Zenoh credentials" in line for line in seen):
            time.sleep(1)
    finally:
        up.terminate()
        s.down()
        up.wait(timeout=60)
    reason = [line for line in seen if "no Zenoh credentials" in line]
    assert reason and "recorder" in reason[0] and "gen_credentials.py" in reason[0], "".join(seen[-40:])
