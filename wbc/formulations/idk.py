"""Inverse differential kinematics: joint velocities from a stack of tasks (seed 000 §2.5-§2.8).

Variables x = qdot (size nv; for a floating base the base twist in the base frame, then joints).
Each task contributes J qdot = v_ref + K e; joint limits are hard inequalities of a first level
("hard"); the user's levels follow in order. With one level and no inequality the result is the
(weighted, damped) pseudo-inverse solution; with several it is the strictly prioritized one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InfeasibleError, InputError
from ..model.robot import RobotModel
from ..solvers.hqp import HierarchicalQP, HQPResult, LevelRows
from ..stack import Stack
from ..tasks.limits import JointLimits, JointVelocityLimits


def assemble_level(name: str, tasks, constraints, robot: RobotModel, dt: float, level: str,
                   n: int, hard: bool = False) -> LevelRows:
    """Stack the rows of ``tasks`` and ``constraints`` at the velocity or acceleration level."""
    As, bs, ws, eq_names = [], [], [], []
    i = 0
    for t in tasks:
        J, b = t.velocity_rows(robot, dt) if level == "velocity" else t.acceleration_rows(robot, dt)
        if not np.all(np.isfinite(b)):
            raise InputError(f"task {t.name!r} produced a non-finite target (NaN reference?)")
        As.append(J)
        bs.append(b)
        ws.append(t.row_weights())
        eq_names.append((t.name, slice(i, i + b.size)))
        i += b.size
    Cs, los, his, in_names = [], [], [], []
    j = 0
    for c in constraints:
        C, lo, hi = c.velocity_bounds(robot, dt) if level == "velocity" else c.acceleration_bounds(robot, dt)
        Cs.append(C)
        los.append(lo)
        his.append(hi)
        in_names.append((c.name, slice(j, j + lo.size)))
        j += lo.size
    z = np.zeros((0, n))
    e = np.zeros(0)
    return LevelRows(
        name,
        np.vstack(As) if As else z, np.concatenate(bs) if bs else e, np.concatenate(ws) if ws else e,
        np.vstack(Cs) if Cs else z.copy(), np.concatenate(los) if los else e.copy(),
        np.concatenate(his) if his else e.copy(), eq_names, in_names, hard,
    )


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
    ``damping``: damped least squares lambda per level (seed 000 §2.5), robust at singularities.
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
