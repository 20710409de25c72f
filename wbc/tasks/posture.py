"""Posture task on all actuated joints or a subset: e = q*_j (-) q_j, J = selection rows."""

from __future__ import annotations

import numpy as np

from .._validate import vector
from ..model.robot import RobotModel
from .base import Task


class PostureTask(Task):
    def __init__(self, robot: RobotModel, *, joints: list[str] | None = None, name: str = "posture",
                 target=None, **kw):
        idx = np.arange(robot.na) if joints is None else np.array([robot.joint_index(j) for j in joints])
        super().__init__(name, int(idx.size), **kw)
        self.joint_idx = idx
        self.v_idx = robot.nb + idx  # columns in the velocity vector
        self.J = np.zeros((idx.size, robot.nv))
        self.J[np.arange(idx.size), self.v_idx] = 1.0
        self._drift = np.zeros(idx.size)
        self._e = np.zeros(idx.size)
        self._qoff = 7 if robot.floating_base else 0
        self.target = robot.joint_positions(robot.q0)[idx].copy()
        if target is not None:
            self.set_target(target)

    def set_target(self, joints, velocity=None, acceleration=None) -> None:
        self.target[:] = vector(joints, self.full_dim, f"task {self.name!r} target")
        self.set_reference_derivatives(velocity, acceleration)

    def set_target_from_robot(self, robot: RobotModel) -> None:
        self.target[:] = robot.q[self._qoff + self.joint_idx]
        self._touch_target()

    def linear_target(self) -> np.ndarray:
        return self.target

    def compute_error(self, robot: RobotModel) -> np.ndarray:
        # revolute / prismatic joints: nq == nv, the difference is a subtraction
        np.subtract(self.target, robot.q[self._qoff + self.joint_idx], out=self._e)
        return self._e

    def compute_jacobian(self, robot: RobotModel) -> np.ndarray:
        return self.J

    def compute_drift(self, robot: RobotModel) -> np.ndarray:
        return self._drift
