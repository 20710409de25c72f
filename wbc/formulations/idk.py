"""Inverse differential kinematics: joint velocities from a stack of tasks (docs/theory.md §3.1-§3.5).

Variables x = qdot (size nv; for a floating base the base twist in the base frame, then joints).
Each task contributes J qdot = v_ref + K e; joint limits are hard inequalities of a first level
("hard"); the user's levels follow in order. With one level and no inequality the result is the
(weighted, damped) pseudo-inverse solution; with several it is the strictly prioritized one.
"""

from __future__ import annotations

import math
import numpy as np

from ..certificate import Certificate, KinematicsCertifier
from ..errors import InfeasibleError, InputError
from ..model.robot import RobotModel
from ..plan import LevelSpec, Plan
from ..solvers.hqp import LevelRows
from ..stack import Stack
from ..tasks.limits import JointLimits, JointVelocityLimits
from .base import Formulation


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


class IKSolver(Formulation):
    """Velocity-level whole-body IK: qdot from a stack (one plan, one solver call per tick).

    ``limits``: joint position limits (through dt) and velocity limits as a hard first level.
    ``damping``: the tie-break ``damping^2 ||qdot||^2`` below every level (the minimum-norm qdot
    among the optimal ones). With strict levels it never changes a level's value (to ~1e-8 relative,
    tests/test_lexicographic.py); with one user level it is a term of that level's QP (a bias of
    order damping^2 / sigma_min^2 on it, sigma_min its smallest singular value). What it does not
    do is trade task accuracy for smaller velocities near a singularity (the per-level damped least
    squares of docs/theory.md §3.3): near a singularity the joint velocity limits bound qdot instead.
    """

    level_kind = "velocity"

    def __init__(self, robot: RobotModel, stack: Stack, *, backend: str = "daqp", damping: float = 1e-6,
                 limits: bool = True, dt: float = 1e-3, **solver_kw):
        super().__init__(robot, stack, backend=backend, dt=dt, regularization=float(damping), **solver_kw)
        self.hard = [JointLimits(robot), JointVelocityLimits(robot)] if limits else []

    def level_specs(self) -> list[LevelSpec]:
        out = [LevelSpec("hard", hard=True, constraints=list(self.hard))] if self.hard else []
        for lv in self.stack.levels:
            out.append(LevelSpec(lv.name, tasks=list(lv.tasks), constraints=list(lv.constraints)))
        return out

    def make_certifier(self, plan: Plan) -> KinematicsCertifier:
        """The joint-limit and velocity-limit margins of q + qdot dt (wbc/certificate.py)."""
        return KinematicsCertifier(self.robot, self.hard, atol=self.solver.hard_tol)

    def certify(self, plan: Plan, x: np.ndarray, values: dict[str, np.ndarray], dt: float) -> Certificate:
        return self._certifier(plan).certify(x, dt)

    def values(self, x: np.ndarray) -> dict[str, np.ndarray]:
        return {"qdot": x}


def solve_ik(robot: RobotModel, tasks: Stack | list | None, dt: float, *, backend: str | None = None,
             damping: float | None = None, limits: bool | None = None, solver: IKSolver | None = None) -> np.ndarray:
    """One IDK step for users coming from Pink / mink: qdot for the updated ``robot``.

    Args:
        robot: the robot, after ``robot.update(q, v)``.
        tasks: a :class:`Stack`, a list of tasks (one weighted level) or a list of lists of tasks
            (strict levels, highest first). With ``solver``: None, or that solver's own stack
            (``solver.stack``, or the same tasks in the same levels).
        dt: the step (s); a task's ``gain`` (1/s) removes the fraction ``gain * dt`` of its error
            per step (docs/coming_from.md).
        backend: the QP back end of the :class:`IKSolver` built for this call (default "daqp");
            not with ``solver``, which has its own (so have ``damping`` and ``limits``).
        damping: its tie-break (default 1e-6).
        limits: its joint limits at the hard level (default True).
        solver: an :class:`IKSolver` kept by a control loop: its plan is compiled once, so
            ``solve_ik(robot, None, dt, solver=ik)`` (or ``ik.solve(dt).qdot``) builds no stack
            and compiles nothing per call (the allocation-free path).

    Returns:
        qdot (nv).

    Raises:
        InfeasibleError: the hard constraints cannot be met (naming the culprit).
        InputError: ``tasks`` is not a stack or list of tasks; or ``solver`` is given with other
            tasks than its own, another robot, or its own ``backend`` / ``damping`` / ``limits``
            (the solver would silently ignore them).
    """
    if solver is None:
        if isinstance(tasks, Stack):
            stack = tasks
        elif isinstance(tasks, (list, tuple)) and tasks and all(isinstance(t, (list, tuple)) for t in tasks):
            stack = Stack([list(t) for t in tasks])
        elif isinstance(tasks, (list, tuple)):
            stack = Stack([list(tasks)])
        else:
            raise InputError("solve_ik takes a Stack, a list of tasks or a list of levels (lists of tasks)")
        solver = IKSolver(robot, stack, backend="daqp" if backend is None else backend,
                          damping=1e-6 if damping is None else damping, limits=True if limits is None else limits)
    else:
        _check_kept_solver(robot, tasks, solver, backend=backend, damping=damping, limits=limits)
    res = solver.solve(dt)
    if res.status in ("infeasible", "failed"):
        raise InfeasibleError(res.culprit() or res.message)
    return res.qdot


def _check_kept_solver(robot: RobotModel, tasks, solver: IKSolver, **options) -> None:
    """InputError unless ``solver`` solves what solve_ik was asked: ``tasks`` None or its own stack
    (the same task objects, level by level), the same robot, no options of its own."""
    if not isinstance(solver, IKSolver):
        raise InputError(f"solve_ik: solver must be a wbc.formulations.idk.IKSolver, got {type(solver).__name__}")
    if solver.robot is not robot:
        raise InputError(f"solve_ik: the solver was built for robot {solver.robot.name!r}, not this "
                         f"robot {robot.name!r}")
    given = [k for k, v in options.items() if v is not None]
    if given:
        raise InputError(f"solve_ik: {', '.join(given)} given with solver=: the solver has its own; "
                         "set them on IKSolver(...) instead")
    if tasks is None or tasks is solver.stack:
        return
    own = [[id(t) for t in lv.tasks] for lv in solver.stack.levels]
    if isinstance(tasks, Stack):
        asked = [[id(t) for t in lv.tasks] for lv in tasks.levels]
    elif isinstance(tasks, (list, tuple)) and tasks and all(isinstance(t, (list, tuple)) for t in tasks):
        asked = [[id(t) for t in lv] for lv in tasks]
    elif isinstance(tasks, (list, tuple)):
        asked = [[id(t) for t in tasks]]
    else:
        raise InputError("solve_ik takes a Stack, a list of tasks or a list of levels (lists of tasks)")
    if asked != own:
        mine = [[t.name for t in lv.tasks] for lv in solver.stack.levels]
        raise InputError(f"solve_ik: solver= solves its own stack {mine}, not the tasks given; pass "
                         "tasks=None (or solver.stack) to step the kept solver, or leave solver out to "
                         "solve these tasks")
