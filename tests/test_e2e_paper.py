"""The paper's experiment (Section VI-G) end to end: `esb up --in-process` with paper_short.yaml, read from its log.

Simulator, camera, vision, controller and recorder stepped as a lockstep run steps them, in one process (the same
recording as `esb up --lockstep`'s processes over Zenoh, tests/test_inprocess_identical.py); the player sets the
compressed timeline (empty, p1 < v at 1 s, p1 < z3 < v at 9 s, p1 < p2 < v at 17 s, p2 < p1 < v at 25 s) until
36 s of simulation time.
"""

from __future__ import annotations

import numpy as np
import pytest
from e2e_system import (
    PAPER_SHORT,
    capture_from_log,
    hard_switch_jump,
    in_process_env,
    in_process_up,
    play,
    series,
    stamps,
    task_h,
)

from esb_core.models.pinocchio_model import PinocchioModel
from esb_robots.iiwa7 import model_path
from esb_runtime.msgs import esb_pb2 as pb

pytestmark = [pytest.mark.integration, pytest.mark.slow]

UNTIL = 36.0
P1, P2 = np.array([0.3, 0.2, 0.8]), np.array([0.3, -0.2, 0.7])
LIMITS = np.deg2rad([165, 115, 165, 115, 165, 115, 165])
SEGMENTS = [(1.0, 9.0, "p1 < v"), (9.0, 17.0, "p1 < z3 < v"), (17.0, 25.0, "p1 < p2 < v"), (25.0, UNTIL, "p2 < p1 < v")]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("e2e_paper")
    log = tmp / "paper.mcap"
    play(in_process_up(PAPER_SHORT, UNTIL, log), in_process_env(), tmp / "esb_up.out", timeout=900)
    capture = capture_from_log(log)
    capture.statuses = [(w, m) for w, m in capture.statuses if any(t.name == "v" for t in m.tasks)]
    assert capture.statuses
    return capture


def at(run, t: float) -> int:
    return int(np.searchsorted(stamps(run.statuses), t))


def test_the_timeline_was_applied(run):
    stacks = [e.stack for _, e in run.events if e.kind == pb.EVENT_KIND_STACK]
    assert stacks == ["empty"] + [s for _, _, s in SEGMENTS]
    assert not any(m.holding for _, m in run.statuses)
    assert all("solved" in m.qp_status and m.qp_failures == 0 for _, m in run.statuses)


def test_end_effector_reaches_p1_then_p2_and_the_top_task_settles(run):
    ee = series(run.statuses, "ee_position")
    t = stamps(run.statuses)
    e1, e2 = np.linalg.norm(ee - P1, axis=1), np.linalg.norm(ee - P2, axis=1)
    p1_segment = (t >= 1.0) & (t < 25.0)
    assert e1[p1_segment].min() < 0.01
    i = at(run, 16.9)
    assert e1[i] < 0.01  # p1 held while z3 runs below it
    assert e2[-1] < 0.01  # after the swap
    for _, end, stack in SEGMENTS:
        top = stack.split(" < ")[0]
        h_top = task_h(run.statuses, top)[at(run, end - 0.1)]
        assert -1e-4 < h_top <= 1e-9, f"{top} in {stack}: h = {h_top}"
    z3 = task_h(run.statuses, "z3")[at(run, 16.9)]
    assert z3 > -5e-3, f"z3 below p1 should mostly converge, h = {z3}"  # k_z = 100: 1 cm is h = -5e-3


def test_joint_limits_are_never_exceeded(run):
    h = series(run.statuses, "joint_limit_h")
    assert h.shape[1] == 14 and h.min() > 0
    q = np.array([list(m.position) for _, m in run.states])
    assert np.all(np.abs(q) < LIMITS)


@pytest.mark.parametrize("k", range(len(SEGMENTS)))
def test_u_is_continuous_across_each_transition(run, k):
    start = SEGMENTS[k][0]
    old, new = ("empty" if k == 0 else SEGMENTS[k - 1][2]), SEGMENTS[k][2]
    t = stamps(run.statuses)
    u = series(run.statuses, "velocity")
    window = (t[1:] >= start) & (t[1:] <= start + 1.5)
    suspended = [
        m
        for _, m in run.statuses
        if start - 0.1 <= m.header.stamp <= start + 1.5 and any(k.name == "v" and k.suspended for k in m.tasks)
    ]
    if suspended:  # the tag's first detection blends v in as well, and each 30 Hz detection steps u
        pytest.skip(f"vision task suspended during the {old} -> {new} transition (first detection late)")
    largest_step = np.abs(np.diff(u, axis=0)).max(axis=1)[window].max()
    states, tags = [m for _, m in run.states], [m for _, m in run.tags]
    jump = hard_switch_jump(PinocchioModel.from_file(model_path()), PAPER_SHORT, states, tags, start, old, new, "daqp")
    print(f"{old} -> {new}: largest per-cycle change {largest_step:.4f} rad/s, hard switch {jump:.4f} rad/s")
    assert largest_step < 0.5 * jump


def test_vision_task_brings_the_bearing_to_s_d(run):
    for t_end in (8.9, 24.9, UNTIL - 0.1):
        tag = [m for _, m in run.tags if m.header.stamp <= t_end and m.visible][-1]
        angle = np.degrees(np.arccos(np.clip(tag.bearing[2], -1.0, 1.0)))
        assert angle < 3.0, f"bearing {list(tag.bearing)} at {t_end} s is {angle:.1f} deg off s_d"
    first = next(m.header.stamp for _, m in run.tags if m.visible)
    assert not any(
        t.suspended for _, m in run.statuses for t in m.tasks if t.name == "v" and m.header.stamp > first + 0.25
    )
