"""The decode boundary: every payload a service interprets is decoded and validated here, by one function.

    drops = Drops()                                           # one per service
    state = drops.take(topics.JOINT_STATE, payload, joints=7)  # the message, or None (dropped and counted)
    counters.update(drops.counters())                         # dropped.<topic>.<reason> in its ServiceStatus

:func:`receive` parses a payload as its topic's message type (esb_runtime.topics) and runs that topic's
validator (``VALIDATORS``, one per topic of topics.TOPICS): header stamps finite and within
``[0, MAX_STAMP_S]`` s, every float finite, arrays of the robot's length (``joints``; the lengths every
consumer relies on otherwise), enum-like strings known. A payload that fails raises :class:`Rejected`
with a short ``reason`` (the counter's name) and a one-line ``detail``; nothing else escapes.
:func:`parse_request` does the same for the esb.Request payload of a query.

What is left to the consumers is domain logic, not decoding: the robot's command check
(esb_runtime.command_check: NaN or inf in u and q_d, wrong lengths, limits, stale state_seq) refuses a
command as the robot would and counts it as rejected_commands, so joint_command's validator only checks
its header here; the camera image's encoding and size against the calibration, and whether the
calibration's K and D make a camera, are vision's (esb_vision.frames, counted as dropped.<topic>.unusable).
The recorder records every payload's raw bytes; only its image compression (esb_recorder.images) interprets
one, through receive(), and keeps a rejected image as it was sent.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

from google.protobuf.message import Message

from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb

MAX_STAMP_S = 1e9  # [s] of simulation time: a stamp beyond (~31 years) is not a simulation's
MAX_JOINT_VALUE = 1e6  # |q| [rad], |qdot| [rad/s], |tau| [Nm]: no arm comes near; larger is a forged message
MAX_TAG_DISTANCE_M = 1e3  # [m] a tag further from the camera than this cannot be seen
MAX_PAYLOAD_BYTES = 64 << 20  # a payload this large is dropped before parsing (an image is 230 kB)
TAG_SOURCES = ("", "vision", "simulator")
REQUEST = "request"  # the name under which malformed requests are counted (dropped.request.<reason>)

M = TypeVar("M", bound=Message)


class Rejected(topics.DecodeError):
    """A payload dropped at the decode boundary: `topic` (its short name), `reason` (a counter name such as
    undecodable, non_finite, wrong_length, bad_stamp, unknown_value, too_large) and a one-line `detail`."""

    def __init__(self, topic: str, reason: str, detail: str) -> None:
        super().__init__(f"{topic}: {detail}")
        self.topic = topic
        self.reason = reason
        self.detail = detail


Validator = Callable[[Any, int | None], None]  # raises Rejected; (message, the robot's joint count or None)


def _reject(topic: str, reason: str, detail: str) -> Rejected:
    return Rejected(topic, reason, detail)


def _within(values: Sequence[float], bound: float) -> bool:
    """All finite and within ±bound. A finite sum means no NaN and no inf, and then min and max are exact."""
    return not values or (math.isfinite(sum(values)) and -bound <= min(values) and max(values) <= bound)


def _finite_fields(topic: str, msg: Message, fields: tuple[str, ...], bound: float = math.inf) -> None:
    """_finite for each of the repeated float `fields` of msg, in one pass when they are all fine (the 3 ms loop)."""
    if not _within([value for field in fields for value in getattr(msg, field)], bound):
        for field in fields:
            _finite(topic, field, getattr(msg, field), bound)


def _finite(topic: str, field: str, values: Sequence[float], bound: float = math.inf) -> None:
    if _within(values, bound):
        return
    for value in values:
        if not math.isfinite(value) or abs(value) > bound:
            of = f"{field} has {len(values)} values, one of them" if len(values) > 1 else f"{field} is"
            if not math.isfinite(value):
                raise _reject(topic, "non_finite", f"{of} {value}: must be finite")
            raise _reject(topic, "out_of_range", f"{of} {value:g}, beyond ±{bound:g}")


def _length(topic: str, field: str, values: Any, allowed: tuple[int, ...]) -> None:
    if len(values) not in allowed:
        want = " or ".join(str(n) for n in allowed)
        raise _reject(topic, "wrong_length", f"{field} has {len(values)} values, expected {want}")


def _header(topic: str, header: pb.Header) -> None:
    stamp = header.stamp
    if not math.isfinite(stamp):
        raise _reject(topic, "bad_stamp", f"header.stamp is {stamp}: a stamp must be a finite sim time [s]")
    if not 0.0 <= stamp <= MAX_STAMP_S:
        raise _reject(topic, "bad_stamp", f"header.stamp is {stamp:g} s, outside 0 .. {MAX_STAMP_S:g} s")


def _known(topic: str, field: str, value: str, known: tuple[str, ...]) -> None:
    if value not in known:
        raise _reject(topic, "unknown_value", f"{field} is {value[:40]!r}, expected one of {list(known)}")


def _joint_state(msg: pb.JointState, joints: int | None) -> None:
    name = topics.JOINT_STATE.name
    _header(name, msg.header)
    n = len(msg.position) if joints is None else joints
    _length(name, "position", msg.position, (n,))
    _length(name, "velocity", msg.velocity, (n,) if joints is not None else (0, n))  # the clock needs no qdot
    for field in ("effort", "position_desired"):
        _length(name, field, getattr(msg, field), (0, n))
    _length(name, "names", msg.names, (0, n))
    _finite_fields(name, msg, ("position", "velocity", "effort", "position_desired"), MAX_JOINT_VALUE)
    _finite(name, "command_latency_us", (msg.command_latency_us,))


def _robot_status(msg: pb.RobotStatus, joints: int | None) -> None:
    name = topics.ROBOT_STATUS.name
    _header(name, msg.header)
    if msg.mode not in pb.JointMode.values():
        raise _reject(name, "unknown_value", f"mode is {msg.mode}, expected one of {list(pb.JointMode.keys())}")


def _joint_command(msg: pb.JointCommand, joints: int | None) -> None:
    # u, q_d and tau are the robot's command check (esb_runtime.command_check), the mode (which of the oneof's
    # fields is set, if any) its watchdog's: see the module docstring
    _header(topics.JOINT_COMMAND.name, msg.header)


def _tag(topic: topics.Topic[pb.TagDetection]) -> Validator:
    def check(msg: pb.TagDetection, joints: int | None) -> None:
        name = topic.name
        _header(name, msg.header)
        _length(name, "position", msg.position, (3,) if msg.visible else (0, 3))
        _length(name, "bearing", msg.bearing, (0, 3))
        _length(name, "orientation", msg.orientation, (0, 4))
        _finite(name, "position", msg.position, MAX_TAG_DISTANCE_M)
        _finite(name, "bearing", msg.bearing, 1.0 + 1e-6)
        _finite(name, "orientation", msg.orientation, 1.0 + 1e-6)
        _finite(name, "latency_ms", (msg.latency_ms,))
        _finite(name, "reprojection_error_px", (msg.reprojection_error_px,))
        _known(name, "source", msg.source, TAG_SOURCES)

    return check


def _controller_status(msg: pb.ControllerStatus, joints: int | None) -> None:
    name = topics.CONTROLLER_STATUS.name
    _header(name, msg.header)
    if joints is not None:
        for field in ("velocity", "position_desired"):
            _length(name, field, getattr(msg, field), (0, joints))
    # h, delta, v and the timings are shown and analysed, never acted on: NaN (a task without a measurement) is
    # a value there, not a fault


def _controller_event(msg: pb.ControllerEvent, joints: int | None) -> None:
    _header(topics.CONTROLLER_EVENT.name, msg.header)


def _camera_image(msg: Any, joints: int | None) -> None:
    name = topics.CAMERA_IMAGE.name
    ts = msg.timestamp
    if ts.seconds < 0 or ts.seconds > MAX_STAMP_S or not 0 <= ts.nanos < 1_000_000_000:
        raise _reject(name, "bad_stamp", f"timestamp {ts.seconds} s {ts.nanos} ns is not a sim time")


def _camera_calibration(msg: Any, joints: int | None) -> None:
    name = topics.CAMERA_CALIBRATION.name
    # K and D: whether they make a camera (finite included) is vision's check (esb_vision.frames.Intrinsics)
    for field in ("R", "P"):
        _finite(name, field, getattr(msg, field))


def _transforms(msg: Any, joints: int | None) -> None:
    name = topics.TRANSFORMS.name
    for tf in msg.transforms:
        t, r = tf.translation, tf.rotation
        _finite(name, f"transform {tf.child_frame_id[:40]!r}", (t.x, t.y, t.z, r.x, r.y, r.z, r.w))


def _service_status(msg: pb.ServiceStatus, joints: int | None) -> None:
    name = topics.SERVICE_STATUS.name
    _header(name, msg.header)
    # counters may be NaN on purpose (a figure not known yet): only their names are checked
    if any(not key for key in msg.counters):
        raise _reject(name, "bad_value", "a counter without a name")


VALIDATORS: Mapping[str, Validator] = {
    topics.JOINT_STATE.name: _joint_state,
    topics.ROBOT_STATUS.name: _robot_status,
    topics.JOINT_COMMAND.name: _joint_command,
    topics.CONTROLLER_STATUS.name: _controller_status,
    topics.CONTROLLER_EVENT.name: _controller_event,
    topics.CAMERA_IMAGE.name: _camera_image,
    topics.CAMERA_CALIBRATION.name: _camera_calibration,
    topics.TRANSFORMS.name: _transforms,
    topics.TAG_DETECTION.name: _tag(topics.TAG_DETECTION),
    topics.TRUE_TAG.name: _tag(topics.TRUE_TAG),
    topics.SERVICE_STATUS.name: _service_status,
}
_missing = {t.name for t in topics.TOPICS} - set(VALIDATORS)
assert not _missing, f"topics without a validator: {_missing}"


def _parse(name: str, message: type[M], payload: bytes) -> M:
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise _reject(name, "too_large", f"{len(payload)} bytes, more than the {MAX_PAYLOAD_BYTES} accepted")
    msg = message()
    try:
        msg.ParseFromString(payload)
    except Exception as exc:  # protobuf's DecodeError, and RuntimeWarning-like errors of the C implementation
        raise _reject(name, "undecodable", f"not an {message.DESCRIPTOR.full_name}: {exc}") from None
    return msg


def receive(topic: topics.Topic[M], payload: bytes, *, joints: int | None = None) -> M:
    """The message of `topic` in `payload`, decoded and validated; Rejected (a topics.DecodeError) otherwise.

    joints: the robot's joint count, for the topics whose arrays have one entry per joint (None: consistent
    lengths only)."""
    msg = _parse(topic.name, topic.message, payload)
    try:
        VALIDATORS[topic.name](msg, joints)
    except Rejected:
        raise
    except Exception as exc:  # a validator's own bug must not let the message through, nor crash the caller
        raise _reject(topic.name, "invalid", f"{type(exc).__name__}: {exc}") from None
    return msg


def parse_request(payload: bytes | None) -> pb.Request:
    """The esb.Request of a query's payload (None: no payload, a request without a command), its command's
    numbers finite; Rejected otherwise. Which commands a service takes, and what a stack or a task's params
    mean, are the service's (its reply says)."""
    request = _parse(REQUEST, pb.Request, payload or b"")
    if request.HasField("stack_set") and request.stack_set.HasField("at"):
        _finite(REQUEST, "stack_set.at", (request.stack_set.at,), MAX_STAMP_S)
    return request


def rejected_reply(exc: Rejected) -> pb.Reply:
    """The error reply to a malformed request: what was wrong and what to send instead."""
    return pb.Reply(ok=False, error=f"malformed request ({exc.detail}): expected an esb.Request payload")


class Drops:
    """The messages one service dropped at the boundary, by topic and reason, for its ServiceStatus."""

    def __init__(self) -> None:
        self.by_reason: dict[tuple[str, str], int] = {}
        self.total = 0
        self.last = ""  # the detail of the last drop, for the status message

    def count(self, exc: Rejected) -> None:
        """Count one rejected payload."""
        key = (exc.topic, exc.reason)
        self.by_reason[key] = self.by_reason.get(key, 0) + 1
        self.total += 1
        self.last = str(exc)

    def take(self, topic: topics.Topic[M], payload: bytes, *, joints: int | None = None) -> M | None:
        """receive(), or None after counting the drop."""
        try:
            return receive(topic, payload, joints=joints)
        except Rejected as exc:
            self.count(exc)
            return None

    def counters(self) -> dict[str, float]:
        """dropped.<topic>.<reason> of each drop seen, for ServiceStatus.counters."""
        return {f"dropped.{topic}.{reason}": float(n) for (topic, reason), n in self.by_reason.items()}
