"""esb_runtime.kinds: every value of esb.proto's enums has one word and back, and a word that is none is refused
with the known ones named."""

from __future__ import annotations

import pytest

from esb_controller.requests import Event
from esb_core.stack_analysis import UNDEFINED
from esb_runtime import kinds
from esb_runtime.msgs import esb_pb2 as pb


@pytest.mark.parametrize("enum", [pb.EventKind.DESCRIPTOR, pb.Relation.DESCRIPTOR, pb.JointMode.DESCRIPTOR])
def test_every_value_has_a_word_and_back(enum):
    for v in enum.values:
        if v.number:
            assert kinds.value(enum, kinds.word(enum, v.number)) == v.number
    assert kinds.word(enum, 0) == "" and kinds.word(enum, 99) == "unknown(99)"
    with pytest.raises(ValueError, match=f"is not a {enum.name}: use one of"):
        kinds.value(enum, "no such word")


def test_the_words_are_the_ones_the_controller_and_the_analysis_use():
    events = ("stack", "stack_rejected", "task_added", "task_removed", "resync", "hold")
    assert [kinds.word(pb.EventKind.DESCRIPTOR, kinds.event_kind(e)) for e in events] == list(events)
    assert Event("stack", "p1", "empty", "").kind in events
    for relation in ("orthogonal", "independent", "dependent", UNDEFINED):
        assert kinds.word(pb.Relation.DESCRIPTOR, kinds.relation(relation)) == relation
    assert kinds.word(pb.JointMode.DESCRIPTOR, pb.JOINT_MODE_TORQUE) == "torque"
