"""docs/foxglove/esb-layout.json names channels the logs have and fields their messages have: every topic of its
panels is a key esb_runtime.topics defines (for the iiwa) or the recorder's scene channel, and every field a plot
or the 3D panel reads is a field of that topic's message."""

from __future__ import annotations

import json
import re
from pathlib import Path

from google.protobuf.descriptor import Descriptor

from esb_recorder.scene_publisher import scene_key
from esb_runtime import topics

LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove" / "esb-layout.json"
ROBOT = "iiwa"
_PATH = re.compile(r'^"(?P<topic>[^"]+)"(?P<fields>.*)$')  # "esb/iiwa/...".a[:]{name=="p1"}.b


def _message(topic: str) -> Descriptor | None:
    if topic == scene_key(ROBOT):
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

        return SceneUpdate.DESCRIPTOR
    known = topics.topic_for_key(topic)
    return known.message.DESCRIPTOR if known is not None and topic == known.key(ROBOT) else None


def _fields_exist(descriptor: Descriptor, fields: str) -> bool:
    """Whether a message path's fields (".tasks[:]{name==\"p1\"}.h") name fields of the message, level by level."""
    names = [n for n in re.sub(r"\[[^\]]*\]|\{[^}]*\}", "", fields).split(".") if n]
    for name in names:
        field = descriptor.fields_by_name.get(name)
        if field is None:
            return False
        if field.message_type is not None:
            descriptor = field.message_type
    return True


def test_the_layout_names_logged_topics_and_fields() -> None:
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    named: list[str] = [*panels["3D!scene"]["topics"]]
    image = panels["Image!camera"]["imageMode"]
    named += [image["imageTopic"], image["calibrationTopic"]]
    paths = [p["value"] for key, panel in panels.items() if key.startswith("Plot!") for p in panel["paths"]]
    paths.append(panels["RawMessages!detection"]["topicPath"])
    assert len(paths) > 10
    for path in paths:
        match = _PATH.match(path)
        assert match, f"{path}: not a quoted topic and its fields"
        named.append(match["topic"])
        descriptor = _message(match["topic"])
        assert descriptor is not None and _fields_exist(descriptor, match["fields"]), path
    for topic in named:
        assert _message(topic) is not None, f"the layout names {topic}, which no log has"
    assert scene_key(ROBOT) in named
    # the panels the layout places are the panels it configures
    placed = re.findall(r'"([A-Za-z0-9]+![A-Za-z0-9]+)"', json.dumps(layout["layout"]))
    assert sorted(placed) == sorted(panels)
