"""An arm as every service sees it: its description file, the joints the stack controls, their limits, where
the end effector and the wrist camera are, and how to start it.

Built by :mod:`esb_robots.catalog` (the shipped arms by name, or a user's URDF / MJCF by path). The simulator
builds its MuJoCo scene from it (:mod:`esb_robots.mujoco_scene`) and the controller its pinocchio model
(:mod:`esb_robots.pinocchio_arm`), both from the same file, so their kinematics agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class CameraMount:
    """The wrist camera's optical frame in a frame of the description: origin `pos` [m] and its x and y axes
    `xyaxes` (z = x × y points out of the lens)."""

    frame: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # optical x = -y of the frame, optical y = +x: upright images when the frame's z points forward
    xyaxes: tuple[float, float, float, float, float, float] = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0)

    def rotation(self) -> np.ndarray:
        """The optical frame's axes as the columns of a rotation matrix, in the mount frame."""
        x, y = np.array(self.xyaxes[:3], float), np.array(self.xyaxes[3:], float)
        x /= np.linalg.norm(x)
        y -= x * float(x @ y)
        y /= np.linalg.norm(y)
        return np.column_stack((x, y, np.cross(x, y)))


@dataclass(frozen=True, eq=False)
class Arm:
    """A fixed-base arm: `joint_names` are the controlled joints, base to tip; every other joint of the
    description (fingers, a second limb's joints) is `locked` at zero. Limits per controlled joint: position
    `lower` / `upper` [rad], speed `velocity_limits` [rad/s], `torque_limits` [Nm]; `armature` is the reflected
    motor inertia [kg m^2] both models add to the joint's inertia. `ee_frame` is the description's frame the
    "ee" frame is put at; `link_frame` the intermediate link whose height the default scenario controls (the
    paper's third link). `robot_key` names its Zenoh keys (esb/KEY/...)."""

    name: str
    description: Path  # .urdf or MJCF (.xml)
    source: str  # where the description comes from, for `esb models`
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limits: np.ndarray
    torque_limits: np.ndarray
    armature: np.ndarray
    q0: np.ndarray  # start configuration [rad]
    ee_frame: str
    camera: CameraMount
    link_frame: str | None = None
    locked_joints: tuple[str, ...] = ()
    robot_key: str = ""
    default_scenario: str | None = None  # shipped scenario name

    @property
    def nv(self) -> int:
        """Number of controlled joints."""
        return len(self.joint_names)

    @property
    def is_urdf(self) -> bool:
        return self.description.suffix.lower() == ".urdf"

    def within_limits(self, q: np.ndarray) -> bool:
        """True when q [rad] has one finite angle per joint, strictly inside the position limits."""
        q = np.asarray(q, float)
        return q.shape == (self.nv,) and bool(np.all(np.isfinite(q)) and np.all((q > self.lower) & (q < self.upper)))
