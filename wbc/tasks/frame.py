"""Frame tasks: pose, position, orientation, and a frame relative to another.

Errors follow docs/theory.md §3.4-§3.5: position error Delta r = r* - r in the world frame; orientation
error Delta phi = log(C* C^T), the rotation vector of the "rotation difference" expressed in the
world frame. Jacobians are LOCAL_WORLD_ALIGNED ([linear; angular], world axes at the frame
origin), so e-dot = v_ref - J v and the rows of the base class apply unchanged. The pose, position
and orientation tasks declare a :class:`~wbc.tasks.features.FrameFeature` (``task.feature``), which
implements their e, J and J-dot v; the relative task has none (a Python entry of a compiled plan).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .._validate import matrix, robot_model, task_options, vector
from ..errors import InputError
from ..model.robot import RobotModel
from .base import F64, Task, read_only
from .features import ORIENTATION, POSE, POSITION, FrameFeature, pose_error

__all__ = ["FrameOrientationTask", "FramePoseTask", "FramePositionTask", "RelativeFrameTask", "as_rotation",
           "as_se3", "pose_error", "rows_are_rotation"]

_isfinite = math.isfinite
_TOL = 1e-8  # the cheap check's bound on |r_i . r_j - delta_ij| and |r0 x r1 - r2| (rows r_i)


def rows_are_rotation(a, b, c, d, e, f, g, h, i) -> bool:
    """Whether the rows r0 = (a, b, c), r1 = (d, e, f), r2 = (g, h, i), Python floats, make a
    rotation matrix to 1e-8: |r0| = |r1| = 1, r0 . r1 = 0 and r2 = r0 x r1 (then det R = +1).

    The cheap check of the rotation setters (about 1 us against 30-50 us for :func:`as_rotation`'s
    R^T R, its max and det). A NaN or inf fails every comparison, so True also means finite. If the
    six deviations are <= tol, every entry of R R^T - I is within 5.5 tol (|r0 . r2| = |r0 . d| <=
    1.75 tol with d = r0 x r1 - r2, |r2|^2 - 1 <= 2 tol + 2 sqrt(3) tol + O(tol^2)), so the eigen-
    values of R^T R (those of R R^T) are within 3 x 5.5 tol of 1 and its entries within the 1e-6 of
    :func:`as_rotation`: what this accepts, that accepts too (on 25547 accepted perturbed rotations
    the largest entry of R^T R - I was 2.8e-8); False sends the matrix there."""
    t = _TOL
    return (abs(a * a + b * b + c * c - 1.0) <= t and abs(d * d + e * e + f * f - 1.0) <= t
            and abs(a * d + b * e + c * f) <= t and abs(b * f - c * e - g) <= t
            and abs(c * d - a * f - h) <= t and abs(a * e - b * d - i) <= t)


def as_rotation(R, who: str = "rotation") -> np.ndarray:
    """A checked rotation matrix: real, finite, 3 x 3, R^T R = I (to 1e-6) and det R = +1."""
    R = matrix(R, (3, 3), who)
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise InputError(f"{who}: not a rotation matrix (R^T R != I or det R != 1)")
    return R


def as_se3(target, who: str = "pose target") -> pin.SE3:
    """A checked pose: a pinocchio.SE3 or 4x4 matrix, finite, with a proper rotation (names ``who``)."""
    if isinstance(target, pin.SE3):
        T = target
    else:
        a = matrix(target, (4, 4), f"{who} (a pinocchio.SE3 or a 4x4 matrix)")
        T = pin.SE3(a[:3, :3], a[:3, 3])
    vector(T.translation, 3, f"{who} translation")
    as_rotation(T.rotation, f"{who} rotation")
    return T


class FramePoseTask(Task):
    """6D pose of a frame: e = [r* - r; log(C* C^T)] (docs/theory.md §3.4), J = J_LWA (6 x nv)."""

    def __init__(self, frame: str, robot: RobotModel, *, name: str | None = None, target=None, **kw):
        name = name or f"pose:{frame}"
        self.robot = robot_model(robot, f"task {name!r}")
        super().__init__(name, 6, **task_options(name, 6, kw))
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.feature = FrameFeature(self.frame_id, POSE)
        self.target = pin.SE3.Identity()
        self._lin = np.zeros(6)
        if target is not None:
            self.set_target(target)
        else:
            self._init_from(robot)

    def _init_from(self, robot: RobotModel) -> None:
        d = robot.model.createData()
        pin.framesForwardKinematics(robot.model, d, robot.q0)
        self.target = d.oMf[self.frame_id].copy()

    def set_target(self, target, velocity=None, acceleration=None) -> None:
        """The pose target (a pinocchio.SE3 or a 4x4 homogeneous matrix, world frame; copied) and
        its feed-forward twist / acceleration [linear; angular] (world axes; None keeps the current
        one). ``target`` becomes a new SE3 (one held before keeps its value).

        A pinocchio.SE3 or a float64 4x4 ndarray gets the cheap check (its 4x4 as Python floats:
        finite, the rotation by :func:`rows_are_rotation`); other inputs and a rotation off by
        more than 1e-8 get the full one (:func:`as_se3`).

        Raises:
            InputError: not an SE3 or a 4x4 real matrix, non-finite entries, a rotation block that
                is not a rotation, or a bad derivative (the task is left unchanged).
        """
        T = None
        is_se3 = type(target) is pin.SE3
        if is_se3 or type(target) is np.ndarray and target.dtype is F64 and target.shape == (4, 4):
            H = target.homogeneous if is_se3 else target
            (a, b, c, x), (d, e, f, y), (g, h, i, z), (j, k, l, m) = H.tolist()
            if _isfinite(x + y + z + j + k + l + m) and rows_are_rotation(a, b, c, d, e, f, g, h, i):
                T = target.copy() if is_se3 else pin.SE3(target)
        if T is None:
            T = as_se3(target, f"task {self.name!r} set_target(target)").copy()
        if velocity is None and acceleration is None:
            self.reference_version += 1
        else:
            self._set_refs(velocity, acceleration, "set_target")
        self.target = T

    def set_target_from_robot(self, robot: RobotModel) -> None:
        """Hold the frame where it is now (robot must be updated)."""
        self.target = robot.frame_placement(self.frame_id).copy()
        self.target_changed()

    def linear_target(self) -> np.ndarray:
        """The target of the linear rows (position; the orientation rows' entries are unused, 0).

        The task's own buffer, rewritten at each call (the plan reads it when the task changed:
        1.5 us, np.concatenate with np.zeros 3.5 us)."""
        lin = self._lin
        lin[:3] = self.target.translation
        return lin

    def _writable_target(self) -> pin.SE3:
        return self.target  # (an SE3: edit_references hands it out; the plan reads it every tick)

    def target_rotation(self) -> np.ndarray:
        return self.target.rotation


class FramePositionTask(Task):
    """3D position of a frame origin: e = r* - r, J = J_P (docs/theory.md §3.5)."""

    def __init__(self, frame: str, robot: RobotModel, *, name: str | None = None, target=None, **kw):
        name = name or f"position:{frame}"
        self.robot = robot_model(robot, f"task {name!r}")
        super().__init__(name, 3, **task_options(name, 3, kw))
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.feature = FrameFeature(self.frame_id, POSITION)
        self._target = np.zeros(3)
        self.target = read_only(self._target)
        if target is None:
            d = robot.model.createData()
            pin.framesForwardKinematics(robot.model, d, robot.q0)
            self._target[:] = d.oMf[self.frame_id].translation
        else:
            self.set_target(target)

    def set_target(self, position, velocity=None, acceleration=None) -> None:
        """The position target r* (m, world) and its velocity / acceleration feed-forward (None
        keeps the current one); the cheap check for float64 ndarrays of 3
        (:meth:`Task._set_vector_target`).

        Raises:
            InputError: a value that is not 3 finite real numbers (the task is left unchanged).
        """
        self._set_vector_target(position, velocity, acceleration, "set_target(position)")

    def set_target_from_robot(self, robot: RobotModel) -> None:
        self._target[:] = robot.frame_position(self.frame_id)
        self.target_changed()

    def linear_target(self) -> np.ndarray:
        return self.target


class FrameOrientationTask(Task):
    """Orientation of a frame: e = log(C* C^T) (world), J = J_R (docs/theory.md §3.4)."""

    def __init__(self, frame: str, robot: RobotModel, *, name: str | None = None, target=None, **kw):
        name = name or f"orientation:{frame}"
        self.robot = robot_model(robot, f"task {name!r}")
        super().__init__(name, 3, **task_options(name, 3, kw))
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.feature = FrameFeature(self.frame_id, ORIENTATION)
        self._target = np.eye(3)
        self.target = read_only(self._target)
        if target is None:
            d = robot.model.createData()
            pin.framesForwardKinematics(robot.model, d, robot.q0)
            self._target[:] = d.oMf[self.frame_id].rotation
        else:
            self.set_target(target)

    def set_target(self, rotation, velocity=None, acceleration=None) -> None:
        """The rotation target C* (3 x 3, world) and its angular velocity / acceleration
        feed-forward (world axes; None keeps the current one). A float64 3 x 3 ndarray gets the
        cheap check (:func:`rows_are_rotation`); other inputs and a rotation off by more than 1e-8
        the full one (:func:`as_rotation`).

        Raises:
            InputError: not a 3 x 3 real matrix, non-finite entries, not a rotation (R^T R != I or
                det R != 1), or a bad derivative (the task is left unchanged).
        """
        R = rotation
        ok = False
        if type(R) is np.ndarray and R.dtype is F64 and R.shape == (3, 3):
            (a, b, c), (d, e, f), (g, h, i) = R.tolist()
            ok = rows_are_rotation(a, b, c, d, e, f, g, h, i)
        if not ok:
            R = as_rotation(rotation, f"task {self.name!r} set_target(rotation)")
        if velocity is None and acceleration is None:
            self.reference_version += 1
        else:
            self._set_refs(velocity, acceleration, "set_target")
        self._target[...] = R

    def set_target_from_robot(self, robot: RobotModel) -> None:
        self._target[:] = robot.frame_placement(self.frame_id).rotation
        self.target_changed()

    def linear_target(self) -> np.ndarray:
        return np.zeros(3)

    def target_rotation(self) -> np.ndarray:
        return self.target


class RelativeFrameTask(Task):
    """Pose of frame B relative to frame A, in world-aligned axes.

    e = [r*_AB - (r_B - r_A); log(C*_AB C_A ... )]: the position target is the world-aligned
    offset r_B - r_A; the orientation target is C_A^T C_B (relative rotation), with error
    log((C_A C*_AB) C_B^T). J = J_B - J_A (both LOCAL_WORLD_ALIGNED at their own origins: the
    linear rows are exact for d/dt (r_B - r_A); the angular rows are exact for omega_B - omega_A).
    """

    def __init__(self, frame_a: str, frame_b: str, robot: RobotModel, *, name: str | None = None, **kw):
        name = name or f"relative:{frame_a}->{frame_b}"
        self.robot = robot_model(robot, f"task {name!r}")
        super().__init__(name, 6, **task_options(name, 6, kw))
        self.ida, self.idb = robot.frame_id(frame_a), robot.frame_id(frame_b)
        d = robot.model.createData()
        pin.framesForwardKinematics(robot.model, d, robot.q0)
        Ta, Tb = d.oMf[self.ida], d.oMf[self.idb]
        self.offset = Tb.translation - Ta.translation
        self.rotation = Ta.rotation.T @ Tb.rotation

    def set_target(self, offset, rotation=None) -> None:
        self.offset = vector(offset, 3, f"task {self.name!r} offset").copy()
        if rotation is not None:
            self.rotation = as_rotation(rotation, f"task {self.name!r} rotation").copy()

    def compute_error(self, robot: RobotModel) -> np.ndarray:
        Ta, Tb = robot.frame_placement(self.ida), robot.frame_placement(self.idb)
        self._e[:3] = self.offset - (Tb.translation - Ta.translation)
        self._e[3:] = pin.log3(Ta.rotation @ self.rotation @ Tb.rotation.T)
        return self._e

    def compute_jacobian(self, robot: RobotModel) -> np.ndarray:
        return robot.frame_jacobian(self.idb) - robot.frame_jacobian(self.ida)

    def compute_drift(self, robot: RobotModel) -> np.ndarray:
        return robot.frame_drift(self.idb) - robot.frame_drift(self.ida)
