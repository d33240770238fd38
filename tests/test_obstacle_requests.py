"""Obstacles as the controller's world (esb_core.obstacles): the requests obstacle.add|move|remove|list, checked
before they are sent (esb_runtime.requests) and by the controller (esb_controller.requests), one line for each bad
input; a move replaces the obstacle between two cycles, so the distance task naming it sees the new one in the very
next cycle; the scenario's and the system file's `obstacles:` lists."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esb_config.models import ObstacleShape, Robot
from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_core.models.collision import SHAPES
from esb_core.obstacles import obstacle_from_spec
from esb_core.tasks.spec import TaskSpecError
from esb_robots.iiwa7 import DEFAULT_Q0
from esb_robots.scenario import SCENARIO_DIR
from esb_robots.scenario import load as load_scenario
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import RequestError, make_request, obstacle_spec

DT = 0.003
BALL = {"name": "ball", "shape": "sphere", "size": [0.05], "position": [0.574, 0.25, 0.737]}  # 25 cm beside the hand
CLEAR = {"name": "clear", "type": "distance", "obstacle": "ball", "d_min": 0.03}


def state(seq: int, q) -> pb.JointState:
    msg = pb.JointState(position=list(q), velocity=[0.0] * 7)
    msg.header.seq, msg.header.stamp = seq, seq * DT
    return msg


@pytest.fixture
def system():
    config = ControllerServiceConfig(solver="daqp")
    controller = build_controller(config)
    return ControlCycle(controller, config), RequestHandler(controller, config.vision_max_age)


def send(handler: RequestHandler, command: str, argument: str = "") -> tuple[pb.Reply, object]:
    return handler.handle(make_request(command, argument), 0.0)


def ok(handler: RequestHandler, command: str, argument: str = ""):
    reply, event = send(handler, command, argument)
    assert reply.ok, reply.error
    return json.loads(reply.result), event


def test_a_move_is_seen_by_the_distance_task_in_the_next_cycle(system):
    cycle, handler = system
    _, event = ok(handler, "obstacle.add", json.dumps(BALL))
    assert event.kind == "obstacle_added" and json.loads(event.detail)["name"] == "ball"
    ok(handler, "task.add", json.dumps(CLEAR))
    before = {c.task: c for c in cycle.on_state(state(1, DEFAULT_Q0)).status.clearances}["clear"]
    assert before.other == "ball"
    # 10 cm nearer the hand: d shrinks by close to 10 cm
    _, event = ok(handler, "obstacle.move", json.dumps({"name": "ball", "position": [0.574, 0.15, 0.737]}))
    assert event.kind == "obstacle_moved" and json.loads(event.detail)["size"] == [0.05]  # the rest kept
    after = {c.task: c for c in cycle.on_state(state(2, DEFAULT_Q0)).status.clearances}["clear"]
    assert before.distance - after.distance > 0.08, (before, after)
    listing, _ = ok(handler, "obstacle.list")
    assert listing["obstacles"][0]["position"] == [0.574, 0.15, 0.737] and listing["used_by"] == {"ball": ["clear"]}


def test_remove_is_refused_while_a_task_names_the_obstacle(system):
    _, handler = system
    ok(handler, "obstacle.add", json.dumps(BALL))
    ok(handler, "task.add", json.dumps(CLEAR))
    reply, _ = send(handler, "obstacle.remove", "ball")
    assert not reply.ok and "clear" in reply.error and "\n" not in reply.error
    ok(handler, "task.remove", "clear")
    _, event = ok(handler, "obstacle.remove", "ball")
    assert event.kind == "obstacle_removed" and event.detail == "ball"


@pytest.mark.parametrize(
    ("command", "argument", "says"),
    [
        ("obstacle.move", json.dumps({"name": "nowhere", "position": [0, 0, 1]}), "no obstacle named 'nowhere'"),
        ("obstacle.remove", "nowhere", "no obstacle named 'nowhere'"),
        ("obstacle.add", json.dumps(BALL), "already exists"),  # added once before
        ("obstacle.move", json.dumps({"name": "ball", "shape": "box"}), "a box needs a size of 3 entries"),
    ],
)
def test_the_controller_refuses_in_one_line(system, command, argument, says):
    _, handler = system
    ok(handler, "obstacle.add", json.dumps(BALL))
    reply, event = send(handler, command, argument)
    assert not reply.ok and says in reply.error and "\n" not in reply.error and event is None


def test_a_distance_task_naming_an_unknown_obstacle_is_refused(system):
    _, handler = system
    reply, _ = send(handler, "task.add", json.dumps(CLEAR))
    assert not reply.ok and "no obstacle named 'ball'" in reply.error and "esb obstacle add" in reply.error


@pytest.mark.parametrize(
    ("change", "says"),
    [
        ({"shape": "cone"}, "shape: must be one of sphere, box"),
        ({"size": [-0.1]}, "size: every entry must be a positive number"),
        ({"position": [0.5, math.nan, 0.5]}, "position: must be finite"),
        ({"rpy": [0, 0, math.inf]}, "rpy"),
        ({"name": "a b"}, "name: must be 1 to 64 letters"),
        ({"colour": "red"}, "unknown key(s) 'colour'"),
    ],
)
def test_bad_input_is_a_one_line_error_before_anything_is_sent(change, says):
    with pytest.raises(RequestError, match=r"^obstacle\.add: ") as exc:
        make_request("obstacle.add", json.dumps({**BALL, **change}))
    assert says in str(exc.value) and "\n" not in str(exc.value)


finite = st.floats(allow_nan=True, allow_infinity=True, width=64)
values = st.recursive(
    st.none() | st.booleans() | finite | st.integers() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
specs = st.fixed_dictionaries(
    {},
    optional={
        "name": st.sampled_from(["ball", "", "a b", "x" * 70]) | values,
        "shape": st.sampled_from([*SHAPES, "cone"]) | values,
        "size": st.lists(finite, max_size=4) | values,
        "position": st.lists(finite, min_size=3, max_size=3) | values,
        "rpy": st.lists(finite, max_size=4) | values,
    },
)


@settings(max_examples=300, deadline=None)
@given(spec=specs, command=st.sampled_from(["obstacle.add", "obstacle.move"]))
def test_any_spec_is_a_typed_request_or_one_line_error(spec, command):
    """Whatever a spec holds: a typed request whose spec reads back, or RequestError in one line."""
    try:
        text = json.dumps(spec)
    except ValueError:
        return
    try:
        request = make_request(command, text)
    except RequestError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(f"{command}: ")
        return
    back = obstacle_spec(getattr(request, command.replace(".", "_")))
    if command == "obstacle.add" and spec.get("shape") != "mesh":  # what was checked is what arrives (a mesh's
        # file is read where the controller runs: only its fields are checked before sending)
        assert obstacle_from_spec(back).spec() == obstacle_from_spec(spec).spec()


@settings(max_examples=100, deadline=None)
@given(text=st.text(max_size=60))
def test_any_text_is_a_request_or_one_line_error(text):
    for command in ("obstacle.add", "obstacle.move"):
        try:
            make_request(command, text)
        except RequestError as exc:
            assert "\n" not in str(exc)


def test_the_scenario_and_the_system_file_give_obstacles():
    sc = load_scenario(SCENARIO_DIR / "obstacle_moving.yaml")
    assert [o["name"] for o in sc.obstacles] == ["ball"] and sc.obstacles[0]["position"]["type"] == "sine"
    robot = Robot(obstacles=[BALL])
    assert obstacle_from_spec(robot.obstacles[0].spec()).spec() == obstacle_from_spec(BALL).spec()
    with pytest.raises(ValueError, match="a box needs a size of 3 entries"):
        Robot(obstacles=[{**BALL, "shape": "box"}])
    assert set(ObstacleShape.__args__) == set(SHAPES)  # the system file's shapes are esb_core's


def test_the_controller_loads_the_system_files_and_the_scenarios_obstacles():
    config = ControllerServiceConfig(
        solver="daqp", tasks_file=SCENARIO_DIR / "obstacle.yaml", obstacles=({**BALL, "name": "wall"},)
    )
    controller = build_controller(config)
    assert controller.model.obstacles.names() == ["wall", "box"]
    assert controller.safety["box"].obstacle == "box"


def test_an_inline_obstacle_is_the_tasks_own_and_checked_as_an_obstacle():
    from esb_core.tasks import task_from_spec

    task = task_from_spec({"name": "own", "type": "distance", "shape": "box", "size": [0.1, 0.1, 0.1],
                           "position": [0.5, 0, 0.5]})  # fmt: skip
    assert task.body(None).name == "own" and np.allclose(task.body(None).size, 0.1)
    with pytest.raises(TaskSpecError, match="a box needs a size of 3 entries"):
        task_from_spec({"name": "own", "type": "distance", "shape": "box", "size": [0.1], "position": [0.5, 0, 0.5]})
    with pytest.raises(TaskSpecError, match="not both"):
        task_from_spec({"name": "own", "type": "distance", "obstacle": "ball", "shape": "sphere", "size": [0.1],
                        "position": [0.5, 0, 0.5]})  # fmt: skip


CUBE_OBJ = "\n".join(
    [*(f"v {x} {y} {z}" for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05)),
     "f 1 2 4 3", "f 5 7 8 6", "f 1 5 6 2", "f 3 4 8 7", "f 1 3 7 5", "f 2 6 8 4"]
)  # fmt: skip


def test_a_mesh_obstacle_is_its_convex_hull_and_a_bad_file_one_line(system, tmp_path):
    """A 10 cm cube as an OBJ mesh keeps the same distance as the box primitive of its size."""
    cycle, handler = system
    cube = tmp_path / "cube.obj"
    cube.write_text(CUBE_OBJ)
    where = [0.574, 0.2, 0.737]
    ok(handler, "obstacle.add", json.dumps({"name": "mesh", "shape": "mesh", "mesh": str(cube), "position": where}))
    ok(handler, "obstacle.add", json.dumps({"name": "box", "shape": "box", "size": [0.05] * 3, "position": where}))
    for name in ("mesh", "box"):
        ok(handler, "task.add", json.dumps({"name": f"clear_{name}", "type": "distance", "obstacle": name}))
    clearances = {c.task: c.distance for c in cycle.on_state(state(1, DEFAULT_Q0)).status.clearances}
    assert 0.0 < clearances["clear_box"] < 0.25
    assert clearances["clear_mesh"] == pytest.approx(clearances["clear_box"], abs=1e-6)
    for path, says in ((tmp_path / "none.stl", "no such file"), (tmp_path / "cube.txt", "is not a mesh file")):
        reply, _ = send(handler, "obstacle.add", json.dumps({"name": "m2", "shape": "mesh", "mesh": str(path),
                                                             "position": where}))  # fmt: skip
        assert not reply.ok and says in reply.error and "\n" not in reply.error, reply.error
    (tmp_path / "bad.stl").write_text("not a mesh")
    bad = {"name": "m2", "shape": "mesh", "mesh": str(tmp_path / "bad.stl"), "position": where}
    reply, _ = send(handler, "obstacle.add", json.dumps(bad))
    assert not reply.ok and "cannot read the mesh" in reply.error and "\n" not in reply.error, reply.error
