"""`esb log export --csv` (one CSV per topic, fields flattened) and `esb log cat` (JSON lines)."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from google.protobuf import json_format
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import Message

from esb_tools.logs.read import LogFile, LoggedMessage, make_output_directory

if TYPE_CHECKING:  # the upb backend's descriptors, which messages carry at run time
    from google._upb._message import FieldDescriptor as UpbFieldDescriptor

INLINE_BYTES = 64  # longer bytes fields (image data) are shown as their size only


def _scalar(value: Any, field: FieldDescriptor | UpbFieldDescriptor) -> Any:
    if field.type == FieldDescriptor.TYPE_BYTES:
        return value.hex() if len(value) <= INLINE_BYTES else f"<{len(value)} bytes>"
    if field.type == FieldDescriptor.TYPE_ENUM and field.enum_type is not None:
        enum_value = field.enum_type.values_by_number.get(value)
        return enum_value.name if enum_value else value
    return value


def flatten(msg: Message, prefix: str = "") -> dict[str, Any]:
    """Columns of one message: nested fields as a.b, repeated as name_0, name_1, maps as name.key."""
    out: dict[str, Any] = {}
    for field in msg.DESCRIPTOR.fields:
        name = prefix + field.name
        value = getattr(msg, field.name)
        if field.message_type is not None and field.message_type.GetOptions().map_entry:
            value_field = field.message_type.fields_by_name["value"]
            for key in sorted(value):
                item = value[key]
                if value_field.message_type is not None:
                    out.update(flatten(item, f"{name}.{key}."))
                else:
                    out[f"{name}.{key}"] = _scalar(item, value_field)
        elif field.is_repeated:
            for i, item in enumerate(value):
                if field.message_type is not None:
                    out.update(flatten(item, f"{name}_{i}."))
                else:
                    out[f"{name}_{i}"] = _scalar(item, field)
        elif field.message_type is not None:
            out.update(flatten(value, name + "."))
        else:
            out[name] = _scalar(value, field)
    return out


def _row(m: LoggedMessage) -> dict[str, Any]:
    row: dict[str, Any] = {"log_time_ns": m.log_time, "publish_time_ns": m.publish_time, "sequence": m.sequence}
    if m.decoded is not None:
        row.update(flatten(m.decoded))
    else:  # raw channel or malformed payload
        row["size"] = len(m.data)
        row["data_hex"] = m.data[:INLINE_BYTES].hex()
    return row


def csv_name(topic: str) -> str:
    return topic.replace("/", "_") + ".csv"


def export_csv(log: LogFile, directory: Path) -> list[tuple[Path, int]]:
    """Write one CSV per topic into ``directory``; returns (path, rows) per file."""
    rows: dict[str, list[dict[str, Any]]] = {c.topic: [] for c in log.channels}
    for m in log.messages():
        rows[m.topic].append(_row(m))
    make_output_directory(directory)
    written = []
    for topic, topic_rows in rows.items():
        columns = list(dict.fromkeys(col for row in topic_rows for col in row)) or ["log_time_ns"]
        path = directory / csv_name(topic)
        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns, restval="")
            writer.writeheader()
            writer.writerows(topic_rows)
        written.append((path, len(topic_rows)))
    return written


def to_json(m: LoggedMessage) -> dict[str, Any]:
    """One message as a JSON object; json_format for the payload, large bytes fields as their size."""
    out: dict[str, Any] = {
        "topic": m.topic,
        "schema": m.schema,
        "log_time_ns": m.log_time,
        "publish_time_ns": m.publish_time,
        "sequence": m.sequence,
    }
    msg = m.decoded
    if msg is None:
        out["raw"] = {"size": len(m.data), "hex": m.data[:INLINE_BYTES].hex()}
        return out
    big = [
        f
        for f in msg.DESCRIPTOR.fields
        if f.type == FieldDescriptor.TYPE_BYTES and not f.is_repeated and len(getattr(msg, f.name)) > INLINE_BYTES
    ]
    if big:
        shown = type(msg)()
        shown.CopyFrom(msg)
        for f in big:
            shown.ClearField(f.name)
        msg = shown
    payload = json_format.MessageToDict(msg, preserving_proto_field_name=True)
    for f in big:
        payload[f.name] = f"<{len(getattr(m.decoded, f.name))} bytes>"
    out["message"] = payload
    return out


def cat_json_lines(log: LogFile, topics: list[str] | None, limit: int | None) -> Iterator[str]:
    for i, m in enumerate(log.messages(topics)):
        if limit is not None and i >= limit:
            return
        yield json.dumps(to_json(m))
