"""pinocchio (iiwa7.xml) and MuJoCo (the scene esb_robots.mujoco_scene builds on it) agree on kinematics and
inertia; the iiwa 7 numbers hold."""

import esb_simulator  # noqa: F401  (selects MUJOCO_GL before mujoco is imported; see esb_robots.gl)

# isort: split
import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import least_squares

from esb_robots import iiwa7 as iiwa
from esb_robots.camera import CAMERA_NAME
from esb_robots.catalog import load_arm
from esb_robots.iiwa7 import JOINT_NAMES, LINK3_BODY
from esb_robots.mujoco_scene import scene_model
from esb_robots.scene import CAMERA_SITE, EE_SITE, TAG_SITE


@pytest.fixture(scope="module")
def pin_model():
    model = pin.buildModelFromMJCF(str(iiwa.model_path()))
    return model, model.createData()


@pytest.fixture(scope="module")
def mj():
    model = scene_model(load_arm("iiwa7"))
    return model, mujoco.MjData(model)


def _mj_frame(model, data, name):
    """Pose and 6xnv world-aligned Jacobian [linear; angular] of a site or body."""
    jac = np.zeros((6, model.nv))
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
    if site >= 0:
        mujoco.mj_jacSite(model, data, jac[:3], jac[3:], site)
        return data.site_xpos[site], data.site_xmat[site].reshape(3, 3), jac
    body = model.body(name).id
    mujoco.mj_jacBody(model, data, jac[:3], jac[3:], body)
    return data.xpos[body], data.xmat[body].reshape(3, 3), jac


def test_pinocchio_and_mujoco_agree_at_random_q(pin_model, mj):
    pmodel, pdata = pin_model
    model, data = mj
    assert tuple(pmodel.names[1:]) == JOINT_NAMES
    assert [model.joint(i).name for i in range(model.njnt)] == list(JOINT_NAMES)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-iiwa.POSITION_LIMITS, iiwa.POSITION_LIMITS)
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        pin.computeJointJacobians(pmodel, pdata, q)
        pin.framesForwardKinematics(pmodel, pdata, q)
        for name in (EE_SITE, CAMERA_SITE, LINK3_BODY):
            pos, rot, jac = _mj_frame(model, data, name)
            fid = pmodel.getFrameId(name)
            np.testing.assert_allclose(pdata.oMf[fid].translation, pos, atol=1e-9)
            np.testing.assert_allclose(pdata.oMf[fid].rotation, rot, atol=1e-9)
            pjac = pin.getFrameJacobian(pmodel, pdata, fid, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(pjac, jac, atol=1e-9)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        # pinocchio reads the MJCF armature and crba adds it, as MuJoCo does
        np.testing.assert_allclose(pin.crba(pmodel, pdata, q), full, atol=1e-9)
        # qvel = 0: MuJoCo's bias force is gravity alone
        np.testing.assert_allclose(pin.computeGeneralizedGravity(pmodel, pdata, q), data.qfrc_bias, atol=1e-9)


def test_limits_match_the_mjcf(pin_model, mj):
    pmodel, _ = pin_model
    model, _ = mj
    np.testing.assert_allclose(pmodel.upperPositionLimit, iiwa.POSITION_LIMITS, atol=1e-7)
    np.testing.assert_allclose(pmodel.lowerPositionLimit, -iiwa.POSITION_LIMITS, atol=1e-7)
    np.testing.assert_allclose(pmodel.effortLimit, iiwa.TORQUE_LIMITS)
    np.testing.assert_allclose(model.jnt_range[:, 1], iiwa.POSITION_LIMITS, atol=1e-7)
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], iiwa.TORQUE_LIMITS)
    np.testing.assert_allclose(model.jnt_actfrcrange[:, 1], iiwa.TORQUE_LIMITS)
    np.testing.assert_allclose(np.rad2deg(iiwa.VELOCITY_LIMITS), [98, 98, 100, 130, 140, 180, 180])
    assert np.all(np.abs(iiwa.DEFAULT_Q0) < 0.7 * iiwa.POSITION_LIMITS)


def test_iiwa7_kinematic_numbers(mj):
    model, data = mj
    data.qpos[:] = 0.0
    mujoco.mj_kinematics(model, data)
    joint_heights = [data.xanchor[model.joint(f"joint{i}").id][2] for i in (2, 4, 6)]
    np.testing.assert_allclose(joint_heights, [0.34, 0.74, 1.14], atol=1e-12)
    np.testing.assert_allclose(data.site_xpos[model.site(EE_SITE).id], [0, 0, 1.266], atol=1e-12)
    masses = model.body_mass[[model.body(f"link{i}").id for i in range(8)]]
    np.testing.assert_allclose(masses, [3.863, 2.7025, 2.7258, 3.175, 2.73, 1.69, 1.8, 0.4])
    axes = np.array([data.xaxis[i] for i in range(7)])
    np.testing.assert_allclose(
        axes, [[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]], atol=1e-12
    )


def _camera_axes(model, data):
    cam = model.camera(CAMERA_NAME).id
    return data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)


def test_mujoco_camera_sits_on_the_optical_frame(mj):
    model, data = mj
    data.qpos[:] = iiwa.DEFAULT_Q0
    mujoco.mj_forward(model, data)  # camera poses come from mj_camlight, not mj_kinematics
    site = model.site(CAMERA_SITE).id
    pos, rot = _camera_axes(model, data)
    optical = data.site_xmat[site].reshape(3, 3)
    np.testing.assert_allclose(pos, data.site_xpos[site], atol=1e-12)
    # MuJoCo camera: x right, y up, looks along -z; optical: x right, y down, z forward
    np.testing.assert_allclose(rot, optical @ np.diag([1.0, -1.0, -1.0]), atol=1e-9)
    # the image is upright at the default pose: optical y (down) points roughly down
    assert optical[:, 1] @ [0, 0, -1] > 0.9


@pytest.mark.parametrize("p", [[0.3, 0.2, 0.8], [0.3, -0.2, 0.7]])
def test_look_at_the_tag_is_feasible_near_p1_and_p2(mj, p):
    """ee at p and the tag on the optical axis (s = [0, 0, 1]) within 90 % of the joint ranges."""
    model, data = mj
    ee, cam, tag = (model.site(n).id for n in (EE_SITE, CAMERA_SITE, TAG_SITE))
    bounds = 0.9 * iiwa.POSITION_LIMITS

    def residual(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        s = data.site_xmat[cam].reshape(3, 3).T @ (data.site_xpos[tag] - data.site_xpos[cam])
        return np.concatenate([data.site_xpos[ee] - p, s / np.linalg.norm(s) - [0, 0, 1]])

    best = least_squares(residual, iiwa.DEFAULT_Q0, bounds=(-bounds, bounds))
    assert np.abs(best.fun).max() < 1e-4
