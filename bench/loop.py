"""Realtime closed-loop figures with every service on this machine (`esb up`, no lockstep, paper_short).

    python bench/loop.py [--seconds 30] [--mode velocity|torque|both] [--rt-priority N] [--record]
                         [--out results/loop.json]

* cycle lateness: JointState publication interval minus the 3 ms period (simulator wall clock);
* round trip, at the simulator (the robot's view, JointState.command_latency_us): from the publication
  of state N to the arrival there of the command answering it;
* missed deadlines: states N whose answer was not applied in cycle N + 1 (JointState N + 1 does not
  carry command_state_seq N): the command came late, or never; and the same outside the simulator's holds
  (states_holding: how many states said the robot was held; service_restarts: how many times esb up
  restarted a service that died, from esb up's own lines, kept in esb_up_events);
* where the time goes, from ControllerStatus: receive_us (state publication -> taken by the controller
  loop) and cycle_us (taken -> command published); and the same round trip seen by this process
  (observer_round_trip_us: the command's arrival here);
* stack changes: the controller's first cycle in each new stack (cycle_us, step_us) and whether its
  command was applied in time, and the worst cycle of the first 10 there (and how many of them came late);
* camera frame -> tag: TagDetection.latency_ms (image receipt -> detection) and image time (the
  wall time of the joint state with the image's sim stamp) to the detection's arrival here.
Arrival times are taken in a Zenoh callback that only stores (time, bytes). --rt-priority is passed
to `esb up` (its default, SCHED_FIFO 50 for the controller and 51 for the simulator, when omitted; 0
for normal scheduling); this process runs at normal priority either way. --record runs the MCAP
recorder too (into a temporary file), as a plain `esb up` does.

--mode is passed to `esb up` (velocity by default); `both` runs velocity and then torque mode, the same
seconds each, so the two are compared on the machine as it was in that invocation. The results file keeps
velocity mode's figures at its top level (the keys readers have always found there) and torque mode's in a
`torque` block of the same keys; `modes` says which ran, and `torque_vs_velocity` puts the headline figures
of both side by side when both ran.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from bench_support import free_port, service_env, write_results

from esb_runtime import topics
from esb_runtime.modes import Mode
from esb_runtime.session import SessionConfig, open_session

REPO = Path(__file__).resolve().parents[1]
PERIOD_NS = 3_000_000
MODES = ("velocity", "torque", "both")
HEADLINE = (
    "round_trip_us",
    "missed_deadlines_percent",
    "missed_deadlines_outside_holds_percent",
    "states_holding",
    "service_restarts",
    "controller_step_us",
)


def _pct(values, unit: float = 1.0) -> dict[str, float]:
    a = np.asarray(values, float) / unit
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def measure(
    seconds: float, rt_priority: int | None = None, record: Path | None = None, mode: Mode = Mode.VELOCITY
) -> dict:
    """`seconds` [s] of `esb up --mode mode` with the paper's short scenario, analysed (analyse)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = service_env(endpoint, PYTHONUNBUFFERED="1")
    rt = [] if rt_priority is None else ["--rt-priority", str(rt_priority)]
    log = ["--log", str(record)] if record is not None else ["--no-log"]
    run = ["--scenario", "paper_short", "--until", "1000", "--mode", mode.value, *log, "--connect", endpoint, *rt]
    up = subprocess.Popen(
        [sys.executable, "-m", "esb_supervisor", "up", *run],  # this interpreter's esb, not PATH's
        env=env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    received: dict[str, list[tuple[int, bytes]]] = {"state": [], "command": [], "tag": [], "status": []}

    def sink(name):
        store = received[name]
        return lambda sample: store.append((time.time_ns(), sample.payload.to_bytes()))

    assert up.stdout is not None  # stdout=PIPE
    said: list[str] = []  # esb up's lines once the system is up
    # Go on reading what esb up says (stack changes, a service's death and restart): unread, the pipe fills
    # and esb up blocks on its next line.
    drain = threading.Thread(target=lambda: said.extend(up.stdout or ()), daemon=True)
    try:
        for line in up.stdout:  # wait for every service to be alive and the tasks to be installed
            if "added" in line and "task(s)" in line:
                break
            if up.poll() is not None:
                raise SystemExit("esb up exited before the system was up")
        drain.start()
        with open_session(SessionConfig(connect=[endpoint])) as session:
            subs = [
                session.declare_subscriber(topics.JOINT_STATE.key(), sink("state")),
                session.declare_subscriber(topics.JOINT_COMMAND.key(), sink("command")),
                session.declare_subscriber(topics.TAG_DETECTION.key(), sink("tag")),
                session.declare_subscriber(topics.CONTROLLER_STATUS.key(), sink("status")),
            ]
            time.sleep(seconds)
            for sub in subs:
                sub.undeclare()
    finally:
        os.killpg(up.pid, signal.SIGINT)
        try:
            up.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(up.pid, signal.SIGKILL)
    if drain.is_alive():
        drain.join(5)  # to esb up's last line
    result = analyse(received, seconds)
    result["mode"] = mode.value
    # esb up's own lines (stack changes, a service's exit and restart); the services' lines stay out: a
    # traceback or Zenoh's shutdown noise would bury them
    result["esb_up_events"] = [line.rstrip() for line in said if line.startswith("esb up:")]
    result["service_restarts"] = sum("; restarting in" in line for line in result["esb_up_events"])
    return result


def analyse(received: dict, seconds: float) -> dict:
    states = [(t, topics.decode(topics.JOINT_STATE, b)) for t, b in received["state"]]
    commands = [(t, topics.decode(topics.JOINT_COMMAND, b)) for t, b in received["command"]]
    tags = [(t, topics.decode(topics.TAG_DETECTION, b)) for t, b in received["tag"]]
    statuses = [topics.decode(topics.CONTROLLER_STATUS, b) for _, b in received["status"]]
    by_seq = {m.header.seq: m for _, m in states}
    answered = {m.command_state_seq: m.command_latency_us for m in by_seq.values() if m.command_state_seq}
    # State N counts once state N + 1 is here: answered in time if N + 1 applied N's answer.
    judged = [s for s in by_seq if s + 1 in by_seq]
    missed = sum(1 for s in judged if by_seq[s + 1].command_state_seq != s)
    # The same outside the simulator's holds: a dead controller's seconds of hold are one fault, not thousands
    # of late answers; the misses that led into a hold still count (its state N + 1 was not yet holding).
    running = [s for s in judged if not by_seq[s].holding and not by_seq[s + 1].holding]
    missed_running = sum(1 for s in running if by_seq[s + 1].command_state_seq != s)
    state_wall = {s: m.header.wall_ns for s, m in by_seq.items()}
    arrival: dict[int, int] = {}  # state seq -> wall time (ns) of the first command answering it
    for t, m in commands:
        arrival.setdefault(m.state_seq, t)
    observer_rtt = [arrival[s] - w for s, w in state_wall.items() if s in arrival]
    pub = np.array([m.header.wall_ns for _, m in states])
    lateness = np.clip(np.diff(pub) - PERIOD_NS, 0, None)
    stamp_to_wall = {round(m.header.stamp, 6): m.header.wall_ns for _, m in states}
    image_to_tag = [
        t - stamp_to_wall[round(m.header.stamp, 6)] for t, m in tags if round(m.header.stamp, 6) in stamp_to_wall
    ]
    return {
        "seconds": seconds,
        "states": len(states),
        "commands": len(commands),
        "tags": len(tags),
        "cycle_lateness_us": _pct(lateness, 1e3),
        "round_trip_us": _pct(list(answered.values())),
        "missed_deadlines": missed,
        "missed_deadlines_percent": 100.0 * missed / max(len(judged), 1),
        "missed_deadlines_outside_holds": missed_running,
        "missed_deadlines_outside_holds_percent": 100.0 * missed_running / max(len(running), 1),
        "controller_receive_us": _pct([m.receive_us for m in statuses if m.cycle_us]),
        "controller_cycle_us": _pct([m.cycle_us for m in statuses if m.cycle_us]),
        "controller_step_us": _pct([m.solve_us for m in statuses if m.solve_us]),
        "observer_round_trip_us": _pct(observer_rtt, 1e3),
        "tag_latency_ms": _pct([m.latency_ms for _, m in tags]),
        "image_to_tag_arrival_ms": _pct(image_to_tag, 1e6),
        "stack_change_cycles": _stack_changes(statuses, by_seq),
        "states_holding": sum(1 for _, m in states if m.holding),
        "targets": {"round_trip_p50_us": 600, "round_trip_p99_us": 1500, "missed_deadlines_percent": 0.5},
    }


FIRST_CYCLES = 10  # cycles after a stack change whose worst is reported


def _stack_changes(statuses: list, by_seq: dict) -> list[dict]:
    """The controller's first cycle in each new stack (its cost, and whether the simulator applied it in time)
    and the worst of its first FIRST_CYCLES cycles there (cycle_us, and how many of them were applied late)."""
    out, stack = [], None
    ordered = [m for m in sorted(statuses, key=lambda m: m.header.seq) if m.cycle_us]
    for i, m in enumerate(ordered):
        if stack is not None and m.stack != stack:
            after = by_seq.get(m.state_seq + 1)
            first = ordered[i : i + FIRST_CYCLES]
            late = [
                s
                for s in first
                if s.state_seq + 1 in by_seq and by_seq[s.state_seq + 1].command_state_seq != s.state_seq
            ]
            out.append(
                {
                    "stack": m.stack,
                    "stamp": round(m.header.stamp, 3),
                    "cycle_us": round(m.cycle_us, 1),
                    "step_us": round(m.solve_us, 1),
                    "in_time": None if after is None else after.command_state_seq == m.state_seq,
                    f"first_{FIRST_CYCLES}_worst_cycle_us": round(max(s.cycle_us for s in first), 1),
                    f"first_{FIRST_CYCLES}_worst_step_us": round(max(s.solve_us for s in first), 1),
                    f"first_{FIRST_CYCLES}_late": len(late),
                }
            )
        stack = m.stack
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="of each mode's run [s]")
    parser.add_argument(
        "--mode",
        choices=MODES,
        default="velocity",
        help="passed to esb up; both: velocity, then torque (default %(default)s)",
    )
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="N",
        help="passed to esb up (default: esb up's own, SCHED_FIFO 50; 0: normal scheduling)",
    )
    parser.add_argument("--record", action="store_true", help="run the MCAP recorder as well (temporary file)")
    parser.add_argument("--out", type=Path, default=REPO / "results" / "loop.json")
    args = parser.parse_args(argv)
    modes = [Mode.VELOCITY, Mode.TORQUE] if args.mode == "both" else [Mode(args.mode)]
    runs: dict[Mode, dict] = {}
    for mode in modes:  # one after the other, never together: both would share the 2 cores
        with tempfile.TemporaryDirectory() as tmp:
            record = Path(tmp) / "loop.mcap" if args.record else None
            runs[mode] = measure(args.seconds, args.rt_priority, record, mode)
    result = dict(runs.get(Mode.VELOCITY, {}))  # velocity mode at the top level, as before --mode
    if Mode.TORQUE in runs:
        result["torque"] = runs[Mode.TORQUE]
    if len(runs) == 2:
        result["torque_vs_velocity"] = {key: {mode.value: runs[mode][key] for mode in modes} for key in HEADLINE}
    result["modes"] = [mode.value for mode in modes]
    result["recorder"] = args.record
    result["rt_priority"] = args.rt_priority if args.rt_priority is not None else "esb up default (50)"
    write_results(args.out, result)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
