"""Are two recordings the same run? Their per-cycle and per-frame messages, compared field by field.

What a lockstep run is made of: the joint states, joint commands and controller statuses (one of each per cycle,
matched by header.seq), the tag detections (one per frame) and the controller's events. Wall-clock fields differ
between any two runs and are cleared first (WALL_FIELDS, and every header.wall_ns); nothing else is.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from google.protobuf.message import Message

from esb_runtime import topics
from esb_tools.logs.read import LogFile

WALL_FIELDS: dict[str, tuple[str, ...]] = {  # per message type: the fields that hold wall-clock time (esb.proto)
    "JointState": ("command_latency_us",),
    "JointCommand": (),
    "ControllerStatus": ("solve_us", "receive_us", "cycle_us", "qp_solve_us"),
    "TagDetection": ("latency_ms",),
    "ControllerEvent": (),
    "RobotStatus": (),
}
CYCLE_TOPICS = (topics.JOINT_STATE, topics.JOINT_COMMAND, topics.CONTROLLER_STATUS)


def without_wall_time(msg: Message) -> bytes:
    """The message's deterministic serialisation with its wall-clock fields cleared."""
    msg.header.wall_ns = 0  # type: ignore[attr-defined]
    for name in WALL_FIELDS[type(msg).__name__]:
        msg.ClearField(name)
    return msg.SerializeToString(deterministic=True)


def recorded(log: Path, robot: str, wanted: tuple[topics.Topic, ...], until: float) -> dict[str, dict[int, bytes]]:
    """Per topic name, the messages stamped before `until` [s] by header.seq, without their wall time."""
    by_key = {t.key(robot): t for t in wanted}
    out: dict[str, dict[int, bytes]] = {t.name: {} for t in wanted}
    with LogFile(log) as mcap:
        for m in mcap.messages(list(by_key)):
            msg = m.decoded
            if msg is None or msg.header.stamp >= until:
                continue
            out[by_key[m.topic].name][msg.header.seq] = without_wall_time(msg)
    return out


@dataclass(frozen=True)
class Comparison:
    topic: str
    compared: int  # messages in both
    only_a: int  # seqs in one recording only
    only_b: int
    first_difference: str  # "" when every common message is identical

    @property
    def identical(self) -> bool:
        return not self.first_difference and not self.only_a and not self.only_b


def fields_that_differ(topic: topics.Topic, a: bytes, b: bytes) -> dict[str, tuple[object, object]]:
    """The fields of two serialised messages of `topic` that differ, with both values."""
    first, second = topic.message.FromString(a), topic.message.FromString(b)
    names = {f.name for f, _ in first.ListFields()} | {f.name for f, _ in second.ListFields()}
    values = {n: (getattr(first, n), getattr(second, n)) for n in sorted(names)}
    return {n: pair for n, pair in values.items() if pair[0] != pair[1]}


def compare(a: Path, b: Path, robot: str, wanted: tuple[topics.Topic, ...], until: float) -> dict[str, Comparison]:
    """Each wanted topic of recordings `a` and `b`, up to `until` [s] of simulation time."""
    first, second = recorded(a, robot, wanted, until), recorded(b, robot, wanted, until)
    out = {}
    for topic in wanted:
        x, y = first[topic.name], second[topic.name]
        common = sorted(set(x) & set(y))
        differing = [seq for seq in common if x[seq] != y[seq]]
        where = ""
        if differing:
            seq = differing[0]
            where = (
                f"{len(differing)} of {len(common)} differ, the first seq {seq}: "
                f"{fields_that_differ(topic, x[seq], y[seq])}"
            )
        out[topic.name] = Comparison(topic.name, len(common), len(set(x) - set(y)), len(set(y) - set(x)), where)
    return out
