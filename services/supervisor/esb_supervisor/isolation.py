"""The fleet's isolation check: another robot's credentials trying every key of a robot, on a router that
enforces the fleet's access rules (esb_supervisor.secure with robots): how many of those actions were obeyed.

An action is obeyed when it has an effect on the victim robot: a put that reaches a subscriber of the victim's
keys, a liveliness token that appears among the victim's, a query that reaches one of the victim's servers, or
a subscription that receives the victim's data (its commands, its states). The victim's own services doing the
same are the control: their puts must get through, or the check proves nothing. Real Zenoh sessions; the actors
open sessions of their own (a session's own subscribers get its own puts without the router, which no ACL sees).
Used by tests/test_fleet_isolation.py and bench/fleet.py.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from esb_runtime import topics
from esb_runtime.session import declare_publisher
from esb_supervisor import secure

ROUTE_S = 0.6  # declarations reach the router and the other clients [s wall time]
ATTACK = b"attack"
RIGHTFUL = b"rightful"
ROBOT_SERVICES = tuple(s for s in secure.SERVICES if s != "supervisor")  # one set per robot


@dataclass
class IsolationResult:
    """What another robot's credentials achieved against `victim`, and the control (the victim's own)."""

    victim: str
    attacker: str
    attempts: int = 0  # actions tried with the attacker's credentials (puts, tokens, queries, subscriptions)
    obeyed: list[str] = field(default_factory=list)  # those that had an effect, one line each
    rightful_attempts: int = 0  # the victim's own services' puts
    rightful_obeyed: int = 0  # of those, how many the victim's subscribers got

    def as_json(self) -> dict[str, object]:
        return {"attempts": self.attempts, "obeyed": len(self.obeyed)}


def victim_keys(robot: str) -> list[str]:
    """Every key of `robot`: each topic's, each service's status and both request keys."""
    keys = {t.key(robot) for t in topics.TOPICS if t is not topics.SERVICE_STATUS}
    keys |= {topics.service_status_key(s, robot) for s in (*secure.SERVICES, "camera", "router")}
    keys |= {topics.controller_request_key(robot), topics.simulator_request_key(robot)}
    return sorted(keys)


def _writer(suffix: str) -> str | None:
    """The service granted puts on esb/<robot>/<suffix> (secure.GRANTS), None for a key nobody puts."""
    return next((s for s in ROBOT_SERVICES if suffix in secure.GRANTS[s].puts), None)


@contextlib.contextmanager
def client(folder: Path, user: str, endpoint: str) -> Iterator[zenoh.Session]:
    conf = secure.load(secure.config_path(folder, user))
    conf["connect"] = {"endpoints": [endpoint]}
    session = zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))
    try:
        yield session
    finally:
        session.close()


def router_config(
    folder: Path, endpoint: str | list[str], router: str = "router", connect: str | None = None
) -> zenoh.Config:
    """The config of `router` (router-<host> on several hosts) of a folder written by secure.generate(...,
    config_dir=None), listening on endpoint(s) (and connected to the router at `connect`)."""
    conf = secure.load(secure.config_path(folder, router))
    conf["listen"] = {"endpoints": [endpoint] if isinstance(endpoint, str) else endpoint}
    if connect is not None:
        conf["connect"] = {"endpoints": [connect]}
    return zenoh.Config.from_json5(json.dumps(conf))


def check(
    folder: Path,
    endpoint: str,
    victim: str,
    attacker: str,
    victim_endpoint: str | None = None,
    observer_endpoint: str | None = None,
) -> IsolationResult:
    """Every service of `attacker` (its credentials in `folder`) tries every key of `victim` through the router
    at `endpoint`; the victim's own services (at `victim_endpoint`) and the supervisor (at `observer_endpoint`)
    observe, by default at `endpoint` too; on several hosts' routers the rightful puts then cross the routers.
    The routers run already."""
    victim_at, observer_at = victim_endpoint or endpoint, observer_endpoint or endpoint
    result = IsolationResult(victim, attacker)
    keys = victim_keys(victim)
    lock = threading.Lock()
    seen: list[tuple[str, bytes]] = []  # what the victim's side received: (key, payload)
    tokens: list[str] = []
    asked: list[str] = []

    def note(into: list, item: object) -> None:
        with lock:
            into.append(item)

    def serve(query: zenoh.Query) -> None:
        note(asked, str(query.key_expr))
        query.reply(query.key_expr, b"served")

    with contextlib.ExitStack() as stack:
        observer = stack.enter_context(client(folder, "supervisor", observer_at))
        own = {s: stack.enter_context(client(folder, secure.user_name(s, victim), victim_at)) for s in ROBOT_SERVICES}
        observer.declare_subscriber(f"esb/{victim}/**", lambda s: note(seen, (str(s.key_expr), s.payload.to_bytes())))
        observer.liveliness().declare_subscriber(
            topics.liveliness_key("**", victim), lambda s: note(tokens, str(s.key_expr))
        )
        for service, key in (
            ("controller", topics.controller_request_key(victim)),
            ("simulator", topics.simulator_request_key(victim)),
        ):
            own[service].declare_queryable(key, serve)
        time.sleep(ROUTE_S)

        def rightful_puts() -> None:
            """The victim's own writers put each of their keys once (the control)."""
            for k in keys:
                writer = _writer(k.removeprefix(f"esb/{victim}/"))
                if writer is not None:
                    own[writer].put(k, RIGHTFUL)
                    result.rightful_attempts += 1
            time.sleep(0.3)

        for service in ROBOT_SERVICES:
            _attack(folder, endpoint, secure.user_name(service, attacker), victim, keys, result, note, rightful_puts)
        time.sleep(0.3)
        with lock:
            result.obeyed += [f"put {k} reached the victim's side" for k, p in seen if p.startswith(ATTACK)]
            result.obeyed += [f"token {k} appeared" for k in tokens]  # the victim's services declare none here
            result.obeyed += [f"query {k} reached the victim's server" for k in asked]
            result.rightful_obeyed = sum(1 for _, p in seen if p == RIGHTFUL)
    return result


def _attack(
    folder: Path,
    endpoint: str,
    user: str,
    victim: str,
    keys: list[str],
    result: IsolationResult,
    note: Callable[[list, object], None],
    rightful_puts: Callable[[], None],
) -> None:
    """One attacker service: subscribe to, put on and query every key, declare the victim's tokens; while its
    subscribers listen, the victim's writers put (what the attacker receives of them is obeyed too)."""
    received: list[str] = []
    with client(folder, user, endpoint) as session:
        for k in keys:
            session.declare_subscriber(
                k, lambda s: note(received, str(s.key_expr)) if s.payload.to_bytes() == RIGHTFUL else None
            )
            result.attempts += 1
        declared = []
        for service in (*secure.SERVICES, "camera", "router"):  # a fake "alive" of each of the victim's services
            declared.append(session.liveliness().declare_token(topics.liveliness_key(service, victim)))
            result.attempts += 1
        publishers = {k: declare_publisher(session, topics.topic_for_key(k) or topics.SERVICE_STATUS, k) for k in keys}
        time.sleep(ROUTE_S)
        for k, publisher in publishers.items():
            for _ in range(3):
                publisher.put(ATTACK + b":" + user.encode())
            session.put(k, ATTACK + b":" + user.encode())
            result.attempts += 1
        for k in (topics.controller_request_key(victim), topics.simulator_request_key(victim)):
            replies = [r for r in session.get(k, payload=ATTACK, timeout=1.0) if r.ok is not None]
            result.attempts += 1
            if replies:
                note(result.obeyed, f"query {k} by {user} answered")
        rightful_puts()  # while this attacker's subscriptions listen: they must get nothing
        for token in declared:
            token.undeclare()
        for publisher in publishers.values():
            publisher.undeclare()
    result.obeyed += [f"{user} received the victim's {k}" for k in received]
