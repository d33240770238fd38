"""When the recorder's scene goes out: the whole scene at the first sample and again every SCENE_PERIOD_S of log time
(so that a seek finds it), a moving target every TARGET_PERIOD_S at its p_d(t) of simulation time, and a task's
addition or removal at once (a removal as a deletion of its target)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from esb_recorder.scene_publisher import SCENE_PERIOD_S, TARGET_PERIOD_S, ScenePublisher
from esb_robots.catalog import load_arm
from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.scene_entities import link_entity_id, target_entity_id

S = 1_000_000_000  # ns per s
SINE = {"type": "sine", "center": [0.4, 0.0, 0.6], "amplitude": [0.0, 0.1, 0.0], "frequency_hz": 0.25}
ROBOT = "iiwa"


@pytest.fixture(scope="module")
def arm():
    return load_arm("iiwa7")


def sample(publisher: ScenePublisher, log_s: float, sim_s: float, key: str = "joint_state", payload: bytes = b""):
    """The updates after one sample on esb/iiwa/<key> received at log_s [s] carrying simulation time sim_s [s]."""
    attachment = topics.attachment(1, sim_s, 0)
    return [
        SceneUpdate.FromString(u)
        for u in publisher.observe(f"esb/{ROBOT}/{key}", payload, attachment, round((100 + log_s) * S))
    ]


def ids(update: SceneUpdate) -> set[str]:
    return {e.id for e in update.entities}


def test_the_whole_scene_goes_out_first_and_every_period(arm) -> None:
    p1 = {"name": "p1", "type": "position", "frame": "ee", "target": [0.3, 0.2, 0.8]}
    publisher = ScenePublisher(arm, ROBOT, [p1])
    first = sample(publisher, 0.0, 0.0)
    assert len(first) == 1 and link_entity_id("link3") in ids(first[0]) and "tag" in ids(first[0])
    assert target_entity_id("p1") in ids(first[0])
    assert sample(publisher, 1.0, 0.3) == [] and sample(publisher, SCENE_PERIOD_S - 0.01, 1.0) == []  # static
    again = sample(publisher, SCENE_PERIOD_S, 1.5)
    assert len(again) == 1 and ids(again[0]) == ids(first[0])
    assert again[0].entities[0].timestamp.ToNanoseconds() == round(1.5 * S)  # simulation time, as the tf's


def test_a_moving_target_follows_its_trajectory(arm) -> None:
    publisher = ScenePublisher(arm, ROBOT, [{"name": "p2", "type": "position", "frame": "ee", "target": SINE}])
    sample(publisher, 0.0, 0.0)
    assert sample(publisher, TARGET_PERIOD_S / 2, 0.5) == []
    (update,) = sample(publisher, TARGET_PERIOD_S, 1.0)
    assert ids(update) == {target_entity_id("p2")}  # only the target, not the whole scene
    p = update.entities[0].spheres[0].pose.position
    expected = [0.4, 0.1 * np.sin(2 * np.pi * 0.25 * 1.0), 0.6]
    assert (p.x, p.y, p.z) == pytest.approx(expected)


def test_task_events_add_and_delete_targets_at_once(arm) -> None:
    publisher = ScenePublisher(arm, ROBOT, [])
    (first,) = sample(publisher, 0.0, 0.0)
    assert not any(i.startswith("target/") for i in ids(first))
    spec = {"name": "p3", "type": "position", "frame": "ee", "target": [0.5, 0.0, 0.5]}
    added = pb.ControllerEvent(kind=pb.EVENT_KIND_TASK_ADDED, detail=json.dumps(spec)).SerializeToString()
    (update,) = sample(publisher, 0.5, 0.5, "controller/event", added)
    assert ids(update) == {target_entity_id("p3")}
    removed = pb.ControllerEvent(kind=pb.EVENT_KIND_TASK_REMOVED, detail="p3").SerializeToString()
    (update,) = sample(publisher, 0.6, 0.6, "controller/event", removed)
    assert [(d.type, d.id) for d in update.deletions] == [(SceneEntityDeletion.MATCHING_ID, target_entity_id("p3"))]
    malformed = sample(publisher, 0.7, 0.7, "controller/event", b"\xff\xff")
    assert malformed == []  # a payload that does not parse changes nothing


def test_distance_tasks_obstacles_are_drawn_where_they_are_and_deleted_with_their_task(arm) -> None:
    """A scenario's distance task (its safety section) is drawn as its shape at its position at simulation time;
    a moving one follows its trajectory; removing the task deletes its obstacle."""
    from esb_robots.scene_targets import scenario_task_specs
    from esb_runtime.scene_entities import obstacle_entity_id

    text = (
        "tasks: []\nsafety:\n"
        "  - {name: box, type: distance, shape: box, size: [0.04, 0.02, 0.04], position: [0.5, 0.1, 0.6]}\n"
        f"  - {{name: ball, type: distance, shape: sphere, size: [0.05], position: {json.dumps(SINE)}}}\n"
    )
    publisher = ScenePublisher(arm, ROBOT, scenario_task_specs(text))
    (first,) = sample(publisher, 0.0, 0.0)
    entities = {e.id: e for e in first.entities}
    box = entities[obstacle_entity_id("box")].cubes[0]
    assert (box.size.x, box.size.y, box.size.z) == pytest.approx((0.08, 0.04, 0.08))
    assert (box.pose.position.x, box.pose.position.y, box.pose.position.z) == pytest.approx((0.5, 0.1, 0.6))
    (update,) = sample(publisher, TARGET_PERIOD_S, 1.0)  # the sphere moves: it goes out again
    ball = {e.id: e for e in update.entities}[obstacle_entity_id("ball")].spheres[0]
    assert ball.pose.position.y == pytest.approx(0.1 * np.sin(2 * np.pi * 0.25 * 1.0))
    assert ball.size.x == pytest.approx(0.1)
    removed = pb.ControllerEvent(kind=pb.EVENT_KIND_TASK_REMOVED, detail="box").SerializeToString()
    (update,) = sample(publisher, TARGET_PERIOD_S + 0.01, 1.01, "controller/event", removed)
    assert [(d.type, d.id) for d in update.deletions] == [(SceneEntityDeletion.MATCHING_ID, obstacle_entity_id("box"))]
