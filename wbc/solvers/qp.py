"""One native solver call per tick on a compiled plan (see wbc/plan.py and docs/architecture.md).

Two problem shapes (docs/theory.md §7):

* **one soft level** (equal weights, as TSID): the hard levels' rows are the constraints of one QP,
  ``min ||G_s x - g_s||^2 + eps^2 ||x||^2  s.t.  G_h x = g_h, lo_h <= C_h x <= hi_h``;
* **strict levels**: the lexicographic problem, exact (each level's value to ~1e-8 relative of an
  exact solve, tests/test_lexicographic.py). Under DAQP one hierarchical call on the plan's rows
  rewritten to equal norms per level (:mod:`wbc.solvers.lexicographic`), the tie-break below every
  level; under ProxSuite (and qpsolvers back ends) a cascade of one QP per soft level (each level's
  equalities then held at their achieved values, its inequalities relaxed by their optimal slack;
  Kanoun et al. 2011), held exactly under ProxSuite, with the tie-break as a last QP. The per-level
  DAQP cascade (hold band, proximal term, elastic retry) stays as the fallback of a hierarchy DAQP
  does not solve.

Back ends (one layer, :mod:`wbc.solvers.backends`): ``"daqp"`` (the default: measured fastest at
equal accuracy, benchmarks/RESULTS.md), ``"proxsuite"`` (persistent ``proxqp.dense.QP`` objects,
updated and warm-started each tick) and ``"qpsolvers:<name>"`` (any solver qpsolvers finds
installed; a failed cascade level is retried with DAQP, as under ProxSuite). Every
call has an iteration cap and (DAQP) a time cap. After the solve the hard rows are checked against
the buffers (``G_h x`` against the bounds, to ``hard_tol``). A result that misses them, or a level no
back end solved: first the hard rows' least-violation point (one DAQP call) decides "infeasible"
(with the culprit named); if they can be met to ``hard_tol`` but the first level failed, that level
is solved again with the hard rows widened to include that point (an elastic mode); otherwise the
other back end, then the reference hierarchy (:class:`~wbc.solvers.hqp.HierarchicalQP`, nested
nullspaces) solve the same rows, all within one time budget. The status is never better than
this check. Under DAQP a failed level is left to the reference, not retried with ProxSuite, whose
results vary with the heap layout (so that a seeded run reruns bit for bit; see ``_cascade``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..plan import BIG, Plan
from ..solution import RowSnapshot, worst_group
from .backends import NATIVE, QPBackend, QPResult, QPSettings, check_backend, make_backend
from .hqp import HierarchicalQP, LevelRows, _lapack
from .lexicographic import DaqpHierarchy

BACKENDS = NATIVE  # (and "qpsolvers:<name>", see wbc.solvers.backends)
HOLD = 1e-9  # relative band within which the cascade holds a solved level's rows
CASCADE_PROX = 1e-10  # proximal weight toward the level above's solution (see PlanSolver._cascade)
WARM_ITER = 100  # iteration cap of a warm-started DAQP call (warm starts need 1-20; then a cold start)
ELASTIC = 1e-2  # the hard inequalities' widening, in units of hard_tol, when DAQP calls them infeasible
RETRY_PROX = 1e-6  # the same, on a DAQP retry of a level it failed (degenerate held rows)
HIER_ITER = 200  # iteration cap of a hierarchical DAQP call (solo12's 3 levels take 4-16)
HIER_SKIP = 50  # ticks of a plan solved by the cascade after its hierarchy failed (see _call)


class LeastViolation(NamedTuple):
    """The hard rows' point of least squared violation (equalities, then inequalities)."""

    x: np.ndarray
    Gx: np.ndarray  #: ``plan.G @ x``, all rows
    worst: str  #: the hard row group it violates most
    violation: float  #: by how much (in that group's units)


class PlanOutcome(NamedTuple):
    """One :meth:`PlanSolver.solve` of a plan's buffers: the answer and what the
    :class:`~wbc.solution.Solution` needs of it."""

    x: np.ndarray  #: the variables (the least-violation point when "infeasible"; zeros if not finite)
    status: str  #: "solved", "degraded", "infeasible" or "failed" (wbc.solution.STATUSES)
    message: str  #: "" when solved, else what went wrong (the back ends, the worst row group)
    iterations: int  #: the back ends' iterations, all calls of the solve
    snapshot: RowSnapshot  #: G x and the bounds, for the per-level reports


class _CascadeQP(NamedTuple):
    """One cascade level's QP ``min 1/2 y^T H y + f^T y, lo <= A y <= hi`` (DAQP senses), over
    y = (x, w) with p slack variables w (p = 0: y = x)."""

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    sense: np.ndarray
    p: int


class _LevelOutcome(NamedTuple):
    """A cascade level's solve (:meth:`PlanSolver._solve_level`)."""

    y: np.ndarray
    ok: bool
    iterations: int
    hard_infeasible: bool  #: the first level failed and the hard rows cannot be met


@dataclass(slots=True)
class LevelsAnswer:
    """One back end's answer on a plan's rows (:meth:`PlanSolver._call`: the one QP, the DAQP
    hierarchy or the cascade; or the reference's), then its hard-row check
    (:meth:`PlanSolver._check`). (A slots dataclass, not a NamedTuple: made on every solve, in
    half the time.)"""

    x: np.ndarray  #: (n,) the variables
    ok: bool  #: the back end (every level of the cascade above a skipped one) reports an optimum
    iterations: int  #: the back ends' iterations, all calls behind x
    method: str  #: the back ends behind x, e.g. "daqp", "proxsuite+daqp" (see :func:`_methods`)
    level_methods: dict[int, str]  #: soft level -> the back end behind it ("skipped": none); {}: one QP
    skipped: list[int]  #: the soft levels no back end solved (kept at the levels above's optimum)
    Gx: np.ndarray | None = None  #: (m,) ``plan.G @ x``, all rows (set by the check; the Solution keeps it)
    hard_violation: float = np.inf  #: the largest violation of a hard row (set by the check; inf: x not finite)


@dataclass(slots=True)
class _QPAnswer:
    """One QP of a cascade level, or the tie-break, with one back end."""

    x: np.ndarray  #: the QP's variables, (n,) or (n + p,) with a level's slacks
    ok: bool  #: solved (DAQP exit flag 1; elsewhere the back end's optimum, finite)
    iterations: int  #: all calls behind x (warm start, cold start, proximal retry)


class ReferenceAnswer(NamedTuple):
    """The reference hierarchy on the plan's rows (:meth:`PlanSolver._reference`)."""

    x: np.ndarray | None  #: (n,) its answer; None if it did not solve the plan (or x is not finite)
    failed: list[int]  #: the soft levels it did not solve


@dataclass(slots=True)
class StrictLevels:
    """The strict-levels part of a :class:`PlanWorkspace` (two soft levels or more): the cascade's
    held rows (level k holds the plan's rows ``G[:start_k]``, whose bounds and senses change as the
    levels above are solved: fixed or relaxed) and the one-call DAQP hierarchy. m: the plan's rows."""

    cas_lo: np.ndarray  #: (m,) the held rows' lower bounds (a copy of plan.lo at each cascade's start)
    cas_hi: np.ndarray  #: (m,) their upper bounds
    cas_sense: np.ndarray  #: (m,) int32, their DAQP senses (5: equality, 0: inequality)
    eye_prox: np.ndarray  #: (n, n) CASCADE_PROX I, a level's proximal term
    tie: np.ndarray  #: (n,) the tie-break's weights eps^2 + plan.tiebreak, below every level
    hier: DaqpHierarchy  #: the strict levels in one DAQP call (wbc.solvers.lexicographic)
    hier_skip: int = 0  #: ticks left before the hierarchy is tried again (see PlanSolver._call)
    last_free: bool | None = None  #: the last level leaves variables untouched (None: not checked yet)


@dataclass(slots=True)
class PlanWorkspace:
    """What :class:`PlanSolver` keeps per plan (made once by :meth:`build`, preallocated): the
    buffers of the one QP or of the strict levels, the warm starts, and one solve's transient
    state (reset by :meth:`PlanSolver.solve`). n: the plan's variables, mh: its hard rows."""

    plan: Plan  #: the plan it belongs to
    mh: int  #: the hard rows, rows [:mh] (the constraints of every QP)
    soft: list[int]  #: the soft levels, in order
    H: np.ndarray  #: (n, n) the Hessian of the one QP or of the cascade level being solved
    f: np.ndarray  #: (n,) its linear term
    eye_eps: np.ndarray  #: (n, n) diag(eps^2 + plan.tiebreak), the tie-break's Hessian
    sense_h: np.ndarray  #: (mh,) int32, a copy of the hard rows' senses
    lo_h: np.ndarray  #: (mh,) a view of plan.lo[:mh]
    hi_h: np.ndarray  #: (mh,) a view of plan.hi[:mh]
    hbuf: np.ndarray  #: (mh,) scratch of the hard-row check
    soft_rows: slice  #: the one QP's objective rows, [mh, m) (one soft level or none)
    levels: StrictLevels | None  #: two soft levels or more; None: one QP
    x_prev: np.ndarray | None = None  #: (n,) the last answer that met the hard rows (the one QP's start)
    #: a DAQP QP's key ("one", or the cascade level k) -> its last multipliers, (rows,) (warm starts)
    lam: dict[str | int, np.ndarray] = field(default_factory=dict)
    least_violation: LeastViolation | None = None  #: this solve's least-violation point (or None)
    least_violation_done: bool = False  #: whether this solve computed it (it is None when it failed)

    @classmethod
    def build(cls, plan: Plan, regularization: float) -> PlanWorkspace:
        """The workspace of ``plan`` (``regularization``: the solver's eps).

        Raises:
            InputError: a hard level after a soft one."""
        L = plan.n_levels
        soft = [k for k in range(L) if not plan.level_hard[k]]
        mh = int(plan.level_start[soft[0]]) if soft else int(plan.level_start[-1])
        if soft and any(plan.level_hard[k] for k in range(soft[0], L)):
            raise InputError("hard levels must come before the soft ones")
        n, m = plan.n, int(plan.level_start[-1])
        eye_eps = np.diag(regularization ** 2 + plan.tiebreak)
        levels = None
        if len(soft) > 1:
            tie = np.diag(eye_eps).copy()
            levels = StrictLevels(np.zeros(m), np.zeros(m), plan.sense.copy(), CASCADE_PROX * np.eye(n), tie,
                                  DaqpHierarchy(mh, n, [plan.level_rows(k) for k in soft], plan.sense, tie))
        return cls(plan, mh, soft, np.zeros((n, n)), np.zeros(n), eye_eps, plan.sense[:mh].copy(),
                   plan.lo[:mh], plan.hi[:mh], np.zeros(mh), slice(mh, m), levels)


class PlanSolver:
    """Solves a :class:`~wbc.plan.Plan`'s buffers in place (one native call per tick).

    ``regularization``: eps of an optional tie-break ``eps^2 ||x||^2``: with one soft level inside its
    QP (a bias of order eps^2 / (smallest row weight) on the objective, as TSID's weighted QP);
    with strict levels below every level (it picks the point of the optimal set and changes no
    level's value; it does not trade a level's accuracy for a smaller x near a singularity, where
    the hard rows bound x); 0 by default. The plan adds its own tie-break
    on the contact forces (``plan.tiebreak``: 1e-10 / N^2, against the force regularisation's 1e-5:
    it spreads a sole's internal corner forces, which no row determines). A Hessian that is still
    only semidefinite (joints no task covers) makes DAQP retry with proximal-point iterations
    (eps_prox 1e-8: exact, but on a Talos stance QP 2942 iterations / 13.8 ms against 26 / 0.1 ms
    with the force tie-break; DAQP's own default proximal setting stopped 1.6e-8 above the
    optimum). ProxSuite handles semidefinite Hessians with its proximal ALM. ``hard_tol``: the largest violation of
    a hard row (absolute, in the row's units) that still counts as "met". ``max_iter``: the
    iteration cap of each back-end call (ProxSuite: min(max_iter, 200) outer and 50 inner ones);
    ``time_limit`` (s): the budget of one ``solve``, fallbacks included, in CPU time of the calling
    thread (``time.thread_time``): no fallback starts once it is spent, and every back-end call has
    its iteration cap, so a tick is bounded whatever the state (a failing tick then returns "failed"
    and the controller its safe command). CPU time, not wall time, so that one state gives one result
    on a loaded machine too: with a wall-clock budget the same G1 push run fell at 3.93 s in one run
    and 4.67 s in another, and G1 stand_push fell in 2 of 8 runs at load ~4. (DAQP's own wall-clock
    limit is set to 10 x the budget, a guard against a starved process only.)
    """

    def __init__(self, backend: str = "daqp", *, regularization: float = 0.0, hard_tol: float = 1e-5,
                 max_iter: int = 2000, time_limit: float = 0.05, primal_tol: float = 1e-9):
        check_backend(backend)
        if not (regularization >= 0 and hard_tol > 0 and max_iter > 0 and time_limit > 0):
            raise InputError("hard_tol, max_iter and time_limit must be positive, regularization >= 0")
        self.backend = backend
        self.regularization = float(regularization)
        self.hard_tol = float(hard_tol)
        self.max_iter = int(max_iter)
        self.time_limit = float(time_limit)
        self.primal_tol = float(primal_tol)
        self.last_method = ""
        self.last_level_methods: list[str] | None = None  # the back end of each level of the last answer
        self._deadline = 0.0
        self._settings = QPSettings.for_plan(self.max_iter, self.primal_tol, self.time_limit)
        self._backends: dict[str, QPBackend] = {}
        self._qp_daqp = self._backend("daqp")  # (the least-violation check and the fallbacks use DAQP)
        # strict levels under DAQP: one hierarchical call (wbc/solvers/lexicographic.py), with the
        # settings of the other DAQP calls
        self._daqp_solve = self._qp_daqp._solve
        self._hier_kw = dict(self._qp_daqp._kw, iter_limit=min(self.max_iter, HIER_ITER))
        self._backend(backend)  # (a qpsolvers solver that is not installed: an InputError now)
        self._key: Plan | None = None
        self._ws: PlanWorkspace | None = None  # the workspace of self._key
        self._wss: dict[int, PlanWorkspace] = {}  # of the plans seen (a formulation caches its plans)
        _lapack()  # the reference fallback's LAPACK, imported now rather than on a failing tick

    # ------------------------------------------------------------------ workspace per plan
    def _setup(self, plan: Plan) -> PlanWorkspace:
        """The workspace of ``plan``: the last one, one of the last 64 plans seen, or a new one."""
        if self._key is plan:
            return self._ws
        ws = self._wss.get(id(plan))
        if ws is not None and ws.plan is plan:
            self._key, self._ws = plan, ws
            if ws.levels is not None:
                ws.levels.hier.restart()  # (another plan was solved since: its last answers are not the last ticks')
            return ws
        ws = PlanWorkspace.build(plan, self.regularization)
        if len(self._wss) >= 64:
            self._wss.pop(next(iter(self._wss)))
        self._wss[id(plan)] = ws
        self._key, self._ws = plan, ws
        return ws

    # ------------------------------------------------------------------ solve
    def solve(self, plan: Plan) -> PlanOutcome:
        """Solve the plan's current buffers (see the module docstring for the fallbacks and the
        hard-row check behind the status).

        Returns:
            The :class:`PlanOutcome` (x, status, message, iterations, row snapshot)."""
        ws = self._setup(plan)
        ws.least_violation, ws.least_violation_done = None, False  # (computed on a failure path, once per solve)
        self._deadline = time.thread_time() + self.time_limit
        ans = self._check(plan, ws, self._call(self.backend, plan, ws))  # the answer kept
        it = ans.iterations  # (all calls of the solve, also the answers not kept)
        infeasible = self._infeasible(plan, ws) if not ans.ok or ans.hard_violation > self.hard_tol else None

        def unsolved() -> bool:  # no x that meets the hard rows yet
            return not ans.ok or ans.hard_violation > self.hard_tol

        def unfinished() -> bool:
            return infeasible is None and bool(ans.skipped or unsolved()) and self._left() > 0

        # the fallbacks: the other back end, then the nested-nullspace reference on the same rows
        # (degenerate held sets, dependent rows at an active vertex, that both active-set and ALM
        # back ends miss). (The reference first was tried and measured: on 46 of 800 ticks of a
        # mobile manipulator it held a hard equality to 4.6e-8 where ProxSuite holds it to 1e-9.)
        other = "proxsuite" if self.backend == "daqp" else "daqp"
        for step in (other, "hqp"):
            if not unfinished():
                break
            if step == "hqp":
                ref = self._reference(plan)
                if ref.x is None:
                    ans.method = f"{ans.method}>hqp(failed)"
                    continue
                ans_r = self._check(plan, ws, LevelsAnswer(ref.x, True, ans.iterations, f"{ans.method}>hqp",
                                                            {k: "hqp" for k in ws.soft}, ref.failed))
                if ans_r.hard_violation <= self.hard_tol and (len(ref.failed) < len(ans.skipped) or unsolved()):
                    ans = ans_r
                continue
            if not unsolved():
                continue  # only skipped levels: the reference below takes them (see _cascade)
            ans2 = self._check(plan, ws, self._call(step, plan, ws))
            it += ans2.iterations
            if ans2.ok and ans2.hard_violation <= self.hard_tol and (len(ans2.skipped) < len(ans.skipped)
                                                                     or unsolved()):
                ans2.method = f"{ans.method}>{ans2.method}"
                ans = ans2
        return self._outcome(plan, ws, ans, it, infeasible)

    def _outcome(self, plan: Plan, ws: PlanWorkspace, ans: LevelsAnswer, iterations: int,
                 infeasible: LeastViolation | None) -> PlanOutcome:
        """The :class:`PlanOutcome` of the answer kept (``ans``, checked): "solved" or
        "degraded" if it meets the hard rows, else "infeasible" (``infeasible``: their
        least-violation point) or "failed"; records ``last_method`` and ``last_level_methods``."""
        # e.g. "daqp", "proxsuite+daqp" (a level ProxSuite failed was solved by DAQP), "daqp>proxsuite"
        # (a fallback of the whole solve), "daqp>hqp"; per level: self.last_level_methods
        method, lm = ans.method, ans.level_methods
        self.last_method = method
        self.last_level_methods = [lm.get(k, "") for k in range(plan.n_levels)] if lm else None
        snap = RowSnapshot(ans.Gx, plan.lo.copy(), plan.hi.copy(), plan.level_names, plan.level_hard,
                           plan.level_start, plan.level_neq, plan.groups, self.hard_tol, self.last_level_methods)
        x = ans.x
        if ans.ok and ans.hard_violation <= self.hard_tol:
            ws.x_prev = x
            if ans.skipped:
                names = ", ".join(repr(plan.level_names[k]) for k in ans.skipped)
                return PlanOutcome(x, "degraded", (f"no back end solved level(s) {names}: kept the optimum "
                                                   "of the levels above there (hard rows hold)"), iterations, snap)
            return PlanOutcome(x, "solved", "", iterations, snap)
        if infeasible is not None:
            snap.Gx = infeasible.Gx
            return PlanOutcome(infeasible.x, "infeasible", (
                f"the hard rows cannot be met ({method}): worst row group {infeasible.worst!r} "
                f"violated by {infeasible.violation:.3g}"), iterations, snap)
        if not np.all(np.isfinite(x)):
            x = np.zeros(plan.n)
        return PlanOutcome(x, "failed", (f"the QP back ends ({method}) found no solution within "
                                         f"{self.max_iter} iterations / {self.time_limit:g} s"), iterations, snap)

    def _infeasible(self, plan: Plan, ws: PlanWorkspace) -> LeastViolation | None:
        """The least-violation point (:meth:`_least_violation`) if the hard rows cannot be met to
        ``hard_tol``, else None. Asked before any slower fallback: a hard infeasibility (a pushed
        robot's friction cones against its torque limits) is the same for every back end, and
        ProxSuite ran 600 iterations (~10 ms) on each such level before this check came first."""
        lv = self._least_violation(plan, ws)
        return lv if lv is not None and lv.violation > self.hard_tol else None

    def _left(self) -> float:
        """CPU seconds left of this solve's time budget."""
        return self._deadline - time.thread_time()

    def _backend(self, name: str) -> QPBackend:
        """The back end ``name`` of this solver (made once, with this solver's settings)."""
        b = self._backends.get(name)
        if b is None:
            b = self._backends[name] = make_backend(name, self._settings)
        return b

    def _check(self, plan: Plan, ws: PlanWorkspace, ans: LevelsAnswer) -> LevelsAnswer:
        """The check behind every "solved": sets ``ans.Gx`` (G x) and ``ans.hard_violation`` (the
        largest violation of a hard row; inf if x is not finite); returns ``ans``."""
        x = ans.x
        ans.Gx = Gx = plan.G @ x  # (a new array: the Solution's diagnostics keep it)
        mh = ws.mh
        if not mh:
            ans.hard_violation = 0.0 if np.all(np.isfinite(x)) else np.inf
            return ans
        g, buf = Gx[:mh], ws.hbuf
        np.subtract(ws.lo_h, g, out=buf)
        v = float(buf.max())
        np.subtract(g, ws.hi_h, out=buf)
        v = max(v, float(buf.max()))
        ans.hard_violation = v if v == v else np.inf
        return ans

    def _call(self, backend: str, plan: Plan, ws: PlanWorkspace) -> LevelsAnswer:
        """One back end on the plan: the one QP, or the strict levels (under DAQP the hierarchy,
        else or when it fails the cascade, whose answer names the back end behind each soft level:
        it retries a level ProxSuite failed with DAQP)."""
        lv = ws.levels
        if lv is None:
            return self._one_qp(backend, plan, ws)
        if backend == "daqp" and lv.hier_skip <= 0:
            r = lv.hier.solve(self._daqp_solve, plan.G, plan.lo, plan.hi, self._hier_kw)
            if r.ok:
                return LevelsAnswer(r.x, True, r.iterations, "daqp", {k: "daqp" for k in ws.soft}, [])
            # (DAQP's hierarchy failed, or missed the hard rows: the per-level cascade and its
            # retries, then the fallbacks of solve; the hierarchy is tried again HIER_SKIP ticks
            # later: on Talos balance it failed on 58 of 101 calls, each up to its iteration cap)
            lv.hier_skip = HIER_SKIP
            ans = self._cascade(backend, plan, ws)
            ans.iterations += r.iterations
            return ans
        lv.hier_skip -= 1
        return self._cascade(backend, plan, ws)

    # ------------------------------------------------------------------ one QP
    def _one_qp(self, backend: str, plan: Plan, ws: PlanWorkspace) -> LevelsAnswer:
        """The one QP ``min ||G_s x - g_s||^2 + x^T diag(eps^2 + plan.tiebreak) x`` over the hard
        rows (its method is the back end's for every level: no ``level_methods``)."""
        G, s, mh = plan.G, ws.soft_rows, ws.mh
        Gs = G[s]
        H, f = ws.H, ws.f
        np.dot(Gs.T, Gs, out=H)
        H += ws.eye_eps
        np.dot(Gs.T, plan.hi[s], out=f)
        np.negative(f, out=f)
        if backend == "daqp":
            r = self._daqp("one", H, f, G[:mh], plan.lo[:mh], plan.hi[:mh], ws.sense_h, ws.x_prev)
            return LevelsAnswer(r.x, r.ok, r.iterations, "daqp", {}, [])
        # (ProxSuite: warm-started from its own last solution of this plan's QP)
        r = self._backend(backend).solve(H, f, G[:mh], plan.lo[:mh], plan.hi[:mh], ws.sense_h, key=(id(plan), "one"))
        return LevelsAnswer(r.x, r.ok, r.iterations, r.method, {}, [])

    # ------------------------------------------------------------------ strict levels
    def _cascade(self, backend: str, plan: Plan, ws: PlanWorkspace) -> LevelsAnswer:
        """Strict levels, one QP per soft level (Kanoun et al. 2011; Escande et al. 2014):

            level k:  min ||G_k^eq x - g_k||^2 + ||w||^2 + eps^2 ||x||^2 + rho^2 ||x - x_(k-1)||^2
                      s.t. the hard rows; the equality rows of the levels above at their achieved
                      values; their inequalities relaxed to include their achieved point;
                      lo_k <= C_k x - w <= hi_k (the level's own inequalities, slack w).

        rho^2 = CASCADE_PROX (1e-10) on every level but the last, and on the last one when its rows
        leave variables untouched (a posture level under a floating base): a level of a few rows
        leaves most of x free, and this keeps its Hessian definite (DAQP without proximal
        iterations: on a Talos 3-level stack those took up to 2000 iterations per level; on the G1
        walk, whose posture level leaves the base free, the tick was 10 ms median and 0.7 ms with
        the term) by staying near the level above's solution, which shifts the level's optimum by
        ~1e-10 / sigma^2 relative (sigma: the level's smallest singular value; the test tolerance is
        1e-5). (On every last level it cost accuracy elsewhere: a mobile manipulator's hard rolling
        constraint held to 1.4e-8 instead of 1e-9.)

        A level the back end does not solve is skipped (kept at the levels above's optimum) and
        left to the reference hierarchy in :meth:`solve`; under ProxSuite it is first retried with
        DAQP. Under DAQP it is not retried with ProxSuite: ProxSuite's results vary at the rounding
        level with the process's heap layout (the same QP, bit for bit, took 599 or 635 iterations
        in fresh ``QP`` objects, 27 and 13 times in 40), so on the push-recovery sweep 66 of 120
        seeded runs came out different on a rerun, each through a tick that reached ProxSuite.
        With this rule, the elastic retry of :meth:`_widen_hard` and the infeasibility check
        first, 117 of 120 are bit-identical on a rerun (benchmarks/RESULTS.md); the other 3 (two
        fell both times, one fell once) have ticks where DAQP's result missed the hard rows (by
        1.4e-5 on a friction row) and ProxSuite solved them in :meth:`solve`. A
        push run's 1-2 ticks in 3000 that ProxSuite rescued here can be "degraded" instead (hard
        rows held, the levels above optimal).

        The held rows of level k are the plan's rows G[:start_k] (a view): only their bounds change.
        Under DAQP this cascade is the fallback of the hierarchical call (:meth:`_call`); DAQP's
        ``break_points`` hierarchy on the plan's rows as they are solves the row-normalised problem
        (up to 17% off on random stacks), hence the equal-norm rewrite of
        :mod:`wbc.solvers.lexicographic`.

        ``exact`` (ProxSuite): no eps^2 in a level and no hold band (:meth:`_hold_level`); the
        proximal term is re-anchored at each level's answer and solved again (bias (rho^2/sigma^2)^2),
        and the tie-break eps^2 ||x||^2 + plan.tiebreak is one more QP over the optimal set
        (:meth:`_tie_break`): a lower level cannot change a higher level's value."""
        n = plan.n
        exact = backend == "proxsuite"  # (see the docstring: held exactly, the tie-break last)
        lv = ws.levels
        np.copyto(lv.cas_lo, plan.lo)
        np.copyto(lv.cas_hi, plan.hi)
        np.copyto(lv.cas_sense, plan.sense)
        x = np.zeros(n)
        it_total = 0
        first, last = ws.soft[0], ws.soft[-1]
        used: dict[int, str] = {}  # level -> the back end that solved it ("skipped": none did)
        skipped: list[int] = []
        for k in ws.soft:
            eqs, ins = plan.level_rows(k)
            out = self._cascade_level(backend, plan, ws, k, k == last, eqs, ins, x, used)
            it_total += out.iterations
            if out.hard_infeasible:  # they cannot be met: no back end helps
                return LevelsAnswer(x, False, it_total, _methods(used, backend), used, skipped)
            if out.ok:
                x = out.y[:n]
            else:  # kept at the levels above's optimum
                used[k] = "skipped"
                if k == first:  # nothing above: no feasible point known yet
                    return LevelsAnswer(x, False, it_total, _methods(used, backend), used, skipped)
                skipped.append(k)
            self._hold_level(plan, ws, eqs, ins, x, exact)
        if exact:
            tb = self._tie_break(backend, plan, ws, x)
            x = tb.x
            it_total += tb.iterations
        return LevelsAnswer(x, True, it_total, _methods(used, backend), used, skipped)

    def _cascade_level(self, backend: str, plan: Plan, ws: PlanWorkspace, k: int, is_last: bool, eqs: slice,
                       ins: slice, x: np.ndarray, used: dict[int, str]) -> _LevelOutcome:
        """Level k of the cascade (its rows ``eqs``, ``ins``; ``x``: the levels above's answer):
        its objective and QP, solved with its retries (:meth:`_solve_level`); under ProxSuite
        (``exact``) solved again with the proximal term re-anchored at the answer."""
        n = plan.n
        exact = backend == "proxsuite"
        s0 = int(plan.level_start[k])
        self._level_objective(plan, ws, is_last, eqs, x, exact)
        qp = self._level_problem(plan, ws, s0, ins)
        out = self._solve_level(backend, plan, ws, k, qp, s0, x, used)
        if exact and out.ok and not out.hard_infeasible:
            # the proximal term re-anchored at the answer: a second proximal-point step, its bias
            # (rho^2 / sigma^2)^2 instead of rho^2 / sigma^2 (ProxSuite alone, on a level that
            # leaves directions free, returned |x| = 2e16 along them: IK on panda)
            qp.f[:n] -= CASCADE_PROX * (out.y[:n] - x)
            out2 = self._solve_level(backend, plan, ws, k, qp, s0, out.y[:n], used)
            if out2.ok:
                out = out2._replace(iterations=out.iterations + out2.iterations)
        return out

    def _level_objective(self, plan: Plan, ws: PlanWorkspace, is_last: bool, eqs: slice, x: np.ndarray,
                         exact: bool = False) -> None:
        """The cascade level's objective into ``ws.H``, ``ws.f``: H = G_k^T G_k + eps^2 I
        (+ rho^2 I), f = -G_k^T g_k (- rho^2 x), rho^2 = CASCADE_PROX on every level but the last
        and on a last level that leaves variables free (see :meth:`_cascade`); ``exact``: the level's
        own objective and the proximal term on every level (no eps^2: the tie-break comes last,
        :meth:`_tie_break`; the term is then re-anchored at the level's answer, see :meth:`_cascade`)."""
        G = plan.G
        H, f = ws.H, ws.f
        Ge = G[eqs]
        np.dot(Ge.T, Ge, out=H)
        np.dot(Ge.T, plan.hi[eqs], out=f)
        np.negative(f, out=f)
        if not exact:
            H += ws.eye_eps
        if exact or not is_last or self._last_level_free(plan, ws, eqs):
            # stay near the level above's solution (a definite H, see the docstring)
            H += ws.levels.eye_prox
            f -= CASCADE_PROX * x

    def _level_problem(self, plan: Plan, ws: PlanWorkspace, s0: int, ins: slice) -> _CascadeQP:
        """The cascade level's QP: its objective (``ws.H``, ``ws.f``), the held rows
        G[:s0] with the cascade's bounds and senses (views), and the level's own inequalities
        ``lo <= C_k x - w <= hi`` with their slack variables w (identity Hessian) appended."""
        n = plan.n
        G, lo, hi = plan.G, plan.lo, plan.hi
        lv = ws.levels
        clo, chi, csense = lv.cas_lo, lv.cas_hi, lv.cas_sense
        H, f = ws.H, ws.f
        p = ins.stop - ins.start
        if p == 0:
            return _CascadeQP(H, f, G[:s0], clo[:s0], chi[:s0], csense[:s0], 0)
        A = np.zeros((s0 + p, n + p))
        A[:s0, :n] = G[:s0]
        A[s0:, :n] = G[ins]
        A[s0:, n:] = -np.eye(p)
        l_ = np.concatenate([clo[:s0], lo[ins]])
        u_ = np.concatenate([chi[:s0], hi[ins]])
        sn = np.concatenate([csense[:s0], np.zeros(p, dtype=np.int32)])
        Hq = np.zeros((n + p, n + p))
        Hq[:n, :n] = H
        Hq[n:, n:] = np.eye(p)
        fq = np.concatenate([f, np.zeros(p)])
        return _CascadeQP(Hq, fq, A, l_, u_, sn, p)

    def _solve_level(self, backend: str, plan: Plan, ws: PlanWorkspace, k: int, qp: _CascadeQP, s0: int,
                     x: np.ndarray, used: dict[int, str]) -> _LevelOutcome:
        """One cascade level with ``backend``, then its retries: on the first level (only the hard
        rows constrain it) the least-violation check (``hard_infeasible``: they cannot be met) and,
        under DAQP, the elastic retry with the hard rows widened (:meth:`_widen_hard`); under
        another back end, DAQP on the level. Records the back end behind it in ``used``."""
        r = self._level_qp(backend, plan, k, qp, x)
        used[k] = backend
        it_total = r.iterations
        if not r.ok and k == ws.soft[0]:  # its only constraints are the hard rows
            lv = self._least_violation(plan, ws)
            if lv is not None and lv.violation > self.hard_tol:
                return _LevelOutcome(r.x, False, it_total, True)
            if backend == "daqp" and lv is not None and self._widen_hard(plan, ws, lv.x):
                # (under ProxSuite a failed level is retried with DAQP below instead)
                if qp.p:  # (the level's own bounds are copies of the held ones)
                    held = ws.levels
                    qp.lo[:s0], qp.hi[:s0], qp.sense[:s0] = held.cas_lo[:s0], held.cas_hi[:s0], held.cas_sense[:s0]
                r = self._level_qp(backend, plan, k, qp, lv.x)
                it_total += r.iterations
        if not r.ok and backend != "daqp":  # DAQP on this level (ProxSuite's ALM can stall)
            # (held exactly under ProxSuite: DAQP's active set needs the HOLD band there)
            qp_d = _banded(ws.mh, s0, qp) if backend == "proxsuite" else qp
            r = self._level_qp("daqp", plan, k, qp_d, x)
            it_total += r.iterations
            used[k] = "daqp"
        return _LevelOutcome(r.x, r.ok, it_total, False)

    def _hold_level(self, plan: Plan, ws: PlanWorkspace, eqs: slice, ins: slice, x: np.ndarray,
                    exact: bool = False) -> None:
        """Hold a solved cascade level for the levels below: its equalities at the achieved values
        and its inequalities relaxed to include x, each within a band of HOLD (1e-9 (1 + |value|)),
        in the cascade's bounds (``ws.levels.cas_lo``, ``cas_hi``; the equalities' senses free).
        ``exact``: no band (the equalities held as equalities at G_k x, the inequalities in
        ``[min(lo, C_k x), max(hi, C_k x)]``), so the optimal set of the level is held as it is:
        G_k x and the level's slack are unique at its optimum (its objective is strictly convex in
        them), and the levels below then keep the level's value to the back end's accuracy."""
        # held rows that are dependent on each other or on active inequalities (a reach task along
        # a collision normal) made DAQP's active set declare the next level infeasible when held exactly
        # (ProxSuite's proximal ALM takes dependent equality rows as they are)
        G, lo, hi = plan.G, plan.lo, plan.hi
        held = ws.levels
        clo, chi = held.cas_lo, held.cas_hi
        e = G[eqs] @ x
        if exact:
            clo[eqs] = e
            chi[eqs] = e
            held.cas_sense[eqs] = 5
            if ins.stop > ins.start:
                c = G[ins] @ x
                np.minimum(lo[ins], c, out=clo[ins])
                np.maximum(hi[ins], c, out=chi[ins])
            return
        band = HOLD * (1.0 + np.abs(e))
        np.subtract(e, band, out=clo[eqs])
        np.add(e, band, out=chi[eqs])
        held.cas_sense[eqs] = 0
        if ins.stop > ins.start:
            c = G[ins] @ x
            band = HOLD * (1.0 + np.abs(c))
            np.minimum(lo[ins], c - band, out=clo[ins])
            np.maximum(hi[ins], c + band, out=chi[ins])

    def _tie_break(self, backend: str, plan: Plan, ws: PlanWorkspace, x: np.ndarray) -> _QPAnswer:
        """Below every level (the exact cascade): min 1/2 x^T diag(t) x, t = eps^2 + plan.tiebreak,
        over the held rows of all levels (the optimal set; one more QP). Its x is ``x`` unchanged
        if t is zero or the QP fails (the levels' values hold at x either way)."""
        held = ws.levels
        t = held.tie
        if not np.any(t > 0.0) or self._left() <= 0:
            return _QPAnswer(x, True, 0)
        H = ws.H
        np.divide(ws.eye_eps, t.max(), out=H)  # (scaled to 1: eps^2 = 1e-12 made ProxSuite run off to 3e16)
        r = self._backend(backend).solve(H, np.zeros(plan.n), plan.G, held.cas_lo, held.cas_hi, held.cas_sense,
                                         x0=x, key=(id(plan), "tie"))
        if r.ok and np.all(np.isfinite(r.x)):
            return _QPAnswer(r.x, True, r.iterations)
        return _QPAnswer(x, False, r.iterations)

    def _widen_hard(self, plan: Plan, ws: PlanWorkspace, xs: np.ndarray) -> bool:
        """Widen the cascade's held hard rows (``ws.levels.cas_lo``, ``cas_hi``, ``cas_sense``), for
        this solve, to include the point ``xs``: every hard inequality, and every equality ``xs``
        misses, to ``[min(lo, G xs), max(hi, G xs)]`` plus ``HOLD (1 + |G xs|)`` on each side, or
        for an inequality ``ELASTIC hard_tol`` (1e-7 in the row's units by default) if larger: an
        elastic mode (Nocedal & Wright 2006, §18.3) well inside the ``hard_tol`` the result is
        checked against. (Equalities get the HOLD band only: a mobile manipulator's rolling
        constraint is held to 2e-9, and a 1e-7 band showed as a 1e-7 sideways slip.)

        Used on the cascade's first level, whose only constraints are the hard rows, with ``xs``
        their least-violation point: DAQP, held to 1e-9, calls them infeasible at degenerate
        vertices where that point meets them to well within ``hard_tol`` (a pushed solo12's
        friction pyramids at their apex beside torque limits: least violation 3e-11 to 2e-8 in
        the push-recovery sweep). ProxSuite used to be asked next; its result varies with the heap
        layout, so such a seeded run differed from its rerun (see :meth:`_cascade`). Returns
        whether a row was widened (then the level is solved again, from ``xs``)."""
        mh = ws.mh
        g = plan.G[:mh] @ xs
        ineq = plan.sense[:mh] != 5
        rows = (g < plan.lo[:mh]) | (g > plan.hi[:mh]) | ineq
        if not rows.any():
            return False
        g = g[rows]
        band = HOLD * (1.0 + np.abs(g))
        np.maximum(band, ELASTIC * self.hard_tol, out=band, where=ineq[rows])
        held = ws.levels
        held.cas_lo[:mh][rows] = np.minimum(plan.lo[:mh][rows], g) - band
        held.cas_hi[:mh][rows] = np.maximum(plan.hi[:mh][rows], g) + band
        held.cas_sense[:mh][rows] = 0  # (an equality missed: the band between its target and x)
        return True

    def _last_level_free(self, plan: Plan, ws: PlanWorkspace, eqs: slice) -> bool:
        """Whether the last level leaves variables that no row of it (nor the tie-break) touches,
        i.e. its Hessian is only semidefinite (a posture level under a floating base): checked
        once per plan, on the rows' nonzero pattern."""
        held = ws.levels
        if held.last_free is None:
            touched = np.any(plan.G[eqs] != 0.0, axis=0) | (np.diag(ws.eye_eps) > 0)
            held.last_free = bool(not np.all(touched))
        return held.last_free

    def _level_qp(self, backend: str, plan: Plan, k: int, qp: _CascadeQP, x: np.ndarray) -> _QPAnswer:
        """Level k's QP ``qp`` with one back end, started from ``x`` (its slacks from 0); ok: solved
        and finite."""
        H, f, A, lo, hi, sense, p = qp.H, qp.f, qp.A, qp.lo, qp.hi, qp.sense, qp.p
        if backend == "daqp":
            # start from this level's active set of the last tick, else from the level above's
            # solution (feasible for this level's held rows)
            y0 = x if p == 0 else np.concatenate([x, np.zeros(p)])
            r = self._daqp(k, H, f, A, lo, hi, sense, y0)
            y, ok, it = r.x, r.ok, r.iterations
            if not ok and self._left() > 0:
                # "infeasible" / cycling although y0 meets the held rows: a degenerate vertex (more
                # active rows than variables, e.g. a G1 sole's corners at their force bounds with
                # saturated ankles) where the dual of a Hessian conditioned 1e10 misleads the active
                # set; a 1e-6 proximal term conditions it (30 such ticks recorded on a G1 walk at
                # 0.3 m/s: 25 solved by this retry, 0 without it; each miss cost a ProxSuite call,
                # ~6 ms). It biases this level's optimum by ~1e-6 relative. (Also for DAQP's other
                # failure flags: a pushed solo12's level ended with flag 4 after 122 iterations and
                # was solved by this retry, push-recovery sweep run 31, tick 1324.)
                n = x.shape[0]
                H2 = H.copy()
                H2[np.diag_indices(n)] += RETRY_PROX
                f2 = f.copy()
                f2[:n] -= RETRY_PROX * x
                r = self._qp_daqp.solve(H2, f2, A, lo, hi, sense, x0=y0)
                y, ok = r.x, r.flag == 1
                it += r.iterations
        else:
            y0 = x if p == 0 else np.concatenate([x, np.zeros(p)])
            r = self._backend(backend).solve(H, f, A, lo, hi, sense, x0=y0, key=(id(plan), "lvl", k))
            y, ok, it = r.x, r.ok, r.iterations
        return _QPAnswer(y, bool(ok and np.all(np.isfinite(y))), it)

    def _daqp(self, key, H, f, A, lo, hi, sense, x0) -> QPResult:
        """One DAQP solve of the QP ``key`` of the current plan: the last call's result (ok: exit
        flag 1), its iterations those of all calls.

        Warm start: the multipliers of this QP's last solve (their signs give the active set it
        starts from), capped at WARM_ITER iterations; then (no warm start yet, or it failed) a cold
        start from the primal point ``x0`` with the full caps, and proximal iterations if H is only
        semidefinite (flag -5). Measured on a 10 s Talos walk (2 levels): iterations per level median
        7-15 -> 1, tick p99 13.0 -> 5.0 ms; the median barely moves (DAQP's time is mostly its
        factorisation, ~100 us per level). Without the cap, one G1 tick's warm start cycled through
        the whole 50 ms budget (2000 iterations) and left no time for the fallbacks."""
        qp = self._qp_daqp
        lams = self._ws.lam
        lam = lams.get(key)
        r = None
        if lam is not None and lam.shape[0] == A.shape[0]:
            r = qp.solve(H, f, A, lo, hi, sense, dual0=lam, iter_limit=WARM_ITER)
        it = 0 if r is None else r.iterations
        if r is None or r.flag != 1:
            r = qp.solve(H, f, A, lo, hi, sense, x0=x0)
            it += r.iterations
            if r.flag == -5:  # H only semidefinite (a stack that leaves joints free): proximal iterations
                r = qp.solve(H, f, A, lo, hi, sense, x0=x0, prox=(1e-8, 1e-14))
                it += r.iterations
        if r.flag == 1:
            lams[key] = r.lam
        else:  # a failed solve's active set is no start
            lams.pop(key, None)
        return r if it == r.iterations else r._replace(iterations=it)

    def _reference(self, plan: Plan) -> ReferenceAnswer:
        """The plan's rows solved by the reference :class:`~wbc.solvers.hqp.HierarchicalQP` within
        what is left of the time budget (x None if it did not solve them)."""
        levels = []
        for k, name in enumerate(plan.level_names):
            eqs, ins = plan.level_rows(k)
            G = plan.G
            levels.append(LevelRows(name, G[eqs], plan.hi[eqs], np.ones(eqs.stop - eqs.start), G[ins],
                                    plan.lo[ins], plan.hi[ins], hard=bool(plan.level_hard[k])))
        res = HierarchicalQP("daqp", max_iter=200, time_limit=max(self._left(), 1e-4),
                             retry_other=self.backend != "daqp").solve(levels, plan.n)
        if res.status not in ("solved", "degraded") or not np.all(np.isfinite(res.x)):
            return ReferenceAnswer(None, [])
        return ReferenceAnswer(res.x, [k for k, rep in enumerate(res.levels)
                                       if rep.status != "ok" and not plan.level_hard[k]])

    def _least_violation(self, plan: Plan, ws: PlanWorkspace) -> LeastViolation | None:
        """The hard rows' point of least squared violation (equalities, then inequalities; one
        DAQP call), None if there are no hard rows or it did not converge: computed at most once
        per solve (failure path only)."""
        if ws.least_violation_done:
            return ws.least_violation
        res = None
        mh = ws.mh
        if mh:
            eq = plan.sense[:mh] == 5
            rows = np.concatenate([np.flatnonzero(eq), np.flatnonzero(~eq)])
            A = np.vstack([plan.G[:mh][rows], np.eye(plan.n) * self.regularization])
            hi = np.concatenate([plan.hi[:mh][rows], np.zeros(plan.n)])
            lo = np.concatenate([plan.lo[:mh][rows], np.zeros(plan.n)])
            sense = np.concatenate([plan.sense[:mh][rows], np.full(plan.n, 5, dtype=np.int32)])
            ne = int(eq.sum())
            bp = np.unique(np.array([b for b in (ne, mh) if b > 0] + [mh + plan.n], dtype=np.int32))
            x = self._qp_daqp.least_squares(A, np.maximum(lo, -BIG), np.minimum(hi, BIG), sense, bp)
            if np.all(np.isfinite(x)):
                res = _worst_hard(plan, x, plan.G @ x)
        ws.least_violation, ws.least_violation_done = res, True
        return res


def _banded(mh: int, s0: int, qp: _CascadeQP) -> _CascadeQP:
    """A level QP with copies of its bounds and senses where the soft levels' held equality rows
    (rows mh to s0 of sense EQ) are widened to HOLD (1 + |value|) bands, for DAQP (see
    PlanSolver._hold_level)."""
    held = np.flatnonzero(qp.sense[mh:s0] == 5) + mh
    lo, hi, sense = qp.lo.copy(), qp.hi.copy(), qp.sense.copy()
    band = HOLD * (1.0 + np.abs(hi[held]))
    lo[held] = hi[held] - band
    hi[held] += band
    sense[held] = 0
    return qp._replace(lo=lo, hi=hi, sense=sense)


def _methods(used: dict[int, str], backend: str) -> str:
    """The back ends that solved a cascade's levels, in order of first use: "proxsuite",
    "proxsuite+daqp" (some levels by ProxSuite, the ones it failed by DAQP), "daqp"."""
    names = []
    for m in used.values():
        if m != "skipped" and m not in names:
            names.append(m)
    return "+".join(names) or backend


def _worst_hard(plan: Plan, x: np.ndarray, Gx: np.ndarray) -> LeastViolation:
    """The point x (``Gx = plan.G @ x``) with the hard row group it violates most, and by how much
    (:func:`~wbc.solution.worst_group`)."""
    err = np.maximum(plan.lo - Gx, Gx - plan.hi)
    worst, violation = worst_group(err, ((g.name, slice(g.start, g.stop))
                                         for g in plan.groups if plan.level_hard[g.level]))
    return LeastViolation(x, Gx, worst, violation)


__all__ = ["PlanSolver", "PlanOutcome", "PlanWorkspace", "StrictLevels", "LevelsAnswer", "ReferenceAnswer",
           "BACKENDS"]
