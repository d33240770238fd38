"""The scene on the live view: a Foxglove client that connects to a running recorder (`--foxglove PORT`) is
advertised esb/iiwa/scene (foxglove.SceneUpdate) and, subscribed, receives the whole scene within the republishing
period, although it connected after the first one went out."""

from __future__ import annotations

import json
import struct
import time

import pytest
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from test_log_foxglove_live import MESSAGE_DATA, _connect, live  # noqa: F401 -- the fixture is used by name

from esb_recorder.scene_publisher import SCENE_PERIOD_S, scene_key
from esb_runtime.scene_entities import link_entity_id

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_a_late_live_viewer_gets_the_whole_scene(live) -> None:  # noqa: F811
    port, recorder = live
    key = scene_key("iiwa")
    with _connect(port, recorder) as ws:
        channels: dict[str, dict] = {}
        end = time.monotonic() + 20
        while key not in channels and time.monotonic() < end:
            msg = ws.recv(timeout=10)
            if isinstance(msg, str) and (data := json.loads(msg))["op"] == "advertise":
                channels.update({c["topic"]: c for c in data["channels"]})
        assert key in channels, f"{key} not advertised; channels: {sorted(channels)}"
        assert channels[key]["schemaName"] == "foxglove.SceneUpdate" and channels[key]["encoding"] == "protobuf"
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": channels[key]["id"]}]}))
        full: SceneUpdate | None = None
        end = time.monotonic() + 4 * SCENE_PERIOD_S  # a loaded machine: a few periods
        while full is None and time.monotonic() < end:
            frame = ws.recv(timeout=4 * SCENE_PERIOD_S)
            if isinstance(frame, bytes) and struct.unpack_from("<BI", frame) == (MESSAGE_DATA, 3):
                update = SceneUpdate.FromString(frame[13:])
                if link_entity_id("link1") in {e.id for e in update.entities}:
                    full = update
        assert full is not None, "no whole scene reached the live viewer"
        assert {"tag", "camera_frustum"} <= {e.id for e in full.entities}
