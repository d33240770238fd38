"""The simulator's MuJoCo scene for an arm: its description (URDF or MJCF) with what the description lacks
added through MjSpec, and the scene around it.

Added to the arm: the locked joints removed (their bodies weld at zero), the controlled joints' armature,
stiff end stops at their ranges and no passive damping (the pinocchio model has none), a torque motor per
controlled joint behind the FRI-like interface (ctrlrange = the torque limits), the "ee" and "camera" sites and
the "wrist" camera, and no contacts (the controller's model has none). Around it: a floor, a light and the
AprilTag on a board 1 m in front of the base, facing it (-x), its centre 0.5 m up (site "tag": z out of the
face, x right and y up as seen from the front). The description's own actuators are replaced by the motors;
its own "ee" site stays when it is the end-effector frame (the iiwa 7's), its "camera" site and "wrist" camera
are rebuilt at the arm's camera mount (for the iiwa 7 where its MJCF has them).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from esb_robots.arm import Arm
from esb_robots.camera import CAMERA_FOVY_DEG, CAMERA_NAME
from esb_robots.description import DescriptionError, urdf_text_with_paths
from esb_robots.scene import CAMERA_SITE, EE_SITE, TAG_SITE

MODEL_DIR = Path(__file__).parent / "model"
TAG_TEXTURE = MODEL_DIR / "tag36h11_0.png"  # one-cell white margin: the face is 0.15 m for the 0.12 m square
TIMESTEP_S = 0.001  # physics step: three per 3 ms cycle
# Stiff end stops: MuJoCo's stiffest stable time constant at the 1 ms step (a joint driven into its range at full
# torque gives way by about 0.2 deg, against 1.6 deg with the default 20 ms); the joint guard stops 1 deg short.
SOLREF_LIMIT = (0.002, 1.0)
SOLIMP_LIMIT = (0.95, 0.99, 0.001, 0.5, 2.0)
# URDF import: keep every link a body (ee and camera frames are links), mesh paths as given (made absolute),
# collision meshes only (visual meshes are often COLLADA, which MuJoCo does not read).
_URDF_COMPILER = '<mujoco><compiler discardvisual="true" fusestatic="false" strippath="false"/></mujoco>'


def arm_spec(arm: Arm) -> mujoco.MjSpec:
    """The arm's description as an MjSpec, before anything is added."""
    try:
        if arm.is_urdf:
            text = urdf_text_with_paths(arm.description)
            start = text.find("<robot")
            if start < 0:
                raise DescriptionError(f"{arm.description}: no <robot> element")
            close = text.index(">", start) + 1
            spec = mujoco.MjSpec.from_string(text[:close] + _URDF_COMPILER + text[close:])
            # the parser has left the visual elements out; compiling with discardvisual would drop every geom
            # without contacts, which the scene makes all of them (the arm's and the floor and tag too)
            spec.compiler.discardvisual = False
            # a link without <inertial> is massless (as for pinocchio), whatever collision geometry it has
            spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
            return spec
        return mujoco.MjSpec.from_file(str(arm.description))
    except ValueError as exc:
        raise DescriptionError(f"{arm.description}: MuJoCo cannot read it: {exc}") from None


def scene_spec(arm: Arm) -> mujoco.MjSpec:
    """The whole scene as an MjSpec (compile() gives the simulator's model)."""
    spec = arm_spec(arm)
    spec.option.timestep = TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    _lock(spec, arm)
    _joints(spec, arm)
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = 0, 0
    _frames(spec, arm)
    _motors(spec, arm)
    _surroundings(spec)
    return spec


def scene_model(arm: Arm) -> mujoco.MjModel:
    """The simulator's compiled MuJoCo model of the arm in its scene; DescriptionError naming a mesh MuJoCo
    cannot read."""
    try:
        return scene_spec(arm).compile()
    except ValueError as exc:
        raise DescriptionError(f"{arm.description}: MuJoCo cannot build the scene: {exc}") from None


def _lock(spec: mujoco.MjSpec, arm: Arm) -> None:
    locked = set(arm.locked_joints)
    for equality in list(spec.equalities):  # a mimic joint's coupling (the Panda's second finger)
        if equality.name1 in locked or equality.name2 in locked:
            spec.delete(equality)
    for name in arm.locked_joints:
        joint = spec.joint(name)
        if joint is not None:
            spec.delete(joint)


def _joints(spec: mujoco.MjSpec, arm: Arm) -> None:
    # the spec holds a hinge's range in the description's angle unit (an MJCF's default is degrees), the Arm in rad
    degrees = 180.0 / np.pi if spec.compiler.degree else 1.0
    for i, name in enumerate(arm.joint_names):
        joint = spec.joint(name)
        unit = degrees if joint.type == mujoco.mjtJoint.mjJNT_HINGE else 1.0
        joint.armature = float(arm.armature[i])
        joint.damping, joint.frictionloss = [0.0, 0.0, 0.0], 0.0
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.range = [float(arm.lower[i]) * unit, float(arm.upper[i]) * unit]
        joint.solref_limit = list(SOLREF_LIMIT)
        joint.solimp_limit = list(SOLIMP_LIMIT)


def _site_pose(spec: mujoco.MjSpec, site: mujoco.MjsSite) -> tuple[np.ndarray, np.ndarray]:
    """A site's position and rotation matrix in its body; MjSpec keeps an orientation given as euler, xyaxes,
    zaxis or axisangle aside (site.alt) until it compiles."""
    if site.alt.type == mujoco.mjtOrientation.mjORIENTATION_QUAT:
        quat = np.array(site.quat, float)
    else:
        quat = np.array(
            mujoco.MjSpec.resolve_orientation(
                degree=spec.compiler.degree, sequence=spec.compiler.eulerseq, orientation=site.alt
            )
        )
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat / np.linalg.norm(quat))
    return np.array(site.pos, float), rot.reshape(3, 3)


def _anchor(spec: mujoco.MjSpec, frame: str) -> tuple[mujoco.MjsBody, np.ndarray, np.ndarray]:
    """The body a description frame is fixed to and the frame's pose in it (position, rotation matrix)."""
    body = spec.body(frame)
    if body is not None:
        return body, np.zeros(3), np.eye(3)
    site = spec.site(frame)
    if site is None:
        raise DescriptionError(f"frame {frame!r} is neither a body (link) nor a site of the MuJoCo model")
    return site.parent, *_site_pose(spec, site)


def _quat(rot: np.ndarray) -> list[float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot).ravel())
    return q.tolist()


def _put_site(
    spec: mujoco.MjSpec, name: str, frame: str, pos: np.ndarray, rot: np.ndarray
) -> tuple[mujoco.MjsBody, np.ndarray, np.ndarray]:
    """The site `name` at (pos, rot) from the description's frame `frame`, and its body and pose in it: the
    description's own site of that name is kept when it is that frame (the iiwa 7's "ee"), else replaced."""
    own = spec.site(name)
    if own is not None and frame == name and not pos.any() and np.array_equal(rot, np.eye(3)):
        return own.parent, *_site_pose(spec, own)
    body, frame_pos, frame_rot = _anchor(spec, frame)
    origin, rotation = frame_pos + frame_rot @ pos, frame_rot @ rot
    if own is not None:
        spec.delete(own)
    body.add_site(name=name, pos=origin.tolist(), quat=_quat(rotation), group=4)
    return body, origin, rotation


def _frames(spec: mujoco.MjSpec, arm: Arm) -> None:
    _put_site(spec, EE_SITE, arm.ee_frame, np.zeros(3), np.eye(3))
    body, origin, optical = _put_site(
        spec, CAMERA_SITE, arm.camera.frame, np.array(arm.camera.pos, float), arm.camera.rotation()
    )
    wrist = spec.camera(CAMERA_NAME)
    if wrist is not None:
        spec.delete(wrist)
    # MuJoCo cameras look along -z with y up: the optical frame with y and z flipped
    lens = optical @ np.diag([1.0, -1.0, -1.0])
    body.add_camera(name=CAMERA_NAME, pos=origin.tolist(), quat=_quat(lens), fovy=CAMERA_FOVY_DEG)


def _motors(spec: mujoco.MjSpec, arm: Arm) -> None:
    # the description's own actuators go (position servos, gears, the locked joints' motors): the stack drives
    # torques, one motor per controlled joint
    for a in list(spec.actuators):
        spec.delete(a)
    for i, name in enumerate(arm.joint_names):
        limit = float(arm.torque_limits[i])
        spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=[-limit, limit],
        )


def _surroundings(spec: mujoco.MjSpec) -> None:
    vis = spec.visual
    vis.global_.offwidth, vis.global_.offheight = 1280, 960
    vis.headlight.ambient, vis.headlight.diffuse, vis.headlight.specular = [0.35] * 3, [0.5] * 3, [0.0] * 3
    # offsamples 0: no multisampling, which doubles the CPU renderer's time per frame and does not change where
    # vision finds the tag (docs/benchmarks.md, "Lockstep")
    vis.quality.shadowsize, vis.quality.offsamples = 0, 0
    spec.add_texture(
        name="floor", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.30, 0.32, 0.35], rgb2=[0.22, 0.24, 0.27], width=256, height=256,
    )  # fmt: skip
    floor = spec.add_material(name="floor", texrepeat=[8, 8], reflectance=0.0)
    floor.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor"
    spec.add_texture(name="tag", type=mujoco.mjtTexture.mjTEXTURE_2D, file=str(TAG_TEXTURE))
    tag = spec.add_material(name="tag", emission=0.6, specular=0.0, shininess=0.0)
    tag.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "tag"
    world = spec.worldbody
    world.add_light(
        name="sun", pos=[0.5, 0, 3], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        castshadow=False, diffuse=[0.6, 0.6, 0.6],
    )  # fmt: skip
    none = {"contype": 0, "conaffinity": 0}
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05], material="floor", **none)
    board = world.add_body(name="tag_board", pos=[1.0, 0, 0])
    grey = {"rgba": [0.3, 0.3, 0.3, 1], **none}
    board.add_geom(name="board_post", type=mujoco.mjtGeom.mjGEOM_CYLINDER, fromto=[0.03, 0, 0, 0.03, 0, 0.2],
                   size=[0.02, 0, 0], **grey)  # fmt: skip
    board.add_geom(name="board", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.03, 0, 0.5], size=[0.01, 0.3, 0.3],
                   rgba=[0.85, 0.85, 0.8, 1], **none)  # fmt: skip
    # tag face at x = 1.018 m; turned by pi about z so that MuJoCo's box-face texture mapping is not mirrored
    board.add_geom(name="tag", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.019, 0, 0.5], size=[0.001, 0.075, 0.075],
                   quat=[0.0, 0.0, 0.0, 1.0], material="tag", **none)  # fmt: skip
    board.add_site(name=TAG_SITE, pos=[0.018, 0, 0.5], quat=_quat(np.array([[0.0, 0, -1], [-1, 0, 0], [0, 1, 0]])),
                   group=4)  # fmt: skip
