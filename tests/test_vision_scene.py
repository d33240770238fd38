"""The detector on the simulator's own MuJoCo render of the wrist camera at its default configuration."""

import numpy as np
import pytest

import esb_simulator  # noqa: F401  (picks the headless GL backend; mujoco is imported after it)


@pytest.mark.parametrize(("width", "height"), [(320, 240), (640, 480)])
def test_tag_in_the_rendered_scene(width, height):
    import mujoco
    from scipy.spatial.transform import Rotation

    from esb_robots.camera import CAMERA_NAME
    from esb_robots.catalog import load_arm
    from esb_robots.iiwa7 import DEFAULT_Q0, JOINT_NAMES
    from esb_robots.mujoco_scene import scene_model
    from esb_robots.scene import CAMERA_SITE, TAG_SITE
    from esb_vision.detector import TagDetector

    model = scene_model(load_arm("iiwa7"))
    data = mujoco.MjData(model)
    for name, q in zip(JOINT_NAMES, DEFAULT_Q0, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = q
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, camera=CAMERA_NAME)
        image = renderer.render()
    # MuJoCo's symmetric frustum, square pixels, pixel centres at integers
    f = 0.5 * height / np.tan(np.deg2rad(model.cam_fovy[model.camera(CAMERA_NAME).id]) / 2.0)
    K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])

    det = TagDetector().detect(image, K)
    assert det is not None, "tag not found in the simulator's render"
    camera, tag = data.site(CAMERA_SITE), data.site(TAG_SITE)
    R_cam = camera.xmat.reshape(3, 3)
    truth = R_cam.T @ (tag.xpos - camera.xpos)
    assert 0.2 < det.position[2] < 2.0  # plausible: in front of the camera, within the cell
    assert np.linalg.norm(det.position - truth) < 0.01
    rotation_truth = Rotation.from_matrix(R_cam.T @ tag.xmat.reshape(3, 3))
    assert np.degrees((Rotation.from_quat(det.orientation) * rotation_truth.inv()).magnitude()) < 3.0
