"""`esb obstacle` against a running system (`esb up --lockstep --no-camera`, every service its own process over Zenoh):
an obstacle added at run time (the CLI), a distance task naming it, then a move that sweeps it through the hand at
5 cm/s: the arm gives way and d stays >= d_min - 1 mm for the whole run (`esb log info --json`); removing the obstacle
while the task names it is refused in one line; the log's 3D scene draws it and its events are recorded."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from e2e_system import Process, free_port, lockstep_up, log_info_json, service_env, up_env

from esb_runtime import client, topics
from esb_runtime.session import SessionConfig, open_session

D_MIN = 0.03  # [m]
UNTIL = 20.0  # [s] of simulation: lockstep runs ahead of the CLI commands (2 to 3x real time without a camera)
SPEED = 0.05  # [m/s] of the ball towards the hand
SCENARIO = """
name: hold
model: iiwa7
tasks:
  - {name: hold, type: position, frame: ee, target: [0.574, 0.0, 0.737], k: 20.0, gain: 2.0}
timeline:
  - {time: 0, stack: hold}
until: 20
"""


def esb(endpoint: str, *words: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "esb_supervisor", *words, "--connect", endpoint]
    return subprocess.run(command, capture_output=True, text=True, env=service_env(endpoint), timeout=60)


def connect(endpoint: str, timeout: float = 60.0) -> zenoh.Session:
    """A client session of the router `esb up` starts, once it listens."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return open_session(SessionConfig.from_network(connect=[endpoint], mode="client"))
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


@pytest.mark.integration
def test_an_obstacle_added_and_moved_at_run_time_is_kept_away_and_recorded(tmp_path: Path):
    from esb_tools.logs.read import open_log

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    scenario, log = tmp_path / "hold.yaml", tmp_path / "run.mcap"
    scenario.write_text(SCENARIO)
    up = Process(lockstep_up(scenario, UNTIL, log, endpoint, "--no-camera"), up_env(), tmp_path / "up.out")
    try:
        session = connect(endpoint)
        key = topics.controller_request_key(topics.DEFAULT_ROBOT)
        try:
            client.command(session, key, "obstacle.list", timeout=60)  # the controller is up
            added = esb(endpoint, "obstacle", "add", "ball", "--shape", "sphere", "--size", "0.05",
                        "--position", "0.574", "0.25", "0.737")  # fmt: skip
            assert added.returncode == 0, added.stderr
            spec = {"name": "clear", "type": "distance", "obstacle": "ball", "d_min": D_MIN}
            client.command(session, key, "task.add", json.dumps(spec))
            # None until the controller's first state: `esb up` starts the simulator once the scenario is installed
            now = client.command(session, key, "status")["sim_time"]
            deadline = time.monotonic() + 60
            while now is None and time.monotonic() < deadline:
                time.sleep(0.05)
                now = client.command(session, key, "status")["sim_time"]
            assert now is not None, "the controller got no joint state within 60 s"
            # the sweep reaches the hand 5 s after `now`: 7 s leave room for the commands on a loaded machine
            assert now < UNTIL - 7.0, f"the run is at {now} s already: too little of it left to sweep the ball"
            # from where it is now, towards the hand and past it: p(t) = start + v t, continuous at `now`
            start = [0.574, 0.25 + SPEED * now, 0.737]
            sweep = {"name": "ball", "position": {"type": "linear", "start": start, "velocity": [0, -SPEED, 0]}}
            client.command(session, key, "obstacle.move", json.dumps(sweep))
            refused = esb(endpoint, "obstacle", "remove", "ball")
            assert refused.returncode == 2 and "clear" in refused.stderr, refused.stderr
            assert len(refused.stderr.strip().splitlines()) == 1, refused.stderr
        finally:
            session.close()
        up.popen.wait(120)
        assert up.popen.returncode == 0, up.output()
    finally:
        up.stop()
    info = log_info_json(log)
    least = min(s["min_distance"]["clear"] for s in info["segments"] if "clear" in s.get("min_distance", {}))
    assert least >= D_MIN - 1e-3, info["segments"]
    assert least < D_MIN + 0.02, "the ball never came near: the test would not see d_min crossed"
    kinds = [e["kind"] for e in info["timeline"]["events"]]
    assert "obstacle_added" in kinds and "obstacle_moved" in kinds, kinds
    drawn = set()
    with open_log(log) as read:
        for m in read.messages():
            if m.schema == "foxglove.SceneUpdate" and m.decoded is not None:
                drawn.update(e.id for e in m.decoded.entities)
    assert "obstacle/ball" in drawn
