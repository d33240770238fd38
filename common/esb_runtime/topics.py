"""Every Zenoh key of esb-stack, with its message type and schema: the one place that defines them.

Keys live under ``esb/<robot>/``. Every message carries a sequence number and the simulation
time stamp: esb.* messages in their ``header``, Foxglove messages in ``timestamp`` plus the Zenoh
attachment written by :func:`attachment` (seq, sim stamp, wall clock), which every put carries.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import Enum
from typing import Any, Generic, TypeVar

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.message import Message

from esb_runtime.msgs import esb_pb2 as pb

DEFAULT_ROBOT = "iiwa"
CYCLE_S = 0.003  # [s] the loop period: the simulator publishes one JointState per cycle, numbered by seq


class Qos(Enum):
    """How a topic is published (see esb_runtime.session.declare_publisher)."""

    REALTIME = "realtime"  # 3 ms loop: express, REAL_TIME priority, drop on congestion (but in lockstep)
    DATA = "data"  # images: default batching, DATA priority, drop on congestion (but in lockstep)
    STATUS = "status"  # low-rate status and events


M = TypeVar("M", bound=Message)


@dataclass(frozen=True)
class Topic(Generic[M]):
    """One published topic: its names, message type, QoS and nominal rate (the README's key table)."""

    name: str  # short name used on the command line (`esb topic echo joint_state`)
    suffix: str  # key below esb/<robot>/
    message: type[M]
    qos: Qos
    rate_hz: float | None  # nominal rate [Hz], None for event-driven topics
    doc: str

    def key(self, robot: str = DEFAULT_ROBOT) -> str:
        """The Zenoh key of this topic for `robot`: esb/<robot>/<suffix>."""
        return f"esb/{robot}/{self.suffix}"

    @property
    def schema_name(self) -> str:
        """The protobuf full name of the message type (esb.JointState, foxglove.RawImage, ...)."""
        return self.message.DESCRIPTOR.full_name


JOINT_STATE = Topic(
    "joint_state",
    "joint_state",
    pb.JointState,
    Qos.REALTIME,
    333.3,
    "measured q, qdot, torque and the command applied (simulator or driver)",
)
ROBOT_STATUS = Topic(
    "robot_status",
    "robot/status",
    pb.RobotStatus,
    Qos.STATUS,
    2.0,
    "mode, lockstep, hold reason, refused commands, camera schedule; and at once on a change (simulator or driver)",
)
JOINT_COMMAND = Topic(
    "joint_command",
    "joint_command",
    pb.JointCommand,
    Qos.REALTIME,
    333.3,
    "u and q_d answering a joint state (controller)",
)
CONTROLLER_STATUS = Topic(
    "controller_status",
    "controller/status",
    pb.ControllerStatus,
    Qos.REALTIME,
    333.3,
    "per-cycle h, delta, v, stack, transition, solve time (controller)",
)
CONTROLLER_EVENT = Topic(
    "controller_event",
    "controller/event",
    pb.ControllerEvent,
    Qos.STATUS,
    None,
    "applied stack and task changes (controller)",
)
CAMERA_IMAGE = Topic("camera_image", "camera/image", RawImage, Qos.DATA, 30.0, "wrist camera image, rgb8 (simulator)")
CAMERA_CALIBRATION = Topic(
    "camera_calibration",
    "camera/calibration",
    CameraCalibration,
    Qos.STATUS,
    1.0,
    "wrist camera intrinsics (simulator)",
)
TRANSFORMS = Topic("transforms", "tf", FrameTransforms, Qos.DATA, 30.0, "link, camera and tag frames (simulator)")
TAG_DETECTION = Topic(
    "tag_detection",
    "vision/tag",
    pb.TagDetection,
    Qos.REALTIME,
    30.0,
    "AprilTag position and bearing in the camera frame, or not visible (vision)",
)
TRUE_TAG = Topic(
    "true_tag",
    "simulator/tag",
    pb.TagDetection,
    Qos.REALTIME,
    30.0,
    "the tag's true position in the camera frame, instead of vision's (simulator, esb up --no-camera)",
)
SERVICE_STATUS = Topic(
    "service_status", "status/*", pb.ServiceStatus, Qos.STATUS, 2.0, "counters and state of each service (all)"
)

TOPICS: tuple[Topic[Any], ...] = (
    JOINT_STATE,
    ROBOT_STATUS,
    JOINT_COMMAND,
    CONTROLLER_STATUS,
    CONTROLLER_EVENT,
    CAMERA_IMAGE,
    CAMERA_CALIBRATION,
    TRANSFORMS,
    TAG_DETECTION,
    TRUE_TAG,
    SERVICE_STATUS,
)


def service_status_key(service: str, robot: str = DEFAULT_ROBOT) -> str:
    """Where `service` publishes its esb.ServiceStatus: esb/<robot>/status/<service>."""
    return f"esb/{robot}/status/{service}"


def controller_request_key(robot: str = DEFAULT_ROBOT) -> str:
    """Queryable of the controller: esb.Request in, esb.Reply out."""
    return f"esb/{robot}/controller/request"


def simulator_request_key(robot: str = DEFAULT_ROBOT) -> str:
    """Queryable of the simulator: esb.Request in (rearm, hold), esb.Reply out."""
    return f"esb/{robot}/simulator/request"


# The token a scenario player (`esb scenario run --ahead`) declares once the scenario's tasks and its whole timeline
# are installed, while it plays: under compose the simulator's first start waits for it, so that a lockstep run's
# first state meets the scenario in place (docker/healthcheck.py --first-start).
SCENARIO_TOKEN = "scenario"

# The FR3 driver's service name (esb_franka): its liveliness token esb/<robot>/alive/franka and its requests'
# keys; `esb robot` looks for it, `esb up --driver franka` starts it.
FRANKA_SERVICE = "franka"


def liveliness_key(service: str, robot: str = DEFAULT_ROBOT) -> str:
    """The liveliness token of a running `service`: esb/<robot>/alive/<service>."""
    return f"esb/{robot}/alive/{service}"


def topic_for_key(key: str) -> Topic | None:
    """The topic a concrete key belongs to (``esb/iiwa/status/vision`` -> SERVICE_STATUS)."""
    parts = key.split("/", 2)
    if len(parts) < 3 or parts[0] != "esb":
        return None
    suffix = parts[2]
    for topic in TOPICS:
        if topic.suffix == suffix or (topic.suffix.endswith("/*") and suffix.startswith(topic.suffix[:-1])):
            return topic
    return None


def topic_by_name(name: str) -> Topic:
    """The topic with this short name or key suffix; KeyError listing the known names otherwise."""
    for topic in TOPICS:
        if name in (topic.name, topic.suffix):
            return topic
    known = ", ".join(t.name for t in TOPICS)
    raise KeyError(f"unknown topic {name!r}; known topics: {known}")


_ATTACHMENT = struct.Struct("<Qdq")  # seq, sim stamp [s], wall clock [ns]


def attachment(seq: int, stamp: float, wall_ns: int) -> bytes:
    """The Zenoh attachment every put carries: seq, simulation stamp [s], publisher wall clock [ns]."""
    return _ATTACHMENT.pack(seq, stamp, wall_ns)


def parse_attachment(data: bytes | None) -> tuple[int, float, int] | None:
    """(seq, stamp, wall_ns), or None when missing or malformed."""
    if data is None or len(data) != _ATTACHMENT.size:
        return None
    return _ATTACHMENT.unpack(data)


class DecodeError(ValueError):
    """A payload that is not a valid message of its topic's type."""


def decode(topic: Topic[M], payload: bytes) -> M:
    """Parse a payload; raises DecodeError for malformed, truncated or wrong-schema data."""
    msg = topic.message()
    try:
        msg.ParseFromString(payload)
    except Exception as exc:  # protobuf raises DecodeError or RuntimeWarning-like errors
        raise DecodeError(f"{topic.name}: {exc}") from exc
    return msg
