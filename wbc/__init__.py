"""wbc: whole-body control for legged robots and arms, in Python.

The data path of one control step::

    robot.update(q, v)            # wbc/model/robot.py  - one Pinocchio pass
    stack (tasks, levels)         # wbc/tasks/*.py, wbc/stack.py - rows from the cached model
    formulation.solve()           # wbc/formulations/*.py - the plan (wbc/plan.py) compiled once per
                                  #   structure, filled in place, one solver call (wbc/solvers/qp.py)
    solution (qdot or tau)        # wbc/solution.py - named blocks, status, levels
"""

import logging as _logging

from ._log import ROOT as _ROOT
from .errors import ConfigError, InfeasibleError, InputError, ModelError, UnknownFrameError, WbcError
from .model import LOCAL, LWA, WORLD, RobotModel, load_robot
from .profiles import RobotProfile, list_profiles, load_profile
from .formulations.idk import solve_ik
from .solution import Solution

__version__ = "0.1.0"

# (wbc's records print once the application configures logging: README, "Logging")
_logging.getLogger(_ROOT).addHandler(_logging.NullHandler())

__all__ = [
    "RobotModel", "load_robot", "RobotProfile", "load_profile", "list_profiles",
    "WbcError", "ModelError", "UnknownFrameError", "InputError", "ConfigError", "InfeasibleError",
    "LWA", "LOCAL", "WORLD", "solve_ik", "Solution",
]
