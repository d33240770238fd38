"""load_arm and the two models it feeds, on what a user may hand them: unknown names, missing files and
frames, legged robots, meshes MuJoCo cannot read, their own copy of a shipped URDF, their own MJCF; the Panda's
locked fingers and the overrides of a shipped arm's frames."""

import re
import shutil

import mujoco
import numpy as np
import pytest
from arm_support import TOL, build, random_configurations, set_configuration, worst_differences

from esb_robots.catalog import DEFAULT_ARMATURE, MJCF_VELOCITY_LIMIT, load_arm
from esb_robots.description import DescriptionError, example_robot_data_dir
from esb_robots.mujoco_scene import scene_model
from esb_robots.pinocchio_arm import arm_model
from esb_robots.scene import CAMERA_SITE, EE_SITE

ROBOTS = example_robot_data_dir() / "robots"
UR5 = ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf"


def _worst_off(arm, n=20):
    """The quantities in which pinocchio and MuJoCo differ by more than TOL at n random configurations."""
    worst = worst_differences(build(arm), random_configurations(arm, n))
    assert worst, "nothing compared"
    return {key: f"{value:.1e}" for key, value in worst.items() if value > TOL}


def _inertial(z: float = 0.1) -> str:
    return (
        f'<inertial><origin xyz="0 0 {z}"/><mass value="1"/>'
        '<inertia ixx="0.01" iyy="0.01" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def two_joint_urdf(collision_mesh: str | None = None, flange: str = "") -> str:
    """base - j1 - l1 - j2 - l2 (revolute about y, limited), l1 with a collision mesh when given."""
    mesh = f'<collision><geometry><mesh filename="{collision_mesh}"/></geometry></collision>' if collision_mesh else ""

    def joint(name, parent, child, z):
        return (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 {z}"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" velocity="2"/></joint>'
        )

    return (
        f'<robot name="two"><link name="base">{_inertial()}</link><link name="l1">{_inertial()}{mesh}</link>'
        f'<link name="l2">{_inertial()}</link>{joint("j1", "base", "l1", 0.1)}{joint("j2", "l1", "l2", 0.3)}'
        f"{flange}</robot>"
    )


# --- names, paths and frames ----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["kuka", "iiwa14", "Panda"])
def test_an_unknown_model_name_lists_the_shipped_arms(name):
    with pytest.raises(DescriptionError, match=f"unknown model '{name}'") as error:
        load_arm(name)
    for shipped in ("iiwa7", "panda", "ur5", "xarm7"):
        assert shipped in str(error.value)


@pytest.mark.parametrize("file", ["missing.urdf", "missing.xml"])
def test_a_description_that_does_not_exist(tmp_path, file):
    path = tmp_path / file
    with pytest.raises(DescriptionError, match="does not exist") as error:
        load_arm(path, ee_frame="tool0")
    assert str(path) in str(error.value)


@pytest.fixture
def ur5_copy(tmp_path):
    """The UR5's URDF copied away from example-robot-data: its package:// mesh paths still resolve."""
    return shutil.copy(UR5, tmp_path / "my_ur5.urdf")


def test_a_user_urdf_needs_an_ee_frame_and_is_told_its_frames(ur5_copy):
    with pytest.raises(DescriptionError, match="--ee-frame") as error:
        load_arm(ur5_copy)
    message = str(error.value)
    for frame in ("base_link", "shoulder_link", "forearm_link", "wrist_3_link", "tool0"):
        assert frame in message
    # a URDF's fixed joints are no frame MuJoCo has: not offered
    assert "ee_fixed_joint" not in message and "shoulder_pan_joint" not in message


@pytest.mark.parametrize(
    "model, frames, listed",
    [
        ("ur5_copy", {"ee_frame": "gripper"}, "tool0"),
        ("panda", {"ee_frame": "tool0"}, "panda_hand_tcp"),
        ("ur5", {"camera_frame": "camera_link"}, "wrist_3_link"),
        # a URDF's fixed joint (here with the pose of the link tool0) is not a MuJoCo body: refused at load
        ("ur5_copy", {"ee_frame": "wrist_3_link-tool0_fixed_joint"}, "tool0"),
    ],
)
def test_a_frame_the_description_lacks_is_refused_with_its_frames(request, model, frames, listed):
    model = request.getfixturevalue(model) if model == "ur5_copy" else model
    ((what, frame),) = frames.items()
    kind = "end-effector frame" if what == "ee_frame" else "camera frame"
    with pytest.raises(DescriptionError, match=f"{kind} {re.escape(repr(frame))} is not a frame of") as error:
        load_arm(model, **frames)
    offered = str(error.value).split("its frames: ")[1].split(", ")
    assert listed in offered and frame not in offered


def test_a_frame_named_like_a_joint_is_the_link(tmp_path):
    """A URDF joint may share its link's name; pinocchio then has two frames of that name."""
    flange = (
        '<link name="flange"/><joint name="flange" type="fixed"><parent link="l2"/><child link="flange"/>'
        '<origin xyz="0 0 0.25" rpy="0 0.3 0"/></joint>'
    )
    path = tmp_path / "two.urdf"
    path.write_text(two_joint_urdf(flange=flange))
    arm = load_arm(path, ee_frame="flange")
    assert arm.joint_names == ("j1", "j2")
    assert not _worst_off(arm)


# --- robots that are not one fixed-base arm -------------------------------------------------------------------

LEGGED = [
    ("solo_description/robots/solo12.urdf", "FL_FOOT", "base_link"),
    ("anymal_b_simple_description/robots/anymal.urdf", "LF_FOOT", "base"),
    ("bolt_description/robots/bolt.urdf", "FR_FOOT", "base_link"),
    ("talos_data/robots/talos_reduced.urdf", "arm_left_7_link", "base_link"),
    ("b1_description/urdf/b1-z1.urdf", "gripperStator", "trunk"),  # a quadruped with an arm
]


@pytest.mark.parametrize("relative, limb_frame, trunk_frame", LEGGED, ids=[r.split("/")[0] for r, *_ in LEGGED])
def test_a_legged_robot_is_refused_whichever_frame(relative, limb_frame, trunk_frame):
    path = ROBOTS / relative
    for frames in ({"ee_frame": limb_frame}, {"ee_frame": trunk_frame}, {}):
        with pytest.raises(DescriptionError, match=r"legged or humanoid robot \(floating base\)"):
            load_arm(path, **frames)


FLOATING_URDF = (
    '<robot name="f"><link name="world"/><link name="base">{i}</link><link name="l1">{i}</link>'
    '<joint name="root" type="floating"><parent link="world"/><child link="base"/></joint>'
    '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>'
    '<limit lower="-1" upper="1" effort="5" velocity="1"/></joint></robot>'
).format(i=_inertial())


def _mjcf(root_joint: str = "", j1: str = 'axis="0 1 0"') -> str:
    return (
        '<mujoco><compiler angle="radian"/><worldbody><body name="base">'
        f'{root_joint}<geom type="box" size=".1 .1 .1" mass="1"/>'
        f'<body name="l1" pos="0 0 .1"><joint name="j1" {j1} range="-1 1" actuatorfrcrange="-5 5"/>'
        '<geom type="capsule" fromto="0 0 0 0 0 .2" size=".02" mass=".5"/><site name="tip" pos="0 0 .2"/>'
        "</body></body></worldbody></mujoco>"
    )


@pytest.mark.parametrize(
    "file, text",
    [("floating.urdf", FLOATING_URDF), ("free.xml", _mjcf(root_joint="<freejoint/>"))],
)
def test_a_floating_base_joint_is_refused(tmp_path, file, text):
    path = tmp_path / file
    path.write_text(text)
    frame = "l1" if file.endswith(".urdf") else "tip"
    with pytest.raises(DescriptionError, match=r"FreeFlyer.*floating base"):
        load_arm(path, ee_frame=frame)


def test_a_ball_joint_is_refused_as_a_joint_not_as_a_floating_base(tmp_path):
    path = tmp_path / "ball.xml"
    path.write_text(_mjcf(j1='type="ball"'))
    with pytest.raises(DescriptionError, match="'j1' is a JointModelSpherical: only revolute and prismatic") as error:
        load_arm(path, ee_frame="tip")
    assert "floating" not in str(error.value)


def test_a_link_without_inertial_is_massless_in_both_models_whatever_its_collision_geometry(tmp_path):
    text = two_joint_urdf().replace(
        f'<link name="l2">{_inertial()}</link>',
        '<link name="l2"><collision><geometry><box size="0.1 0.2 0.3"/></geometry></collision></link>'
        f'<link name="tip">{_inertial(0.05)}</link><joint name="tip" type="fixed"><parent link="l2"/>'
        '<child link="tip"/><origin xyz="0 0 0.2"/></joint>',
    )
    path = tmp_path / "two.urdf"
    path.write_text(text)
    arm = load_arm(path, ee_frame="tip")
    model = scene_model(arm)
    assert model.body("l2").mass[0] == 0.0 and model.geom_bodyid.tolist().count(model.body("l2").id) == 1
    assert not _worst_off(arm)


# --- meshes ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mesh", ["meshes/link.dae", "meshes/missing.stl"])
def test_a_collision_mesh_mujoco_cannot_read_names_the_file(tmp_path, mesh):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "link.dae").write_text(
        '<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1"/>'
    )
    path = tmp_path / "two.urdf"
    path.write_text(two_joint_urdf(collision_mesh=mesh))
    arm = load_arm(path, ee_frame="l2")  # pinocchio reads no meshes: the description itself is fine
    with pytest.raises(DescriptionError, match="MuJoCo cannot") as error:
        scene_model(arm)
    assert str(tmp_path / mesh) in str(error.value)


# --- a user's own URDF and MJCF -------------------------------------------------------------------------------


@pytest.mark.parametrize("paths", ["package", "absolute"])
def test_a_user_copy_of_the_ur5_urdf_gives_models_that_agree(ur5_copy, paths):
    if paths == "absolute":
        text = ur5_copy.read_text()
        assert "package://example-robot-data/" in text
        ur5_copy.write_text(text.replace("package://example-robot-data/", f"{example_robot_data_dir()}/"))
        assert "package://" not in ur5_copy.read_text()
    arm = load_arm(ur5_copy, ee_frame="tool0")
    shipped = load_arm("ur5")
    assert (arm.name, arm.robot_key, arm.description) == ("my_ur5", "my_ur5", ur5_copy.resolve())
    assert arm.link_frame is None and arm.default_scenario is None
    assert arm.joint_names == shipped.joint_names and arm.locked_joints == ()
    for limits in ("lower", "upper", "velocity_limits", "torque_limits", "armature"):
        np.testing.assert_array_equal(getattr(arm, limits), getattr(shipped, limits), err_msg=limits)
    np.testing.assert_array_equal(arm.q0, np.zeros(6))  # the middle of each +-2 pi range
    assert arm.camera.frame == "tool0"  # the camera defaults to the end-effector frame
    model = scene_model(arm)
    assert model.nmesh == 7  # the collision meshes were found and read (the visual .dae ones are left out)
    assert not _worst_off(arm)


def _user_mjcf(angle: str, actuators: str = "") -> str:
    """A three-joint MJCF: ranges and orientations in `angle` units (MuJoCo's default: degree), torque limits
    from actuatorfrcrange, no speed limits, the tip a rotated site, inertia from the geoms."""
    deg = angle != "radian"

    def a(x):
        return f"{x:g}" if deg else f"{np.deg2rad(x):.10f}"

    compiler = '<compiler angle="radian"/>' if angle == "radian" else ""
    return f"""<mujoco model="three">{compiler}
  <worldbody>
    <body name="base">
      <geom type="cylinder" size=".05 .05" mass="2"/>
      <body name="l1" pos="0 0 .1" euler="0 0 {a(30)}">
        <joint name="j1" axis="0 0 1" range="{a(-90)} {a(90)}" actuatorfrcrange="-20 20"/>
        <geom type="capsule" fromto="0 0 0 0 0 .3" size=".03"/>
        <body name="l2" pos="0 0 .3" euler="{a(90)} 0 0">
          <joint name="j2" axis="0 1 0" range="{a(-45)} {a(45)}" actuatorfrcrange="-10 10" armature="0.02"/>
          <geom type="box" pos="0 0 .1" size=".02 .03 .1"/>
          <body name="l3" pos="0 0 .2">
            <joint name="j3" axis="1 0 0" range="{a(-120)} {a(120)}" actuatorfrcrange="-5 5"/>
            <geom type="sphere" pos="0.05 0 0.05" size=".04"/>
            <site name="tip" pos="0 0 .1" euler="0 {a(90)} 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>{actuators}
</mujoco>"""


@pytest.mark.parametrize("angle", ["degree", "radian"])
def test_a_user_mjcf_arm_gets_the_fallback_speed_limit_and_models_that_agree(tmp_path, angle):
    path = tmp_path / "three.xml"
    path.write_text(_user_mjcf(angle))
    arm = load_arm(path, ee_frame="tip")
    assert arm.joint_names == ("j1", "j2", "j3") and arm.name == "three"
    np.testing.assert_array_equal(arm.velocity_limits, [MJCF_VELOCITY_LIMIT] * 3)
    np.testing.assert_array_equal(arm.torque_limits, [20.0, 10.0, 5.0])
    np.testing.assert_array_equal(arm.armature, [DEFAULT_ARMATURE, 0.02, DEFAULT_ARMATURE])
    expected = np.deg2rad([90.0, 45.0, 120.0])
    np.testing.assert_allclose(arm.upper, expected, atol=1e-9)
    np.testing.assert_allclose(arm.lower, -expected, atol=1e-9)
    model = scene_model(arm)
    # the scene's end stops in radians, whatever unit the description wrote them in
    np.testing.assert_allclose(model.jnt_range, np.column_stack((-expected, expected)), atol=1e-9)
    assert not _worst_off(arm)


def test_a_user_mjcfs_own_actuators_become_torque_motors(tmp_path):
    servos = '<actuator><position joint="j1" kp="50"/><position joint="j2" kp="50"/><position joint="j3" kp="50"/>'
    path = tmp_path / "servoed.xml"
    path.write_text(_user_mjcf("radian", servos + '<motor joint="j3" gear="10"/></actuator>'))
    arm = load_arm(path, ee_frame="tip")
    model = scene_model(arm)
    assert model.nu == 3
    assert np.all(model.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE)
    np.testing.assert_array_equal(model.actuator_gainprm[:, 0], 1.0)
    np.testing.assert_array_equal(model.actuator_gear[:, 0], 1.0)
    np.testing.assert_array_equal(model.actuator_ctrlrange[:, 1], [20.0, 10.0, 5.0])
    data = mujoco.MjData(model)
    data.ctrl[:] = [1.0, 2.0, 3.0]
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.qfrc_actuator, [1.0, 2.0, 3.0])  # a torque per joint, no servo


# --- the shipped arms' frames ---------------------------------------------------------------------------------


def test_the_panda_fingers_are_locked():
    arm = load_arm("panda")
    assert arm.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert set(arm.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    model = scene_model(arm)
    assert (model.njnt, model.nq, model.nv, model.nu, model.neq) == (7, 7, 7, 7, 0)
    assert model.body("panda_leftfinger").id > 0 and model.body("panda_rightfinger").id > 0  # welded, not gone
    pmodel = build(arm).pin
    assert (pmodel.nq, pmodel.nv) == (7, 7) and pmodel.existFrame("panda_leftfinger")


def test_the_ee_and_camera_frames_of_a_shipped_arm_can_be_moved():
    """The iiwa 7's MJCF has its own "ee" and "camera" sites: --ee-frame and --camera-frame move them in both
    models."""
    arm = load_arm("iiwa7", ee_frame="link7", camera_frame="link6")
    models = build(arm)
    set_configuration(models, arm.q0)
    model, data = models.mj, models.data
    ee, camera = model.site(EE_SITE), model.site(CAMERA_SITE)
    np.testing.assert_allclose(data.site_xpos[ee.id], data.xpos[model.body("link7").id], atol=1e-12)
    assert ee.bodyid[0] == model.body("link7").id and camera.bodyid[0] == model.body("link6").id
    np.testing.assert_allclose(data.site_xpos[camera.id], data.xpos[model.body("link6").id], atol=1e-12)
    assert model.ncam == 1 and model.cam_bodyid[0] == model.body("link6").id
    assert model.nsite == 3  # ee, camera and tag: the MJCF's own sites replaced, not kept beside
    assert models.pin.nframes == build(load_arm("iiwa7")).pin.nframes
    assert not _worst_off(arm)


def test_a_shorter_chain_locks_the_joints_beyond_it(ur5_copy):
    arm = load_arm(ur5_copy, ee_frame="wrist_2_link")
    assert arm.joint_names == load_arm("ur5").joint_names[:5] and arm.locked_joints == ("wrist_3_joint",)
    model = scene_model(arm)
    assert (model.njnt, model.nv, model.nu) == (5, 5, 5)
    assert model.body("tool0").id > 0  # the links beyond stay, welded
    assert not _worst_off(arm)


def test_a_shorter_chain_of_a_shipped_arm_locks_the_joints_beyond_it():
    """--ee-frame link6 on the iiwa 7: six controlled joints, joint 7 locked, both models of six joints (the
    shipped start is for seven: the default start is used)."""
    arm = load_arm("iiwa7", ee_frame="link6")
    assert arm.joint_names == tuple(f"joint{i}" for i in range(1, 7)) and arm.locked_joints == ("joint7",)
    assert arm.within_limits(arm.q0)
    assert scene_model(arm).nq == 6 and arm_model(arm).nq == 6
