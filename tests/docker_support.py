"""Helpers of the docker tests: the offline image build, a compose project in a temporary folder, probes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml
from docker_probe import WATCHING

from esb_runtime.realtime import rt_group_scheduling

ROOT = Path(__file__).resolve().parent.parent
IMAGE = "esb-stack:test"
BASE_IMAGE = "esb-base:bookworm"  # the default of docker/build-offline-base.sh
PROBE = Path(__file__).with_name("docker_probe.py")
SERVICES = ("router", "simulator", "vision", "controller", "recorder")  # the long-running ones
# cgroup v1 with RT group scheduling: containers need docker-compose.rt.yml for SCHED_FIFO (docs/docker.md). Not
# Docker's own cgroup's file: with no container run since boot it is not there yet (CI: no SCHED_FIFO, no override).
RT_GROUP_SCHED = rt_group_scheduling()


def run(cmd: list[str], timeout: float = 120, check: bool = True, env: dict | None = None) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(
            f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
        )
    return proc.stdout


def compose_command() -> list[str]:
    """The Compose v2 plugin where present, else the standalone docker-compose (both read the same file)."""
    if subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    raise AssertionError("neither `docker compose` nor `docker-compose` is installed")


def build_image() -> None:
    """Offline base + wheels + project image; each step reuses its cached result when inputs are unchanged."""
    base_missing = subprocess.run(["docker", "image", "inspect", BASE_IMAGE], capture_output=True).returncode != 0
    if base_missing and (os.geteuid() != 0 or not shutil.which("debootstrap")):
        pytest.skip(
            f"no {BASE_IMAGE} image and building it needs root and debootstrap: "
            "run `sudo docker/build-offline-base.sh` once"
        )
    env = {**os.environ, "ESB_IMAGE": IMAGE}
    out = run(["bash", str(ROOT / "docker" / "build-offline-base.sh")], timeout=1800, env=env)
    print(out)


@dataclass
class Stack:
    """One compose project (unique name, own secrets and logs folders) of the test image."""

    workdir: Path
    system: dict = field(default_factory=dict)  # robot sections over docker/system.yaml's (ESB_SYSTEM)
    env_overrides: dict[str, str] = field(default_factory=dict)
    name: str = field(default_factory=lambda: f"esbtest{uuid.uuid4().hex[:8]}")
    realtime: bool = RT_GROUP_SCHED  # add the real-time override where the host needs it
    logs_mode: int = 0o777  # 0o755: a `mkdir -p logs` of whoever runs the tests (root in CI)

    def __post_init__(self) -> None:
        self.secrets = self.workdir / "secrets"
        self.logs = self.workdir / "logs"
        self.logs.mkdir()
        os.chmod(self.logs, self.logs_mode)
        run(["python3", str(ROOT / "docker" / "gen_credentials.py"), "--dir", str(self.secrets)])
        system = {**yaml.safe_load((ROOT / "docker" / "system.yaml").read_text()), **self.system}
        self.system_file = system_file = self.workdir / "system.yaml"
        system_file.write_text(yaml.safe_dump(system))
        os.chmod(system_file, 0o644)  # the services' user reads it
        self.env = {
            **os.environ,
            "ESB_IMAGE": IMAGE,
            "ESB_SECRETS": str(self.secrets),
            "ESB_LOGS": str(self.logs),
            "ESB_FOXGLOVE_PUBLISH": "127.0.0.1:",
            "ESB_SYSTEM": str(system_file),
            **self.env_overrides,
        }
        files = ["-f", str(ROOT / "docker-compose.yml")]
        if self.realtime:
            files += ["-f", str(ROOT / "docker-compose.rt.yml")]
        self.base = [*compose_command(), *files, "-p", self.name]

    def compose(self, *args: str, timeout: float = 180, check: bool = True) -> str:
        return run([*self.base, *args], timeout=timeout, check=check, env=self.env)

    def container(self, service: str) -> str:
        return self.compose("ps", "-q", service).strip()

    def state(self, service: str) -> dict:
        return json.loads(run(["docker", "inspect", "-f", "{{json .State}}", self.container(service)]))

    def wait_healthy(self, services=SERVICES, timeout: float = 180) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            health = {s: self.state(s).get("Health", {}).get("Status") for s in services}
            if all(h == "healthy" for h in health.values()):
                return
            time.sleep(2)
        raise AssertionError(f"not healthy after {timeout} s: {health}\n{self.compose('logs', '--tail', '30')}")

    def wait_exit(self, service: str, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            state = self.state(service)
            if state["Status"] == "exited":
                return state["ExitCode"]
            time.sleep(2)
        raise AssertionError(f"{service} still running after {timeout} s:\n{self.compose('logs', '--tail', '40')}")

    @property
    def network(self) -> str:
        return f"{self.name}_esb"

    def probe(self, *args: str, credentials: str | None, detach: bool = False):
        """tests/docker_probe.py in a container on the project's network, as `credentials` (a service) or none."""
        cmd = [
            "docker",
            "run",
            "--rm",
            "--network",
            self.network,
            "-e",
            "ESB_CONFIG=/etc/esb/system.yaml",  # the project's system: the router, client mode (secure)
            "-v",
            f"{self.system_file}:/etc/esb/system.yaml:ro",
            "-v",
            f"{PROBE}:/probe.py:ro",
        ]
        if credentials:
            cmd += [
                "-e",
                "ESB_ZENOH_CONFIG=/etc/esb/zenoh/zenoh.json5",
                "-v",
                f"{self.secrets / credentials}:/etc/esb/zenoh:ro",
            ]
        cmd += [IMAGE, "python", "/probe.py", *args]
        if detach:
            return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        return json.loads(run(cmd, timeout=60).strip().splitlines()[-1])

    def watch(self, seconds: float, credentials: str = "recorder", timeout: float = 120) -> Watch:
        """`docker_probe.py watch SECONDS`, returned once it watches (it has seen a controller status)."""
        return Watch(self.probe("watch", f"{seconds:g}", credentials=credentials, detach=True), timeout)

    def project_containers(self) -> list[str]:
        return run(["docker", "ps", "-aq", "--filter", f"label=com.docker.compose.project={self.name}"]).split()

    def down(self) -> None:
        self.compose("down", "-t", "30", "--remove-orphans", timeout=240, check=False)


class Watch:
    """A detached watch probe whose output is read as it comes (its JSON is megabytes: a full pipe would stop
    it); constructed once the probe says WATCHING, or AssertionError after `timeout` [s] with its output."""

    def __init__(self, popen: subprocess.Popen, timeout: float) -> None:
        self.popen = popen
        self.out: list[str] = []
        self.err: list[str] = []
        self._watching = threading.Event()
        self._readers = [
            threading.Thread(target=self._read, args=(popen.stdout, self.out), daemon=True),
            threading.Thread(target=self._read, args=(popen.stderr, self.err), daemon=True),
        ]
        for reader in self._readers:
            reader.start()
        if not self._watching.wait(timeout):
            popen.kill()
            output = "".join(self.err)[-2000:]
            raise AssertionError(f"the watch probe did not start watching in {timeout:g} s: {output}")

    def _read(self, stream, into: list[str]) -> None:
        for line in stream:
            into.append(line)
            if WATCHING in line:
                self._watching.set()
        self._watching.set()  # it ended: nobody waits for a line that will not come

    @property
    def returncode(self) -> int | None:
        return self.popen.returncode

    def communicate(self, timeout: float) -> tuple[str, str]:
        self.popen.wait(timeout)
        for reader in self._readers:
            reader.join(timeout)
        return "".join(self.out), "".join(self.err)


def finish(proc: subprocess.Popen | Watch, timeout: float = 90) -> dict:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, f"probe failed: {err[-2000:]}"
    return json.loads(out.strip().splitlines()[-1])
