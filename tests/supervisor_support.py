"""Test helpers of the supervisor tests: a router on a free port and a stand-in controller peer."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import zenoh

from esb_config.load import override
from esb_config.models import System
from esb_config.resolve import resolve
from esb_core.stack import StackError, parse_stack
from esb_core.tasks.base import TaskSpecError
from esb_core.tasks.registry import task_from_spec
from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import command_name
from esb_runtime.session import SessionConfig, open_session


def up_options(changes: dict | None = None, log: Path | None = None, robot: str = "r2"):
    """`esb up`'s options for the default system, lockstep on `robot` at tcp/127.0.0.1:17000, `changes` set
    (dotted paths of the system file)."""
    from esb_robots import scenario
    from esb_supervisor import launcher

    base = {"robots.0.name": robot, "network.router": "tcp/127.0.0.1:17000", "run.lockstep": True, "run.until": 3.0}
    system = resolve(override(System(), {**base, **(changes or {})}))
    return launcher.UpOptions(system, scenario.DEFAULT_SCENARIO, log, Path("/run/esb/system.json"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def router_session(port: int) -> Iterator[zenoh.Session]:
    with open_session(SessionConfig(mode="router", listen=[f"tcp/127.0.0.1:{port}"], connect=[])) as s:
        yield s


@contextlib.contextmanager
def peer_session(port: int) -> Iterator[zenoh.Session]:
    with open_session(SessionConfig(connect=[f"tcp/127.0.0.1:{port}"])) as s:
        yield s


class StandInController:
    """Answers the controller command protocol with the core library's own validation (no QP)."""

    def __init__(self, session: zenoh.Session, robot: str = topics.DEFAULT_ROBOT) -> None:
        self.tasks: dict[str, dict] = {}
        self.stack = "empty"
        self.requests: list[tuple[str, str]] = []
        self._key = topics.controller_request_key(robot)
        self._queryable = session.declare_queryable(self._key)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self._queryable.undeclare()

    def _handle(self, command: str, argument: str) -> pb.Reply:
        self.requests.append((command, argument))
        if command == "stack.show":
            return pb.Reply(ok=True, result=json.dumps({"stack": self.stack}))
        if command == "task.list":
            return pb.Reply(ok=True, result=json.dumps(list(self.tasks.values())))
        if command == "stack.set":
            safety = {n for n, t in self.tasks.items() if t["type"] == "joint_limits"}
            try:
                parse_stack(argument).check(set(self.tasks) - safety, safety)
            except StackError as exc:
                return pb.Reply(ok=False, error=str(exc))
            self.stack = str(parse_stack(argument))
            return pb.Reply(ok=True, result=json.dumps({"stack": self.stack}))
        if command == "task.add":
            spec = json.loads(argument)
            try:
                task_from_spec(spec)
            except TaskSpecError as exc:
                return pb.Reply(ok=False, error=str(exc))
            if spec["name"] in self.tasks:
                return pb.Reply(ok=False, error=f"task {spec['name']!r} already exists")
            self.tasks[spec["name"]] = spec
            return pb.Reply(ok=True)
        if command == "task.remove":
            if argument not in self.tasks:
                return pb.Reply(ok=False, error=f"unknown task {argument!r}")
            del self.tasks[argument]
            return pb.Reply(ok=True)
        return pb.Reply(ok=False, error=f"unknown command {command!r}")

    def _serve(self) -> None:
        while not self._stop.is_set():
            query = self._queryable.try_recv()
            if query is None:
                time.sleep(0.002)
                continue
            request = pb.Request.FromString(query.payload.to_bytes())
            reply = self._handle(command_name(request), _argument(request))
            query.reply(self._key, reply.SerializeToString())
            query.drop()


def _argument(request: pb.Request) -> str:
    """A typed request's argument as the command line gives it (esb_runtime.requests.make_request's inverse)."""
    if request.HasField("stack_set"):
        s = request.stack_set
        return json.dumps({"stack": s.stack, "at": s.at}) if s.HasField("at") else s.stack
    if request.HasField("task_add"):
        task = request.task_add
        return json.dumps({"name": task.name, "type": task.type, **json.loads(task.params or "{}")})
    if request.HasField("task_remove"):
        return request.task_remove.name
    return request.hold.reason if request.HasField("hold") else ""


def joint_state(seq: int, stamp: float) -> bytes:
    return pb.JointState(
        header=pb.Header(seq=seq, stamp=stamp, wall_ns=time.time_ns()), position=[0.0] * 7
    ).SerializeToString()
