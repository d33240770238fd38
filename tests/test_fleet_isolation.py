"""Each robot's keys its own (esb_supervisor.secure with robots): a router enforcing a fleet's access rules, and
another robot's credentials trying every key of a robot (esb_supervisor.isolation): 0 obeyed, while the robot's
own services' puts all get through (the control). Real Zenoh sessions, no system running."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from fleet_support import Up, robot_holds, three_hosts_system
from supervisor_support import free_port

from esb_supervisor import isolation, secure

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parent.parent


def test_fleet_credentials_are_per_service_and_robot(tmp_path):
    secure.generate(tmp_path, listen="tcp/127.0.0.1:1", config_dir=None, robots=("left", "right"))
    users = [line.split(":")[0] for line in (tmp_path / "router" / "dictionary.txt").read_text().splitlines()]
    assert "supervisor" in users and "controller.left" in users and "controller.right" in users
    assert "controller" not in users  # no user with every robot's rights but the supervisor
    acl = secure.load(tmp_path / "router" / "zenoh.json5")["access_control"]
    rules = {r["id"]: r for r in acl["rules"]}
    scoped = [p for p in acl["policies"] if "." in p["id"]]
    assert len(scoped) == 2 * 4  # simulator, vision, controller, recorder of each robot
    for policy in scoped:  # a robot's service: every key of its rules is its robot's
        robot = policy["id"].split(".", 1)[1]
        keys = [k for rid in policy["rules"] for k in rules[rid]["key_exprs"]]
        assert keys and all(k.startswith(f"esb/{robot}/") for k in keys), policy
    # One robot: the service names as before, each rule on that robot's keys only.
    one = tmp_path / "one"
    secure.generate(one, listen="tcp/127.0.0.1:1", config_dir=None, robots=("iiwa",))
    assert (one / "vision" / "zenoh.json5").exists()
    rules = secure.load(one / "router" / "zenoh.json5")["access_control"]["rules"]
    assert {k for r in rules if r["id"].startswith("vision_") for k in r["key_exprs"]} == {
        "esb/iiwa/vision/tag",
        "esb/iiwa/status/vision",
        "esb/iiwa/camera/image",
        "esb/iiwa/camera/calibration",
        "esb/iiwa/alive/vision",
    }


def test_another_robots_credentials_obey_nothing(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    secure.generate(tmp_path, listen=endpoint, config_dir=None, robots=("left", "right"))
    with zenoh.open(isolation.router_config(tmp_path, endpoint)):
        result = isolation.check(tmp_path, endpoint, victim="left", attacker="right")
    assert result.attempts > 4 * len(isolation.victim_keys("left"))
    assert result.obeyed == []
    # The control: each of left's rightful puts (once per attacker) reached left's side.
    assert result.rightful_attempts > 0 and result.rightful_obeyed == result.rightful_attempts


def test_the_check_catches_rules_on_every_robots_keys(tmp_path):
    """The rules as they were before robots had their own (each service's rights on esb/*/...): the same check
    finds another robot's puts, queries and subscriptions obeyed."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    secure.generate(tmp_path, listen=endpoint, config_dir=None, robots=("left", "right"))
    path = secure.config_path(tmp_path, "router")
    text = path.read_text().replace('"esb/left/', '"esb/*/').replace('"esb/right/', '"esb/*/')
    path.write_text(text)
    with zenoh.open(isolation.router_config(tmp_path, endpoint)):
        result = isolation.check(tmp_path, endpoint, victim="left", attacker="right")
    kinds = {line.split()[0] for line in result.obeyed}
    assert {"put", "token"} <= kinds, result.obeyed[:10]  # (queries were the supervisor's alone already)
    assert any("received the victim's esb/left/joint_command" in line for line in result.obeyed)


def test_hosts_routers_authenticate_to_each_other_and_the_rules_hold_across_them(tmp_path):
    """Three hosts' routers (router-<host>, each with its own user and password, the star around cell, linked over
    WebSocket): the left robot's services on brain's router, the supervisor on ops', the right robot's credentials
    on cell's. The rightful puts cross two links (brain -> cell -> ops); the right robot's attempts are refused at
    cell."""
    ports = {h: free_port() for h in ("ops", "cell", "brain")}
    at = {h: f"tcp/127.0.0.1:{p}" for h, p in ports.items()}
    link = f"ws/127.0.0.1:{free_port()}"  # the hub's for the other routers (secure.ROUTER_LINK_PROTOCOL)
    routers = [f"router-{h}" for h in ports]
    secure.generate(
        tmp_path, listen=at["cell"], config_dir=None, robots=("left", "right"), routers=routers, hub="router-cell"
    )
    users = [line.split(":")[0] for line in (tmp_path / "router" / "dictionary.txt").read_text().splitlines()]
    assert set(routers) <= set(users)
    brain = secure.load(tmp_path / "router-brain" / "zenoh.json5")
    own = brain["transport"]["auth"]["usrpwd"]
    assert own["user"] == "router-brain" and own["password"] and own["dictionary_file"]
    hub = secure.load(tmp_path / "router-cell" / "zenoh.json5")["access_control"]
    assert {"id": "hub", "link_protocols": ["ws"]} in brain["access_control"]["subjects"]
    assert all(s["id"] != "hub" for s in hub["subjects"])  # the hub trusts the other routers by their users only
    with (
        zenoh.open(isolation.router_config(tmp_path, [at["cell"], link], "router-cell")),
        zenoh.open(isolation.router_config(tmp_path, at["ops"], "router-ops", connect=link)),
        zenoh.open(isolation.router_config(tmp_path, at["brain"], "router-brain", connect=link)),
    ):
        time.sleep(1.0)  # the routers' links
        result = isolation.check(
            tmp_path,
            at["cell"],
            victim="left",
            attacker="right",
            victim_endpoint=at["brain"],
            observer_endpoint=at["ops"],
        )
    assert result.obeyed == []
    assert result.rightful_attempts > 0 and result.rightful_obeyed == result.rightful_attempts


def test_a_router_without_its_password_is_not_let_in(tmp_path):
    """The routers' link is authenticated: a router with a wrong password is refused by the hub's, and nothing it
    puts reaches the hub's clients."""
    hub, other = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    routers = ["router-a", "router-b"]
    secure.generate(tmp_path, listen=hub, config_dir=None, robots=("left", "right"), routers=routers, hub="router-a")
    path = secure.config_path(tmp_path, "router-b")
    conf = secure.load(path)
    conf["transport"]["auth"]["usrpwd"]["password"] = "wrong"
    path.write_text(json.dumps(conf))
    got: list[str] = []
    with (
        zenoh.open(isolation.router_config(tmp_path, hub, "router-a")),
        zenoh.open(isolation.router_config(tmp_path, other, "router-b", connect=hub)) as intruder,
        isolation.client(tmp_path, "supervisor", hub) as supervisor,
    ):
        supervisor.declare_subscriber("esb/**", lambda s: got.append(str(s.key_expr)))
        time.sleep(1.0)
        intruder.put("esb/left/joint_command", b"attack")
        time.sleep(0.5)
        assert list(intruder.info.routers_zid()) == []
    assert got == []


@pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root")
def test_a_secure_system_of_hosts_runs_every_robot(tmp_path):
    """`esb up --secure` on three hosts: each router with its own credentials, linked to the hub's over
    WebSocket, every service with its (service, robot) credentials: both robots run, the left one's commands from
    brain crossing two routers."""
    system = tmp_path / "hosts.yaml"
    system.write_text(three_hosts_system(free_port()))
    up = Up(
        "-f", str(system), "--secure", "--no-camera", "--until", "4", "--log", str(tmp_path / "run.mcap"), cwd=tmp_path
    )
    assert up.wait(300) == 0, up.text[-4000:]
    assert re.search(r"router-cell\] esb router: listening on tcp/\S+, ws/\S+", up.text), up.text[-3000:]
    for name in ("left", "right"):
        robot = robot_holds(tmp_path / f"run.{name}.mcap")
        assert robot.states > 500 and robot.missed_deadlines_percent < 50, (name, robot)


def test_the_fleets_docker_credentials_follow_its_system_file(tmp_path):
    """docker/gen_credentials.py --system docker/fleet.yaml (docker-compose.fleet.yml): a user per (service,
    robot), a folder per router with its own user and the dictionary, the hub's (cell, System.hub) without the
    upstream subject; a missing or wrong file is one line, not a traceback."""
    script = [sys.executable, str(ROOT / "docker" / "gen_credentials.py")]
    out = subprocess.run([*script, "--system", str(ROOT / "docker" / "fleet.yaml"), "--dir", str(tmp_path / "s")],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert out.returncode == 0, out.stderr
    for user in ("controller.left", "simulator.right", "supervisor", "router-ops", "router-cell", "router-brain"):
        assert (tmp_path / "s" / user / "zenoh.json5").exists(), user
    for router in ("router-ops", "router-cell", "router-brain"):
        conf = secure.load(tmp_path / "s" / router / "zenoh.json5")
        assert conf["transport"]["auth"]["usrpwd"]["dictionary_file"] == "/etc/esb/zenoh/dictionary.txt"
        assert (tmp_path / "s" / router / "dictionary.txt").exists()
        upstream = [s for s in conf["access_control"]["subjects"] if s["id"] == "hub"]
        assert bool(upstream) == (router != "router-cell"), router
    missing = subprocess.run([*script, "--system", str(tmp_path / "none.yaml"), "--dir", str(tmp_path / "t")],
                             capture_output=True, text=True, timeout=60)  # fmt: skip
    assert missing.returncode == 1 and "Traceback" not in missing.stderr
    assert missing.stderr.startswith("gen_credentials.py: ") and "none.yaml" in missing.stderr
