"""Two recordings of one deterministic run compared bit for bit: the messages of each topic by header.seq, with the
wall-clock fields cleared (esb_inprocess.compare; tests/test_lockstep_determinism.py under `esb up --lockstep`,
tests/test_docker_lockstep.py under `docker compose`)."""

from __future__ import annotations

import itertools
from pathlib import Path

from esb_inprocess.compare import fields_that_differ, without_wall_time
from esb_runtime import topics
from esb_tools.logs.read import LogFile

STATES = (topics.JOINT_STATE, topics.JOINT_COMMAND, topics.CONTROLLER_STATUS)  # one per cycle
TAGS = {True: topics.TAG_DETECTION, False: topics.TRUE_TAG}  # one per frame, with and without the camera


def recorded_bits(log: Path, compared: tuple[topics.Topic, ...], until: float, robot: str = topics.DEFAULT_ROBOT):
    """({topic name: {seq: serialised message without its wall-clock fields}} up to `until` - 0.1 s of simulation
    time, the cycles in which the look-at task "v" steered (in the stack, with a measurement))."""
    out: dict[str, dict[int, bytes]] = {t.name: {} for t in compared}
    by_key = {t.key(robot): t for t in compared}
    looking = 0
    with LogFile(log) as recording:
        for m in recording.messages(list(by_key)):
            msg = m.decoded
            assert msg is not None, m.topic
            if msg.header.stamp > until - 0.1:  # after the end each run stops at its own moment
                continue
            if type(msg).__name__ == "ControllerStatus":  # decoded with the log's own schema, not esb_pb2
                looking += any(t.name == "v" and t.priority >= 0 and not t.suspended for t in msg.tasks)
            seq = msg.header.seq
            assert seq not in out[by_key[m.topic].name], (m.topic, seq)  # recorded once
            out[by_key[m.topic].name][seq] = without_wall_time(msg)
    return out, looking


def gaps(seqs: list[int]) -> list[tuple[int, int]]:
    """The runs of seq numbers missing between the first and the last, as (first missing, last missing)."""
    return [(x + 1, y - 1) for x, y in itertools.pairwise(seqs) if y > x + 1]


def assert_same_bits(first: dict, second: dict, compared: tuple[topics.Topic, ...], until: float) -> None:
    """Every message of each topic up to `until` - 0.1 s in both recordings, none missing, and each equal."""
    cycles = int((until - 0.1) / 0.003) + 1  # from cycle 0, the simulator's first state (seq 0 or 1)
    frames = cycles // 11  # the camera's 30 Hz: a frame every 11 cycles
    for topic in compared:
        a, b = first[topic.name], second[topic.name]
        common = sorted(set(a) & set(b))
        expected = frames if topic in TAGS.values() else cycles
        # all of them: one less only where the first is seq 1 (or a frame fell just past the end)
        missing = {run: gaps(sorted(seqs)) for run, seqs in (("first", a), ("second", b))}
        assert len(common) >= expected - 1, (topic.name, len(a), len(b), expected, missing)
        assert max(common) - min(common) + 1 == len(common), (topic.name, min(common), max(common))  # no gap
        differing = [seq for seq in common if a[seq] != b[seq]]
        assert not differing, (
            f"{topic.name}: {len(differing)} of {len(common)} messages differ, the first with seq {differing[0]}: "
            f"{fields_that_differ(topic, a[differing[0]], b[differing[0]])}"
        )
        print(f"{topic.name}: {len(common)} messages identical ({len(a)} and {len(b)} recorded)")
