"""The hierarchical QP (wbc/solvers/hqp.py): strict priority, optimality of every level against an
independent x-space formulation, agreement with the closed-form formulas (docs/theory.md §3.1-§3.2, §6),
inequalities, infeasibility reporting, input errors, diagnostics and solver persistence."""

from __future__ import annotations

import zlib

import numpy as np
import pinocchio as pin
import daqp
import pytest

import wbc
from wbc.errors import InfeasibleError, InputError
from wbc.formulations.idk import IKSolver, assemble_level, solve_ik
from wbc.solvers import closed_form as cf
from wbc.solution import LevelReport, Solution, worst_group
from wbc.solvers.hqp import HierarchicalQP, LevelRows
from wbc.stack import Stack
from wbc.tasks import (
    ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, JointLimits, JointVelocityLimits,
    MomentumTask, PostureTask, RelativeFrameTask,
)
from wbc.tasks.base import Constraint


def _seed(*parts):
    return zlib.crc32(repr(parts).encode())


ROBOTS = ("ur5", "panda", "solo12")
TOL = 1e-8


@pytest.fixture(scope="module")
def robots():
    return {name: wbc.load_robot(name) for name in ROBOTS}


# ------------------------------------------------------------------------------ random stacks
def _random_pose(rng, T: pin.SE3, scale=0.2) -> pin.SE3:
    return T * pin.exp6(pin.Motion(scale * rng.standard_normal(6)))


def _task_pool(robot, rng):
    """Real tasks with random targets, gains and masks at the robot's current state."""
    frames = [f for f in robot.frame_names[2:]]
    ee = robot.profile.end_effector if robot.profile and robot.profile.end_effector else None
    feet = list(robot.profile.feet) if robot.profile and robot.profile.feet else []
    pick = lambda: str(rng.choice(frames))  # noqa: E731
    pool = []
    f = ee or feet[0]
    t = FramePoseTask(f, robot, gain=rng.uniform(0.5, 5))
    t.set_target(_random_pose(rng, robot.frame_placement(f)), velocity=rng.standard_normal(6))
    pool.append(t)
    t = FramePositionTask(pick(), robot, gain=rng.uniform(0.5, 5), mask=rng.random(3) < 0.8)
    t.set_target(robot.frame_position(t.frame_id) + 0.1 * rng.standard_normal(3))
    pool.append(t)
    t = FrameOrientationTask(pick(), robot, gain=rng.uniform(0.5, 5))
    t.set_target(_random_pose(rng, robot.frame_placement(t.frame_id)).rotation)
    pool.append(t)
    t = ComTask(robot, gain=2.0, target=robot.com + 0.05 * rng.standard_normal(3))
    pool.append(t)
    joints = list(rng.choice(robot.joint_names, size=max(1, robot.na // 2), replace=False))
    t = PostureTask(robot, joints=joints, gain=1.0,
                    target=robot.joint_positions(robot.q)[[robot.joint_index(j) for j in joints]]
                    + 0.3 * rng.standard_normal(len(joints)))
    pool.append(t)
    t = MomentumTask(robot, mask=rng.random(6) < 0.7)
    t.set_target(0.1 * rng.standard_normal(6))
    pool.append(t)
    if len(feet) >= 2:
        pool.append(RelativeFrameTask(feet[0], feet[1], robot, gain=1.0))
    for i, t in enumerate(pool):
        t.name = f"{t.name}#{rng.integers(1 << 30)}"
        t.weight = rng.uniform(0.5, 2.0, t.full_dim)
    return pool


class _BoxRows(Constraint):
    """Random inequality rows l <= C x <= u around a point (velocity level)."""

    def __init__(self, name, C, lo, hi):
        super().__init__(name)
        self.C, self.lo, self.hi = C, lo, hi

    def velocity_bounds(self, robot, dt):
        return self.C, self.lo, self.hi

    def acceleration_bounds(self, robot, dt):
        return self.C, self.lo, self.hi


def _random_rows(rng, n, name):
    m = int(rng.integers(1, max(2, n // 2) + 1))
    if rng.random() < 0.3 and m > 1:  # rank deficient
        A = rng.standard_normal((m, m - 1)) @ rng.standard_normal((m - 1, n))
    else:
        A = rng.standard_normal((m, n))
    return A, rng.standard_normal(m), rng.uniform(0.5, 2.0, m), [(name, slice(0, m))]


def random_level(rng, robot, name, *, ineq: bool, x_ref: np.ndarray, hard=False) -> LevelRows:
    """A level of 1-2 real tasks (random targets) and/or purely random rows, with optional
    inequality rows; some inequality rows are tight boxes around x_ref, so that they must be active."""
    n = robot.nv
    kind = rng.integers(3)  # 0 real tasks, 1 random rows, 2 both
    tasks = []
    if kind in (0, 2):
        pool = _task_pool(robot, rng)
        tasks = [pool[i] for i in rng.choice(len(pool), size=int(rng.integers(1, 3)), replace=False)]
    cons = []
    if ineq:
        p = int(rng.integers(1, 4))
        C = rng.standard_normal((p, n))
        c = C @ x_ref
        lo = c - rng.uniform(0.0, 0.05, p)
        hi = c + rng.uniform(0.0, 0.05, p)
        one_sided = rng.random(p) < 0.3
        lo[one_sided] = -np.inf
        cons.append(_BoxRows(f"box:{name}", C, lo, hi))
        if rng.random() < 0.5:
            cons.append(JointLimits(robot, name=f"joint_limits:{name}"))
    L = assemble_level(name, tasks, cons, robot, 1e-2, "velocity", n, hard=hard)
    if kind in (1, 2) or L.A.shape[0] == 0:
        A, b, w, nm = _random_rows(rng, n, f"random:{name}")
        off = L.A.shape[0]
        L.eq_names = L.eq_names + [(nm[0][0], slice(off, off + A.shape[0]))]
        L.A, L.b, L.w = np.vstack([L.A, A]), np.concatenate([L.b, b]), np.concatenate([L.w, w])
    return L


def random_state(robot, rng):
    q = robot.random_configuration(rng, scale=0.9)
    v = 0.5 * rng.standard_normal(robot.nv)
    robot.update(q, v)


def random_stack(robot, rng, n_levels, ineq_prob):
    x_ref = 0.3 * rng.standard_normal(robot.nv)
    return [random_level(rng, robot, f"L{k}", ineq=bool(rng.random() < ineq_prob), x_ref=x_ref)
            for k in range(n_levels)], x_ref


# ------------------------------------------------------------------------------ reference solve
def _violation(L, x):
    if L.C.shape[0] == 0:
        return np.zeros(0)
    Cx = L.C @ x
    return np.maximum(L.lo - Cx, 0.0) + np.maximum(Cx - L.hi, 0.0)


def level_objective(L, x):
    """||W^1/2 (A x - b)||^2 + ||slack||^2 where the optimal slack is the box violation."""
    e = np.sqrt(L.w) * (L.A @ x - L.b)
    return float(e @ e + np.sum(_violation(L, x) ** 2))


def reference_level_optimum(levels, k, x_star):
    """Level k solved directly over (x, w) in R^n x R^p with ProxQP (no nullspace basis):

        min ||W^1/2 (A_k x - b_k)||^2 + ||w||^2
        s.t. A_j x = A_j x*                       j < k   (higher optimal equality values)
             min(l_j, C_j x*) <= C_j x <= max(u_j, C_j x*)   j < k   (relaxed higher bounds)
             l_k <= C_k x - w <= u_k
    """
    L = levels[k]
    n, p = x_star.size, L.C.shape[0]
    N = n + p
    sw = np.sqrt(L.w)
    Aw = L.A * sw[:, None]
    H = np.zeros((N, N))
    H[:n, :n] = 2 * Aw.T @ Aw
    H[n:, n:] = 2 * np.eye(p)
    g = np.zeros(N)
    g[:n] = -2 * Aw.T @ (L.b * sw)
    E = [np.hstack([Lj.A, np.zeros((Lj.A.shape[0], p))]) for Lj in levels[:k] if Lj.A.shape[0]]
    Cs, ls, us = [], [], []
    for Lj in levels[:k]:
        if Lj.C.shape[0]:
            v = Lj.C @ x_star
            Cs.append(np.hstack([Lj.C, np.zeros((Lj.C.shape[0], p))]))
            eps = 1e-9 * (1.0 + np.abs(v))  # x* sits on these bounds: keep it strictly inside
            ls.append(np.minimum(Lj.lo, v - eps))
            us.append(np.maximum(Lj.hi, v + eps))
    if p:
        Cs.append(np.hstack([L.C, -np.eye(p)]))
        ls.append(L.lo)
        us.append(L.hi)
    Ae = np.vstack(E) if E else np.zeros((0, N))
    Ci = np.vstack(Cs) if Cs else np.zeros((0, N))
    li = np.maximum(np.concatenate(ls), -1e20) if ls else np.zeros(0)
    ui = np.minimum(np.concatenate(us), 1e20) if us else np.zeros(0)
    # the higher equalities A_j x = A_j x* eliminated: y = y* + Z z with Z an orthonormal basis of
    # their nullspace (y* = (x*, 0) meets them exactly), so the reference QP has inequalities only
    # (with the equalities kept as rows, DAQP cycled and ProxSuite reported primal infeasibility on
    # an AMD EPYC for daqp-panda: rows consistent only to rounding)
    y_star = np.concatenate([x_star, np.zeros(p)])
    if Ae.shape[0]:
        _, sv, Vt = np.linalg.svd(Ae)
        rank = int(np.count_nonzero(sv > 1e-9 * sv[0]))
        Z = Vt[rank:].T
    else:
        Z = np.eye(N)
    Hz = Z.T @ H @ Z
    Hz = 0.5 * (Hz + Hz.T)
    gz = Z.T @ (g + H @ y_star)
    Cz = Ci @ Z
    c0 = Ci @ y_star
    z, _, flag, _ = daqp.solve(Hz, gz, Cz, ui - c0, li - c0, np.zeros(Cz.shape[0], dtype=np.int32),
                               eps_prox=1e-6, primal_tol=1e-10, iter_limit=100000)
    if flag != 1:
        # DAQP's active set can cycle on degenerate reference problems (whether it does depends on the
        # processor's rounding): the reference then comes from ProxSuite's ALM, which has no active-set
        # path to cycle on, certified by its own KKT residuals
        import proxsuite

        qp = proxsuite.proxqp.dense.QP(Z.shape[1], 0, Cz.shape[0])
        qp.settings.eps_abs = 1e-11
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = 100000
        qp.settings.verbose = False
        qp.init(Hz, gz, None, None, Cz, li - c0, ui - c0)
        qp.solve()
        assert qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED, \
            f"reference: DAQP exit flag {flag} and ProxSuite {qp.results.info.status}"
        assert qp.results.info.pri_res < 1e-9 and qp.results.info.dua_res < 1e-9
        z = qp.results.x.copy()
    y = y_star + Z @ np.asarray(z)
    x = y[:n]
    e = sw * (L.A @ x - L.b)
    return float(e @ e + y[n:] @ y[n:]), x


def _close(a, b, tol=TOL):
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


# ------------------------------------------------------------------------------ (a) priority
@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("ineq_prob", [0.0, 0.7])
def test_lower_levels_never_change_higher_residuals(robots, name, ineq_prob):
    robot = robots[name]
    rng = np.random.default_rng(_seed((name, ineq_prob)))
    worst, checked, failures = 0.0, 0, []
    for trial in range(8):
        random_state(robot, rng)
        n_levels = int(rng.integers(2, 6))
        levels, x_ref = random_stack(robot, rng, n_levels, ineq_prob)
        base = HierarchicalQP("proxsuite").solve(levels)
        if base.status != "solved":
            failures.append(f"trial {trial} base: {base.status}: {base.culprit()}")
            continue
        # add a level below
        extra = random_level(rng, robot, "extra", ineq=bool(rng.random() < ineq_prob), x_ref=x_ref)
        added = HierarchicalQP("proxsuite").solve(levels + [extra])
        # change the lowest level
        changed_last = random_level(rng, robot, "changed", ineq=bool(rng.random() < ineq_prob), x_ref=x_ref)
        changed = HierarchicalQP("proxsuite").solve(levels[:-1] + [changed_last])
        for res, upto in ((added, n_levels), (changed, n_levels - 1)):
            if res.status != "solved":
                failures.append(f"trial {trial}: {res.status}: {res.culprit()}")
                continue
            checked += 1
            for k in range(upto):
                r0, r1 = base.levels[k], res.levels[k]
                f0 = level_objective(levels[k], base.x)
                f1 = level_objective(levels[k], res.x)
                worst = max(worst, abs(f0 - f1) / max(1.0, f0))
                assert _close(f0, f1), (name, trial, k, f0, f1)
                assert abs(r0.residual - r1.residual) <= TOL * max(1.0, r0.residual), (k, r0, r1)
                assert abs(r0.violation - r1.violation) <= TOL * max(1.0, r0.violation), (k, r0, r1)
    print(f"{name} ineq_prob={ineq_prob}: worst relative change of a higher level's objective {worst:.2e} "
          f"over {checked} comparisons; {len(failures)} solves not 'solved'")
    assert not failures, failures


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("backend", ["proxsuite", "daqp"])
def test_each_level_is_optimal_against_direct_qp(robots, name, backend):
    """Level k's objective (residual^2 + slack^2) equals the optimum of the x-space QP with the
    higher levels' optimal equality values and relaxed bounds as constraints."""
    robot = robots[name]
    rng = np.random.default_rng(_seed((name, backend, 1)))
    worst, n_active, failures = 0.0, 0, []
    for trial in range(6):
        random_state(robot, rng)
        levels, _ = random_stack(robot, rng, int(rng.integers(2, 6)), 0.7)
        res = HierarchicalQP(backend).solve(levels)
        if res.status != "solved":
            failures.append(f"trial {trial}: {res.status}: {res.culprit()}")
            continue
        n_active += sum(r.active for r in res.levels)
        for k in range(len(levels)):
            f_hqp = level_objective(levels[k], res.x)
            f_ref, _ = reference_level_optimum(levels, k, res.x)
            worst = max(worst, (f_hqp - f_ref) / max(1.0, f_ref))
            # the HQP point is feasible for the reference problem, so f_ref <= f_hqp (up to the
            # reference's accuracy); optimality is f_hqp <= f_ref
            # ProxSuite/DAQP stop at an absolute KKT tolerance (eps_abs 1e-9): levels with an
            # inequality in play are compared at 1e-7 relative, equality-only ones at 1e-8
            tol = TOL if not any(Lj.C.shape[0] for Lj in levels[:k + 1]) else 1e-7
            assert _close(f_hqp, f_ref, tol), (name, trial, k, f_hqp, f_ref)
    print(f"{name}/{backend}: worst relative excess of a level's objective over the direct QP {worst:.2e}, "
          f"{n_active} active inequality rows; {len(failures)} of 6 solves not 'solved'")
    assert not failures, failures
    assert n_active > 0, "the random stacks should have active inequalities"


def test_rows_that_must_be_active(robots):
    """A level whose least-squares optimum violates its bounds: the bound is active at the solution
    and the objective equals the direct QP's, for both back ends and the closed-form-first path."""
    robot = robots["ur5"]
    rng = np.random.default_rng(7)
    random_state(robot, rng)
    n = robot.nv
    A = rng.standard_normal((3, n))
    b = rng.standard_normal(3)
    x_ls = np.linalg.pinv(A) @ b
    c = rng.standard_normal((2, n))
    L0 = LevelRows("bounds", np.zeros((0, n)), np.zeros(0), np.zeros(0), c,
                   np.array([-np.inf, -np.inf]), c @ x_ls - np.array([0.3, 0.5]),
                   in_names=[("must_be_active", slice(0, 2))])
    L1 = LevelRows("task", A, b, np.ones(3), np.zeros((0, n)), np.zeros(0), np.zeros(0),
                   eq_names=[("task", slice(0, 3))])
    for backend, cfm in (("proxsuite", True), ("proxsuite", False), ("daqp", True), ("daqp", False)):
        res = HierarchicalQP(backend, closed_form=cfm).solve([L0, L1])
        assert res.status == "solved", (backend, cfm, res.culprit())
        assert res.levels[0].active >= 1, (backend, cfm, L0.hi - L0.C @ res.x)
        assert res.levels[0].violation <= TOL
        f_ref, _ = reference_level_optimum([L0, L1], 1, res.x)
        assert _close(level_objective(L1, res.x), f_ref)


# ------------------------------------------------------------------------------ (b) equality-only
@pytest.mark.parametrize("name", ROBOTS)
def test_equality_stacks_agree_across_paths(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(_seed((name, 2)))
    worst = {"proxsuite": 0.0, "daqp": 0.0, "closed_form": 0.0}
    for trial in range(6):
        random_state(robot, rng)
        levels, _ = random_stack(robot, rng, int(rng.integers(2, 6)), 0.0)
        tasks = [(np.sqrt(L.w)[:, None] * L.A, np.sqrt(L.w) * L.b) for L in levels]
        x_ref = cf.prioritized(tasks, rtol=1e-9)
        sols = {
            "proxsuite": HierarchicalQP("proxsuite", closed_form=False, damping=0.0).solve(levels),
            "daqp": HierarchicalQP("daqp", closed_form=False, damping=0.0).solve(levels),
            "closed_form": HierarchicalQP("proxsuite", closed_form=True, damping=0.0).solve(levels),
        }
        for key, res in sols.items():
            assert res.status == "solved", (key, res.culprit())
            d = np.abs(res.x - x_ref).max() / max(1.0, np.abs(x_ref).max())
            worst[key] = max(worst[key], d)
        assert all(r.method == "lstsq" for r in sols["closed_form"].levels if r.method != "skipped")
    print(f"{name}: worst relative |x - prioritized(x)|: {worst}")
    for key, d in worst.items():
        assert d <= TOL, (key, d)


# ------------------------------------------------------------------------------ (c) one level
def test_one_level_is_stacked_pseudo_inverse(robots):
    robot = robots["panda"]
    rng = np.random.default_rng(3)
    random_state(robot, rng)
    pool = _task_pool(robot, rng)
    tasks = [pool[0], pool[1], pool[4]]
    for t in tasks:
        t.weight = np.ones(t.full_dim)
    L = assemble_level("one", tasks, [], robot, 1e-2, "velocity", robot.nv)
    x = HierarchicalQP().solve([L]).x
    np.testing.assert_allclose(x, cf.pinv(L.A) @ L.b, atol=1e-10, rtol=0)
    # weighted: (J^T W J)^+ J^T W w (docs/theory.md §3.2); weights change the solution
    W = rng.uniform(0.1, 10.0, L.b.size)
    Lw = LevelRows("weighted", L.A, L.b, W, L.C, L.lo, L.hi)
    xw = HierarchicalQP().solve([Lw]).x
    np.testing.assert_allclose(xw, cf.weighted_pinv(L.A, W) @ L.b, atol=1e-10, rtol=0)
    # an over-determined level (rank(A) = nv): weights matter
    A = rng.standard_normal((3 * robot.nv, robot.nv))
    b = rng.standard_normal(3 * robot.nv)
    W = rng.uniform(0.1, 10.0, b.size)
    Lo = LevelRows("over", A, b, W, np.zeros((0, robot.nv)), np.zeros(0), np.zeros(0))
    xo = HierarchicalQP().solve([Lo]).x
    np.testing.assert_allclose(xo, cf.weighted_pinv(A, W) @ b, atol=1e-10, rtol=0)
    assert np.abs(xo - cf.pinv(A) @ b).max() > 1e-3
    # damping: the damped pseudo-inverse of docs/theory.md §3.1
    lam = 0.1
    xd = HierarchicalQP(damping=lam).solve([Lo]).x
    Aw = np.sqrt(W)[:, None] * A
    np.testing.assert_allclose(xd, cf.damped_pinv(Aw, lam) @ (np.sqrt(W) * b), atol=1e-10, rtol=0)


# ------------------------------------------------------------------------------ (d) inequalities
@pytest.mark.parametrize("backend", ["proxsuite", "daqp"])
def test_inequalities_hold(robots, backend):
    rng = np.random.default_rng(11)
    n_active = 0
    for name in ROBOTS:
        robot = robots[name]
        for trial in range(5):
            random_state(robot, rng)
            x_feas = 0.3 * rng.standard_normal(robot.nv)
            n = robot.nv
            # hard level 0: joint position/velocity limits through a tiny dt (tight) plus boxes
            # around a common feasible point; lower levels random
            C = rng.standard_normal((4, n))
            c = C @ x_feas
            box = _BoxRows("box", C, c - rng.uniform(0, 0.02, 4), c + rng.uniform(0, 0.02, 4))
            L0 = assemble_level("hard", [], [box], robot, 1e-3, "velocity", n, hard=True)
            levels = [L0] + [random_level(rng, robot, f"L{k}", ineq=False, x_ref=x_feas) for k in range(3)]
            res = HierarchicalQP(backend).solve(levels)
            assert res.status == "solved", res.culprit()
            Cx = L0.C @ res.x
            assert np.all(Cx >= L0.lo - TOL) and np.all(Cx <= L0.hi + TOL)
            assert res.levels[0].violation <= TOL
            n_active += res.levels[0].active
    assert n_active > 0


def test_joint_limits_hold_in_ik(robots):
    robot = robots["panda"]
    rng = np.random.default_rng(5)
    for trial in range(5):
        q = robot.random_configuration(rng, scale=0.98)
        robot.update(q, np.zeros(robot.nv))
        t = FramePoseTask(robot.profile.end_effector, robot, gain=50.0)
        t.set_target(_random_pose(rng, robot.frame_placement(robot.profile.end_effector), 1.0))
        s = IKSolver(robot, Stack([[t]]), damping=0.0)
        dt = 1e-2
        res = s.solve(dt)
        assert res.ok
        qj = q + dt * res.qdot
        assert np.all(qj >= robot.q_lower - TOL) and np.all(qj <= robot.q_upper + TOL)
        assert np.all(np.abs(res.qdot) <= robot.v_limit + TOL)


# ------------------------------------------------------------------------------ (e) errors
def _infeasible_levels(n):
    C = np.zeros((2, n))
    C[:, 0] = 1.0
    L0 = LevelRows("hard", np.zeros((0, n)), np.zeros(0), np.zeros(0), C,
                   np.array([1.0, -np.inf]), np.array([np.inf, -1.0]),
                   in_names=[("q0_at_least_1", slice(0, 1)), ("q0_at_most_minus_1", slice(1, 2))], hard=True)
    L1 = LevelRows("task", np.eye(n)[:2], np.ones(2), np.ones(2), np.zeros((0, n)), np.zeros(0), np.zeros(0),
                   eq_names=[("task", slice(0, 2))])
    return [L0, L1]


@pytest.mark.parametrize("backend", ["proxsuite", "daqp"])
def test_contradictory_hard_bounds_are_infeasible(backend):
    res = HierarchicalQP(backend).solve(_infeasible_levels(6))
    assert res.status == "infeasible"
    assert not res.ok
    msg = res.culprit()
    assert "hard" in msg and ("q0_at_least_1" in msg or "q0_at_most_minus_1" in msg), msg
    assert res.levels[0].violation == pytest.approx(1.0, abs=1e-6)  # split the difference
    assert np.all(np.isfinite(res.x))


class _Contradiction(Constraint):
    def __init__(self, robot):
        super().__init__("contradiction")
        self.C = np.zeros((2, robot.nv))
        self.C[:, robot.nb] = 1.0

    def velocity_bounds(self, robot, dt):
        return self.C, np.array([1.0, -np.inf]), np.array([np.inf, -1.0])

    def acceleration_bounds(self, robot, dt):
        return self.velocity_bounds(robot, dt)


def test_infeasible_ik_names_the_constraint(robots):
    robot = robots["ur5"]
    robot.update(robot.q0, np.zeros(robot.nv))
    s = IKSolver(robot, Stack([[FramePoseTask("tool0", robot)]]))
    s.hard.append(_Contradiction(robot))
    with pytest.raises(InfeasibleError, match="contradiction"):
        solve_ik(robot, s.stack, 1e-2, solver=s)


def test_nan_rows_raise():
    n = 4
    good = LevelRows("L", np.eye(n), np.ones(n), np.ones(n), np.zeros((0, n)), np.zeros(0), np.zeros(0),
                     eq_names=[("nan_task", slice(0, n))])
    for field in ("A", "b"):
        L = LevelRows(**{**good.__dict__})
        arr = getattr(L, field).copy()
        arr.flat[1] = np.nan
        setattr(L, field, arr)
        with pytest.raises(InputError, match="nan_task"):
            HierarchicalQP().solve([L])
    C = np.eye(n)[:2].copy()
    C[0, 0] = np.nan
    L = LevelRows("L", np.zeros((0, n)), np.zeros(0), np.zeros(0), C, -np.ones(2), np.ones(2),
                  in_names=[("nan_box", slice(0, 2))])
    with pytest.raises(InputError, match="nan_box"):
        HierarchicalQP().solve([L])
    with pytest.raises(InputError):
        HierarchicalQP().solve([])


def test_nan_bounds_and_weights_raise():
    """NaN in the bounds or the weights is a NaN row too (else it reaches the QP silently)."""
    n = 4
    L = LevelRows("L", np.eye(n), np.ones(n), np.ones(n), np.eye(n)[:2], np.array([np.nan, -1.0]),
                  np.ones(2), eq_names=[("t", slice(0, n))], in_names=[("nan_bound", slice(0, 2))])
    with pytest.raises(InputError, match="nan_bound"):
        HierarchicalQP().solve([L])
    L = LevelRows("L", np.eye(n), np.ones(n), np.array([1.0, np.nan, 1.0, 1.0]), np.zeros((0, n)),
                  np.zeros(0), np.zeros(0), eq_names=[("nan_weight", slice(0, n))])
    with pytest.raises(InputError, match="nan_weight"):
        HierarchicalQP().solve([L])


def test_nan_task_target_raises_with_task_name(robots):
    robot = robots["ur5"]
    robot.update(robot.q0, np.zeros(robot.nv))
    t = FramePositionTask("tool0", robot, name="reach")
    s = IKSolver(robot, Stack([[t]]))
    with pytest.raises(ValueError, match="read-only"):  # no silent in-place write
        t.target[1] = np.nan
    with t.edit_references() as (target, _, _):
        target[1] = np.nan
    res = s.solve(1e-2)  # the sanctioned in-place write of a NaN: the solve fails naming the task
    assert res.status == "failed" and "reach" in res.message


def test_unknown_backend_raises():
    with pytest.raises(InputError, match="back end"):
        HierarchicalQP("gurobi-ish")
    with pytest.raises(InputError, match="qpsolvers has no solver"):
        HierarchicalQP("qpsolvers:not_a_solver")
    HierarchicalQP("qpsolvers:daqp")  # an installed one is fine


# ------------------------------------------------------------------------------ (f) diagnostics
def test_diagnostics_are_filled(robots):
    robot = robots["solo12"]
    rng = np.random.default_rng(21)
    random_state(robot, rng)
    x_ref = 0.3 * rng.standard_normal(robot.nv)
    L0 = random_level(rng, robot, "L0", ineq=True, x_ref=x_ref)
    L1 = random_level(rng, robot, "L1", ineq=False, x_ref=x_ref)
    L2 = random_level(rng, robot, "L2", ineq=False, x_ref=x_ref)
    res = HierarchicalQP("proxsuite").solve([L0, L1, L2])
    # timing diagnostics are filled in (a field check, not a speed bound: speed is in benchmarks/)
    assert res.ok and np.isfinite(res.time_us) and res.time_us != 0.0
    for L, rep in zip((L0, L1, L2), res.levels):
        e = np.sqrt(L.w) * (L.A @ res.x - L.b)
        assert rep.residual == pytest.approx(np.linalg.norm(e), abs=1e-12)
        assert rep.n_eq == L.A.shape[0] and rep.n_in == L.C.shape[0]
        assert rep.method in ("lstsq", "proxsuite", "skipped")
        assert np.isfinite(rep.time_us) and rep.status == "ok"
        if rep.residual > 0 and L.eq_names:
            assert rep.worst in [nm for nm, _ in L.eq_names + L.in_names]
    Cx = L0.C @ res.x
    act = int(np.sum((np.abs(Cx - L0.lo) < 1e-7) | (np.abs(Cx - L0.hi) < 1e-7)))
    assert res.levels[0].active == act
    assert res.levels[0].rank > 0
    # the QP level runs the back end (the tight boxes make the least-squares point infeasible)
    if act:
        assert res.levels[0].method == "proxsuite" and res.levels[0].iterations > 0


def test_stack_edits_between_solves_without_rebuilding(robots):
    robot = robots["panda"]
    rng = np.random.default_rng(8)
    q = robot.random_configuration(rng, scale=0.8)
    robot.update(q, np.zeros(robot.nv))
    ee = robot.profile.end_effector
    pose = FramePoseTask(ee, robot, gain=2.0, target=_random_pose(rng, robot.frame_placement(ee), 0.3))
    post = PostureTask(robot, gain=1.0)
    com = ComTask(robot, gain=1.0, target=robot.com + 0.05)
    stack = Stack([[pose], [post]])
    s = IKSolver(robot, stack, damping=0.0)
    hqp = s.solver

    def fresh():
        return IKSolver(robot, stack, damping=0.0).solve(1e-2).qdot

    for edit in range(5):
        if edit == 1:
            stack.add(com, level=1)
        elif edit == 2:
            stack.set_weight("com", 10.0)
        elif edit == 3:
            stack.remove("posture")
        elif edit == 4:
            stack.move("com", 0)
        res = s.solve(1e-2)
        assert res.ok
        assert s.solver is hqp
        np.testing.assert_allclose(res.qdot, fresh(), atol=1e-7)
        assert len(res.levels) == 1 + len(stack.levels)


def test_changing_sizes_reinit_proxsuite():
    rng = np.random.default_rng(4)
    n = 7
    hqp = HierarchicalQP("proxsuite")
    for p in (2, 5, 1, 5, 3):
        for n_eq in (3, 6):
            A = rng.standard_normal((n_eq, n))
            b = rng.standard_normal(n_eq)
            x_ls = np.linalg.pinv(A) @ b
            C = rng.standard_normal((p, n))
            hi = C @ x_ls - 0.1  # every row violated by the least-squares point
            L0 = LevelRows("bounds", np.zeros((0, n)), np.zeros(0), np.zeros(0), C, np.full(p, -np.inf), hi,
                           in_names=[("b", slice(0, p))], hard=True)
            L1 = LevelRows("task", A, b, np.ones(n_eq), np.zeros((0, n)), np.zeros(0), np.zeros(0))
            res = hqp.solve([L0, L1])
            ref = HierarchicalQP("daqp").solve([L0, L1])
            assert res.ok and ref.ok
            assert res.levels[0].violation <= TOL
            assert _close(level_objective(L1, res.x), level_objective(L1, ref.x), 1e-7)
            f_ref, _ = reference_level_optimum([L0, L1], 1, res.x)
            assert _close(level_objective(L1, res.x), f_ref)


def test_qpsolvers_backend_matches_the_native_backends(robots):
    """Any qpsolvers back end through the same interface gives the same hierarchy (here its proxqp
    wrapper, a different code path from the native ProxSuite objects), inequalities active. Generic
    back ends run at their own default tolerances (proxqp through qpsolvers: ~1e-5), hence the
    looser bounds than for the native back ends."""
    rng = np.random.default_rng(21)
    robot = robots["ur5"]
    n = robot.nv
    for trial in range(4):
        random_state(robot, rng)
        x_feas = 0.3 * rng.standard_normal(n)
        C = rng.standard_normal((4, n))
        c = C @ x_feas
        box = _BoxRows("box", C, c - rng.uniform(0, 0.02, 4), c + rng.uniform(0, 0.02, 4))
        L0 = assemble_level("hard", [], [box], robot, 1e-3, "velocity", n, hard=True)
        levels = [L0] + [random_level(rng, robot, f"L{k}", ineq=k == 0, x_ref=x_feas) for k in range(2)]
        ref = HierarchicalQP("daqp").solve(levels)
        alt = HierarchicalQP("qpsolvers:proxqp").solve(levels)
        assert ref.status == "solved" and alt.status == "solved", (ref.culprit(), alt.culprit())
        assert all(r.method.startswith(("qpsolvers", "lstsq", "skipped")) for r in alt.levels), \
            [r.method for r in alt.levels]
        for a, b in zip(ref.levels, alt.levels):
            assert abs(a.residual - b.residual) <= 1e-4 * max(1.0, a.residual), (a, b)
            # the soft level's own inequalities may be violated (slack): by the same amount
            assert abs(a.violation - b.violation) <= 1e-4 * max(1.0, a.violation), (a, b)
        assert alt.levels[0].violation <= 1e-4, alt.levels[0]


def test_one_worst_group_rule():
    """worst_group, the one rule behind every report's "worst" (the plan's levels, the reference's,
    the hard rows' least-violation point), against a hand count: the group with the largest row
    error wins, empty groups never do, the first of equal ones is kept."""
    err = np.array([0.1, -0.5, 0.3, 0.2, 2.0, -1.0])
    groups = [("a", slice(0, 2)), ("empty", slice(2, 2)), ("b", slice(2, 4)), ("c", slice(4, 6))]
    assert worst_group(err, groups) == ("c", 2.0)
    assert worst_group(err[:4], groups[:3]) == ("b", 0.3)
    assert worst_group(np.array([-0.2, -0.1]), [("in", slice(0, 1)), ("out", slice(1, 2))]) == ("out", -0.1)
    assert worst_group(np.array([0.4, 0.4]), [("first", slice(0, 1)), ("second", slice(1, 2))]) == ("first", 0.4)
    assert worst_group(err, []) == ("", -1.0)


def test_the_reference_returns_the_plan_solvers_result_type(robots):
    """One result type: the reference hierarchy, on the rows of an IK stack, returns the Solution
    and LevelReports that IKSolver (the plan's solver) returns, with the same level residuals (two
    solvers, one lexicographic optimum), the same level states, worst groups and culprit."""
    robot = robots["ur5"]
    robot.update(robot.q0, np.zeros(robot.nv))
    pose = FramePoseTask("tool0", robot, gain=2.0,
                         target=pin.SE3(np.eye(3), robot.frame_position("tool0") + np.array([0.05, 0.0, 0.02])))
    post = PostureTask(robot, gain=1.0, target=robot.q0 + 0.3)
    stack = Stack([[pose], [post]])
    plan_sol = IKSolver(robot, stack, damping=0.0, limits=False).solve(1e-2)
    levels = [assemble_level(lv.name, lv.tasks, lv.constraints, robot, 1e-2, "velocity", robot.nv)
              for lv in stack.levels]
    ref = HierarchicalQP("daqp").solve(levels)
    assert isinstance(ref, Solution) and isinstance(plan_sol, Solution)
    assert ref.status == plan_sol.status == "solved", (ref.message, plan_sol.message)
    assert ref.method == "hqp" and ref.values == {}
    assert [r.name for r in ref.levels] == [r.name for r in plan_sol.levels]
    for a, b in zip(ref.levels, plan_sol.levels):
        assert isinstance(a, LevelReport) and isinstance(b, LevelReport)
        # measured |difference| 9.5e-9 (pose, the plan's held band) and 2.2e-8 (posture, residual 7.76)
        assert abs(a.residual - b.residual) < 1e-7, (a, b)
        assert a.state == b.state and a.worst == b.worst, (a, b)
    assert ref.unmet_levels == plan_sol.unmet_levels == ["level1"]  # (the posture level)
    # the same culprit sentence (its numbers aside): "level 'posture': optimal, not met, worst row group ..."
    assert ref.culprit().split(" (")[0] == plan_sol.culprit().split(" (")[0], (ref.culprit(), plan_sol.culprit())
