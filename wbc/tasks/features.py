"""Features: what a built-in task's rows read from the robot's cache, declared once per task.

A built-in task (frame pose / position / orientation, CoM, posture) carries one *feature*, a small
frozen record that says which quantity its rows are about. Everything about the task's rows that
does not depend on its gains and targets follows from that declaration:

* the task's own rows (:meth:`wbc.tasks.base.Task.velocity_rows` / ``acceleration_rows``): the
  value, the error against the target, the Jacobian and the drift, implemented here once per kind
  (:meth:`FrameFeature.error` etc.);
* the compiled plan (wbc/plan.py ``compile_plan``): which rows of the gathered feature block the
  task reads (:attr:`FrameFeature.cols`: a frame slot's 6 rows [linear; angular], the CoM's 3, the
  actuated joints' na), whether a frame's placement is gathered, which task rows hold orientation
  axes (their error is log3, not a difference), and the row group's code. The plan's vectorised
  fill (``_fill_builtin``) and the C++ kernel (wbc/csrc/plan_fill.cpp) execute those index arrays;
  tests/test_plan.py ``test_plan_rows_equal_python_rows`` holds the vectorised rows to the task's
  own to 1e-12, tests/test_features.py holds each feature kind to Pinocchio.

The kinds (docs/theory.md §2.3-§2.6, §3.4-§3.5, §7.2):

* :class:`FrameFeature` ``(frame_id, part)``: the world placement oMf = (R, r) of a frame; its
  ``part`` "pose" (6 rows), "position" (3 rows, the origin r, m) or "orientation" (3 rows, R);
  Jacobian LOCAL_WORLD_ALIGNED ([linear; angular], world axes at the frame origin: r-dot = J_P v,
  omega = J_R v), drift J-dot v the classical acceleration at zero u-dot (m/s^2, rad/s^2);
* :class:`ComFeature`: the centre of mass c (m), J_com (c-dot = J_com v), drift J_com-dot v;
* :class:`JointFeature` ``(joint_idx)``: actuated joint coordinates q_j (rad or m; revolute and
  prismatic joints, nq = nv), J the selection rows (q_j-dot = v_j), drift 0.

Errors are target (-) current, so e-dot = v_ref - J v and the task laws of wbc/tasks/base.py apply
unchanged: frame pose e = [r* - r; log3(R* R^T)] (world axes, §3.4), position r* - r, orientation
log3(R* R^T), CoM c* - c, joints q*_j - q_j.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import pinocchio as pin

from ..errors import InputError
from ..model.robot import RobotModel

POSE, POSITION, ORIENTATION = "pose", "position", "orientation"
_FRAME_PARTS = (POSE, POSITION, ORIENTATION)
#: the first angular row of a frame's 6 feature rows [linear; angular]: a task axis whose column
#: (:attr:`FrameFeature.cols`) is at least this holds orientation (its error is log3, axis col - 3)
ANGULAR = 3


def _frozen(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only (a declaration's arrays are not edited after it is built)."""
    a.flags.writeable = False
    return a


def pose_error(T: pin.SE3, target: pin.SE3, out: np.ndarray | None = None) -> np.ndarray:
    """chi* (-) chi = [r* - r; log3(C* C^T)] (world axes, docs/theory.md §3.4): the one pose error of
    wbc (the pose task's feature, iterative IK, trajectory tracking and OSC use it).

    Args:
        T: the current placement (world).
        target: the target placement (world).
        out: a (6,) float64 array to write it into (None: a new one).

    Returns:
        The (6,) error (``out`` where given): the position error (m), then the rotation vector
        (rad), world axes.
    """
    e = np.empty(6) if out is None else out
    np.subtract(target.translation, T.translation, out=e[:3])
    e[3:] = pin.log3(target.rotation @ T.rotation.T)
    return e


@dataclass(frozen=True, slots=True, eq=False)
class FrameFeature:
    """A frame's pose, origin position or orientation (docs/theory.md §2.3, §2.5, §3.4-§3.5).

    Attributes:
        frame_id: the Pinocchio frame index.
        part: "pose" (6 rows [linear; angular]), "position" (3 rows) or "orientation" (3 rows).
        cols: for each task axis, its row among the frame's 6 gathered feature rows
            [linear (0..2); angular (3..5)]: 0..5, 0..2 or 3..5 (read-only).

    The target a task holds for it (its ``target``): a ``pinocchio.SE3`` (pose), a (3,) position
    (m, world) or a (3, 3) rotation (world).

    Raises:
        InputError: a ``frame_id`` that is not a non-negative integer, a ``part`` that is not one of
            the three.
    """

    frame_id: int
    part: str
    cols: np.ndarray = field(init=False, repr=False)
    _rows: slice = field(init=False, repr=False)
    #: whether the plan gathers the frame's placement oMf: every part's error reads it
    needs_placement: ClassVar[bool] = True

    def __post_init__(self) -> None:
        if not isinstance(self.frame_id, (int, np.integer)) or isinstance(self.frame_id, bool) or self.frame_id < 0:
            raise InputError(f"frame feature: frame_id must be a frame index (an int >= 0), got {self.frame_id!r}")
        if self.part not in _FRAME_PARTS:
            raise InputError(f"frame feature: part must be one of {list(_FRAME_PARTS)}, got {self.part!r}")
        object.__setattr__(self, "part", _FRAME_PARTS[_FRAME_PARTS.index(self.part)])  # (compared by `is`)
        lo, hi = {POSE: (0, 6), POSITION: (0, ANGULAR), ORIENTATION: (ANGULAR, 6)}[self.part]
        object.__setattr__(self, "cols", _frozen(np.arange(lo, hi)))
        object.__setattr__(self, "_rows", slice(lo, hi))

    @property
    def dim(self) -> int:
        """The number of rows: 6 (pose) or 3."""
        return 6 if self.part is POSE else 3

    @property
    def target_is_placement(self) -> bool:
        """Whether the task's target is an SE3 (the pose part), edited in place (its translation is
        read every tick by the plan, not copied on a version change)."""
        return self.part is POSE

    def value(self, robot: RobotModel) -> pin.SE3:
        """The world placement oMf of the frame (robot's cache; the position rows read its
        translation, m, the orientation rows its rotation)."""
        return robot.frame_placement(self.frame_id)

    def error(self, robot: RobotModel, target, out: np.ndarray) -> np.ndarray:
        """e = target (-) current (``dim``,): [r* - r; log3(R* R^T)] for the pose (m, rad; world
        axes, :func:`pose_error`), r* - r (m) for the position, written into ``out`` and returned;
        log3(R* R^T) (rad, world axes) for the orientation, log3's new array (``out`` unused: a copy
        into it cost 0.5 us a call)."""
        M = robot.frame_placement(self.frame_id)
        p = self.part
        if p is POSITION:
            np.subtract(target, M.translation, out=out)
            return out
        if p is POSE:
            return pose_error(M, target, out)
        return pin.log3(target @ M.rotation.T)

    def jacobian(self, robot: RobotModel) -> np.ndarray:
        """J (``dim`` x nv), LOCAL_WORLD_ALIGNED rows of the part (the robot's cached array, or a view
        of its rows): r-dot = J_P v (m/s), omega = J_R v (rad/s)."""
        J = robot.frame_jacobian(self.frame_id)
        return J if self.part is POSE else J[self._rows]

    def drift(self, robot: RobotModel) -> np.ndarray:
        """J-dot v (``dim``,): the classical acceleration of the frame origin at u-dot = 0
        (LOCAL_WORLD_ALIGNED; m/s^2, rad/s^2; docs/theory.md §2.5)."""
        d = robot.frame_drift(self.frame_id)
        return d if self.part is POSE else d[self._rows]


@dataclass(frozen=True, slots=True, eq=False)
class ComFeature:
    """The centre of mass c (m, world; docs/theory.md §2.6): J_com (3 x nv), c-dot = J_com v; drift
    J_com-dot v (m/s^2, from the centroidal drift). Its target: a (3,) position (m, world).

    Attributes:
        cols: the task axes' rows among the CoM's 3 gathered feature rows: 0, 1, 2 (read-only).
    """

    cols: ClassVar[np.ndarray] = _frozen(np.arange(3))
    dim: ClassVar[int] = 3

    def value(self, robot: RobotModel) -> np.ndarray:
        """c (3,), m, world (the robot's cached array)."""
        return robot.com

    def error(self, robot: RobotModel, target: np.ndarray, out: np.ndarray) -> np.ndarray:
        """e = c* - c into ``out`` (3,), returned (m)."""
        np.subtract(target, robot.com, out=out)
        return out

    def jacobian(self, robot: RobotModel) -> np.ndarray:
        """J_com (3 x nv), the robot's cached array."""
        return robot.com_jacobian

    def drift(self, robot: RobotModel) -> np.ndarray:
        """J_com-dot v (3,), m/s^2."""
        return robot.com_drift


@dataclass(frozen=True, slots=True, eq=False)
class JointFeature:
    """Actuated joint coordinates q_j (rad or m; revolute and prismatic joints: nq = nv, so
    q*_j (-) q_j is a subtraction): J the selection rows (q_j-dot = v_j), drift 0. Its target: the
    joints' (n,) coordinates, in ``joint_idx`` order.

    Build with :meth:`of`. Attributes (read-only arrays):
        joint_idx: the joints' indices among the actuated joints (0..na-1), in task-axis order.
        cols: the task axes' rows among the na gathered joint rows (= ``joint_idx``).
        q_idx, v_idx: the joints' entries of q and v (after the floating base's 7 / 6).
        J: the (n x nv) selection, J[i, v_idx[i]] = 1.
        zero: the (n,) drift, 0.
    """

    joint_idx: np.ndarray
    q_idx: np.ndarray
    v_idx: np.ndarray
    J: np.ndarray
    zero: np.ndarray

    @classmethod
    def of(cls, robot: RobotModel, joint_idx: np.ndarray) -> "JointFeature":
        """The feature of the actuated joints ``joint_idx`` (checked by the caller: distinct, in
        0..na-1) of ``robot``."""
        idx = _frozen(np.array(joint_idx, dtype=np.intp))
        v_idx = robot.nb + idx
        J = np.zeros((idx.size, robot.nv))
        J[np.arange(idx.size), v_idx] = 1.0
        q_off = 7 if robot.floating_base else 0
        return cls(idx, _frozen(q_off + idx), _frozen(v_idx), _frozen(J), _frozen(np.zeros(idx.size)))

    @property
    def cols(self) -> np.ndarray:
        """The task axes' rows among the na gathered joint rows: ``joint_idx``."""
        return self.joint_idx

    @property
    def dim(self) -> int:
        """The number of rows: one per joint."""
        return int(self.joint_idx.size)

    def value(self, robot: RobotModel) -> np.ndarray:
        """q_j (n,), a new array."""
        return robot.q[self.q_idx]

    def error(self, robot: RobotModel, target: np.ndarray, out: np.ndarray) -> np.ndarray:
        """e = q*_j - q_j into ``out`` (n,), returned."""
        np.subtract(target, robot.q[self.q_idx], out=out)
        return out

    def jacobian(self, robot: RobotModel) -> np.ndarray:
        """The selection rows (n x nv)."""
        return self.J

    def drift(self, robot: RobotModel) -> np.ndarray:
        """0 (n,): J is constant."""
        return self.zero


#: a built-in task's feature (None on a user's own Task: it implements the compute_* itself)
Feature = FrameFeature | ComFeature | JointFeature
