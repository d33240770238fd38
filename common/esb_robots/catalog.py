"""The arms esb-stack ships, by name, and a user's own URDF or MJCF by path: `load_arm("panda")`,
`load_arm("my_arm.urdf", ee_frame="tool0")`.

Services take the arm from their robot's section of the system file (esb_config.models.Robot: model,
ee_frame, camera_frame), which `esb up --model`, `--ee-frame` and `--camera-frame` override.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from esb_robots import fr3, iiwa7
from esb_robots.arm import Arm, CameraMount
from esb_robots.description import (
    DescriptionError,
    chain_to,
    example_robot_data_dir,
    frame_names,
    load_pinocchio,
    require_fixed_base,
    require_frame,
)

DEFAULT_MODEL = "iiwa7"
DEFAULT_ARMATURE = 0.1  # [kg m^2] reflected motor inertia given to a joint whose description has none
MJCF_VELOCITY_LIMIT = 1.0  # [rad/s] an MJCF cannot state joint speed limits: a user's MJCF arm gets this


@dataclass(frozen=True)
class Shipped:
    """How to build one shipped arm: where its description is and what the description does not say."""

    describe: Callable[[], Path]
    source: str
    ee_frame: str
    camera: CameraMount
    link_frame: str
    q0: tuple[float, ...]
    robot_key: str
    default_scenario: str
    armature: tuple[float, ...] | None = None  # None: the description's own (or DEFAULT_ARMATURE where it has 0)


# Camera mounts whose image is upright when the mount frame's x axis points up (optical x = +y, y = -x).
UPRIGHT_WHEN_X_UP = (0.0, 1.0, 0.0, -1.0, 0.0, 0.0)


def _erd(relative: str) -> Callable[[], Path]:
    return lambda: example_robot_data_dir() / "robots" / relative


# Each start (q0) has the camera 0.5-0.7 m from the tag and looking at it, upright, with every joint well inside
# its range; the default scenario's targets are offsets from where the start puts the end effector.
SHIPPED: dict[str, Shipped] = {
    "iiwa7": Shipped(
        describe=iiwa7.model_path,
        source="esb-stack's own MJCF (common/esb_robots/model/iiwa7.xml)",
        ee_frame="ee",
        camera=CameraMount("link7", (0.07, 0.0, 0.05)),
        link_frame="link3",
        q0=tuple(iiwa7.DEFAULT_Q0),
        robot_key="iiwa",  # the key namespace it had before there were other arms
        default_scenario="paper",
    ),
    "panda": Shipped(
        describe=_erd("panda_description/urdf/panda.urdf"),
        source="example-robot-data robots/panda_description/urdf/panda.urdf (Franka Emika Panda)",
        ee_frame="panda_hand_tcp",
        camera=CameraMount("panda_hand", (0.06, 0.0, 0.04), UPRIGHT_WHEN_X_UP),
        link_frame="panda_link4",  # the elbow
        q0=(0.0, -0.84, 0.0, -2.5, 0.0, 2.89, 0.785),
        robot_key="panda",
        default_scenario="paper_panda",
    ),
    "ur5": Shipped(
        describe=_erd("ur_description/urdf/ur5_robot.urdf"),
        source="example-robot-data robots/ur_description/urdf/ur5_robot.urdf (Universal Robots UR5)",
        ee_frame="tool0",
        camera=CameraMount("tool0", (0.06, 0.0, 0.02)),
        link_frame="forearm_link",  # the elbow
        q0=(-0.25, -1.7, 1.81, -3.25, -1.36, 1.56),
        robot_key="ur5",
        default_scenario="paper_ur5",
    ),
    "xarm7": Shipped(
        describe=_erd("xarm_description/urdf/xarm7.urdf"),
        source="example-robot-data robots/xarm_description/urdf/xarm7.urdf (UFACTORY xArm 7)",
        ee_frame="link_eef",
        camera=CameraMount("link_eef", (0.06, 0.0, 0.0), UPRIGHT_WHEN_X_UP),
        link_frame="link3",  # the elbow
        q0=(0.0, -0.18, 0.0, 0.63, 0.0, -0.74, 0.0),
        robot_key="xarm7",
        default_scenario="paper_xarm7",
    ),
    "fr3": Shipped(
        describe=fr3.model_path,
        source="esb-stack's mesh-less FR3 URDF (common/esb_robots/model/fr3.urdf, from franka-sim's; esb_robots.fr3)",
        ee_frame="link8",  # the flange: no hand
        camera=CameraMount("link8", (0.06, 0.0, 0.0), UPRIGHT_WHEN_X_UP),
        link_frame="link4",  # the elbow
        q0=tuple(fr3.DEFAULT_Q0),
        robot_key="fr3",
        default_scenario="fr3",
    ),
}


def model_names() -> list[str]:
    """The shipped arms' names, the default first."""
    return list(SHIPPED)


def load_arm(model: str | Path = DEFAULT_MODEL, ee_frame: str | None = None, camera_frame: str | None = None) -> Arm:
    """The arm a name or a description path names. For a path, `ee_frame` is required and the camera sits at
    `camera_frame` (default: the end-effector frame); for a shipped arm both override its own.
    DescriptionError with the known names, the frames there are, or what is wrong with the file."""
    name = str(model)
    shipped = SHIPPED.get(name)
    if shipped is None:
        path = Path(name).expanduser()
        if path.suffix.lower() not in (".urdf", ".xml") or not path.exists():
            raise DescriptionError(
                f"unknown model {name!r}: the shipped arms are {', '.join(SHIPPED)}; or give the path of a "
                ".urdf or .xml (MJCF) file" + (f" ({path} does not exist)" if path.suffix and not path.exists() else "")
            )
        if not ee_frame:
            full = load_pinocchio(path)
            require_fixed_base(full, path)  # a legged robot is refused before the user picks a frame
            raise DescriptionError(
                f"{path.name}: say which frame is the end effector with --ee-frame (robots[].ee_frame); its "
                f"frames: {', '.join(frame_names(full))}"
            )
        return _user_arm(path.resolve(), ee_frame, camera_frame or ee_frame)
    description = shipped.describe()
    arm = _build(
        name,
        description,
        shipped.source,
        ee_frame or shipped.ee_frame,
        CameraMount(camera_frame) if camera_frame else shipped.camera,
        shipped.link_frame,
        np.array(shipped.q0, float),
        shipped.robot_key,
        shipped.default_scenario,
    )
    if name == "iiwa7":  # the data sheet's limits, exactly: the MJCF rounds them, and cannot hold speed limits
        joints = [iiwa7.JOINT_NAMES.index(j) for j in arm.joint_names]  # all seven, or a shorter chain's
        limits = np.array(iiwa7.POSITION_LIMITS, float)[joints]
        speeds = np.array(iiwa7.VELOCITY_LIMITS, float)[joints]
        arm = replace(arm, lower=-limits, upper=limits.copy(), velocity_limits=speeds)
    if name == "fr3" and arm.nv == len(fr3.JOINT_NAMES):  # the data sheet's ranges, a little inside the URDF's
        arm = replace(
            arm, lower=fr3.POSITION_LOWER.copy(), upper=fr3.POSITION_UPPER.copy(), armature=np.full(7, fr3.ARMATURE)
        )
    return arm


def _user_arm(path: Path, ee_frame: str, camera_frame: str) -> Arm:
    return _build(path.stem, path, str(path), ee_frame, CameraMount(camera_frame), None, None, path.stem, None)


def _build(
    name: str,
    description: Path,
    source: str,
    ee_frame: str,
    camera: CameraMount,
    link_frame: str | None,
    q0: np.ndarray | None,
    robot_key: str,
    default_scenario: str | None,
) -> Arm:
    model = load_pinocchio(description)
    chain = chain_to(model, ee_frame, description)
    require_frame(model, camera.frame, description, "camera frame")
    if link_frame is not None:
        require_frame(model, link_frame, description, "link frame")
    n = len(chain.joint_names)
    lower, upper = chain.lower, chain.upper
    for i, joint in enumerate(chain.joint_names):
        if not (np.isfinite(lower[i]) and np.isfinite(upper[i]) and lower[i] < upper[i]):
            raise DescriptionError(f"{description.name}: joint {joint!r} has no position limits: give it a range")
        if not (np.isfinite(chain.torque_limits[i]) and chain.torque_limits[i] > 0):
            raise DescriptionError(
                f"{description.name}: joint {joint!r} has no torque limit: give it an effort limit (URDF <limit "
                "effort=...>) or an actuatorfrcrange (MJCF)"
            )
    velocity = chain.velocity_limits.copy()
    unlimited = ~(np.isfinite(velocity) & (velocity > 0))
    if unlimited.any():
        if description.suffix.lower() == ".urdf":
            joint = chain.joint_names[int(np.argmax(unlimited))]
            raise DescriptionError(f"{description.name}: joint {joint!r} has no velocity limit (<limit velocity=...>)")
        velocity[unlimited] = MJCF_VELOCITY_LIMIT
    armature = np.where(chain.armature > 0, chain.armature, DEFAULT_ARMATURE)
    if q0 is None or q0.shape != (n,):  # none, or a shipped start for the chain to another --ee-frame
        # zero where the range allows it with room, else the middle of the range
        q0 = np.where((lower < -0.1) & (upper > 0.1), 0.0, 0.5 * (lower + upper))
    return Arm(
        name=name,
        description=description,
        source=source,
        joint_names=chain.joint_names,
        lower=lower,
        upper=upper,
        velocity_limits=velocity,
        torque_limits=chain.torque_limits.copy(),
        armature=armature,
        q0=np.asarray(q0, float),
        ee_frame=ee_frame,
        camera=camera,
        link_frame=link_frame,
        locked_joints=chain.locked_joints,
        robot_key=robot_key,
        default_scenario=default_scenario,
    )
