"""Configuration of the controller service: its section of the system file (esb_config.models.
ControllerSettings, where every default is defined), under command-line flags for standalone use.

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
from dataclasses import dataclass, field
from pathlib import Path

from esb_config.load import SystemFileError
from esb_config.models import CameraSettings, ControllerSettings
from esb_config.service import add_config_argument, check_flags, settings_for
from esb_core.qp import Prioritization, QPWeights
from esb_core.solvers import SOLVERS
from esb_robots.arm import Arm
from esb_robots.catalog import load_arm, model_names
from esb_robots.description import DescriptionError
from esb_robots.scene import EE_SITE
from esb_runtime import frames, realtime
from esb_runtime.clock import Clock, clock_for
from esb_runtime.modes import Mode, parse_mode
from esb_runtime.service import STATUS_PERIOD_S
from esb_runtime.session import SessionConfig, add_connection_arguments, session_config
from esb_runtime.topics import DEFAULT_ROBOT

SERVICE = "controller"
CONTROLLERS = ("esb", "hqp")  # --controller

TAG_SOURCES = ("vision", "simulator")
_D = ControllerSettings()  # the system's defaults (esb_config.models): one definition
DEFAULT_WEIGHTS = _D.weights.to_qp()


@dataclass
class ControllerServiceConfig:
    robot: str = DEFAULT_ROBOT
    arm: Arm = field(default_factory=load_arm)  # the robot: pinocchio's model is built from its description
    tasks_file: Path | None = None  # a scenario YAML; its tasks and safety sections are loaded at start
    safety_file: Path | None = None  # a scenario YAML; only its safety section (the hard limits) is loaded at start
    obstacles: tuple[dict, ...] = ()  # the system file's obstacles (esb_core.obstacles specs), loaded at start
    solver: str = _D.solver
    controller: str = _D.kind  # "esb": QP (13) per stack; "hqp": the strict-hierarchy baseline (esb_core.hqp)
    mode: Mode = Mode.VELOCITY  # velocity: u = qdot (eq. 7); torque: Section V's torque QP (esb_core.torque)
    torque_damping: float = _D.torque_damping  # [Nm s/rad] torque mode: nominal torque g(q) - damping qdot
    torque_gain2: float = _D.torque_gain2  # [1/s] torque mode: gamma' of hdot' + gamma' h' >= -delta (eq. 50)
    conflict_tol: float = _D.conflict_tol  # a stack task with slack delta above this is reported as yielding
    prioritization: Prioritization = Prioritization.RELAXED
    weights: QPWeights = field(default_factory=lambda: QPWeights(**vars(DEFAULT_WEIGHTS)))
    transition_time: float = _D.transition_time  # Prop. 7 blend duration T [s]
    vision_max_age: float = _D.vision_max_age  # [s of sim time]; a vision task without a newer detection is suspended
    max_tasks: int = _D.max_tasks  # most tasks and limits the controller holds (start-up and task.add together)
    ee_frame: str = EE_SITE
    max_tracking_error: float = 0.2  # |q_d - q| per joint [rad] kept by clamping q_d (no wind-up while blocked)
    resync_gap: float = 0.5  # a jump in state stamps larger than this [s] (or backwards) re-synchronises q_d
    status_period_s: float = STATUS_PERIOD_S  # [s] between ServiceStatus reports
    poll_s: float = 2e-3  # longest idle wait of the loop (a state or tag sample ends it at once)
    lockstep: bool = False  # the simulator waits for each command; tag detections are applied by lockstep_tags
    tag_source: str = "vision"  # whose tag detections the look-at tasks take: "vision" or "simulator" (true pose)
    lockstep_tag_delay: int = _D.lockstep_tag_delay  # [cycles] lockstep: from a frame to its detection's use
    lockstep_tag_timeout: float = _D.lockstep_tag_timeout  # [s wall time] lockstep: longest wait for a detection
    # [cycles] lockstep: a frame is taken of each state whose seq is a multiple (robots[].camera.rate_hz, the
    # simulator's own schedule: esb_runtime.frames)
    camera_every: int = frames.camera_every(CameraSettings().rate_hz)
    rt_priority: int = 0  # SCHED_FIFO priority of every thread (esb_runtime.realtime); 0: normal scheduling
    session: SessionConfig = field(default_factory=SessionConfig.from_network)

    @property
    def clock(self) -> Clock:
        """The clock the controller runs on (esb_runtime.clock); on ticks it waits up to lockstep_tag_timeout
        for a frame's detection."""
        return clock_for(self.lockstep, self.lockstep_tag_timeout)

    @classmethod
    def from_args(cls, argv: list[str] | None = None) -> ControllerServiceConfig:
        """The configuration of `python -m esb_controller [--config FILE] [--robot NAME] [flags]`: the robot's
        section of the system file, each flag over its value; a bad value exits with one line per problem."""
        p = argparse.ArgumentParser(
            prog="python -m esb_controller",
            description="ESB task controller: answers every esb.JointState with an esb.JointCommand (one QP per "
            "stack per cycle) and takes stack/task requests. Settings come from the system file (--config).",
        )
        try:
            found = settings_for(argv)
        except SystemFileError as exc:
            p.error(str(exc))
        robot, c, run = found.robot, found.robot.controller, found.system.run
        add_config_argument(p)
        p.add_argument("--robot", default=robot.name, help="robot name in the Zenoh keys (default %(default)s)")
        p.add_argument(
            "--mode",
            default=robot.mode,
            help="velocity (u = qdot) or torque (Section V: the torque QP, torque bounds as integral CBFs) "
            "(default %(default)s)",
        )
        p.add_argument("--torque-damping", type=float, default=c.torque_damping, help="[Nm s/rad] (%(default)s)")
        p.add_argument(
            "--torque-gain2", type=float, default=c.torque_gain2, help="gamma' of eq. 50 [1/s] (%(default)s)"
        )
        p.add_argument(
            "--model",
            default=robot.model,
            help=f"the arm: {', '.join(model_names())} or a .urdf / MJCF path; the simulator must run the same "
            "(default %(default)s)",
        )
        p.add_argument("--ee-frame", default=robot.ee_frame, help="the description's end-effector frame")
        p.add_argument("--camera-frame", default=robot.camera_frame, help="the wrist camera's frame (default: EE)")
        p.add_argument("--tasks", type=Path, help="scenario YAML whose tasks and safety sections are loaded at start")
        p.add_argument(
            "--safety",
            type=Path,
            default=robot.scenario if found.from_file else None,
            help="scenario YAML or shipped name whose safety section (joint limits, velocity limits) is loaded at "
            "start and fixed: no request can remove it (default: the system file's scenario; none without a file)",
        )
        p.add_argument("--solver", choices=sorted(SOLVERS), default=c.solver, help="QP solver (%(default)s)")
        p.add_argument("--controller", choices=CONTROLLERS, default=c.kind, help="esb (QP 13) or hqp (%(default)s)")
        p.add_argument("--conflict-tol", type=float, default=c.conflict_tol, help="yielding slack (%(default)g)")
        p.add_argument(
            "--prioritization",
            choices=[m.value for m in Prioritization],
            default=c.prioritization,
            help="QP (7) none, (12) fixed, (13) relaxed",
        )
        w = c.weights
        p.add_argument("--l-delta", type=float, default=w.l_delta, help="slack weight (default %(default)g)")
        p.add_argument("--l-v", type=float, default=w.l_v, help="relaxation weight (default %(default)g)")
        p.add_argument("--kappa", type=float, default=w.kappa, help="priority ratio (default %(default)g)")
        p.add_argument("--transition-time", type=float, default=c.transition_time, help="blend T [s] (%(default)s)")
        p.add_argument("--vision-max-age", type=float, default=c.vision_max_age, help="[s] (default %(default)s)")
        p.add_argument("--max-tasks", type=int, default=c.max_tasks, help="most tasks held (default %(default)s)")
        p.add_argument(
            "--lockstep",
            action=argparse.BooleanOptionalAction,
            default=run.lockstep,
            help="the simulator runs in lockstep: each frame's tag detection is applied --lockstep-tag-delay "
            "cycles after the frame, waiting for it if need be",
        )
        p.add_argument("--tag-source", choices=TAG_SOURCES, default=c.tag_source, help="vision or simulator/tag")
        p.add_argument("--lockstep-tag-delay", type=int, default=c.lockstep_tag_delay, metavar="CYCLES")
        p.add_argument("--lockstep-tag-timeout", type=float, default=c.lockstep_tag_timeout, metavar="S")
        realtime.add_priority_flag(p, default=(run.rt_priority or 0) if found.from_file else 0)
        add_connection_arguments(p)
        a = p.parse_args(argv)
        try:
            settings = check_flags(
                ControllerSettings,
                dict(
                    kind=a.controller,
                    solver=a.solver,
                    prioritization=a.prioritization,
                    weights=dict(l_delta=a.l_delta, l_v=a.l_v, kappa=a.kappa),
                    transition_time=a.transition_time,
                    vision_max_age=a.vision_max_age,
                    max_tasks=a.max_tasks,
                    conflict_tol=a.conflict_tol,
                    torque_damping=a.torque_damping,
                    torque_gain2=a.torque_gain2,
                    tag_source=a.tag_source,
                    lockstep_tag_delay=a.lockstep_tag_delay,
                    lockstep_tag_timeout=a.lockstep_tag_timeout,
                ),
                {"kind": "--controller"},
            )
        except SystemFileError as exc:
            p.error(str(exc))
        try:
            mode = parse_mode(a.mode)
        except ValueError as exc:
            p.error(f"--mode: {exc}")
        try:
            arm = load_arm(a.model, a.ee_frame, a.camera_frame)
        except DescriptionError as exc:
            p.error(f"--model: {exc}")
        return cls(
            robot=a.robot,
            arm=arm,
            tasks_file=a.tasks,
            safety_file=a.safety,
            obstacles=tuple(o.spec() for o in robot.obstacles) if found.from_file else (),
            solver=settings.solver,
            controller=settings.kind,
            mode=mode,
            torque_damping=settings.torque_damping,
            torque_gain2=settings.torque_gain2,
            conflict_tol=settings.conflict_tol,
            prioritization=Prioritization(settings.prioritization),
            weights=settings.weights.to_qp(),
            transition_time=settings.transition_time,
            vision_max_age=settings.vision_max_age,
            lockstep=a.lockstep,
            tag_source=settings.tag_source or "vision",
            lockstep_tag_delay=settings.lockstep_tag_delay,
            lockstep_tag_timeout=settings.lockstep_tag_timeout,
            camera_every=frames.camera_every(robot.camera.rate_hz),
            rt_priority=a.rt_priority,
            max_tasks=settings.max_tasks,
            session=session_config(a, found.system.network, lockstep=a.lockstep),
        )
