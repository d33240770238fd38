"""Every shipped arm's two models agree: the controller's pinocchio model (arm_model) and the simulator's MuJoCo
scene (scene_model) give the same "ee", "camera" and link-frame poses and Jacobians, mass matrix and gravity
torques at random configurations; the iiwa 7's scene holds the numbers of its MJCF and esb_robots.iiwa7."""

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from arm_support import TOL, build, frames, mass_matrices, random_configurations, set_configuration, worst_differences

from esb_robots import iiwa7
from esb_robots.camera import CAMERA_FOVY_DEG, CAMERA_NAME
from esb_robots.catalog import load_arm, model_names
from esb_robots.mujoco_scene import SOLREF_LIMIT, TIMESTEP_S, scene_model
from esb_robots.scene import CAMERA_SITE, EE_SITE, TAG_SITE


@pytest.fixture(scope="module", params=model_names())
def models(request):
    return build(load_arm(request.param))


def test_the_shipped_arms():
    assert model_names() == ["iiwa7", "panda", "ur5", "xarm7", "fr3"]


def test_both_models_have_the_arms_joints(models):
    arm, model = models.arm, models.mj
    assert [model.joint(i).name for i in range(model.njnt)] == list(arm.joint_names)
    assert (model.nq, model.nv, model.nu) == (arm.nv, arm.nv, arm.nv)
    assert [model.joint(model.actuator_trnid[i, 0]).name for i in range(model.nu)] == list(arm.joint_names)
    np.testing.assert_allclose(model.actuator_ctrlrange, np.column_stack((-arm.torque_limits, arm.torque_limits)))
    np.testing.assert_allclose(model.jnt_range, np.column_stack((arm.lower, arm.upper)), atol=1e-12)
    np.testing.assert_allclose(model.dof_armature, arm.armature)
    assert tuple(models.pin.names[1:]) == arm.joint_names and models.pin.nq == arm.nv
    np.testing.assert_allclose(models.pin.armature, arm.armature)
    assert np.all(arm.lower < arm.q0) and np.all(arm.q0 < arm.upper)


def test_the_scene_has_the_arms_geometry_the_floor_and_the_tag(models):
    model = models.mj
    for name in ("floor", "board", "tag"):
        assert model.geom(name).bodyid[0] in (0, model.body("tag_board").id)
    moving = set(model.jnt_bodyid.tolist())  # the bodies the joints move
    assert len(moving) == models.arm.nv
    assert moving <= set(model.geom_bodyid.tolist()), "a moving link has no geometry to render"
    assert not np.any(model.geom_contype) and not np.any(model.geom_conaffinity)


def test_pinocchio_and_mujoco_agree_at_50_random_configurations(models):
    worst = worst_differences(models, random_configurations(models.arm))
    quantities = ("position", "rotation", "translational Jacobian", "rotational Jacobian")
    expected = {f"{f} {what}" for f in frames(models.arm) for what in quantities} | {"mass matrix", "gravity torques"}
    assert set(worst) == expected
    assert models.arm.link_frame is not None and f"{models.arm.link_frame} position" in worst
    off = {key: f"{value:.1e}" for key, value in worst.items() if value > TOL}
    assert not off, f"{models.arm.name}: pinocchio and MuJoCo differ by more than {TOL}: {off}"


def test_the_compared_quantities_are_not_trivial(models):
    """Agreement means something: the end effector moves, the mass matrix has the links' inertia on top of
    the armature, gravity loads the joints."""
    arm = models.arm
    reach, gravity = [], []
    for q in random_configurations(arm, n=10, seed=1):
        set_configuration(models, q)
        site = models.mj.site(EE_SITE).id
        reach.append(models.data.site_xpos[site].copy())
        jacp, jacr = np.zeros((3, arm.nv)), np.zeros((3, arm.nv))
        mujoco.mj_jacSite(models.mj, models.data, jacp, jacr, site)
        assert np.linalg.matrix_rank(np.vstack((jacp, jacr)), tol=1e-6) == min(6, arm.nv)
        mass, _ = mass_matrices(models, q)
        assert np.all(np.linalg.eigvalsh(mass) > 0)
        links = np.diag(mass) - arm.armature  # the links' own inertia about each joint axis
        assert np.all(links > 0) and links.max() > 0.1  # [kg m^2]
        gravity.append(np.abs(models.data.qfrc_bias).max())
    assert np.ptp(np.array(reach), axis=0).max() > 0.2  # [m]
    assert max(gravity) > 1.0  # [Nm]


# --- the iiwa 7's scene ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def iiwa():
    arm = load_arm("iiwa7")
    return arm, scene_model(arm)


def _mjcf_joints():
    root = ET.parse(iiwa7.model_path()).getroot()
    return {j.get("name"): j for j in root.iter("joint")}


def test_iiwa7_scene_has_the_iiwa7_limits(iiwa):
    arm, model = iiwa
    assert arm.joint_names == iiwa7.JOINT_NAMES
    np.testing.assert_allclose(
        model.jnt_range, np.column_stack((-iiwa7.POSITION_LIMITS, iiwa7.POSITION_LIMITS)), atol=1e-7
    )
    np.testing.assert_allclose(model.actuator_ctrlrange, np.column_stack((-iiwa7.TORQUE_LIMITS, iiwa7.TORQUE_LIMITS)))
    np.testing.assert_allclose(model.jnt_actfrcrange, np.column_stack((-iiwa7.TORQUE_LIMITS, iiwa7.TORQUE_LIMITS)))
    np.testing.assert_allclose(arm.velocity_limits, iiwa7.VELOCITY_LIMITS)
    np.testing.assert_allclose(arm.q0, iiwa7.DEFAULT_Q0)
    armature = [float(_mjcf_joints()[name].get("armature")) for name in iiwa7.JOINT_NAMES]
    np.testing.assert_allclose(model.dof_armature, armature)
    np.testing.assert_allclose(arm.armature, armature)


def test_iiwa7_scene_has_torque_motors_stiff_stops_and_no_contacts(iiwa):
    _, model = iiwa
    assert np.all(model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT)
    np.testing.assert_array_equal(model.actuator_trnid[:, 0], np.arange(7))
    np.testing.assert_array_equal(model.actuator_gear[:, 0], 1.0)
    np.testing.assert_array_equal(model.actuator_gainprm[:, 0], 1.0)
    assert np.all(model.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE)
    assert np.all(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_NONE)
    np.testing.assert_array_equal(model.dof_damping, 0.0)
    np.testing.assert_array_equal(model.dof_frictionloss, 0.0)
    np.testing.assert_allclose(model.jnt_solref, np.tile(SOLREF_LIMIT, (7, 1)))
    assert np.all(model.jnt_limited == 1)
    assert not np.any(model.geom_contype) and not np.any(model.geom_conaffinity)
    assert model.opt.timestep == TIMESTEP_S == 0.001
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_iiwa7_scene_frames_are_the_mjcfs(iiwa):
    _, model = iiwa
    link7 = model.body("link7").id
    ee, camera = model.site(EE_SITE), model.site(CAMERA_SITE)
    assert ee.bodyid[0] == camera.bodyid[0] == link7
    np.testing.assert_allclose(ee.pos, [0.0, 0.0, 0.046])
    np.testing.assert_allclose(camera.pos, [0.07, 0.0, 0.05])
    # optical frame: x = -y7, y = +x7, z = +z7 (xyaxes="0 -1 0 1 0 0")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, camera.quat)
    np.testing.assert_allclose(rot.reshape(3, 3), [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-12)
    wrist = model.camera(CAMERA_NAME)
    assert wrist.bodyid[0] == link7
    np.testing.assert_allclose(wrist.pos, camera.pos)
    np.testing.assert_allclose(model.cam_fovy[wrist.id], CAMERA_FOVY_DEG)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.site_xpos[model.site(TAG_SITE).id], [1.018, 0.0, 0.5], atol=1e-12)
    masses = {b.get("name"): float(b.find("inertial").get("mass")) for b in ET.parse(iiwa7.model_path()).iter("body")}
    np.testing.assert_allclose([model.body(name).mass[0] for name in masses], list(masses.values()))
