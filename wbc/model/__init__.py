"""Model layer: Pinocchio robot models, their per-step cache, loaders and joint friction."""

from .friction import JointFriction
from .loader import default_profile, example_robot_data_names, load_robot, require_feet
from .robot import LOCAL, LWA, WORLD, RobotModel

__all__ = ["RobotModel", "load_robot", "default_profile", "require_feet", "example_robot_data_names",
           "JointFriction", "LWA", "LOCAL", "WORLD"]
