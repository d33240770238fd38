"""Configuration of the controller service: command-line flags over environment over defaults.

QP weights, chosen on the iiwa 7 model at 3 ms with the paper's tasks and the paper_short timeline
(kinematic closed loop, q += u dt; figures in the controller report):

* kappa = 1e4: at the steady state of two conflicting position tasks (Prop. 6: gamma_1 h_1 =
  gamma_2 h_2 / kappa) the top one stays d / (1 + sqrt(kappa)) from its target, d = |p1 - p2| =
  0.41 m: 4 mm here, 1.3 cm at kappa = 1000, 4 cm at 100, 10 cm at the core's default 10.
* l_delta = 300: a slack on a quadratic task h = -k/2 |e|^2 is cheaper than the motion it replaces
  once |e| < ~1/sqrt(l_delta); 1e3 gives the same accuracy, but 1e4..1e6 make u chatter by
  1..20 rad/s between cycles when tasks conflict (and OSQP hits its iteration limit).
* l_v = 10: a cheap relaxation v of the priority rows keeps u smooth (largest per-cycle change
  0.04 rad/s over the whole scenario); l_v >= 1e3 with kappa >= 1e3 chatters.
* class-K gains gamma = 1 (the task descriptions' default; a spec's own `gain` wins): gamma = 2 on the
  position tasks converges faster but raises the per-cycle change of u to 0.3..1.5 rad/s.
* solver OSQP (the paper's): polished to the exact active-set solution, within a 200-iteration budget; what
  it cannot solve in time (30-45 % of the QPs in the conflicting stacks at kappa = 1e4) DAQP answers
  (esb_core.solvers.osqp_solver). `--solver daqp` makes DAQP the primary solver (same u; a shorter ESB step in
  the realtime loop, bench/loop.py).
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass, field
from pathlib import Path

from esb_core.qp import Prioritization, QPWeights
from esb_core.solvers import SOLVERS
from esb_core.stack_analysis import DELTA_TOL
from esb_robots.arm import Arm
from esb_robots.catalog import (
    CAMERA_FRAME_ENV,
    DEFAULT_MODEL,
    EE_FRAME_ENV,
    MODEL_ENV,
    load_arm,
    model_names,
    robot_key_from_env,
)
from esb_robots.description import DescriptionError
from esb_robots.scene import EE_SITE
from esb_runtime import realtime
from esb_runtime.modes import MODE_ENV, Mode, parse_mode
from esb_runtime.service import STATUS_PERIOD_S
from esb_runtime.session import SessionConfig, positive_float
from esb_runtime.topics import DEFAULT_ROBOT

SERVICE = "controller"
CONTROLLERS = ("esb", "hqp")  # --controller

TAG_SOURCES = ("vision", "simulator")
DEFAULT_WEIGHTS = QPWeights(l=300.0, l_delta=300.0, l_v=10.0, kappa=1e4)


@dataclass
class ControllerServiceConfig:
    robot: str = DEFAULT_ROBOT
    arm: Arm = field(default_factory=load_arm)  # the robot: pinocchio's model is built from its description
    tasks_file: Path | None = None  # a scenario YAML; its tasks and safety sections are loaded at start
    safety_file: Path | None = None  # a scenario YAML; only its safety section (the hard limits) is loaded at start
    solver: str = "osqp"
    controller: str = "esb"  # "esb": QP (13) per stack; "hqp": the strict-hierarchy baseline (esb_core.hqp)
    mode: Mode = Mode.VELOCITY  # velocity: u = qdot (eq. 7); torque: Section V's torque QP (esb_core.torque)
    torque_damping: float = 50.0  # [Nm s/rad] torque mode: the nominal torque g(q) - damping qdot (TorqueConfig)
    torque_gain2: float = 4.0  # [1/s] torque mode: gamma' of hdot' + gamma' h' >= -delta (eq. 50)
    conflict_tol: float = DELTA_TOL  # a stack task with slack delta above this is reported as yielding
    prioritization: Prioritization = Prioritization.RELAXED
    weights: QPWeights = field(default_factory=lambda: QPWeights(**vars(DEFAULT_WEIGHTS)))
    transition_time: float = 1.5  # Prop. 7 blend duration T [s]
    vision_max_age: float = 0.25  # [s of sim time]; a vision task without a newer detection is suspended
    max_tasks: int = 64  # most tasks and limits the controller holds (start-up and task.add together)
    ee_frame: str = EE_SITE
    max_tracking_error: float = 0.2  # |q_d - q| per joint [rad] kept by clamping q_d (no wind-up while blocked)
    resync_gap: float = 0.5  # a jump in state stamps larger than this [s] (or backwards) re-synchronises q_d
    status_period_s: float = STATUS_PERIOD_S  # [s] between ServiceStatus reports
    poll_s: float = 2e-3  # longest idle wait of the loop (a state or tag sample ends it at once)
    lockstep: bool = False  # the simulator waits for each command; tag detections are applied by lockstep_tags
    tag_source: str = "vision"  # whose tag detections the look-at tasks take: "vision" or "simulator" (true pose)
    lockstep_tag_delay: int = 10  # [cycles] lockstep: a frame's detection is applied this many cycles after it
    lockstep_tag_timeout: float = 1.0  # [s of wall time] lockstep: longest wait for a frame's detection
    rt_priority: int = 0  # SCHED_FIFO priority of every thread (esb_runtime.realtime); 0: normal scheduling
    session: SessionConfig = field(default_factory=SessionConfig.from_env)

    @classmethod
    def from_args(cls, argv: list[str] | None = None) -> ControllerServiceConfig:
        env = os.environ
        d = DEFAULT_WEIGHTS
        p = argparse.ArgumentParser(
            prog="python -m esb_controller",
            description="ESB task controller: answers every esb.JointState with an esb.JointCommand (one QP per "
            "stack per cycle) and takes stack/task requests. Zenoh endpoints come from "
            "ESB_ZENOH_CONNECT / ESB_ZENOH_LISTEN / ESB_ZENOH_CONFIG.",
        )
        p.add_argument(
            "--robot",
            default=robot_key_from_env(),
            help="robot name in the Zenoh keys (env ESB_ROBOT, default: ESB_MODEL's key, %(default)s)",
        )
        p.add_argument(
            "--mode",
            default=env.get(MODE_ENV) or cls.mode.value,
            help="velocity (u = qdot) or torque (Section V: the torque QP, torque bounds as integral CBFs) "
            f"(env {MODE_ENV}, default %(default)s)",
        )
        p.add_argument(
            "--torque-damping",
            type=float,
            default=cls.torque_damping,
            help="torque mode: damping of the nominal torque g(q) - damping qdot [Nm s/rad] (default %(default)s)",
        )
        p.add_argument(
            "--torque-gain2",
            type=positive_float,
            default=cls.torque_gain2,
            help="torque mode: gamma' of the auxiliary CBF rows, eq. 50 [1/s] (default %(default)s)",
        )
        p.add_argument(
            "--model",
            default=env.get(MODEL_ENV) or DEFAULT_MODEL,
            help=f"the arm: {', '.join(model_names())} or a .urdf / MJCF path; the simulator must run the same "
            f"(env {MODEL_ENV}, default %(default)s)",
        )
        p.add_argument(
            "--ee-frame",
            default=env.get(EE_FRAME_ENV) or None,
            help=f"the description's end-effector frame (env {EE_FRAME_ENV}; required for a path)",
        )
        p.add_argument(
            "--camera-frame",
            default=env.get(CAMERA_FRAME_ENV) or None,
            help=f"the frame the wrist camera is fixed to (env {CAMERA_FRAME_ENV}; default: the end effector)",
        )
        p.add_argument(
            "--tasks",
            type=Path,
            default=env.get("ESB_CONTROLLER_TASKS"),
            help="scenario YAML whose tasks and safety sections are loaded at start "
            "(env ESB_CONTROLLER_TASKS; default: none, the supervisor adds them)",
        )
        p.add_argument(
            "--safety",
            type=Path,
            default=env.get("ESB_CONTROLLER_SAFETY"),
            help="scenario YAML or shipped scenario name whose safety section (joint limits, velocity "
            "limits) is loaded at start "
            "and fixed: no request can remove it (env ESB_CONTROLLER_SAFETY; esb up passes its "
            "scenario)",
        )
        p.add_argument(
            "--solver",
            choices=sorted(SOLVERS),
            default=env.get("ESB_CONTROLLER_SOLVER", cls.solver),
            help="QP solver (env ESB_CONTROLLER_SOLVER, default %(default)s)",
        )
        p.add_argument(
            "--controller",
            choices=CONTROLLERS,
            default=env.get("ESB_CONTROLLER", cls.controller),
            help="esb: one QP (13) per stack (the paper's); hqp: the strict-hierarchy baseline, M + 1 QPs per "
            "stack (env ESB_CONTROLLER, default %(default)s)",
        )
        p.add_argument(
            "--conflict-tol",
            type=positive_float,
            default=cls.conflict_tol,
            help="slack delta above which a task is reported as yielding in the status (default %(default)g)",
        )
        p.add_argument(
            "--prioritization",
            choices=[m.value for m in Prioritization],
            default=Prioritization.RELAXED.value,
            help="QP (7) none, (12) fixed, (13) relaxed",
        )
        p.add_argument("--l-delta", type=positive_float, default=d.l_delta, help="slack weight (default %(default)g)")
        p.add_argument("--l-v", type=positive_float, default=d.l_v, help="relaxation weight (default %(default)g)")
        p.add_argument("--kappa", type=positive_float, default=d.kappa, help="priority ratio (default %(default)g)")
        p.add_argument("--transition-time", type=float, default=1.5, help="stack blend T [s] (default 1.5)")
        p.add_argument(
            "--vision-max-age",
            type=positive_float,
            default=cls.vision_max_age,
            help="oldest usable tag detection [s of sim time] (default %(default)s)",
        )
        p.add_argument(
            "--max-tasks",
            type=int,
            default=env.get("ESB_CONTROLLER_MAX_TASKS", cls.max_tasks),
            help="most tasks and limits the controller holds; task.add beyond it is refused "
            "(env ESB_CONTROLLER_MAX_TASKS, default %(default)s)",
        )
        p.add_argument(
            "--lockstep",
            action="store_true",
            default=env.get("ESB_SIM_LOCKSTEP", "0") == "1",
            help="the simulator runs in lockstep: each frame's tag detection is applied a fixed number of "
            "cycles after the frame (--lockstep-tag-delay), waiting for it if need be (env ESB_SIM_LOCKSTEP=1)",
        )
        p.add_argument(
            "--tag-source",
            choices=TAG_SOURCES,
            default=env.get("ESB_CONTROLLER_TAG_SOURCE", cls.tag_source),
            help="vision: the tag as vision finds it in the camera images (vision/tag); simulator: the tag's "
            "true pose from the simulator (simulator/tag, `esb up --no-camera`) "
            "(env ESB_CONTROLLER_TAG_SOURCE, default %(default)s)",
        )
        p.add_argument(
            "--lockstep-tag-delay",
            type=int,
            default=cls.lockstep_tag_delay,
            metavar="CYCLES",
            help="lockstep: cycles between a camera frame and the cycle its detection is applied in, the "
            "latency of the camera pipeline the run models (default %(default)s: 30 ms)",
        )
        p.add_argument(
            "--lockstep-tag-timeout",
            type=positive_float,
            default=cls.lockstep_tag_timeout,
            metavar="S",
            help="lockstep: wall time to wait for a frame's detection before going on without it (default %(default)s)",
        )
        realtime.add_priority_flag(p)
        a = p.parse_args(argv)
        if a.transition_time < 0:
            p.error("--transition-time must be >= 0")
        if a.kappa <= 1:
            p.error("--kappa must be > 1")
        if a.max_tasks < 1:
            p.error("--max-tasks must be >= 1")
        if a.lockstep_tag_delay < 1:
            p.error("--lockstep-tag-delay must be >= 1 cycle")
        if a.torque_damping < 0:
            p.error("--torque-damping must be >= 0")
        try:
            mode = parse_mode(a.mode)
        except ValueError as exc:
            p.error(f"--mode: {exc}")
        try:
            arm = load_arm(a.model, a.ee_frame, a.camera_frame)
        except DescriptionError as exc:
            p.error(f"--model: {exc}")
        weights = QPWeights(l=a.l_delta, l_delta=a.l_delta, l_v=a.l_v, kappa=a.kappa)
        return cls(
            robot=a.robot,
            arm=arm,
            tasks_file=a.tasks,
            safety_file=a.safety,
            solver=a.solver,
            controller=a.controller,
            mode=mode,
            torque_damping=a.torque_damping,
            torque_gain2=a.torque_gain2,
            conflict_tol=a.conflict_tol,
            prioritization=Prioritization(a.prioritization),
            weights=weights,
            transition_time=a.transition_time,
            vision_max_age=a.vision_max_age,
            lockstep=a.lockstep,
            tag_source=a.tag_source,
            lockstep_tag_delay=a.lockstep_tag_delay,
            lockstep_tag_timeout=a.lockstep_tag_timeout,
            rt_priority=a.rt_priority,
            max_tasks=a.max_tasks,
        )
