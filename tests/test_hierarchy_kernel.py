"""The strict levels' per-tick work in C++ (wbc/csrc/hierarchy.cpp) against its Python reference
and against the math it implements (wbc/solvers/lexicographic.py, docs/theory.md §7.1).

The equal-norm layout is checked by its invariants, independent of the eigenbasis either side
picks: per soft level, every row of the layout has the norm c_k = sqrt(tr(G_k G_k^T) / M_k), and
the rotation keeps the level's least-squares problem, A_k^T A_k = G_k^T G_k and A_k^T b_k = G_k^T g_k
(G_k, g_k the plan's rows, built here). The answers are checked against the exact lexicographic
reference of tests/test_lexicographic.py (quadprog in the nullspaces, written without wbc).
"""

from __future__ import annotations

import daqp
import numpy as np
import pytest

from test_lexicographic import RowsPlan, level_error, lexicographic, random_stack, values  # tests/ is on sys.path
from wbc import kernel
from wbc.errors import InputError
from wbc.solvers.lexicographic import DaqpHierarchy, _polish
from wbc.solvers.qp import PlanSolver

needs_kernel = pytest.mark.skipif(not kernel.hierarchy_enabled(), reason="wbc._kernel is not built or WBC_KERNEL=0")

KW = dict(iter_limit=200, primal_tol=1e-9, eps_prox=0.0)  # PlanSolver's settings of the call


def _hierarchy(plan: RowsPlan, native: bool, tie: np.ndarray | None = None) -> DaqpHierarchy:
    soft = range(1, plan.n_levels)
    mh = int(plan.level_start[1])
    return DaqpHierarchy(mh, plan.n, [plan.level_rows(k) for k in soft], plan.sense,
                         np.zeros(plan.n) if tie is None else tie, native=native)


def _bent_stack(rng, n=8):
    """A random stack (tests/test_lexicographic.py) with one level of orthogonal rows (posture-like,
    disjoint supports: no eigen-decomposition) beside levels of general rows."""
    levels = random_stack(rng, n=n)
    A = np.zeros((3, n))
    A[[0, 1, 2], [1, 4, 6]] = rng.uniform(0.5, 2.0, 3)
    levels.append((A, rng.standard_normal(3), np.zeros((0, n)), np.zeros(0), np.zeros(0)))
    return levels


def _level_invariants(h: DaqpHierarchy, plan: RowsPlan, levels) -> float:
    """The largest violation of the layout's invariants (see the module docstring), relative."""
    worst = 0.0
    n = plan.n
    for k, (eqs, _) in enumerate(plan.level_rows(j) for j in range(1, plan.n_levels)):
        me = eqs.stop - eqs.start
        if me == 0:
            continue
        r0, M = int(h._spec[k, 3]), int(h._spec[k, 2])
        Ak, bk = h.A[r0:r0 + M, :n], h.hi[r0:r0 + M]
        Gk, gk = plan.G[eqs], plan.hi[eqs]
        c2 = np.trace(Gk @ Gk.T) / M
        scale = 1.0 + np.abs(Gk).max() ** 2
        worst = max(worst, float(np.abs((Ak * Ak).sum(axis=1) - c2).max() / scale),
                    float(np.abs(Ak.T @ Ak - Gk.T @ Gk).max() / scale),
                    float(np.abs(Ak.T @ bk - Gk.T @ gk).max() / (scale * (1.0 + np.abs(gk).max()))))
    return worst


@needs_kernel
def test_kernel_fill_keeps_each_level_and_matches_the_python_fill():
    """On 40 random stacks (inequalities at every level, one level of orthogonal rows): both fills
    meet the invariants to rounding (measured 1.6e-15 native, 1.9e-15 Python; 1e-13 asserted), and
    the hard, inequality and slack rows are the same numbers (measured 8.9e-16; 1e-14 asserted)."""
    rng = np.random.default_rng(21)
    for _ in range(40):
        levels = _bent_stack(rng)
        plan = RowsPlan(levels, 8)
        hn, hp = _hierarchy(plan, True), _hierarchy(plan, False)
        assert hn.fill(plan.G, plan.lo, plan.hi) and hp.fill(plan.G, plan.lo, plan.hi)
        assert _level_invariants(hn, plan, levels) < 1e-13
        assert _level_invariants(hp, plan, levels) < 1e-13
        mh = int(plan.level_start[1])
        for r in [np.arange(mh), hn.sl_rows]:
            assert np.abs(hn.A[r] - hp.A[r]).max() <= 1e-14 * (1 + np.abs(hp.A[r]).max())
            assert np.array_equal(hn.lo[r], hp.lo[r]) and np.array_equal(hn.hi[r], hp.hi[r])


@needs_kernel
def test_kernel_and_python_solve_agree_and_are_exact():
    """One centred solve of each of 40 random stacks in each path: the answers agree to 1e-9
    relative (measured 1.3e-10: the eigenbases differ by rounding, and DAQP's answer by its
    tolerance), and every level's value is the exact reference's within 0.02 of the issue's tolerance
    (measured 7.3e-4 native, 1.2e-3 Python)."""
    rng = np.random.default_rng(22)
    worst, agree = 0.0, 0.0
    for _ in range(40):
        levels = _bent_stack(rng)
        plan = RowsPlan(levels, 8)
        rn = _hierarchy(plan, True).solve(daqp.solve, plan.G, plan.lo, plan.hi, KW)
        rp = _hierarchy(plan, False).solve(daqp.solve, plan.G, plan.lo, plan.hi, KW)
        assert rn.ok and rp.ok
        agree = max(agree, float(np.abs(rn.x - rp.x).max() / (1.0 + np.abs(rp.x).max())))
        v_ref = values(levels, lexicographic(levels, 8))[1:]
        worst = max(worst, level_error(values(levels, rn.x)[1:], v_ref), level_error(values(levels, rp.x)[1:], v_ref))
    assert agree <= 1e-9, agree
    assert worst <= 0.02, worst


@needs_kernel
def test_kernel_polish_meets_the_hard_rows_as_the_python_one():
    """x moved off the hard rows by ~1e-9 (DAQP's primal tolerance): both polishes put
    it back on every hard equality to 1e-13 (1 + |bound|) (measured 1.6e-15), by the same step (1e-14
    relative; measured 1.4e-16)."""
    rng = np.random.default_rng(23)
    for _ in range(30):
        levels = random_stack(rng)
        plan = RowsPlan(levels, 8)
        hn, hp = _hierarchy(plan, True), _hierarchy(plan, False)
        x0 = hp.solve(daqp.solve, plan.G, plan.lo, plan.hi, KW).x
        hn.fill(plan.G, plan.lo, plan.hi)
        x_off = x0 + 1e-9 * rng.standard_normal(8)
        mh = int(plan.level_start[1])
        xp = _polish(plan.G[:mh], plan.lo[:mh], plan.hi[:mh], hp.hard_is_eq, x_off.copy())
        xn = x_off.copy()
        code = kernel.hierarchy_polish(hn._handle, xn)
        assert xp is not None and code in (0, 1)
        A, b = levels[0][0], levels[0][1]
        assert np.abs(A @ xn - b).max() <= 1e-13 * (1.0 + np.abs(b).max())
        assert np.abs(xn - xp).max() <= 1e-14 * (1.0 + np.abs(xp).max())


@pytest.mark.parametrize("native", [pytest.param(True, marks=needs_kernel), False])
def test_a_scaled_tie_break_survives_many_ticks(native):
    """Tie-break weights that differ (x = D y, D != I) on 400 ticks of the same rows: the tie-break's
    unit rows stay as built and the answer stays the reference's lexicographic optimum with the
    tie-break as one more level (the tie weights' sqrt on the diagonal): within 1e-10 relative
    (measured 7.3e-12 native, 1.3e-11 Python). Before, each fill scaled the whole layout by D again, so those rows shrank by
    D per tick (to 1e-300 in about 300 ticks at D = 0.1)."""
    rng = np.random.default_rng(24)
    levels = random_stack(rng, n=8, spec=((2, 2), (2, 2), (2, 1)))  # 3 directions free below the levels
    plan = RowsPlan(levels, 8)
    tie = np.array([1e-2, 1e-4, 1e-2, 1e-3, 1e-2, 1e-4, 1e-2, 1e-3])
    h = _hierarchy(plan, native, tie)
    tie_rows = slice(h.filled, h.A.shape[0])
    built = h.A[tie_rows].copy()
    for _ in range(400):
        r = h.solve(daqp.solve, plan.G, plan.lo, plan.hi, KW)
        assert r.ok
    assert np.array_equal(h.A[tie_rows], built)
    ref = lexicographic(levels + [(np.diag(np.sqrt(tie)), np.zeros(8), np.zeros((0, 8)), np.zeros(0), np.zeros(0))], 8)
    assert np.abs(r.x - ref).max() <= 1e-10 * (1.0 + np.abs(ref).max())


@needs_kernel
def test_bind_names_bad_layouts():
    """A layout that does not fit the plan is refused at the binding with wbc's InputError."""
    rng = np.random.default_rng(25)
    plan = RowsPlan(random_stack(rng), 8)
    h = _hierarchy(plan, True)
    spec = h._spec.copy()
    spec[0, 0] = plan.G.shape[0]  # equality rows past the plan's
    with pytest.raises(InputError):
        kernel.bind_hierarchy(plan.G, plan.lo, plan.hi, h.A, h.lo, h.hi, np.zeros(0), h.hard_is_eq, spec, h.mh,
                              np.array([1e-12, 1e-8, 1e-10]))
    with pytest.raises(InputError):
        kernel.bind_hierarchy(plan.G, plan.lo[:-1], plan.hi, h.A, h.lo, h.hi, np.zeros(0), h.hard_is_eq, h._spec,
                              h.mh, np.array([1e-12, 1e-8, 1e-10]))



def test_plan_solver_keeps_levels_with_a_scaled_tie_break():
    """The same through PlanSolver: regularization 0.01 (eps^2 = 1e-4) beside a per-variable
    tie-break (the plan's ``tiebreak``), so that the tie weights are 1e-4..1e-2 and D = 0.1..1: 400
    ticks of the same rows, every level's value the reference's within 1e-4 of the issue's tolerance
    (measured 2.9e-6) and x the reference's within 1e-10 relative (measured 7.3e-12). On main the norms were equalised
    before the scaling: "solved" with level errors of 4.1e5 tolerance units on the first tick and
    2.8e4 on the 400th (x off by 0.29)."""
    rng = np.random.default_rng(24)
    levels = random_stack(rng, n=8, spec=((2, 2), (2, 2), (2, 1)))
    plan = RowsPlan(levels, 8)
    tie = np.array([1e-2, 1e-4, 1e-2, 1e-3, 1e-2, 1e-4, 1e-2, 1e-3])
    plan.tiebreak = tie - 1e-4
    solver = PlanSolver("daqp", regularization=1e-2)
    ref = lexicographic(levels + [(np.diag(np.sqrt(tie)), np.zeros(8), np.zeros((0, 8)), np.zeros(0), np.zeros(0))], 8)
    for tick in range(400):
        x, status, msg, _, _ = solver.solve(plan)
        assert status == "solved", msg
        if tick in (0, 399):
            assert level_error(values(levels, x)[1:], values(levels, ref)[1:]) <= 1e-4
            assert np.abs(x - ref).max() <= 1e-10 * (1.0 + np.abs(ref).max())
