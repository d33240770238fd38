"""docker-compose.fleet.yml against docker/fleet.yaml, without Docker: the compose file places each container
on a host, the system file says where each robot's services run; the two must agree (a controller in the wrong
namespace would reach the wrong router), and the routers' star must be centred on the system's hub."""

from __future__ import annotations

from pathlib import Path

import yaml

from esb_config.load import load

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = yaml.safe_load((ROOT / "docker-compose.fleet.yml").read_text())["services"]
SYSTEM = load(ROOT / "docker" / "fleet.yaml")


def host_of(service: str) -> str:
    return COMPOSE[service]["network_mode"].removeprefix("service:host-")


def test_every_robots_services_run_on_the_hosts_the_system_file_names():
    for robot in SYSTEM.robots:
        assert host_of(f"{robot.name}-simulator") == robot.host
        assert host_of(f"{robot.name}-recorder") == robot.host
        assert host_of(f"{robot.name}-controller") == (robot.controller_host or robot.host)
        assert host_of(f"{robot.name}-supervisor") == SYSTEM.hosts[0].name  # the operator's
        for part in ("simulator", "recorder", "controller"):
            command = COMPOSE[f"{robot.name}-{part}"]["command"]
            last = len(command) - 1 - command[::-1].index("--robot")  # the service's own (after a health wait's)
            assert command[last + 1] == robot.name, command
            assert f"/{part}.{robot.name}:/etc/esb/zenoh:ro" in " ".join(COMPOSE[f"{robot.name}-{part}"]["volumes"])
        assert f"esb/{robot.name}/**" in COMPOSE[f"{robot.name}-recorder"]["command"]


def test_the_routers_are_a_star_around_the_systems_hub():
    hub = SYSTEM.hub()
    assert set(COMPOSE[f"host-{hub}"]["networks"]) == {h.name for h in SYSTEM.hosts}
    for host in SYSTEM.hosts:
        router = COMPOSE[f"router-{host.name}"]
        assert host_of(f"router-{host.name}") == host.name
        if host.name == hub:
            assert "ws/0.0.0.0:7448" in router["command"] and "--connect" not in router["command"]
        else:
            assert COMPOSE[f"host-{host.name}"]["networks"] == [host.name]
            assert router["command"][-2:] == ["--connect", f"ws/host-{hub}:7448"]
