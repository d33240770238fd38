"""The controller's pinocchio model of an arm: the same description the simulator's MuJoCo scene is built from,
the locked joints fixed at zero, the "ee" and "camera" frames where the scene has its sites, and the same
armature (tests/test_arm_models.py checks positions, Jacobians and mass matrices against MuJoCo)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from esb_robots.arm import Arm
from esb_robots.description import DescriptionError, frame_id, load_pinocchio, urdf_text_with_paths
from esb_robots.scene import CAMERA_SITE, EE_SITE


def arm_model(arm: Arm) -> pin.Model:
    """The reduced pinocchio model: one configuration entry per controlled joint, in arm.joint_names' order."""
    full = load_pinocchio(arm.description)
    locked = [full.getJointId(name) for name in arm.locked_joints]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    names = tuple(model.names[1:])
    if names != arm.joint_names:
        raise ValueError(f"{arm.name}: pinocchio's joints {names} are not the arm's {arm.joint_names}")
    model.armature = np.array(arm.armature, float)
    model.lowerPositionLimit, model.upperPositionLimit = arm.lower.copy(), arm.upper.copy()
    model.velocityLimit, model.effortLimit = arm.velocity_limits.copy(), arm.torque_limits.copy()
    _put_frame(model, EE_SITE, arm.ee_frame, pin.SE3.Identity())
    _put_frame(model, CAMERA_SITE, arm.camera.frame, pin.SE3(arm.camera.rotation(), np.array(arm.camera.pos, float)))
    return model


def _put_frame(model: pin.Model, name: str, parent: str, offset: pin.SE3) -> None:
    """The operational frame `name` at `offset` from the description's frame `parent`, as the MuJoCo scene puts
    its site: a frame of that name the description has is kept when it is that frame (the iiwa 7's "ee" site),
    replaced when it is a site (the iiwa 7's "camera" site, when the camera is elsewhere)."""
    pid = frame_id(model, parent)
    if pid is None:
        raise DescriptionError(f"{parent!r} is not a frame of the pinocchio model")
    if parent == name and offset.isIdentity():
        return
    p = model.frames[pid]
    own = frame_id(model, name)
    frame = pin.Frame(name, p.parentJoint, p.parentFrame if pid == own else pid, p.placement * offset,
                      pin.FrameType.OP_FRAME)  # fmt: skip
    if own is None:
        model.addFrame(frame)
    elif model.frames[own].type == pin.FrameType.OP_FRAME:
        model.frames[own] = frame
    else:
        raise DescriptionError(
            f"the description has a link {name!r}, which is the name of the stack's own {name} frame: rename it"
        )


def arm_geometry(arm: Arm) -> pin.GeometryModel:
    """The arm's collision bodies on arm_model(arm)'s joints: the description's collision elements (an MJCF's
    geoms when it marks none for collision, as the iiwa 7's, whose geoms have MuJoCo's contacts off); the bodies
    of locked joints move with the joint they are fixed to. Empty when the description has no geometry."""
    full = load_pinocchio(arm.description)
    if arm.is_urdf:
        text = urdf_text_with_paths(arm.description)
        geometry = pin.buildGeomFromUrdfString(full, text, pin.GeometryType.COLLISION)
    else:
        geometry = pin.buildGeomFromMJCF(full, str(arm.description), pin.GeometryType.COLLISION)
        if geometry.ngeoms == 0:
            geometry = pin.buildGeomFromMJCF(full, str(arm.description), pin.GeometryType.VISUAL)
    locked = [full.getJointId(name) for name in arm.locked_joints]
    if locked:
        _, geometry = pin.buildReducedModel(full, geometry, locked, pin.neutral(full))
    return geometry
