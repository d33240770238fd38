"""The cycles right after a stack change, with the QPs prepared ahead against set up in the cycle that needs them.

    python bench/stack_change.py [--rounds 4] [--time-scale 0.1] [--out results/stack_change.json]

The controller service's cycle (RequestHandler.apply_due and ControlCycle.on_state, up to the command; the
status is built lazily and not timed) on the paper scenario's tasks and timeline, the timeline sent ahead as
`esb up` sends it (stack.set {"stack": ..., "at": t}) with its times scaled by --time-scale (0.1: the changes at
0.5, 3.5, 6.5 and 8.6 s of simulation), closed in-process with the simulator's robot and its true tag (as
bench/controller.py's live rows). Every case (velocity and torque mode, ESB and the HQP baseline) runs two ways:
  * prepared: as the service runs, QPs prepared before the first state and, between cycles, in up to
    IDLE_BUDGET_S of wall time (EsbController.prepare_step);
  * unprepared: never prepared ahead, so every new stack's QPs are set up (OSQP set-up and factorization) in
    the first cycle that solves them, as the controller did before it prepared them.
For each change of the blended stacks (a scheduled change, its transition's end, a task turning unavailable or
available again) the worst cycle of the first 10 in the new stacks is kept, in the thread's CPU time (what the
cycle computes: another process taking the CPU does not count) and in wall time (what the deadline sees). The
machine may be shared and noisy: the two ways take turns round by round in one process, and the figure to read
is the ratio unprepared / prepared of the median (over changes and rounds) worst-of-first-10, beside each way's
steady cycle median. The results say what else was running: the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
from bench_support import write_results

import esb_simulator  # noqa: F401  (picks the headless GL backend; mujoco is imported after it)
from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_robots import scenario_path
from esb_robots.catalog import load_arm
from esb_robots.scenario import load as load_scenario
from esb_runtime.modes import Mode
from esb_runtime.requests import make_request
from esb_simulator.robot import SimulatedRobot
from esb_simulator.service import SimulatorConfig
from esb_simulator.true_tag import TrueTag

ROOT = Path(__file__).resolve().parents[1]
FIRST = 10  # cycles after a change whose worst is kept
IDLE_BUDGET_S = 1e-3  # [s] of preparation between two cycles (the service: while the next state is > 1 ms away)
CASES = [(mode, controller) for mode in (Mode.VELOCITY, Mode.TORQUE) for controller in ("esb", "hqp")]


def run(mode: Mode, controller_type: str, prepared: bool, time_scale: float) -> dict:
    """One closed-loop run of the scaled paper timeline: per-cycle times [us] and the worst of the first FIRST
    cycles after each change of the blended stacks."""
    arm = load_arm("iiwa7")
    tasks_file = scenario_path("paper")
    assert tasks_file is not None
    scenario = load_scenario(tasks_file)
    config = ControllerServiceConfig(arm=arm, tasks_file=tasks_file, mode=mode, controller=controller_type)
    controller = build_controller(config)
    cycle = ControlCycle(controller, config)
    requests = RequestHandler(controller, config.vision_max_age)
    for change in scenario.timeline:
        argument = json.dumps({"stack": change.stack, "at": change.time * time_scale})
        reply, _ = requests.handle(make_request("stack.set", argument), 0.0)
        assert reply.ok, reply.error
    while prepared and controller.prepare_step():  # the service, before its first state
        pass
    robot = SimulatedRobot(np.array(arm.q0, float), mode=mode, arm=arm)
    camera = SimulatorConfig(arm=arm)
    tags = TrueTag(robot.physics.model, camera.camera_width, camera.camera_height)
    until = scenario.until * time_scale
    times: list[float] = []  # wall [us]
    cpu: list[float] = []  # the thread's CPU time [us]
    changes: list[tuple[int, str]] = []  # (cycle, blended stacks) where they changed
    blended = None
    k = 0
    while robot.physics.time < until:
        if k % camera.camera_every == 0:
            cycle.on_detection(tags.detection(robot.snapshot()), requests.vision_tasks())
        state = robot.joint_state()
        start, start_cpu = time.perf_counter(), time.thread_time()
        requests.apply_due(state.header.stamp)
        out = cycle.on_state(state)
        times.append((time.perf_counter() - start) * 1e6)
        cpu.append((time.thread_time() - start_cpu) * 1e6)
        now = " + ".join(str(s) for s in controller.transition.stacks())
        if now != blended and k:
            changes.append((k, now))
        blended = now
        out.status  # noqa: B018  (built after the command, as the service does)
        robot.cycle(out.command)
        idle_end = time.perf_counter() + IDLE_BUDGET_S
        while prepared and time.perf_counter() < idle_end and controller.prepare_step():
            pass
        k += 1
    worst = [
        {"cycle": i, "stacks": s, "wall_us": max(times[i : i + FIRST]), "cpu_us": max(cpu[i : i + FIRST])}
        for i, s in changes
    ]
    failures = controller.qp_failures
    return {"wall_us": times, "cpu_us": cpu, "changes": worst, "holds": cycle.holds, "qp_failures": failures}


def measure(rounds: int, time_scale: float) -> dict:
    results: dict = {}
    for mode, controller_type in CASES:
        name = f"{mode.value}_{controller_type}"
        runs: dict[str, list[dict]] = {"prepared": [], "unprepared": []}
        for _ in range(rounds):  # the two ways take turns: the machine's load falls on both alike
            for way in runs:
                runs[way].append(run(mode, controller_type, way == "prepared", time_scale))
        row: dict = {}
        for way, done in runs.items():
            row[way] = {"changes": len(done[0]["changes"]), "holds": sum(r["holds"] for r in done)}
            row[way]["qp_failures"] = sum(r["qp_failures"] for r in done)
            for clock in ("cpu_us", "wall_us"):
                worst = [c[clock] for r in done for c in r["changes"]]
                row[way][clock] = {
                    "worst_first_median": float(np.median(worst)),
                    "worst_first_max": float(np.max(worst)),
                    "steady_median": float(np.median([t for r in done for t in r[clock]])),
                }
            row[way]["changes_first_round"] = [
                {"stacks": c["stacks"], "cpu_us": round(c["cpu_us"], 1), "wall_us": round(c["wall_us"], 1)}
                for c in done[0]["changes"]
            ]
        row["unprepared_over_prepared_worst_first_median"] = {
            clock: row["unprepared"][clock]["worst_first_median"] / row["prepared"][clock]["worst_first_median"]
            for clock in ("cpu_us", "wall_us")
        }
        results[name] = row
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=4, help="runs of each way per case")
    parser.add_argument("--time-scale", type=float, default=0.1, help="of the paper timeline's times")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "stack_change.json")
    args = parser.parse_args()
    load_before = os.getloadavg()
    cases = measure(args.rounds, args.time_scale)
    load = {"before": round(load_before[0], 2), "after": round(os.getloadavg()[0], 2)}
    for name, row in cases.items():
        for clock in ("cpu_us", "wall_us"):
            p, u = row["prepared"][clock], row["unprepared"][clock]
            ratio = row["unprepared_over_prepared_worst_first_median"][clock]
            print(
                f"{name:14s} {clock[:-3]:4s} worst of the first {FIRST} after a change, median: prepared "
                f"{p['worst_first_median']:7.0f} us  unprepared {u['worst_first_median']:7.0f} us ({ratio:.2f}x)  "
                f"steady median {p['steady_median']:.0f} / {u['steady_median']:.0f} us"
            )
    machine = {"cpu": platform.processor() or platform.machine(), "python": platform.python_version()}
    result = {"machine": machine, "load_average_1min": load, "rounds": args.rounds, "time_scale": args.time_scale}
    result |= {"first": FIRST, **cases}
    write_results(args.out, result)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
