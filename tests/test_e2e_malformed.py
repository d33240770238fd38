"""Malformed messages against a running `esb up` (lockstep and real time): a NaN-stamped tag detection
(issue 21's crash) and every non-finite or mis-sized field of every subscribed topic leave every service
running; the controller counts what it dropped.

A module of its own: pytest tears a module's systems down at the module's end only, and the fault bench
(test_fault_bench.py) must not share the machine with these.
"""

from __future__ import annotations

import pytest
from decode_variants import float_variants, length_variants, valid_messages
from e2e_system import PAPER_SHORT, Capture, Process, free_port, python_module, service_env, wait_for

from esb_runtime import client, topics
from esb_runtime.msgs import esb_pb2 as pb

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SERVICES = {"simulator", "vision", "controller", "recorder"}


class Up:
    """`esb up` on a router port of its own, stopping everything when a service dies (--on-failure stop), so
    a crash shows as a gone `esb up` and its "exited" line."""

    def __init__(self, tmp_path, lockstep: bool):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        mode = ["--lockstep"] if lockstep else []
        args = [
            *python_module("esb_supervisor", "up", *mode, "--scenario", str(PAPER_SHORT), "--until", "100000"),
            *("--log", str(tmp_path / "run.mcap"), "--on-failure", "stop", "--connect", self.endpoint),
        ]
        self.proc = Process(args, service_env(self.endpoint), tmp_path / "esb-up.log")

    def running(self) -> bool:
        return self.proc.popen.poll() is None and " exited " not in self.proc.output()


def _controller_counters(session, timeout: float = 3.0) -> dict[str, float]:
    got = client.latest_samples(session, [topics.service_status_key("controller")], timeout)
    if not got:
        return {}
    return dict(topics.decode(topics.SERVICE_STATUS, next(iter(got.values())).payload.to_bytes()).counters)


@pytest.fixture(scope="module", params=["lockstep", "realtime"])
def up(request, tmp_path_factory):
    system = Up(tmp_path_factory.mktemp(f"up_{request.param}"), lockstep=request.param == "lockstep")
    try:
        with Capture(system.endpoint) as capture:
            assert wait_for(lambda: "stack 'p1 < v': applied" in system.proc.output(), 120), system.proc.output()
            assert not client.wait_alive(capture.session, topics.DEFAULT_ROBOT, SERVICES, 30)
            system.capture = capture
            yield system
    finally:
        system.proc.stop(30)


def _loop_runs(capture: Capture, seconds: float = 1.0) -> bool:
    n_states, n_status = len(capture.states), len(capture.statuses)
    wait_for(lambda: False, seconds, capture)
    return len(capture.states) > n_states + 10 and len(capture.statuses) > n_status + 10


def test_a_nan_stamped_tag_detection_is_dropped_and_counted_not_a_crash(up):
    """Issue 21: a TagDetection whose header.stamp is NaN on vision/tag ended the lockstep controller
    (ValueError in lockstep_tags._frame) and, restarted, the next one did again."""
    session = up.capture.session
    pub = session.declare_publisher(topics.TAG_DETECTION.key())
    for stamp in (float("nan"), float("inf"), -1.0, 1e308):
        msg = pb.TagDetection(visible=True, position=[0.0, 0.0, 0.5], bearing=[0.0, 0.0, 1.0], source="vision")
        msg.header.stamp = stamp
        for _ in range(3):
            pub.put(msg.SerializeToString())
            wait_for(lambda: False, 0.05)
    pub.undeclare()
    wait_for(lambda: False, 1.0, up.capture)
    assert up.running(), up.proc.output()[-3000:]
    # --on-failure stop: a service that died is not restarted, so waiting for the tokens hides no crash
    assert not client.wait_alive(session, topics.DEFAULT_ROBOT, SERVICES, 10), up.proc.output()[-3000:]
    counted = wait_for(lambda: _controller_counters(session).get("dropped.tag_detection.bad_stamp", 0) >= 4, 20)
    assert counted, _controller_counters(session)
    assert _loop_runs(up.capture, 2.0)


def test_non_finite_values_in_every_float_field_of_every_subscribed_topic_leave_every_service_running(up):
    session = up.capture.session
    subscribed = (
        topics.JOINT_STATE,
        topics.JOINT_COMMAND,
        topics.TAG_DETECTION,
        topics.TRUE_TAG,
        topics.CAMERA_IMAGE,
        topics.CAMERA_CALIBRATION,
    )
    valid = valid_messages()
    sent = 0
    for topic in subscribed:
        pub = session.declare_publisher(topic.key())
        for _, msg in [*float_variants(valid[topic.name]), *length_variants(valid[topic.name])]:
            pub.put(msg.SerializeToString())
            sent += 1
            wait_for(lambda: False, 0.005)  # the services keep the newest sample only: let them take each one
        pub.undeclare()
    assert sent > 200
    wait_for(lambda: False, 1.0, up.capture)
    assert up.running(), up.proc.output()[-3000:]
    # --on-failure stop: a service that died is not restarted, so waiting for the tokens hides no crash
    assert not client.wait_alive(session, topics.DEFAULT_ROBOT, SERVICES, 10), up.proc.output()[-3000:]
    counters = _controller_counters(session)
    assert sum(n for k, n in counters.items() if k.startswith("dropped.joint_state.")) >= 1, counters
    assert _loop_runs(up.capture, 2.0)
