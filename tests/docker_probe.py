"""A Zenoh client run inside a container of the docker tests' compose project; prints one JSON object.

    python docker_probe.py watch SECONDS   joint states, controller statuses and impostor commands seen
    python docker_probe.py trespass        open a session, publish a JointCommand, ask the controller

It uses whatever credentials the container has (ESB_ZENOH_CONFIG), or none.
"""

from __future__ import annotations

import json
import sys
import time

import zenoh

from esb_config.service import settings_named
from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request
from esb_runtime.session import SessionConfig, open_session

IMPOSTOR = "docker-test impostor"

WATCHING = "probe: watching"  # on stderr, once the watch has seen a controller status (or given up)
FIRST_STATUS_TIMEOUT_S = 60.0


def _session() -> zenoh.Session:
    """A session on the system file's network ($ESB_CONFIG: the router, client mode), as a service opens it."""
    return open_session(SessionConfig.from_network(settings_named(None, None).system.network))


def watch(seconds: float) -> dict:
    """Every state, status and command for `seconds` from the first controller status on, which it announces
    with WATCHING on stderr (the tests wait for it: starting a container on a loaded host takes seconds)."""
    states, statuses, commands = [], [], []

    def keep(into: list):  # callbacks only append: the decoding happens after the watch
        return lambda sample: into.append((time.time_ns(), sample.payload.to_bytes()))

    with _session() as session:
        subs = [
            session.declare_subscriber(topics.JOINT_STATE.key(), keep(states)),
            session.declare_subscriber(topics.CONTROLLER_STATUS.key(), keep(statuses)),
            session.declare_subscriber(topics.JOINT_COMMAND.key(), keep(commands)),
        ]
        deadline = time.monotonic() + FIRST_STATUS_TIMEOUT_S
        while not statuses and time.monotonic() < deadline:
            time.sleep(0.05)
        print(WATCHING, file=sys.stderr, flush=True)
        time.sleep(seconds)
        for sub in subs:
            sub.undeclare()
    out: dict = {"states": [], "statuses": [], "commands": 0, "impostor_commands": 0}
    for wall, data in states:
        msg = topics.decode(topics.JOINT_STATE, data)
        out["states"].append(
            {
                "t": wall,
                "q": list(msg.position),
                "q_d": list(msg.position_desired),
                "holding": msg.holding,
                "reason": "",  # why: the robot's status (robot/status), not the JointState
            }
        )
    for wall, data in statuses:
        msg = topics.decode(topics.CONTROLLER_STATUS, data)
        out["statuses"].append(
            {"t": wall, "stack": msg.stack, "suspended": sorted(t.name for t in msg.tasks if t.suspended)}
        )
    for _, data in commands:
        out["commands"] += 1
        out["impostor_commands"] += topics.decode(topics.JOINT_COMMAND, data).reason == IMPOSTOR
    return out


def trespass() -> dict:
    try:
        session = _session()
    except zenoh.ZError as exc:
        return {"open": False, "error": str(exc).splitlines()[0]}
    with session:
        publisher = session.declare_publisher(topics.JOINT_COMMAND.key())
        command = pb.JointCommand(velocity=pb.VelocityCommand(u=[0.0] * 7), hold=True, reason=IMPOSTOR)
        for seq in range(1, 31):
            publisher.put(command.SerializeToString(), attachment=topics.attachment(seq, 0.0, time.time_ns()))
            time.sleep(0.05)
        request = make_request("stack.show").SerializeToString()
        replies = [r for r in session.get(topics.controller_request_key(), payload=request, timeout=3.0)]
        return {"open": True, "stack_replies": sum(r.ok is not None for r in replies)}


if __name__ == "__main__":
    mode = sys.argv[1]
    print(json.dumps(watch(float(sys.argv[2])) if mode == "watch" else trespass()))
