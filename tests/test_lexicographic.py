"""Strict levels are exact: each level's value is the lexicographic optimum's (issue 21, item 2).

The value of a level is the sum of its squared residuals (its weighted equality rows' residuals and
its inequality rows' distances to their bounds). The reference here is an exact lexicographic solve
written independently of wbc's solvers: each level solved by quadprog (Goldfarb-Idnani, an exact
active-set method) in the SVD nullspace of the equality rows above, with the inequalities above held
in their optimal bounds ``[min(lo, C x*), max(hi, C x*)]`` (exactly the optimal set: the level's
objective is strictly convex in (A x, slack)), and proximal-point iterations on the directions its
objective leaves free (quadprog needs a definite Hessian; the iterations remove their bias). The
tolerance of the issue: 1e-6 relative + 1e-8 absolute on every level.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import quadprog

import wbc
from wbc.formulations.idk import IKSolver
from wbc.solvers.qp import PlanSolver
from wbc.stack import Stack
from wbc.tasks import FramePositionTask

REL, ABS = 1e-6, 1e-8  # the tolerance on a level's value


# ----------------------------------------------------------------------------- the reference
def _qp(Hd, g, C, lo, hi):
    """min 1/2 y^T diag(Hd) y + g^T y s.t. lo <= C y <= hi (infinite bounds dropped), by quadprog."""
    up, dn = np.isfinite(hi), np.isfinite(lo)
    Cm = np.vstack([-C[up], C[dn]])
    if Cm.shape[0] == 0:
        return -g / Hd
    return quadprog.solve_qp(np.diag(Hd), -g, Cm.T.copy(), np.concatenate([-hi[up], lo[dn]]), 0)[0]


def lexicographic(levels, n, rtol=1e-10, delta=1e-8, band=1e-11):
    """The lexicographic optimum of [(A, b, C, lo, hi)] (level 0 first): min ||A x - b||^2 + ||w||^2,
    lo <= C x - w <= hi, over the optimal set of the levels above (see the module docstring).
    ``band``: the held inequalities are widened by it (absolute) about the current point, so that
    quadprog's rounding (~1e-12) does not make them inconsistent."""
    x, Z = np.zeros(n), np.eye(n)
    Ch, loh, hih = np.zeros((0, n)), np.zeros(0), np.zeros(0)
    for A, b, C, lo, hi in levels:
        r, p = Z.shape[1], C.shape[0]
        if r == 0:
            break
        U, s, Vt = np.linalg.svd(A @ Z) if A.shape[0] else (np.zeros((0, 0)), np.zeros(0), np.eye(r))
        rk = int(np.sum(s > rtol * max(1.0, s[0]))) if s.size else 0
        B = Vt.T.copy()
        B[:, :rk] /= s[:rk]  # z = B (u, c): u = S_r V_r^T z, c its nullspace part
        t = U[:, :rk].T @ (b - A @ x)  # ||A (x + Z z) - b||^2 = ||u - t||^2 + const
        Cq = np.hstack([np.vstack([Ch, C]) @ Z @ B, np.vstack([np.zeros((Ch.shape[0], p)), -np.eye(p)])])
        lq = np.concatenate([np.minimum(loh - Ch @ x, -band), lo - C @ x])
        hq = np.concatenate([np.maximum(hih - Ch @ x, band), hi - C @ x])
        Hd = np.ones(r + p)
        Hd[rk:r] = delta
        y = np.zeros(r + p)
        for _ in range(60):  # proximal point on c: min ||u - t||^2 + ||w||^2 + delta ||c - c_prev||^2
            y_new = _qp(Hd, np.concatenate([-t, -delta * y[rk:r], np.zeros(p)]), Cq, lq, hq)
            done = np.max(np.abs(y_new - y)) < 1e-13 * (1 + np.max(np.abs(y)))
            y = y_new
            if done or rk == r:
                break
        x = x + Z @ (B @ y[:r])
        Z = Z @ Vt[rk:].T
        if p:
            v = C @ x
            Ch, loh, hih = np.vstack([Ch, C]), np.concatenate([loh, np.minimum(lo, v)]), np.concatenate([hih, np.maximum(hi, v)])
    return x


def values(levels, x):
    """Each level's value at x: ||A x - b||^2 + dist(C x, [lo, hi])^2."""
    out = []
    for A, b, C, lo, hi in levels:
        e, c = A @ x - b, C @ x
        d = np.maximum(lo - c, 0.0) + np.maximum(c - hi, 0.0)
        out.append(float(e @ e + d @ d))
    return np.array(out)


def level_error(v, v_ref):
    """The largest level error in units of the issue's tolerance (<= 1: within it)."""
    return float(np.max(np.abs(v - v_ref) / (REL * np.abs(v_ref) + ABS)))


def random_stack(rng, n=8, spec=((2, 3), (3, 2), (2, 3), (4, 2))):
    """[(A, b, C, lo, hi)]: a hard level met by a point x0, then soft levels of (equality rows,
    inequality rows) with row scales 0.2-3, targets off x0 and bounds that x0 may miss (one in five
    rows one-sided): conflicting levels, active and violated inequalities at every level."""
    x0 = rng.standard_normal(n)
    levels = []
    for k, (me, p) in enumerate(spec):
        A = rng.standard_normal((me, n)) * rng.uniform(0.2, 3, (me, 1))
        b = A @ x0 + (0 if k == 0 else rng.standard_normal(me))
        C = rng.standard_normal((p, n)) * rng.uniform(0.2, 3, (p, 1))
        c = C @ x0
        lo = c - rng.uniform(-0.5, 1.0, p)
        hi = lo + rng.uniform(0.0, 1.0, p)
        if k == 0:
            lo, hi = np.minimum(lo, c - 0.1), np.maximum(hi, c + 0.1)
        lo[rng.random(p) < 0.2] = -np.inf
        levels.append((A, b, C, lo, hi))
    return levels


class RowsPlan:
    """The row buffers of a compiled plan (wbc/plan.py: G, lo, hi, sense, the level layout) for a
    stack of (A, b, C, lo, hi) levels, level 0 hard: what PlanSolver reads of a plan."""

    def __init__(self, levels, n):
        G, lo, hi, sense, start, neq = [], [], [], [], [0], []
        for A, b, C, l, h in levels:
            G += [A, C]
            lo += [b, np.maximum(l, -1e20)]
            hi += [b, np.minimum(h, 1e20)]
            sense += [np.full(A.shape[0], 5, np.int32), np.zeros(C.shape[0], np.int32)]
            start.append(start[-1] + A.shape[0] + C.shape[0])
            neq.append(A.shape[0])
        self.G, self.lo, self.hi, self.sense = np.vstack(G), np.concatenate(lo), np.concatenate(hi), np.concatenate(sense)
        self.n = n
        self.level_start, self.level_neq = np.array(start, dtype=np.intp), np.array(neq, dtype=np.intp)
        self.level_hard = np.array([True] + [False] * (len(levels) - 1))
        self.level_names = ["hard"] + [f"level{k}" for k in range(1, len(levels))]
        self.groups = []
        self.tiebreak = np.zeros(n)

    @property
    def n_levels(self) -> int:
        return len(self.level_names)

    def level_rows(self, k):
        s, e = int(self.level_start[k]), int(self.level_start[k + 1])
        return slice(s, s + int(self.level_neq[k])), slice(s + int(self.level_neq[k]), e)


def test_reference_is_optimal_on_a_case_by_hand():
    """The reference on a stack solved by hand: x in R^2, hard x_0 + x_1 <= 1; level 1: x_0 = 2 (so
    x_0 = 2, x_1 <= -1); level 2: x_1 = 0 and x_1 >= 0.5 (inequality): x_1 = -1, value 1 + 1.5^2."""
    e = np.zeros((0, 2))
    levels = [(e, np.zeros(0), np.array([[1.0, 1.0]]), np.array([-np.inf]), np.array([1.0])),
              (np.array([[1.0, 0.0]]), np.array([2.0]), e, np.zeros(0), np.zeros(0)),
              (np.array([[0.0, 1.0]]), np.array([0.0]), np.array([[0.0, 1.0]]), np.array([0.5]), np.array([np.inf]))]
    x = lexicographic(levels, 2)
    assert np.abs(x - [2.0, -1.0]).max() < 1e-9  # measured 2e-11 (the held band, 1e-11)
    assert abs(values(levels, x)[2] - 3.25) < 1e-9


# ----------------------------------------------------------------------------- the plan's solver
@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_strict_levels_equal_the_lexicographic_optimum(backend):
    """PlanSolver's strict levels on 60 random stacks with inequalities at every level: every level's
    value within the issue's tolerance of the reference's. Measured, in units of that tolerance:
    DAQP's hierarchy 0.015, ProxSuite's exact cascade 0.0067; 0.2 asserted (on main: DAQP "degraded"
    on one stack, its hold band; ProxSuite 4.6)."""
    rng = np.random.default_rng(1)
    solver = PlanSolver(backend)
    worst = 0.0
    for _ in range(60):
        levels = random_stack(rng)
        x, status, msg, _, _ = solver.solve(RowsPlan(levels, 8))
        assert status == "solved", msg
        worst = max(worst, level_error(values(levels, x)[1:], values(levels, lexicographic(levels, 8))[1:]))
    assert worst <= 0.2, worst


@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_damping_acts_below_every_level(backend):
    """A large tie-break (regularization 0.1: eps^2 = 1e-2 against rows of scale 0.2-3) leaves every
    level at its optimum, and picks the minimum-norm point of the optimal set: x is the reference's
    with one more level ``x = 0`` (measured: values 0.023 of the tolerance under DAQP, 0.041 under
    ProxSuite, 0.4 asserted; x within 5.2e-9 and 9.1e-9 of the reference's relative to |x|, 1e-7
    asserted). On main the damping sat inside every level: level values off by 2.9e7 times the
    tolerance."""
    rng = np.random.default_rng(5)
    solver = PlanSolver(backend, regularization=0.1)
    worst, dx = 0.0, 0.0
    for _ in range(30):
        levels = random_stack(rng, n=8, spec=((2, 2), (2, 2), (2, 2)))  # 2 free directions left
        x, status, msg, _, _ = solver.solve(RowsPlan(levels, 8))
        assert status == "solved", msg
        x_ref = lexicographic(levels + [(np.eye(8), np.zeros(8), np.zeros((0, 8)), np.zeros(0), np.zeros(0))], 8)
        worst = max(worst, level_error(values(levels, x)[1:], values(levels, x_ref)[1:]))
        dx = max(dx, float(np.abs(x - x_ref).max() / (1.0 + np.abs(x_ref).max())))
    assert worst <= 0.4, worst
    assert dx <= 1e-7, dx


@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_appending_a_level_keeps_the_levels_above(backend):
    """Appending a lower level never changes a higher level's value: the values of the levels of a
    3-level stack are those of the same stack with a 4th level below (measured at most 5.5e-4 of the
    tolerance under DAQP, 0.05 asserted; under ProxSuite 4.4e-3 alone and 0.066 in a run of eleven
    test files, whose results vary with the heap layout (wbc/solvers/qp.py, _cascade), 0.5 asserted.
    On main 0.24 and 0.41: the hold band and the proximal term of the cascade)."""
    rng = np.random.default_rng(9)
    worst = 0.0
    for _ in range(30):
        levels = random_stack(rng)
        x3, s3, _, _, _ = PlanSolver(backend).solve(RowsPlan(levels[:3], 8))
        x4, s4, _, _, _ = PlanSolver(backend).solve(RowsPlan(levels, 8))
        assert s3 == s4 == "solved"
        worst = max(worst, level_error(values(levels[:3], x4)[1:], values(levels[:3], x3)[1:]))
    assert worst <= {"daqp": 0.05, "proxsuite": 0.5}[backend], worst


# ----------------------------------------------------------------------------- IK on panda
def _position_rows(robot, q, task):
    """sqrt(w) (J, K (p* - p)) of a FramePositionTask at q, from Pinocchio (docs/theory.md §3.4)."""
    model = robot.model
    data = model.createData()
    J = pin.computeFrameJacobian(model, data, q, task.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    p = data.oMf[task.frame_id].translation
    sw = np.sqrt(task.weight)
    return sw[:, None] * J, sw * (task.gain * (task.target - p))


@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_panda_levels_exact_with_default_damping(backend):
    """IK on panda with the default damping (1e-6) and three position tasks in strict levels: each
    level's value is the lexicographic optimum of the tasks' rows built from Pinocchio here, whether
    the stack has 2 or 3 levels (so appending the third changes neither of the first two).
    Measured at most 4e-5 of the tolerance under DAQP, 0.014 under ProxSuite; 0.2 asserted (on
    main 0.56 and 0.63: the damping and the proximal term inside every level)."""
    robot = wbc.load_robot("panda")
    rng = np.random.default_rng(4)
    frames = ["panda_hand_tcp", "panda_link4", "panda_link6"]
    worst = 0.0
    for _ in range(8):
        q = rng.uniform(robot.model.lowerPositionLimit, robot.model.upperPositionLimit)
        robot.update(q, np.zeros(robot.nv))
        tasks = []
        for f in frames:
            t = FramePositionTask(f, robot, gain=float(rng.uniform(0.5, 5)), weight=rng.uniform(0.1, 3.0, 3))
            t.set_target(robot.frame_position(f) + 0.3 * rng.standard_normal(3))
            tasks.append(t)
        rows = [_position_rows(robot, q, t) for t in tasks]
        e = np.zeros((0, robot.nv))
        ref_levels = [(e, np.zeros(0), e, np.zeros(0), np.zeros(0))] + [(A, b, e, np.zeros(0), np.zeros(0)) for A, b in rows]
        v_ref = values(ref_levels, lexicographic(ref_levels, robot.nv))
        for n_levels in (2, 3):
            res = IKSolver(robot, Stack([[t] for t in tasks[:n_levels]]), backend=backend, limits=False).solve(1e-2)
            assert res.status == "solved", res.message
            v = values(ref_levels[:n_levels + 1], res.qdot)
            worst = max(worst, level_error(v[1:], v_ref[1:n_levels + 1]))
    assert worst <= 0.2, worst


# ----------------------------------------------------------------------------- the reference solver
@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_hierarchical_qp_equals_the_lexicographic_optimum(backend):
    """wbc's reference HierarchicalQP (nested nullspaces) on the same kind of random stacks: every
    level within the tolerance on the stacks it solves (measured 0.0056 of it with either back end,
    0.06 asserted; one stack of 60 "degraded" with both, a level no back end solved). On main under
    ProxSuite 25 of 60 stacks were past it (worst 405 times: its reduced QPs at eps_abs 1e-9)."""
    from wbc.solvers.hqp import HierarchicalQP, LevelRows

    rng = np.random.default_rng(11)
    solver = HierarchicalQP(backend)
    worst, solved = 0.0, 0
    for _ in range(60):
        levels = random_stack(rng)
        rows = [LevelRows(f"level{k}", A, b, np.ones(A.shape[0]), C, np.maximum(lo, -1e20), np.minimum(hi, 1e20),
                          hard=k == 0) for k, (A, b, C, lo, hi) in enumerate(levels)]
        res = solver.solve(rows, 8)
        if res.status != "solved":
            continue
        solved += 1
        worst = max(worst, level_error(values(levels, res.x)[1:], values(levels, lexicographic(levels, 8))[1:]))
    assert solved >= 55 and worst <= 0.06, (solved, worst)
