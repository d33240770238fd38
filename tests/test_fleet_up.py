"""A fleet under `esb up`: several robots in one system file, each under its own keys, one router, one supervisor;
`--join` onto a running network; `--robot` of every `esb` command with several robots."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from fleet_support import THREE_HOSTS
from supervisor_support import free_port

from esb_runtime import commands
from esb_runtime.commands import CliError
from esb_supervisor import launcher
from esb_supervisor.cli import build_parser
from esb_tools.logs.read import LogFile

FLEET = """\
robots:
  - name: left
    model: iiwa7
  - name: right
    model: ur5
"""


def _args(*words: str) -> argparse.Namespace:
    return build_parser().parse_args(["up", *words])


@pytest.fixture
def fleet_file(tmp_path: Path) -> Path:
    path = tmp_path / "fleet.yaml"
    path.write_text(FLEET)
    return path


def test_each_robot_has_its_services_under_its_own_name_and_the_first_the_router(fleet_file, tmp_path):
    system = launcher.system_of(_args("-f", str(fleet_file), "--no-camera", "--log", str(tmp_path / "run.mcap")))
    runs = launcher.fleet_options(system)
    assert [r.robot for r in runs] == ["left", "right"]
    assert all(not r.camera for r in runs)  # --no-camera is every robot's
    assert [r.robot_section.model for r in runs] == ["iiwa7", "ur5"]
    assert [r.log for r in runs] == [tmp_path / "run.left.mcap", tmp_path / "run.right.mcap"]
    assert {r.config for r in runs} == {tmp_path / "run.system.json"}  # one system file for all
    left, right = (launcher.service_commands(r) for r in runs)
    assert list(left) == ["router", "recorder", "simulator", "controller"]
    assert list(right) == ["recorder", "simulator", "controller"]  # one router per system
    for name, command in right.items():
        assert command[command.index("--robot") + 1] == "right", name
    assert [r.scenario.name for r in runs] == ["paper.yaml", "paper_ur5.yaml"]  # each arm's own


def test_a_joining_system_starts_no_router(fleet_file):
    args = _args("-f", str(fleet_file), "--join", "tcp/127.0.0.1:17999")
    system = launcher.system_of(args)
    assert system.network.router == "tcp/127.0.0.1:17999"
    runs = launcher.fleet_options(system)
    joined = [dataclasses.replace(r, join=True) for r in runs]
    assert "router" not in launcher.service_commands(joined[0])
    with pytest.raises(CliError, match="no router there"):
        launcher.check_router_listening(f"tcp/127.0.0.1:{free_port()}")


@pytest.mark.parametrize(
    "flag", [["--model", "panda"], ["--robot", "x"], ["--scenario", "paper"], ["--mode", "torque"]]
)
def test_one_robots_flag_is_refused_for_a_fleet(fleet_file, flag):
    with pytest.raises(CliError, match=r"the system has 2 robots \(left, right\); set it per robot"):
        launcher.system_of(_args("-f", str(fleet_file), *flag))


def test_two_robots_of_one_name_are_refused(tmp_path):
    path = tmp_path / "twins.yaml"
    path.write_text("robots:\n  - model: iiwa7\n  - model: iiwa7\n")
    with pytest.raises(CliError, match="a second robot of that name"):
        launcher.system_of(_args("-f", str(path)))


def test_the_robot_of_an_esb_command(fleet_file, monkeypatch, tmp_path):
    """With several robots and no --robot: an error naming them; with --robot, that one; with one robot, it."""
    monkeypatch.setenv("ESB_CONFIG", str(fleet_file))
    parser = build_parser()
    args = parser.parse_args(["stack", "show"])
    with pytest.raises(CliError, match=r"the system has 2 robots \(left, right\): give --robot NAME"):
        commands.choose_robot(args)
    args = parser.parse_args(["stack", "show", "--robot", "right"])
    commands.choose_robot(args)
    assert args.robot == "right"
    single = tmp_path / "one.yaml"
    single.write_text("robots:\n  - name: solo\n    model: panda\n")
    args = parser.parse_args(["stack", "show", "--config", str(single)])
    commands.choose_robot(args)
    assert args.robot == "solo"
    result = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "stack", "show"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "ESB_CONFIG": str(fleet_file)},
    )
    assert result.returncode == 2
    assert result.stderr.strip() == "esb: error: the system has 2 robots (left, right): give --robot NAME"


def _up(*words: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "up", *words], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.integration
def test_a_fleet_of_two_arms_runs_each_under_its_own_keys(fleet_file, tmp_path):
    """Lockstep, without cameras: both robots run their scenario's start; each log holds only its robot's keys."""
    log = tmp_path / "run.mcap"
    port = free_port()
    result = _up(
        "-f", str(fleet_file), "--lockstep", "--no-camera", "--until", "0.3", "--log", str(log),
        "--connect", f"tcp/127.0.0.1:{port}",
    )  # fmt: skip
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    for robot in ("left", "right"):
        assert f"esb up: {robot}: alive: " in result.stdout
        assert f"esb up: {robot}: reached t=" in result.stdout
        with LogFile(tmp_path / f"run.{robot}.mcap") as recorded:
            topics = {c.topic for c in recorded.channels}
            assert f"esb/{robot}/joint_state" in topics and f"esb/{robot}/joint_command" in topics
            assert all(t.startswith(f"esb/{robot}/") for t in topics), topics


@pytest.mark.integration
def test_a_second_esb_up_joins_a_running_network_without_disturbing_it(tmp_path):
    """`esb up --join`: a second system's robot runs on the first one's router; a robot name already running
    there is refused; the first system runs to its end untouched."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ("--rt-priority", "0", "--no-camera", "--no-log")  # real time: the first runs while the others start
    first = subprocess.Popen(
        [sys.executable, "-m", "esb_supervisor", "up", *common, "--robot", "a", "--until", "60", "--connect", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        lines: list[str] = []
        assert first.stdout is not None
        for line in first.stdout:  # until its robot runs
            lines.append(line)
            if "esb up: alive: controller, router, simulator" in line:
                break
        twin = _up(*common, "--robot", "a", "--until", "0.2", "--join", endpoint)
        assert twin.returncode == 2
        assert "--join: robot 'a' already runs on that network" in twin.stderr
        joined = _up(*common, "--model", "panda", "--robot", "b", "--until", "0.3", "--join", endpoint)
        assert joined.returncode == 0, joined.stdout[-3000:] + joined.stderr[-3000:]
        assert "esb up: reached t=" in joined.stdout and "[router" not in joined.stdout
        assert first.poll() is None  # still running
        first.send_signal(signal.SIGINT)
        rest, _ = first.communicate(timeout=60)
    finally:
        first.kill()
    out = "".join(lines) + rest
    assert first.returncode == 0, out[-3000:]
    assert "esb up: interrupted; stopping" in out and "restart" not in out and "died" not in out


@pytest.mark.integration
def test_fleet_status_shows_every_robot(fleet_file, tmp_path):
    """`esb fleet status --json` of a running fleet (real time, normal scheduling, no cameras): a row per robot
    with its host, model, mode, stack and cycle figures; the text form a line per robot."""
    fleet_file.write_text(FLEET + f"network:\n  router: tcp/127.0.0.1:{free_port()}\n")
    up = subprocess.Popen(
        [sys.executable, "-m", "esb_supervisor", "up", "-f", str(fleet_file), "--no-camera", "--no-log",
         "--rt-priority", "0", "--until", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        assert up.stdout is not None
        for line in up.stdout:
            if "esb up: right: alive: controller, simulator" in line:
                break
        env = {**os.environ, "ESB_CONFIG": str(fleet_file)}
        run = lambda *w: subprocess.run(  # noqa: E731
            [sys.executable, "-m", "esb_supervisor", "fleet", "status", *w],
            capture_output=True, text=True, timeout=60, env=env,
        )  # fmt: skip
        shown = run("--json")
        text = run()
    finally:
        os.killpg(up.pid, signal.SIGINT)
        up.wait(60)
    assert shown.returncode == 0, shown.stderr
    rows = {r["robot"]: r for r in json.loads(shown.stdout)["robots"]}
    assert set(rows) == {"left", "right"}
    assert (rows["left"]["model"], rows["right"]["model"]) == ("iiwa7", "ur5")
    for row in rows.values():
        assert row["host"] == "local" and row["driver"] == "simulator" and row["mode"] == "velocity"
        assert {"controller", "simulator"} <= set(row["alive"]) and row["stack"] is not None
        assert row["simulator"]["cycles"] > 0 and "holds" in row["simulator"]
    assert text.returncode == 0 and text.stdout.startswith("2 robot(s) on 1 host(s): local"), text.stdout


def test_hosts_need_root_said_in_one_line(tmp_path, monkeypatch):
    path = tmp_path / "hosts.yaml"
    path.write_text(THREE_HOSTS)
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    with pytest.raises(CliError) as error:
        launcher.run_up(_args("-f", str(path), "--no-camera"))
    assert str(error.value) == (
        "the system has 3 hosts (ops, cell, brain): esb up runs each as a network namespace, which needs root "
        "(run it as root, or put every robot on one host)"
    )


def test_each_service_runs_on_its_robots_host_as_a_client_of_its_router(tmp_path):
    path = tmp_path / "hosts.yaml"
    path.write_text(THREE_HOSTS)
    from esb_supervisor.hosts import Hosts

    system = launcher.system_of(_args("-f", str(path), "--no-camera"))
    hosts = Hosts(system, tag=1234)  # not created: names and addresses only
    runs = [dataclasses.replace(o, hosts=hosts) for o in launcher.fleet_options(system)]
    left, right = (launcher.service_commands(r) for r in runs)
    assert list(left)[:3] == ["router-ops", "router-cell", "router-brain"] and "router-ops" not in right
    cell, brain = hosts["cell"], hosts["brain"]
    assert left["router-cell"][:4] == ["ip", "netns", "exec", cell.namespace] and "--connect" not in left["router-cell"]
    # a star around cell, where three of the four loops run (esb_config.models.System.hub)
    assert left["router-brain"][-2:] == ["--connect", f"tcp/{cell.address}:7447"]
    assert left["router-ops"][-2:] == ["--connect", f"tcp/{cell.address}:7447"]
    assert left["controller"][3] == brain.namespace and left["simulator"][3] == cell.namespace
    assert left["controller"][-4:] == ["--connect", f"tcp/{brain.address}:7447", "--session-mode", "client"]
    assert right["controller"][3] == cell.namespace
    assert len({h.address for h in hosts.hosts.values()}) == 3


def test_the_routers_star_is_centred_where_the_most_loops_run(tmp_path):
    def centre(text: str) -> str:
        path = tmp_path / "s.yaml"
        path.write_text(text)
        return launcher.system_of(_args("-f", str(path), "--no-camera")).hub()

    assert centre(THREE_HOSTS) == "cell"
    # two cells, both controllers on the brain: the brain has two loops, each cell one
    two_cells = """\
hosts: [{name: ops}, {name: cell_a}, {name: cell_b}, {name: brain}]
robots:
  - {name: a, model: iiwa7, host: cell_a, controller_host: brain}
  - {name: b, model: panda, host: cell_b, controller_host: brain}
"""
    assert centre(two_cells) == "brain"
    # a tie: the first of hosts[]
    assert (
        centre("hosts: [{name: ops}, {name: cell}]\nrobots:\n  - {name: a, host: cell, controller_host: ops}\n")
        == "ops"
    )


def test_a_controller_host_must_be_a_host(tmp_path):
    path = tmp_path / "hosts.yaml"
    path.write_text(THREE_HOSTS.replace("controller_host: brain", "controller_host: moon"))
    with pytest.raises(CliError, match=r"robots\[0\]\.controller_host: must be one of hosts\[\]\.name"):
        launcher.system_of(_args("-f", str(path)))
