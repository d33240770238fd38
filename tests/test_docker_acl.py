"""The router's access control (esb_supervisor.secure, written by docker/gen_credentials.py), on real Zenoh
sessions: no Docker needed.

A router with the generated dictionary and ACL, and clients with the generated per-service credentials.
Every identity tries every put, token, subscription and query of the system: exactly the ones the rules
grant get through (each key has one writer; only the controller commands the robot, only the supervisor
changes the stack, only the controller and the supervisor reach the simulator's requests), and a session
without (or with wrong) credentials is refused. The actors open fresh sessions: a session's own subscribers
and queryables get its own puts and queries without the router, which no ACL can see.
"""

from __future__ import annotations

import json
import stat
import sys
import time
from pathlib import Path

import pytest
import zenoh

from esb_runtime import topics
from esb_runtime.session import declare_publisher
from esb_supervisor import secure

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "docker"))
import gen_credentials

pytestmark = pytest.mark.integration

PORT = 17653
ENDPOINT = f"tcp/127.0.0.1:{PORT}"
ROBOT = topics.DEFAULT_ROBOT
ROUTE_S = 0.6  # declarations reach the router and the other clients

STATUS_SERVICES = (*secure.SERVICES, "camera")
KEYS = sorted(
    {
        *(t.key(ROBOT) for t in topics.TOPICS if t is not topics.SERVICE_STATUS),
        *(topics.service_status_key(s, ROBOT) for s in STATUS_SERVICES),
    }
)
REQUESTS = (topics.controller_request_key(ROBOT), topics.simulator_request_key(ROBOT))
# Who may write what, spelled out (not derived from secure.GRANTS, so that the test checks the rules).
WRITERS = {
    topics.JOINT_STATE.key(ROBOT): "simulator",
    topics.ROBOT_STATUS.key(ROBOT): "simulator",
    topics.CAMERA_IMAGE.key(ROBOT): "simulator",
    topics.CAMERA_CALIBRATION.key(ROBOT): "simulator",
    topics.TRANSFORMS.key(ROBOT): "simulator",
    topics.TAG_DETECTION.key(ROBOT): "vision",
    topics.TRUE_TAG.key(ROBOT): "simulator",
    topics.JOINT_COMMAND.key(ROBOT): "controller",
    topics.CONTROLLER_STATUS.key(ROBOT): "controller",
    topics.CONTROLLER_EVENT.key(ROBOT): "controller",
    **{topics.service_status_key(s, ROBOT): s for s in secure.SERVICES},
    topics.service_status_key("camera", ROBOT): "simulator",  # the camera process has the simulator's credentials
}
QUERIERS = {
    topics.controller_request_key(ROBOT): {"supervisor"},
    topics.simulator_request_key(ROBOT): {"supervisor"},
}  # the controller needs no re-arm
READERS = {
    topics.JOINT_COMMAND.key(ROBOT): {"simulator"},
    topics.JOINT_STATE.key(ROBOT): {"controller"},
    topics.TAG_DETECTION.key(ROBOT): {"controller"},
    topics.TRUE_TAG.key(ROBOT): {"controller"},
    topics.CAMERA_IMAGE.key(ROBOT): {"vision"},
    topics.CAMERA_CALIBRATION.key(ROBOT): {"vision"},
}  # and the recorder and the supervisor: everything


def _router_conf(out: Path) -> dict:
    conf = secure.load(out / "router" / "zenoh.json5")
    conf["listen"]["endpoints"] = [ENDPOINT]
    conf["transport"]["auth"]["usrpwd"]["dictionary_file"] = str(out / "router" / "dictionary.txt")
    return conf


@pytest.fixture(scope="module")
def deployment(tmp_path_factory):
    out = tmp_path_factory.mktemp("secrets")
    gen_credentials.generate(out)  # the Docker files, through the script compose uses
    with zenoh.open(zenoh.Config.from_json5(json.dumps(_router_conf(out)))):
        yield out


def _client(deployment: Path, user: str | None, password: str | None = None) -> zenoh.Session:
    conf = secure.load(deployment / user / "zenoh.json5") if user else {"mode": "client"}
    if password is not None:
        conf["transport"]["auth"]["usrpwd"]["password"] = password
    conf["connect"] = {"endpoints": [ENDPOINT]}
    return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


def test_the_docker_files(deployment):
    conf = secure.load(deployment / "router" / "zenoh.json5")
    assert conf["listen"]["endpoints"] == ["tcp/0.0.0.0:7447"]
    assert conf["transport"]["auth"]["usrpwd"]["dictionary_file"] == "/etc/esb/zenoh/dictionary.txt"
    assert conf["access_control"] == secure.access_control() and conf["access_control"]["default_permission"] == "deny"
    users = [line.split(":")[0] for line in (deployment / "router" / "dictionary.txt").read_text().splitlines()]
    assert users == list(secure.SERVICES)
    for folder in ("router", *secure.SERVICES):
        assert stat.S_IMODE((deployment / folder).stat().st_mode) == 0o700, folder
        for file in (deployment / folder).iterdir():
            assert stat.S_IMODE(file.stat().st_mode) == 0o600, file
    vision = secure.load(deployment / "vision" / "zenoh.json5")
    assert vision["mode"] == "client" and vision["transport"]["auth"]["usrpwd"]["user"] == "vision"


def test_sessions_without_valid_credentials_are_refused(deployment):
    with pytest.raises(zenoh.ZError):
        _client(deployment, None)
    with pytest.raises(zenoh.ZError):
        _client(deployment, "vision", password="not-the-password")
    conf = secure.load(deployment / "vision" / "zenoh.json5")
    conf["transport"]["auth"]["usrpwd"]["user"] = "intruder"
    conf["connect"] = {"endpoints": [ENDPOINT]}
    with pytest.raises(zenoh.ZError):
        zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


def test_each_key_has_one_writer(deployment):
    """Every identity puts on every key (through a declared publisher, as the services do); the recorder's
    and the supervisor's subscriptions on esb/** see exactly the rightful writer's puts."""
    seen: dict[str, set[tuple[str, str]]] = {"recorder": set(), "supervisor": set()}
    with _client(deployment, "recorder") as recorder, _client(deployment, "supervisor") as supervisor:
        for name, session in (("recorder", recorder), ("supervisor", supervisor)):
            session.declare_subscriber(
                "esb/**", lambda s, into=seen[name]: into.add((str(s.key_expr), s.payload.to_bytes().decode()))
            )
        time.sleep(ROUTE_S)
        for user in secure.SERVICES:
            with _client(deployment, user) as session:
                publishers = {k: declare_publisher(session, topics.topic_for_key(k), k) for k in KEYS}
                time.sleep(ROUTE_S)  # the publishers learn of the subscriptions (write-side filtering)
                for _ in range(3):
                    for publisher in publishers.values():
                        publisher.put(user.encode())
                    time.sleep(0.02)
                session.put(f"esb/{ROBOT}/*", user.encode())  # wider than any grant: refused
                session.put("esb/**", user.encode())
                time.sleep(0.3)
        time.sleep(0.3)
    expected = set(WRITERS.items())
    for observer, got in seen.items():
        assert got == expected, (observer, sorted(got ^ expected))


def test_each_reader_gets_only_what_it_needs(deployment):
    """Every identity subscribes to every key and to esb/** while the rightful writers publish: only READERS
    (and the recorder and the supervisor, on esb/**) receive. The router filters per session: a session's
    esb/** subscriber gets what the session may read on its other subscriptions, nothing more. (The readers'
    sessions are not the writers': a session's own puts reach its own subscribers without the router.)"""
    got: dict[tuple[str, str], set[str]] = {}
    readers = {u: _client(deployment, u) for u in secure.SERVICES}
    try:
        for user, session in readers.items():
            for k in (*KEYS, "esb/**"):
                got[(user, k)] = set()
                session.declare_subscriber(k, lambda s, into=got[(user, k)]: into.add(str(s.key_expr)))
        time.sleep(ROUTE_S)
        for writer in ("simulator", "vision", "controller"):
            with _client(deployment, writer) as session:
                time.sleep(ROUTE_S)
                for k in KEYS:
                    if WRITERS[k] == writer:
                        session.put(k, b"x")
                time.sleep(0.3)
    finally:
        for session in readers.values():
            session.close()
    published = {k for k, w in WRITERS.items() if w in ("simulator", "vision", "controller")}
    for user in secure.SERVICES:
        everything = user in ("recorder", "supervisor")
        allowed = published if everything else {k for k in published if user in READERS.get(k, set())}
        received = {k for k in KEYS if got[(user, k)]}
        assert received == allowed, (user, sorted(received ^ allowed))
        assert got[(user, "esb/**")] == allowed, (user, sorted(got[(user, "esb/**")] ^ allowed))


def test_requests_reach_their_servers_only_from_the_granted(deployment):
    """Only the supervisor changes the stack or holds and re-arms the simulator.
    A queryable declared by a wrong identity is not asked either."""
    asked: dict[str, list[str]] = {k: [] for k in REQUESTS}
    with (
        _client(deployment, "controller") as ctl,
        _client(deployment, "simulator") as sim,
        _client(deployment, "vision") as impostor,
    ):
        ctl.declare_queryable(REQUESTS[0], lambda q: q.reply(q.key_expr, b"controller"))
        sim.declare_queryable(REQUESTS[1], lambda q: q.reply(q.key_expr, b"simulator"))
        for k in REQUESTS:  # vision posing as the controller and the simulator
            impostor.declare_queryable(k, lambda q, k=k: (asked[k].append("impostor"), q.reply(q.key_expr, b"vision")))
        time.sleep(ROUTE_S)
        outcome = {}
        for user in secure.SERVICES:
            with _client(deployment, user) as session:
                time.sleep(ROUTE_S)
                for k in REQUESTS:
                    replies = [
                        r.ok.payload.to_bytes().decode() for r in session.get(k, timeout=1.5) if r.ok is not None
                    ]
                    outcome[(user, k)] = replies
                outcome[(user, "esb/**")] = [r for r in session.get("esb/**", timeout=1.0) if r.ok is not None]
    for user in secure.SERVICES:
        for k in REQUESTS:
            server = "controller" if k == REQUESTS[0] else "simulator"
            expected = [server] if user in QUERIERS[k] else []
            assert outcome[(user, k)] == expected, (user, k, outcome[(user, k)])
        assert outcome[(user, "esb/**")] == [], user
    assert asked == {k: [] for k in REQUESTS}


def test_liveliness_tokens_are_each_services_own_and_everyone_sees_them(deployment):
    names = (*secure.SERVICES, "camera", "router")
    tokens = []
    sessions = {u: _client(deployment, u) for u in secure.SERVICES}
    try:
        for user, session in sessions.items():
            for name in names:  # every identity tries every token
                tokens.append(session.liveliness().declare_token(topics.liveliness_key(f"{name}/{user}", ROBOT)))
            tokens.append(session.liveliness().declare_token(topics.liveliness_key(user, ROBOT)))
        time.sleep(ROUTE_S)
        events: list[str] = []
        with _client(deployment, "vision") as watcher, _client(deployment, "recorder") as other:
            sub = watcher.liveliness().declare_subscriber(
                topics.liveliness_key("**", ROBOT), lambda s: events.append(str(s.key_expr)), history=True
            )
            time.sleep(ROUTE_S)
            seen = {
                str(r.ok.key_expr)
                for r in other.liveliness().get(topics.liveliness_key("**", ROBOT), timeout=1.5)
                if r.ok is not None
            }
            own = [
                r
                for r in other.liveliness().get(topics.liveliness_key("vision", ROBOT), timeout=1.5)
                if r.ok is not None
            ]
            sub.undeclare()
    finally:
        for session in sessions.values():
            session.close()
    expected = {topics.liveliness_key(u, ROBOT) for u in secure.SERVICES}
    assert seen == expected, sorted(seen ^ expected)  # alive/<name>/<user> matches no grant
    assert set(events) == expected, sorted(set(events) ^ expected)
    assert len(own) == 1  # the health check's query


def test_the_camera_token_is_the_simulators(deployment):
    with (
        _client(deployment, "simulator") as sim,
        _client(deployment, "vision") as vision,
        _client(deployment, "supervisor") as sup,
    ):
        tokens = [
            sim.liveliness().declare_token(topics.liveliness_key("camera", ROBOT)),
            vision.liveliness().declare_token(topics.liveliness_key("controller", ROBOT)),
        ]
        time.sleep(ROUTE_S)
        seen = {
            str(r.ok.key_expr)
            for r in sup.liveliness().get(topics.liveliness_key("**", ROBOT), timeout=1.5)
            if r.ok is not None
        }
        del tokens
    assert seen == {topics.liveliness_key("camera", ROBOT)}
