"""`esb stack analyze [STACK]`: Table I, Prop. 6 and the tasks a stack gives up, at one configuration.

Where the configuration comes from:

* live (default): the latest joint state, tag detection and controller status on Zenoh, and the controller's
  own tasks (task.list); the stack defaults to the active one. The tag detection is applied at the current q
  (the live history of states is not at hand), which is what the controller does up to one camera period.
* ``--q Q1,...,Q7``: given joint values [rad], the tasks of ``--scenario`` (default: the paper's); STACK is
  required (no controller to ask).
* ``--log FILE --at T``: the joint state recorded at simulation time T (the latest at or before it), the
  tag detection the controller had then (from_log) applied at the joint state of its own stamp, as it does, the
  tasks of the scenario the log carries as an attachment (or ``--scenario``), the stack the controller had.

The controller is rebuilt here with the service's defaults (weights, transition time) and the same kind
(esb or hqp: from the status, or ``--controller``); the stack's QP is solved once (esb_core.stack_analysis).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader

from esb_config.load import SystemFileError
from esb_config.models import ControllerSettings
from esb_config.service import settings_named
from esb_core.controller import ControllerConfig, EsbController
from esb_core.hqp import hqp_velocity_controller
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.obstacles import obstacle_from_spec
from esb_core.stack import Stack, StackError, parse_stack
from esb_core.stack_analysis import DELTA_TOL, StackAnalysis, analyze_stack
from esb_core.task_specs import add_from_spec
from esb_core.tasks import TAG, TaskSpecError, load_task_modules, tasks_measuring
from esb_robots.catalog import SHIPPED, load_arm
from esb_robots.description import DescriptionError
from esb_robots.pinocchio_arm import arm_geometry, arm_model
from esb_robots.scenario import DEFAULT_SCENARIO
from esb_robots.scenario_file import load_scenario_obstacles, load_scenario_specs
from esb_runtime import client, decode, topics
from esb_runtime.commands import CliError, session_for
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.topics import CYCLE_S
from esb_tools.logs.contract import has_field
from esb_tools.logs.read import open_log

LIVE_WINDOW_S = 0.5  # how long to listen for the latest state, detection and status
_CONTROLLER = ControllerSettings()  # the system's controller defaults (esb_config.models)
VISION_MAX_AGE = _CONTROLLER.vision_max_age  # [s]: the controller's default for a look-at without its own max_age


@dataclass
class Snapshot:
    """Everything one analysis needs: joint values at a sim time, the tasks, the stack, the last detection."""

    q: np.ndarray
    t: float
    specs: list[dict[str, Any]]
    stack: Stack | None  # None: the caller must name one
    controller: str  # "esb" or "hqp"
    detection: Any = None  # a TagDetection (esb_pb2's, or decoded from a log with the log's schema)
    q_detection: np.ndarray | None = None  # q at the detection's stamp (None: at q)
    source: str = ""
    qd: np.ndarray | None = None  # measured joint velocities [rad/s] (torque-mode rows need them)
    model: str | None = None  # the shipped arm a log names (its recorder's metadata); None: the system file's robot's
    obstacles: list[dict[str, Any]] = field(default_factory=list)  # the world's (esb_core.obstacles specs)


def build_controller(snapshot: Snapshot, kind: str, system_file: str | None = None) -> EsbController:
    """A controller with the service's defaults and the snapshot's tasks, the detection applied; the arm is the
    one the log ran, else the robot of `system_file` (None: $ESB_CONFIG's, else the default's)."""
    load_task_modules()
    try:
        if snapshot.model in SHIPPED:
            arm = load_arm(snapshot.model)
        else:
            robot = settings_named(system_file, None).robot
            arm = load_arm(robot.model, robot.ee_frame, robot.camera_frame)
    except SystemFileError as exc:
        raise CliError(str(exc)) from None
    except DescriptionError as exc:
        raise CliError(f"robots[0].model: {exc}") from None
    model = PinocchioModel(arm_model(arm), geometry=arm_geometry(arm), home=arm.q0)  # as the controller has it
    config = ControllerConfig(weights=_CONTROLLER.weights.to_qp())  # the system's defaults
    controller = hqp_velocity_controller(model, config=config) if kind == "hqp" else EsbController(model, config=config)
    try:
        for obstacle in snapshot.obstacles:  # before the distance tasks that name them
            model.obstacles.add(obstacle_from_spec(obstacle))
        for spec in snapshot.specs:
            add_from_spec(controller, spec, {TAG: VISION_MAX_AGE})
    except TaskSpecError as exc:
        raise CliError(f"{snapshot.source}: {exc}") from None
    msg = snapshot.detection
    if msg is not None and msg.visible and len(msg.position) == 3:
        model.update(snapshot.q if snapshot.q_detection is None else snapshot.q_detection)
        for task in tasks_measuring(controller.tasks.values(), TAG):
            task.set_measurement(np.array(msg.position, float), msg.header.stamp, model)
    return controller


def _parse_q(text: str) -> np.ndarray:
    try:
        q = np.array([float(v) for v in text.replace(" ", ",").split(",") if v], float)
    except ValueError:
        raise CliError(
            f"--q {text!r}: expected joint values in rad separated by commas, e.g. 0,0.5,0,-1.2,0,0.8,0"
        ) from None
    if not np.isfinite(q).all():
        raise CliError(f"--q {text!r}: joint values must be finite numbers")
    return q


def _scenario_specs(path: str | Path) -> list[dict[str, Any]]:
    try:
        return load_scenario_specs(Path(path), ("safety", "tasks"))
    except TaskSpecError as exc:
        raise CliError(str(exc)) from None


def _scenario_obstacles(path: str | Path) -> list[dict[str, Any]]:
    """The world's obstacles a scenario file gives (their specs at its start: a run's moves are not replayed)."""
    try:
        return [o.spec() for o in load_scenario_obstacles(Path(path))]
    except TaskSpecError as exc:
        raise CliError(str(exc)) from None


def from_q(args: argparse.Namespace) -> Snapshot:
    """--q: the given joint values at t = --at (default 0), the scenario's tasks."""
    q = _parse_q(args.q)
    scenario = args.scenario or str(DEFAULT_SCENARIO)
    specs, obstacles = _scenario_specs(scenario), _scenario_obstacles(scenario)
    return Snapshot(q, args.at or 0.0, specs, None, args.controller or "esb", source=scenario, obstacles=obstacles)


def from_log(path: Path, at: float, scenario: str | None) -> Snapshot:
    """--log FILE --at T: the recorded state and status at or before sim time T, and the tag detection the
    controller had then: in lockstep the latest one of a frame at least lockstep_tag_delay cycles older
    (esb_controller.lockstep_tags), in realtime the latest one recorded before the state."""
    # decoded with the schema the log carries (esb_tools.logs.read): the classes are not esb_pb2's
    state: Any = None
    state_ns = 0
    status: Any = None
    detections: list[tuple[int, Any]] = []  # (log time [ns], detection)
    history: list[tuple[float, np.ndarray]] = []
    lockstep = False
    with open_log(path) as log:
        model = log.metadata().get("recorder", {}).get("model")
        wanted = [c.topic for c in log.channels if log.schema_name(c) in _SCHEMAS]
        for m in log.messages(wanted):
            msg = m.decoded
            if msg is None or msg.header.stamp > at + 1e-9:
                continue
            if m.schema == "esb.RobotStatus" or (m.schema == "esb.JointState" and has_field(msg, "lockstep")):
                lockstep = lockstep or msg.lockstep  # the robot's status, or an earlier contract's JointState
            if m.schema == "esb.JointState" and len(msg.position):
                if state is None or msg.header.stamp >= state.header.stamp:
                    state, state_ns = msg, m.log_time
                history.append((msg.header.stamp, np.array(msg.position, float)))
            elif m.schema == "esb.ControllerStatus":
                if status is None or msg.header.stamp >= status.header.stamp:
                    status = msg
            elif m.schema == "esb.TagDetection":
                detections.append((m.log_time, msg))
    if state is None:
        raise CliError(f"{path}: no joint state at or before t = {at:g} s")
    if lockstep:
        newest = state.header.stamp - _CONTROLLER.lockstep_tag_delay * CYCLE_S + 1e-6
        applied = [d for _, d in detections if d.header.stamp <= newest]
    else:
        applied = [d for ns, d in detections if ns <= state_ns]
    detection = max(applied, key=lambda d: d.header.stamp, default=None)
    q_detection = None
    if detection is not None:
        before = [q for t, q in history if t <= detection.header.stamp + 1e-9]
        q_detection = before[-1] if before else None
    if scenario:
        specs, obstacles = _scenario_specs(scenario), _scenario_obstacles(scenario)
    else:
        specs, obstacles = _attached_scenario(path)
    stack = parse_stack(status.stack) if status is not None and status.stack else None
    kind = status.controller if status is not None and status.controller else "esb"
    return Snapshot(
        np.array(state.position, float),
        state.header.stamp,
        specs,
        stack,
        kind,
        detection,
        q_detection,
        f"{path} at t = {state.header.stamp:.3f} s",
        np.array(state.velocity, float) if len(state.velocity) == len(state.position) else None,
        model,
        obstacles,
    )


_SCHEMAS = {"esb.JointState", "esb.RobotStatus", "esb.ControllerStatus", "esb.TagDetection"}


def _attached_scenario(path: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The task specs and obstacles of the scenario file `esb up` attached to the log."""
    with path.open("rb") as f:
        for attachment in make_reader(f).iter_attachments():
            if attachment.name.endswith((".yaml", ".yml")):
                with tempfile.NamedTemporaryFile("wb", suffix=".yaml") as tmp:
                    tmp.write(attachment.data)
                    tmp.flush()
                    return _scenario_specs(tmp.name), _scenario_obstacles(tmp.name)
    raise CliError(f"{path}: no scenario attached to the log; name its tasks with --scenario FILE")


def from_live(args: argparse.Namespace) -> Snapshot:
    """The running system: the latest state, detection and status, and the controller's task list."""
    robot = args.robot
    keys = [topics.JOINT_STATE.key(robot), topics.TAG_DETECTION.key(robot), topics.CONTROLLER_STATUS.key(robot)]
    with session_for(args) as session:
        samples = client.latest_samples(session, keys, LIVE_WINDOW_S)
        listing = client.command(session, topics.controller_request_key(robot), "task.list")
        world = client.command(session, topics.controller_request_key(robot), "obstacle.list")

    def decoded(topic: topics.Topic[Any], key: str) -> Any:
        if key not in samples:
            return None
        try:
            return decode.receive(topic, samples[key].payload.to_bytes())
        except topics.DecodeError:
            return None

    state = decoded(topics.JOINT_STATE, keys[0])
    detection = decoded(topics.TAG_DETECTION, keys[1])
    status = decoded(topics.CONTROLLER_STATUS, keys[2])
    if not isinstance(state, pb.JointState) or not len(state.position):
        raise CliError(f"no joint state on {keys[0]} within {LIVE_WINDOW_S:g} s: is the simulator running?")
    specs = list(listing["tasks"])
    kind = status.controller if isinstance(status, pb.ControllerStatus) and status.controller else "esb"
    return Snapshot(
        np.array(state.position, float),
        state.header.stamp,
        specs,
        parse_stack(listing["stack"]),
        kind,
        detection if isinstance(detection, pb.TagDetection) else None,
        None,
        f"live robot {robot} at t = {state.header.stamp:.3f} s",
        np.array(state.velocity, float) if len(state.velocity) == len(state.position) else None,
        obstacles=list(world["obstacles"]) if isinstance(world, dict) else [],
    )


def analyze(args: argparse.Namespace) -> tuple[Snapshot, StackAnalysis]:
    """The snapshot the flags name and the analysis of the stack there."""
    if args.log is not None and args.q is not None:
        raise CliError("give either --log FILE --at T or --q, not both")
    if args.log is not None:
        if args.at is None:
            raise CliError("--log needs --at T: the simulation time [s] of the configuration to analyse")
        snapshot = from_log(args.log, args.at, args.scenario)
    elif args.q is not None:
        snapshot = from_q(args)
    else:
        snapshot = from_live(args)
    kind = args.controller or snapshot.controller
    controller = build_controller(snapshot, kind, getattr(args, "config", None))
    if len(snapshot.q) != controller.model.nq:
        raise CliError(f"{len(snapshot.q)} joint values given; the robot has {controller.model.nq} joints")
    try:
        stack = parse_stack(args.stack) if args.stack else snapshot.stack
        if stack is None:
            raise CliError("name the stack to analyse, e.g. 'p1 < p2 < v' (with --q there is no active one)")
        result = analyze_stack(
            controller,
            snapshot.q,
            snapshot.t,
            stack,
            snapshot.qd,
            delta_tol=DELTA_TOL if args.delta_tol is None else args.delta_tol,
        )
    except StackError as exc:
        raise CliError(str(exc)) from None
    snapshot.controller = kind
    return snapshot, result


def run(args: argparse.Namespace) -> int:
    snapshot, result = analyze(args)
    if args.json:
        print(json.dumps({"source": snapshot.source, "controller": snapshot.controller, **result.to_dict()}, indent=2))
        return 0
    qps = f"{result.qp_count} QP(s): {result.qp_status}"
    print(f"stack {result.stack} ({snapshot.controller}, {qps}), {snapshot.source}")
    for line in result.sentences():
        print(f"  {line}")
    if result.relations:
        print("  Table I at this q:")
        for r in result.relations:
            angle = "" if np.isnan(r.angle_deg) else f" ({r.angle_deg:.1f}°)"
            print(f"    {r.first} - {r.second}: {r.relation}{angle}")
    return 0
