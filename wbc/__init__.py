"""wbc: whole-body control for legged robots and arms, in Python.

The data path of one control step::

    robot.update(q, v)            # wbc/model/robot.py  - one Pinocchio pass
    stack (tasks, levels)         # wbc/tasks/*.py, wbc/stack.py - rows from the cached model
    problem = formulation(...)    # wbc/formulations/*.py - variables (qdot | udot, F, tau)
    solver.solve(problem)         # wbc/solvers/hqp.py - strict priorities, ProxSuite
    command (qdot or tau)
"""

from .errors import ConfigError, InfeasibleError, InputError, ModelError, UnknownFrameError, WbcError
from .model import LOCAL, LWA, WORLD, RobotModel, load_robot
from .profiles import RobotProfile, list_profiles, load_profile

__version__ = "0.1.0"

__all__ = [
    "RobotModel", "load_robot", "RobotProfile", "load_profile", "list_profiles",
    "WbcError", "ModelError", "UnknownFrameError", "InputError", "ConfigError", "InfeasibleError",
    "LWA", "LOCAL", "WORLD",
]
