"""`esb up`: the service table, process-group stop escalation, death reports, and the whole system."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from supervisor_support import free_port, up_options

from esb_config.models import System
from esb_config.resolve import resolve
from esb_runtime import topics
from esb_runtime.session import LOSSLESS_LEASE_MS, LOSSLESS_WAIT_US, SessionConfig
from esb_supervisor import launcher, router
from esb_tools.logs.read import LogFile

CONFIG = Path("/run/esb/system.json")


OPTS = up_options()


def test_a_lockstep_run_never_gives_a_link_up_for_a_slow_reader():
    """On a starved machine a recorder's full receive channel stopped its Zenoh thread reading the link; the 1 s
    lease then closed the link and whole seconds of states were missing from the recording. Every session of a
    lockstep run (the router's too) gets a lease and a blocked-queue wait long enough to wait for the reader."""
    for lockstep in (True, False):
        system = up_options({"run.lockstep": lockstep}).system
        for config in (
            SessionConfig.from_network(system.network, lockstep=system.run.lockstep),
            router.router_config(None, None, system),
        ):
            conf = config.to_zenoh()
            lease = json.loads(conf.get_json("transport/link/tx/lease"))
            wait = json.loads(conf.get_json("transport/link/tx/queue/congestion_control/block/wait_before_close"))
            if lockstep:
                assert (lease, wait) == (LOSSLESS_LEASE_MS, LOSSLESS_WAIT_US)
            else:  # real time: a frozen peer is noticed within a second; Zenoh's own 5 s wait
                assert lease == 1000 and wait < LOSSLESS_WAIT_US
    assert launcher.supervisor_session_config(OPTS).lossless


def test_service_table():
    """Every service gets the run's system file and its robot, nothing else; the router listens where the
    others connect, the recorder attaches the scenario."""
    commands = launcher.service_commands(OPTS)
    assert list(commands) == ["router", "simulator", "vision", "controller"]  # no log: no recorder
    for command in commands.values():
        assert command[:2] == [sys.executable, "-m"] and command[command.index("--robot") + 1] == "r2"
        assert command[command.index("--config") + 1] == str(CONFIG)
    for name in ("simulator", "vision", "controller"):
        assert commands[name][3:] == ["--config", str(CONFIG), "--robot", "r2"], name
    assert commands["router"][-2:] == ["--listen", "tcp/127.0.0.1:17000"]
    logged = launcher.service_commands(up_options({"run.lockstep": False}, log=Path("x.mcap")))
    assert list(logged)[:2] == ["router", "recorder"]
    assert logged["recorder"][logged["recorder"].index("--log") + 1] == "x.mcap"
    assert logged["recorder"][logged["recorder"].index("--attach") + 1] == str(OPTS.scenario)
    env = launcher.service_env()
    assert env[launcher.PARENT_ENV] == str(os.getpid()) and "ESB_CONFIG" not in env


def test_the_services_read_what_esb_up_resolved(tmp_path, monkeypatch):
    """The settings `esb up` used to pass as flags now reach each service through the system file: lockstep,
    the camera (off: the true tag, the simulator as tag source), the mode at both ends, the rt priorities."""
    from esb_controller.config import ControllerServiceConfig
    from esb_simulator.service import SimulatorConfig
    from esb_vision.config import VisionConfig

    monkeypatch.delenv("ESB_CONFIG", raising=False)
    monkeypatch.delenv("ESB_ZENOH_CONFIG", raising=False)
    path = tmp_path / "system.json"
    cases = [
        ({}, dict(lockstep=True, true_tag=False, tag_source="vision", mode="velocity", rt=0)),
        (
            {"run.lockstep": False, "run.rt_priority": 50, "robots.0.camera.enabled": False, "robots.0.mode": "torque"},
            dict(lockstep=False, true_tag=True, tag_source="simulator", mode="torque", rt=50),
        ),
    ]
    for changes, want in cases:
        opts = up_options(changes)
        path.write_text(launcher.to_json(opts.system))
        argv = launcher.service_commands(dataclasses.replace(opts, config=path))["simulator"][3:]
        sim, ctl, vis = (c.from_args(argv) for c in (SimulatorConfig, ControllerServiceConfig, VisionConfig))
        assert sim.robot == ctl.robot == vis.robot == "r2"
        assert sim.lockstep == ctl.lockstep == vis.lockstep == want["lockstep"]
        assert sim.true_tag == want["true_tag"] and ctl.tag_source == want["tag_source"]
        assert sim.mode.value == ctl.mode.value == want["mode"]
        assert ctl.rt_priority == want["rt"] and sim.rt_priority == (want["rt"] + 1 if want["rt"] else 0)
        assert ctl.safety_file == Path(str(opts.robot_section.scenario))  # the hard limits, fixed at start-up
        for config in (sim, ctl, vis):
            assert config.session.connect == ["tcp/127.0.0.1:17000"]
            assert config.session.mode == ("client" if want["lockstep"] else "peer")
            assert config.session.lossless == want["lockstep"]
    hqp = up_options({"robots.0.controller.kind": "hqp"})
    path.write_text(launcher.to_json(hqp.system))
    assert ControllerServiceConfig.from_args(["--config", str(path), "--robot", "r2"]).controller == "hqp"


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--mode", "bogus"], "invalid choice: 'bogus'"),
        (["--rt-priority", "120"], "--rt-priority"),
    ],
)
def test_an_unknown_mode_is_refused_before_anything_starts(args, expected):
    result = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "up", "--dry-run", *args], capture_output=True, text=True
    )
    assert result.returncode != 0 and expected in result.stderr, result.stderr


def test_a_bad_system_file_is_refused_one_line_per_problem(tmp_path):
    path = tmp_path / "system.yaml"
    path.write_text("robots:\n  - mode: position\n    controller: {weights: {kappa: -5}}\n")
    result = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "up", "--dry-run", "-f", str(path)], capture_output=True, text=True
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert sorted(result.stderr.splitlines()[1:]) == [
        f"{path}: robots[0].controller.weights.kappa: must be > 1, got -5",
        f"{path}: robots[0].mode: must be one of 'velocity' or 'torque', got 'position'",
    ]


def test_flags_override_the_files_fields(tmp_path):
    path = tmp_path / "system.yaml"
    path.write_text("robots:\n  - {model: panda, mode: torque}\nrun: {on_failure: stop}\n")
    parser = launcher_parser()
    system = launcher.system_of(parser.parse_args(["-f", str(path), "--lockstep", "--no-camera"]))
    (robot,) = system.robots
    assert (robot.name, robot.model, robot.scenario, robot.mode) == ("panda", "panda", "paper_panda", "torque")
    assert system.run.lockstep and system.run.rt_priority == 0 and system.run.on_failure == "stop"
    assert not robot.camera.enabled and robot.controller.tag_source == "simulator"
    other = launcher.system_of(parser.parse_args(["-f", str(path), "--model", "ur5", "--mode", "velocity"]))
    assert (other.robots[0].name, other.robots[0].scenario, other.robots[0].mode) == ("ur5", "paper_ur5", "velocity")
    assert launcher.system_of(parser.parse_args([])) == resolve(System())  # no file, no flag: today's default


def test_a_scenario_name_plays_the_variant_for_the_arm_that_runs(tmp_path):
    """--scenario obstacle is obstacle.yaml on the iiwa 7 and obstacle_ur5.yaml on the UR5 (given by --model or
    by the system file), as the default scenario is per arm; a name without a variant, or a path, is as given."""
    parser = launcher_parser()
    scenario_of = lambda *argv: launcher.system_of(parser.parse_args(list(argv))).robots[0]  # noqa: E731
    assert (scenario_of("--scenario", "obstacle").scenario, scenario_of("--scenario", "obstacle").model) == (
        "obstacle",
        "iiwa7",
    )
    assert scenario_of("--model", "ur5", "--scenario", "obstacle").scenario == "obstacle_ur5"
    assert scenario_of("--model", "fr3", "--scenario", "obstacle_moving").scenario == "obstacle_moving_fr3"
    assert scenario_of("--model", "ur5", "--scenario", "paper").scenario == "paper_ur5"
    path = tmp_path / "system.yaml"
    path.write_text("robots:\n  - {model: xarm7}\n")
    robot = scenario_of("-f", str(path), "--scenario", "obstacle")
    assert (robot.model, robot.scenario) == ("xarm7", "obstacle_xarm7")
    assert scenario_of("--model", "ur5", "--scenario", "paper_short").scenario == "paper_short"  # no variant


def launcher_parser():
    from esb_supervisor.cli import build_parser

    parser = build_parser()
    return _Sub(parser)


class _Sub:
    """parse_args of `esb up ARGS`."""

    def __init__(self, parser):
        self.parser = parser

    def parse_args(self, argv):
        return self.parser.parse_args(["up", *argv])


def test_a_dead_service_is_reported_with_its_last_output():
    service = launcher.ServiceProcess(
        "boom", [sys.executable, "-c", "print('loading'); print('bad model'); raise SystemExit(3)"]
    )
    service.start(launcher.service_env())
    service.popen.wait(10)
    time.sleep(0.2)  # let the output pump read the last lines
    assert service.died()
    with pytest.raises(launcher.ServiceDiedError):
        launcher._check([service])
    report = service.death_report()
    assert report.startswith("boom exited with code 3") and report.endswith("  loading\n  bad model")


def test_stop_escalates_to_sigterm_for_the_whole_group(monkeypatch):
    monkeypatch.setattr(launcher, "STOP_STEPS", ((signal.SIGINT, 1.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 2.0)))
    # A service that ignores SIGINT and has a child process of its own.
    code = (
        "import signal, subprocess, sys, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
        "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); "
        "print(child.pid, flush=True); time.sleep(60)"
    )
    service = launcher.ServiceProcess("stubborn", [sys.executable, "-c", code])
    service.start(launcher.service_env())
    deadline = time.monotonic() + 10
    while not service.tail and time.monotonic() < deadline:
        time.sleep(0.05)
    child_pid = int(service.tail[0])
    service.stop()
    assert service.popen.returncode == -signal.SIGTERM
    assert not service.died()  # stopped on purpose
    time.sleep(0.2)
    gone = subprocess.run(["ps", "-o", "stat=", "-p", str(child_pid)], capture_output=True, text=True)
    assert gone.stdout.strip() in ("", "Z")  # the group's child got the signal too


SYSTEM_READY = all(importlib.util.find_spec(f"{m}.__main__") for m in ("esb_simulator", "esb_vision", "esb_controller"))


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.skipif(not SYSTEM_READY, reason="simulator, vision and controller services are not all built yet")
def test_up_lockstep_short_scenario_runs_to_the_end():
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "esb_supervisor",
            "up",
            "--lockstep",
            "--scenario",
            "paper_short.yaml",
            "--until",
            "3",
            "--no-log",
            "--connect",
            f"tcp/127.0.0.1:{free_port()}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "esb up: alive: controller, router, simulator, vision" in result.stdout
    assert "stack 'p1 < v': applied" in result.stdout
    assert "esb up: reached t=" in result.stdout


@pytest.mark.integration
@pytest.mark.slow
def test_the_hard_limits_cannot_be_removed_from_a_running_system():
    """Before, `esb task remove joint_limits` exited 0 and the robot ran without its joint limits."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    up = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "esb_supervisor",
            "up",
            "--lockstep",
            "--no-camera",  # the limits are the subject, not vision
            "--scenario",
            "paper_short",
            "--until",
            "1000",
            "--no-log",
            "--connect",
            endpoint,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        assert up.stdout is not None
        for line in up.stdout:
            if "stack 'empty': applied" in line:
                break
        else:
            raise AssertionError(f"esb up ended before its services were alive (code {up.wait()})")
        esb = [sys.executable, "-m", "esb_supervisor"]
        removed = subprocess.run(
            [*esb, "task", "remove", "joint_limits", "--connect", endpoint], capture_output=True, text=True, timeout=60
        )
        assert removed.returncode != 0 and "hard limits" in removed.stderr, removed.stdout + removed.stderr
        listed = subprocess.run(
            [*esb, "task", "list", "--connect", endpoint], capture_output=True, text=True, timeout=60
        )
        assert "joint_limits" in listed.stdout, listed.stdout + listed.stderr
    finally:
        os.killpg(up.pid, signal.SIGINT)
        up.wait(60)


def _children(pid: int) -> list[int]:
    """Processes whose parent is pid (from /proc: Linux)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _start_up(log: Path) -> tuple[subprocess.Popen, list[int]]:
    up = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "esb_supervisor",
            "up",
            "--lockstep",
            "--scenario",
            "paper_short",
            "--until",
            "1000",
            "--log",
            str(log),
            "--connect",
            f"tcp/127.0.0.1:{free_port()}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    for line in up.stdout:
        if "stack 'empty': applied" in line:  # every service up, tasks installed, the scenario playing
            break
    else:
        raise AssertionError(f"esb up ended before its services were alive (code {up.wait()})")
    services = _children(up.pid)
    assert len(services) == 5, services  # router, simulator, vision, controller, recorder
    return up, services


@pytest.mark.integration
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGHUP], ids=["killed", "terminal-closed"])
def test_no_service_outlives_esb_up(sig, tmp_path):
    log = tmp_path / "run.mcap"
    up, services = _start_up(log)
    try:
        os.kill(up.pid, sig)  # SIGKILL: no chance to stop them; SIGHUP: it stops them itself
        up.wait(60)
        deadline = time.monotonic() + 20
        while any(_alive(p) for p in services) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = [Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ") for p in services if _alive(p)]
        assert not left, f"still running after esb up ended: {left}"
        with LogFile(log) as recorded:  # raises unless the recorder finished the file (summary written)
            assert topics.JOINT_STATE.key() in {c.topic for c in recorded.channels}
    finally:
        for pid in services:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_up_refuses_a_router_endpoint_already_in_use():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "esb_supervisor",
                "up",
                "--lockstep",
                "--until",
                "1",
                "--no-log",
                "--connect",
                f"tcp/127.0.0.1:{port}",
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert result.returncode != 0
    assert f"tcp/127.0.0.1:{port} is in use" in result.stderr and "--connect" in result.stderr, result.stderr
    assert "alive" not in result.stdout  # refused before anything started
