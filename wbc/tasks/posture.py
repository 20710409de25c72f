"""Posture task on all actuated joints or a subset: e = q*_j (-) q_j, J = selection rows: its
:class:`~wbc.tasks.features.JointFeature` (``task.feature``) implements them."""

from __future__ import annotations

import numpy as np

from .._validate import robot_model, task_options
from ..errors import InputError
from ..model.robot import RobotModel
from .base import Task, read_only
from .features import JointFeature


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
        self.feature = f = JointFeature.of(robot, idx)
        self.joint_idx, self.v_idx, self.J = f.joint_idx, f.v_idx, f.J  # (v_idx: columns in v)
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
        self._target[:] = robot.q[self.feature.q_idx]
        self.target_changed()

    def linear_target(self) -> np.ndarray:
        return self.target
