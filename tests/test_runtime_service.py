"""esb_runtime.service, the skeleton of every process, over real Zenoh: the ServiceStatus it publishes (key,
fields, attachment, seq), its liveliness token, the close order, a clear error when the session cannot open,
stop on SIGTERM, the real-time entry's report; and the one endpoint parser and positive_float every command
line uses."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
import zenoh
from supervisor_support import free_port, router_session

from esb_config.models import NetworkSettings
from esb_runtime import topics
from esb_runtime.service import SCHED_FIFO_COUNTER, Service, ServiceStatusPublisher, Status
from esb_runtime.session import SessionConfig, parse_endpoints, positive_float

ROBOT = "r9"


def _alive(session: zenoh.Session, name: str) -> bool:
    return bool(list(session.liveliness().get(topics.liveliness_key(name, ROBOT), timeout=1.0)))


def _wait_for(condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


@pytest.fixture
def router():
    port = free_port()
    with router_session(port) as session:
        yield session, SessionConfig(connect=[f"tcp/127.0.0.1:{port}"])


@pytest.mark.realtime
def test_status_reports_carry_key_fields_attachment_and_increasing_seq(router):
    observer, config = router
    received = observer.declare_subscriber(topics.service_status_key("probe", ROBOT), zenoh.handlers.FifoChannel(64))
    with Service("probe", ROBOT, config, status_period_s=0.05, handle_stop=False) as service:
        time.sleep(0.5)  # the subscription reaches the service's session
        status = service.status
        assert status.key == "esb/r9/status/probe"
        calls = []

        def report() -> Status:
            calls.append(time.monotonic())
            return Status("running", "all good", {"frames": 3, "lateness_ms": 0.25}, stamp=1.5)

        assert status.maybe_publish(time.monotonic(), report)  # the first call reports at once
        assert not status.maybe_publish(time.monotonic(), report) and len(calls) == 1  # then once a period
        assert 0 < status.due_in_s(time.monotonic()) <= 0.05
        deadline = time.monotonic() + 0.4
        while time.monotonic() < deadline:
            status.maybe_publish(time.monotonic(), report)
            time.sleep(0.005)
        status.publish(Status("holding", "a state's own seq", stamp=2.0, seq=42))
        count = status.published

    samples = []
    while len(samples) < count and (sample := received.recv()) is not None:
        samples.append(sample)
    assert 5 <= count == len(calls) + 1 <= 12
    messages = [topics.decode(topics.SERVICE_STATUS, s.payload.to_bytes()) for s in samples]
    assert {str(s.key_expr) for s in samples} == {"esb/r9/status/probe"}
    assert [m.header.seq for m in messages] == [*range(1, count), 42]
    for sample, msg in zip(samples, messages, strict=True):
        assert topics.parse_attachment(sample.attachment.to_bytes()) == (
            msg.header.seq,
            msg.header.stamp,
            msg.header.wall_ns,
        )
        assert msg.service == "probe" and abs(msg.header.wall_ns - time.time_ns()) < 30e9
    first, last = messages[0], messages[-1]
    assert (first.state, first.message, first.header.stamp) == ("running", "all good", 1.5)
    # Every report also says how the publishing thread is scheduled (normal here: 0).
    assert dict(first.counters) == {"frames": 3.0, "lateness_ms": 0.25, SCHED_FIFO_COUNTER: 0.0}
    assert (last.state, last.message, last.header.stamp, dict(last.counters)) == (
        "holding",
        "a state's own seq",
        2.0,
        {SCHED_FIFO_COUNTER: 0.0},
    )


def test_liveliness_token_lives_as_long_as_the_service(router):
    observer, config = router
    service = Service("probe", ROBOT, config, handle_stop=False)
    assert _wait_for(lambda: _alive(observer, "probe"))
    service.close()
    assert service.session.is_closed()
    assert _wait_for(lambda: not _alive(observer, "probe"))


def test_registered_entities_are_undeclared_newest_first_before_the_session_closes(router):
    _, config = router
    undeclared = []

    class Entity:
        def __init__(self, name: str, session: zenoh.Session) -> None:
            self.name, self.session = name, session

        def undeclare(self) -> None:
            undeclared.append((self.name, self.session.is_closed()))

    with Service("probe", ROBOT, config, handle_stop=False) as service:
        subscriber = service.register(service.session.declare_subscriber("esb/r9/anything", lambda _: None))
        assert service.register(Entity("first", service.session)).name == "first"
        service.register(Entity("second", service.session))
        assert isinstance(subscriber, zenoh.Subscriber)
    assert undeclared == [("second", False), ("first", False)]


def test_open_says_why_it_cannot_and_gives_none(capsys):
    assert Service.open("probe", ROBOT, SessionConfig(connect=["nonsense"]), handle_stop=False) is None
    err = capsys.readouterr().err
    assert err.startswith("esb_probe: error: cannot open the Zenoh session (") and "network.router" in err
    with pytest.raises(zenoh.ZError):
        Service("probe", ROBOT, SessionConfig(connect=["nonsense"]), handle_stop=False)


CHILD = textwrap.dedent("""
    import sys
    from esb_runtime.service import Service, Status
    from esb_runtime.session import SessionConfig
    with Service("child", "r9", SessionConfig(connect=[sys.argv[1]])) as service:
        service.enter_realtime()  # rt_priority 0: normal scheduling, and it says so
        print("ready", flush=True)
        while not service.stop.wait(0.05):
            service.status.publish(Status("running"))
    print("closed", flush=True)
""")


def test_sigterm_stops_the_loop_and_the_service_closes(router):
    observer, config = router
    env = {k: v for k, v in os.environ.items() if k != "ESB_PARENT_PID"}
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, config.connect[0]],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout.readline() == "esb_child: normal scheduling\n", proc.stderr.read()
        assert proc.stdout.readline() == "ready\n"
        assert _wait_for(lambda: _alive(observer, "child"))
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and out == "closed\n", err
    assert _wait_for(lambda: not _alive(observer, "child"))


def test_a_status_publisher_on_its_own(router):
    observer, _ = router
    received = observer.declare_subscriber(topics.service_status_key("solo", ROBOT), zenoh.handlers.FifoChannel(4))
    publisher = ServiceStatusPublisher(observer, "solo", ROBOT)
    msg = publisher.publish(Status("stopped", counters={"messages": 7}))
    publisher.undeclare()
    sample = received.recv()
    assert topics.decode(topics.SERVICE_STATUS, sample.payload.to_bytes()) == msg
    assert msg.header.seq == 1 and msg.header.stamp == 0.0 and msg.state == "stopped"


def test_endpoints_from_repeated_flags_comma_lists_and_blanks(monkeypatch):
    assert parse_endpoints(None) is None  # not given: the system file's network section decides
    assert parse_endpoints("tcp/a:1,tcp/b:2") == ["tcp/a:1", "tcp/b:2"]
    assert parse_endpoints(["tcp/a:1", "tcp/b:2, tcp/c:3"]) == ["tcp/a:1", "tcp/b:2", "tcp/c:3"]
    assert parse_endpoints([" tcp/a:1 ,, ", ""]) == ["tcp/a:1"]
    assert parse_endpoints("") == [] and parse_endpoints([]) == []

    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", action="append")
    args = parser.parse_args(["--connect", "tcp/a:1,tcp/b:2", "--connect", "tcp/c:3"])
    assert parse_endpoints(args.connect) == ["tcp/a:1", "tcp/b:2", "tcp/c:3"]

    # The endpoints no longer come from ESB_ZENOH_CONNECT / ESB_ZENOH_LISTEN (read no more): the network section.
    monkeypatch.setenv("ESB_ZENOH_CONNECT", "tcp/x:1")
    monkeypatch.delenv("ESB_ZENOH_CONFIG", raising=False)
    config = SessionConfig.from_network()
    assert config.connect == ["tcp/127.0.0.1:7447"] and config.listen == [] and config.mode == "peer"
    network = NetworkSettings(router="tcp/x:1")
    assert SessionConfig.from_network(network).connect == ["tcp/x:1"]
    assert SessionConfig.from_network(network, connect=parse_endpoints(args.connect)).connect == [
        "tcp/a:1",
        "tcp/b:2",
        "tcp/c:3",
    ]
    lockstep = SessionConfig.from_network(network, lockstep=True)
    assert (lockstep.mode, lockstep.lossless) == ("client", True)
    assert SessionConfig.from_network(NetworkSettings(secure=True)).mode == "client"


def test_the_simulator_takes_endpoints_like_every_command_line(monkeypatch):
    from esb_simulator.service import ConfigError, SimulatorConfig

    monkeypatch.delenv("ESB_CONFIG", raising=False)
    config = SimulatorConfig.from_args(
        ["--connect", "tcp/a:1,tcp/b:2", "--connect", "tcp/c:3", "--listen", "tcp/127.0.0.1:9"]
    )
    assert config.session.connect == ["tcp/a:1", "tcp/b:2", "tcp/c:3"]
    assert config.session.listen == ["tcp/127.0.0.1:9"]
    with pytest.raises(ConfigError, match=r"--lockstep-timeout: must be > 0, got 0"):
        SimulatorConfig.from_args(["--lockstep-timeout", "0"])


def test_positive_float():
    assert positive_float("2.5") == 2.5 and positive_float("1e-3") == 1e-3
    for bad, why in (
        ("0", "must be positive"),
        ("-1", "must be positive"),
        ("nan", "must be positive"),
        ("fast", "is not a number"),
    ):
        with pytest.raises(argparse.ArgumentTypeError, match=why):
            positive_float(bad)
