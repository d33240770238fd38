"""The recorder's live view (`esb record --foxglove PORT`), as Foxglove sees it: a real recorder process fed
over real Zenoh, and a WebSocket client speaking the Foxglove protocol. The foxglove-sdk server names it
foxglove.sdk.v1 (the same messages as the older foxglove.websocket.v1, which it refuses)."""

from __future__ import annotations

import base64
import json
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from google.protobuf import descriptor_pb2
from supervisor_support import free_port
from websockets.sync.client import connect

from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.session import SessionConfig, open_session
from esb_testing.synthetic_log import SyntheticRun

pytestmark = pytest.mark.integration
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01  # binary opcode: subscription id (u32), log time (u64), payload


@pytest.fixture()
def live(tmp_path: Path):
    """A router, a recorder serving the live view, and a synthetic run published for 20 s (or until the end)."""
    endpoint, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    with open_session(SessionConfig(mode="router", listen=[endpoint], connect=[])):
        recorder = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "esb_recorder",
                "--connect",
                endpoint,
                "--log",
                str(tmp_path / "run.mcap"),
                "--foxglove",
                str(port),
            ],
            env=dict(os.environ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        stop = threading.Event()

        def publish() -> None:
            with open_session(SessionConfig(connect=[endpoint])) as session:
                while not stop.is_set():
                    SyntheticRun(duration_s=1.0).publish(session)

        publisher = threading.Thread(target=publish, daemon=True)
        publisher.start()
        try:
            yield port, recorder
        finally:
            stop.set()
            publisher.join(10)
            recorder.terminate()
            recorder.communicate(timeout=30)


def _connect(port: int, recorder: subprocess.Popen, timeout_s: float = 20.0):
    end = time.monotonic() + timeout_s
    while True:
        assert recorder.poll() is None, recorder.communicate()
        try:
            return connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=2)
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


def test_live_view_advertises_the_topics_with_their_schemas_and_streams_them(live):
    port, recorder = live
    with _connect(port, recorder) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        info = json.loads(ws.recv(timeout=10))
        assert info["op"] == "serverInfo" and info["name"] == "esb recorder"
        key = topics.JOINT_STATE.key()
        channels: dict[str, dict] = {}
        end = time.monotonic() + 20
        while key not in channels and time.monotonic() < end:  # channels are advertised as their topics appear
            msg = json.loads(ws.recv(timeout=10))
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        state = channels[key]
        assert state["encoding"] == "protobuf" and state["schemaName"] == "esb.JointState"
        schema = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(state["schema"]))
        assert "JointState" in {m.name for f in schema.file for m in f.message_type}

        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": state["id"]}]}))
        received: list[pb.JointState] = []
        end = time.monotonic() + 20
        while len(received) < 20 and time.monotonic() < end:
            frame = ws.recv(timeout=10)
            if isinstance(frame, bytes):
                opcode, subscription, log_time = struct.unpack_from("<BIQ", frame)
                assert opcode == MESSAGE_DATA and subscription == 7 and log_time > 0
                received.append(pb.JointState.FromString(frame[13:]))
        assert len(received) == 20, "the live view streamed fewer than 20 joint states in 20 s"
        assert all(len(m.position) == 7 for m in received)
        seqs = [m.header.seq for m in received]
        assert len(set(seqs)) == len(seqs)  # distinct states, as published (the synthetic run restarts its count)
