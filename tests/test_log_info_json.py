"""`esb log info FILE --json` on scripted recordings (tests/scripted_log.py) whose every value is chosen:
the real CLI in a subprocess, its segments, h_end, safety h, command and torque figures against the script."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from scripted_log import HOLD_REASON, Cycle, write_log

from esb_runtime.modes import Mode

DT = 0.003  # [s] one cycle
LOG_OFFSET_S = 0.0005  # statuses arrive this long after the cycle's state (the log's first message)
SAFETY = {"joint_limits", "clearance"}


def esb(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "esb_supervisor", *args], capture_output=True, text=True, timeout=120)


def _no_constants(name: str) -> Any:
    raise AssertionError(f"{name} in the JSON output")


def info_json(path: Path) -> dict[str, Any]:
    result = esb("log", "info", str(path), "--json")
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout, parse_constant=_no_constants)  # strict JSON: no NaN, no Infinity


def blend(a: list[float], b: list[float], p: float) -> list[float]:
    return [(1 - p) * x + p * y for x, y in zip(a, b, strict=True)]


# --- velocity mode: empty (0-99), p1 < v (100-399, a 50-cycle transition), p1 < z3 < v (400-699, 100 cycles)
V2 = [0.1 * (j + 1) * (-1) ** j for j in range(7)]  # u [rad/s] settled in p1 < v
V3 = [-x / 2 for x in V2]  # and in p1 < z3 < v, reached by a linear blend over the transition
SPIKE_K, SPIKE = 300, 0.25  # one cycle's jump of joint 3's command in p1 < v


def velocity_cycle(k: int) -> Cycle:
    t = k * DT
    task_h = {"p1": -1 / (k + 1), "v": -2 / (k + 1), "z3": -3 / (k + 1), "p2": -5.0}  # p2 is never stacked
    if k == 399:
        task_h["v"] = float("nan")  # tag lost in the last cycle of p1 < v: null in the JSON
    safety_h = {"joint_limits": {50: 0.9, 250: 0.6, 550: 0.25}.get(k, 1.0), "clearance": 0.7}
    if k < 100:
        return Cycle(t, "empty", [0.0] * 7, task_h=task_h, safety_h=safety_h)
    if k < 400:
        u = list(V2)
        if k == SPIKE_K:
            u[2] += SPIKE
        p = min((k - 100) / 50, 1.0)
        previous = "empty" if p < 1 else ""
        return Cycle(t, "p1 < v", u, previous, p, task_h, safety_h, holding=200 <= k < 210)
    p = min((k - 400) / 100, 1.0)
    previous = "p1 < v" if p < 1 else ""
    return Cycle(t, "p1 < z3 < v", blend(V2, V3, p), previous, p, task_h, safety_h)


def velocity_cycles() -> list[Cycle]:
    cycles = [velocity_cycle(k) for k in range(700)]
    cycles[0].events = [("task_added", json.dumps({"name": "p2", "type": "position"}))]
    return cycles


@pytest.fixture(scope="module")
def velocity_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("json") / "velocity.mcap"
    write_log(path, velocity_cycles(), robot="iiwa", model="iiwa7")
    return path


def test_velocity_run_header_topics_and_cycles(velocity_log: Path) -> None:
    out = info_json(velocity_log)
    assert (out["robot"], out["model"], out["mode"]) == ("iiwa", "iiwa7", "velocity")
    assert out["joints"] == [f"joint_{i}" for i in range(1, 8)]
    assert out["duration_s"] == pytest.approx(699 * DT + LOG_OFFSET_S)
    topics = out["topics"]
    assert topics["esb/iiwa/joint_state"]["count"] == 700
    assert topics["esb/iiwa/controller/status"]["schema"] == "esb.ControllerStatus"
    assert topics["esb/iiwa/controller/event"]["count"] == 3  # two stack changes and p2's task_added
    assert all(t["payload_bytes"] > 0 for t in topics.values())
    cycles = out["cycles"]
    assert (cycles["states"], cycles["missed_deadlines"], cycles["lost_states"]) == (700, 0, 0)
    assert cycles["holds"] == [
        {
            "t": pytest.approx(200 * DT),
            "reason": HOLD_REASON,
            "duration_s": pytest.approx(10 * DT),
            "sim_t": pytest.approx(200 * DT),  # the scripted cycle's t
        }
    ]
    assert out["safety_tasks"] == sorted(SAFETY)  # not p2, z3 or v: stability tasks, stacked or requested


def test_velocity_run_timeline_in_log_time(velocity_log: Path) -> None:
    timeline = info_json(velocity_log)["timeline"]
    assert [(s["stack"], s["start_s"], s["end_s"]) for s in timeline["segments"]] == [
        ("empty", pytest.approx(LOG_OFFSET_S), pytest.approx(100 * DT + LOG_OFFSET_S)),
        ("p1 < v", pytest.approx(100 * DT + LOG_OFFSET_S), pytest.approx(400 * DT + LOG_OFFSET_S)),
        ("p1 < z3 < v", pytest.approx(400 * DT + LOG_OFFSET_S), pytest.approx(699 * DT + LOG_OFFSET_S)),
    ]
    assert [(t["previous_stack"], t["stack"], t["start_s"], t["duration_s"]) for t in timeline["transitions"]] == [
        ("empty", "p1 < v", pytest.approx(100 * DT + LOG_OFFSET_S), pytest.approx(50 * DT)),
        ("p1 < v", "p1 < z3 < v", pytest.approx(400 * DT + LOG_OFFSET_S), pytest.approx(100 * DT)),
    ]
    assert [(e["kind"], e["t"]) for e in timeline["events"]] == [
        ("task_added", pytest.approx(LOG_OFFSET_S)),
        ("stack", pytest.approx(100 * DT + LOG_OFFSET_S)),
        ("stack", pytest.approx(400 * DT + LOG_OFFSET_S)),
    ]


def test_velocity_run_segments(velocity_log: Path) -> None:
    segments = info_json(velocity_log)["segments"]
    assert [(s["stack"], s["top_task"], s["mode"]) for s in segments] == [
        ("empty", None, "velocity"),
        ("p1 < v", "p1", "velocity"),
        ("p1 < z3 < v", "p1", "velocity"),
    ]
    assert [(s["start"], s["end"]) for s in segments] == [(0.0, 100 * DT), (100 * DT, 400 * DT), (400 * DT, 699 * DT)]
    assert [(s["statuses"], s["commands"]) for s in segments] == [(100, 100), (300, 300), (300, 300)]
    empty, first, second = segments
    assert empty["h_end"] == {}
    assert first["h_end"] == {"p1": pytest.approx(-1 / 400), "v": None}  # v NaN at its last status
    assert second["h_end"] == {
        "p1": pytest.approx(-1 / 700),
        "z3": pytest.approx(-3 / 700),
        "v": pytest.approx(-2 / 700),
    }
    # the safety tasks only: the unstacked p1, v, z3 and p2 (h down to -5) do not count
    assert [s["min_safety_h"] for s in segments] == [0.7, 0.6, 0.25]
    assert empty["command_max_abs"] == [0.0] * 7 and empty["max_command_step"] == 0.0
    expected = [abs(x) for x in V2]
    expected[2] = abs(V2[2] + SPIKE)
    assert first["command_max_abs"] == pytest.approx(expected)
    assert first["max_command_step"] == pytest.approx(SPIKE)
    assert second["command_max_abs"] == pytest.approx([abs(x) for x in V2])  # its first command is V2
    assert second["max_command_step"] == pytest.approx(1.5 * 0.7 / 100)  # joint 7 over the 100-cycle blend
    for s in segments:
        assert s["torque_max_abs"] is None and s["min_torque_margin"] is None


# --- torque mode, 3 joints: p1 (0-199), p2 < p1 (200-499, a 100-cycle transition)
G = [0.0, 20.0, 5.0]  # g(q) [Nm]: tau = command + g
LIMIT = [10.0, 30.0, 6.0]  # u_max [Nm]
C1 = [1.0, -2.0, 0.5]  # tau - g [Nm] in p1
C2 = [-3.0, 1.0, 0.8]  # and in p2 < p1, after the blend
TORQUE_SPIKE_K, TORQUE_SPIKE = 100, -0.75  # one cycle's jump of joint 2's command in p1


def torque_cycle(k: int) -> Cycle:
    t = k * DT
    task_h = {"p1": -1 / (k + 1), "p2": -2 / (k + 1)}
    safety_h = {"joint_limits": 0.1 if k == 300 else 0.5}
    if k < 200:
        c = list(C1)
        if k == TORQUE_SPIKE_K:
            c[1] += TORQUE_SPIKE
        stack, previous, p = "p1", "", 1.0
    else:
        p = min((k - 200) / 100, 1.0)
        stack, previous, c = "p2 < p1", "p1" if p < 1 else "", blend(C1, C2, p)
    tau = [x + g for x, g in zip(c, G, strict=True)]
    return Cycle(t, stack, c, previous, p, task_h, safety_h, Mode.TORQUE, tau, LIMIT)


@pytest.fixture(scope="module")
def torque_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("json") / "torque.mcap"
    write_log(path, [torque_cycle(k) for k in range(500)], robot="ur5")
    return path


def test_torque_run_segments(torque_log: Path) -> None:
    out = info_json(torque_log)
    assert (out["robot"], out["model"], out["mode"]) == ("ur5", None, "torque")
    assert out["joints"] == ["joint_1", "joint_2", "joint_3"]
    assert out["safety_tasks"] == ["joint_limits"]
    first, second = out["segments"]
    assert (first["stack"], first["top_task"], first["start"], first["end"]) == ("p1", "p1", 0.0, 200 * DT)
    assert (second["stack"], second["top_task"], second["start"], second["end"]) == (
        "p2 < p1",
        "p2",
        200 * DT,
        499 * DT,
    )
    assert first["h_end"] == {"p1": pytest.approx(-1 / 200)}
    assert second["h_end"] == {"p2": pytest.approx(-2 / 500), "p1": pytest.approx(-1 / 500)}
    assert [first["min_safety_h"], second["min_safety_h"]] == [0.5, 0.1]
    # the command is JointCommand.torque (tau - g), not tau
    assert first["command_max_abs"] == pytest.approx([1.0, 2.75, 0.5])
    assert first["max_command_step"] == pytest.approx(0.75)
    assert second["command_max_abs"] == pytest.approx([3.0, 2.0, 0.8])
    assert second["max_command_step"] == pytest.approx(4.0 / 100)  # joint 1 over the blend
    assert first["torque_max_abs"] == pytest.approx([1.0, 18.0, 5.5])
    assert second["torque_max_abs"] == pytest.approx([3.0, 21.0, 5.8])
    assert first["min_torque_margin"] == pytest.approx(0.5)
    assert second["min_torque_margin"] == pytest.approx(0.2)


@pytest.mark.parametrize(
    "make, expected",
    [
        (lambda p: None, "no such file"),
        (lambda p: p.write_text("not an mcap file at all"), "not an MCAP file"),
    ],
)
def test_bad_input_gets_the_text_modes_error(tmp_path: Path, make, expected: str) -> None:
    path = tmp_path / "input.mcap"
    make(path)
    text, as_json = esb("log", "info", str(path)), esb("log", "info", str(path), "--json")
    assert as_json.returncode == text.returncode == 2
    assert as_json.stderr == text.stderr and expected in as_json.stderr
    assert as_json.stdout == ""


def test_a_stability_task_never_stacked_is_not_a_safety_task(tmp_path: Path) -> None:
    """ "posture" is loaded at start-up and never stacked nor requested: only TaskStatus.safety tells it apart."""
    cycles = [
        Cycle(k * DT, "p1", [0.1, 0.2, 0.3], task_h={"p1": -0.1, "posture": -9.0}, safety_h={"joint_limits": 0.4})
        for k in range(50)
    ]
    path = tmp_path / "posture.mcap"
    write_log(path, cycles, robot="ur5")
    out = info_json(path)
    assert out["safety_tasks"] == ["joint_limits"]
    assert out["segments"][0]["min_safety_h"] == pytest.approx(0.4)  # not posture's -9
