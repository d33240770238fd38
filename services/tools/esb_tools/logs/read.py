"""Opening a recorded MCAP file for the `esb log` commands, with one-line errors for bad input.

Messages are decoded with the schema stored in the file (not the current esb.proto), so old logs
stay readable; a payload that does not parse is yielded with ``decoded=None``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Schema
from mcap.summary import Summary
from mcap_protobuf.decoder import DecoderFactory

from esb_runtime.commands import CliError

MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class LoggedMessage:
    topic: str  # the concrete Zenoh key, e.g. esb/iiwa/joint_state
    schema: str  # message full name, "" for raw channels
    log_time: int  # receive time [ns]
    publish_time: int  # publisher wall clock from the attachment [ns]
    sequence: int
    data: bytes
    decoded: Any | None  # protobuf message, None when raw or malformed


def check_mcap_file(path: Path) -> None:
    """Raise CliError unless ``path`` is a complete MCAP file."""
    if not path.exists():
        raise CliError(f"{path}: no such file")
    if not path.is_file():
        raise CliError(f"{path}: not a file")
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise CliError(f"{path}: not an MCAP file (bad magic bytes)")
        f.seek(max(size - len(MAGIC), 0))
        tail = f.read(len(MAGIC))
    if size < 2 * len(MAGIC) or tail != MAGIC:
        raise CliError(
            f"{path}: file is truncated (no footer, e.g. the recorder was killed); "
            f"rewrite it with `esb log recover {path}`"
        )


class LogFile:
    """A complete MCAP log; use as a context manager."""

    def __init__(self, path: Path) -> None:
        check_mcap_file(path)
        self.path = path
        self._file: BinaryIO = path.open("rb")
        self._reader = SeekingReader(self._file)
        try:
            summary = self._reader.get_summary()
        except McapError as exc:
            self.close()
            raise CliError(f"{path}: damaged MCAP summary ({exc}); try `esb log recover {path}`") from exc
        if summary is None:
            self.close()
            raise CliError(f"{path}: MCAP file without summary; rewrite it with `esb log recover {path}`")
        self.summary: Summary = summary
        self._factory = DecoderFactory()
        self._decoders: dict[int, Callable[[bytes], Any] | None] = {}

    def __enter__(self) -> LogFile:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    @property
    def channels(self) -> list[Channel]:
        return sorted(self.summary.channels.values(), key=lambda c: c.topic)

    def schema_name(self, channel: Channel) -> str:
        schema = self.summary.schemas.get(channel.schema_id)
        return schema.name if schema else ""

    def resolve_topics(self, selectors: list[str]) -> list[str]:
        """Channel topics matching full keys or short topic names; CliError for an unknown one."""
        chosen: list[str] = []
        for selector in selectors:
            matches = [
                c.topic
                for c in self.channels
                if selector in (c.topic, c.metadata.get("topic"), c.topic.split("/", 2)[-1])
            ]
            if not matches:
                known = ", ".join(c.topic for c in self.channels) or "none"
                raise CliError(f"topic {selector!r} is not in {self.path}; its topics: {known}")
            chosen.extend(m for m in matches if m not in chosen)
        return chosen

    def _decoder(self, schema: Schema | None, channel: Channel) -> Callable[[bytes], Any] | None:
        if channel.id not in self._decoders:
            try:
                self._decoders[channel.id] = self._factory.decoder_for(channel.message_encoding, schema)
            except McapError:
                self._decoders[channel.id] = None
        return self._decoders[channel.id]

    def messages(self, topics: list[str] | None = None) -> Iterator[LoggedMessage]:
        """Messages in log-time order, decoded where the channel has a protobuf schema."""
        try:
            for schema, channel, message in self._reader.iter_messages(topics=topics, log_time_order=True):
                decoder = self._decoder(schema, channel)
                decoded = None
                if decoder is not None:
                    try:
                        decoded = decoder(message.data)
                    except Exception:  # malformed payload as published: keep the raw bytes only
                        decoded = None
                yield LoggedMessage(
                    channel.topic,
                    schema.name if schema else "",
                    message.log_time,
                    message.publish_time,
                    message.sequence,
                    message.data,
                    decoded,
                )
        except McapError as exc:
            raise CliError(f"{self.path}: damaged data ({exc}); try `esb log recover {self.path}`") from exc

    def metadata(self) -> dict[str, dict[str, str]]:
        return {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}


def open_log(path: str | Path) -> LogFile:
    return LogFile(Path(path))


def make_output_directory(directory: Path) -> None:
    """Create a folder for `esb log plot/export` output, or say why it cannot be."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create {directory}: {exc.strerror or exc}") from exc
