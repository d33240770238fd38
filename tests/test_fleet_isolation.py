"""Each robot's keys its own (esb_supervisor.secure with robots): a router enforcing a fleet's access rules, and
another robot's credentials trying every key of a robot (esb_supervisor.isolation): 0 obeyed, while the robot's
own services' puts all get through (the control). Real Zenoh sessions, no system running."""

from __future__ import annotations

import pytest
import zenoh
from supervisor_support import free_port

from esb_supervisor import isolation, secure

pytestmark = pytest.mark.integration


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
