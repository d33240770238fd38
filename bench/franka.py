"""The FR3 driver over franka-sim (issue 24): how fast its loop runs and how it holds.

    .venv/bin/python bench/franka.py [--out results/franka.json] [--rt-priority N]

Two runs, each with franka-sim on a loopback address of its own, enforcing the FCI's communication constraints
(20 lost commands in a row end the motion with a reflex, as on the robot):

* nominal: `esb up --model fr3 --driver franka` plays the default FR3 scenario (common/esb_robots/scenarios/
  fr3.yaml) to its end, recorded; from the driver's statuses in the log: rate_hz (libfranka cycles per wall
  second), libfranka's control_command_success_rate (median and minimum), missed_cycles, the round trip (state at
  the driver -> the command answering it written to libfranka, p50 and p99), the driver's own time per cycle,
  reflexes; and the segments as `esb log info --json` gives them (each top task's h at its segment's end);
* kill: franka-sim, router, driver and controller as processes, the stack "p1" set; the controller is killed
  (SIGKILL) and hold_ms is the time from the state its last command answered to the first holding state, in
  3 ms cycles (hold_robot_clock_ms: the same on the robot's clock).

Targets (the issue's): success rate >= 0.99 median and >= 0.95 minimum, no reflex, every top task |h| <= 1e-2 at
its segment's end, holding within 18 ms of a controller kill. franka-sim is itself a Python program pacing MuJoCo
at 1 ms: where the machine is loaded it runs slower than real time, and rate_hz is then its rate, not the
driver's (the driver's own time per cycle, loop_p99_us, says whether the driver would hold 1 kHz).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zenoh
from bench_support import free_port, write_results

import esb_robots
from esb_robots import scenario
from esb_runtime import client, topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.session import SessionConfig, open_session
from esb_tools.logs.read import LogFile

ROBOT = "fr3"
TOP_H_TOL = 1e-2
HOLD_MS_TARGET = 18.0
FLOAT32_EPS = 1e-6  # libfranka's control_command_success_rate is a float32 (0.95 reads 0.9499999880)
PY = [sys.executable, "-m"]


def sim_host() -> str:
    rng = random.Random(time.time_ns())
    return f"127.{rng.randint(1, 254)}.{rng.randint(1, 254)}.{rng.randint(2, 254)}"


def start(args: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        args, env=env, stdin=subprocess.DEVNULL, stdout=log.open("w"), stderr=subprocess.STDOUT, start_new_session=True
    )


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def env_for(endpoint: str, host: str, folder: Path) -> dict[str, str]:
    """The environment of the processes started by hand: ESB_CONFIG names a system file of one FR3 on the driver
    at `host`, whose router is `endpoint` and whose scenario has no tasks (the bench adds them)."""
    (folder / "no_tasks.yaml").write_text("tasks: []\n")
    robot = {"model": "fr3", "driver": "franka", "franka": {"ip": host}, "scenario": str(folder / "no_tasks.yaml")}
    path = folder / "system.json"
    path.write_text(json.dumps({"robots": [robot], "network": {"router": endpoint}}))
    return dict(os.environ, ESB_CONFIG=str(path), PYTHONUNBUFFERED="1")


def nominal(tmp: Path, rt_priority: int | None) -> dict:
    host, endpoint, log = sim_host(), f"tcp/127.0.0.1:{free_port()}", tmp / "fr3.mcap"
    env = {k: v for k, v in os.environ.items() if k != "ESB_CONFIG"}  # esb up: its flags over the default
    sim = start([*PY, "esb_supervisor", "franka-sim", "--host", host, "--enforce-comm-constraints"], env, tmp / "sim")
    try:
        up = [*PY, "esb_supervisor", "up", "--model", "fr3", "--driver", "franka", "--robot-ip", host]
        up += ["--log", str(log), "--on-failure", "stop", "--connect", endpoint]
        up += ["--rt-priority", str(rt_priority)] if rt_priority is not None else []
        done = subprocess.run(up, env=env, capture_output=True, text=True, timeout=900)
        if done.returncode != 0:
            raise SystemExit(f"bench/franka.py: esb up failed:\n{done.stdout[-3000:]}\n{done.stderr[-2000:]}")
    finally:
        stop(sim)
    info = subprocess.run([*PY, "esb_supervisor", "log", "info", str(log), "--json"], capture_output=True, text=True)
    segments = json.loads(info.stdout)["segments"]
    with LogFile(log) as mcap:
        statuses = [m.decoded for m in mcap.messages([topics.service_status_key("franka", ROBOT)]) if m.decoded]
    running = [s for s in statuses if s.state in ("running", "holding", "waiting") and s.counters["cycles"] > 0]
    c = [dict(s.counters) for s in running[1:]]  # the first report covers the connection's start-up

    def series(name: str) -> np.ndarray:
        return np.array([x[name] for x in c if name in x], float)

    last = dict(statuses[-1].counters)
    rates = series("success_rate")
    return {
        "rate_hz": float(np.median(series("rate_hz"))),
        "control_command_success_rate": {
            "median": float(np.median(rates)),
            "min": float(min(rates.min(), series("success_rate_min").min())),
        },
        "missed_cycles": int(last["missed_cycles"]),
        "cycles": int(last["cycles"]),
        "round_trip_p50_us": float(np.median(series("round_trip_p50_us"))),
        "round_trip_p99_us": float(np.median(series("round_trip_p99_us"))),
        "driver_loop_us": {
            "p50": float(np.median(series("loop_p50_us"))),
            "p99": float(np.median(series("loop_p99_us"))),
            "max": float(series("loop_max_us").max()),
        },
        "reflexes": int(last["reflexes"]),
        "holds": int(last["holds"]),
        "segments": segments,
        "top_tasks_reached": all(abs(s["h_end"][s["top_task"]]) <= TOP_H_TOL for s in segments[1:]),
    }


def kill(tmp: Path) -> dict:
    host, endpoint = sim_host(), f"tcp/127.0.0.1:{free_port()}"
    env = env_for(endpoint, host, tmp)
    procs = [start([*PY, "esb_supervisor", "franka-sim", "--host", host, "--enforce-comm-constraints"], env, tmp / "s")]
    procs.append(start([*PY, "esb_supervisor", "router", "--robot", ROBOT, "--listen", endpoint], env, tmp / "r"))
    try:
        with open_session(SessionConfig(connect=[endpoint])) as session:
            states = session.declare_subscriber(topics.JOINT_STATE.key(ROBOT), zenoh.handlers.FifoChannel(100_000))
            commands = session.declare_subscriber(topics.JOINT_COMMAND.key(ROBOT), zenoh.handlers.FifoChannel(100_000))
            robot = session.declare_subscriber(topics.ROBOT_STATUS.key(ROBOT), zenoh.handlers.FifoChannel(1000))
            procs.append(start([*PY, "esb_franka"], env, tmp / "driver"))  # its address: the file's
            controller = start([*PY, "esb_controller", "--tag-source", "simulator"], env, tmp / "controller")
            procs.append(controller)
            deadline = time.monotonic() + 120
            while {"franka", "controller"} - client.alive_services(session, ROBOT, timeout=0.5):
                if time.monotonic() > deadline:
                    raise SystemExit("bench/franka.py: driver or controller not alive after 120 s")
            key = topics.controller_request_key(ROBOT)
            for spec in scenario.load(esb_robots.SCENARIO_DIR / "fr3.yaml").all_tasks:
                client.command(session, key, "task.add", json.dumps(spec), timeout=10.0)
            client.command(session, key, "stack.set", "p1", timeout=10.0)
            got_states: list[pb.JointState] = []
            got_commands: list[pb.JointCommand] = []
            got_robot: list[pb.RobotStatus] = []

            def drain() -> None:
                while (s := states.try_recv()) is not None:
                    got_states.append(topics.decode(topics.JOINT_STATE, s.payload.to_bytes()))
                while (s := commands.try_recv()) is not None:
                    got_commands.append(topics.decode(topics.JOINT_COMMAND, s.payload.to_bytes()))
                while (s := robot.try_recv()) is not None:
                    got_robot.append(topics.decode(topics.ROBOT_STATUS, s.payload.to_bytes()))

            deadline = time.monotonic() + 60
            while not (got_states and not got_states[-1].holding and len(got_commands) > 300):
                if time.monotonic() > deadline:
                    raise SystemExit("bench/franka.py: the driver never ran the controller's commands")
                time.sleep(0.05)
                drain()
            time.sleep(2.0)  # moving towards p1
            os.killpg(controller.pid, signal.SIGKILL)
            controller.wait(10)
            time.sleep(2.0)
            drain()
    finally:
        for proc in reversed(procs):
            stop(proc)
    last = got_commands[-1]
    answered = next(s for s in got_states if s.header.seq == last.state_seq)
    first_hold = next(s for s in got_states if s.holding and s.header.seq > last.state_seq)
    return {
        # the cycles from the state the last command answered to the first holding state, 3 ms each (as the
        # simulator's test counts them), and the same on the robot's clock (cycles libfranka lost included)
        "hold_ms": (first_hold.header.seq - last.state_seq) * round(topics.CYCLE_S * 1e3),
        "hold_robot_clock_ms": round((first_hold.header.stamp - answered.header.stamp) * 1e3, 3),
        "hold_cycles": first_hold.header.seq - last.state_seq,
        "hold_reason": next(
            (r.hold_reason for r in got_robot if r.holding and r.header.seq >= first_hold.header.seq), ""
        ),  # why: the robot's status (robot/status), published at the state it is about
        "speed_after_2_s": float(np.abs(got_states[-1].velocity).max()),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=Path("results/franka.json"))
    p.add_argument("--rt-priority", type=int, default=None, help="esb up --rt-priority (default: esb up's)")
    args = p.parse_args()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-franka-") as folder:
        tmp = Path(folder)
        run = nominal(tmp, args.rt_priority)
        held = kill(tmp)
    rate = run["control_command_success_rate"]
    result = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "load_before": load_before},
        "load_after": os.getloadavg(),
        **run,
        **held,
        "targets": {
            "success_rate_median_ge_0.99": rate["median"] >= 0.99 - FLOAT32_EPS,
            "success_rate_min_ge_0.95": rate["min"] >= 0.95 - FLOAT32_EPS,
            "no_reflex": run["reflexes"] == 0,
            "top_tasks_within_1e-2": run["top_tasks_reached"],
            "hold_within_18_ms": held["hold_ms"] <= HOLD_MS_TARGET,
        },
    }
    write_results(args.out, result)
    print(json.dumps({k: v for k, v in result.items() if k != "segments"}, indent=2))
    return 0 if all(result["targets"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
