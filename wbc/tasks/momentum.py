"""Centroidal momentum task: h_g = A_g v (linear and angular momentum at the CoM).

Momentum is a velocity-level quantity: at the velocity level the rows are A_g qdot = h*; at the
acceleration level A_g udot = h-dot* + Kd (h* - h) - A_g-dot v. ``mask`` picks linear [0:3] and/or
angular [3:6] rows. Kp has no role (there is no momentum "position").
"""

from __future__ import annotations

import numpy as np

from .._validate import robot_model, task_options
from ..model.robot import RobotModel
from .base import Task


class MomentumTask(Task):
    def __init__(self, robot: RobotModel, *, name: str = "momentum", kd: float | np.ndarray = 10.0, **kw):
        self.robot = robot_model(robot, f"task {name!r}")
        kw.setdefault("kp", 0.0)
        super().__init__(name, 6, kd=kd, **task_options(name, 6, kw))
        self.target = np.zeros(6)
        self.target_rate = np.zeros(6)
        self._zero = np.zeros(6)

    def set_target(self, momentum, rate=None) -> None:
        """The momentum target h* = [linear (kg m/s); angular (kg m^2/s)] at the CoM, world axes,
        and its rate h-dot* (None keeps the current one). The cheap check for float64 ndarrays of
        6 (:meth:`Task._checked`), written in place into ``target`` / ``target_rate``.

        Raises:
            InputError: a value that is not 6 finite real numbers (the task is left unchanged).
        """
        h = self._checked(momentum, self.target, "set_target(momentum)")
        if rate is not None:
            self.target_rate[...] = self._checked(rate, self.target_rate, "set_target(rate)")
        self.target[...] = h
        self.reference_version += 1

    def compute_error(self, robot: RobotModel) -> np.ndarray:
        return self._zero

    def compute_jacobian(self, robot: RobotModel) -> np.ndarray:
        return robot.centroidal_matrix

    def compute_drift(self, robot: RobotModel) -> np.ndarray:
        return robot.centroidal_drift

    def velocity_rows(self, robot: RobotModel, dt: float):
        if self._full:
            return robot.centroidal_matrix, self.target.copy()
        return robot.centroidal_matrix[self._rows], self.target[self._rows]

    def acceleration_rows(self, robot: RobotModel, dt: float):
        A = robot.centroidal_matrix
        b = self.target_rate + self.kd * (self.target - robot.centroidal_momentum) - robot.centroidal_drift
        if self._full:
            return A, b
        return A[self._rows], b[self._rows]
