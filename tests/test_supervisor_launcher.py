"""`esb up`: the service table, process-group stop escalation, death reports, and the whole system."""

from __future__ import annotations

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
from supervisor_support import free_port

from esb_runtime import topics
from esb_runtime.session import LOSSLESS_ENV, LOSSLESS_LEASE_MS, LOSSLESS_WAIT_US, SessionConfig
from esb_supervisor import launcher, router, scenario
from esb_supervisor.logs.read import LogFile

OPTS = launcher.UpOptions(
    robot="r2",
    router="tcp/127.0.0.1:17000",
    lockstep=True,
    until=3.0,
    log=None,
    foxglove=False,
    scenario=scenario.DEFAULT_SCENARIO,
)


def test_a_lockstep_run_never_gives_a_link_up_for_a_slow_reader(monkeypatch):
    """On a starved machine a recorder's full receive channel stopped its Zenoh thread reading the link; the 1 s
    lease then closed the link and whole seconds of states were missing from the recording. Every session of a
    lockstep run (the router's too) gets a lease and a blocked-queue wait long enough to wait for the reader."""
    lockstep = launcher.service_env(OPTS)
    realtime = launcher.service_env(launcher.UpOptions(**{**OPTS.__dict__, "lockstep": False}))
    assert lockstep[LOSSLESS_ENV] == "1" and LOSSLESS_ENV not in realtime
    for env, lossless in ((lockstep, True), (realtime, False)):
        monkeypatch.setattr(os, "environ", env)
        for config in (SessionConfig.from_env(), router.router_config(None, None)):
            conf = config.to_zenoh()
            lease = json.loads(conf.get_json("transport/link/tx/lease"))
            wait = json.loads(conf.get_json("transport/link/tx/queue/congestion_control/block/wait_before_close"))
            if lossless:
                assert (lease, wait) == (LOSSLESS_LEASE_MS, LOSSLESS_WAIT_US)
            else:  # real time: a frozen peer is noticed within a second; Zenoh's own 5 s wait
                assert lease == 1000 and wait < LOSSLESS_WAIT_US
    assert launcher.supervisor_session_config(OPTS).lossless


def test_service_table():
    commands = launcher.service_commands(OPTS)
    assert list(commands) == ["router", "simulator", "vision", "controller"]  # no log: no recorder
    for command in commands.values():
        assert command[:2] == [sys.executable, "-m"] and command[command.index("--robot") + 1] == "r2"
    assert "--lockstep" in commands["simulator"] and "--lockstep" in commands["controller"]
    # the scenario's safety section is the controller's start-up configuration, fixed for the run
    assert commands["controller"][commands["controller"].index("--safety") + 1] == str(OPTS.scenario)
    assert commands["router"][-2:] == ["--listen", "tcp/127.0.0.1:17000"]
    assert commands["controller"][commands["controller"].index("--controller") + 1] == "esb"  # the default
    hqp = launcher.service_commands(launcher.UpOptions(**{**OPTS.__dict__, "controller": "hqp"}))
    assert hqp["controller"][hqp["controller"].index("--controller") + 1] == "hqp"

    logged = launcher.service_commands(
        launcher.UpOptions(**{**OPTS.__dict__, "log": Path("x.mcap"), "lockstep": False})
    )
    assert list(logged)[:2] == ["router", "recorder"]
    assert logged["recorder"][logged["recorder"].index("--log") + 1] == "x.mcap"
    assert "--lockstep" not in logged["simulator"]
    # Lockstep needs no deadline: normal scheduling; realtime runs put the simulator above the controller.
    assert commands["controller"][-2:] == commands["simulator"][-2:] == ["--rt-priority", "0"]
    realtime_run = launcher.service_commands(
        launcher.UpOptions(**{**OPTS.__dict__, "lockstep": False, "rt_priority": 50})
    )
    assert realtime_run["controller"][-2:] == ["--rt-priority", "50"]
    assert realtime_run["simulator"][-2:] == ["--rt-priority", "51"]
    assert "--rt-priority" not in realtime_run["vision"]
    env = launcher.service_env(OPTS)
    assert env["ESB_ZENOH_CONNECT"] == "tcp/127.0.0.1:17000" and "ESB_ZENOH_LISTEN" not in env


def test_lockstep_vision_and_no_camera_command_lines():
    commands = launcher.service_commands(OPTS)
    assert "--lockstep" in commands["vision"]  # every frame, in order: the controller waits for each detection
    assert "--true-tag" not in commands["simulator"] and "--tag-source" not in commands["controller"]
    blind = launcher.service_commands(launcher.UpOptions(**{**OPTS.__dict__, "camera": False}))
    assert list(blind) == ["router", "simulator", "controller"]  # no vision without a camera
    assert "--true-tag" in blind["simulator"]
    assert blind["controller"][blind["controller"].index("--tag-source") + 1] == "simulator"


def test_the_mode_goes_to_both_ends_of_the_joint_interface_and_lockstep_sessions_are_clients():
    for mode in ("velocity", "torque"):
        commands = launcher.service_commands(launcher.UpOptions(**{**OPTS.__dict__, "mode": mode}))
        for name in ("simulator", "controller"):
            assert commands[name][commands[name].index("--mode") + 1] == mode, name
    assert launcher.service_env(OPTS)["ESB_ZENOH_MODE"] == "client"  # lockstep: every sample via the router
    assert launcher.supervisor_session_config(OPTS).mode == "client"
    realtime_env = launcher.service_env(launcher.UpOptions(**{**OPTS.__dict__, "lockstep": False}))
    assert realtime_env.get("ESB_ZENOH_MODE", "peer") == os.environ.get("ESB_ZENOH_MODE", "peer")


@pytest.mark.parametrize(
    "args, env, expected",
    [
        (["--mode", "bogus"], {}, "invalid choice: 'bogus'"),
        ([], {"ESB_MODE": "bogus"}, "ESB_MODE='bogus': unknown mode 'bogus': use one of velocity, torque"),
    ],
)
def test_an_unknown_mode_is_refused_before_anything_starts(args, env, expected):
    result = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "up", "--dry-run", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
    )
    assert result.returncode != 0 and expected in result.stderr, result.stderr


def test_a_dead_service_is_reported_with_its_last_output():
    service = launcher.ServiceProcess(
        "boom", [sys.executable, "-c", "print('loading'); print('bad model'); raise SystemExit(3)"]
    )
    service.start(launcher.service_env(OPTS))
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
    service.start(launcher.service_env(OPTS))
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
