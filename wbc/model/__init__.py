"""Model layer: Pinocchio robot models, their per-step cache, and loaders."""

from .loader import load_robot
from .robot import LOCAL, LWA, WORLD, RobotModel

__all__ = ["RobotModel", "load_robot", "LWA", "LOCAL", "WORLD"]
