"""Every log carries the arm's 3D scene: the real recorder process, for each shipped arm, writes esb/<robot>/scene
(foxglove.SceneUpdate) with an entity for every link that has geometry, locked to a frame the simulator's tf
carries, and the tag, the camera's frustum and the scenario's position targets; so does a user's own URDF. Read
back from the MCAP file with the mcap library's own protobuf decoder."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import pytest
from e2e_system import free_port
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from esb_robots.catalog import load_arm, model_names
from esb_robots.mujoco_scene import scene_model
from esb_robots.scene_geometry import WORLD_FRAME, arm_bodies, scene_shapes
from esb_runtime.scene_entities import link_entity_id, target_entity_id
from esb_runtime.session import SessionConfig, open_session
from esb_simulator.camera import frame_transforms
from esb_testing.synthetic_log import SyntheticRun

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ROBOT = "iiwa"  # the synthetic run's key namespace, whatever the arm
OWN = "own-urdf"  # a user's URDF (a copy of the UR5's)
SCENARIO = """name: scene_test
tasks:
  - {name: p1, type: position, frame: ee, target: [0.3, 0.2, 0.8]}
  - {name: v, type: look_at, frame: camera, source: vision, desired: [0, 0, 1]}
timeline: []
"""


@pytest.fixture(scope="module")
def router() -> str:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open_session(SessionConfig(mode="router", listen=[endpoint], connect=[])):
        yield endpoint


def record(tmp_path: Path, endpoint: str, model: str, frames: dict[str, str]) -> Path:
    """A short synthetic run recorded by the real recorder process, its robot's model (and frames) in the system
    file it is given."""
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(SCENARIO)
    path = tmp_path / "run.mcap"
    system = tmp_path / "system.json"
    system.write_text(json.dumps({"robots": [{"name": ROBOT, "model": model, **frames}]}))
    proc = subprocess.Popen(
        [
            *(sys.executable, "-m", "esb_recorder", "--config", str(system), "--connect", endpoint),
            *("--log", str(path), "--attach", str(scenario), "--images", "raw"),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not path.exists() and time.monotonic() < deadline:  # the recorder has started
            time.sleep(0.1)
        time.sleep(0.5)
        with open_session(SessionConfig(connect=[endpoint])) as session:
            SyntheticRun(duration_s=0.4, images=False, reliable=True).publish(session)
        time.sleep(0.5)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "no 3D scene" not in err, err
    return path


def scene_updates(path: Path) -> tuple[list, dict[str, str]]:
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        updates = [
            (channel, schema, decoded)
            for schema, channel, _, decoded in reader.iter_decoded_messages(topics=[f"esb/{ROBOT}/scene"])
        ]
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return updates, metadata.get("scene", {})


def own_urdf(tmp_path: Path) -> tuple[str, dict[str, str]]:
    """A user's own description: a copy of the UR5's URDF in a folder of its own (as tests/test_e2e_arms.py)."""
    urdf = tmp_path / "my_arm" / "my_arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(load_arm("ur5").description.read_text())
    return str(urdf), {"ee_frame": "tool0", "camera_frame": "tool0"}


@pytest.mark.parametrize("model", [*model_names(), OWN])
def test_every_log_carries_the_arms_scene(model: str, router: str, tmp_path: Path) -> None:
    model, env = own_urdf(tmp_path) if model == OWN else (model, {})
    path = record(tmp_path, router, model, env)
    updates, scene_metadata = scene_updates(path)
    assert updates, f"no esb/{ROBOT}/scene messages in the {model} log"
    channel, schema, first = updates[0]
    assert schema.name == "foxglove.SceneUpdate" and channel.message_encoding == "protobuf"
    assert scene_metadata["model"] == model

    mj = scene_model(load_arm(model, env.get("ee_frame"), env.get("camera_frame")))
    data = mujoco.MjData(mj)
    mujoco.mj_kinematics(mj, data)
    tf_frames = {t.child_frame_id for t in frame_transforms(mj, data, 0.0).transforms} | {WORLD_FRAME}
    entities = {e.id: e for e in first.entities}
    for entity in entities.values():
        assert entity.frame_id in tf_frames, f"{entity.id} is locked to {entity.frame_id!r}, which tf does not carry"
        assert entity.frame_locked
    # every link with visible geometry has its entity, with a primitive per geom at least
    links = {s.frame for s in scene_shapes(mj)} - {WORLD_FRAME}
    assert links and links <= set(arm_bodies(mj))
    for link in links:
        entity = entities.get(link_entity_id(link))
        assert entity is not None, f"{model}: no geometry for link {link}"
        primitives = [*entity.cubes, *entity.spheres, *entity.cylinders, *entity.triangles]
        geoms = [s for s in scene_shapes(mj) if s.frame == link]
        assert len(primitives) >= len(geoms)
        for tri in entity.triangles:
            assert tri.points and len(tri.indices) % 3 == 0 and max(tri.indices) < len(tri.points)
    assert entities["tag"].frame_id == "tag" and entities["tag"].triangles[0].colors
    assert entities["camera_frustum"].frame_id == "camera" and entities["camera_frustum"].lines
    target = entities[target_entity_id("p1")]
    p = target.spheres[0].pose.position
    assert (p.x, p.y, p.z) == pytest.approx((0.3, 0.2, 0.8))
    assert target_entity_id("v") not in entities  # a look-at task has no target point
