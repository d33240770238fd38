"""Lockstep is deterministic: the same scenario, played twice by `esb up --lockstep`, records bit-identical
joint states, joint commands, controller statuses and tag detections once the wall-clock fields are cleared.

The scenario is paper_short's with its timeline compressed to 5 s, the look-at task included: with the camera
and vision (each frame's detection applied 10 cycles after the frame, esb_controller.lockstep_tags), and with
--no-camera (the simulator's true tag pose, the same way).

Messages are matched by header.seq. In lockstep no topic drops on congestion (esb_runtime.session.declare_publisher's
`lossless`), so each run's recording holds every message: none may be missing, even on a loaded machine (where
the recorder, dropped to, once kept 283 of 2,773 states).
"""

from __future__ import annotations

import itertools
import subprocess
from pathlib import Path

import pytest
from e2e_system import compressed_paper_short, free_port, lockstep_up

from esb_runtime import topics
from esb_tools.logs.read import LogFile

UNTIL = 5.0  # [s] simulation time compared (about 1,700 cycles)
WALL_FIELDS = {  # per message type: the fields that hold wall-clock time (esb.proto)
    "JointState": ("command_latency_us",),
    "JointCommand": (),
    "ControllerStatus": ("solve_us", "receive_us", "cycle_us", "qp_solve_us"),
    "TagDetection": ("latency_ms",),
}
STATES = (topics.JOINT_STATE, topics.JOINT_COMMAND, topics.CONTROLLER_STATUS)  # one per cycle
TAGS = {True: topics.TAG_DETECTION, False: topics.TRUE_TAG}  # one per frame, with and without the camera


def _run(scenario: Path, log: Path, camera: bool) -> dict[str, dict[int, bytes]]:
    compared = (*STATES, TAGS[camera])
    result = subprocess.run(
        lockstep_up(scenario, UNTIL, log, f"tcp/127.0.0.1:{free_port()}", *([] if camera else ["--no-camera"])),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    out: dict[str, dict[int, bytes]] = {t.name: {} for t in compared}
    by_key = {t.key(): t for t in compared}
    looking = 0  # cycles in which the look-at task steered (in the stack, with a measurement)
    with LogFile(log) as recorded:
        for m in recorded.messages(list(by_key)):
            msg = m.decoded
            assert msg is not None, m.topic
            if msg.header.stamp > UNTIL - 0.1:  # after the end each run stops at its own moment
                continue
            if type(msg).__name__ == "ControllerStatus":  # decoded with the log's own schema, not esb_pb2
                looking += any(t.name == "v" and t.priority >= 0 and not t.suspended for t in msg.tasks)
            msg.header.wall_ns = 0
            for name in WALL_FIELDS[type(msg).__name__]:
                msg.ClearField(name)
            seq = msg.header.seq
            assert seq not in out[by_key[m.topic].name], (m.topic, seq)  # recorded once
            out[by_key[m.topic].name][seq] = msg.SerializeToString(deterministic=True)
    # From 1 s on v is in every stack, and it is only suspended without a recent detection.
    assert looking > 0.9 * (UNTIL - 1.1) / 0.003, f"the look-at task steered in only {looking} cycles"
    return out


def _fields_that_differ(topic: topics.Topic, a: bytes, b: bytes) -> dict[str, tuple]:
    """The fields of two serialised messages of `topic` that differ, with both values."""
    first, second = topic.message.FromString(a), topic.message.FromString(b)
    names = {f.name for f, _ in first.ListFields()} | {f.name for f, _ in second.ListFields()}
    values = {n: (getattr(first, n), getattr(second, n)) for n in sorted(names)}
    return {n: pair for n, pair in values.items() if pair[0] != pair[1]}


def _gaps(seqs: list[int]) -> list[tuple[int, int]]:
    """The runs of seq numbers missing between the first and the last, as (first missing, last missing)."""
    return [(x + 1, y - 1) for x, y in itertools.pairwise(seqs) if y > x + 1]


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.parametrize("camera", [True, False], ids=["camera_and_vision", "no_camera"])
def test_two_lockstep_runs_record_the_same_bits(tmp_path, camera):
    scenario = compressed_paper_short(tmp_path, UNTIL)
    first = _run(scenario, tmp_path / "first.mcap", camera)
    second = _run(scenario, tmp_path / "second.mcap", camera)
    cycles = int((UNTIL - 0.1) / 0.003) + 1  # from cycle 0, the simulator's first state (seq 0 or 1)
    frames = cycles // 11  # the camera's 30 Hz: a frame every 11 cycles
    for topic in (*STATES, TAGS[camera]):
        a, b = first[topic.name], second[topic.name]
        common = sorted(set(a) & set(b))
        expected = frames if topic in TAGS.values() else cycles
        # all of them: one less only where the first is seq 1 (or a frame fell just past the end)
        missing = {run: _gaps(sorted(seqs)) for run, seqs in (("first", a), ("second", b))}
        assert len(common) >= expected - 1, (topic.name, len(a), len(b), expected, missing)
        assert max(common) - min(common) + 1 == len(common), (topic.name, min(common), max(common))  # no gap
        differing = [seq for seq in common if a[seq] != b[seq]]
        assert not differing, (
            f"{topic.name}: {len(differing)} of {len(common)} messages differ, the first with seq {differing[0]}: "
            f"{_fields_that_differ(topic, a[differing[0]], b[differing[0]])}"
        )
        print(f"{topic.name}: {len(common)} messages identical ({len(a)} and {len(b)} recorded)")
