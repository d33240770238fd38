"""`esb up`: the service table, process-group stop escalation, death reports, and the whole system."""

from __future__ import annotations

import importlib.util
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from supervisor_support import free_port

from esb_supervisor import launcher, scenario

OPTS = launcher.UpOptions(robot="r2", router="tcp/127.0.0.1:17000", lockstep=True, until=3.0, log=None,
                          foxglove=False, scenario=scenario.DEFAULT_SCENARIO)


def test_service_table():
    commands = launcher.service_commands(OPTS)
    assert list(commands) == ["router", "simulator", "vision", "controller"]  # no log: no recorder
    for command in commands.values():
        assert command[:2] == [sys.executable, "-m"] and command[command.index("--robot") + 1] == "r2"
    assert "--lockstep" in commands["simulator"] and "--lockstep" in commands["controller"]
    assert commands["router"][-2:] == ["--listen", "tcp/127.0.0.1:17000"]

    logged = launcher.service_commands(launcher.UpOptions(**{**OPTS.__dict__, "log": Path("x.mcap"),
                                                             "lockstep": False}))
    assert list(logged)[:2] == ["router", "recorder"]
    assert logged["recorder"][logged["recorder"].index("--log") + 1] == "x.mcap"
    assert "--lockstep" not in logged["simulator"]
    # Lockstep needs no deadline: normal scheduling; realtime runs put the simulator above the controller.
    assert commands["controller"][-2:] == commands["simulator"][-2:] == ["--rt-priority", "0"]
    realtime_run = launcher.service_commands(launcher.UpOptions(**{**OPTS.__dict__, "lockstep": False,
                                                                   "rt_priority": 50}))
    assert realtime_run["controller"][-2:] == ["--rt-priority", "50"]
    assert realtime_run["simulator"][-2:] == ["--rt-priority", "51"]
    assert "--rt-priority" not in realtime_run["vision"]
    env = launcher.service_env(OPTS)
    assert env["ESB_ZENOH_CONNECT"] == "tcp/127.0.0.1:17000" and "ESB_ZENOH_LISTEN" not in env


def test_a_dead_service_is_reported_with_its_last_output():
    service = launcher.ServiceProcess("boom", [sys.executable, "-c", "print('loading'); print('bad model'); "
                                                                     "raise SystemExit(3)"])
    service.start(launcher.service_env(OPTS))
    service.popen.wait(10)
    time.sleep(0.2)  # let the output pump read the last lines
    assert service.died()
    with pytest.raises(launcher.ServiceDiedError):
        launcher._check([service])
    report = service.death_report()
    assert report.startswith("boom exited with code 3") and report.endswith("  loading\n  bad model")


def test_stop_escalates_to_sigterm_for_the_whole_group(monkeypatch):
    monkeypatch.setattr(launcher, "STOP_STEPS", ((signal.SIGINT, 1.0), (signal.SIGTERM, 3.0),
                                                 (signal.SIGKILL, 2.0)))
    # A service that ignores SIGINT and has a child process of its own.
    code = ("import signal, subprocess, sys, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); "
            "print(child.pid, flush=True); time.sleep(60)")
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


SYSTEM_READY = all(importlib.util.find_spec(f"{m}.__main__") for m in ("esb_simulator", "esb_vision",
                                                                      "esb_controller"))


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.skipif(not SYSTEM_READY, reason="simulator, vision and controller services are not all built yet")
def test_up_lockstep_short_scenario_runs_to_the_end():
    result = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "up", "--lockstep", "--scenario", "paper_short.yaml",
         "--until", "3", "--no-log", "--connect", f"tcp/127.0.0.1:{free_port()}"],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "esb up: alive: controller, router, simulator, vision" in result.stdout
    assert "stack 'p1 < v': applied" in result.stdout
    assert "esb up: reached t=" in result.stdout
