"""esb_supervisor.relay: a host's link delay (hosts[].link_delay_ms), a TCP relay on real sockets; and its place in
the system file and on the router's command line."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import threading
import time

import pytest
from fleet_support import Up, robot_holds, three_hosts_system
from supervisor_support import free_port

from esb_config.load import SystemFileError, parse_text
from esb_supervisor.relay import Relay, tcp_address
from esb_tools.logs.info import summarize
from esb_tools.logs.read import LogFile


def echo_server() -> tuple[socket.socket, int]:
    """A TCP server on 127.0.0.1 that sends back what each connection sends it."""
    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            threading.Thread(
                target=lambda c=conn: [c.sendall(d) for d in iter(lambda: c.recv(4096), b"")], daemon=True
            ).start()

    threading.Thread(target=serve, daemon=True).start()
    return server, server.getsockname()[1]


def round_trip(sock: socket.socket, data: bytes) -> float:
    start = time.perf_counter()
    sock.sendall(data)
    got = b""
    while len(got) < len(data):
        got += sock.recv(4096)
    assert got == data
    return time.perf_counter() - start


@pytest.mark.realtime  # its upper bounds time the wall clock (CI: a 20 ms relay's median 56.5 ms beside Docker runs)
@pytest.mark.parametrize("delay_ms", [1.0, 20.0])
def test_every_chunk_takes_the_delay_each_way_in_order(delay_ms):
    server, port = echo_server()
    relay = Relay(("127.0.0.1", port), delay_ms / 1e3)
    try:
        with socket.create_connection(("127.0.0.1", relay.port)) as sock:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            trips = [round_trip(sock, f"chunk {i}".encode()) for i in range(20)]
            # a burst: sent at once, each chunk delayed on its own, back in order
            burst = b"".join(f"<{i}>".encode() for i in range(50))
            burst_s = round_trip(sock, burst)
        assert min(trips) >= 2 * delay_ms / 1e3 and burst_s >= 2 * delay_ms / 1e3  # never early
        # and the delay taken once each way, not twice, nor once per chunk of a burst after the one before
        assert sorted(trips)[len(trips) // 2] < 3 * delay_ms / 1e3 + 0.010
        assert burst_s < 10 * delay_ms / 1e3 + 0.050
    finally:
        relay.close()
        server.close()


def test_an_unreachable_target_closes_the_connection_not_the_relay():
    port = free_port()  # nothing listens there
    relay = Relay(("127.0.0.1", port), 0.001)
    try:
        for _ in range(2):  # the relay stays up: the connecting side retries
            with socket.create_connection(("127.0.0.1", relay.port)) as sock:
                sock.settimeout(5)
                assert sock.recv(10) == b""  # closed by the relay
    finally:
        relay.close()


def test_close_ends_its_connections():
    server, port = echo_server()
    relay = Relay(("127.0.0.1", port), 0.0)
    sock = socket.create_connection(("127.0.0.1", relay.port))
    round_trip(sock, b"hello")
    relay.close()
    sock.settimeout(5)
    assert sock.recv(10) == b""
    sock.close()
    server.close()
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", relay.port), timeout=1)


def test_a_link_delay_needs_a_tcp_endpoint_and_a_sane_delay():
    assert tcp_address("tcp/10.77.1.2:7447") == ("10.77.1.2", 7447)
    assert tcp_address("tcp/[::1]:7447") == ("::1", 7447)
    for bad in ("udp/10.0.0.1:7447", "tcp/10.0.0.1", "10.0.0.1:7447"):
        with pytest.raises(ValueError, match="TCP endpoint"):
            tcp_address(bad)
    with pytest.raises(ValueError, match="0 to 10 s"):
        Relay(("127.0.0.1", 1), -0.001)


def joint_spread(log: LogFile, robot: str) -> float:
    """The widest range any joint of the robot's recorded states went through [rad]."""
    positions = [list(m.decoded.position) for m in log.messages([f"esb/{robot}/joint_state"]) if m.decoded]
    return max(max(p[j] for p in positions) - min(p[j] for p in positions) for j in range(len(positions[0])))


HOSTS = """\
hosts:
  - name: ops
  - name: cell
  - name: brain
    link_delay_ms: {delay}
robots:
  - name: left
    host: cell
    controller_host: brain
"""


def test_a_hosts_link_delay_is_read_and_checked():
    system = parse_text(HOSTS.format(delay=5))
    assert [h.link_delay_ms for h in system.hosts] == [0.0, 0.0, 5.0] and system.hub() == "cell"
    with pytest.raises(SystemFileError, match=r"hosts\[2\]\.link_delay_ms: must be <= 1000, got 5000"):
        parse_text(HOSTS.format(delay=5000))
    with pytest.raises(SystemFileError, match=r"hosts\[2\]\.link_delay_ms"):
        parse_text(HOSTS.format(delay="-1"))
    # on the hub: its link is every other host's, there is no one link to delay
    hub = HOSTS.format(delay=0).replace("  - name: cell\n", "  - name: cell\n    link_delay_ms: 3\n")
    with pytest.raises(SystemFileError, match=r"hosts\[1\]\.link_delay_ms: cell is the routers' hub"):
        parse_text(hub)
    with pytest.raises(SystemFileError, match=r"hosts\[0\]\.link_delay_ms: one host has no link to delay"):
        parse_text("hosts:\n  - name: local\n    link_delay_ms: 2\n")


@pytest.mark.parametrize("value", ["-1", "nan", "1e9", "far"])
def test_the_routers_link_delay_flag_refuses_nonsense(value):
    result = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "router", "--link-delay-ms", value],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert f"--link-delay-ms: a delay of 0 to 1000 ms, got {value!r}" in result.stderr


@pytest.mark.integration
@pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root")
def test_a_controller_too_far_away_holds_its_robot_and_says_why(tmp_path):
    """brain 20 ms away each way: the left robot's controller (on brain) answers every state about 42 ms later,
    14 cycles: the simulator rejects each command as stale, holds (it does not wait silently, nor move) and says
    why; the right robot, wholly on cell, runs."""
    system = tmp_path / "far.yaml"
    system.write_text(
        three_hosts_system(free_port()).replace("  - name: brain\n", "  - name: brain\n    link_delay_ms: 20\n")
    )
    up = Up("-f", str(system), "--no-camera", "--until", "6", "--log", str(tmp_path / "run.mcap"), cwd=tmp_path)
    assert up.wait(300) == 0, up.text[-4000:]
    assert "20 ms each way to" in up.text  # router-brain says how far its link is
    with LogFile(tmp_path / "run.left.mcap") as log:
        left = summarize(log).cycles
        left_spread = joint_spread(log, "left")
    assert left is not None and left.holds, "the left robot never held"
    assert re.match(r"\d+ commands, all rejected, the last: stale command: answers state \d+, 1\d cycles old",
                    left.holds[0].reason), left.holds[0].reason  # fmt: skip
    assert left.answered > 0 and left.missed_deadlines_percent == 100.0  # answered, every answer too late
    assert left_spread < 1e-3, left_spread  # it never moved [rad]
    # The right robot, wholly on cell, runs: it moves and never holds for long, as the left robot does for the run.
    # Not how well it runs: in CI beside the relay it once missed 70 % of its deadlines (round trip p50 4.9 ms);
    # bench/fleet.py measures that on an idle machine (0 holds, at most 0.6 % missed).
    right = robot_holds(tmp_path / "run.right.mcap")
    assert right.states > 0 and all(d is not None and d < 1.0 for _, d in right.holds), right.holds
    with LogFile(tmp_path / "run.right.mcap") as log:
        assert joint_spread(log, "right") > 1e-2  # [rad]
