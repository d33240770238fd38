"""A generic pinocchio model (any URDF or MJCF); the controller service uses it for the iiwa.

Frames are pinocchio frames: MJCF bodies and sites keep their names.
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin

from esb_core.models.base import DynamicModel, RobotModel, UnknownFrameError
from esb_core.models.collision import CollisionGeometry

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class PinocchioDynamics(DynamicModel):
    """Eq. (44) terms from a pinocchio model held as self.model / self.data."""

    model: pin.Model
    data: pin.Data

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = pin.crba(self.model, self.data, np.asarray(q, float)).copy()
        M[self._lower] = M.T[self._lower]  # crba fills the upper triangle only
        return M

    @cached_property
    def _lower(self) -> tuple[np.ndarray, np.ndarray]:
        return np.tril_indices(self.model.nv, -1)

    def nonlinear_effects(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return pin.nonLinearEffects(self.model, self.data, np.asarray(q, float), np.asarray(qd, float))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float))


class PinocchioModel(RobotModel, PinocchioDynamics):
    """A 3-D robot from a pinocchio model: kinematics at the frames' origins with world-aligned Jacobians
    (LOCAL_WORLD_ALIGNED), and the eq. (44) dynamics; `friction` is Fv [N m s/rad] (default 0). `geometry`: the
    arm's collision bodies on this model's joints (the distance tasks need it; None: the arm has none);
    `home`: the arm's start [rad], for the default self-collision pairs. `obstacles`: the world's obstacles by name
    (esb_core.obstacles), which the distance tasks look up at each evaluation (the controller's to change)."""

    dim = 3

    def __init__(self, model: pin.Model, friction=None, geometry: pin.GeometryModel | None = None, home=None):
        from esb_core.obstacles import ObstacleSet  # it imports the tasks' fields, which import this module

        self.model = model
        self.data = model.createData()
        self.collision = None if geometry is None else CollisionGeometry(model, geometry, home=home)
        self.obstacles = ObstacleSet()
        self.stamp = 0  # counts update(q): the collision bodies' placements are computed once per q
        self.nq = model.nq
        self.joint_names = tuple(model.names[1:])
        self.lower = np.array(model.lowerPositionLimit, float)
        self.upper = np.array(model.upperPositionLimit, float)
        self.friction = np.zeros(self.nq) if friction is None else np.asarray(friction, float)
        self._frame_ids = {f.name: i for i, f in enumerate(model.frames)}
        self._frames = tuple(self._frame_ids)
        self._jac_cache: dict[int, np.ndarray] = {}
        super().__init__()
        self.update(pin.neutral(model))

    @classmethod
    def from_file(cls, path: str | Path, **kwargs) -> PinocchioModel:
        """Load a URDF (.urdf) or MJCF (any other suffix) file; kwargs go to the constructor."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"robot model {path} does not exist")
        if path.suffix.lower() == ".urdf":
            return cls(pin.buildModelFromUrdf(str(path)), **kwargs)
        return cls(pin.buildModelFromMJCF(str(path)), **kwargs)

    @property
    def frames(self) -> tuple[str, ...]:
        return self._frames

    def frame_id(self, frame: str) -> int:
        """pinocchio's index of `frame`; UnknownFrameError if there is none."""
        try:
            return self._frame_ids[frame]
        except KeyError:
            raise UnknownFrameError(frame, self._frames) from None

    def update(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, float).copy()
        self.stamp += 1
        pin.computeJointJacobians(self.model, self.data, self.q)  # also runs forward kinematics
        pin.updateFramePlacements(self.model, self.data)
        self._jac_cache.clear()

    def _frame_jacobian(self, frame: str) -> np.ndarray:
        fid = self.frame_id(frame)
        J = self._jac_cache.get(fid)
        if J is None:
            J = pin.getFrameJacobian(self.model, self.data, fid, _WORLD_ALIGNED)
            self._jac_cache[fid] = J
        return J

    def position(self, frame: str) -> np.ndarray:
        return self.data.oMf[self.frame_id(frame)].translation.copy()

    def jacobian(self, frame: str) -> np.ndarray:
        return self._frame_jacobian(frame)[:3]

    def rotation(self, frame: str) -> np.ndarray:
        return self.data.oMf[self.frame_id(frame)].rotation.copy()

    def angular_jacobian(self, frame: str) -> np.ndarray:
        return self._frame_jacobian(frame)[3:]

    def drift(self, frame: str, qd: np.ndarray) -> np.ndarray:
        fid = self.frame_id(frame)
        pin.forwardKinematics(self.model, self.data, self.q, np.asarray(qd, float), np.zeros(self.model.nv))
        return pin.getFrameClassicalAcceleration(self.model, self.data, fid, _WORLD_ALIGNED).linear.copy()
