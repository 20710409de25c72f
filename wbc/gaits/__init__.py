"""Locomotion planning for quadrupeds: gait schedules, swing trajectories, foot placement, base reference.

Pure, allocation-free per step, independent of the controller. Leg order everywhere:
``[FL, FR, HL, HR]`` (front-left, front-right, hind-left, hind-right).

* :mod:`.scheduler` - :class:`GaitSchedule`, presets :data:`GAITS`, :func:`make_gait`,
  :class:`GaitScheduler` (phases, contacts, early / late touchdown, contact weights, gait switch)
* :mod:`.swing` - :class:`SwingTrajectory` (quintic swing with apex, retarget, late descent)
* :mod:`.raibert` - :func:`raibert_target`, :func:`max_step_from_leg_length`
* :mod:`.command` - :class:`VelocityCommand`, :class:`BaseReference`, :func:`check_feasible`
* :mod:`.table` - the gait table ``gaits.toml`` (gaits as data): :func:`load_gaits`, :func:`gait_spec`,
  :func:`gait_schedule`
"""

from .command import BaseReference, InfeasibleCommandError, VelocityCommand, check_feasible
from .raibert import max_step_from_leg_length, raibert_target
from .scheduler import (FL, FR, GAITS, HL, HR, LEG_NAMES, GaitSchedule, GaitScheduler, GaitState,
                        make_gait, smoothstep5)
from .swing import SwingTrajectory, quintic_coefficients, quintic_eval
from .table import GaitSpec, gait_schedule, gait_spec, load_gaits

__all__ = [
    "GaitSchedule", "GaitScheduler", "GaitState", "GAITS", "make_gait", "smoothstep5",
    "FL", "FR", "HL", "HR", "LEG_NAMES",
    "SwingTrajectory", "quintic_coefficients", "quintic_eval",
    "raibert_target", "max_step_from_leg_length",
    "VelocityCommand", "BaseReference", "check_feasible", "InfeasibleCommandError",
    "GaitSpec", "load_gaits", "gait_spec", "gait_schedule",
]
