"""What a 3 ms period costs the control cycle on this machine: the same cycles run hot and with a pause.

    python bench/cycle_cold.py [--cycles 3000] [--rt-priority 50] [--out results/cycle_cold.json]

The controller service's ControlCycle.on_state (kinematics, tasks, QP, command; the status is built
lazily and not timed) on the paper_short tasks, the stack 'p1 < z3 < v', an ideal robot (q += u dt) and
the tag as a world point, in one process and one run, three ways:
  * hot: cycles back to back, as bench/controller.py measures;
  * sleep: a 2.6 ms time.sleep between cycles, as the service sleeps between states;
  * spin: 2.6 ms of polling with sched_yield instead (the CPU never idles, the process never leaves it).
The ratios sleep/hot and spin/hot are the figures to compare (the machine is noisy; they are measured
side by side, interleaved in blocks). No Zenoh and no other process: the slow-down is the pause alone.
The process is set up as the controller service sets itself up (realtime.enter_loop: GC quieted,
SCHED_FIFO at --rt-priority, memory locked, CPUs kept out of deep idle; 0: normal scheduling).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np
from bench_support import write_results

from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_core.tasks.look_at import LookAtTask
from esb_core.tasks.trajectory import trajectory_from_spec
from esb_robots.catalog import load_arm
from esb_robots.iiwa7 import DEFAULT_Q0
from esb_robots.mujoco_scene import scene_model
from esb_robots.scenario import SCENARIO_DIR
from esb_runtime import realtime
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request

ROOT = Path(__file__).resolve().parents[1]
DT = 0.003
PAUSE_S = 0.0026
BLOCK = 100  # cycles per block; the three modes take turns block by block


def _cycle() -> ControlCycle:
    config = ControllerServiceConfig(tasks_file=SCENARIO_DIR / "paper_short.yaml")
    controller = build_controller(config)
    scene = scene_model(load_arm())
    data = mujoco.MjData(scene)
    mujoco.mj_forward(scene, data)
    look_at = controller.tasks["v"]
    assert isinstance(look_at, LookAtTask), f"paper_short's v is a {type(look_at).__name__}"
    look_at.target = trajectory_from_spec(data.site("tag").xpos.tolist(), "v")  # no vision here
    cycle = ControlCycle(controller, config)
    RequestHandler(controller, config.vision_max_age).handle(make_request("stack.set", "p1 < z3 < v"), 0.0)
    return cycle


def _pause(mode: str) -> None:
    if mode == "sleep":
        time.sleep(PAUSE_S)
    elif mode == "spin":
        end = time.perf_counter() + PAUSE_S
        while time.perf_counter() < end:
            os.sched_yield()


def measure(cycles: int, rt_priority: int) -> dict:
    cycle = _cycle()
    scheduling = realtime.enter_loop("bench", rt_priority).describe()
    q, k = DEFAULT_Q0.copy(), 0
    times: dict[str, list[float]] = {"hot": [], "sleep": [], "spin": []}

    def run(n: int, mode: str | None) -> None:
        nonlocal q, k
        for _ in range(n):
            k += 1
            state = pb.JointState(position=q.tolist(), velocity=[0.0] * 7)
            state.header.seq, state.header.stamp = k, k * DT
            _pause(mode or "hot")
            t0 = time.perf_counter()
            out = cycle.on_state(state)
            elapsed = (time.perf_counter() - t0) * 1e6
            if mode is not None:
                times[mode].append(elapsed)
            q = q + np.array(out.command.velocity.u) * DT

    run(2 * int(1.5 / DT), None)  # through the 1.5 s transition into the stack: steady state from here
    while len(times["hot"]) < cycles:
        for mode in times:
            run(BLOCK, mode)
    stats = {
        m: {"p50_us": float(np.median(v)), "p99_us": float(np.percentile(v, 99)), "n": len(v)} for m, v in times.items()
    }
    hot = stats["hot"]["p50_us"]
    return {
        "machine": platform.processor() or platform.machine(),
        "scheduling": scheduling,
        "stack": "p1 < z3 < v",
        "pause_s": PAUSE_S,
        "cycles": stats,
        "ratio_p50": {m: stats[m]["p50_us"] / hot for m in ("sleep", "spin")},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=3000, help="cycles per mode")
    parser.add_argument("--rt-priority", type=realtime.priority_arg, default=50)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "cycle_cold.json")
    args = parser.parse_args()
    result = measure(args.cycles, args.rt_priority)
    for mode, s in result["cycles"].items():
        ratio = result["ratio_p50"].get(mode, 1.0)
        print(f"{mode:6s} on_state p50 {s['p50_us']:7.1f} us  p99 {s['p99_us']:7.1f} us  ({ratio:.2f}x hot)")
    write_results(args.out, result)


if __name__ == "__main__":
    main()
