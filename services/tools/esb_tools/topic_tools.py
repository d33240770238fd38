"""`esb topic list/echo/hz`: the topic table, decoded samples as JSON lines, and receive rates."""

from __future__ import annotations

import itertools
import json
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

import zenoh
from google.protobuf import json_format
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import Message

from esb_runtime import topics
from esb_runtime.client import latest_samples
from esb_runtime.commands import CliError


def resolve(name_or_key: str, robot: str) -> tuple[topics.Topic, str]:
    """(topic, key expression) for a short name (joint_state), a suffix (status/vision) or a full key."""
    text = name_or_key.strip().strip("/")
    key = text if text.startswith("esb/") else None
    if key is None:
        try:
            topic = topics.topic_by_name(text)
            return topic, topic.key(robot)
        except KeyError:
            key = f"esb/{robot}/{text}"
    found = topics.topic_for_key(key)
    if found is None:
        known = ", ".join(t.name for t in topics.TOPICS)
        raise CliError(f"{name_or_key!r} is not a known topic or key (known topics: {known}; see `esb topic list`)")
    return found, key


def live_keys(session: zenoh.Session, robot: str, duration: float) -> set[str]:
    return set(latest_samples(session, [f"esb/{robot}/**"], duration))


def table(robot: str, live: set[str] | None) -> list[list[str]]:
    """Rows of `esb topic list`: name, key, type, rate, qos, live (the concrete keys seen), what."""
    rows = [["NAME", "KEY", "TYPE", "RATE", "QOS", "LIVE", "WHAT"]]
    for topic in topics.TOPICS:
        rate = f"{topic.rate_hz:g} Hz" if topic.rate_hz else "event"
        if live is None:
            seen = "?"
        else:
            matching = sorted(k for k in live if topics.topic_for_key(k) is topic)
            prefix = topic.key(robot).removesuffix("*")
            seen = (
                (", ".join(k.removeprefix(prefix) for k in matching) if topic.suffix.endswith("*") else "yes")
                if matching
                else "-"
            )
        rows.append([topic.name, topic.key(robot), topic.schema_name, rate, topic.qos.value, seen, topic.doc])
    return rows


def format_table(rows: list[list[str]]) -> str:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]) - 1)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=False)) + "  " + row[-1] for row in rows)


def to_json(message: Message) -> str:
    """One JSON line; bytes fields (image data) are replaced by their size so lines stay readable."""
    data = json_format.MessageToDict(message, preserving_proto_field_name=True)
    for field in message.DESCRIPTOR.fields:
        if field.type == FieldDescriptor.TYPE_BYTES and field.name in data:
            data[field.name] = f"<{len(getattr(message, field.name))} bytes>"
    return json.dumps(data, separators=(",", ":"))


def echo(
    session: zenoh.Session,
    topic: topics.Topic,
    key: str,
    count: int | None,
    timeout: float | None,
    out: TextIO | None = None,
) -> int:
    """Prints each decoded sample as a JSON line; malformed payloads are reported and skipped."""
    subscriber = session.declare_subscriber(key, zenoh.handlers.RingChannel(1024))
    printed = 0
    last = time.monotonic()
    try:
        while count is None or printed < count:
            sample = subscriber.try_recv()
            if sample is None:
                if timeout is not None and time.monotonic() - last > timeout:
                    raise CliError(f"no message on {key} within {timeout:g} s: is its publisher running?")
                time.sleep(0.001)
                continue
            last = time.monotonic()
            try:
                message = topics.decode(topic, sample.payload.to_bytes())
            except topics.DecodeError as exc:
                print(f"esb: dropped a malformed payload on {sample.key_expr}: {exc}", file=sys.stderr)
                continue
            print(to_json(message), file=out or sys.stdout, flush=True)
            printed += 1
    finally:
        subscriber.undeclare()
    return 0


@dataclass(frozen=True)
class RateStats:
    count: int
    rate_hz: float
    mean_ms: float
    std_ms: float
    min_ms: float
    max_ms: float


def rate_stats(arrivals_ns: list[int]) -> RateStats | None:
    """Rate and period statistics of arrival times; None with fewer than two arrivals."""
    if len(arrivals_ns) < 2:
        return None
    periods = [(b - a) / 1e6 for a, b in itertools.pairwise(arrivals_ns)]
    mean = statistics.fmean(periods)
    return RateStats(
        len(arrivals_ns),
        1e3 / mean if mean > 0 else float("inf"),
        mean,
        statistics.pstdev(periods),
        min(periods),
        max(periods),
    )


def format_rate(key: str, stats: RateStats | None, window: float) -> str:
    if stats is None:
        return f"{key}: no messages (or only one) in the last {window:g} s"
    return (
        f"{key}: {stats.rate_hz:.1f} Hz  period mean {stats.mean_ms:.2f} ms, std {stats.std_ms:.2f}, "
        f"min {stats.min_ms:.2f}, max {stats.max_ms:.2f} ms  (n={stats.count} in {window:g} s)"
    )


def hz(
    session: zenoh.Session, key: str, window: float, reports: int | None, emit: Callable[[str], None] = print
) -> int:
    arrivals: list[int] = []
    # The callback only appends a clock reading (no Zenoh call, no blocking): exact arrival times.
    subscriber = session.declare_subscriber(key, lambda _sample: arrivals.append(time.monotonic_ns()))
    done = 0
    try:
        while reports is None or done < reports:
            time.sleep(window)
            batch = arrivals[: len(arrivals)]
            del arrivals[: len(batch)]  # list ops are atomic under the GIL; appends may go on meanwhile
            emit(format_rate(key, rate_stats(batch), window))
            done += 1
    finally:
        subscriber.undeclare()
    return 0
