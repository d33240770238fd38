"""The words of esb.proto's enums (EventKind, Relation, JointMode): one place that maps each to the word the code,
the logs' text and the CLI use ("task_added", "dependent", "torque").

The word of a value is its name without the enum's prefix, in lower case (EVENT_KIND_TASK_ADDED: "task_added");
UNSPECIFIED is "". Works on any enum descriptor, so a log tool can read the enums of the schema a log was written
with (esb_tools.logs.contract.word).
"""

from __future__ import annotations

from typing import cast

from google.protobuf.descriptor import EnumDescriptor

from esb_runtime.msgs import esb_pb2 as pb


def _prefix(enum: EnumDescriptor) -> str:
    return enum.values_by_number[0].name.removesuffix("UNSPECIFIED")


def word(enum: EnumDescriptor, value: int) -> str:
    """The word of `value` ("" for unspecified; "unknown(N)" for a number the enum does not have)."""
    found = enum.values_by_number.get(value)
    if found is None:
        return f"unknown({value})"
    return "" if value == 0 else found.name.removeprefix(_prefix(enum)).lower()


def value(enum: EnumDescriptor, text: str) -> int:
    """The value of a word; ValueError naming the known words otherwise."""
    found = enum.values_by_name.get(_prefix(enum) + text.upper())
    if found is None or found.number == 0:
        known = ", ".join(word(enum, v.number) for v in enum.values if v.number)
        raise ValueError(f"{text[:40]!r} is not a {enum.name}: use one of {known}")
    return int(found.number)


def event_kind(text: str) -> pb.EventKind:
    """The EventKind of a controller event's word ("stack", "task_added", ...)."""
    return cast(pb.EventKind, value(pb.EventKind.DESCRIPTOR, text))


def relation(text: str) -> pb.Relation:
    """The Relation of a Table I word ("orthogonal", "independent", "dependent", "undefined")."""
    return cast(pb.Relation, value(pb.Relation.DESCRIPTOR, text))
