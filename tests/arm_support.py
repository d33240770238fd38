"""Comparing an arm's two models: the controller's pinocchio model (arm_model) against the simulator's MuJoCo
scene (scene_model), frame by frame and in joint space (tests/test_arm_models.py, tests/test_arm_catalog.py)."""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

from esb_robots.arm import Arm
from esb_robots.mujoco_scene import scene_model
from esb_robots.pinocchio_arm import arm_model
from esb_robots.scene import CAMERA_SITE, EE_SITE

TOL = 1e-6  # [m], [rad], [kg m^2], [Nm]: the two models are built from one file, so they agree to rounding


@dataclass
class Models:
    arm: Arm
    mj: mujoco.MjModel
    data: mujoco.MjData
    pin: pin.Model
    pdata: pin.Data = field(init=False)

    def __post_init__(self) -> None:
        self.pdata = self.pin.createData()


def build(arm: Arm) -> Models:
    model = scene_model(arm)
    return Models(arm, model, mujoco.MjData(model), arm_model(arm))


def frames(arm: Arm) -> list[str]:
    """The frames to compare: "ee", "camera" and the arm's link frame (when it has one)."""
    return [EE_SITE, CAMERA_SITE] + ([arm.link_frame] if arm.link_frame else [])


def random_configurations(arm: Arm, n: int = 50, seed: int = 0) -> np.ndarray:
    """n configurations uniformly within the joint limits, clipped to +-3 rad."""
    rng = np.random.default_rng(seed)
    return rng.uniform(np.clip(arm.lower, -3.0, 3.0), np.clip(arm.upper, -3.0, 3.0), size=(n, arm.nv))


def mujoco_frame(model: mujoco.MjModel, data: mujoco.MjData, name: str):
    """Position, rotation matrix and the 3 x nv translational and rotational world Jacobians, after mj_forward,
    of the site "ee" or "camera", or of the body (else the site) of a description frame."""
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    body = -1 if name in (EE_SITE, CAMERA_SITE) else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if body >= 0:
        mujoco.mj_jacBody(model, data, jacp, jacr, body)
        return data.xpos[body].copy(), data.xmat[body].reshape(3, 3).copy(), jacp, jacr
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
    assert site >= 0, f"{name!r} is neither a body nor a site of the MuJoCo scene"
    mujoco.mj_jacSite(model, data, jacp, jacr, site)
    return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy(), jacp, jacr


def pinocchio_frame(models: Models, name: str):
    """The same from pinocchio (LOCAL_WORLD_ALIGNED: world axes at the frame's origin, as MuJoCo's)."""
    kinds = [pin.FrameType.OP_FRAME, pin.FrameType.BODY]
    if name not in (EE_SITE, CAMERA_SITE):
        kinds.reverse()  # a link before a site of the same name, as MuJoCo's bodies and sites
    fid = next(models.pin.getFrameId(name, kind) for kind in kinds if models.pin.existFrame(name, kind))
    pose = models.pdata.oMf[fid]
    jac = pin.getFrameJacobian(models.pin, models.pdata, fid, pin.LOCAL_WORLD_ALIGNED)
    return pose.translation.copy(), pose.rotation.copy(), jac[:3], jac[3:]


def set_configuration(models: Models, q: np.ndarray) -> None:
    """Both models at q with zero velocity: MuJoCo forward, pinocchio kinematics and joint Jacobians."""
    models.data.qpos[:] = q
    models.data.qvel[:] = 0.0
    mujoco.mj_forward(models.mj, models.data)
    pin.computeJointJacobians(models.pin, models.pdata, q)
    pin.updateFramePlacements(models.pin, models.pdata)


def mass_matrices(models: Models, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(MuJoCo, pinocchio) joint-space mass matrices at q; pinocchio's crba fills the upper triangle."""
    full = np.zeros((models.mj.nv, models.mj.nv))
    mujoco.mj_fullM(models.mj, models.data, full)
    upper = np.triu(pin.crba(models.pin, models.pdata, q))
    return full, upper + np.triu(upper, 1).T


def worst_differences(models: Models, configurations: np.ndarray) -> dict[str, float]:
    """The largest |pinocchio - MuJoCo| over the configurations, per quantity ("ee position", "M", ...)."""
    worst: dict[str, float] = {}

    def note(key: str, a: np.ndarray, b: np.ndarray) -> None:
        assert a.shape == b.shape, f"{key}: shapes {a.shape} and {b.shape}"
        worst[key] = max(worst.get(key, 0.0), float(np.max(np.abs(a - b))))

    for q in configurations:
        set_configuration(models, q)
        for name in frames(models.arm):
            for what, a, b in zip(
                ("position", "rotation", "translational Jacobian", "rotational Jacobian"),
                pinocchio_frame(models, name),
                mujoco_frame(models.mj, models.data, name),
                strict=True,
            ):
                note(f"{name} {what}", a, b)
        mj_mass, pin_mass = mass_matrices(models, q)
        note("mass matrix", pin_mass, mj_mass)
        # qvel = 0: MuJoCo's bias force is gravity alone
        note("gravity torques", pin.computeGeneralizedGravity(models.pin, models.pdata, q), models.data.qfrc_bias)
    return worst
