"""Which tasks conflict and which give way (esb_core.stack_analysis), the controller's conflict fields
(esb_controller.conflicts), the live HQP baseline in velocity mode (esb_core.hqp), and the conflict intervals
of `esb log info` (esb_tools.logs.conflicts), on the iiwa model with the paper's tasks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap_protobuf.writer import Writer

from esb_controller.config import DEFAULT_WEIGHTS
from esb_controller.conflicts import RELATIONS_PERIOD, ConflictReport
from esb_core.analysis import DEPENDENT, INDEPENDENT, ORTHOGONAL
from esb_core.controller import ControllerConfig, EsbController
from esb_core.hqp import hqp_velocity_controller
from esb_core.models.pinocchio_model import PinocchioModel
from esb_core.stack import StackError, parse_stack
from esb_core.stack_analysis import UNDEFINED, analyze_stack, pair_relations, yielding
from esb_core.task_specs import add_from_spec
from esb_robots import scenario_path
from esb_robots.iiwa7 import model_path
from esb_robots.scenario_file import load_scenario_specs
from esb_runtime.msgs import esb_pb2 as pb
from esb_tools.logs.conflicts import conflicts, format_conflicts
from esb_tools.logs.read import LogFile

Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
DT = 0.003


def _controller(kind: str = "esb") -> EsbController:
    model = PinocchioModel.from_file(model_path())
    config = ControllerConfig(weights=DEFAULT_WEIGHTS)
    c = hqp_velocity_controller(model, config=config) if kind == "hqp" else EsbController(model, config=config)
    for spec in load_scenario_specs(scenario_path("paper_short"), ("safety", "tasks")):
        if spec["name"] != "v":  # the look-at needs a camera measurement
            add_from_spec(c, spec, {})
    return c


def _settle(c: EsbController, stack: str, seconds: float) -> np.ndarray:
    """Run the closed kinematic loop q += u dt under `stack` (no transition) and return q."""
    c.set_stack(stack, 0.0, 0.0)
    q = Q0.copy()
    for k in range(int(seconds / DT)):
        q = q + c.step(q, k * DT).u * DT
    return q


@pytest.fixture(scope="module")
def settled():
    """(controller, q) of each kind after 6 s of p1 < p2, the paper's conflicting pair."""
    return {kind: (c, _settle(c, "p1 < p2", 6.0)) for kind in ("esb", "hqp") for c in [_controller(kind)]}


def test_pair_relations_follow_table_one():
    relations = pair_relations(
        {"a": np.array([1.0, 0, 0]), "b": np.array([0, 2.0, 0]), "c": np.array([-3.0, 0, 0]), "d": np.zeros(3)}
    )
    got = {(r.first, r.second): (r.relation, r.angle_deg) for r in relations}
    assert got[("a", "b")] == (ORTHOGONAL, pytest.approx(90.0))
    assert got[("a", "c")] == (DEPENDENT, pytest.approx(180.0))  # anti-parallel: rank 1, the tasks pull apart
    assert got[("b", "c")][0] == ORTHOGONAL
    assert got[("a", "d")][0] == UNDEFINED and np.isnan(got[("a", "d")][1])  # a task met exactly has no gradient
    tilted = pair_relations({"a": np.array([1.0, 0]), "b": np.array([1.0, 0.1])})[0]
    assert tilted.relation == INDEPENDENT and tilted.angle_deg == pytest.approx(np.degrees(np.arctan(0.1)))
    assert yielding({"p1": 1e-6, "p2": 0.08, "v": 2e-3}, 1e-3) == ["p2", "v"]


@pytest.mark.parametrize("kind", ["esb", "hqp"])
def test_two_conflicting_positions_p2_yields_to_p1_dependent(settled, kind):
    c, q = settled[kind]
    result = analyze_stack(c, q, 6.0)
    assert result.qp_ok and result.yielding == ["p2"]
    assert result.qp_count == (1 if kind == "esb" else 3)  # HQP: a level per task and the last one
    p1, p2 = result.tasks
    assert p1.delta < 1e-4 and p2.delta == pytest.approx(0.083, abs=0.005)  # d / (1 + sqrt(kappa)) kept by p1
    assert result.relation("p2", "p1").relation == DEPENDENT
    # the same slacks the controller's own QP gives at that q
    step = c.step(q, 6.0)
    assert p2.delta == pytest.approx(step.delta["p2"], rel=1e-3)
    text = result.sentences()
    assert text[0].startswith("p1 is met") and text[1].startswith("p2 conflicts with p1 (dependent at this q")
    assert f"p2 yields, δ = {p2.delta:.3g}" in text[1]
    if kind == "esb":  # Prop. 6's rank condition (24) at the active set: both task rows are active
        assert result.rank is not None and result.rank.required == 1 and text[2].startswith("Prop. 6: rank")
        assert result.active is not None and result.active.tasks.all()
    else:
        assert result.rank is None  # HQP has no prioritization matrix K
    data = result.to_dict()
    assert data["yielding"] == ["p2"] and data["relations"][0]["relation"] == DEPENDENT


def test_analysis_leaves_the_controller_alone_and_checks_the_stack(settled):
    c, q = settled["esb"]
    before = dict(c.stack_qps())
    other = analyze_stack(c, q, 6.0, parse_stack("p1 < z3"))
    assert c.stack_qps() == before and str(c.stack) == "p1 < p2"
    assert [t.name for t in other.tasks] == ["p1", "z3"]
    at_start = analyze_stack(c, Q0, 0.0, parse_stack("p1 < z3"))
    assert at_start.rank is not None and at_start.rank.holds  # far from a steady state: (24) holds
    with pytest.raises(StackError, match="unknown task"):
        analyze_stack(c, q, 6.0, parse_stack("p1 < nope"))
    with pytest.raises(StackError, match="safety task"):
        analyze_stack(c, q, 6.0, parse_stack("joint_limits"))


SLOW = {"name": "slow", "type": "joint_velocity_limits", "max": [0.05] * 7}  # [rad/s]: binds at Q0


@pytest.mark.parametrize("kind", ["esb", "hqp"])
def test_the_top_task_yields_only_to_the_limits(kind):
    c = _controller(kind)
    add_from_spec(c, SLOW, {})
    result = analyze_stack(c, Q0, 0.0, parse_stack("p1"))  # p1 wants more speed than 0.05 rad/s gives
    assert result.yielding == ["p1"] and "yields to the safety rows or input bounds" in result.sentences()[0]
    assert np.abs(result.u).max() == pytest.approx(0.05, rel=1e-3)
    assert np.all(np.abs(c.step(Q0, 0.0).u) <= 0.05 + 1e-6)  # the live controller keeps the same box


def test_hqp_in_velocity_mode_keeps_the_hierarchy(settled):
    c, q = settled["hqp"]
    step = c.step(q, 6.0)
    assert step.ok and len(step.qp_sizes) == 3
    q_esb = settled["esb"][1]
    h = {kind: settled[kind][0].step(settled[kind][1], 6.0).h("p1") for kind in settled}
    assert abs(h["hqp"]) <= abs(h["esb"]) + 1e-6  # strict: the top task is not traded for the lower one
    assert np.linalg.norm(q - q_esb) < 0.05  # and both settle to about the same configuration


def test_conflict_report_fills_the_status_and_refreshes_relations_every_few_cycles(settled):
    c, q = settled["esb"]
    report = ConflictReport(1e-3)
    stamps = []
    for k in range(RELATIONS_PERIOD + 1):
        status = pb.ControllerStatus()
        step = c.step(q, 6.0 + k * DT)
        report.fill(status, step, c.transition.target, 6.0 + k * DT)
        assert list(status.yielding) == ["p2"] and status.conflict_tol == 1e-3
        assert [(r.first, r.second, r.relation) for r in status.relations] == [("p1", "p2", pb.RELATION_DEPENDENT)]
        stamps.append(status.relations_stamp)
    assert stamps[0] == 6.0 and stamps[-2] == 6.0 and stamps[-1] == pytest.approx(6.0 + RELATIONS_PERIOD * DT)
    c.set_stack("p2 < p1", 7.0, 0.0)  # a new target stack: relations at once, in its order
    status = pb.ControllerStatus()
    report.fill(status, c.step(q, 7.0), c.transition.target, 7.0)
    assert status.relations[0].first == "p2" and status.relations_stamp == 7.0
    c.set_stack("p1 < p2", 7.0, 0.0)


def _status(t: float, stack: str, yielding: list[str], delta: float) -> pb.ControllerStatus:
    msg = pb.ControllerStatus(stack=stack, yielding=yielding, conflict_tol=1e-3)
    msg.header.stamp = t
    names = [n.strip() for n in stack.split("<")]
    for i, name in enumerate(names):
        msg.tasks.add(name=name, h=-0.1, delta=delta if name in yielding else 0.0, priority=i)
    msg.relations.add(first=names[0], second=names[-1], relation=pb.RELATION_DEPENDENT, angle_deg=180.0)
    return msg


def test_log_conflicts_start_end_and_merge_short_breaks(tmp_path):
    path = tmp_path / "conflicts.mcap"
    with path.open("wb") as f, Writer(f) as writer:
        for k in range(1000):  # 3 s at 3 ms
            t = k * DT
            if t < 1.0:
                msg = _status(t, "p1 < p2", [], 0.0)
            elif t < 2.0:
                broken = 1.5 <= t < 1.52  # a 20 ms break: the same conflict
                msg = _status(t, "p1 < p2", [] if broken else ["p2"], 0.01 + t / 100)
            else:
                msg = _status(t, "p2 < p1", ["p1"], 0.05)
            writer.write_message("esb/iiwa/controller/status", msg, log_time=int(t * 1e9), publish_time=int(t * 1e9))
    with LogFile(path) as log:
        found = conflicts(log)
    assert [(c.task, c.stack) for c in found] == [("p2", "p1 < p2"), ("p1", "p2 < p1")]
    first, second = found
    assert first.start == pytest.approx(1.002, abs=DT) and first.end == pytest.approx(2.0 - DT, abs=DT)
    assert first.max_delta == pytest.approx(0.01 + 1.998 / 100, abs=1e-4) and first.above == ["p1 (dependent)"]
    assert second.end is None  # yielding until the log ends
    lines = format_conflicts(found)
    assert "p2 yields to p1 (dependent) in p1 < p2" in lines[1] and "the end: p1 yields" in lines[2]
    assert format_conflicts([]) == ["conflicts (tasks yielding, sim time): none"]


def test_stack_analyze_cli_at_given_joint_values_and_its_errors(capsys, tmp_path):
    from esb_supervisor.cli import main

    q = ",".join(str(x) for x in Q0)
    assert main(["stack", "analyze", "--q", q, "p1 < z3", "--scenario", "paper_short"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("stack p1 < z3 (esb, 1 QP(s)") and "z3 conflicts with p1 (independent at this q" in out
    assert main(["stack", "analyze", "--q", q, "p1 < z3", "--controller", "hqp", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["controller"] == "hqp" and data["qp"]["count"] == 3 and data["yielding"] == ["z3"]
    for argv, message in [
        (["--q", "0.1,0.2", "p1"], "2 joint values given; the robot has 7 joints"),
        (["--q", "0,a", "p1"], "expected joint values in rad"),
        (["--q", q], "name the stack to analyse"),
        (["--q", q, "p1 < nope"], "unknown task 'nope'"),
        (["--log", str(tmp_path / "none.mcap")], "--log needs --at T"),
        (["--log", str(tmp_path / "none.mcap"), "--at", "1"], "no such file"),
    ]:
        assert main(["stack", "analyze", *argv]) == 2, argv
        assert message in capsys.readouterr().err, argv
