"""Model-predictive control of legged robots over the whole-body controller.

* :mod:`.srb` - the single-rigid-body model (Di Carlo et al. 2018), its exact zero-order hold
* :mod:`.convex_mpc` - :class:`ConvexMPC`: the condensed dense QP over a contact schedule, DAQP
* :mod:`.planner` - :class:`MPCPlanner`, :class:`MPCConfig`: the planner of
  :class:`wbc.quadruped_control.LocomotionController` (``planner="mpc"``)
* :mod:`.record` - :class:`PredictionLog`: every solve's forces and predicted states, for the
  run's recording, plots and playback
* :mod:`.feasibility` - what a gait can follow: the stride the legs reach
"""

from .convex_mpc import ConvexMPC, MPCProblem, MPCSolution, MPCWeights
from .planner import MPCConfig, MPCPlanner
from .record import PredictionLog

__all__ = ["ConvexMPC", "MPCProblem", "MPCSolution", "MPCWeights", "MPCConfig", "MPCPlanner", "PredictionLog"]
