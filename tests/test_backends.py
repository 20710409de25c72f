"""The one QP back-end layer (wbc/solvers/backends.py): DAQP, ProxSuite and qpsolvers solvers.

Checked against independent answers: a QP built around a chosen KKT point (x*, multipliers, active
set: a hand derivation), and, for the plan's solver and the reference hierarchy, the native DAQP
back end (another solver) on an IK stack, an inverse-dynamics balance and a 3-level strict stack
with inequalities. ``backend="qpsolvers:<name>"`` was rejected by the plan's solver before this
layer ("unknown QP back end 'qpsolvers:proxqp'").
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import InputError
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.solvers.backends import EQ, QPSettings, make_backend
from wbc.solvers.hqp import HierarchicalQP, LevelRows
from wbc.solvers.qp import PlanSolver
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, PostureTask
from wbc.tasks.base import Constraint
from wbc.tasks.contact import PointContact

qpsolvers = pytest.importorskip("qpsolvers")

QPSOLVERS = ["osqp", "quadprog", "proxqp", "daqp"]  # the test extras (pyproject.toml [test])
ALL = ["daqp", "proxsuite"] + [f"qpsolvers:{s}" for s in QPSOLVERS]


def _need(backend: str) -> None:
    if backend.startswith("qpsolvers:") and backend.split(":", 1)[1] not in qpsolvers.available_solvers:
        pytest.skip(f"{backend}: not installed (pip install '.[test]' installs it)")


# ------------------------------------------------------------------------------ the layer itself
def _kkt_qp(rng, n=8, m_eq=2, m_in=6):
    """A QP whose optimum is known by construction: x* and multipliers nu (equalities), lam >= 0
    (2 rows active at their upper bound, 2 at their lower bound, 2 inactive), then
    f = -(H x* + A_eq^T nu + C_u^T lam_u - C_l^T lam_l) makes (x*, nu, lam) a KKT point of
    min 1/2 x^T H x + f^T x s.t. A_eq x = b, lo <= C x <= hi; H definite: it is the optimum."""
    M = rng.standard_normal((n, n))
    H = M @ M.T + 0.5 * np.eye(n)
    x = rng.standard_normal(n)
    Ae = rng.standard_normal((m_eq, n))
    C = rng.standard_normal((m_in, n))
    Cx = C @ x
    lo, hi = Cx - rng.uniform(0.2, 1.0, m_in), Cx + rng.uniform(0.2, 1.0, m_in)
    hi[:2] = Cx[:2]  # active at the upper bound
    lo[2:4] = Cx[2:4]  # active at the lower bound
    lam = rng.uniform(0.5, 2.0, 4)
    nu = rng.standard_normal(m_eq)
    f = -(H @ x + Ae.T @ nu + C[:2].T @ lam[:2] - C[2:4].T @ lam[2:4])
    A = np.vstack([Ae, C])
    be = Ae @ x
    lo_all = np.concatenate([be, lo])
    hi_all = np.concatenate([be, hi])
    sense = np.zeros(m_eq + m_in, dtype=np.int32)
    sense[:m_eq] = EQ
    return H, f, A, lo_all, hi_all, sense, x


@pytest.mark.parametrize("backend", ALL)
def test_each_backend_finds_the_kkt_point(backend):
    _need(backend)
    rng = np.random.default_rng(7)
    qp = make_backend(backend, QPSettings(max_iter=2000, eps_abs=1e-10))
    worst = 0.0
    for _ in range(5):
        H, f, A, lo, hi, sense, x_star = _kkt_qp(rng)
        r = qp.solve(H, f, A, lo, hi, sense, key="kkt")
        assert r.ok, (backend, r.status)
        assert r.method == backend
        worst = max(worst, float(np.abs(r.x - x_star).max()))
    # measured: daqp, quadprog 1e-14; proxsuite 1e-10; osqp (polished) 1e-13
    assert worst < 1e-7, (backend, worst)


def test_a_qpsolvers_solver_that_is_not_installed_is_named_with_the_installed_ones():
    installed = list(qpsolvers.available_solvers)
    for make in (lambda b: PlanSolver(b), lambda b: HierarchicalQP(b),
                 lambda b: make_backend(b, QPSettings())):
        with pytest.raises(InputError, match="not_a_solver") as exc:
            make("qpsolvers:not_a_solver")
        assert all(s in str(exc.value) for s in installed), str(exc.value)
    with pytest.raises(InputError, match="unknown QP back end 'gurobi'"):
        PlanSolver("gurobi")


# ------------------------------------------------------------------------------ the plan's solver
class _Box(Constraint):
    """Fixed inequality rows lo <= C qdot <= hi."""

    def __init__(self, C, lo, hi):
        super().__init__("box")
        self.C, self.lo, self.hi = C, lo, hi

    def velocity_bounds(self, robot, dt):
        return self.C, self.lo, self.hi

    def acceleration_bounds(self, robot, dt):
        return self.C, self.lo, self.hi


def _ik_stack(r, levels: int) -> Stack:
    ee = r.profile.end_effector
    post = PostureTask(r, gain=1.0)
    if levels == 1:
        t = FramePoseTask(ee, r, gain=5.0)
        t.set_target(pin.SE3(np.eye(3), np.array([0.4, 0.2, 0.5])))
        return Stack([[t, post]])
    pos = FramePositionTask(ee, r, gain=5.0)
    pos.set_target(np.array([0.4, 0.2, 0.5]))
    ori = FrameOrientationTask(ee, r, gain=5.0)
    ori.set_target(np.diag([1.0, -1.0, -1.0]))
    st = Stack([[pos], [ori], [post]])
    C = np.zeros((1, r.nv))
    C[0, 0] = 1.0
    st.levels[0].constraints.append(_Box(C, np.array([-0.05]), np.array([0.05])))  # active: qdot_0 = 0.05
    return st


@pytest.fixture(scope="module")
def panda():
    r = wbc.load_robot("panda")
    r.update(r.q0, np.zeros(r.nv))
    return r


@pytest.mark.parametrize("backend", ALL[1:])
@pytest.mark.parametrize("levels", [1, 3])
def test_ik_stack_with_every_backend_matches_daqp(panda, backend, levels):
    """Equal weights (one QP) and 3 strict levels with an active inequality, panda at q0."""
    _need(backend)
    ref = IKSolver(panda, _ik_stack(panda, levels)).solve(0.01)
    ik = IKSolver(panda, _ik_stack(panda, levels), backend=backend)
    res = ik.solve(0.01)
    # the method reported is the one that produced each level (wbc/solvers/qp.py): osqp ends the 3-level
    # stack's orientation level (the box active) 'solved inaccurate' after its iteration cap and DAQP
    # solves that level (measured: levels ['', osqp, daqp, osqp]); every other back end solves all
    rescued = backend == "qpsolvers:osqp" and levels == 3
    assert res.status == "solved", res.status
    assert ik.solver.last_method == (f"{backend}+daqp" if rescued else backend), ik.solver.last_method
    assert ik.solver.last_level_methods is None or backend in ik.solver.last_level_methods
    if levels == 3:
        assert abs(ref.qdot[0] - 0.05) < 1e-8  # the box is active (measured 1.2e-9 outside: the hold band)
    # measured: <= 1.3e-9 (proxsuite, osqp, proxqp: their 1e-9 tolerance), 1e-15 (quadprog, daqp)
    assert np.abs(res.qdot - ref.qdot).max() < 1e-8


def test_strict_ik_stack_matches_the_reference_hierarchy(panda):
    """The cascade under qpsolvers:quadprog against the nested-nullspace reference hierarchy
    (another algorithm, DAQP inside) on the same plan rows."""
    ik = IKSolver(panda, _ik_stack(panda, 3), backend="qpsolvers:quadprog")
    res = ik.solve(0.01)
    xr, failed = ik.solver._reference(ik.plan)  # (the rows the plan holds after this solve)
    assert xr is not None and not failed
    # measured 1.2e-9 (the cascade's hold band, HOLD = 1e-9)
    assert np.abs(res.qdot - xr).max() < 1e-8


@pytest.fixture(scope="module")
def solo12():
    r = wbc.load_robot("solo12")
    r.update(r.standing_configuration(), np.zeros(r.nv))
    return r


def _balance(robot, backend: str, levels: int) -> InverseDynamics:
    cs = [PointContact(f, robot, mu=0.8, n_faces=4, f_max=100.0) for f in robot.profile.feet]
    com = ComTask(robot, kp=200.0)
    com.set_target_from_robot(robot)
    com.set_target(com.target + np.array([0.02, 0.01, 0.0]))
    ori = FrameOrientationTask(robot.profile.base_frame, robot, name="base_orientation", kp=200.0)
    ori.set_target_from_robot(robot)
    post = PostureTask(robot, kp=10.0)
    st = Stack([[com, ori], [post]]) if levels == 2 else Stack([[com, ori, post]])
    return InverseDynamics(robot, st, cs, backend=backend, dt=1e-3)


#: measured |tau - tau_daqp| (N m) on the 2-level balance: proxsuite / proxqp 5.2e-7, quadprog 9e-10,
#: osqp 6.4e-6 (its ADMM at 1e-9 stops at "solved inaccurate" on the held rows)
_TAU_TOL = {"qpsolvers:osqp": 5e-5}


@pytest.mark.parametrize("backend", ALL[1:])
@pytest.mark.parametrize("levels", [1, 2])
def test_inverse_dynamics_balance_with_every_backend_matches_daqp(solo12, backend, levels):
    """solo12 standing on 4 point contacts (friction pyramids, force bounds), CoM shifted 2 cm."""
    _need(backend)
    ref = _balance(solo12, "daqp", levels).solve()
    form = _balance(solo12, backend, levels)
    res = form.solve()
    assert ref.status == "solved" and res.status == "solved", (ref.message, res.message)
    # osqp ends the posture level 'solved inaccurate' at its iteration cap and DAQP solves that level
    # (measured levels ['', '', osqp, daqp]); the method says so (wbc/solvers/qp.py)
    rescued = backend == "qpsolvers:osqp" and levels == 2
    assert form.solver.last_method == (f"{backend}+daqp" if rescued else backend), form.solver.last_method
    tol = _TAU_TOL.get(backend, 5e-6) if levels == 2 else 1e-9  # one QP: measured 1.6e-11
    assert np.abs(res.tau - ref.tau).max() < tol, np.abs(res.tau - ref.tau).max()
    for k in ref.forces:
        assert np.abs(res.forces[k] - ref.forces[k]).max() < 1e3 * tol


# ------------------------------------------------------------------------------ the reference hierarchy
def _three_levels(rng, n=7):
    """Level 0 (hard): a box |C0 x| <= 0.1 that the free optimum violates; level 1: 3 rows and an
    inequality; level 2: a full-rank regulariser."""
    A1 = rng.standard_normal((3, n))
    C0 = rng.standard_normal((2, n))
    C1 = rng.standard_normal((1, n))
    z = np.zeros((0, n))
    L0 = LevelRows("hard", z, np.zeros(0), np.zeros(0), C0, -0.1 * np.ones(2), 0.1 * np.ones(2), hard=True)
    L1 = LevelRows("task", A1, 3.0 * rng.standard_normal(3), np.ones(3), C1, np.array([-0.2]), np.array([0.2]))
    L2 = LevelRows("posture", np.eye(n), rng.standard_normal(n), np.ones(n), z, np.zeros(0), np.zeros(0))
    return [L0, L1, L2]


@pytest.mark.parametrize("backend", ALL[1:])
def test_three_strict_levels_with_inequalities_match_daqp(backend):
    _need(backend)
    rng = np.random.default_rng(3)
    worst, active = 0.0, 0
    for _ in range(4):
        levels = _three_levels(rng)
        ref = HierarchicalQP("daqp").solve(levels)
        res = HierarchicalQP(backend).solve(levels)
        assert ref.status == "solved" and res.status == "solved", (ref.culprit(), res.culprit())
        assert all(r.method in (backend, "lstsq", "skipped") for r in res.levels), [r.method for r in res.levels]
        active += sum(r.active for r in ref.levels)
        worst = max(worst, float(np.abs(res.x - ref.x).max()))
    assert active >= 3  # inequalities in play (measured 3: 2 hard rows, 1 of level 1)
    # measured: osqp, quadprog, proxqp, daqp 1.0e-9 to 1.4e-9; native ProxSuite 7.8e-6 (the reference
    # hierarchy's ProxSuite settings, eps_dual_inf 1e-3, as on main)
    assert worst < (5e-5 if backend == "proxsuite" else 1e-8), worst
