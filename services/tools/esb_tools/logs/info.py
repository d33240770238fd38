"""`esb log info`: duration, channels with their size, gaps, cycle statistics and the stack timeline of a log."""

from __future__ import annotations

import io
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader, get_chunk_data_stream

from esb_tools.logs.contract import ROBOT_STATUS, HoldReasons
from esb_tools.logs.contract import field as contract_field
from esb_tools.logs.contract import word as contract_word
from esb_tools.logs.cycles import CycleStats, Hold, StateSample, cycle_stats
from esb_tools.logs.read import LogFile
from esb_tools.logs.timeline import Event, StackTimeline, StatusSample, stack_timeline

JOINT_STATE = "esb.JointState"
JOINT_COMMAND = "esb.JointCommand"
CONTROLLER_STATUS = "esb.ControllerStatus"
CONTROLLER_EVENT = "esb.ControllerEvent"
CHUNK_RECORD_HEADER = 9  # opcode (1 byte) and record length (8 bytes) before a chunk's fields


@dataclass
class ChannelInfo:
    topic: str
    schema: str
    count: int = 0
    malformed: int = 0  # payloads that do not parse with the channel's schema
    first_ns: int = 0
    last_ns: int = 0
    largest_gap_s: float = 0.0
    largest_gap_at_s: float = 0.0  # start of that gap, since the start of the log
    payload_bytes: int = 0  # sum of the message payloads, as published (or as the recorder stored them)
    file_bytes: float | None = None  # its share of the file's compressed chunks; None: not indexed

    @property
    def rate_hz(self) -> float:
        span = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class LogInfo:
    path: Path
    start_ns: int
    duration_s: float
    channels: list[ChannelInfo]
    metadata: dict[str, dict[str, str]]
    attachments: list[str]
    cycles: CycleStats | None
    timeline: StackTimeline = field(default_factory=StackTimeline)
    file_bytes: int = 0  # size of the file on disk


def chunk_shares(log: LogFile) -> dict[int, float]:
    """Bytes of the file's compressed chunks attributed to each channel id. Each chunk is decompressed, its
    records are cut at the message indexes' offsets, each channel's part is compressed on its own (zstd),
    and the chunk's stored size is shared out in proportion: a topic of JPEG frames, which do not compress,
    is not credited with the gain of the joint states beside it. Empty for a file without message indexes."""
    shares: dict[int, float] = defaultdict(float)
    with log.path.open("rb") as f:
        for index in log.summary.chunk_indexes:
            if not index.message_index_length or not index.uncompressed_size:
                return {}
            f.seek(index.chunk_start_offset + CHUNK_RECORD_HEADER)
            try:
                chunk = Chunk.read(ReadDataStream(f))
                stream, _ = get_chunk_data_stream(chunk)
                data = stream.read(index.uncompressed_size)
                f.seek(index.chunk_start_offset + index.chunk_length)
                starts = _message_starts(f.read(index.message_index_length))
            except McapError:
                return {}
            ends = [offset for offset, _ in starts[1:]] + [len(data)]
            parts: dict[int, list[bytes]] = defaultdict(list)
            for (offset, channel_id), end in zip(starts, ends, strict=True):
                parts[channel_id].append(data[offset:end])
            weights = {channel_id: len(zstandard.compress(b"".join(p))) for channel_id, p in parts.items()}
            total = sum(weights.values()) or 1
            for channel_id, weight in weights.items():
                shares[channel_id] += index.compressed_size * weight / total
    return dict(shares)


def _message_starts(region: bytes) -> list[tuple[int, int]]:
    """(offset in the uncompressed chunk, channel id) of every message of a chunk's message indexes, sorted."""
    starts: list[tuple[int, int]] = []
    try:
        for record in StreamReader(io.BytesIO(region), skip_magic=True).records:
            if isinstance(record, MessageIndex):
                starts.extend((offset, record.channel_id) for _, offset in record.records)
    except EndOfFile:  # the region ends after the last index, without a footer
        pass
    return sorted(starts)


def state_sample(t: float, state: Any, publish_ns: int) -> StateSample:
    """The StateSample of a recorded esb.JointState received at t [s] and published at publish_ns [ns]."""
    reason = contract_field(state, "hold_reason", "") if state.holding else ""
    return StateSample(
        t, state.header.seq, state.header.stamp, publish_ns, bool(state.holding), reason,
        state.command_state_seq, state.command_latency_us,
    )  # fmt: skip


def summarize(log: LogFile) -> LogInfo:
    stats = log.summary.statistics
    start_ns = stats.message_start_time if stats else 0
    channels = {c.topic: ChannelInfo(c.topic, log.schema_name(c)) for c in log.channels}
    states: list[StateSample] = []
    answers: dict[int, int] = {}
    statuses: list[StatusSample] = []
    events: list[Event] = []
    reasons = HoldReasons()
    for m in log.messages():
        info = channels[m.topic]
        if info.count:
            gap = (m.log_time - info.last_ns) / 1e9
            if gap > info.largest_gap_s:
                info.largest_gap_s, info.largest_gap_at_s = gap, (info.last_ns - start_ns) / 1e9
        else:
            info.first_ns = m.log_time
        info.count += 1
        info.last_ns = m.log_time
        info.payload_bytes += len(m.data)
        msg = m.decoded
        if msg is None:
            info.malformed += bool(m.schema)
            continue
        t = (m.log_time - start_ns) / 1e9
        if m.schema == JOINT_STATE:
            states.append(state_sample(t, msg, m.publish_time))
        elif m.schema == ROBOT_STATUS:
            reasons.add(msg)
        elif m.schema == JOINT_COMMAND:
            answers.setdefault(msg.state_seq, m.publish_time)
        elif m.schema == CONTROLLER_STATUS:
            statuses.append(StatusSample(t, msg.stack, msg.previous_stack, msg.transition_progress))
        elif m.schema == CONTROLLER_EVENT:
            events.append(Event(t, contract_word(msg, "kind"), msg.stack, msg.previous_stack, msg.detail))
    # the narrow contract: why the robot held is on its RobotStatus, published at the state it is about
    states = [replace(s, hold_reason=reasons.at(s.seq)) if s.holding and not s.hold_reason else s for s in states]
    duration = (stats.message_end_time - stats.message_start_time) / 1e9 if stats else 0.0
    shares = chunk_shares(log)
    for channel in log.channels:
        if shares:
            channels[channel.topic].file_bytes = shares.get(channel.id, 0.0)
    return LogInfo(
        log.path,
        start_ns,
        duration,
        list(channels.values()),
        log.metadata(),
        [a.name for a in log.summary.attachment_indexes],
        cycle_stats(states, answers),
        stack_timeline(statuses, events),
        log.path.stat().st_size,
    )


def recorded_model(info: LogInfo) -> str | None:
    """The arm that ran, as the recorder wrote it (its robot's model: a name or a description's path); None for a log
    of a recorder from before there were other arms."""
    return info.metadata.get("recorder", {}).get("model") or None


def _mb(n: float | None) -> str:
    return "-" if n is None else f"{n / 1e6:.2f} MB"


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f} ms"


def _format_cycles(c: CycleStats) -> list[str]:
    lines = [
        f"cycles ({c.states} joint states, nominal 3 ms):",
        f"  period (wall)   median {_ms(c.period_median_ms)}  p99 {_ms(c.period_p99_ms)}  "
        f"max {_ms(c.period_max_ms)}   sim period median {_ms(c.sim_period_ms)}",
        f"  lateness        p99 {_ms(c.lateness_p99_ms)}  max {_ms(c.lateness_max_ms)}  "
        f"late cycles (> 4.5 ms) {c.late_cycles}  lost states (seq gaps) {c.lost_states}",
        f"  command answer  {c.answered}/{c.states} states answered  median {_ms(c.response_median_ms)}  "
        f"p99 {_ms(c.response_p99_ms)}  missed 3 ms deadlines {c.missed_deadlines} "
        f"({c.missed_deadlines_percent:.3f} %) during the run, {c.missed_at_stop} states after the last answer "
        "(the controller stopped)",
    ]
    if c.robot_round_trip_median_ms is not None:
        lines.append(
            f"  at the robot    round trip median {_ms(c.robot_round_trip_median_ms)}  "
            f"p99 {_ms(c.robot_round_trip_p99_ms)}  answers not applied in the next cycle "
            f"{c.not_applied_next_cycle}"
        )
    lines.append(f"  watchdog holds  {len(c.holds)} during the run")
    for hold in c.holds:
        lines.append(
            f"    at {hold.t:8.3f} s (sim {hold.sim_t:.3f} s) for {_held(hold)}: {hold.reason or 'no reason given'}"
        )
    if c.stop_hold is not None:
        hold = c.stop_hold
        lines.append(f"  hold at stop    at {hold.t:8.3f} s for {_held(hold)}: {hold.reason or 'no reason given'}")
    return lines


def _held(hold: Hold) -> str:
    return "until the end" if hold.duration_s is None else f"{hold.duration_s:.3f} s"


def _format_timeline(timeline: StackTimeline) -> list[str]:
    lines = ["stack timeline:"]
    for seg in timeline.segments:
        lines.append(f"  {seg.start_s:8.3f} - {seg.end_s:8.3f} s  ({seg.end_s - seg.start_s:7.3f} s)  {seg.stack}")
    for tr in timeline.transitions:
        took = "unfinished" if tr.duration_s is None else f"{tr.duration_s:.3f} s"
        lines.append(f"  transition at {tr.start_s:8.3f} s: {tr.previous_stack} -> {tr.stack} ({took})")
    for ev in timeline.events:
        lines.append(f"  event at {ev.t:8.3f} s: {ev.kind} {ev.previous_stack} -> {ev.stack} {ev.detail}".rstrip())
    infeasible = infeasible_count(timeline)
    if infeasible:
        lines.append(f"  infeasible QP  {infeasible} episode(s): the controller held (the events above name the rows)")
    return lines


def infeasible_count(timeline: StackTimeline) -> int:
    """The controller's "infeasible" events: one per run of cycles whose QP failed (esb_controller.cycle)."""
    return sum(1 for ev in timeline.events if ev.kind == "infeasible")


def format_info(info: LogInfo) -> str:
    total = sum(c.count for c in info.channels)
    payload = sum(c.payload_bytes for c in info.channels)
    lines = [
        f"file: {info.path}",
        f"model: {recorded_model(info) or 'unknown (not recorded)'}",
        f"duration: {info.duration_s:.3f} s, {total} messages, "
        f"{len(info.channels)} channels, {len(info.attachments)} attachments",
        f"size: {_mb(info.file_bytes)} on disk, {_mb(payload)} of message payload "
        "(IN FILE: each topic's share of the compressed chunks)",
    ]
    width = max([len(c.topic) for c in info.channels] + [5])
    lines.append(
        f"{'TOPIC':<{width}}  {'SCHEMA':<24} {'COUNT':>7} {'RATE':>9} {'PAYLOAD':>11} {'IN FILE':>11}  LARGEST GAP"
    )
    for c in info.channels:
        bad = f"  ({c.malformed} malformed)" if c.malformed else ""
        lines.append(
            f"{c.topic:<{width}}  {c.schema or '(raw)':<24} {c.count:>7} {c.rate_hz:>6.1f} Hz "
            f"{_mb(c.payload_bytes):>11} {_mb(c.file_bytes):>11}  "
            f"{c.largest_gap_s * 1e3:9.1f} ms at {c.largest_gap_at_s:.3f} s{bad}"
        )
    lines += _format_cycles(info.cycles) if info.cycles else ["cycles: no joint states in this log"]
    timeline = info.timeline
    if timeline.segments or timeline.events:
        lines += _format_timeline(timeline)
    else:
        lines.append("stack timeline: no controller status or events in this log")
    if summary := info.metadata.get("recording_summary"):
        # older recorders counted what their own queue dropped; the loss on the way is in "lost states" above
        dropped = f"{summary['dropped_messages']} dropped, " if "dropped_messages" in summary else ""
        lines.append(
            f"recorder: {summary.get('messages', '?')} messages, {dropped}"
            f"unknown keys {summary.get('unknown_keys', '[]')}"
        )
    else:
        lines.append("recorder: no end-of-recording summary (recording not finished cleanly?)")
    if rec := info.metadata.get("recorder"):
        lines.append(f"software: esb-stack {rec.get('software_version', '?')}, started {rec.get('start_time', '?')}")
    return "\n".join(lines)
