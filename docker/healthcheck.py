"""Container health check, and the wait for other services: liveliness tokens seen through the router.

    python /opt/esb-docker/healthcheck.py SERVICE                  exit 0 when SERVICE's token is visible
    python /opt/esb-docker/healthcheck.py --wait S1,S2 -- CMD...   run CMD once all of S1, S2 are alive
    ... --wait S1 --first-start S3 -- CMD...                       and S3 too, at the container's first start
    python /opt/esb-docker/healthcheck.py --robot NAME ...         any of these for the robot NAME of a fleet

Robot and endpoints from the system file ($ESB_CONFIG), credentials from $ESB_ZENOH_CONFIG, like the
service itself. For the router, whose config is a router's (a second session would try to listen on its
port), a TCP connect to its port suffices. Run as root (the containers start as root: docker/entrypoint.py),
it first becomes ESB_UID:ESB_GID, the owner of the credentials. The wait is what orders the start (the
simulator after the controller, the scenario after everyone) instead of compose's health conditions, so
that `docker compose up` goes on to show every service's output, a failing one's reason included.

--first-start names what only the container's first start waits for: the simulator waits for the scenario
player's token (alive/scenario: the tasks and the whole timeline installed, so that a lockstep run is the same
every time), but a simulator compose restarts later must not wait for a player that has finished. A restart
is the same container, whose files remain: FIRST_START_DONE marks that the first start has happened.
"""

import json
import os
import socket
import sys
import time

TIMEOUT_S = 2.0
ROUTER_PORT = 7447
WAIT_REPORT_S = 15.0  # [s] between two "waiting for" lines
FIRST_START_DONE = "/tmp/esb-first-start-done"  # in the container's own file system: kept across its restarts
# The probe's robot and router, resolved from the system file once per container: reading it takes the
# configuration's models (pydantic), half a second of CPU per Python start, and with a probe every 5 s in each
# of a fleet's 10 containers the probes took most of this 2-core machine (docs/fleet.md, Docker).
TARGET_CACHE = "/tmp/esb-health-target.json"


def _become_service_user() -> None:
    if os.geteuid() == 0:
        os.setgroups([])
        os.setgid(int(os.environ.get("ESB_GID", "1000")))
        os.setuid(int(os.environ.get("ESB_UID", "1000")))


def _token(service: str, robot: str) -> str:
    return f"esb/{robot}/alive/{service}"  # esb_runtime.topics.liveliness_key, without importing the contract


def _alive(session, robot: str, services: list[str]) -> set[str]:
    found = set()
    for service in services:
        replies = session.liveliness().get(_token(service, robot), timeout=TIMEOUT_S)
        if any(reply.ok is not None for reply in replies):
            found.add(service)
    return found


ROBOT: str | None = None  # --robot: the robot of a system of several (docker-compose.fleet.yml)


def _system():
    from esb_config.service import settings_named

    return settings_named(None, ROBOT)  # $ESB_CONFIG's system, as the service's


def _session(found):
    from esb_runtime.session import SessionConfig, open_session

    return open_session(SessionConfig.from_network(found.system.network))


def _target() -> tuple[str, str]:
    """(robot, router endpoint) of the probe: TARGET_CACHE's, else the system file's (then cached)."""
    asked = ROBOT or ""
    try:
        with open(TARGET_CACHE) as f:
            cached = json.load(f)
        if cached["asked"] == asked:
            return cached["robot"], cached["router"]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    found = _system()
    robot, router = str(found.robot.name), found.system.network.router
    try:
        with open(TARGET_CACHE, "w") as f:
            json.dump({"asked": asked, "robot": robot, "router": router}, f)
    except OSError:
        pass  # only slower next time
    return robot, router


def _probe_session(router: str):
    """A client of the router with this service's credentials ($ESB_ZENOH_CONFIG), opened without the esb
    packages' session layer (which imports the configuration's models)."""
    import zenoh

    path = os.environ.get("ESB_ZENOH_CONFIG")
    conf = zenoh.Config.from_file(path) if path else zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([router]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def wait(services: list[str], command: list[str], first_start: list[str] = ()) -> None:
    if first_start and not os.path.exists(FIRST_START_DONE):
        services = [*services, *first_start]
    found = _system()
    robot = str(found.robot.name)
    reported = time.monotonic()
    with _session(found) as session:
        while missing := [s for s in services if s not in _alive(session, robot, services)]:
            if time.monotonic() - reported >= WAIT_REPORT_S:
                print(f"waiting for {', '.join(missing)} (not alive yet)", file=sys.stderr, flush=True)
                reported = time.monotonic()
            time.sleep(0.5)
    if first_start:  # only a container with --first-start has a first start to mark
        with open(FIRST_START_DONE, "w"):
            pass
    os.execvp(command[0], command)


def main() -> int:
    global ROBOT
    _become_service_user()
    if sys.argv[1:2] == ["--robot"]:
        ROBOT = sys.argv[2]
        del sys.argv[1:3]
    if sys.argv[1:2] == ["--wait"]:
        rest = sys.argv[3:]
        first_start: list[str] = []
        if rest[:1] == ["--first-start"]:
            first_start, rest = rest[1].split(","), rest[2:]
        wait(sys.argv[2].split(","), rest[1:] if rest[:1] == ["--"] else rest, first_start)
    service = sys.argv[1]
    if service == "router":
        with socket.create_connection(("127.0.0.1", ROUTER_PORT), timeout=TIMEOUT_S):
            return 0
    robot, router = _target()
    with _probe_session(router) as session:
        alive = bool(_alive(session, robot, [service]))
    print(f"{service}: {'alive' if alive else 'no liveliness token on ' + _token(service, robot)}")
    return 0 if alive else 1


if __name__ == "__main__":
    sys.exit(main())
