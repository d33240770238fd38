"""`esb router` as a real process: peers connect through it and `esb status` sees it alive."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from supervisor_support import free_port, peer_session

from esb_runtime import client, topics

pytestmark = pytest.mark.integration


def esb(*argv: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "esb_supervisor", *argv], capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture
def router_process():
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "esb_supervisor", "router", "--listen", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    yield proc, endpoint
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_peers_talk_through_the_router_and_status_shows_it(router_process):
    proc, endpoint = router_process
    port = int(endpoint.rsplit(":", 1)[1])
    with peer_session(port) as a, peer_session(port) as b:
        assert client.wait_alive(a, topics.DEFAULT_ROBOT, {"router"}, timeout=15) == set()
        subscriber = b.declare_subscriber("esb/test/ping")
        time.sleep(0.5)
        a.put("esb/test/ping", b"hello")
        assert subscriber.recv().payload.to_bytes() == b"hello"

    result = esb("status", "--connect", endpoint)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == "robot iiwa: 1 service(s) alive: router"
    at = next(i for i, line in enumerate(lines) if line.startswith("router "))
    assert lines[at].split()[1:3] == ["yes", "running"]
    assert "peers=" in lines[at + 1] and "dropped_messages=0" in lines[at + 1]

    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0
    assert f"listening on {endpoint}" in out and "esb router: stopped" in out


def test_status_without_services_fails_clearly():
    result = esb("status", "--connect", f"tcp/127.0.0.1:{free_port()}")
    assert result.returncode == 2
    assert result.stderr.strip() == ("esb: error: no service alive on esb/iiwa/alive/**: is `esb up` running?")


def test_second_router_on_the_same_endpoint_fails_clearly(router_process):
    proc, endpoint = router_process
    with peer_session(int(endpoint.rsplit(":", 1)[1])) as session:
        assert client.wait_alive(session, topics.DEFAULT_ROBOT, {"router"}, timeout=15) == set()
    result = esb("router", "--listen", endpoint)
    assert result.returncode == 2
    assert result.stderr.startswith(f"esb: error: cannot start the router on {endpoint}")
    assert "Traceback" not in result.stderr and proc.poll() is None


def test_the_router_runs_above_the_loops_in_a_real_time_system_from_a_file():
    from esb_config.models import System
    from esb_supervisor.router import router_priority

    real_time = System.model_validate({"run": {"rt_priority": 50}})
    assert router_priority(real_time, from_file=True) == 52  # the simulator 51, the controller 50
    assert router_priority(real_time, from_file=False) == 0  # `esb router` by hand: normal scheduling
    assert router_priority(System.model_validate({"run": {"rt_priority": 0}}), from_file=True) == 0
