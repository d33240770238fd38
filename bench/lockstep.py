"""How fast lockstep runs: the paper's scenario with and without the camera, and where the wall time goes.

    python bench/lockstep.py [--scenario paper] [--until 110] [--only with_camera|without_camera]
                             [--in-process-only] [--out results/lockstep.json]

Runs `esb up --lockstep` (router, simulator, camera process, vision, controller, recorder as separate
processes over Zenoh on loopback) and `esb up --lockstep --no-camera` (no camera, no vision: the tag's true
pose from the simulator), each logged to a temporary MCAP file, and reads the figures from the log:

* sim_s, wall_s, speed: simulated seconds between the first and the last joint state, the wall time between
  their publications, and their ratio (simulated seconds per wall second); total_wall_s includes start-up
  and shut-down (the whole `esb up` command);
* per cycle, mean [us]: the simulator's physics, publishing the state, handing a frame over and waiting for
  the command (its status counters); the controller's taking the state (transport, receive_us), its answer
  (cycle_us, of which the ESB step solve_us) and the command's way back (the round trip the simulator measured,
  JointState.command_latency_us, minus the two);
* the camera's render time per frame and vision's detection time per frame (their status counters), and how
  long the simulator waited for the camera to take a snapshot and the controller for detections, in all.

Then the same two runs by `esb up --in-process` (esb_inprocess: every block in one process, the same cycles in the
same order), in the rows ``in_process.with_camera`` and ``in_process.without_camera``: the same figures (there is
no transport: state_transport and command_transport are the in-process hand-over), and cpu_s, the CPU time of
the `esb up` command (user + system, start-up included), with speed_cpu = sim_s / cpu_s: on a machine other
work loads, wall time is that work's as much as ours, the CPU time is ours alone.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_support import free_port, write_results

from esb_runtime import topics
from esb_tools.logs.read import LogFile

RUNS = {"with_camera": [], "without_camera": ["--no-camera"]}


def _last_status(log: LogFile, robot: str) -> dict[str, dict[str, float]]:
    services = ("simulator", "controller", "camera", "vision")
    keys = {topics.service_status_key(s, robot): s for s in services}
    out: dict[str, dict[str, float]] = {}
    for m in log.messages(list(keys)):
        if m.decoded is not None:
            out[keys[m.topic]] = dict(m.decoded.counters)
    return out


def figures(path: Path, robot: str = topics.DEFAULT_ROBOT) -> dict:
    """The figures of one lockstep log (see the module docstring)."""
    stamps, walls, round_trip = [], [], []
    receive, cycle, solve = [], [], []
    with LogFile(path) as log:
        for m in log.messages([topics.JOINT_STATE.key(robot), topics.CONTROLLER_STATUS.key(robot)]):
            msg = m.decoded
            if msg is None:
                continue
            if m.topic == topics.JOINT_STATE.key(robot):
                stamps.append(msg.header.stamp)
                walls.append(msg.header.wall_ns)
                if msg.command_state_seq:
                    round_trip.append(msg.command_latency_us)
            elif msg.cycle_us:
                receive.append(msg.receive_us)
                cycle.append(msg.cycle_us)
                solve.append(msg.solve_us)
        status = _last_status(log, robot)
    sim = status.get("simulator", {})
    ctl = status.get("controller", {})
    cam = status.get("camera", {})
    vis = status.get("vision", {})
    sim_s = stamps[-1] - stamps[0]
    wall_s = (walls[-1] - walls[0]) / 1e9

    def mean(values: list[float]) -> float:
        return float(np.mean(values)) if values else 0.0

    per_cycle = {
        "simulator_physics": sim.get("physics_us_mean", 0.0),
        "simulator_publish": sim.get("publish_us_mean", 0.0),
        "simulator_frame": sim.get("frame_us_mean", 0.0),
        "simulator_wait": sim.get("wait_us_mean", 0.0),
        "state_transport": mean(receive),
        "controller_answer": mean(cycle),
        "controller_step": mean(solve),
        "command_transport": mean(round_trip) - mean(receive) - mean(cycle),
        "round_trip": mean(round_trip),
    }
    return {
        "sim_s": round(sim_s, 3),
        "wall_s": round(wall_s, 3),
        "speed": round(sim_s / wall_s, 3),
        "cycles": len(stamps),
        "per_cycle_us": {k: round(v, 1) for k, v in per_cycle.items()},
        "round_trip_us_p50": round(float(np.percentile(round_trip, 50)), 1) if round_trip else 0.0,
        "round_trip_us_p99": round(float(np.percentile(round_trip, 99)), 1) if round_trip else 0.0,
        "camera_frames": int(cam.get("frames", sim.get("true_tags", 0.0))),
        "camera_render_ms_mean": round(cam.get("render_ms_mean", 0.0), 3),
        "vision_detect_ms_mean": round(vis.get("detect_mean_ms", 0.0), 3),
        "simulator_waited_for_camera_s": round(sim.get("camera_wait_s", 0.0), 3),
        "controller_waited_for_tags_s": round(ctl.get("tag_wait_s", 0.0), 3),
        "late_tags": int(ctl.get("late_tags", 0.0)),
        "holds": int(sim.get("holds", 0.0)),
    }


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run(name: str, scenario: str, until: float, folder: Path, in_process: bool = False) -> dict:
    log = folder / f"{name}{'-in-process' if in_process else ''}.mcap"
    how = ["--in-process"] if in_process else ["--lockstep", "--on-failure", "stop"]
    command = [sys.executable, "-m", "esb_supervisor", "up", *how, "--scenario", scenario, "--until", str(until)]
    command += ["--log", str(log), *([] if in_process else ["--connect", f"tcp/127.0.0.1:{free_port()}"])]
    command += RUNS[name]
    start, cpu = time.perf_counter(), _children_cpu_s()
    done = subprocess.run(command, capture_output=True, text=True)
    total, cpu = time.perf_counter() - start, _children_cpu_s() - cpu
    if done.returncode != 0:
        raise SystemExit(f"{name}: esb up failed ({done.returncode}):\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    out = {**figures(log), "total_wall_s": round(total, 3), "cpu_s": round(cpu, 3)}
    out["speed_cpu"] = round(out["sim_s"] / cpu, 3) if cpu > 0 else 0.0
    return out


def _print(name: str, r: dict) -> None:
    print(
        f"{name:26s} {r['sim_s']:7.1f} s simulated in {r['wall_s']:6.1f} s ({r['speed']:.2f}x; "
        f"{r['total_wall_s']:.1f} s with start-up; CPU {r['cpu_s']:.1f} s, {r['speed_cpu']:.2f}x), "
        f"round trip p50 {r['round_trip_us_p50']:.0f} us p99 {r['round_trip_us_p99']:.0f} us",
        flush=True,
    )
    print("   per cycle [us]: " + ", ".join(f"{k} {v:.0f}" for k, v in r["per_cycle_us"].items()))
    print(
        f"   camera: {r['camera_frames']} frames, render {r['camera_render_ms_mean']:.2f} ms, detect "
        f"{r['vision_detect_ms_mean']:.2f} ms; waited for the camera {r['simulator_waited_for_camera_s']:.2f}"
        f" s, for tags {r['controller_waited_for_tags_s']:.2f} s; late tags {r['late_tags']}, "
        f"holds {r['holds']}",
        flush=True,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", default="paper")
    p.add_argument("--until", type=float, default=110.0, help="simulation seconds (default: the paper's 110)")
    p.add_argument("--only", choices=sorted(RUNS))
    p.add_argument("--in-process-only", action="store_true", help="only the in-process rows")
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "results" / "lockstep.json")
    a = p.parse_args()
    result: dict = {"scenario": a.scenario, "until_s": a.until}
    names = [a.only] if a.only else list(RUNS)
    with tempfile.TemporaryDirectory(prefix="esb-lockstep-") as tmp:
        for name in [] if a.in_process_only else names:
            result[name] = run(name, a.scenario, a.until, Path(tmp))
            _print(name, result[name])
        result["in_process"] = {}
        for name in names:
            result["in_process"][name] = run(name, a.scenario, a.until, Path(tmp), in_process=True)
            _print(f"in_process.{name}", result["in_process"][name])
    write_results(a.out, result)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
