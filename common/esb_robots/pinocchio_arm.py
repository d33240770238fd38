"""The controller's pinocchio model of an arm: the same description the simulator's MuJoCo scene is built from,
the locked joints fixed at zero, the "ee" and "camera" frames where the scene has its sites, and the same
armature (tests/test_arm_models.py checks positions, Jacobians and mass matrices against MuJoCo)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from esb_robots.arm import Arm
from esb_robots.description import load_pinocchio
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
    if not model.existFrame(EE_SITE):
        _add_frame(model, EE_SITE, arm.ee_frame, pin.SE3.Identity())
    if not model.existFrame(CAMERA_SITE):
        mount = pin.SE3(arm.camera.rotation(), np.array(arm.camera.pos, float))
        _add_frame(model, CAMERA_SITE, arm.camera.frame, mount)
    return model


def _add_frame(model: pin.Model, name: str, parent: str, offset: pin.SE3) -> None:
    """An operational frame `name` at `offset` from the frame `parent`."""
    pid = model.getFrameId(parent)
    p = model.frames[pid]
    model.addFrame(pin.Frame(name, p.parentJoint, pid, p.placement * offset, pin.FrameType.OP_FRAME))
