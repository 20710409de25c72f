"""Posture task on all actuated joints or a subset: e = q*_j (-) q_j, J = selection rows."""

from __future__ import annotations

import numpy as np

from .._validate import robot_model, task_options
from ..errors import InputError
from ..model.robot import RobotModel
from .base import Task, read_only


class PostureTask(Task):
    def __init__(self, robot: RobotModel, *, joints: list[str] | None = None, name: str = "posture",
                 target=None, **kw):
        self.robot = robot_model(robot, f"task {name!r}")
        if joints is None:
            idx = np.arange(robot.na)
        else:
            if isinstance(joints, str) or not all(isinstance(j, str) for j in joints) or not len(joints):
                raise InputError(f"task {name!r}: joints must be a non-empty list of joint names, got {joints!r}")
            idx = np.array([robot.joint_index(j) for j in joints])
            if np.unique(idx).size != idx.size:
                raise InputError(f"task {name!r}: joints lists a joint more than once: {list(joints)}")
        super().__init__(name, int(idx.size), **task_options(name, int(idx.size), kw))
        self.joint_idx = idx
        self.v_idx = robot.nb + idx  # columns in the velocity vector
        self.J = np.zeros((idx.size, robot.nv))
        self.J[np.arange(idx.size), self.v_idx] = 1.0
        self._drift = np.zeros(idx.size)
        self._e = np.zeros(idx.size)
        self._qoff = 7 if robot.floating_base else 0
        self._target = robot.joint_positions(robot.q0)[idx].copy()
        self.target = read_only(self._target)
        if target is not None:
            self.set_target(target)

    def set_target(self, joints, velocity=None, acceleration=None) -> None:
        """The joint targets q*_j (rad or m, the task's joints in order) and their velocity /
        acceleration feed-forward (None keeps the current one); the cheap check for float64
        ndarrays of the task's size (:meth:`Task._set_vector_target`).

        Raises:
            InputError: a value that is not ``full_dim`` finite real numbers (the task is left
                unchanged).
        """
        self._set_vector_target(joints, velocity, acceleration, "set_target(joints)")

    def set_target_from_robot(self, robot: RobotModel) -> None:
        self._target[:] = robot.q[self._qoff + self.joint_idx]
        self.target_changed()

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
