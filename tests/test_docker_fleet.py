"""The fleet under compose (docker-compose.fleet.yml, docker/fleet.yaml): two robots of different arms on three
hosts, each host a network namespace on a network of its own, every router and service with its own credentials.
Both robots play their scenarios in real time; brain's network cut for a while holds the left robot (its
controller is on brain) and not the right one, which is wholly on cell; brain back, the left robot resumes by
itself."""

from __future__ import annotations

import os
import time
import uuid
from pathlib import Path

import pytest
import yaml
from docker_support import IMAGE, ROOT, build_image, compose_command, run
from fleet_support import robot_holds

pytestmark = [pytest.mark.docker, pytest.mark.slow, pytest.mark.timeout(1200)]

UNTIL_S = 24.0  # [s of simulation] each robot's scenario, then its player exits
CUT_S = 2.0  # [s wall time] brain off its network


class Fleet:
    """One compose project of docker-compose.fleet.yml with its own credentials, system file and logs."""

    def __init__(self, workdir: Path) -> None:
        self.name = f"esbfleet{uuid.uuid4().hex[:8]}"
        self.secrets, self.logs = workdir / "secrets", workdir / "logs"
        self.logs.mkdir()
        os.chmod(self.logs, 0o777)
        system = yaml.safe_load((ROOT / "docker" / "fleet.yaml").read_text())
        system["run"]["until"] = UNTIL_S
        self.system = workdir / "fleet.yaml"
        self.system.write_text(yaml.safe_dump(system))
        os.chmod(self.system, 0o644)  # the services' user reads it
        run([str(ROOT / ".venv" / "bin" / "python"), str(ROOT / "docker" / "gen_credentials.py"), "--system",
             str(self.system), "--dir", str(self.secrets)])  # fmt: skip
        self.env = {
            **os.environ,
            "ESB_IMAGE": IMAGE,
            "ESB_FLEET_SECRETS": str(self.secrets),
            "ESB_FLEET_SYSTEM": str(self.system),
            "ESB_LOGS": str(self.logs),
        }
        self.base = [*compose_command(), "-f", str(ROOT / "docker-compose.fleet.yml"), "-p", self.name]

    def compose(self, *args: str, timeout: float = 300, check: bool = True) -> str:
        return run([*self.base, *args], timeout=timeout, check=check, env=self.env)

    def container(self, service: str) -> str:
        return self.compose("ps", "-q", service).strip()

    def status(self, service: str) -> tuple[str, int]:
        out = run(["docker", "inspect", "-f", "{{.State.Status}} {{.State.ExitCode}}", self.container(service)])
        state, code = out.split()
        return state, int(code)

    def wait_exit(self, service: str, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            state, code = self.status(service)
            if state == "exited":
                return code
            time.sleep(2)
        raise AssertionError(f"{service} still running after {timeout} s:\n{self.compose('logs', '--tail', '40')}")

    def wait_log(self, service: str, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.compose("logs", service, check=False):
                return
            time.sleep(1)
        raise AssertionError(f"no {text!r} from {service} in {timeout} s:\n{self.compose('logs', '--tail', '40')}")

    def network(self, host: str, connected: bool) -> int:
        """host-<host> on (or off) its network; returns the time.time_ns() just before."""
        now = time.time_ns()
        verb = "connect" if connected else "disconnect"
        run(["docker", "network", verb, f"{self.name}_{host}", self.container(f"host-{host}")])
        return now

    def log(self, robot: str) -> Path:
        (found,) = self.logs.glob(f"esb-{robot}-*.mcap")
        return found


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    build_image()
    f = Fleet(tmp_path_factory.mktemp("fleet"))
    try:
        f.compose("up", "-d")
        yield f
    finally:
        f.compose("down", "-t", "30", "--remove-orphans", timeout=300, check=False)


def test_two_robots_on_three_hosts_and_a_cut_holds_only_the_robot_across_it(fleet):
    for robot in ("left", "right"):  # each player has installed its scenario: the robots run
        fleet.wait_log(f"{robot}-supervisor", "stack", 240)
    time.sleep(3.0)
    down = fleet.network("brain", connected=False)
    time.sleep(CUT_S)
    back = fleet.network("brain", connected=True)
    for robot in ("left", "right"):
        assert fleet.wait_exit(f"{robot}-supervisor", 240) == 0, fleet.compose("logs", f"{robot}-supervisor")
    fleet.compose("stop", "-t", "30", "left-recorder", "right-recorder")  # complete files
    left, right = robot_holds(fleet.log("left")), robot_holds(fleet.log("right"))
    assert left.states > 1000 and right.states > 1000, (left, right)
    # the left robot held for the cut (its controller on brain) and resumed by itself before the end
    during = [(s, d) for s, d in left.holds if s <= back and (d is None or s + d * 1e9 >= down)]
    assert any(d is not None and d >= 0.5 * CUT_S for _, d in during), (down, back, left.holds)
    # the right robot, wholly on cell, ran on: no hold of the cut's length (short ones of late cycles may be)
    assert all(d is not None and d < 0.5 * CUT_S for s, d in right.holds if down - 1e9 <= s <= back + 5e9), right.holds
    # every service of the fleet authenticated: a refused one would have left its robot without states
    logs = fleet.compose("logs")
    assert "Received OpenSyn with invalid" not in logs and "is not readable" not in logs
