"""The controller service's cycle with a collision task added by request: its status carries the task's distance
and closest pair (ControllerStatus.clearances), and the names of the rows when walls make the QP infeasible."""

import json

import pytest

from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_robots.iiwa7 import DEFAULT_Q0
from esb_robots.scenario import SCENARIO_DIR
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request

DT = 0.003


def state(seq, q):
    msg = pb.JointState(position=list(q), velocity=[0.0] * 7)
    msg.header.seq, msg.header.stamp = seq, seq * DT
    return msg


def test_status_carries_each_collision_tasks_distance_and_closest_pair():
    config = ControllerServiceConfig(tasks_file=SCENARIO_DIR / "paper_short.yaml", solver="daqp")
    controller = build_controller(config)
    cycle, handler = ControlCycle(controller, config), RequestHandler(controller, config.vision_max_age)
    ball = {"name": "ball", "type": "distance", "shape": "sphere", "size": [0.05], "position": [0.5, 0.3, 0.6],
            "d_min": 0.05}  # fmt: skip
    for spec in (ball, {"name": "self", "type": "self_collision"}):
        reply, _ = handler.handle(make_request("task.add", json.dumps(spec)), 0.0)
        assert reply.ok, reply.error
    status = cycle.on_state(state(1, DEFAULT_Q0)).status
    clearances = {c.task: c for c in status.clearances}
    assert set(clearances) == {"ball", "self"}
    assert clearances["ball"].other == "ball" and clearances["ball"].body.startswith("link")
    assert 0.0 < clearances["ball"].distance < 1.0 and clearances["ball"].d_min == 0.05
    by_name = {t.name: t for t in status.tasks}
    assert by_name["ball"].safety
    assert by_name["ball"].h == pytest.approx(clearances["ball"].distance - 0.05)
    assert not status.infeasible_rows
