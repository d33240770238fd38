"""The controller's request protocol on the real iiwa model and ESB core (no processes): commands, the
validation of what a request carries, the cap on tasks, the fixed start-up limits, input limits."""

import json

import numpy as np
import pytest

from esb_controller.config import ControllerServiceConfig
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_core.controller import EsbController
from esb_core.tasks import TAG, Measured, Task
from esb_core.tasks.base import scalar
from esb_robots import iiwa7 as iiwa
from esb_robots.catalog import load_arm
from esb_robots.scenario import SCENARIO_DIR
from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import RequestError, make_request

PAPER_SHORT = SCENARIO_DIR / "paper_short.yaml"


@pytest.fixture()
def handler():
    controller = build_controller(ControllerServiceConfig(tasks_file=PAPER_SHORT, solver="daqp"))
    return RequestHandler(controller, vision_max_age=0.25)


def ask(handler, command, argument="", t=0.0):
    """The reply to the command line's words: a bad argument is refused by make_request (before anything is sent,
    as `esb` does) with the same one-line error a refusing controller gives."""
    try:
        request = make_request(command, argument)
    except RequestError as exc:
        return pb.Reply(ok=False, error=str(exc)), None, None
    reply, event = handler.handle(request, t)
    return reply, event, (json.loads(reply.result) if reply.result else None)


def test_scenario_tasks_are_loaded(handler):
    _, _, result = ask(handler, "task.list")
    assert {t["name"] for t in result["tasks"]} == {"arm_velocity_limits", "joint_limits", "p1", "p2", "z3", "v"}
    assert result["kinds"]["joint_limits"] == "safety"
    assert [t.name for t in handler.vision_tasks()] == ["v"]


def test_stack_set_good_is_applied_with_an_event(handler):
    reply, event, result = ask(handler, "stack.set", "p1 < z3 < v", t=2.0)
    assert reply.ok and result == {"stack": "p1 < z3 < v", "previous": "empty", "applied_at": 2.0}
    assert event.kind == "stack" and event.stack == "p1 < z3 < v" and event.previous_stack == "empty"
    _, _, shown = ask(handler, "stack.show", t=2.75)
    assert shown["stack"] == "p1 < z3 < v" and shown["previous"] == "empty"
    assert shown["progress"] == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("stack", "why"),
    [
        ("p1 < nope", "unknown task 'nope'"),
        ("p1 < < v", "missing task name"),
        ("joint_limits < p1", "safety task"),
        ("p1 < p1", "appears twice"),
        ("", "the stack is empty"),
    ],
)
def test_stack_set_bad_is_rejected_and_changes_nothing(handler, stack, why):
    ask(handler, "stack.set", "p1 < v")
    reply, event, _ = ask(handler, "stack.set", stack)
    assert not reply.ok and why in reply.error and event is None
    assert str(handler.controller.stack) == "p1 < v"


@pytest.mark.parametrize(
    ("spec", "why"),
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "must be a JSON object"),
        (json.dumps({"name": "p3", "type": "teleport"}), "unknown type 'teleport'"),
        (json.dumps({"name": "p3", "type": "position", "frame": "ee"}), "target (task 'p3'): missing; give target"),
        (json.dumps({"name": "p3", "type": "position", "frame": "hand", "target": [0, 0, 1]}), "unknown frame 'hand'"),
        (json.dumps({"name": "p1", "type": "position", "frame": "ee", "target": [0, 0, 1]}), "already exists"),
    ],
)
def test_task_add_bad_spec_is_rejected(handler, spec, why):
    before = handler.controller.task_names()
    reply, event, _ = ask(handler, "task.add", spec)
    assert not reply.ok and why in reply.error and event is None
    assert handler.controller.task_names() == before


def test_task_add_and_remove(handler):
    spec = {"name": "p3", "type": "position", "frame": "ee", "target": [0.4, 0.0, 0.6], "k": 2}
    reply, event, result = ask(handler, "task.add", json.dumps(spec))
    assert reply.ok and result["added"]["name"] == "p3" and event.kind == "task_added"
    assert ask(handler, "stack.set", "p3 < v")[0].ok
    reply, event, _ = ask(handler, "task.remove", "p2")
    assert reply.ok and event.kind == "task_removed" and "p2" not in handler.controller.task_names()


def test_vision_task_gets_the_controllers_max_age(handler):
    spec = {"name": "v2", "type": "look_at", "frame": "camera", "source": "vision", "desired": [0, 0, 1]}
    assert ask(handler, "task.add", json.dumps(spec))[0].ok
    assert handler.controller.tasks["v2"].max_age == 0.25


def test_task_remove_of_a_stacked_task_is_rejected(handler):
    ask(handler, "stack.set", "p1 < z3 < v")
    reply, event, _ = ask(handler, "task.remove", "z3")
    assert not reply.ok and "in the stack" in reply.error and event is None
    assert "z3" in handler.controller.task_names() and str(handler.controller.stack) == "p1 < z3 < v"
    reply, _, _ = ask(handler, "task.remove", "nope")
    assert not reply.ok and "no task named 'nope'" in reply.error


def test_task_remove_during_the_blend_out_is_rejected(handler):
    ask(handler, "stack.set", "p1 < z3 < v", t=0.0)
    ask(handler, "stack.set", "p1 < v", t=1.0)  # z3 is still being blended out until t = 2.5
    handler.controller.step(handler.controller.model.q, 1.2)
    assert not ask(handler, "task.remove", "z3", t=1.2)[0].ok


def test_unknown_command_says_what_is_known(handler):
    reply, _, _ = ask(handler, "stack.pop")
    assert not reply.ok and "unknown command 'stack.pop'" in reply.error and "stack.set" in reply.error


# --- validation of what a request carries (issue 10) ----------------------------------------------------
def position(**kw):
    return json.dumps({"name": "p3", "type": "position", "frame": "ee", "target": [0.4, 0.0, 0.6], **kw})


@pytest.mark.parametrize(
    ("argument", "why"),
    [
        (
            '{"name": "p3", "type": "position", "frame": "ee", "target": ' + "[" * 2000 + "]" * 2000 + "}",
            "nested 2001 levels deep",
        ),
        ("[" * 100_000, "more than the 65536"),
        (position(k=float("nan")), "k (task 'p3'): must be a positive number of at most 1e+06, got nan"),
        (position(k=1e300), "k (task 'p3'): must be a positive number of at most 1e+06, got 1e+300"),
        (position(k=-5), "k (task 'p3'): must be a positive number"),
        (position(gain=float("inf")), "gain (task 'p3'): must be a positive number"),
        (position(gain=0), "gain (task 'p3'): must be a positive number"),
        (position(target=[True, False, True]), "target (task 'p3'): must be a list of numbers"),
        (position(target=[0.4, 0.0]), "target (task 'p3'): has 2 entries"),
        (position(name="empty"), "'empty' is reserved for the empty stack"),
        (position(name="p3 < v"), "may use only letters"),
        ('{"name": "p3", "type": "position", "frame": "ee", "target": [1' + "0" * 5000 + ", 0, 0]}", "not valid JSON"),
    ],
)
def test_task_add_validates_what_the_request_carries(handler, argument, why):
    before = handler.controller.task_names()
    reply, event, _ = ask(handler, "task.add", argument)
    assert not reply.ok and why in reply.error and event is None
    assert handler.controller.task_names() == before


def test_every_command_refuses_an_oversized_argument(handler):
    reply, _, _ = ask(handler, "stack.set", "p1 < " * 20_000 + "v")
    assert not reply.ok and "more than the 65536 a request may carry" in reply.error


def test_the_number_of_tasks_is_capped(handler):
    handler.controller.max_tasks = 8  # 5 from the scenario, the arm's velocity limits
    assert ask(handler, "task.add", position(name="a"))[0].ok
    assert ask(handler, "task.add", position(name="b"))[0].ok
    reply, _, _ = ask(handler, "task.add", position(name="c"))
    assert not reply.ok and "holds 8 tasks and limits, the most it takes (max_tasks = 8)" in reply.error
    assert "c" not in handler.controller.task_names()


def test_the_cap_is_the_configured_one():
    controller = build_controller(ControllerServiceConfig(tasks_file=PAPER_SHORT, solver="daqp", max_tasks=6))
    reply, _, _ = ask(RequestHandler(controller, 0.25), "task.add", position())
    assert not reply.ok and "max_tasks = 6" in reply.error
    assert EsbController.max_tasks == ControllerServiceConfig.max_tasks == 64


def test_the_start_up_joint_limits_cannot_be_removed(handler):
    reply, event, _ = ask(handler, "task.remove", "joint_limits")
    assert not reply.ok and event is None
    assert "hard limits, fixed at start-up" in reply.error and "only the start-up configuration" in reply.error
    assert "joint_limits" in handler.controller.safety
    assert ask(handler, "task.list")[2]["fixed"] == ["arm_velocity_limits", "joint_limits"]


def test_safety_tasks_added_at_run_time_can_be_removed_again(handler):
    spec = {"name": "jl2", "type": "joint_limits", "lower": [-2.0] * 7, "upper": [2.0] * 7, "k": 4}
    assert ask(handler, "task.add", json.dumps(spec))[0].ok
    assert ask(handler, "task.remove", "jl2")[0].ok and "jl2" not in handler.controller.safety


def test_joint_velocity_limits_are_added_listed_and_removed_as_limits(handler):
    spec = {"name": "slow", "type": "joint_velocity_limits", "max": [0.5] * 7}
    reply, event, result = ask(handler, "task.add", json.dumps(spec))
    assert reply.ok and result["added"] == spec and event.kind == "task_added"
    assert set(handler.controller.limits) == {"arm_velocity_limits", "slow"} and "slow" not in handler.controller.tasks
    listing = ask(handler, "task.list")[2]
    assert listing["kinds"]["slow"] == "limits" and spec in listing["tasks"]
    lo, hi = handler.controller._input_bounds()
    assert hi.tolist() == [0.5] * 7 and lo.tolist() == [-0.5] * 7
    reply, _, _ = ask(handler, "task.add", json.dumps({**spec, "name": "slow2", "max": [0.5] * 6}))
    assert not reply.ok and "6 bounds given, the robot has 7 joints" in reply.error
    assert ask(handler, "task.remove", "slow")[0].ok and set(handler.controller.limits) == {"arm_velocity_limits"}
    lo, hi = handler.controller._input_bounds()  # back to the arm's own speed limits
    np.testing.assert_array_equal(hi, iiwa.VELOCITY_LIMITS)
    np.testing.assert_array_equal(lo, -iiwa.VELOCITY_LIMITS)


def test_nothing_a_request_carries_raises_out_of_handle(handler, monkeypatch, capsys):
    def broken(_arg, _t):
        raise ZeroDivisionError("a bug")

    monkeypatch.setitem(handler._commands, "task_list", broken)
    reply, event, _ = ask(handler, "task.list")
    assert not reply.ok and event is None
    assert reply.error == "task.list failed: internal error ZeroDivisionError: a bug"
    assert "Traceback" in capsys.readouterr().err  # not hidden


class Slide(Task, Measured, type_name="test_slide"):
    """h = -1/2 (q_0 - m)^2 with m a measured 'tag' coordinate: a measured type the controller does not know."""

    measurement = TAG

    def __init__(self, name, max_age=None):
        super().__init__(name)
        self.max_age, self.m = max_age, None

    @classmethod
    def from_spec(cls, name, params):
        return cls(name, params.pop("max_age", None))

    def set_measurement(self, value, t, model=None):
        self.m = None if value is None else float(value[0])

    def evaluate(self, model, t):
        grad = np.zeros(model.nq)
        grad[0] = -(model.q[0] - self.m)
        return scalar(-0.5 * (model.q[0] - self.m) ** 2, grad)

    def params(self):
        return {} if self.max_age is None else {"max_age": self.max_age}


def test_a_new_type_defined_here_is_added_by_name_and_fed_its_measurement(handler):
    reply, _, result = ask(handler, "task.add", json.dumps({"name": "s", "type": "test_slide"}))
    assert reply.ok and result["added"] == {"name": "s", "type": "test_slide", "max_age": 0.25, "gain": 1.0}
    assert [t.name for t in handler.vision_tasks()] == ["v", "s"]


def test_stack_set_with_an_effective_time_is_applied_by_the_first_cycle_at_or_after_it(handler):
    """The change lands at the same cycle, with its transition starting at its time, whenever it arrives."""
    c = handler.controller
    reply, event, result = ask(handler, "stack.set", json.dumps({"stack": "p1 < v", "at": 1.0}))
    assert reply.ok and event is None and result == {"stack": "p1 < v", "at": 1.0, "scheduled": 1, "late": False}
    assert str(c.stack) == "empty"
    assert ask(handler, "stack.show")[2]["scheduled"] == [{"stack": "p1 < v", "at": 1.0}]
    assert handler.apply_due(0.999) == [] and str(c.stack) == "empty"
    events = handler.apply_due(1.002)
    assert [e.kind for e in events] == ["stack"] and str(c.stack) == "p1 < v"
    assert c.transition.progress(1.002) == pytest.approx(0.002 / 1.5)  # started at 1.0, not at 1.002
    assert handler.scheduled == []


def test_scheduled_stacks_apply_in_time_order_and_a_late_one_at_the_next_cycle(handler):
    c = handler.controller
    ask(handler, "stack.set", json.dumps({"stack": "p1 < z3 < v", "at": 3.0}))
    ask(handler, "stack.set", json.dumps({"stack": "p1 < v", "at": 2.0}))
    handler.apply_due(2.5)
    assert str(c.stack) == "p1 < v"
    handler.apply_due(3.0)
    assert str(c.stack) == "p1 < z3 < v"
    _, _, result = ask(handler, "stack.set", json.dumps({"stack": "p2 < v", "at": 2.0}), t=3.0)
    assert result["late"]  # its time has passed: applied by the next cycle, the transition starting there
    assert [e.detail for e in handler.apply_due(3.003)] == ["scheduled 'p2 < v' at 2 s"]
    assert str(c.stack) == "p2 < v" and c.transition.progress(3.003) == 0.0


@pytest.mark.parametrize(
    "argument, why",
    [
        ('{"stack": "p1 < nope", "at": 1}', "nope"),
        ('{"stack": "p1", "at": "soon"}', "finite number"),
        ('{"stack": "p1", "at": NaN}', "finite number"),
        ('{"stack": "p1", "when": 1}', "JSON argument"),
        ('{"stack": ', "valid JSON"),
    ],
)
def test_a_bad_scheduled_stack_is_rejected_on_arrival(handler, argument, why):
    reply, event, _ = ask(handler, "stack.set", argument)
    assert not reply.ok and why in reply.error and event is None and handler.scheduled == []


def test_a_json_stack_set_without_a_time_applies_at_once(handler):
    reply, event, _ = ask(handler, "stack.set", json.dumps({"stack": "p1 < v"}), t=2.0)
    assert reply.ok and event is not None and str(handler.controller.stack) == "p1 < v"


@pytest.mark.parametrize("model", ["iiwa7", "panda", "ur5", "xarm7"])
def test_the_arm_s_speed_limits_bound_u_from_start_up_and_cannot_be_removed(model):
    """The description's velocity limits become the controller's input limit (velocity mode): the robot refuses
    a faster command, so the QP never asks for one."""
    arm = load_arm(model)
    controller = build_controller(ControllerServiceConfig(arm=arm, solver="daqp"))
    lo, hi = controller._input_bounds()
    np.testing.assert_array_equal(hi, arm.velocity_limits)
    np.testing.assert_array_equal(lo, -arm.velocity_limits)
    reply, _, _ = ask(RequestHandler(controller, 0.25), "task.remove", "arm_velocity_limits")
    assert not reply.ok and "fixed at start-up" in reply.error
    torque = build_controller(ControllerServiceConfig(arm=arm, solver="daqp", mode=Mode.TORQUE))
    assert not torque.limits  # its input is a torque: TorqueConfig bounds it
