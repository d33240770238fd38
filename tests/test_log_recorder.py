"""The real recorder process records a synthetic run over real Zenoh; the `esb log` commands read it."""

from __future__ import annotations

import json
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap_protobuf.decoder import DecoderFactory

from esb_recorder.scene_publisher import scene_key
from esb_runtime import topics
from esb_runtime.session import SessionConfig, open_session
from esb_testing.synthetic_log import SyntheticRun
from esb_tools.logs.plot import DPI, FIGURES

pytestmark = pytest.mark.integration
RUN_S = 3.0
SCENE_KEY = scene_key("iiwa")
RECORDED_MODEL = "xarm7"  # the recorder takes the model from the system file: not the default, to show it does


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def esb(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "esb_supervisor", *args], capture_output=True, text=True, timeout=120, env=env
    )


def start_recorder(path: Path, endpoint: str, *extra: str, model: str | None = None) -> subprocess.Popen:
    # the synthetic run publishes under esb/iiwa/: the key namespace stays that whatever model the file names
    system = path.with_name(path.stem + ".system.json")  # the robot's model is what the recorder writes down
    system.write_text(json.dumps({"robots": [{"name": "iiwa", **({"model": model} if model else {})}]}))
    env = dict(os.environ)
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "esb_recorder",
            "--config",
            str(system),
            "--connect",
            endpoint,
            "--log",
            str(path),
            *extra,
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def publish_run(endpoint: str, duration_s: float) -> Counter[str]:
    with open_session(SessionConfig(connect=[endpoint])) as session:
        return SyntheticRun(duration_s=duration_s, reliable=True).publish(session)


@pytest.fixture(scope="module")
def router() -> str:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    with open_session(SessionConfig(mode="router", listen=[endpoint], connect=[])):
        yield endpoint


@pytest.fixture(scope="module")
def recording(router: str, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Counter[str]]:
    tmp = tmp_path_factory.mktemp("rec")
    config = tmp / "run_config.json"
    config.write_text(json.dumps({"scenario": "paper", "lockstep": True, "until": 3.0}))
    scenario = tmp / "scenario.yaml"
    scenario.write_text("name: paper\ntimeline: []\n")
    path = tmp / "run.mcap"
    # --images raw: payloads stored as published, as every log before compressed images (test_recorder_images)
    proc = start_recorder(
        path, router, "--config-json", str(config), "--attach", str(scenario), "--images", "raw", model=RECORDED_MODEL
    )
    try:
        sent = publish_run(router, RUN_S)
        time.sleep(0.5)  # the last samples reach the recorder
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    return path, sent


def test_recorded_file_has_schemas_counts_and_decodes(recording: tuple[Path, Counter[str]]) -> None:
    path, sent = recording
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes, "file must be chunked and indexed"
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        counts: Counter[str] = Counter()
        sequences: dict[str, list[int]] = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(
            topics=[k for k in sent if topics.topic_for_key(k)]
        ):
            assert schema is not None and schema.encoding == "protobuf"
            assert channel.message_encoding == "protobuf"
            assert schema.name == topics.topic_for_key(channel.topic).schema_name
            assert decoded.DESCRIPTOR.full_name == schema.name
            assert message.publish_time <= message.log_time + 1_000_000_000  # same host, wall clocks
            counts[channel.topic] += 1
            sequences.setdefault(channel.topic, []).append(message.sequence)
        # the keys topics does not know, but for the recorder's own scene channel (test_scene_recorded)
        raw = [c for c in summary.channels.values() if topics.topic_for_key(c.topic) is None and c.topic != SCENE_KEY]
        assert [c.topic for c in raw] == ["esb/iiwa/debug/raw"] and all(c.schema_id == 0 for c in raw)
        raw_count = summary.statistics.channel_message_counts[raw[0].id]
        per_topic = {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = [a.name for a in reader.iter_attachments()]
    assert {k: v for k, v in sent.items() if topics.topic_for_key(k)} == {
        k: counts[k] for k in sent if topics.topic_for_key(k)
    }
    assert raw_count == sent["esb/iiwa/debug/raw"]
    assert sorted(sequences["esb/iiwa/joint_state"]) == list(range(1, sent["esb/iiwa/joint_state"] + 1))
    assert per_topic["esb/iiwa/status/recorder"] >= 2  # the recorder's own ServiceStatus
    assert metadata["run_config"]["scenario"] == "paper"
    assert metadata["recorder"]["software_version"] and "record" in metadata["recorder"]["command_line"]
    assert metadata["recorder"]["model"] == RECORDED_MODEL
    summary_md = metadata["recording_summary"]
    assert json.loads(summary_md["unknown_keys"]) == ["esb/iiwa/debug/raw"]
    assert json.loads(summary_md["message_counts"])["esb/iiwa/joint_state"] == sent["esb/iiwa/joint_state"]
    assert attachments == ["scenario.yaml"]


def test_log_info_reports_channels_cycles_and_timeline(recording: tuple[Path, Counter[str]]) -> None:
    path, sent = recording
    result = esb("log", "info", str(path))
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert out.splitlines()[1] == f"model: {RECORDED_MODEL}"
    n_states = sent["esb/iiwa/joint_state"]
    assert f"esb/iiwa/joint_state        esb.JointState            {n_states:>6}" in out
    assert f"cycles ({n_states} joint states" in out
    assert "watchdog holds  1" in out
    assert "at the robot    round trip median 0.500 ms  p99 0.500 ms  answers not applied in the next cycle 0" in out
    assert "p1 < v -> p1 < z3 < v" in out
    assert 'unknown keys ["esb/iiwa/debug/raw"]' in out
    result = esb("log", "info", str(path), "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["model"] == RECORDED_MODEL


def test_log_plot_writes_pngs_of_the_expected_size(recording: tuple[Path, Counter[str]], tmp_path: Path) -> None:
    path, _ = recording
    result = esb("log", "plot", str(path), "-o", str(tmp_path))
    assert result.returncode == 0, result.stderr
    for name, (w_in, h_in) in FIGURES.items():
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert struct.unpack(">II", data[16:24]) == (int(w_in * DPI), int(h_in * DPI))
        assert len(data) > 20_000  # axes, lines and labels, not an empty canvas


def test_log_export_and_cat(recording: tuple[Path, Counter[str]], tmp_path: Path) -> None:
    path, sent = recording
    result = esb("log", "export", str(path), "--csv", str(tmp_path))
    assert result.returncode == 0, result.stderr
    lines = (tmp_path / "esb_iiwa_joint_state.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert {"log_time_ns", "header.seq", "position_0", "position_6", "holding"} <= set(header)
    assert len(lines) == 1 + sent["esb/iiwa/joint_state"]
    status_header = (tmp_path / "esb_iiwa_controller_status.csv").read_text().splitlines()[0].split(",")
    assert {"tasks_0.name", "tasks_2.h", "joint_limit_h_13"} <= set(status_header)

    result = esb("log", "cat", str(path), "--topic", "controller_status", "--limit", "5")
    assert result.returncode == 0, result.stderr
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(rows) == 5 and all(r["topic"] == "esb/iiwa/controller/status" for r in rows)
    assert rows[0]["message"]["stack"] == "p1 < v" and len(rows[0]["message"]["joint_limit_h"]) == 14
    image = json.loads(esb("log", "cat", str(path), "--topic", "esb/iiwa/camera/image", "--limit", "1").stdout)
    assert image["message"]["width"] == 320 and image["message"]["data"] == "<230400 bytes>"


def test_recover_keeps_messages_before_a_cut(recording: tuple[Path, Counter[str]], tmp_path: Path) -> None:
    path, _ = recording
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with path.open("rb") as f:
        messages = list(make_reader(f).iter_messages(log_time_order=False))
    # The file stores messages in arrival order: those fully inside the first 60 % are "before the cut".
    before_cut = _messages_in_prefix(path, len(data) * 0.6)
    out = tmp_path / "recovered.mcap"
    result = esb("log", "recover", str(cut), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert "truncated" in result.stdout
    with out.open("rb") as f:
        recovered = list(make_reader(f).iter_messages())
    assert len(recovered) >= 0.9 * before_cut
    assert len(recovered) < len(messages)
    assert esb("log", "info", str(out)).returncode == 0


def _messages_in_prefix(path: Path, size: float) -> int:
    """Messages of the chunks inside the first ``size`` bytes, prorated for the chunk that is cut."""
    total = 0.0
    with path.open("rb") as f:
        for index in make_reader(f).get_summary().chunk_indexes:
            f.seek(index.chunk_start_offset + 9)  # past opcode and record length
            n = sum(isinstance(r, Message) for r in breakup_chunk(Chunk.read(ReadDataStream(f))))
            start, length = index.chunk_start_offset, index.chunk_length
            total += n * min(max((size - start) / length, 0.0), 1.0)
    return int(total)


def test_sigkill_leaves_a_recoverable_file_losing_about_a_second(router: str, tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = start_recorder(path, router)
    try:
        sent = publish_run(router, 3.0)
        kill_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        proc.stdout.close()
        proc.stderr.close()
    info = esb("log", "info", str(path))
    assert info.returncode == 2 and "truncated" in info.stderr and "esb log recover" in info.stderr
    assert "Traceback" not in info.stderr
    out = tmp_path / "recovered.mcap"
    result = esb("log", "recover", str(path), "-o", str(out))
    assert result.returncode == 0, result.stderr
    with out.open("rb") as f:
        states = [m for _, c, m in make_reader(f).iter_messages(topics=["esb/iiwa/joint_state"])]
    assert states, "nothing recovered"
    lost_s = (kill_ns - states[-1].publish_time) / 1e9
    assert lost_s < 1.6, f"lost the last {lost_s:.2f} s"
    # every state published up to then is in the file: nothing but the tail is lost
    assert sorted(m.sequence for m in states) == list(range(1, len(states) + 1))
    assert len(states) >= sent["esb/iiwa/joint_state"] - 1.6 / 0.003


@pytest.mark.parametrize(
    "make, expected",
    [
        (lambda p: None, "no such file"),
        (lambda p: p.write_text("not an mcap file at all"), "not an MCAP file"),
        (lambda p: p.write_bytes(b"\x89MCAP0\r\n" + b"\x01" * 40), "truncated"),
    ],
)
def test_bad_input_gets_one_line_error(tmp_path: Path, make, expected: str) -> None:
    path = tmp_path / "input.mcap"
    make(path)
    for command in (
        ["log", "info"],
        ["log", "cat"],
        ["log", "plot", "-o", str(tmp_path / "p")],
        ["log", "export", "--csv", str(tmp_path / "c")],
    ):
        result = esb(*command[:2], str(path), *command[2:])
        assert result.returncode == 2
        assert expected in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_unknown_topic_and_recover_of_non_mcap(recording: tuple[Path, Counter[str]], tmp_path: Path) -> None:
    path, _ = recording
    result = esb("log", "cat", str(path), "--topic", "no_such_topic")
    assert result.returncode == 2 and "no_such_topic" in result.stderr and "esb/iiwa/joint_state" in result.stderr
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    result = esb("log", "recover", str(junk), "-o", str(tmp_path / "out.mcap"))
    assert result.returncode == 2 and "not an MCAP file" in result.stderr
    result = esb("record", "--log", str(path))
    assert result.returncode == 2 and "already exists" in result.stderr
