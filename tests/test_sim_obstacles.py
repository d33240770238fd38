"""The world's obstacles in the simulator's camera (esb_robots.obstacle_geoms, esb_simulator.world): visual geoms
added to the rendered scene, from the controller's events; the snapshot carries them to the camera process; end to
end in process, a scenario's ball in front of the wrist camera appears in the recorded images while its distance
task keeps d >= d_min."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from e2e_system import in_process_env, in_process_up

import esb_simulator  # noqa: F401  (selects MUJOCO_GL before mujoco is imported)
from esb_robots import iiwa7 as iiwa
from esb_robots import obstacle_geoms
from esb_runtime.decode import Drops
from esb_runtime.msgs import esb_pb2 as pb
from esb_simulator.camera import CameraRenderer
from esb_simulator.robot import SimulatedRobot
from esb_simulator.world import take_event

BALL_IN_VIEW = [0.784, 0.0, 0.578]  # [m] 25 cm along the wrist camera's axis at the iiwa's start (DEFAULT_Q0)


def red_pixels(rgb: np.ndarray) -> int:
    """Pixels of the obstacles' half transparent red (the scene has no other red)."""
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return int(((r > 150) & (g < 100) & (b < 100)).sum())


def event(kind: int, detail: str) -> bytes:
    return pb.ControllerEvent(kind=kind, detail=detail).SerializeToString()


@pytest.fixture(scope="module")
def renderer():
    robot = SimulatedRobot(np.array(iiwa.DEFAULT_Q0))
    out = CameraRenderer(robot.physics.model, 160, 120)
    yield out
    out.close()


def test_the_camera_shows_an_obstacle_from_the_controllers_events_and_forgets_a_removed_one(renderer):
    robot = SimulatedRobot(np.array(iiwa.DEFAULT_Q0))
    drops = Drops()

    def frame() -> np.ndarray:
        renderer.load(robot.snapshot())
        return renderer.render()

    assert red_pixels(frame()) == 0
    spec = {"name": "ball", "shape": "sphere", "size": [0.04], "position": BALL_IN_VIEW}
    assert take_event(robot.world, drops, event(pb.EVENT_KIND_OBSTACLE_ADDED, json.dumps(spec)))
    seen = red_pixels(frame())
    assert seen > 500  # a 4 cm ball 25 cm away: about a tenth of a 160 x 120 image
    moved = {**spec, "position": [0.784, 0.3, 0.578]}  # out of the field of view
    assert take_event(robot.world, drops, event(pb.EVENT_KIND_OBSTACLE_MOVED, json.dumps(moved)))
    assert red_pixels(frame()) < seen / 10
    assert take_event(robot.world, drops, event(pb.EVENT_KIND_OBSTACLE_ADDED, json.dumps(spec | {"name": "b2"})))
    assert take_event(robot.world, drops, event(pb.EVENT_KIND_OBSTACLE_REMOVED, "b2"))
    assert robot.world.obstacles[0].name == "ball" and len(robot.world.obstacles) == 1
    assert not take_event(robot.world, drops, b"\xff not an event")


def test_rows_round_trip_through_the_snapshot_buffer():
    import multiprocessing as mp

    from esb_simulator.snapshot_buffer import SnapshotBuffer

    robot = SimulatedRobot(np.array(iiwa.DEFAULT_Q0))
    robot.world.add({"name": "box", "shape": "box", "size": [0.1, 0.2, 0.3], "position": [1, 2, 3], "rpy": [0, 0, 1]})
    buffer = SnapshotBuffer(mp.get_context("spawn"), robot.physics.model.nq)
    buffer.write(robot.snapshot())
    _, back = buffer.read()
    assert back.obstacles.shape == (obstacle_geoms.SLOTS, obstacle_geoms.ROW)
    np.testing.assert_allclose(back.obstacles[0, :7], [obstacle_geoms.CODES["box"], 0.1, 0.2, 0.3, 1, 2, 3])
    assert not back.obstacles[1:].any()


SCENARIO = f"""
name: ball_in_view
model: iiwa7
obstacles:
  - {{name: ball, shape: sphere, size: [0.04], position: {BALL_IN_VIEW}}}
tasks:
  - {{name: hold, type: position, frame: ee, target: [0.574, 0.0, 0.737], k: 20.0, gain: 2.0}}
safety:
  - {{name: clear, type: distance, obstacle: ball, d_min: 0.03}}
timeline:
  - {{time: 0, stack: hold}}
until: 1
"""


@pytest.mark.integration
def test_in_process_the_scenarios_obstacle_is_in_the_camera_images_and_kept_away(tmp_path: Path):
    from esb_tools.logs.read import open_log

    scenario, log = tmp_path / "ball_in_view.yaml", tmp_path / "run.mcap"
    scenario.write_text(SCENARIO)
    result = subprocess.run(in_process_up(scenario, 1.0, log), capture_output=True, text=True, env=in_process_env(),
                            timeout=300)  # fmt: skip
    assert result.returncode == 0, result.stderr
    info = subprocess.run([sys.executable, "-m", "esb_supervisor", "log", "info", "--json", str(log)],
                          capture_output=True, text=True)  # fmt: skip
    assert info.returncode == 0, info.stderr
    least = min(s["min_distance"]["clear"] for s in json.loads(info.stdout)["segments"])
    assert least >= 0.03 - 1e-3
    counts = []
    with open_log(log) as read:
        for m in read.messages():
            if m.schema == "foxglove.CompressedImage" and m.decoded is not None:
                bgr = cv2.imdecode(np.frombuffer(m.decoded.data, np.uint8), cv2.IMREAD_COLOR)
                rgb = bgr[..., ::-1]
                counts.append(red_pixels(rgb))
    assert counts and min(counts) > 0.02 * rgb.shape[0] * rgb.shape[1], counts
