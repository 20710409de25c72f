"""Inverse differential kinematics: joint velocities from a stack of tasks (docs/theory.md §3.1-§3.5).

Variables x = qdot (size nv; for a floating base the base twist in the base frame, then joints).
Each task contributes J qdot = v_ref + K e; joint limits are hard inequalities of a first level
("hard"); the user's levels follow in order. With one level and no inequality the result is the
(weighted, damped) pseudo-inverse solution; with several it is the strictly prioritized one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InfeasibleError, InputError
from ..model.robot import RobotModel
from ..solvers.hqp import HierarchicalQP, HQPResult, LevelRows
from ..stack import Stack
from ..tasks.limits import JointLimits, JointVelocityLimits


def _task_rows(tasks, robot: RobotModel, dt: float, level: str):
    """[(J, b, w)] of ``tasks`` at the velocity or acceleration level and the total row count."""
    rows = []
    m = 0
    vel = level == "velocity"
    for t in tasks:
        J, b = t.velocity_rows(robot, dt) if vel else t.acceleration_rows(robot, dt)
        rows.append((J, b, t.row_weights()))
        m += b.shape[0]
    return rows, m


def _check_targets(tasks, rows) -> None:
    for t, (_, b, _) in zip(tasks, rows):
        if not np.all(np.isfinite(b)):
            raise InputError(f"task {t.name!r} produced a non-finite target (NaN reference?)")


def assemble_level(name: str, tasks, constraints, robot: RobotModel, dt: float, level: str,
                   n: int, hard: bool = False, *, extra=None) -> LevelRows:
    """Stack the rows of ``tasks`` and ``constraints`` at the velocity or acceleration level.

    The task rows fill the first ``J.shape[1]`` (nv) columns of the level's ``n`` columns (the
    rest, e.g. contact forces, stay zero). ``extra``: optional ``(name, A, b, w)`` rows over all ``n``
    columns appended after the tasks (the inverse dynamics' force regularisation).
    """
    rows, m = _task_rows(tasks, robot, dt, level)
    m_all = m + (extra[2].shape[0] if extra is not None else 0)
    A = np.zeros((m_all, n))
    b = np.empty(m_all)
    w = np.empty(m_all)
    eq_names = []
    i = 0
    for t, (J, bt, wt) in zip(tasks, rows):
        d = bt.shape[0]
        A[i:i + d, :J.shape[1]] = J
        b[i:i + d] = bt
        w[i:i + d] = wt
        eq_names.append((t.name, slice(i, i + d)))
        i += d
    if m and not math.isfinite(float(b[:m].sum())):
        _check_targets(tasks, rows)
    if extra is not None:
        ename, EA, eb, ew = extra
        A[m:] = EA
        b[m:] = eb
        w[m:] = ew
        eq_names.append((ename, slice(m, m_all)))
    if constraints:
        cs = []
        p = 0
        vel = level == "velocity"
        for c in constraints:
            C, lo, hi = c.velocity_bounds(robot, dt) if vel else c.acceleration_bounds(robot, dt)
            cs.append((C, lo, hi))
            p += lo.shape[0]
        Cm = np.zeros((p, n))
        lo_all = np.empty(p)
        hi_all = np.empty(p)
        in_names = []
        j = 0
        for c, (C, lo, hi) in zip(constraints, cs):
            d = lo.shape[0]
            Cm[j:j + d, :C.shape[1]] = C
            lo_all[j:j + d] = lo
            hi_all[j:j + d] = hi
            in_names.append((c.name, slice(j, j + d)))
            j += d
    else:
        Cm, lo_all, hi_all, in_names = np.zeros((0, n)), np.zeros(0), np.zeros(0), []
    return LevelRows(name, A, b, w, Cm, lo_all, hi_all, eq_names, in_names, hard)


@dataclass
class IKResult:
    qdot: np.ndarray
    hqp: HQPResult

    @property
    def ok(self) -> bool:
        return self.hqp.ok


class IKSolver:
    """Velocity-level whole-body IK with a persistent hierarchical solver.

    ``limits``: add joint position limits (through dt) and velocity limits as hard constraints.
    ``damping``: damped least squares lambda per level (docs/theory.md §3.1), robust at singularities.
    """

    def __init__(self, robot: RobotModel, stack: Stack, *, backend: str = "daqp",
                 damping: float = 1e-3, limits: bool = True, closed_form: bool = True):
        self.robot = robot
        self.stack = stack
        self.hard = [JointLimits(robot), JointVelocityLimits(robot)] if limits else []
        self.solver = HierarchicalQP(backend, damping=damping, closed_form=closed_form)

    def levels(self, dt: float) -> list[LevelRows]:
        n = self.robot.nv
        out = []
        if self.hard:
            out.append(assemble_level("hard", [], self.hard, self.robot, dt, "velocity", n, hard=True))
        for lv in self.stack.levels:
            out.append(assemble_level(lv.name, lv.tasks, lv.constraints, self.robot, dt, "velocity", n))
        return out

    def solve(self, dt: float) -> IKResult:
        if not dt > 0:
            raise InputError(f"dt must be positive, got {dt}")
        res = self.solver.solve(self.levels(dt), self.robot.nv)
        return IKResult(res.x, res)


def solve_ik(robot: RobotModel, stack: Stack, dt: float, *, backend: str = "daqp",
             damping: float = 1e-3, limits: bool = True, solver: IKSolver | None = None) -> np.ndarray:
    """One IDK step: qdot for the updated ``robot`` (call ``robot.update(q, v)`` first).

    Raises :class:`InfeasibleError` naming the culprit if the hard constraints cannot be met.
    For a control loop, keep an :class:`IKSolver` (warm starts, no rebuild) and pass it.
    """
    s = solver or IKSolver(robot, stack, backend=backend, damping=damping, limits=limits)
    res = s.solve(dt)
    if res.hqp.status == "infeasible":
        raise InfeasibleError(res.hqp.culprit())
    if res.hqp.status == "failed":
        raise InfeasibleError(f"the QP back end failed: {res.hqp.culprit()}")
    return res.qdot
