"""Fuzzing the decode boundary (esb_runtime.decode) and what sits behind it: arbitrary bytes, mutated valid
messages, every float field NaN, ±inf and 1e308 in turn, every repeated field too short and too long. Nothing
raises past the boundary but decode.Rejected, and what it lets through never makes a consumer raise (the
controller's cycle and lockstep tags, the robot's command check, vision's frames, the request handler)."""

from __future__ import annotations

import contextlib
import json
import os

import numpy as np
import pytest
from decode_variants import JOINTS, float_variants, length_variants, valid_messages
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle, MalformedMessageError
from esb_controller.lockstep_tags import LockstepTags
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_robots.scenario import SCENARIO_DIR
from esb_runtime import decode, topics
from esb_runtime.command_check import command_problem
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import FIELDS, RequestError, command_name, make_request
from esb_vision.frames import decode_calibration, decode_image, intrinsics_from_calibration

# deadline=None: this machine is shared and noisy; max_examples keeps each property to a second or two
settings.register_profile("esb-ci", deadline=None, max_examples=150, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("esb-long", deadline=None, max_examples=5000)
settings.load_profile(os.environ.get("ESB_HYPOTHESIS_PROFILE", "esb-ci"))

VALID = valid_messages()
TOPIC_NAMES = sorted(VALID)
JOINTS_OR_NONE = st.sampled_from([JOINTS, None, 0, 1])


def _topic(name: str) -> topics.Topic:
    return topics.topic_by_name(name)


def _receive(name: str, payload: bytes, joints: int | None = JOINTS):
    """The boundary's answer: the message, or the Rejected raised; anything else fails the test."""
    try:
        return decode.receive(_topic(name), payload, joints=joints)
    except decode.Rejected as exc:
        assert exc.reason and exc.topic == name and "\n" not in str(exc)
        return exc


@pytest.fixture(scope="module")
def controller():
    """The controller's consumers of joint states, tag detections and requests, as the service wires them."""
    config = ControllerServiceConfig(tasks_file=SCENARIO_DIR / "paper_short.yaml", solver="daqp")
    built = build_controller(config)
    cycle = ControlCycle(built, config)
    requests = RequestHandler(built, config.vision_max_age)
    requests.handle(make_request("stack.set", "p1 < v"), 0.0)
    return cycle, requests, LockstepTags(delay_cycles=2, timeout_s=0.0, camera_every=11)


def _consume(controller, name: str, msg) -> None:
    """What the controller service does with a message that passed the boundary; only a MalformedMessageError
    (dropped and counted by the service) may come out."""
    cycle, requests, tags = controller
    try:
        if name == topics.JOINT_STATE.name:
            tags.on_state(msg)
            list(tags.due(msg.header.seq, lambda: None))  # timeout 0: never waits
            requests.apply_due(msg.header.stamp)
            cycle.on_state(msg).status  # noqa: B018 - building the status is part of the cycle
        elif name in (topics.TAG_DETECTION.name, topics.TRUE_TAG.name):
            tags.on_detection(msg)
            cycle.on_detection(msg, requests.vision_tasks())
        elif name == topics.JOINT_COMMAND.name:
            command_problem(msg, latest_seq=10, max_age=5)
            command_problem(msg, latest_seq=10, max_age=5, torque=True)
        elif name == topics.CAMERA_CALIBRATION.name:
            with contextlib.suppress(decode.Rejected):
                intrinsics_from_calibration(msg)
    except MalformedMessageError:
        pass


def test_every_topic_has_a_validator_and_every_valid_message_passes():
    assert {t.name for t in topics.TOPICS} == set(decode.VALIDATORS) == set(VALID)
    for name, msg in VALID.items():
        assert not isinstance(_receive(name, msg.SerializeToString()), Exception), name


@given(name=st.sampled_from(TOPIC_NAMES), payload=st.binary(max_size=2048), joints=JOINTS_OR_NONE)
def test_arbitrary_bytes_are_a_message_or_rejected(controller, name, payload, joints):
    got = _receive(name, payload, joints)
    if joints == JOINTS and not isinstance(got, Exception):
        _consume(controller, name, got)


@st.composite
def mutated(draw):
    """A valid message's bytes, bit-flipped, truncated, spliced or with bytes inserted."""
    name = draw(st.sampled_from(TOPIC_NAMES))
    data = bytearray(VALID[name].SerializeToString())
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "truncate", "insert", "delete"]))
        at = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "flip" and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "truncate":
            del data[at:]
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete" and data:
            del data[at : at + draw(st.integers(1, 8))]
    return name, bytes(data)


@given(case=mutated())
def test_mutated_valid_messages_are_a_message_or_rejected(controller, case):
    name, payload = case
    got = _receive(name, payload)
    if not isinstance(got, Exception):
        _consume(controller, name, got)


@pytest.mark.parametrize("name", TOPIC_NAMES)
def test_every_float_field_nan_inf_and_1e308_in_turn(controller, name):
    variants = list(float_variants(VALID[name]))
    assert variants or name == topics.CAMERA_IMAGE.name, f"{name}: no float field found to mutate"  # ints only
    for what, msg in variants:
        got = _receive(name, msg.SerializeToString())
        if isinstance(got, Exception):
            continue
        value = float(what.rsplit("=", 1)[1])
        # what an interpreting consumer relies on never passes non-finite (its robot command check aside)
        if name in (topics.JOINT_STATE.name, topics.TAG_DETECTION.name, topics.TRUE_TAG.name):
            assert np.isfinite(value), f"{name} {what} passed the boundary"
        _consume(controller, name, got)


@pytest.mark.parametrize("name", TOPIC_NAMES)
def test_every_repeated_field_too_short_too_long_and_empty(controller, name):
    for _, msg in length_variants(VALID[name]):
        got = _receive(name, msg.SerializeToString())
        if not isinstance(got, Exception):
            _consume(controller, name, got)


def test_the_nan_stamp_of_issue_21_is_rejected_before_the_lockstep_tags():
    tag = pb.TagDetection()
    tag.CopyFrom(VALID[topics.TAG_DETECTION.name])
    for stamp in (float("nan"), float("inf"), -1.0, 1e308):
        tag.header.stamp = stamp
        with pytest.raises(decode.Rejected) as caught:
            decode.receive(topics.TAG_DETECTION, tag.SerializeToString())
        assert caught.value.reason == "bad_stamp"


def test_drops_are_counted_by_topic_and_reason():
    drops = decode.Drops()
    assert drops.take(topics.TAG_DETECTION, b"\xff\xff") is None
    bad = pb.TagDetection()
    bad.header.stamp = float("nan")
    assert drops.take(topics.TAG_DETECTION, bad.SerializeToString()) is None
    assert drops.take(topics.JOINT_STATE, VALID[topics.JOINT_STATE.name].SerializeToString(), joints=6) is None
    assert drops.counters() == {
        "dropped.tag_detection.undecodable": 1.0,
        "dropped.tag_detection.bad_stamp": 1.0,
        "dropped.joint_state.wrong_length": 1.0,
    }
    assert drops.total == 3 and "position has 7 values, expected 6" in drops.last


@given(payload=st.binary(max_size=1024))
def test_requests_arbitrary_bytes_get_a_request_or_an_error_reply(controller, payload):
    _, requests, _ = controller
    try:
        request = decode.parse_request(payload)
    except decode.Rejected as exc:
        reply = decode.rejected_reply(exc)
        assert not reply.ok and "esb.Request" in reply.error
        return
    if command_name(request) not in ("stack.set", "task.add", "task.remove"):
        reply, _ = requests.handle(request, 0.0)  # never raises: an answer, ok or not
        assert isinstance(reply, pb.Reply)


_TEXT = st.text(max_size=200)
_AT = st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True))
TYPED_REQUESTS = st.one_of(
    st.builds(lambda s, at: pb.Request(stack_set=pb.StackSet(stack=s, at=at)), _TEXT, _AT),
    st.builds(lambda t, n, p: pb.Request(task_add=pb.TaskDescription(type=t, name=n, params=p)), _TEXT, _TEXT, _TEXT),
    st.builds(
        lambda t, n, p: pb.Request(task_add=pb.TaskDescription(type=t, name=n, params=json.dumps(p))),
        st.sampled_from(["position", "look_at", "joint_limits", "x"]),
        _TEXT,
        st.dictionaries(_TEXT, st.one_of(st.floats(), st.lists(st.floats(), max_size=4), _TEXT), max_size=4),
    ),
    st.builds(lambda n: pb.Request(task_remove=pb.TaskRemove(name=n)), _TEXT),
    st.sampled_from([make_request(c) for c in ("task.list", "status", "stack.show", "rearm", "recover")]),
    st.builds(lambda r: pb.Request(hold=pb.Hold(reason=r)), _TEXT),
)


@given(request=TYPED_REQUESTS)
def test_typed_requests_with_any_values_get_a_reply(controller, request):
    _, requests, _ = controller
    try:
        parsed = decode.parse_request(request.SerializeToString())
    except decode.Rejected as exc:  # only a non-finite or absurd time is refused at the boundary
        assert exc.reason in ("non_finite", "out_of_range") and "stack_set.at" in exc.detail
        return
    reply, _ = requests.handle(parsed, 0.0)
    assert isinstance(reply, pb.Reply) and (reply.ok or reply.error) and "\n" not in reply.error
    requests.handle(make_request("stack.set", "p1 < v"), 0.0)  # back to the fixture's stack


@given(
    command=st.sampled_from([*FIELDS, "x", ""]),
    argument=st.one_of(
        _TEXT,
        st.recursive(st.none() | st.floats() | _TEXT, lambda c: st.lists(c) | st.dictionaries(_TEXT, c)).map(
            json.dumps
        ),
    ),
)
def test_the_command_line_s_words_make_a_typed_request_or_a_one_line_error(command, argument):
    try:
        request = make_request(command, argument)
    except RequestError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert command_name(request) == command


@given(image=st.binary(max_size=512), calibration=st.binary(max_size=512))
def test_vision_frames_raise_only_rejected(image, calibration):
    good = decode_calibration(VALID[topics.CAMERA_CALIBRATION.name].SerializeToString())
    for payload, decoder in ((image, lambda p: decode_image(p, good)), (calibration, decode_calibration)):
        with contextlib.suppress(decode.Rejected):
            decoder(payload)


def test_every_calibration_vision_accepts_detects_a_real_tag_without_raising():
    """A calibration of 1e308 passed vision's check and made solvePnP's pose NaN: scipy raised, vision died."""
    from esb_testing.tag_images import look_rotation, realsense_like_intrinsics, render_tag
    from esb_vision.detector import TagDetector

    K = realsense_like_intrinsics()
    image = render_tag(K, look_rotation(), np.array([0.0, 0.0, 0.5]), 320, 240)
    detector = TagDetector()
    assert detector.detect(image, K) is not None
    calibration = CameraCalibration()
    calibration.CopyFrom(VALID[topics.CAMERA_CALIBRATION.name])
    calibration.K[:] = K.ravel().tolist()
    accepted = 0
    for _, msg in [*float_variants(calibration, (float("nan"), float("inf"), 1e308, 1e5, -1e5)), ("", calibration)]:
        try:
            intrinsics = intrinsics_from_calibration(decode.receive(topics.CAMERA_CALIBRATION, msg.SerializeToString()))
        except decode.Rejected:
            continue
        accepted += 1
        detector.detect(image, intrinsics.K, intrinsics.dist)
    assert accepted >= 1
