"""The recorder's scene channel, esb/<robot>/scene (foxglove.SceneUpdate): the arm's geometry locked to the links' tf
frames, the tag, the camera's frustum and the position tasks' targets, in the log and on the live Foxglove view.

It is the recorder's own channel, not a Zenoh topic: the recorder writes it beside the samples it records. The
whole scene goes out with the first sample and again every SCENE_PERIOD_S of log time, so that a viewer that
seeks into the log finds it; the targets go out again when a task is added or removed and, while a target moves
(a trajectory), every TARGET_PERIOD_S. Entity timestamps are simulation time, as the tf's are; the simulation
time comes from the samples' attachments (esb_runtime.topics.attachment).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.message import DecodeError

from esb_robots.arm import Arm
from esb_robots.camera import CAMERA_FOVY_DEG
from esb_robots.scene_targets import TaskTargets, scenario_task_specs
from esb_runtime import kinds, scene_entities, topics
from esb_runtime.msgs import esb_pb2 as pb

SCENE_SUFFIX = "scene"  # the channel esb/<robot>/scene
SCENE_PERIOD_S = 5.0  # [s] of log time between two full scenes
TARGET_PERIOD_S = 0.1  # [s] of log time between two updates of moving targets
DEFAULT_ASPECT = 4.0 / 3.0  # the camera's width / height until a calibration says otherwise (320 x 240)
SCENARIO_SUFFIXES = (".yaml", ".yml", ".json")


def scene_key(robot: str) -> str:
    return f"esb/{robot}/{SCENE_SUFFIX}"


@dataclass
class SceneState:
    """What the scene's changing parts depend on: the latest simulation time and the camera's aspect."""

    t: float = 0.0
    aspect: float = DEFAULT_ASPECT
    last_full_ns: int | None = None
    last_targets_ns: int = 0
    removed: list[str] = field(default_factory=list)  # entity ids (targets, obstacles) to delete in the next update


class ScenePublisher:
    """Turns the recorded samples into the scene's updates: observe() each sample, write what it returns."""

    def __init__(self, arm: Arm, robot: str, task_specs: list[dict] | None = None, model: str | None = None) -> None:
        """`model`: the name or path the arm was loaded from (default: its name)."""
        from esb_robots.mujoco_scene import scene_model
        from esb_robots.scene_geometry import scene_shapes, tag_face

        mj = scene_model(arm)
        self.arm, self.model = arm, model or arm.name
        self.key = scene_key(robot)
        self._robot = robot
        self._static = scene_entities.geometry_entities(scene_shapes(mj))
        face = tag_face(mj)
        if face is not None:
            self._static.append(scene_entities.tag_entity(face))
        self.targets = TaskTargets(task_specs)
        self.state = SceneState()

    def metadata(self) -> dict[str, object]:
        """The arm the scene shows, for the log's "scene" metadata (what `esb log video` rebuilds it from)."""
        return {
            "channel": self.key,
            "model": self.model,
            "ee_frame": self.arm.ee_frame,
            "camera_frame": self.arm.camera.frame,
            "period_s": SCENE_PERIOD_S,
        }

    def observe(self, key: str, payload: bytes, attachment: bytes | None, receive_ns: int) -> list[bytes]:
        """The SceneUpdate payloads due after this sample (most often none)."""
        parsed = topics.parse_attachment(attachment)
        if parsed is not None and math.isfinite(parsed[1]):
            self.state.t = float(parsed[1])
        changed = self._take(key, payload)
        s = self.state
        if s.last_full_ns is None or receive_ns - s.last_full_ns >= SCENE_PERIOD_S * 1e9:
            s.last_full_ns = s.last_targets_ns = receive_ns
            return [self._update(full=True)]
        if changed or (self.targets.moving and receive_ns - s.last_targets_ns >= TARGET_PERIOD_S * 1e9):
            s.last_targets_ns = receive_ns
            return [self._update(full=False)]
        return []

    def _take(self, key: str, payload: bytes) -> bool:
        """Read what the scene needs from a sample: a calibration's aspect, a task event; True when the
        targets changed."""
        if not key.startswith(f"esb/{self._robot}/"):
            return False
        topic = topics.topic_for_key(key)
        try:
            if topic is topics.CAMERA_CALIBRATION:
                calibration = CameraCalibration.FromString(payload)
                if calibration.width > 0 and calibration.height > 0:
                    self.state.aspect = calibration.width / calibration.height
            elif topic is topics.CONTROLLER_EVENT:
                event = pb.ControllerEvent.FromString(payload)
                before = self._entity_ids()
                changed = self.targets.apply_event(kinds.word(pb.EventKind.DESCRIPTOR, event.kind), event.detail)
                self.state.removed.extend(sorted(before - self._entity_ids()))
                return changed
        except DecodeError:
            pass
        return False

    def _entity_ids(self) -> set[str]:
        """The ids of the targets' and the obstacles' entities held now."""
        return {scene_entities.target_entity_id(t.name) for t in self.targets.targets} | {
            scene_entities.obstacle_entity_id(o.name) for o in self.targets.obstacles
        }

    def _update(self, full: bool) -> bytes:
        s = self.state
        entities: list[SceneEntity] = []
        if full:
            entities += self._static
            entities.append(scene_entities.frustum_entity(CAMERA_FOVY_DEG, s.aspect))
        entities += [scene_entities.target_entity(t, i, s.t) for i, t in enumerate(self.targets.targets)]
        entities += [scene_entities.obstacle_entity(o, s.t) for o in self.targets.obstacles]
        scene_entities.stamp(entities, s.t)
        update = SceneUpdate(entities=entities)
        for entity_id in s.removed:
            deletion = update.deletions.add(type=SceneEntityDeletion.MATCHING_ID, id=entity_id)
            deletion.timestamp.FromNanoseconds(round(s.t * 1e9))
        s.removed.clear()
        return update.SerializeToString()


def scenario_specs(attachments: list[Path]) -> list[dict]:
    """The task specs of the scenario among the recorder's attachments (the first file with a `tasks:` list)."""
    for path in attachments:
        if path.suffix.lower() in SCENARIO_SUFFIXES:
            try:
                specs = scenario_task_specs(path.read_text())
            except (OSError, UnicodeDecodeError):
                continue
            if specs:
                return specs
    return []


def for_recorder(
    model: str, robot: str, attachments: list[Path], ee_frame: str | None = None, camera_frame: str | None = None
) -> ScenePublisher | None:
    """The scene of the arm `model` with the system file's frames (None: the model's own); None, with the reason
    on stderr, when its description cannot be built (the recording goes on without a scene)."""
    from esb_robots.catalog import load_arm
    from esb_robots.description import DescriptionError

    try:
        arm = load_arm(model, ee_frame, camera_frame)
        return ScenePublisher(arm, robot, scenario_specs(attachments), model)
    except (DescriptionError, ValueError, OSError, ImportError) as exc:  # ImportError: an install without MuJoCo
        print(f"esb record: warning: no 3D scene in this log: {exc}", file=sys.stderr)
        return None
