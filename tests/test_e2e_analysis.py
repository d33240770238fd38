"""Why the robot does what it does, on the real system: paper_short in lockstep under `--controller esb` (router,
simulator, vision, controller, recorder as processes on loopback) and `--controller hqp` (the same system in one
process: tests/test_inprocess_identical.py shows it records what the processes record), then `esb stack analyze`
(live, during the ESB run, and from the log), `esb log info`'s conflicts and `esb log compare`. Both without the
camera (the tag's true pose): what is analysed here is the stack, not the detector, and the camera's rendering
was most of the 270 s these two runs took on a loaded machine.

One run per controller, shared by every test of the module. The conflicting stack p1 < p2 < v plays 24 s instead
of paper_short's 8: the live `esb stack analyze` and `esb status` run while it is on, and lockstep plays 8 s of
simulation in about 4 s here, less than the two calls took on a loaded machine (16 s were not enough once).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from e2e_system import Process, free_port, in_process_env, in_process_up, lockstep_up, service_env, wait_for

from esb_robots import scenario_path
from esb_runtime.msgs import esb_pb2 as pb
from esb_tools.logs.read import LogFile

pytestmark = [pytest.mark.integration, pytest.mark.slow]

STATUS = "esb.ControllerStatus"
SEGMENTS = [(1.0, 9.0, "p1 < v"), (9.0, 17.0, "p1 < z3 < v"), (17.0, 41.0, "p1 < p2 < v"), (41.0, 49.0, "p2 < p1 < v")]


def _scenario(tmp: Path) -> Path:
    """paper_short with the timeline of SEGMENTS."""
    paper = yaml.safe_load(scenario_path("paper_short").read_text())
    paper["timeline"] = [{"time": 0, "stack": "empty"}] + [{"time": t, "stack": s} for t, _, s in SEGMENTS]
    paper["until"] = SEGMENTS[-1][1]
    path = tmp / "paper_short_long_conflict.yaml"
    path.write_text(yaml.safe_dump(paper))
    return path


def esb(*args: str, env: dict[str, str] | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "esb_supervisor", *args], capture_output=True, text=True, timeout=timeout, env=env
    )


def _run(tmp: Path, controller: str) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log = tmp / f"{controller}.mcap"
    flags = ("--controller", controller, "--no-camera")
    if controller == "esb":  # the live calls need the processes and their router
        command, env = lockstep_up(_scenario(tmp), SEGMENTS[-1][1], log, endpoint, *flags), service_env(endpoint)
    else:
        command, env = in_process_up(_scenario(tmp), SEGMENTS[-1][1], log, *flags), in_process_env()
    up = Process(command, env, tmp / f"{controller}.out")
    live = status = None
    try:
        if controller == "esb":  # the live analysis, once the conflicting stack is on
            applied = "stack 'p1 < p2 < v': applied"
            assert wait_for(lambda: applied in up.output() or up.popen.poll() is not None, 300), up.output()[-3000:]
            calls = [  # at the same time: both while the stack is on
                subprocess.Popen(
                    [sys.executable, "-m", "esb_supervisor", *call, "--connect", endpoint],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                    env=service_env(endpoint),
                )
                for call in (["stack", "analyze", "--json"], ["status"])
            ]
            outputs = [c.communicate(timeout=120) for c in calls]
            live, status = (
                subprocess.CompletedProcess(c.args, c.returncode, *o) for c, o in zip(calls, outputs, strict=True)
            )
        assert wait_for(lambda: up.popen.poll() is not None, 400), up.output()[-3000:]
        assert up.popen.returncode == 0, up.output()[-3000:]
    finally:
        up.stop()
    statuses = []
    with LogFile(log) as recorded:
        for m in recorded.messages():
            if m.schema == STATUS and m.decoded is not None and m.decoded.stack:
                statuses.append(m.decoded)
    return {"log": log, "statuses": statuses, "live": live, "status": status}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("analysis")
    return {c: _run(tmp, c) for c in ("esb", "hqp")}


def _in(statuses, start: float, end: float) -> list:
    return [s for s in statuses if start <= s.header.stamp < end]


@pytest.mark.parametrize("controller", ["esb", "hqp"])
def test_each_controller_ran_the_scenario_and_counted_its_qps(runs, controller):
    statuses = runs[controller]["statuses"]
    assert {s.controller for s in statuses} == {controller}
    assert not any(s.holding for s in statuses) and statuses[-1].qp_failures == 0
    for start, end, stack in SEGMENTS:
        settled = [s for s in _in(statuses, start + 2.0, end) if s.transition_progress >= 1.0]
        assert settled and {s.stack for s in settled} == {stack}
        visible = [s for s in settled if not any(t.suspended for t in s.tasks if t.name == "v")]
        size = len(stack.split("<"))
        assert {s.qp_count for s in visible} == ({1} if controller == "esb" else {size + 1})  # HQP: M + 1 QPs
        top = stack.split("<")[0].strip()
        last = _in(statuses, end - 0.1, end)[-1]
        assert abs(next(t.h for t in last.tasks if t.name == top)) <= 1e-2, (stack, top)
    blended = [s for s in statuses if s.transition_progress < 1.0 and s.header.stamp > 17.5]
    assert blended and max(s.qp_count for s in blended) == (2 if controller == "esb" else 8)


@pytest.mark.parametrize("controller", ["esb", "hqp"])
def test_the_status_names_the_yielding_task_and_its_table_one_relation(runs, controller):
    settled = _in(runs[controller]["statuses"], 20.0, 41.0)  # p1 < p2 < v, near its steady state
    assert settled and all("p2" in s.yielding and "p1" not in s.yielding for s in settled)
    relation = {(r.first, r.second): r.relation for r in settled[-1].relations}
    assert relation[("p1", "p2")] == pb.RELATION_DEPENDENT
    stamps = sorted({s.relations_stamp for s in settled})
    assert 10 < len(stamps) < len(settled) / 50  # refreshed every few cycles, not every cycle


def test_log_info_lists_when_each_conflict_started_and_ended(runs):
    out = esb("log", "info", str(runs["esb"]["log"]))
    assert out.returncode == 0, out.stderr
    section = out.stdout.split("conflicts (tasks yielding, sim time):")[1]
    p2 = next(line for line in section.splitlines() if "p2 yields to p1 (dependent) in p1 < p2 < v" in line)
    start, end = (float(x.split()[0]) for x in p2.split(":")[0].split(" - "))
    assert 17.0 <= start < 17.1 and 40.9 < end <= 41.1, p2
    p1 = next(line for line in section.splitlines() if "p1 yields to p2" in line and "p2 < p1 < v" in line)
    assert "the end" in p1  # still giving way when the run stops


def test_stack_analyze_from_the_log_predicts_what_the_controller_then_does(runs):
    statuses = runs["esb"]["statuses"]
    for at in (13.0, 20.0, 44.0):  # p1 < z3 < v, p1 < p2 < v, p2 < p1 < v
        out = esb("stack", "analyze", "--log", str(runs["esb"]["log"]), "--at", str(at), "--json")
        assert out.returncode == 0, out.stderr
        result = json.loads(out.stdout)
        recorded = next(s for s in statuses if s.header.stamp >= result["t"] - 1e-9)
        assert result["stack"] == recorded.stack
        assert result["yielding"], result["sentences"]
        following = _in(statuses, result["t"], result["t"] + 0.3)  # the next 100 cycles of the live run
        for name in result["yielding"]:
            assert all(next(t.delta for t in s.tasks if t.name == name) > 0 for s in following), name
        delta = {t.name: t.delta for t in recorded.tasks}
        for task in result["tasks"]:  # the same QP at the same q: the same slack as the controller's
            assert task["delta"] == pytest.approx(delta[task["name"]], rel=2e-2, abs=1e-4), (at, task)
        assert set(result["yielding"]) == set(recorded.yielding)
    assert any(line.startswith("p1 conflicts with p2 (") for line in result["sentences"])  # at 44 s: p2 < p1 < v


def test_stack_analyze_and_status_live_read_the_running_system(runs):
    live = runs["esb"]["live"]
    assert live is not None and live.returncode == 0, live.stderr
    result = json.loads(live.stdout)
    assert result["source"].startswith("live robot") and result["controller"] == "esb"
    assert result["stack"] in ("p1 < p2 < v", "p2 < p1 < v") and result["t"] >= 17.0
    lower = result["stack"].split("<")[1].strip()
    assert lower in result["yielding"], result["sentences"]
    status = runs["esb"]["status"]
    assert status.returncode == 0, status.stderr
    assert "controller: esb  stack 'p" in status.stdout and f"conflicts: yielding {lower} (δ " in status.stdout
    top = result["stack"].split("<")[0].strip()
    assert "Table I at t=" in status.stdout and f"{top}-{lower} " in status.stdout


def test_log_compare_draws_and_tabulates_the_two_runs(runs, tmp_path):
    # --no-video: the side-by-side video of 49 s would take minutes; tests/test_log_video.py tests it on 2.5 s
    out = esb("log", "compare", str(runs["esb"]["log"]), str(runs["hqp"]["log"]), "-o", str(tmp_path), "--no-video")
    assert out.returncode == 0, out.stderr
    for name in ("compare_task_values.png", "compare_commands.png", "compare_qps_and_solve_time.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    summary = json.loads((tmp_path / "summary.json").read_text())
    a, b = summary["a"], summary["b"]
    assert (a["controller"], b["controller"]) == ("esb", "hqp")
    assert a["qps_per_cycle_transition"] == pytest.approx(2.0) and a["qps_per_cycle_max"] == 2
    assert b["qps_per_cycle_transition"] > 2 * a["qps_per_cycle_transition"] and b["qps_per_cycle_max"] == 8
    assert [s["stack"] for s in a["segments"]] == ["empty"] + [s for _, _, s in SEGMENTS]
    assert np.isfinite([s["top_abs_h_end"] for s in b["segments"][1:]]).all()
    assert "QPs per cycle, in transitions" in out.stdout and "| h of p2 at the end of 'p1 < p2 < v'" in out.stdout
