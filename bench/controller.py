"""Per-cycle cost of the ESB controller (EsbController.step: kinematics + row assembly + QP solve).

    python bench/controller.py [--cycles 3000] [--only arms|collision]

Cases, each over >= 2000 cycles in one process, so the ratios compare like with like:
  * iiwa-sized kinematic problem (7 joints, 3 stability tasks, 14 joint-limit rows), OSQP and DAQP;
  * the planar 3-link arm (VI-C tasks), OSQP and DAQP;
  * torque mode during a stack swap (every cycle inside the transition): ESB (2 QPs) against the HQP
    baseline (2 x 3 QPs), OSQP and DAQP;
  * the live controller on each shipped arm (esb_robots.catalog: iiwa7, panda, ur5, xarm7) in velocity mode,
    OSQP and DAQP, and on the iiwa in torque mode too, side by side with its velocity row: built as the
    controller service builds it (build_controller with that arm and its default scenario's tasks and limits)
    and driven through its ControlCycle in the paper's stack p1 < z3 < v, closed in-process with the simulator's
    robot of that arm and mode and the simulator's true tag (esb up --no-camera) at the camera rate feeding the
    look-at task.
  * the collision tasks on each shipped arm (--only collision): the time of one evaluation (distances, witness
    points, gradients) of a `distance` task (a sphere against every moving body) and of the default
    `self_collision` pairs, per cycle and per pair, along a joint path; and, on the iiwa, EsbController.step with
    both as hard rows against the same step without them (DAQP).
Prints a table and writes results/controller.json: live_velocity_ARM_SOLVER per arm; the iiwa's velocity row
is also iiwa_live_velocity_SOLVER, next to iiwa_live_torque_SOLVER. `--only arms` runs the per-arm velocity
rows alone and updates just those in the results file. Targets: iiwa p50 <= 150 us, p99 <= 500 us;
ESB >= 2x cheaper than HQP per cycle during a transition.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from collections import Counter
from pathlib import Path

import numpy as np
from bench_support import write_results

import esb_simulator  # noqa: F401  (picks the headless GL backend; mujoco is imported after it)
from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_core.controller import ControllerConfig, EsbController
from esb_core.hqp import hqp_torque_controller
from esb_core.models import PinocchioModel, PlanarArm
from esb_core.qp import QPWeights
from esb_core.tasks import task_from_spec
from esb_core.tasks.collision import CollisionTask
from esb_core.tasks.joint_limits import JointLimitTask
from esb_core.tasks.position import CoordinateTask, PositionTask
from esb_core.tasks.trajectory import trajectory_from_spec
from esb_core.torque import TorqueConfig, rk4_step, torque_controller
from esb_robots import scenario_path
from esb_robots.catalog import SHIPPED, load_arm
from esb_robots.pinocchio_arm import arm_geometry, arm_model
from esb_robots.scenario import StackChange, TimelineCursor
from esb_robots.scenario import load as load_scenario
from esb_runtime.modes import Mode
from esb_runtime.requests import make_request
from esb_runtime.topics import CYCLE_S
from esb_simulator.robot import SimulatedRobot
from esb_simulator.service import SimulatorConfig
from esb_simulator.true_tag import TrueTag

ROOT = Path(__file__).resolve().parents[1]
IIWA = ROOT / "common/esb_robots/model/iiwa7.xml"
ARMS = tuple(SHIPPED)  # the shipped arms, the iiwa 7 first
LIVE_STACK = "p1 < z3 < v"  # the paper's second segment: a position, a coordinate and the look-at task


def _stats(us: list[float]) -> dict[str, float]:
    # the minimum too: on a loaded host it is the figure other processes disturb least
    return {"p50_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "mean_us": float(np.mean(us)),
            "min_us": float(np.min(us))}  # fmt: skip


def _iiwa(solver: str) -> tuple[EsbController, np.ndarray, str]:
    model = PinocchioModel.from_file(IIWA)
    tasks = [
        PositionTask("p1", frame="ee", target=trajectory_from_spec([0.4, 0.2, 0.7], "p1")),
        CoordinateTask("z3", frame="link4", axis="z", target=trajectory_from_spec(0.6, "z3", 1)),
        PositionTask("p2", frame="link6", target=trajectory_from_spec([0.3, -0.1, 0.8], "p2")),
        JointLimitTask("limits", 4.0, lower=model.lower, upper=model.upper),
    ]
    ctl = EsbController(model, tasks, ControllerConfig(solver=solver))
    return ctl, np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0]), "p1 < z3 < p2"


def _planar(solver: str) -> tuple[EsbController, np.ndarray, str]:
    targets = {"t1": [0.5, 1.0], "t2": [-0.2, -1.2], "t3": [-0.25, 0.0]}
    tasks = [PositionTask(n, frame="ee", target=trajectory_from_spec(v, n)) for n, v in targets.items()]
    ctl = EsbController(PlanarArm(), tasks, ControllerConfig(solver=solver, weights=QPWeights(kappa=1e3)))
    return ctl, np.array([0.3, 0.4, 0.5]), "t1 < t2 < t3"


def kinematic(build, solver: str, cycles: int, dt: float = 3e-3) -> dict:
    ctl, q, stack = build(solver)
    ctl.set_stack(stack, 0.0)
    times = []
    for k in range(cycles + 50):
        start = time.perf_counter()
        step = ctl.step(q, k * dt)
        elapsed = (time.perf_counter() - start) * 1e6
        if k >= 50:  # skip warm-up (solver creation)
            times.append(elapsed)
        q = q + dt * step.u
    return {
        **_stats(times),
        "cycles": cycles,
        "qp_failures": ctl.qp_failures,
        "tasks": len(ctl.tasks),
        "safety_rows": ctl.n_safety_rows(),
        "joints": ctl.model.nq,
    }


def torque_transition(controller_type, solver: str, cycles: int, dt: float = 1e-3) -> dict:
    arm = PlanarArm(friction=(0.5, 0.5, 0.5))
    tasks = [
        PositionTask("h1", 2.0, frame="ee", target=trajectory_from_spec([0.8, 0.8], "h1")),
        PositionTask("h2", 2.0, frame="ee", target=trajectory_from_spec([0.8, -0.8], "h2")),
    ]
    cfg = TorqueConfig(solver=solver, gain2=2.0, damping=2.0, weights=QPWeights(1.0, 1.0, 1.0, 1e3))
    ctl = controller_type(arm, tasks, cfg)
    q, qd = np.array([0.5, 0.3, 0.3]), np.zeros(3)
    ctl.set_stack("h1 < h2", 0.0, 0.0)
    ctl.set_stack("h2 < h1", 0.0, 10.0 * cycles * dt)  # the whole run lies inside the transition
    times, solve, qps = [], [], []
    last_sizes: list[tuple[int, int]] = []
    for k in range(cycles + 50):
        start = time.perf_counter()
        step = ctl.step(q, k * dt, qd)
        elapsed = (time.perf_counter() - start) * 1e6
        if k >= 50:
            times.append(elapsed)
            solve.append(step.solve_s * 1e6)
            qps.append(len(step.qp_sizes))
        last_sizes = step.qp_sizes
        q, qd = rk4_step(arm, q, qd, step.command, dt)
    return {
        **_stats(times),
        "solve_p50_us": float(np.median(solve)),
        "solve_p99_us": float(np.percentile(solve, 99)),
        "qp_per_cycle": float(np.mean(qps)),
        "qp_sizes": sorted(set(last_sizes)),
        "cycles": cycles,
        "qp_failures": ctl.qp_failures,
    }


def live(arm_name: str, mode: Mode, solver: str, cycles: int) -> dict:
    """The live controller of the shipped arm `arm_name` in `mode`, hot: step (EsbController.step, the status's
    solve_us) and cycle (ControlCycle.on_state up to the command) [us] over `cycles` 3 ms cycles of LIVE_STACK.
    The arm's default scenario gives the tasks and limits (as `esb up --model ARM` passes it to the controller)
    and the timeline, played up to LIVE_STACK (from the start pose straight into it the look-at loses the tag
    and velocity mode then asks for more than the joints' speed limits), and LIVE_STACK then kept past its
    segment's end; timing starts once its blend in (transition_time) and 50 more cycles are over, so every timed
    cycle solves one settled QP. QP failures, DAQP fallbacks and watchdog holds are counted over the timed
    cycles and over the whole run."""
    arm = load_arm(arm_name)
    scenario_name = SHIPPED[arm_name].default_scenario
    tasks_file = scenario_path(scenario_name)
    if tasks_file is None:
        raise SystemExit(f"{arm_name}: no shipped scenario {scenario_name!r}")
    scenario = load_scenario(tasks_file)
    timeline = [c for c in scenario.timeline if c.time <= _segment_start(scenario.timeline, LIVE_STACK)]
    config = ControllerServiceConfig(arm=arm, tasks_file=tasks_file, solver=solver, mode=mode)
    controller = build_controller(config)
    cycle = ControlCycle(controller, config)
    requests = RequestHandler(controller, config.vision_max_age)
    while controller.prepare_step():  # as the service does before its first state
        pass
    robot = SimulatedRobot(np.array(arm.q0, float), mode=mode, arm=arm)  # the simulator's start: the arm's own
    camera = SimulatorConfig(arm=arm)
    tags = TrueTag(robot.physics.model, camera.camera_width, camera.camera_height)
    player = TimelineCursor(tuple(timeline))
    settle = math.ceil(config.transition_time / CYCLE_S) + 50  # cycles from LIVE_STACK's start to the first timed
    step_us: list[float] = []
    cycle_us: list[float] = []
    qps: list[int] = []
    margins: list[float] = []
    statuses: Counter[str] = Counter()
    frames = visible = holding = holding_all = warmup = k = 0
    failures_at_start = 0
    while len(step_us) < cycles:
        for change in player.due(robot.physics.time):
            reply, _ = requests.handle(make_request("stack.set", change.stack), robot.physics.time)
            if not reply.ok:
                raise SystemExit(f"stack.set {change.stack}: {reply.error}")
            if change.stack == LIVE_STACK:
                warmup = k + settle
        timed = player.done and k >= warmup
        if timed and not step_us:
            failures_at_start = controller.qp_failures
        if k % camera.camera_every == 0:  # the tag's true pose at this cycle's state, at the camera rate
            tag = tags.detection(robot.snapshot())
            frames += timed
            visible += timed and tag.visible
            cycle.on_detection(tag, requests.vision_tasks())
        state = robot.joint_state()
        start = time.perf_counter()
        out = cycle.on_state(state)
        elapsed = (time.perf_counter() - start) * 1e6
        status = out.status  # the service builds it every cycle too, after sending the command
        holding_all += state.holding
        if timed:
            statuses[status.qp_status] += 1
            step_us.append(status.solve_us)
            cycle_us.append(elapsed)
            qps.append(status.qp_count)
            margins.extend(status.torque_margin)
            holding += state.holding
        robot.cycle(out.command)
        k += 1
    result = {
        **_stats(step_us),
        "cycle_p50_us": float(np.median(cycle_us)),
        "cycle_p99_us": float(np.percentile(cycle_us, 99)),
        "arm": arm_name,
        "joints": arm.nv,
        "scenario": scenario.name,
        "stack": LIVE_STACK,
        "mode": mode.value,
        "solver": solver,
        "cycles": cycles,
        "warmup_cycles": warmup,
        "qp_per_cycle": float(np.mean(qps)),
        "qp_failures": controller.qp_failures,  # the whole run, warm-up included
        "qp_failures_timed": controller.qp_failures - failures_at_start,
        "fallback_cycles": sum(n for s, n in statuses.items() if "fallback" in s),  # timed: DAQP answered OSQP
        "qp_status": dict(statuses.most_common()),  # timed cycles per status of the target stack's QP
        "holding_states": holding,  # timed cycles
        "holding_states_all": holding_all,
        "tag_frames_visible": visible,
        "tag_frames": frames,
    }
    if margins:  # torque mode: how close the torques came to the robot's limits [Nm]
        result["min_torque_margin_nm"] = float(min(margins))
    return result


def _segment_start(timeline: tuple[StackChange, ...], stack: str) -> float:
    """Sim time [s] at which `timeline` first sets `stack`."""
    return next(c.time for c in timeline if c.stack == stack)


def live_arms(solver: str, cycles: int, results: dict, torque: bool = False) -> None:
    """The per-arm rows of `solver` into `results`, one arm after the other (with `torque`, the iiwa's torque
    row right after its velocity row: that ratio compares like with like)."""
    for arm in ARMS:
        row = live(arm, Mode.VELOCITY, solver, cycles)
        results[f"live_velocity_{arm}_{solver}"] = row
        if arm == "iiwa7":
            results[f"iiwa_live_velocity_{solver}"] = row  # the key the iiwa's live row always had
            if torque:
                results[f"iiwa_live_torque_{solver}"] = live(arm, Mode.TORQUE, solver, cycles)


def arm_ratios(results: dict) -> dict[str, float]:
    """OSQP over DAQP per arm, and each arm over the iiwa 7, live step p50 in velocity mode."""
    ratios = {}
    for arm in ARMS:
        osqp, daqp = (results[f"live_velocity_{arm}_{s}"]["p50_us"] for s in ("osqp", "daqp"))
        ratios[f"live_velocity_{arm}_osqp_over_daqp_p50"] = osqp / daqp
    for arm in ARMS[1:]:
        for solver in ("osqp", "daqp"):
            this, iiwa = (results[f"live_velocity_{a}_{solver}"]["p50_us"] for a in (arm, "iiwa7"))
            ratios[f"live_velocity_{arm}_over_iiwa7_p50_{solver}"] = this / iiwa
    return ratios


def collision(arm_name: str, cycles: int) -> dict:
    """Per-cycle and per-pair evaluation time of a distance task (a sphere near the hand) and of the arm's default
    self-collision pairs, along a slow sine through the joints (the witness points move, GJK starts afresh)."""
    arm = load_arm(arm_name)
    model = PinocchioModel(arm_model(arm), geometry=arm_geometry(arm), home=arm.q0)
    model.update(arm.q0)
    ball = task_from_spec({"name": "ball", "type": "distance", "shape": "sphere", "size": [0.05],
                           "position": (model.position("ee") + np.array([0.15, 0.0, 0.0])).tolist()})  # fmt: skip
    own = task_from_spec({"name": "self", "type": "self_collision"})
    out: dict = {"joints": model.nq, "bodies": len(model.collision or ())}
    for task in (ball, own):
        assert isinstance(task, CollisionTask)
        task.validate(model)
        times = []
        for k in range(cycles + 50):
            model.update(arm.q0 + 0.2 * np.sin(0.01 * k + np.arange(model.nq)))
            start = time.perf_counter()
            task.evaluate(model, k * 1e-3)
            if k >= 50:
                times.append((time.perf_counter() - start) * 1e6)
        pairs = len(task.pair_names())
        out[task.type_name] = {**_stats(times), "pairs": pairs, "per_pair_p50_us": float(np.median(times)) / pairs}
    return out


def collision_step(cycles: int) -> dict:
    """EsbController.step on the iiwa (the _iiwa case's tasks, DAQP) with and without the distance and
    self-collision tasks as hard rows: what the collision rows add to a cycle."""
    out = {}
    arm = load_arm("iiwa7")
    for rows in (False, True):
        template, q, stack = _iiwa("daqp")
        model = PinocchioModel(arm_model(arm), geometry=arm_geometry(arm), home=arm.q0)
        ctl = EsbController(model, [*template.tasks.values(), *template.safety.values()], template.config)
        if rows:
            model.update(q)
            ball = {"name": "ball", "type": "distance", "shape": "sphere", "size": [0.05],
                    "position": (model.position("ee") + np.array([0.15, 0.0, 0.0])).tolist()}  # fmt: skip
            ctl.add_task(task_from_spec(ball))
            ctl.add_task(task_from_spec({"name": "self", "type": "self_collision"}))
        ctl.set_stack(stack, 0.0)
        times = []
        for k in range(cycles + 50):
            start = time.perf_counter()
            step = ctl.step(q, k * 3e-3)
            if k >= 50:
                times.append((time.perf_counter() - start) * 1e6)
            q = q + 3e-3 * step.u
        out["with_collision_rows" if rows else "without"] = {**_stats(times), "safety_rows": ctl.n_safety_rows(),
                                                            "qp_failures": ctl.qp_failures}  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=3000, help="timed cycles per case (>= 2000)")
    parser.add_argument(
        "--only",
        choices=("all", "arms", "collision"),
        default="all",
        help="arms: only the live velocity-mode rows of every shipped arm, OSQP and DAQP; the other entries "
        "of --out are kept as they are; collision: only the collision rows, likewise (default: %(default)s)",
    )
    parser.add_argument("--out", type=Path, default=ROOT / "results/controller.json")
    args = parser.parse_args()
    machine = {"cpu": platform.processor() or platform.machine(), "python": platform.python_version()}
    results: dict
    if args.only == "collision":
        results = json.loads(args.out.read_text()) if args.out.exists() else {"machine": machine}
        results["collision"] = collision_results(args.cycles)
        _print_collision(results["collision"])
        write_results(args.out, results)
        print(f"wrote {args.out}")
        return
    if args.only == "arms":
        results = json.loads(args.out.read_text()) if args.out.exists() else {"machine": machine}
        arms: dict = {}
        for solver in ("osqp", "daqp"):
            live_arms(solver, args.cycles, arms)
        arms.pop("iiwa_live_velocity_osqp")  # the full run's, paired with its torque row: left as it was
        arms.pop("iiwa_live_velocity_daqp")
        results.update(arms)
        ratios = arm_ratios(results)
        results["ratios"] = {**results.get("ratios", {}), **ratios}
        _print(arms, ratios)
        write_results(args.out, results)
        print(f"wrote {args.out}")
        return
    results = {"machine": machine, "iiwa_model": str(IIWA.relative_to(ROOT))}
    for solver in ("osqp", "daqp"):
        results[f"iiwa_kinematic_{solver}"] = kinematic(_iiwa, solver, args.cycles)
        results[f"planar_kinematic_{solver}"] = kinematic(_planar, solver, args.cycles)
        results[f"torque_transition_esb_{solver}"] = torque_transition(torque_controller, solver, args.cycles)
        results[f"torque_transition_hqp_{solver}"] = torque_transition(hqp_torque_controller, solver, args.cycles)
        live_arms(solver, args.cycles, results, torque=True)
    ratios = {}
    for solver in ("osqp", "daqp"):
        esb, hqp = results[f"torque_transition_esb_{solver}"], results[f"torque_transition_hqp_{solver}"]
        ratios[f"hqp_over_esb_cycle_p50_{solver}"] = hqp["p50_us"] / esb["p50_us"]
        ratios[f"hqp_over_esb_solve_p50_{solver}"] = hqp["solve_p50_us"] / esb["solve_p50_us"]
    for robot in ("iiwa", "planar"):
        osqp_p50, daqp_p50 = (results[f"{robot}_kinematic_{s}"]["p50_us"] for s in ("osqp", "daqp"))
        ratios[f"{robot}_osqp_over_daqp_p50"] = osqp_p50 / daqp_p50
    for solver in ("osqp", "daqp"):
        velocity, torque = results[f"iiwa_live_velocity_{solver}"], results[f"iiwa_live_torque_{solver}"]
        for p in ("p50", "p99"):
            ratios[f"iiwa_live_torque_over_velocity_{p}_{solver}"] = torque[f"{p}_us"] / velocity[f"{p}_us"]
    ratios.update(arm_ratios(results))
    results["ratios"] = ratios
    results["collision"] = collision_results(args.cycles)
    _print(results, ratios)
    _print_collision(results["collision"])
    write_results(args.out, results)
    print(f"wrote {args.out}")


def _print(results: dict, ratios: dict[str, float]) -> None:
    printed: set[int] = set()
    for name, r in results.items():
        if isinstance(r, dict) and "p50_us" in r and id(r) not in printed:  # once: iiwa_live_velocity_* is an alias
            printed.add(id(r))
            extra = ""
            if "solve_p50_us" in r:
                extra = f"  solve p50 {r['solve_p50_us']:7.1f}  QPs/cycle {r['qp_per_cycle']:.0f}"
            elif "cycle_p50_us" in r:
                extra = f"  cycle p50 {r['cycle_p50_us']:7.1f}  p99 {r['cycle_p99_us']:7.1f}"
                extra += f"  {r['joints']} joints  QP failures {r['qp_failures_timed']}/{r['qp_failures']}"
                extra += f"  fallbacks {r['fallback_cycles']}  holds {r['holding_states']}/{r['holding_states_all']}"
            print(f"{name:32s} p50 {r['p50_us']:7.1f} us  p99 {r['p99_us']:7.1f} us{extra}")
    for name, value in ratios.items():
        print(f"{name:40s} {value:5.2f}")


def collision_results(cycles: int) -> dict:
    """collision(arm) for every shipped arm, and the iiwa's step with and without the collision rows; with the host's
    1-minute load average before and after (the figures mean little on a loaded host)."""
    before = os.getloadavg()[0]
    out = {**{arm: collision(arm, cycles) for arm in ARMS}, "iiwa_step": collision_step(cycles)}
    return {**out, "load_average_1min": [before, os.getloadavg()[0]]}


def _print_collision(results: dict) -> None:
    for arm, r in results.items():
        if arm in ("iiwa_step", "load_average_1min"):
            continue
        for kind in ("distance", "self_collision"):
            c = r[kind]
            print(f"{arm:8s} {kind:15s} {c['pairs']:3d} pairs  min {c['min_us']:7.1f} us  p50 {c['p50_us']:8.1f} us"
                  f"  p99 {c['p99_us']:8.1f} us  per pair {c['per_pair_p50_us']:6.1f} us")  # fmt: skip
    for name, r in results["iiwa_step"].items():
        print(f"iiwa step {name:20s} min {r['min_us']:7.1f} us  p50 {r['p50_us']:7.1f} us  p99 {r['p99_us']:7.1f} us"
              f"  {r['safety_rows']} rows")  # fmt: skip


if __name__ == "__main__":
    main()
