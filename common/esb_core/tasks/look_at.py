"""Look-at / bearing: h = -1/2 k |s - s_d|^2 with s = p/|p|, p the target in the (camera) frame.

p comes from geometry (a world point, possibly moving) or from a measurement (TAG, the vision service's
detection; `source: vision`), set with ``set_measurement``. Given the robot model at the measurement, the
measured point is held fixed in the world between measurements (p follows the frame's motion, so u does not
step at each camera frame); without it, p itself is held. With R, o the frame's rotation and origin and
p = R^T (p_w - o):
  3-D:  dp/dq = [p]_x R^T J_omega - R^T J_v        (dp/dt = R^T dp_w/dt)
  2-D:  dp/dq = -E p J_theta - R^T J_v,  E = [[0, -1], [1, 0]]
and ds/dp = (I - s s^T)/|p|.
"""

from __future__ import annotations

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.tasks.base import DEFAULT_MAX_AGE, TAG, Measured, Task, TaskSpecError, TaskValue, scalar
from esb_core.tasks.fields import param
from esb_core.tasks.orientation import skew
from esb_core.tasks.trajectory import Trajectory

_E = np.array([[0.0, -1.0], [1.0, 0.0]])
SOURCES = ("geometry", "vision")


class LookAtTask(Task, Measured, type_name="look_at"):
    """h = -1/2 k |s - s_d|^2, s = p/|p| the bearing of the target p in the frame, s_d = `desired` (normalised);
    the paper's v (Section VI-G, k_v = 10, s_d = [0, 0, 1]). The target is a trajectory [m] in the world, or,
    with target None, the TAG measurement (then the task is unavailable without a measurement younger than
    max_age [s])."""

    frame: str = param(doc="the (camera) frame")
    desired: np.ndarray = param(doc="s_d, the desired bearing in the frame (2-D or 3-D)", nonzero=True)
    k: float = param(default=1.0, doc="the task's weight k_v", positive=True)
    source: str = param(default="geometry", doc="where the target comes from", choices=SOURCES)
    target: Trajectory | None = param(default=None, doc="the target [m] in the world, source: geometry")
    max_age: float | None = param(default=None, doc="the oldest usable measurement [s], source: vision", positive=True)

    def __post_init__(self) -> None:
        """source: vision takes no target, source: geometry needs one and takes no max_age; desired normalised."""
        super().__post_init__()
        if self.source == "vision" and self.target is not None:
            raise TaskSpecError("give either source: vision or a target, not both", ("target",), self.name)
        if self.source == "geometry" and self.target is None:
            raise TaskSpecError(
                "missing; a geometric look-at needs a target (or source: vision)", ("target",), self.name
            )
        if self.source == "geometry" and self.max_age is not None:
            raise TaskSpecError("is for source: vision only", ("max_age",), self.name)
        if self.desired.size not in (2, 3):
            raise TaskSpecError(
                f"must be a 2-D or 3-D direction, got {self.desired.size} entries", ("desired",), self.name
            )
        self.desired = self.desired / np.linalg.norm(self.desired)
        self.measurement = TAG if self.target is None else None
        self._measured: np.ndarray | None = None
        self._world: np.ndarray | None = None  # the measured point in the world, when the model was given
        self._measured_at = -np.inf
        self._visible = False

    @property
    def measured(self) -> bool:
        """True when the target comes from measurements (source: vision)."""
        return self.target is None

    def set_measurement(self, value: np.ndarray | None, t: float, model: RobotModel | None = None) -> None:
        """Target position in the frame [m] measured at sim time t; None when it is not visible.

        model: the robot model at the joint positions of the measurement (None: unknown); given, the target
        is held fixed in the world. The last measurement is kept after the target is lost, so the task can be
        blended out smoothly. ValueError for a zero, non-finite or wrong-size vector."""
        if value is None:
            self._visible = False
            return
        p = np.asarray(value, float)
        if p.shape != self.desired.shape or not np.isfinite(p).all() or np.linalg.norm(p) < 1e-9:
            raise ValueError(f"task {self.name!r}: measurement must be a finite non-zero {self.desired.size}-vector")
        self._world = None if model is None else model.rotation(self.frame) @ p + model.position(self.frame)
        self._measured, self._measured_at, self._visible = p, float(t), True

    def available(self, t: float) -> bool:
        """A geometric target always; a measured one while visible and younger than max_age."""
        if not self.measured:
            return True
        max_age = DEFAULT_MAX_AGE if self.max_age is None else self.max_age
        return self._visible and t - self._measured_at <= max_age

    def can_evaluate(self) -> bool:
        """A geometric target always; a measured one once it had a measurement."""
        return not self.measured or self._measured is not None

    def validate(self, model: RobotModel) -> None:
        """The frame exists and desired (and a geometric target) has the workspace's dimension."""
        model.check_frame(self.frame)
        if self.desired.size != model.dim:
            raise TaskSpecError(f"must have {model.dim} entries for this robot", ("desired",), self.name)
        if self.target is not None and self.target.size != model.dim:
            raise TaskSpecError(f"must have {model.dim} entries for this robot", ("target",), self.name)

    def target_in_frame(self, model: RobotModel, t: float) -> np.ndarray:
        """p [m]: the target in the frame at the model's q."""
        if self.target is None:  # measured (self.measured)
            if self._measured is None:
                raise RuntimeError(f"task {self.name!r} has no measurement")
            if self._world is None:
                return self._measured
            world = self._world
        else:
            world = self.target.value(t)
        return model.rotation(self.frame).T @ (world - model.position(self.frame))

    def evaluate(self, model: RobotModel, t: float) -> TaskValue:
        """h, dh/dq = dh/dp dp/dq (module docstring), dh/dt from a moving geometric target."""
        p = self.target_in_frame(model, t)
        Rt = model.rotation(self.frame).T
        if model.dim == 3:
            dp_dq = skew(p) @ (Rt @ model.angular_jacobian(self.frame)) - Rt @ model.jacobian(self.frame)
        else:
            dp_dq = -np.outer(_E @ p, model.angular_jacobian(self.frame)[0]) - Rt @ model.jacobian(self.frame)
        r = float(np.sqrt(p @ p))
        s = p / r
        e = s - self.desired
        g = (-self.k / r) * (e - (e @ s) * s)  # dh/dp = -k e^T (I - s s^T) / r
        dh_dt = 0.0 if self.target is None else float(g @ (Rt @ self.target.rate(t)))
        return scalar(-0.5 * self.k * float(e @ e), g @ dp_dq, dh_dt)
