"""Joint limits, a safety task: h_j^+ = q_j^+ - q_j and h_j^- = q_j - q_j^-, rows interleaved [h1+, h1-, h2+, ...].

With gamma(h) = gain h the constraint reads  -gain (q - q^-) <= u <= gain (q^+ - q), so the set
q^- <= q <= q^+ is forward invariant (the paper's k_q is the gain). Joint velocity bounds are not a task:
esb_core.limits.JointVelocityLimit.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.tasks.base import Task, TaskKind, TaskSpecError, TaskValue
from esb_core.tasks.fields import param


class JointLimitTask(Task, type_name="joint_limits"):
    """Hard joint limits q^- <= q <= q^+ [rad] as 2 nq CBF rows (safety kind); gain = the paper's k_q [1/s]."""

    kind = TaskKind.SAFETY
    joint_limit_margins = True

    gain: float = param(default=1.0, doc="the paper's k_q [1/s]", positive=True, also={"k": float}, kw_only=False)
    lower: np.ndarray = param(doc="q^- [rad], one per joint", also={"lower_deg": np.deg2rad})
    upper: np.ndarray = param(doc="q^+ [rad], one per joint", also={"upper_deg": np.deg2rad})

    def __post_init__(self) -> None:
        """lower < upper, joint by joint."""
        super().__post_init__()
        if self.lower.shape != self.upper.shape or np.any(self.lower >= self.upper):
            raise TaskSpecError("lower and upper must have equal length with lower < upper", (), self.name)

    def validate(self, model: RobotModel) -> None:
        """One lower and one upper limit per joint."""
        if self.lower.size != model.nq:
            raise TaskSpecError(
                f"{self.lower.size} limits given, the robot has {model.nq} joints", ("lower",), self.name
            )

    def evaluate(self, model: RobotModel, t: float) -> TaskValue:
        """h = [q1+ - q1, q1 - q1-, ...] [rad] with the constant gradient rows -e_j, +e_j."""
        q, n = model.q, model.nq
        h = np.empty(2 * n)
        h[0::2], h[1::2] = self.upper - q, q - self.lower
        return TaskValue(h, self._gradient, self._zero_rate)

    @cached_property
    def _gradient(self) -> np.ndarray:  # constant: rows -e_j, +e_j
        n = self.lower.size
        dh = np.zeros((2 * n, n))
        idx = np.arange(n)
        dh[2 * idx, idx], dh[2 * idx + 1, idx] = -1.0, 1.0
        dh.flags.writeable = False
        return dh

    @cached_property
    def _zero_rate(self) -> np.ndarray:
        return np.zeros(2 * self.lower.size)

    def drift(self, model: RobotModel, qd: np.ndarray, t: float) -> np.ndarray:
        """Zero: h is linear in q."""
        return self._zero_rate  # h is linear in q
