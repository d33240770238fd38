"""What stands in for Zenoh between the blocks of the in-process system: the same bytes, recorded as published.

Every message a block sends is serialised exactly as its service serialises it for a Zenoh put (``SerializeToString``,
with the (seq, stamp, wall_ns) attachment of esb_runtime.topics), handed to the recorder as that sample, and the
receiving block parses those bytes with :func:`decode`: the services' decode boundary (esb_runtime.decode.receive:
parsed and validated, the robot's joint count checked). So what the in-process system records is byte for byte what the
distributed one does, and a block never sees an object another block still holds.

:func:`decode` is the runner's one decode point: the place to switch when the services change theirs.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol

from google.protobuf.message import Message

from esb_runtime import realtime, topics
from esb_runtime.decode import Drops, Rejected, receive
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.service import SCHED_FIFO_COUNTER, Status
from esb_runtime.topics import M, Topic

Reader = Callable[[bytes, int], object]  # a block's input: (payload, the attachment's seq)


def decode(topic: Topic[M], payload: bytes, joints: int | None = None) -> M:
    """Decode and validate a payload of `topic` as the services do (esb_runtime.decode.receive; `joints`: the
    robot's joint count); raises esb_runtime.decode.Rejected, a topics.DecodeError."""
    return receive(topic, payload, joints=joints)


def take(drops: Drops, topic: Topic[M], payload: bytes, joints: int | None = None) -> M | None:
    """decode(), or None with the drop counted in `drops` by topic and reason, as a service's Drops.take."""
    try:
        return decode(topic, payload, joints)
    except Rejected as exc:
        drops.count(exc)
        return None


class Sink(Protocol):
    """Where published samples go besides their reader: the recorder (esb_recorder.recorder.Recorder.write)."""

    def write(self, key: str, payload: bytes, attachment: bytes | None) -> None:
        """Store one sample as published on `key`."""


class Wire:
    """Publishes for every block of one robot: serialises, attaches, records, and hands the payload to the readers
    routed to the topic (at once, in the publisher's call: the in-process system's order is its call order)."""

    def __init__(self, robot: str, sink: Sink | None = None, joints: int | None = None) -> None:
        self.robot = robot
        self.joints = joints  # the robot's joint count, for the decode boundary
        self.sink = sink
        self.published = 0  # samples put so far
        self._keys: dict[str, str] = {}  # topic name -> key
        self._readers: dict[str, list[Reader]] = {}  # topic name -> readers
        self._lock = threading.Lock()  # the frame worker publishes too (esb_inprocess.frames)

    def route(self, topic: Topic, reader: Reader) -> None:
        """Hand every payload put on `topic` to `reader`, after it is recorded."""
        self._readers.setdefault(topic.name, []).append(reader)

    def key(self, topic: Topic) -> str:
        key = self._keys.get(topic.name)
        if key is None:
            key = self._keys[topic.name] = topic.key(self.robot)
        return key

    def put(self, topic: Topic, msg: Message, seq: int, stamp: float, wall_ns: int | None = None) -> bytes:
        """Publish `msg` on `topic`: its payload, recorded with the attachment (seq, stamp [s], wall_ns)."""
        payload = msg.SerializeToString()
        self.put_bytes(self.key(topic), payload, seq, stamp, time.time_ns() if wall_ns is None else wall_ns)
        for reader in self._readers.get(topic.name, ()):
            reader(payload, seq)
        return payload

    def put_status(self, service: str, status: Status) -> None:
        """The esb.ServiceStatus of `service` on status/<service>, as esb_runtime.service.ServiceStatusPublisher
        builds it (seq: the status's, else 1)."""
        seq = 1 if status.seq is None else status.seq
        wall_ns = time.time_ns()
        msg = pb.ServiceStatus(
            header=pb.Header(seq=seq, stamp=status.stamp, wall_ns=wall_ns),
            service=service,
            state=status.state,
            message=status.message,
        )
        msg.counters.update({name: float(value) for name, value in status.counters.items()})
        msg.counters[SCHED_FIFO_COUNTER] = float(realtime.current_priority())
        key = topics.service_status_key(service, self.robot)
        self.put_bytes(key, msg.SerializeToString(), seq, status.stamp, wall_ns)

    def put_bytes(self, key: str, payload: bytes, seq: int, stamp: float, wall_ns: int) -> None:
        with self._lock:
            self.published += 1
            if self.sink is not None:
                self.sink.write(key, payload, topics.attachment(seq, stamp, wall_ns))
