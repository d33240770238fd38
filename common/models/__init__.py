from esb_common.models.base import DynamicModel, RobotModel, UnknownFrameError
from esb_common.models.pinocchio_model import PinocchioModel
from esb_common.models.planar_arm import PlanarArm
from esb_common.models.point_robot import PointRobot

__all__ = ["DynamicModel", "PinocchioModel", "PlanarArm", "PointRobot", "RobotModel", "UnknownFrameError"]
