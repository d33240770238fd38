"""What `esb log video` and `esb log snapshot` take from a log, on its simulation time axis (the messages'
header.stamp, or timestamp for Foxglove's messages, [s]): the joint states to replay, the controller's stack,
transition and task values for the overlay, holds and refused commands, the camera's frames and vision's
detections for the inset, the position tasks' targets, and the arm that ran.

The arm is the one the log names: the recorder's "scene" metadata (model, end-effector and camera frames), or for a
log of an earlier version its "recorder" metadata's model, or the iiwa 7 (the only arm there was before).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

from esb_robots.arm import Arm
from esb_robots.catalog import DEFAULT_MODEL, SHIPPED, load_arm
from esb_robots.description import DescriptionError
from esb_robots.scene_targets import TARGET_EVENTS, TaskTargets, scenario_task_specs
from esb_runtime.commands import CliError
from esb_tools.logs.contract import ROBOT_STATUS, HoldReasons, state_hold_reason
from esb_tools.logs.contract import field as contract_field
from esb_tools.logs.contract import word as contract_word
from esb_tools.logs.read import LogFile

JOINT_STATE = "esb.JointState"
CONTROLLER_STATUS = "esb.ControllerStatus"
CONTROLLER_EVENT = "esb.ControllerEvent"
TAG_DETECTION = "esb.TagDetection"
CALIBRATION = "foxglove.CameraCalibration"
IMAGES = ("foxglove.CompressedImage", "foxglove.RawImage")
REFUSED_EVENTS = ("stack_rejected",)  # controller events of a refused request


@dataclass(frozen=True)
class Status:
    """One ControllerStatus, as the overlay shows it."""

    stack: str
    previous_stack: str
    progress: float  # transition progress 0..1
    h: dict[str, float]  # each task's h, stacked tasks first in priority order
    stacked: tuple[str, ...]


@dataclass(frozen=True)
class Detection:
    visible: bool
    position: tuple[float, float, float] | None  # tag centre in the camera frame [m] (x right, y down, z forward)


@dataclass
class Timeline:
    """Values at simulation times: at(t) is the latest at or before t (None before the first)."""

    stamps: list[float] = field(default_factory=list)
    values: list = field(default_factory=list)

    def add(self, stamp: float, value: object) -> None:
        if self.stamps and stamp < self.stamps[-1]:  # out of order (a late sample): keep the axis sorted
            i = bisect.bisect_right(self.stamps, stamp)
            self.stamps.insert(i, stamp)
            self.values.insert(i, value)
        else:
            self.stamps.append(stamp)
            self.values.append(value)

    def at(self, t: float):  # -> value or None
        i = bisect.bisect_right(self.stamps, t + 1e-9) - 1
        return self.values[i] if i >= 0 else None

    def __len__(self) -> int:
        return len(self.stamps)


@dataclass
class Replay:
    """A log read for replay."""

    arm: Arm
    joint_names: tuple[str, ...] = ()
    states: Timeline = field(default_factory=Timeline)  # q [rad] per joint state, in joint_names' order
    holds: Timeline = field(default_factory=Timeline)  # hold reason ("" when not holding) per joint state
    statuses: Timeline = field(default_factory=Timeline)
    images: Timeline = field(default_factory=Timeline)  # (schema, payload) of the camera's frames
    detections: Timeline = field(default_factory=Timeline)
    intrinsics: tuple[float, float, float, float, int, int] | None = None  # fx, fy, cx, cy [px], width, height
    refused: list[tuple[float, str]] = field(default_factory=list)  # (stamp, what) of refused commands
    hold_marks: list[float] = field(default_factory=list)  # stamps where a hold began
    target_changes: list[tuple[float, str, str]] = field(default_factory=list)  # (stamp, kind, detail)
    task_specs: list[dict] = field(default_factory=list)  # the scenario's

    @property
    def start(self) -> float:
        return self.states.stamps[0]

    @property
    def end(self) -> float:
        return self.states.stamps[-1]

    def targets_at(self, t: float) -> TaskTargets:
        """The position targets held at simulation time t (the scenario's, then the events up to t)."""
        targets = TaskTargets(self.task_specs)
        for stamp, kind, detail in self.target_changes:
            if stamp > t:
                break
            targets.apply_event(kind, detail)
        return targets


def recorded_arm(log: LogFile) -> Arm:
    """The arm that ran, from the log's metadata; CliError when its description cannot be loaded here."""
    metadata = log.metadata()
    scene = metadata.get("scene", {})
    model = scene.get("model") or metadata.get("recorder", {}).get("model") or DEFAULT_MODEL
    ee_frame, camera_frame = scene.get("ee_frame") or None, scene.get("camera_frame") or None
    if model in SHIPPED:  # a shipped arm's own frames (and camera mount) unless the run said otherwise
        ee_frame = ee_frame if ee_frame != SHIPPED[model].ee_frame else None
        camera_frame = camera_frame if camera_frame != SHIPPED[model].camera.frame else None
    try:
        return load_arm(model, ee_frame, camera_frame)
    except DescriptionError as exc:
        raise CliError(f"{log.path}: the arm it recorded ({model}) cannot be loaded: {exc}") from exc


def read_replay(log: LogFile) -> Replay:
    """Everything the video needs from one pass over the log; CliError when it has no joint states."""
    replay = Replay(recorded_arm(log))
    wanted = {JOINT_STATE, ROBOT_STATUS, CONTROLLER_STATUS, CONTROLLER_EVENT, TAG_DETECTION, CALIBRATION, *IMAGES}
    robot_topics = [c.topic for c in log.channels if log.schema_name(c) in wanted]
    wrong_mode = 0
    holding = ""
    reasons = HoldReasons()
    held: list[tuple[float, int, Any]] = []  # (stamp, seq, state) of the holding states, their reasons after the pass
    for m in log.messages(robot_topics):
        msg = m.decoded
        if msg is None:
            continue
        if m.schema == JOINT_STATE:
            t = msg.header.stamp
            if not replay.joint_names:
                replay.joint_names = tuple(msg.names)
            if tuple(msg.names) != replay.joint_names or not np.isfinite(t):
                continue
            replay.states.add(t, np.array(msg.position, float))
            held.append((t, msg.header.seq, msg))
            wrong_mode = _wrong_mode(replay, t, msg, wrong_mode)
        elif m.schema == ROBOT_STATUS:
            reasons.add(msg)
            wrong_mode = _wrong_mode(replay, msg.header.stamp, msg, wrong_mode)
        elif m.schema == CONTROLLER_STATUS:
            tasks = sorted((t for t in msg.tasks if not t.safety), key=lambda t: (t.priority < 0, t.priority))
            stacked = tuple(t.name for t in tasks if t.priority >= 0)
            status = Status(
                msg.stack, msg.previous_stack, msg.transition_progress, {t.name: t.h for t in tasks}, stacked
            )
            replay.statuses.add(msg.header.stamp, status)
        elif m.schema == CONTROLLER_EVENT:
            kind = contract_word(msg, "kind")
            if kind in TARGET_EVENTS:
                replay.target_changes.append((msg.header.stamp, kind, msg.detail))
            elif kind in REFUSED_EVENTS:
                replay.refused.append((msg.header.stamp, msg.detail or kind))
        elif m.schema == TAG_DETECTION:
            position = tuple(msg.position) if msg.visible and len(msg.position) == 3 else None
            replay.detections.add(msg.header.stamp, Detection(msg.visible, position))
        elif m.schema == CALIBRATION and replay.intrinsics is None and len(msg.K) == 9:
            K = msg.K
            replay.intrinsics = (K[0], K[4], K[2], K[5], msg.width, msg.height)
        elif m.schema in IMAGES:
            stamp = msg.timestamp.seconds + msg.timestamp.nanos * 1e-9
            replay.images.add(stamp, (m.schema, m.data))
    if not len(replay.states):
        raise CliError(f"{log.path}: no joint states to replay (no esb.JointState messages with positions)")
    for t, _, msg in held:
        reason = (state_hold_reason(msg, reasons) or "hold") if msg.holding else ""
        if reason and not holding:
            replay.hold_marks.append(t)
        holding = reason
        replay.holds.add(t, reason)
    replay.target_changes.sort(key=lambda c: c[0])
    replay.task_specs = _scenario_specs(log)
    return replay


def _scenario_specs(log: LogFile) -> list[dict]:
    """The tasks of the scenario attached to the log (the first YAML or JSON attachment with a `tasks:` list)."""
    with log.path.open("rb") as f:
        try:
            attachments = list(make_reader(f).iter_attachments())
        except McapError:
            return []
    for attachment in attachments:
        if attachment.name.lower().endswith((".yaml", ".yml", ".json")):
            try:
                specs = scenario_task_specs(attachment.data.decode("utf-8"))
            except UnicodeDecodeError:
                continue
            if specs:
                return specs
    return []


def _wrong_mode(replay: Replay, t: float, msg: Any, before: int) -> int:
    """Mark a refused wrong-mode command when the robot's count of them grew (RobotStatus, or an earlier
    contract's JointState); the count now."""
    count = int(contract_field(msg, "wrong_mode_commands", 0))
    if count > before:
        replay.refused.append((t, "command of the wrong mode refused"))
    return max(before, count)
