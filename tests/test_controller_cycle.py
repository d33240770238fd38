"""The control cycle's safety rules on the real iiwa model and ESB core: q_d, holds, QP failures, status."""

import numpy as np
import pytest

from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle, MalformedMessageError
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_core.limits import limit_from_spec
from esb_core.tasks import TAG, Measured, Task, TaskKind, TaskValue, task_from_spec
from esb_core.tasks.base import scalar
from esb_robots.iiwa7 import DEFAULT_Q0
from esb_robots.scenario import SCENARIO_DIR
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request

DT = 0.003


@pytest.fixture()
def setup():
    config = ControllerServiceConfig(tasks_file=SCENARIO_DIR / "paper_short.yaml", solver="daqp")
    controller = build_controller(config)
    return ControlCycle(controller, config), RequestHandler(controller, config.vision_max_age)


def state(seq, q, holding=False, qdot=None):
    msg = pb.JointState(position=list(q), velocity=list(np.zeros(7) if qdot is None else qdot), holding=holding)
    msg.header.seq, msg.header.stamp = seq, seq * DT
    return msg


def run(cycle, q0, n, start=1, integrate=True):
    """n cycles of an ideal robot that follows u exactly; returns the outputs and the final q."""
    q, outs = np.array(q0, float), []
    for k in range(start, start + n):
        out = cycle.on_state(state(k, q))
        outs.append(out)
        if integrate:
            q = q + np.array(out.command.velocity.u) * DT
    return outs, q


def test_start_up_syncs_q_d_to_the_measured_q(setup):
    cycle, _ = setup
    out = cycle.on_state(state(1, DEFAULT_Q0))
    assert out.command.state_seq == 1 and not out.command.hold
    assert np.allclose(out.command.velocity.q_d, DEFAULT_Q0)
    assert [e.kind for e in out.events] == ["resync"]
    assert not cycle.on_state(state(2, DEFAULT_Q0)).events


def test_q_d_integrates_u_over_the_state_stamps(setup):
    cycle, handler = setup
    handler.handle(make_request("stack.set", "p1"), 0.0)
    outs, _ = run(cycle, DEFAULT_Q0, 200)
    u = np.array([o.command.velocity.u for o in outs])
    q_d = np.array([o.command.velocity.q_d for o in outs])
    assert np.abs(u).max() > 1e-3  # it moves
    assert np.allclose(q_d[1:] - q_d[:-1], u[:-1] * DT, atol=1e-12)


def test_status_reports_tasks_limits_and_stack(setup):
    cycle, handler = setup
    handler.handle(make_request("stack.set", "p1 < v"), 0.0)
    outs, _ = run(cycle, DEFAULT_Q0, 50)
    s = outs[-1].status
    assert s.stack == "p1 < v" and s.previous_stack == "empty" and 0 < s.transition_progress < 1
    assert s.qp_count == 2 and s.state_seq == 50 and s.solve_us > 0
    tasks = {t.name: t for t in s.tasks}
    assert tasks["p1"].priority == 0 and tasks["v"].priority == 1 and tasks["z3"].priority == -1
    assert tasks["v"].suspended and np.isnan(tasks["v"].h)  # no tag measurement yet
    assert tasks["p1"].h < 0 and not tasks["p1"].suspended
    assert tasks["z3"].h < 0 and not tasks["z3"].suspended  # outside the stacks: evaluated for the status
    first = outs[0].status  # built after 49 more cycles: still at its own q (the start, DEFAULT_Q0)
    model = cycle.controller.model
    model.update(DEFAULT_Q0)
    assert first.state_seq == 1 and np.allclose(first.ee_position, model.position("ee"))
    assert not np.allclose(s.ee_position, first.ee_position, atol=1e-4)  # the arm did move meanwhile
    lim = np.deg2rad([165, 115] * 3 + [165])
    h = np.array(s.joint_limit_h)
    assert h.shape == (14,) and np.allclose(h[0::2], lim - DEFAULT_Q0, atol=0.05)
    assert len(s.ee_position) == 3 and len(s.velocity) == 7 and len(s.position_desired) == 7


def test_nan_state_holds_with_q_d_frozen_then_resumes_without_a_jump(setup):
    cycle, handler = setup
    handler.handle(make_request("stack.set", "p1"), 0.0)
    outs, q = run(cycle, DEFAULT_Q0, 100)
    q_d = np.array(outs[-1].command.velocity.q_d)
    bad = q.copy()
    bad[3] = np.nan
    held = [cycle.on_state(state(k, bad)) for k in (101, 102)]
    for out in held:
        assert out.command.hold and "non-finite joint state" in out.command.reason
        assert out.status.holding and "non-finite" in out.status.hold_reason
        assert np.allclose(out.command.velocity.q_d, q_d) and not np.any(out.command.velocity.u)
    assert [e.kind for e in held[0].events] == ["hold"] and not held[1].events
    resumed = cycle.on_state(state(103, q))
    assert not resumed.command.hold and np.allclose(resumed.command.velocity.q_d, q)
    assert not any(np.isnan(resumed.command.velocity.q_d))


def test_non_finite_tag_position_holds_until_a_good_one(setup):
    cycle, handler = setup
    run(cycle, DEFAULT_Q0, 5)
    tag = pb.TagDetection(visible=True, position=[0.0, float("inf"), 0.5])
    tag.header.stamp = 5 * DT
    cycle.on_detection(tag, handler.vision_tasks())
    out = cycle.on_state(state(6, DEFAULT_Q0))
    assert out.command.hold and "tag position" in out.command.reason
    tag.position[:] = [0.0, 0.05, 0.5]
    cycle.on_detection(tag, handler.vision_tasks())
    assert not cycle.on_state(state(7, DEFAULT_Q0)).command.hold
    assert handler.controller.tasks["v"].available(7 * DT)


def test_wrong_size_messages_are_malformed(setup):
    cycle, handler = setup
    with pytest.raises(MalformedMessageError):
        cycle.on_state(state(1, DEFAULT_Q0[:6]))
    with pytest.raises(MalformedMessageError):
        cycle.on_detection(pb.TagDetection(visible=True, position=[0.1, 0.2]), handler.vision_tasks())


def test_failed_qp_commands_zero_velocity_and_freezes_q_d(setup):
    cycle, handler = setup
    controller = handler.controller
    # Contradictory hard constraints: the limits ask for u >= 0.4 rad/s, the bounds allow 0.1, so no u exists.
    q = DEFAULT_Q0
    controller.add_task(
        task_from_spec({"name": "jl2", "type": "joint_limits", "lower": list(q + 0.1), "upper": list(q + 0.2), "k": 4})
    )
    controller.add_limit(limit_from_spec({"name": "slow", "type": "joint_velocity_limits", "max": [0.1] * 7}))
    first = cycle.on_state(state(1, q))
    outs, _ = run(cycle, q, 3, start=2, integrate=False)
    for out in [first, *outs]:
        assert not np.any(out.command.velocity.u) and not out.command.hold
        assert np.allclose(out.command.velocity.q_d, q)
    assert controller.qp_failures == 4 and outs[-1].status.qp_failures == 4
    assert "infeasible" in outs[-1].status.qp_status or "violates" in outs[-1].status.qp_status


def test_simulator_hold_keeps_q_d_on_the_measured_q(setup):
    cycle, handler = setup
    handler.handle(make_request("stack.set", "p1"), 0.0)
    _, q = run(cycle, DEFAULT_Q0, 100)
    moved = q + 0.01  # the robot held somewhere else than where q_d went
    out = cycle.on_state(state(101, moved, holding=True))
    assert np.allclose(out.command.velocity.q_d, moved) and out.status.holding
    assert [e.kind for e in out.events] == ["resync"]
    assert not cycle.on_state(state(102, moved, holding=True)).events


def test_a_watchdog_hold_is_answered_with_good_commands_from_the_held_q(setup):
    """The simulator clears a hold for late commands with the next good command; the controller only has to
    send one from where the robot is (it never re-arms: that is the operator's)."""
    cycle, handler = setup
    handler.handle(make_request("stack.set", "p1"), 0.0)
    _, q = run(cycle, DEFAULT_Q0, 100)
    late = cycle.on_state(state(101, q, holding=True))
    assert np.allclose(late.command.velocity.q_d, q) and not late.command.hold
    assert np.isfinite(late.command.velocity.u).all()


def test_stamp_jump_resyncs(setup):
    cycle, _ = setup
    run(cycle, DEFAULT_Q0, 10)
    out = cycle.on_state(state(2, DEFAULT_Q0 + 0.02))  # the simulator restarted
    assert [e.kind for e in out.events] == ["resync"] and np.allclose(out.command.velocity.q_d, DEFAULT_Q0 + 0.02)


def test_a_stale_tag_reports_the_vision_task_suspended_while_it_blends_out(setup):
    cycle, handler = setup
    handler.handle(make_request("stack.set", "p1 < v"), 0.0)
    tag = pb.TagDetection(visible=True, position=[0.0, 0.05, 0.5])
    tag.header.stamp = DT
    cycle.on_detection(tag, handler.vision_tasks())
    run(cycle, DEFAULT_Q0, 20)
    assert handler.controller.tasks["v"].available(20 * DT)
    max_age = handler.controller.tasks["v"].max_age
    stale = int(max_age / DT) + 5  # no newer detection: the task goes unavailable and blends out over T
    outs, _ = run(cycle, DEFAULT_Q0, 20, start=stale)
    s = outs[-1].status
    v = next(t for t in s.tasks if t.name == "v")
    assert 0 < s.transition_progress < 1  # still blending v out: the task is evaluated, h is a number...
    assert np.isfinite(v.h) and v.suspended  # ...yet it is suspended, and the status says so


class _Beacon(Task, Measured, type_name="test_beacon"):
    """A measured type the controller service does not know: it records what it is fed."""

    measurement = TAG

    def __init__(self, name):
        super().__init__(name)
        self.fed = []

    @classmethod
    def from_spec(cls, name, params):
        return cls(name)

    def set_measurement(self, value, t, model=None):
        self.fed.append((None if value is None else list(value), t, None if model is None else model.q.copy()))

    def evaluate(self, model, t):
        return scalar(0.0, np.zeros(model.nq))

    def params(self):
        return {}


def test_a_detection_goes_to_every_task_that_declares_the_measurement(setup):
    cycle, handler = setup
    beacon = _Beacon("b")
    handler.controller.add_task(beacon)
    run(cycle, DEFAULT_Q0, 5)
    tag = pb.TagDetection(visible=True, position=[0.0, 0.05, 0.5])
    tag.header.stamp = 3 * DT
    cycle.on_detection(tag)  # no list given: the tasks that declared TAG
    assert beacon.fed[-1][:2] == ([0.0, 0.05, 0.5], 3 * DT)
    np.testing.assert_allclose(beacon.fed[-1][2], DEFAULT_Q0)  # the model at the image's q
    assert handler.controller.tasks["v"].available(4 * DT)
    tag.visible = False
    cycle.on_detection(tag, handler.vision_tasks())
    assert beacon.fed[-1][0] is None and not handler.controller.tasks["v"].available(4 * DT)


class _Box(Task, type_name="test_box"):
    """Hard margins 1 - q_0 and q_0 + 1 [rad], declared as the robot's joint-limit margins."""

    kind = TaskKind.SAFETY
    joint_limit_margins = True

    @classmethod
    def from_spec(cls, name, params):
        return cls(name)

    def evaluate(self, model, t):
        grad = np.zeros((2, model.nq))
        grad[0, 0], grad[1, 0] = -1.0, 1.0
        return TaskValue(np.array([1 - model.q[0], model.q[0] + 1]), grad, np.zeros(2))

    def params(self):
        return {}


def test_the_status_reports_the_margins_of_the_task_that_declares_them(setup):
    cycle, handler = setup
    controller = handler.controller
    controller.remove_task("joint_limits")
    controller.add_task(_Box("box"))
    out = cycle.on_state(state(1, DEFAULT_Q0))
    np.testing.assert_allclose(out.status.joint_limit_h, [1 - DEFAULT_Q0[0], DEFAULT_Q0[0] + 1])
