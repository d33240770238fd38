"""Stack changes within the deadline: every QP a new stack needs is prepared before it is due.

The controller service's cycle (RequestHandler, ControlCycle) on the paper's tasks, closed with the simulator's
robot and its true tag, a compressed timeline sent ahead as `esb up` sends it; between cycles the controller
prepares as the service does in its idle time (a few EsbController.prepare_step). No cycle may set a solver up
(OSQP's set-up and factorization, about as long as a whole cycle) and the answers must be the ones an unprepared
controller gives, bit for bit, in velocity and torque mode, ESB and HQP.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import esb_simulator  # noqa: F401  (picks the headless GL backend; mujoco is imported after it)
from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_core.solvers.osqp_solver import OsqpSolver
from esb_core.stack import parse_stack
from esb_robots import scenario_path
from esb_robots.catalog import load_arm
from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request
from esb_simulator.robot import SimulatedRobot
from esb_simulator.service import SimulatorConfig
from esb_simulator.true_tag import TrueTag

# the paper's stacks, closer together: nested Prop. 7 blends (T = 1.5 s) and, once the tag is no longer fed, the
# look-at turning unavailable (blended out) inside a stack
TIMELINE = ((0.0, "empty"), (0.03, "p1 < v"), (0.3, "p1 < z3 < v"), (0.6, "p1 < p2 < v"), (0.75, "p2 < p1 < v"))
TAG_UNTIL = 0.5  # [s] the tag is fed until then: v turns unavailable max_age later
UNTIL = 1.0
STEPS_PER_IDLE = 3  # prepare_step calls between two cycles (the service: as many as fit its idle time)


class SetUpCounter:
    """Counts OSQP set-ups (OsqpSolver._create, the set-up and factorization) while `counting`."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch):
        self.counting = False
        self.in_cycles = 0
        create = OsqpSolver._create

        def counted(solver: OsqpSolver, c, lo, hi) -> None:
            self.in_cycles += self.counting
            create(solver, c, lo, hi)

        monkeypatch.setattr(OsqpSolver, "_create", counted)


def _run(mode: Mode, controller_type: str, prepare: bool, counter: SetUpCounter | None = None) -> np.ndarray:
    """Every command of a closed-loop run of TIMELINE (velocity or torque, per cycle)."""
    arm = load_arm("iiwa7")
    config = ControllerServiceConfig(tasks_file=scenario_path("paper"), mode=mode, controller=controller_type)
    controller = build_controller(config)
    cycle = ControlCycle(controller, config)
    requests = RequestHandler(controller, config.vision_max_age)
    for at, stack in TIMELINE:
        reply, _ = requests.handle(make_request("stack.set", json.dumps({"stack": stack, "at": at})), 0)
        assert reply.ok, reply.error
    while prepare and controller.prepare_step():  # before the first state, as the service does
        pass
    robot = SimulatedRobot(np.array(arm.q0, float), mode=mode, arm=arm)
    camera = SimulatorConfig(arm=arm)
    tags = TrueTag(robot.physics.model, camera.camera_width, camera.camera_height)
    commands = []
    k = 0
    while robot.physics.time < UNTIL:
        if k % camera.camera_every == 0 and robot.physics.time < TAG_UNTIL:
            cycle.on_detection(tags.detection(robot.snapshot()), requests.vision_tasks())
        state = robot.joint_state()
        if counter is not None:
            counter.counting = True
        requests.apply_due(state.header.stamp)
        out = cycle.on_state(state)
        if counter is not None:
            counter.counting = False
        commands.append([*out.command.velocity.u, *out.command.torque.tau])
        robot.cycle(out.command)
        for _ in range(STEPS_PER_IDLE if prepare else 0):
            controller.prepare_step()
        k += 1
    assert cycle.holds == 0
    return np.array(commands)


@pytest.mark.parametrize("controller_type", ["esb", "hqp"])
@pytest.mark.parametrize("mode", [Mode.VELOCITY, Mode.TORQUE])
def test_no_cycle_sets_up_a_solver_and_the_answers_are_an_unprepared_controllers(monkeypatch, mode, controller_type):
    counter = SetUpCounter(monkeypatch)
    prepared = _run(mode, controller_type, prepare=True, counter=counter)
    assert counter.in_cycles == 0  # every stack's QPs (and its blends', its look-at-less variant's) were ready
    unprepared = _run(mode, controller_type, prepare=False, counter=counter)
    assert counter.in_cycles > 0  # the comparison: the same run setting its QPs up as it goes
    np.testing.assert_array_equal(prepared, unprepared)  # preparation uses no cycle data: same answers


def test_a_scheduled_stack_is_prepared_ahead():
    config = ControllerServiceConfig(tasks_file=scenario_path("paper"))
    controller = build_controller(config)
    requests = RequestHandler(controller, config.vision_max_age)
    reply, _ = requests.handle(make_request("stack.set", '{"stack": "p1 < z3 < v", "at": 9}'), 0.0)
    assert reply.ok
    while controller.prepare_step():
        pass
    for stack in ("p1 < z3 < v", "p1 < z3"):  # and the stack the look-at leaves when its tag is lost
        assert controller.ready(parse_stack(stack))


def _cycle_after(counter: SetUpCounter, requests: RequestHandler, cycle: ControlCycle, t: float) -> None:
    """One cycle at t, counting the set-ups in it."""
    state = pb.JointState(position=load_arm("iiwa7").q0, velocity=[0.0] * 7)
    state.header.seq, state.header.stamp = round(t / 0.003) + 1, t
    counter.counting = True
    requests.apply_due(t)
    cycle.on_state(state)
    counter.counting = False


@pytest.mark.parametrize("controller_type", ["esb", "hqp"])
def test_a_live_stack_set_or_safety_task_leaves_the_next_cycle_nothing_to_set_up(monkeypatch, controller_type):
    counter = SetUpCounter(monkeypatch)
    config = ControllerServiceConfig(tasks_file=scenario_path("paper"), controller=controller_type)
    controller = build_controller(config)  # never prepared in idle time: no spares at all
    cycle = ControlCycle(controller, config)
    requests = RequestHandler(controller, config.vision_max_age)
    _cycle_after(counter, requests, cycle, 0.0)
    for k, (command, argument) in enumerate(
        [
            ("stack.set", "p1 < z3"),
            ("stack.set", "z3 < p2 < p1"),  # a blend of two stacks, both new
            (
                "task.add",
                json.dumps({"name": "elbow", "type": "joint_limits", "lower": [-2.9] * 7, "upper": [2.9] * 7}),
            ),
        ]
    ):
        t = 0.003 * (k + 1)
        reply, _ = requests.handle(make_request(command, argument), t - 0.003)
        assert reply.ok, reply.error
        _cycle_after(counter, requests, cycle, t)
        assert counter.in_cycles == 0, f"{command} {argument}: the next cycle set a solver up"
