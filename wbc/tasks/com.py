"""Centre-of-mass task: e = c* - c, J = J_com, drift = J_com-dot v (from the centroidal drift): its
:class:`~wbc.tasks.features.ComFeature` (``task.feature``) implements them (docs/theory.md §2.6)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._validate import robot_model, task_options
from ..model.robot import RobotModel
from .base import Task, read_only
from .features import ComFeature


class ComTask(Task):
    def __init__(self, robot: RobotModel, *, name: str = "com", target=None, **kw):
        self.robot = robot_model(robot, f"task {name!r}")
        super().__init__(name, 3, **task_options(name, 3, kw))
        self.feature = ComFeature()
        self._target = np.zeros(3)
        self.target = read_only(self._target)
        if target is None:
            d = robot.model.createData()
            self._target[:] = pin.centerOfMass(robot.model, d, robot.q0)
        else:
            self.set_target(target)

    def set_target(self, position, velocity=None, acceleration=None) -> None:
        """The CoM target c* (m, world) and its velocity / acceleration feed-forward (None keeps
        the current one). About 1-2 us for float64 ndarrays of 3 (the cheap check, see
        :meth:`Task._set_vector_target`); other inputs (lists) get the full check.

        Raises:
            InputError: a value that is not 3 finite real numbers (the task is left unchanged).
        """
        self._set_vector_target(position, velocity, acceleration, "set_target(position)")

    def set_target_from_robot(self, robot: RobotModel) -> None:
        self._target[:] = robot.com
        self.target_changed()

    def linear_target(self) -> np.ndarray:
        return self.target
