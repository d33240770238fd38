"""esb_runtime.clock: what a service does differently on the wall clock and on the ticks of a lockstep run, over a
real Zenoh session (peer to peer on loopback), and the services given it through their configs."""

from __future__ import annotations

import time

import pytest
import zenoh
from e2e_system import free_port

from esb_controller.config import ControllerServiceConfig
from esb_controller.lockstep_tags import ArrivalTags, LockstepTags
from esb_runtime.clock import TickClock, WallClock, clock_for
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.pacing import LockstepPacer, RealtimePacer
from esb_runtime.session import SessionConfig, open_session
from esb_simulator.service import SimulatorConfig
from esb_vision.config import VisionConfig


@pytest.fixture(scope="module")
def sessions():
    """A publishing and a subscribing session, the second listening on a port of its own."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sub = open_session(SessionConfig(listen=[endpoint]))
    pub = open_session(SessionConfig(connect=[endpoint]))
    yield pub, sub
    pub.close()
    sub.close()


def _drain(subscriber: zenoh.Subscriber) -> list[bytes]:
    got = []
    while (sample := subscriber.try_recv()) is not None:
        got.append(sample.payload.to_bytes())
    return got


def _put_three(pub: zenoh.Session, key: str) -> None:
    publisher = pub.declare_publisher(key)
    time.sleep(0.3)  # the subscription reaches the publisher
    for n in (b"1", b"2", b"3"):
        publisher.put(n)
    time.sleep(0.3)
    publisher.undeclare()


def test_clock_for_gives_the_wall_clock_without_lockstep_and_ticks_with_it():
    assert clock_for(False, 0.5) == WallClock()
    assert clock_for(True, 0.5) == TickClock(0.5)
    wall, ticks = WallClock(), TickClock(0.5)
    assert (wall.lockstep, wall.lossless, wall.timeout_s) == (False, False, 0.0)
    assert (ticks.lockstep, ticks.lossless, ticks.timeout_s) == (True, True, 0.5)
    assert isinstance(wall.pacer(0.003), RealtimePacer)
    pacer = ticks.pacer(0.003)
    assert isinstance(pacer, LockstepPacer) and pacer.timeout_s == 0.5
    assert wall.pick(wall="w", ticks="t") == "w" and ticks.pick(wall="w", ticks="t") == "t"


def test_on_the_wall_clock_only_the_newest_sample_is_kept(sessions):
    pub, sub = sessions
    subscriber = WallClock().in_order(sub, "test/clock/wall", depth=16)
    _put_three(pub, "test/clock/wall")
    assert _drain(subscriber) == [b"3"]
    subscriber.undeclare()


def test_on_ticks_every_sample_is_kept_in_order(sessions):
    pub, sub = sessions
    subscriber = TickClock(0.5).in_order(sub, "test/clock/ticks", depth=16)
    _put_three(pub, "test/clock/ticks")
    assert _drain(subscriber) == [b"1", b"2", b"3"]
    subscriber.undeclare()


@pytest.mark.parametrize("clock", [WallClock(), TickClock(0.5)], ids=["wall", "ticks"])
def test_newest_takes_the_newest_command_with_the_time_it_was_taken(sessions, clock):
    pub, sub = sessions
    key = f"test/clock/newest/{clock.lockstep}"
    newest = clock.newest(sub, key)
    before = time.time_ns()
    _put_three(pub, key)
    got = newest.try_recv()
    assert got is not None and got[1].payload.to_bytes() == b"3" and got[0] >= before
    assert newest.try_recv() is None
    newest.undeclare()


def test_each_service_config_gives_the_clock_of_its_lockstep_setting():
    assert SimulatorConfig(lockstep=True, lockstep_timeout_s=0.7).clock == TickClock(0.7)
    assert SimulatorConfig().clock == WallClock()
    assert ControllerServiceConfig(lockstep=True, lockstep_tag_timeout=0.9).clock == TickClock(0.9)
    assert ControllerServiceConfig().clock == WallClock()
    assert VisionConfig(lockstep=True).clock.lockstep and not VisionConfig().clock.lockstep


def test_on_the_wall_clock_a_detection_applies_on_arrival_and_on_ticks_at_its_frame():
    msg = pb.TagDetection(visible=True, position=[0.0, 0.0, 0.5])
    msg.header.stamp = 0.033
    arrival = ArrivalTags()
    assert arrival.on_detection(msg) == [msg]
    assert arrival.due(100, lambda: None) == [] and arrival.counters() == {}
    ticks = LockstepTags(delay_cycles=2, timeout_s=0.0, camera_every=11)
    state = pb.JointState()
    state.header.seq, state.header.stamp = 11, 0.033
    ticks.on_state(state)
    assert ticks.on_detection(msg) == []  # kept until its frame is due
    assert ticks.due(12, lambda: None) == []
    assert ticks.due(13, lambda: None) == [msg]
    assert set(ticks.counters()) == {"late_tags", "tag_wait_s"}
