"""`esb up --secure`: the local system with the Docker deployment's credentials and access rules.

Unit tests of the launcher's side (each service's environment, the supervisor's session, the private
folder), and one lockstep run of the short scenario to its end in which a session without credentials
cannot connect and one with vision's credentials cannot command the robot.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from supervisor_support import free_port, up_options

from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request
from esb_runtime.session import declare_publisher
from esb_supervisor import launcher, secure
from esb_tools.logs.read import LogFile

OPTS = up_options(robot="iiwa")
FORGED = "forged by vision's credentials"


def test_local_credentials_are_private_and_removed(monkeypatch, tmp_path):
    runtime = tmp_path / "runtime"
    runtime.mkdir(mode=0o700)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
    with secure.LocalCredentials("tcp/127.0.0.1:17000") as credentials:
        folder = credentials.folder
        assert folder.parent == runtime and stat.S_IMODE(folder.stat().st_mode) == 0o700
        for sub in ("router", *secure.SERVICES):
            assert stat.S_IMODE((folder / sub).stat().st_mode) == 0o700
            for file in (folder / sub).iterdir():
                assert stat.S_IMODE(file.stat().st_mode) == 0o600, file
        router = secure.load(folder / "router" / "zenoh.json5")
        assert router["listen"]["endpoints"] == ["tcp/127.0.0.1:17000"]
        assert Path(router["transport"]["auth"]["usrpwd"]["dictionary_file"]) == folder / "router" / "dictionary.txt"
        assert credentials.env("vision") == {"ESB_ZENOH_CONFIG": str(folder / "vision" / "zenoh.json5")}
        assert credentials.env("router") == {"ESB_ZENOH_CONFIG": str(folder / "router" / "zenoh.json5")}
    assert not folder.exists()
    runtime.chmod(0o755)  # a runtime folder others may enter is not used
    with secure.LocalCredentials("tcp/127.0.0.1:17000") as credentials:
        assert credentials.folder.parent != runtime


def test_the_launcher_gives_each_service_its_own_credentials(tmp_path):
    assert launcher.secure_env(OPTS, "vision") == {}  # the default: no credentials, peers
    realtime = up_options({"run.lockstep": False}, robot="iiwa")  # lockstep sessions are clients
    assert launcher.supervisor_session_config(realtime).mode == "peer"
    opts = dataclasses.replace(OPTS, secure=tmp_path)
    for name in launcher.service_commands(opts):
        env = launcher.secure_env(opts, name)
        assert env["ESB_ZENOH_CONFIG"] == str(tmp_path / name / "zenoh.json5")
        assert "ESB_ZENOH_MODE" not in env  # the credentials file makes a service a client (secure.generate)
    config = launcher.supervisor_session_config(opts)
    assert (config.mode, config.config_file) == ("client", str(tmp_path / "supervisor" / "zenoh.json5"))
    assert config.connect == ["tcp/127.0.0.1:17000"]
    show = [sys.executable, "-c", "import os; print(os.environ['ESB_ZENOH_CONFIG'])"]
    service = launcher.ServiceProcess("vision", show, own_env=launcher.secure_env(opts, "vision"))
    service.start(launcher.service_env())
    service.popen.wait(10)
    time.sleep(0.2)
    assert list(service.tail) == [str(tmp_path / "vision" / "zenoh.json5")]


def _session(folder: Path | None, endpoint: str, user: str | None, mode: str = "client") -> zenoh.Session:
    conf = secure.load(folder / user / "zenoh.json5") if user else {"mode": mode}
    conf["connect"] = {"endpoints": [endpoint]}
    return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


class Lines:
    """esb up's output, read by a thread; wait_for() a pattern."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[str] = []
        self._proc = proc
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            self.lines.append(line)

    def wait_for(self, pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if m := re.search(pattern, line):
                    return m
            if self._proc.poll() is not None and not any(re.search(pattern, x) for x in self.lines):
                break
            time.sleep(0.1)
        raise AssertionError(f"no {pattern!r} in esb up's output:\n{''.join(self.lines)[-4000:]}")

    @property
    def text(self) -> str:
        return "".join(self.lines)


def _forge(folder: Path, endpoint: str) -> dict:
    """As vision: forged joint commands (a hold) and joint states, an operator hold, a stack change."""
    with _session(folder, endpoint, "vision") as session:
        command_pub = declare_publisher(session, topics.JOINT_COMMAND, topics.JOINT_COMMAND.key())
        state_pub = declare_publisher(session, topics.JOINT_STATE, topics.JOINT_STATE.key())
        time.sleep(0.5)
        for seq in range(1, 31):
            command_pub.put(
                pb.JointCommand(velocity=pb.VelocityCommand(u=[0.0] * 7), hold=True, reason=FORGED).SerializeToString()
            )
            state_pub.put(
                pb.JointState(
                    header=pb.Header(seq=10**9 + seq), position=[0.5] * 7, holding=True, names=[FORGED] * 7
                ).SerializeToString()
            )
            time.sleep(0.03)
        hold = make_request("hold", FORGED).SerializeToString()
        stack = make_request("stack.set", "empty").SerializeToString()
        return {
            "hold": [
                r for r in session.get(topics.simulator_request_key(), payload=hold, timeout=2.0) if r.ok is not None
            ],
            "stack": [
                r for r in session.get(topics.controller_request_key(), payload=stack, timeout=2.0) if r.ok is not None
            ],
        }


@pytest.mark.integration
@pytest.mark.slow
def test_secure_up_runs_the_short_scenario_and_refuses_the_others(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log = tmp_path / "run.mcap"
    up = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "esb_supervisor",
            "up",
            "--secure",
            "--lockstep",
            "--scenario",
            "paper_short",
            "--until",
            "10",  # its first three stacks: camera, vision and controller at work under the access rules
            "--log",
            str(log),
            "--connect",
            endpoint,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        cwd=tmp_path,
    )
    out = Lines(up)
    try:
        folder = Path(out.wait_for(r"credentials in (\S+) \(removed at exit\)", 30).group(1))
        export = out.wait_for(r"export (.*)$", 5).group(1)
        out.wait_for(r"stack 'empty': applied", 180)

        with pytest.raises(zenoh.ZError):  # no credentials: the router refuses the session
            _session(None, endpoint, None)
        seen = {"commands": 0, "states": 0, "forged": 0, "anonymous_peer": 0}

        def count(kind: str):
            def on_sample(sample: zenoh.Sample) -> None:
                topic = topics.JOINT_COMMAND if kind == "commands" else topics.JOINT_STATE
                msg = topics.decode(topic, sample.payload.to_bytes())
                seen[kind] += 1
                seen["forged"] += FORGED in (msg.reason if kind == "commands" else "".join(msg.names))

            return on_sample

        # A peer without credentials opens (peers retry their router) but gets nothing through it.
        peer = _session(None, endpoint, None, mode="peer")
        peer.declare_subscriber("esb/**", lambda _s: seen.__setitem__("anonymous_peer", seen["anonymous_peer"] + 1))
        with _session(folder, endpoint, "recorder") as watcher:  # a legitimate reader of everything
            watcher.declare_subscriber(topics.JOINT_COMMAND.key(), count("commands"))
            watcher.declare_subscriber(topics.JOINT_STATE.key(), count("states"))
            time.sleep(0.5)
            refused = _forge(folder, endpoint)
            time.sleep(0.5)
        peer.close()
        assert seen["commands"] > 0 and seen["states"] > 0, seen  # the watcher works: the test can tell
        assert seen["forged"] == 0 and seen["anonymous_peer"] == 0, seen
        assert refused == {"hold": [], "stack": []}, refused  # neither the simulator nor the controller asked

        env = dict(os.environ, **dict(item.split("=", 1) for item in export.split()))
        status = subprocess.run(
            [sys.executable, "-m", "esb_supervisor", "status"], env=env, capture_output=True, text=True, timeout=60
        )
        assert status.returncode == 0 and "controller" in status.stdout, status.stdout + status.stderr

        assert up.wait(600) == 0, out.text[-4000:]
    finally:
        if up.poll() is None:
            os.killpg(up.pid, signal.SIGINT)
            up.wait(60)
    out.wait_for(r"esb up: reached t=", 5)
    assert "REJECTED" not in out.text and "operator hold" not in out.text, out.text[-4000:]
    assert not folder.exists()  # the credentials are gone with the run
    with LogFile(log) as recorded:  # the recorder, as a client with its own credentials, got everything
        channels = {c.topic for c in recorded.channels}
        forged = [
            m
            for m in recorded.messages([topics.JOINT_STATE.key(), topics.JOINT_COMMAND.key()])
            if FORGED.encode() in m.data
        ]
    for key in (
        topics.JOINT_STATE.key(),
        topics.JOINT_COMMAND.key(),
        topics.TAG_DETECTION.key(),
        topics.service_status_key("supervisor"),
        topics.service_status_key("router"),
    ):
        assert key in channels, (key, sorted(channels))
    assert forged == []


def test_gen_credentials_runs_without_the_esb_packages(tmp_path):
    """docker/gen_credentials.py is run with the host's python3 before any install: the standard library only
    (`-S`: no site-packages, so no esb package is importable)."""
    script = Path(__file__).resolve().parent.parent / "docker" / "gen_credentials.py"
    done = subprocess.run(
        [sys.executable, "-S", str(script), "--dir", str(tmp_path / "secrets")], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "secrets" / "router" / "zenoh.json5").is_file()
