"""ESB task types; one module per type, built from descriptions by registry.task_from_spec."""

from esb_common.tasks.base import Task, TaskKind, TaskSpecError, TaskValue
from esb_common.tasks.joint_limits import JointLimitTask, JointVelocityLimit
from esb_common.tasks.look_at import LookAtTask
from esb_common.tasks.orientation import OrientationTask
from esb_common.tasks.position import CoordinateTask, PositionTask
from esb_common.tasks.registry import task_from_spec
from esb_common.tasks.trajectory import Trajectory, trajectory_from_spec

__all__ = [
    "CoordinateTask", "JointLimitTask", "JointVelocityLimit", "LookAtTask", "OrientationTask", "PositionTask",
    "Task", "TaskKind", "TaskSpecError", "TaskValue", "Trajectory", "task_from_spec", "trajectory_from_spec",
]
