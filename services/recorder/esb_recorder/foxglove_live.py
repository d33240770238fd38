"""Live view of the recorded channels over the Foxglove WebSocket protocol (`esb record --foxglove`).

The same payloads and schemas as in the MCAP file are forwarded, one channel per key (camera images
compressed as in the file: esb_runtime.images).
The server binds the system file's recorder.foxglove_host (default 127.0.0.1; use 0.0.0.0 inside a container).
"""

from __future__ import annotations

import foxglove
from google.protobuf.message import Message
from mcap_protobuf.schema import build_file_descriptor_set

from esb_recorder.mcap_sink import RAW_ENCODING
from esb_runtime import topics

DEFAULT_PORT = 8765


class LiveView:
    def __init__(self, port: int = DEFAULT_PORT, host: str | None = None) -> None:
        self._server = foxglove.start_server(name="esb recorder", host=host or "127.0.0.1", port=port)
        self._channels: dict[str, foxglove.Channel] = {}

    @property
    def port(self) -> int:
        return self._server.port

    def _channel(self, key: str, message: type[Message] | None) -> foxglove.Channel:
        channel = self._channels.get(key)
        if channel is None:
            topic = topics.topic_for_key(key)
            message = message or (topic.message if topic is not None else None)
            if message is None:
                empty = foxglove.Schema(name="", encoding="", data=b"")
                channel = foxglove.Channel(key, schema=empty, message_encoding=RAW_ENCODING)
            else:  # a topic's key, or a channel the recorder writes itself (its scene) with its message type
                schema = foxglove.Schema(
                    name=message.DESCRIPTOR.full_name,
                    encoding="protobuf",
                    data=build_file_descriptor_set(message).SerializeToString(),
                )
                channel = foxglove.Channel(key, schema=schema, message_encoding="protobuf")
            self._channels[key] = channel
        return channel

    def log(self, key: str, payload: bytes, receive_ns: int, message: type[Message] | None = None) -> None:
        self._channel(key, message).log(payload, log_time=receive_ns)

    def close(self) -> None:
        for channel in self._channels.values():
            channel.close()
        self._server.stop()
