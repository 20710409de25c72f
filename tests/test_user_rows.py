"""A user's own Task or Constraint is checked where its rows enter the plan (issue 19, item 5).

When its plan is compiled, a user task's error (full_dim,), Jacobian (full_dim x nv) and, at the
acceleration level, drift (full_dim,) are compared with its declared size and the robot's nv, and so
are a constraint's C (k x nv), l and u (k,); every tick the fill compares the shapes of the rows it
copies. A wrong shape is an InputError naming the task, the method, the expected and the received
shapes: never a "solved" answer with a wrong q-dot (on main a6e6e06 a Jacobian one column short was
accepted, its last column read as zero), never a bare numpy broadcast error.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import wbc
from wbc.errors import InputError
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import PostureTask
from wbc.tasks.base import Constraint, Task


@pytest.fixture(scope="module")
def ur5():
    r = wbc.load_robot("ur5")
    r.update(r.q0, np.zeros(r.nv))
    return r


class JointSum(Task):
    """sum(q) -> target: e = target - sum(q), J = [1 ... 1] (``cols`` columns), drift 0 (``drift`` rows)."""

    def __init__(self, cols: int, error_rows: int = 1, drift_rows: int = 1, target: float = 0.3):
        super().__init__("joint_sum", 1, gain=1.0, kp=5.0, kd=1.0)
        self.cols, self.error_rows, self.drift_rows, self.target = cols, error_rows, drift_rows, target

    def compute_error(self, r):
        return np.full(self.error_rows, self.target - r.q.sum())

    def compute_jacobian(self, r):
        return np.ones((1, self.cols))

    def compute_drift(self, r):
        return np.zeros(self.drift_rows)


class Box(Constraint):
    """|q-dot_0| <= 1 (one row), with ``cols`` columns in C and ``u_rows`` upper bounds."""

    def __init__(self, cols: int, u_rows: int = 1, as_list: bool = False):
        super().__init__("box")
        self.cols, self.u_rows, self.as_list = cols, u_rows, as_list

    def _rows(self):
        C = np.zeros((1, self.cols))
        C[0, 0] = 1.0
        u = np.ones(self.u_rows)
        return (C.tolist() if self.as_list else C), -np.ones(1), u

    def velocity_bounds(self, robot, dt):
        return self._rows()

    def acceleration_bounds(self, robot, dt):
        return self._rows()


def _ik(robot, task=None, constraints=()):
    """IDK with the user's items on level 0 (constraints mixed into a list: Stack sorts them) and a
    posture below."""
    top = ([task] if task is not None else []) + list(constraints)
    return IKSolver(robot, Stack([top, [PostureTask(robot, gain=1.0)]]), limits=False, dt=1e-2)


def test_correct_user_task_is_met(ur5):
    """The well-formed task: its one row met exactly, d/dt sum(q) = K e (a hand derivation)."""
    res = _ik(ur5, JointSum(ur5.nv)).solve(1e-2)
    assert res.status == "solved"
    want = 0.3 - ur5.q0.sum()  # gain 1: sum(q-dot) = e
    assert abs(res.qdot.sum() - want) < 1e-8 * max(1.0, abs(want))  # measured 1.3e-9 relative (damping 1e-6)


def test_jacobian_one_column_short_is_named_at_compile(ur5):
    nv = ur5.nv
    with pytest.raises(InputError, match=re.escape(f"task 'joint_sum': compute_jacobian() returned the Jacobian J "
                                                   f"of shape (1, {nv - 1}), expected shape (1, {nv})")):
        _ik(ur5, JointSum(nv - 1)).solve(1e-2)


def test_error_of_the_wrong_size_is_named(ur5):
    with pytest.raises(InputError, match=r"task 'joint_sum': compute_error\(\) returned the error e of shape "
                                         r"\(2,\), expected shape \(1,\)"):
        _ik(ur5, JointSum(ur5.nv, error_rows=2)).solve(1e-2)


def test_drift_of_the_wrong_size_is_named_at_the_acceleration_level(ur5):
    task = JointSum(ur5.nv, drift_rows=3)
    with pytest.raises(InputError, match=r"task 'joint_sum': compute_drift\(\) returned the drift J-dot v of "
                                         r"shape \(3,\), expected shape \(1,\)"):
        InverseDynamics(ur5, Stack([[task]]), []).solve()
    assert _ik(ur5, task).solve(1e-2).status == "solved"  # the velocity level reads no drift


def test_shape_changed_after_compile_is_named_per_tick(ur5):
    """The fill's per-tick compare: the task's rows changed shape after its plan was compiled."""
    task = JointSum(ur5.nv)
    ik = _ik(ur5, task)
    assert ik.solve(1e-2).status == "solved"
    task.cols = ur5.nv + 1
    with pytest.raises(InputError, match=re.escape(f"task 'joint_sum': velocity_rows() returned J of shape "
                                                   f"(1, {ur5.nv + 1}), expected shape (1, {ur5.nv})")):
        ik.solve(1e-2)


def test_constraint_shapes_are_named(ur5):
    nv = ur5.nv
    with pytest.raises(InputError, match=re.escape(f"constraint 'box': velocity_bounds() returned C of shape "
                                                   f"(1, {nv - 1}), expected shape (1, {nv})")):
        _ik(ur5, constraints=[Box(nv - 1)]).solve(1e-2)
    with pytest.raises(InputError, match=re.escape("constraint 'box': velocity_bounds() returned the upper "
                                                   "bound u of shape (2,), expected shape (1,)")):
        _ik(ur5, constraints=[Box(nv, u_rows=2)]).solve(1e-2)
    with pytest.raises(InputError, match=re.escape("constraint 'box': velocity_bounds() returned C of a list, "
                                                   "not an array")):
        _ik(ur5, constraints=[Box(nv, as_list=True)]).solve(1e-2)


def test_well_formed_constraint_holds(ur5):
    """The box on level 0, a posture below pulling q-dot_0 to 100 rad/s: q-dot_0 stays at the bound."""
    post = PostureTask(ur5, gain=100.0)
    post.set_target(ur5.joint_positions(ur5.q0) + 1.0)  # asks q-dot = 100 rad/s on every joint
    res = IKSolver(ur5, Stack([[Box(ur5.nv)], [post]]), limits=False, dt=1e-2).solve(1e-2)
    assert res.status == "solved"
    # at the bound, to DAQP's tolerance on a soft level's inequality: the box is level 1 of the
    # hierarchy, whose values are exact to ~1e-8 relative (tests/test_lexicographic.py; measured
    # 1 - 9.5e-9 with the Python fill, 1 + 3.6e-9 with the kernel's; 1 - 2.7e-15 with the cascade)
    assert abs(res.qdot[0] - 1.0) <= 1e-7
    assert np.abs(res.qdot[1:] - 100.0).max() < 1e-7  # the other joints as the posture asks (measured 7.8e-9)
