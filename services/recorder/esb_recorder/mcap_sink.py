"""MCAP file writer of the recorder: one channel per concrete Zenoh key, payloads stored as given.

Each known key gets the protobuf FileDescriptorSet of its message type as schema (or of the type the
recorder stores it as: the camera's compressed images, esb_runtime.images); a key that
esb_runtime.topics does not know is stored as raw bytes without schema. ``flush()`` closes the
open chunk and fsyncs, so a crash loses only what arrived since the last flush.
"""

from __future__ import annotations

import json
import mimetypes
import os
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from google.protobuf.message import Message
from mcap.writer import CompressionType, IndexType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from esb_runtime import topics

RAW_ENCODING = "application/octet-stream"  # message encoding of keys without a known type


@dataclass
class ChannelCounts:
    messages: int = 0
    bytes: int = 0


@dataclass
class McapSink:
    path: Path
    chunk_size: int = 1024 * 1024
    counts: dict[str, ChannelCounts] = field(default_factory=dict)  # per key
    unknown_keys: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "xb")  # noqa: SIM115 -- closed by finish(); "x": never overwrite a run
        self._writer = Writer(
            self._file,
            chunk_size=self.chunk_size,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL,
        )
        self._writer.start(profile="", library=f"esb-recorder/{software_version()}")
        self._schemas: dict[str, int] = {}  # message full name -> schema id
        self._channels: dict[str, int] = {}  # key -> channel id

    def _channel(self, key: str, message: type[Message] | None) -> int:
        channel_id = self._channels.get(key)
        if channel_id is not None:
            return channel_id
        topic = topics.topic_for_key(key)
        message = message or (topic.message if topic is not None else None)
        if message is None:
            self.unknown_keys.add(key)
            channel_id = self._writer.register_channel(key, RAW_ENCODING, schema_id=0)
        else:  # a topic's key, or a channel the recorder writes itself (its scene) with its message type
            name = message.DESCRIPTOR.full_name
            schema_id = self._schemas.get(name)
            if schema_id is None:
                fds = build_file_descriptor_set(message).SerializeToString()
                schema_id = self._writer.register_schema(name, "protobuf", fds)
                self._schemas[name] = schema_id
            channel_id = self._writer.register_channel(
                key, "protobuf", schema_id, metadata={"topic": topic.name if topic else key.rsplit("/", 1)[-1]}
            )
        self._channels[key] = channel_id
        self.counts[key] = ChannelCounts()
        return channel_id

    def write(
        self, key: str, payload: bytes, attachment: bytes | None, receive_ns: int, message: type[Message] | None = None
    ) -> None:
        """Store one sample; `message`: the type of `payload` when it is not the topic's (None: the topic's)."""
        parsed = topics.parse_attachment(attachment)
        seq, publish_ns = (parsed[0], parsed[2]) if parsed else (0, receive_ns)
        channel_id = self._channel(key, message)
        self._writer.add_message(
            channel_id, log_time=receive_ns, data=payload, publish_time=publish_ns, sequence=seq & 0xFFFFFFFF
        )  # MCAP sequence is uint32
        counts = self.counts[key]
        counts.messages += 1
        counts.bytes += len(payload)

    def add_metadata(self, name: str, data: dict[str, object]) -> None:
        self._writer.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v) for k, v in data.items()})

    def add_attachment(self, path: Path, log_time_ns: int) -> None:
        media_type = mimetypes.guess_type(path.name)[0] or _MEDIA_TYPES.get(path.suffix, "application/octet-stream")
        self._writer.add_attachment(
            create_time=int(path.stat().st_mtime_ns),
            log_time=log_time_ns,
            name=path.name,
            media_type=media_type,
            data=path.read_bytes(),
        )

    def flush(self) -> None:
        self._writer.flush()  # finishes the open chunk and flushes the stream
        os.fsync(self._file.fileno())

    def finish(self) -> None:
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()


_MEDIA_TYPES = {
    ".yaml": "application/yaml",
    ".yml": "application/yaml",
    ".json5": "application/json5",
    ".mjcf": "application/xml",
}


def software_version() -> str:
    try:
        return version("esb-stack")
    except PackageNotFoundError:
        return "unknown"
