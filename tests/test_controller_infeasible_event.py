"""The controller's "infeasible" event (esb_controller.cycle): when two walls squeeze the arm and its hard distance
rows admit no input, the first cycle of the failure gives one ControllerEvent naming the rows and the hold, not every
cycle; a second squeeze after the walls drew back gives a second one. The walls are obstacles of the controller's
world, moved by obstacle.move requests; `esb log info` counts the events."""

from __future__ import annotations

import json

import numpy as np

from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle
from esb_controller.requests import RequestHandler
from esb_controller.service import build_controller
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request
from esb_tools.logs.info import infeasible_count
from esb_tools.logs.timeline import Event as LogEvent
from esb_tools.logs.timeline import StackTimeline

DT = 0.003
D_MIN = 0.03


def state(seq: int, q: np.ndarray) -> pb.JointState:
    msg = pb.JointState(position=q.tolist(), velocity=[0.0] * q.size)
    msg.header.seq, msg.header.stamp = seq, seq * DT
    return msg


def test_one_event_per_infeasible_episode_naming_the_rows():
    config = ControllerServiceConfig(solver="daqp")
    controller = build_controller(config)
    cycle, handler = ControlCycle(controller, config), RequestHandler(controller, config.vision_max_age)
    q = np.array(config.arm.q0, float)
    controller.model.update(q)
    elbow = controller.model.position("link4")

    def send(command: str, spec: dict) -> None:
        reply, _ = handler.handle(make_request(command, json.dumps(spec)), 0.0)
        assert reply.ok, reply.error

    def walls(gap: float, speed: float) -> None:
        """Both walls `gap` [m] either side of the elbow, closing in at `speed` [m/s] from now."""
        t = seq * DT
        for side, sign in (("left", 1.0), ("right", -1.0)):
            start = elbow + np.array([0.0, sign * (gap + speed * t), 0.0])
            position = {"type": "linear", "start": start.tolist(), "velocity": [0.0, -sign * speed, 0.0]}
            spec = {"name": f"wall_{side}", "shape": "box", "size": [1.0, 0.02, 1.0], "position": position}
            if f"wall_{side}" in controller.model.obstacles:
                send("obstacle.move", {"name": spec["name"], "position": position})
            else:
                send("obstacle.add", spec)
                send("task.add", {"name": f"clear_{side}", "type": "distance", "obstacle": f"wall_{side}",
                                  "d_min": D_MIN, "links": ["link4", "link5", "link6", "link7"]})  # fmt: skip

    seq = 1
    events: list = []
    walls(0.3, 0.4)
    for _ in range(2):  # two squeezes, the walls drawn back in between
        failed = 0
        for _ in range(600):
            before = controller.qp_failures
            out = cycle.on_state(state(seq, q))
            events += [e for e in out.events if e.kind == "infeasible"]
            q = q + DT * np.array(out.command.velocity.u)
            failed += controller.qp_failures - before
            seq += 1
            if failed > 50:  # held for 50 cycles: the QP stays infeasible
                break
        assert failed > 50, "the walls closed in and the QP never became infeasible"
        walls(0.3, 0.4)  # drawn back, closing in again
    assert len(events) == 2 and cycle.infeasible_episodes == 2
    detail = json.loads(events[0].detail)
    assert {row.split("[")[0] for row in detail["rows"]} == {"clear_left", "clear_right"}, detail
    assert detail["hold"] == "u = 0, q_d kept" and "admit no input" in detail["status"]
    timeline = StackTimeline(events=[LogEvent(1.0, e.kind, e.stack, e.previous_stack, e.detail) for e in events])
    assert infeasible_count(timeline) == 2
