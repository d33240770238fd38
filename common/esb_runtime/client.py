"""Query helpers of the `esb` commands: commands to the controller/simulator, liveliness, latest samples."""

from __future__ import annotations

import json
import time
from typing import Any

import zenoh
from google.protobuf.message import DecodeError as ProtobufDecodeError

from esb_runtime import topics
from esb_runtime.commands import CliError
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import RequestError, make_request

DEFAULT_TIMEOUT_S = 2.0
RETRY_S = 0.05


class NoReplyError(CliError):
    """Nobody answered a query: the service is not running (or not reachable)."""


class RejectedError(CliError):
    """The service answered ok=false: nothing changed; the message carries its reason."""


def _service_of(key: str) -> str:
    parts = key.split("/")  # esb/<robot>/<service>/request
    return parts[2] if len(parts) > 3 else key


def request(
    session: zenoh.Session, key: str, command: str, argument: str = "", timeout: float = DEFAULT_TIMEOUT_S
) -> pb.Reply:
    """Send the typed esb.Request of command and its text argument (esb_runtime.requests.make_request) as a query
    on key and return the first esb.Reply; a bad argument is a CliError before anything is sent.

    A get that finds no queryable ends at once, also while a freshly opened session has not yet
    learnt the routes to the service; so it is retried until timeout. A query still unanswered when its timeout
    passes (a service that hangs, or a router slow to say that nobody serves the key) is a NoReplyError too.
    """
    try:
        payload = make_request(command, argument).SerializeToString()
    except RequestError as exc:
        raise CliError(str(exc)) from None
    service = _service_of(key)
    deadline = time.monotonic() + timeout
    while (remaining := deadline - time.monotonic()) > 0:
        for answer in session.get(key, payload=payload, timeout=remaining):
            if answer.ok is None and answer.replier_id is None:
                continue  # Zenoh's own "Timeout" at our end, not the service's answer: nobody answered in time
            if answer.ok is None:
                error = answer.err.payload.to_string() if answer.err is not None else "an empty answer"
                raise CliError(f"{service} on {key} failed to answer {command!r}: {error}")
            reply = pb.Reply()
            try:
                reply.ParseFromString(answer.ok.payload.to_bytes())
            except ProtobufDecodeError as exc:
                raise CliError(f"{service} on {key} sent a malformed reply to {command!r}") from exc
            return reply
        time.sleep(RETRY_S)
    raise NoReplyError(f"no {service} answered on {key} within {timeout:g} s: is `esb up` running?")


def command(
    session: zenoh.Session, key: str, command: str, argument: str = "", timeout: float = DEFAULT_TIMEOUT_S
) -> Any:
    """request() raising RejectedError on ok=false; returns the parsed JSON result (None when empty)."""
    reply = request(session, key, command, argument, timeout)
    if not reply.ok:
        reason = reply.error or "no reason given"
        what = f"{command} {argument!r}" if argument else command
        raise RejectedError(f"{_service_of(key)} rejected {what}: {reason}")
    if not reply.result:
        return None
    try:
        return json.loads(reply.result)
    except json.JSONDecodeError:
        return reply.result  # a plain-text result is still worth showing


def alive_services(session: zenoh.Session, robot: str, timeout: float = 1.0) -> set[str]:
    """Names of the services whose liveliness token is declared under esb/<robot>/alive/."""
    prefix = topics.liveliness_key("", robot)
    names = set()
    for answer in session.liveliness().get(f"{prefix}**", timeout=timeout):
        if answer.ok is not None:
            names.add(str(answer.ok.key_expr).removeprefix(prefix))
    return names


def wait_alive(session: zenoh.Session, robot: str, names: set[str], timeout: float, poll_s: float = 0.25) -> set[str]:
    """Polls liveliness until every name is alive or timeout passes; returns the missing ones."""
    deadline = time.monotonic() + timeout
    while True:
        missing = names - alive_services(session, robot, timeout=min(1.0, poll_s * 4))
        if not missing or time.monotonic() >= deadline:
            return missing
        time.sleep(poll_s)


def latest_samples(
    session: zenoh.Session, key_exprs: list[str], duration: float, poll_s: float = 0.01
) -> dict[str, zenoh.Sample]:
    """The newest sample of every concrete key matching key_exprs seen during duration seconds."""
    latest: dict[str, zenoh.Sample] = {}
    # A ring never back-pressures the publisher; older samples of busy keys may be dropped, which is fine.
    subscribers = [session.declare_subscriber(k, zenoh.handlers.RingChannel(256)) for k in key_exprs]
    try:
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            for subscriber in subscribers:
                while (sample := subscriber.try_recv()) is not None:
                    latest[str(sample.key_expr)] = sample
            time.sleep(poll_s)
    finally:
        for subscriber in subscribers:
            subscriber.undeclare()
    return latest
