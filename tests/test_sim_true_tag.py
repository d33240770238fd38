"""The simulator's true tag pose (esb up --no-camera) is what vision finds in the rendered image."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import esb_simulator  # noqa: F401  (picks the headless GL backend; mujoco is imported after it)
from esb_robots import iiwa7 as iiwa
from esb_simulator.camera import CameraRenderer
from esb_simulator.physics import Simulation, Snapshot
from esb_simulator.true_tag import TrueTag
from esb_vision.detector import TagDetector

WIDTH, HEIGHT = 320, 240


@pytest.fixture(scope="module")
def scene():
    sim = Simulation(np.array(iiwa.DEFAULT_Q0))
    renderer = CameraRenderer(sim.model, WIDTH, HEIGHT)
    yield sim.model, renderer
    renderer.close()


@pytest.mark.parametrize("dq", [np.zeros(7), np.array([0.03, -0.02, 0.0, 0.03, 0.02, -0.03, 0.2])])
def test_the_true_tag_is_where_vision_sees_it(scene, dq):
    model, renderer = scene
    snapshot = Snapshot(7, 0.021, np.array(iiwa.DEFAULT_Q0) + dq)
    renderer.load(snapshot)
    seen = TagDetector().detect(renderer.render(), renderer.intrinsics.K)
    assert seen is not None, "vision does not find the tag at this configuration"
    true = TrueTag(model, WIDTH, HEIGHT).detection(snapshot)
    assert true.visible and true.source == "simulator"
    assert true.header.stamp == snapshot.stamp and true.image_seq == 1
    assert np.linalg.norm(np.array(true.position) - seen.position) < 0.01
    assert np.allclose(np.linalg.norm(true.bearing), 1.0)
    turn = Rotation.from_quat(true.orientation) * Rotation.from_quat(seen.orientation).inv()
    assert np.degrees(turn.magnitude()) < 3.0


def test_a_tag_outside_the_image_is_not_visible(scene):
    model, _ = scene
    q = np.array(iiwa.DEFAULT_Q0)
    q[0] += np.pi / 2  # the arm, and its camera, turned a quarter away from the tag
    true = TrueTag(model, WIDTH, HEIGHT).detection(Snapshot(1, 0.0, q))
    assert not true.visible and len(true.position) == 0
