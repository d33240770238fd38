"""`esb log recover`: rewrite a truncated or damaged MCAP file into a valid, indexed one.

The input is scanned record by record (it has no usable footer or index): complete chunks are
decompressed and their records kept; the cut-off last chunk is decompressed as far as its bytes
go, so even the messages of a partly written chunk survive. Schemas, channels, messages,
metadata and attachments are written again in their original order.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from esb_runtime.commands import CliError
from esb_tools.logs.read import MAGIC

_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length


@dataclass
class RecoveryReport:
    source: Path
    output: Path
    schemas: int = 0
    channels: int = 0
    messages: int = 0
    metadata: int = 0
    attachments: int = 0
    orphan_messages: int = 0  # messages whose channel definition was lost
    damaged_chunks: int = 0
    truncated: bool = False
    notes: list[str] = field(default_factory=list)

    def describe(self) -> str:
        state = "truncated" if self.truncated else "complete"
        lines = [
            f"recovered {self.source} ({state}) -> {self.output}: {self.messages} messages, "
            f"{self.channels} channels, {self.schemas} schemas, {self.metadata} metadata, "
            f"{self.attachments} attachments"
        ]
        if self.orphan_messages:
            lines.append(f"dropped {self.orphan_messages} messages whose channel was lost")
        if self.damaged_chunks:
            lines.append(f"skipped {self.damaged_chunks} damaged chunks")
        lines += self.notes
        return "\n".join(lines)


def _parse_records(data: bytes) -> Iterator[McapRecord]:
    """Records of a byte string (chunk contents or one record), stopping quietly where it ends."""
    reader = StreamReader(io.BytesIO(data), skip_magic=True, record_size_limit=len(data))
    try:
        yield from reader.records
    except (McapError, EOFError, struct.error, ValueError, zstandard.ZstdError):
        return  # end of the data, or a record cut in half


def _partial_chunk(body: bytes) -> Iterator[McapRecord]:
    """Records of a chunk whose bytes end early: decompress the available prefix."""
    try:
        offset = 8 + 8 + 8 + 4  # start/end time, uncompressed size, crc
        (name_len,) = struct.unpack_from("<I", body, offset)
        compression = body[offset + 4 : offset + 4 + name_len].decode()
        data = body[offset + 4 + name_len + 8 :]
    except (struct.error, UnicodeDecodeError):
        return
    if compression == "zstd":
        try:
            data = zstandard.ZstdDecompressor().decompressobj().decompress(data)
        except zstandard.ZstdError:
            return
    elif compression:
        return  # lz4 prefixes are not decoded here
    yield from _parse_records(data)


def scan(f: io.BufferedReader, report: RecoveryReport) -> Iterator[McapRecord]:
    if f.read(len(MAGIC)) != MAGIC:
        raise CliError(f"{report.source}: not an MCAP file (bad magic bytes)")
    while True:
        head = f.read(_RECORD_HEAD.size)
        if len(head) < _RECORD_HEAD.size:
            report.truncated = True
            return
        opcode, length = _RECORD_HEAD.unpack(head)
        body = f.read(length)
        if len(body) < length:
            report.truncated = True
            if opcode == Opcode.CHUNK:
                yield from _partial_chunk(body)
            return
        if opcode == Opcode.FOOTER:
            return
        if opcode == Opcode.DATA_END:
            continue  # the summary after it is rebuilt by the writer
        records = list(_parse_records(head + body))
        if opcode == Opcode.CHUNK and not records:
            report.damaged_chunks += 1
        yield from records


def recover(source: Path, output: Path) -> RecoveryReport:
    if not source.is_file():
        raise CliError(f"{source}: no such file")
    if output.resolve() == source.resolve():
        raise CliError("the output file must differ from the input; pass -o OUT")
    if output.exists():
        raise CliError(f"{output} already exists; pass another -o OUT")
    report = RecoveryReport(source, output)
    schema_ids: dict[int, int] = {}  # input id -> output id
    channel_ids: dict[int, int] = {}
    with source.open("rb") as f, output.open("xb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD, index_types=IndexType.ALL)
        writer.start(profile="", library="esb log recover")
        for record in scan(f, report):
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                report.schemas += 1
            elif isinstance(record, Channel) and record.id not in channel_ids:
                schema_id = schema_ids.get(record.schema_id, 0)
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_id, dict(record.metadata)
                )
                report.channels += 1
            elif isinstance(record, Message):
                channel_id = channel_ids.get(record.channel_id)
                if channel_id is None:
                    report.orphan_messages += 1
                    continue
                writer.add_message(channel_id, record.log_time, record.data, record.publish_time, record.sequence)
                report.messages += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
                report.metadata += 1
            elif isinstance(record, Attachment):
                writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
                report.attachments += 1
        writer.finish()
    if report.truncated:
        report.notes.append("the input ended early: everything after its last complete record is gone")
    return report
