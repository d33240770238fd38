"""Side by side: esb-stack's hard `distance` rows and mink's CollisionAvoidanceLimit on the same scene and target.

    python bench/mink_collision.py [--steps 800]

The iiwa 7 (esb-stack's MJCF) from its start posture reaches for a point inside a box 0.3 m to its left, so both
controllers must stop the arm at the least distance d_min = 0.03 m from it: esb-stack's EsbController (position
task p, the box as a `distance` safety task with gain 5 1/s, joint limits, 1 rad/s velocity limits, DAQP) and mink
(a FrameTask on the "ee" site, position only; ConfigurationLimit, VelocityLimit 1 rad/s and CollisionAvoidanceLimit
on every arm geom against the box with minimum_distance_from_collisions = d_min, detection distance 0.2 m; DAQP
through qpsolvers). Both integrate q += u dt, dt = 10 ms. The distance both are judged by is the same: coal's
between the arm's bodies and the box (esb_core.models.collision), at every step's q (MuJoCo's mj_geomDistance
agrees with it to 1e-10 m on this scene).

Writes results/mink_collision.json: per controller the time per step (p50, p99 [us]: esb's EsbController.step;
mink's solve_ik, which builds its QP every step), the smallest distance reached [m] and the final distance of the
hand from the target [m]. Needs mink (the dev extra).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import mink
import mujoco
import numpy as np
from bench_support import write_results

from esb_core.controller import ControllerConfig, EsbController
from esb_core.limits import JointVelocityLimit
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.tasks import task_from_spec
from esb_robots.catalog import load_arm
from esb_robots.pinocchio_arm import arm_geometry, arm_model

ROOT = Path(__file__).resolve().parents[1]
D_MIN = 0.03  # [m]
DT = 0.01  # [s]
BOX_HALF = (0.1, 0.05, 0.1)  # [m]
SPEED = 1.0  # [rad/s] per joint, both controllers


def _stats(us: list[float]) -> dict[str, float]:
    return {"p50_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99))}


def scene() -> tuple[PinocchioModel, np.ndarray, np.ndarray]:
    """esb-stack's model of the iiwa with its collision bodies, its start q0 and the target (the box's centre)."""
    arm = load_arm("iiwa7")
    model = PinocchioModel(arm_model(arm), geometry=arm_geometry(arm), home=arm.q0)
    model.update(arm.q0)
    return model, arm.q0.copy(), model.position("ee") + np.array([0.0, 0.3, 0.0])


def box_task(target: np.ndarray) -> dict:
    return {"name": "box", "type": "distance", "shape": "box", "size": list(BOX_HALF), "d_min": D_MIN,
            "gain": 5.0, "position": target.tolist()}  # fmt: skip


def run_esb(steps: int) -> tuple[list[np.ndarray], list[float]]:
    model, q, target = scene()
    ctl = EsbController(model, config=ControllerConfig(solver="daqp"))
    ctl.add_task(task_from_spec({"name": "limits", "type": "joint_limits", "lower": model.lower.tolist(),
                                 "upper": model.upper.tolist(), "k": 4.0}))  # fmt: skip
    ctl.add_limit(JointVelocityLimit("speed", max=np.full(model.nq, SPEED)))
    ctl.add_task(task_from_spec(box_task(target)))
    ctl.add_task(task_from_spec({"name": "p", "type": "position", "frame": "ee", "target": target.tolist(),
                                 "gain": 5.0}))  # fmt: skip
    ctl.set_stack("p", 0.0)
    qs, times = [q.copy()], []
    for k in range(steps):
        start = time.perf_counter()
        step = ctl.step(q, k * DT)
        times.append((time.perf_counter() - start) * 1e6)
        q = q + DT * step.command
        qs.append(q.copy())
    return qs, times


def run_mink(steps: int) -> tuple[list[np.ndarray], list[float]]:
    _, q0, target = scene()
    spec = mujoco.MjSpec.from_file(str(load_arm("iiwa7").description))
    for geom in spec.geoms:  # the iiwa's geoms have MuJoCo's contacts off; mink pairs only geoms that may touch
        geom.contype, geom.conaffinity = 1, 1
    box = spec.worldbody.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=BOX_HALF, pos=target.tolist())
    box.contype, box.conaffinity = 1, 1
    model = spec.compile()
    arm_geoms = [model.geom(i).name or i for i in range(model.ngeom) if model.geom_bodyid[i] > 1]
    configuration = mink.Configuration(model)
    configuration.update(q0)
    task = mink.FrameTask("ee", "site", position_cost=1.0, orientation_cost=0.0, gain=1.0)
    task.set_target(mink.SE3.from_translation(target))
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, {model.joint(j).name: SPEED for j in range(model.njnt)}),
        mink.CollisionAvoidanceLimit(
            model, [(arm_geoms, ["box"])], minimum_distance_from_collisions=D_MIN, collision_detection_distance=0.2
        ),
    ]
    qs, times = [q0.copy()], []
    for _ in range(steps):
        start = time.perf_counter()
        v = mink.solve_ik(configuration, [task], DT, "daqp", damping=1e-3, limits=limits)
        times.append((time.perf_counter() - start) * 1e6)
        configuration.integrate_inplace(v, DT)
        qs.append(configuration.q.copy())
    return qs, times


def judge(qs: list[np.ndarray]) -> dict[str, float]:
    """The smallest arm-box distance over the run and the hand's final distance from the target, by coal."""
    model, _, target = scene()
    box = task_from_spec(box_task(target))
    box.validate(model)
    least = np.inf
    for q in qs:
        model.update(q)
        least = min(least, float(box.evaluate(model, 0.0).h.min()) + D_MIN)
    model.update(qs[-1])
    return {"min_distance_m": least, "final_error_m": float(np.linalg.norm(model.position("ee") - target))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=800, help="control steps of 10 ms per controller")
    parser.add_argument("--out", type=Path, default=ROOT / "results/mink_collision.json")
    args = parser.parse_args()
    results: dict = {
        "machine": {"cpu": platform.processor() or platform.machine(), "python": platform.python_version()},
        "d_min_m": D_MIN,
        "steps": args.steps,
        "load_average_1min": os.getloadavg()[0],  # the times mean little on a loaded host
    }
    for name, run in (("esb", run_esb), ("mink", run_mink)):
        qs, times = run(args.steps)
        results[name] = {**_stats(times[20:]), **judge(qs)}
        r = results[name]
        print(
            f"{name:5s} step p50 {r['p50_us']:8.1f} us  p99 {r['p99_us']:8.1f} us  min distance "
            f"{r['min_distance_m']:.4f} m (d_min {D_MIN})  hand to target {r['final_error_m']:.3f} m"
        )
    write_results(args.out, results)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
