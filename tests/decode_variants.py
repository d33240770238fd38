"""Valid messages of every subscribed topic, and their variants with one float field made NaN, ±inf or 1e308,
or one repeated field made one entry too short or too long: the inputs of the decode-boundary tests."""

from __future__ import annotations

from collections.abc import Iterator

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import Message

from esb_robots import iiwa7
from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb

BAD_FLOATS = (float("nan"), float("inf"), float("-inf"), 1e308)
JOINTS = 7
_FLOATS = (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT)


def valid_messages() -> dict[str, Message]:
    """One valid message of each topic's type, by topic name: every repeated field filled."""
    q = list(iiwa7.DEFAULT_Q0)
    header = pb.Header(seq=5, stamp=0.5, wall_ns=1)
    tf = FrameTransforms()
    t = tf.transforms.add(parent_frame_id="world", child_frame_id="camera")
    t.translation.x, t.rotation.w = 0.1, 1.0
    status = pb.ServiceStatus(header=header, service="x", state="running")
    status.counters["cycles"] = 3.0
    ctrl = pb.ControllerStatus(header=header, stack="p1", velocity=[0.0] * JOINTS, position_desired=q, v=[0.0])
    ctrl.tasks.add(name="p1", type="position", h=0.1, delta=0.0)
    tag = pb.TagDetection(
        header=header,
        visible=True,
        position=[0.0, 0.0, 0.5],
        bearing=[0.0, 0.0, 1.0],
        orientation=[0.0, 0.0, 0.0, 1.0],
        latency_ms=1.0,
        source="vision",
    )
    true_tag = pb.TagDetection()
    true_tag.CopyFrom(tag)
    true_tag.source = "simulator"
    return {
        topics.JOINT_STATE.name: pb.JointState(
            header=header,
            names=[f"j{i}" for i in range(JOINTS)],
            position=q,
            velocity=[0.0] * JOINTS,
            effort=[0.0] * JOINTS,
            position_desired=q,
        ),
        topics.ROBOT_STATUS.name: pb.RobotStatus(
            header=header, mode=pb.JOINT_MODE_VELOCITY, holding=True, hold_reason="x", state="holding", camera_every=11
        ),
        topics.JOINT_COMMAND.name: pb.JointCommand(
            header=header, state_seq=5, velocity=pb.VelocityCommand(u=[0.0] * JOINTS, q_d=q)
        ),
        topics.CONTROLLER_STATUS.name: ctrl,
        topics.CONTROLLER_EVENT.name: pb.ControllerEvent(header=header, kind=pb.EVENT_KIND_STACK, stack="p1"),
        topics.CAMERA_IMAGE.name: RawImage(width=4, height=2, encoding="mono8", step=4, data=bytes(8)),
        topics.CAMERA_CALIBRATION.name: CameraCalibration(
            width=320, height=240, K=[300, 0, 160, 0, 300, 120, 0, 0, 1], D=[0.0] * 5, P=[0.0] * 12, R=[0.0] * 9
        ),
        topics.TRANSFORMS.name: tf,
        topics.TAG_DETECTION.name: tag,
        topics.TRUE_TAG.name: true_tag,
        topics.SERVICE_STATUS.name: status,
    }


def _copy(msg: Message) -> Message:
    out = type(msg)()
    out.CopyFrom(msg)
    return out


def _is_map(field: FieldDescriptor) -> bool:
    return field.type == FieldDescriptor.TYPE_MESSAGE and field.message_type.GetOptions().map_entry


def float_variants(msg: Message, values: tuple[float, ...] = BAD_FLOATS) -> Iterator[tuple[str, Message]]:
    """(what, copy of msg) with one float field (one entry of a repeated one; an empty one gets one entry),
    nested messages included, set to each of `values` in turn."""
    for field in msg.DESCRIPTOR.fields:
        name = field.name
        if field.type in _FLOATS:
            n = len(getattr(msg, name)) if field.is_repeated else 1
            for i in range(max(n, 1)):
                for value in values:
                    out = _copy(msg)
                    if not field.is_repeated:
                        setattr(out, name, value)
                    elif n:
                        getattr(out, name)[i] = value
                    else:
                        getattr(out, name).append(value)
                    yield f"{name}[{i}]={value}", out
        elif field.type == FieldDescriptor.TYPE_MESSAGE and not _is_map(field):
            subs = list(getattr(msg, name)) if field.is_repeated else [getattr(msg, name)]
            for i, sub in enumerate(subs):
                for what, mutated in float_variants(sub, values):
                    out = _copy(msg)
                    target = getattr(out, name)[i] if field.is_repeated else getattr(out, name)
                    target.CopyFrom(mutated)
                    yield f"{name}[{i}].{what}", out


def length_variants(msg: Message) -> Iterator[tuple[str, Message]]:
    """(what, copy of msg) with one repeated scalar field one entry shorter, one longer, and empty; nested messages
    that are set included (JointCommand's velocity.u and velocity.q_d)."""
    for field in msg.DESCRIPTOR.fields:
        if field.type == FieldDescriptor.TYPE_MESSAGE and not field.is_repeated and msg.HasField(field.name):
            for what, mutated in length_variants(getattr(msg, field.name)):
                out = _copy(msg)
                getattr(out, field.name).CopyFrom(mutated)
                yield f"{field.name}.{what}", out
            continue
        if not field.is_repeated or field.type in (FieldDescriptor.TYPE_MESSAGE, FieldDescriptor.TYPE_GROUP):
            continue
        values = list(getattr(msg, field.name))
        if not values:
            continue
        for what, new in (("short", values[:-1]), ("long", [*values, values[-1]]), ("empty", [])):
            out = _copy(msg)
            getattr(out, field.name)[:] = new
            yield f"{field.name} {what}", out
