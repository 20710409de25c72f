"""One QP back-end layer: DAQP, ProxSuite and any qpsolvers solver behind one small interface.

Every back end solves the dense QP (docs/theory.md §7)::

    min_x  1/2 x^T H x + f^T x
    s.t.   A_i x  = hi_i            for the rows with sense_i == EQ (5)
           lo_i <= A_i x <= hi_i    for the others (|bound| >= BIG/2 reads as no bound)

and returns a :class:`QPResult` (x, ok, status, iterations, method; DAQP also its exit flag and
multipliers). The settings of every back end are one :class:`QPSettings` record, and the settings of
the two solvers that use the layer are written here, side by side (:meth:`QPSettings.for_plan` for
:class:`~wbc.solvers.qp.PlanSolver`, :meth:`QPSettings.for_hierarchy` for
:class:`~wbc.solvers.hqp.HierarchicalQP`, each difference with its reason); the solvers get their
back ends from :func:`make_backend`:

* ``"daqp"`` - DAQP's dual active-set method (Arnström et al. 2022), one call per solve, warm
  started from a primal point (its active set) or from multipliers;
* ``"proxsuite"`` - ProxSuite's ProxQP (Bambade et al. 2022), a persistent ``proxqp.dense.QP``
  object per ``key`` (updated and warm-started when the same key comes back with the same shape);
* ``"qpsolvers:<name>"`` - any solver that qpsolvers (Caron et al.) finds installed
  (``qpsolvers.available_solvers``): the rows are passed as qpsolvers' ``G x <= h``, ``A x = b``;
  osqp, proxqp and daqp get the tolerance and iteration cap of the settings, the others (quadprog:
  an exact active-set method) run with their own defaults.

TSID's ``SolverHQPBase`` is the model: one solve entry, one settings record, one result record.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import InputError

EQ = 5  #: the sense of an equality row (DAQP's code; 0 is a two-sided inequality)
BIG = 1e20  #: a bound of this magnitude (or more) stands for "no bound" (wbc.plan.BIG)
NATIVE = ("daqp", "proxsuite")  #: the back ends wbc calls directly; ``"qpsolvers:<name>"`` for the others
QPSOLVERS = "qpsolvers:"
#: DAQP's own wall-clock limit in units of a solve's budget: a guard against a starved process only
#: (the solvers keep their budgets in CPU time, so that one state gives one result on a loaded machine)
WALL_GUARD = 10.0


@dataclass(frozen=True)
class QPSettings:
    """The settings of every back end (one record; each field says which back ends read it).

    ``max_iter``: iteration cap (DAQP; qpsolvers' osqp / proxqp / daqp). ``max_iter_alm``:
    ProxSuite's outer (ALM) iteration cap (None: ``max_iter``), ``max_iter_in`` its inner one per
    outer iteration (ProxSuite's default 1500 let an absurd problem run for minutes).
    ``eps_abs``: absolute primal tolerance (DAQP's ``primal_tol``, ProxSuite's and osqp's
    ``eps_abs``; relative tolerances are 0). ``eps_primal_inf`` / ``eps_dual_inf``: ProxSuite's
    infeasibility thresholds. ``time_limit`` (s): DAQP's wall-clock guard (None: none).
    ``eps_prox``: DAQP's proximal weight (None: DAQP's own default, automatic; 0: off).
    ``psd_reg``: the weight added to the zero diagonal entries of a semidefinite H (a call with
    ``psd=True``) for a qpsolvers solver that needs a definite one (a bias of that order on the
    otherwise free directions).
    """

    max_iter: int = 1000
    eps_abs: float = 1e-9
    time_limit: float | None = None
    eps_prox: float | None = None
    max_iter_alm: int | None = None
    max_iter_in: int = 100
    eps_primal_inf: float = 1e-6
    eps_dual_inf: float = 1e-3
    psd_reg: float = 1e-10

    def __post_init__(self) -> None:
        if not (self.max_iter > 0 and self.eps_abs > 0 and self.max_iter_in > 0 and self.psd_reg >= 0):
            raise InputError(f"QPSettings: max_iter, eps_abs, max_iter_in must be positive and psd_reg >= 0 "
                             f"(got {self.max_iter}, {self.eps_abs}, {self.max_iter_in}, {self.psd_reg})")

    @classmethod
    def for_plan(cls, max_iter: int, eps_abs: float, budget: float) -> "QPSettings":
        """The settings of :class:`~wbc.solvers.qp.PlanSolver` (one QP per tick or per strict level,
        a time budget of ``budget`` CPU seconds per solve): DAQP without proximal iterations unless
        a call asks for them (the solver retries a semidefinite H itself, exit flag -5), its
        wall-clock limit a guard at ``WALL_GUARD`` x the budget; ProxSuite at most
        min(max_iter, 200) outer and 50 inner iterations (with its default 1500 inner ones an
        absurd problem ran for minutes) and infeasibility thresholds of 1e-8 (the plan's QPs are
        the full problem: an infeasibility is the hard rows', decided by the least-violation check)."""
        return cls(max_iter=max_iter, eps_abs=eps_abs, time_limit=WALL_GUARD * budget, eps_prox=0.0,
                   max_iter_alm=min(max_iter, 200), max_iter_in=50, eps_primal_inf=1e-8, eps_dual_inf=1e-8)

    @classmethod
    def for_hierarchy(cls, max_iter: int, eps_abs: float, budget: float | None, eps_prox: float | None = None,
                      psd_reg: float = 1e-10) -> "QPSettings":
        """The settings of :class:`~wbc.solvers.hqp.HierarchicalQP` (two small QPs per level in
        reduced coordinates, ``budget`` CPU seconds per solve or None): DAQP's proximal setting its
        own (None: automatic) or ``eps_prox``, so that a semidefinite stage-A QP (``psd=True``) gets
        proximal-point iterations; ProxSuite at most ``max_iter`` outer and 100 inner iterations,
        primal infeasibility at 1e-6 and dual infeasibility at 1e-3 (the reduced QPs are bounded by
        their slacks); ``psd_reg`` (at least 1e-12) on a semidefinite H for a qpsolvers solver."""
        return cls(max_iter=max_iter, eps_abs=eps_abs, eps_prox=eps_prox, max_iter_in=100, eps_primal_inf=1e-6,
                   eps_dual_inf=1e-3, psd_reg=max(psd_reg, 1e-12),
                   time_limit=None if budget is None else WALL_GUARD * budget)

    @classmethod
    def for_mpc(cls) -> "QPSettings":
        """The settings of :class:`~wbc.mpc.convex_mpc.ConvexMPC`'s DAQP call: DAQP's own defaults
        (10000 iterations, primal tolerance 1e-6, automatic proximal setting, no time limit), as the
        MPC has always solved its condensed QP (a definite H: R = r I)."""
        return cls(max_iter=10000, eps_abs=1e-6)

    @classmethod
    def for_mpc_fallback(cls) -> "QPSettings":
        """The settings of the MPC's ProxSuite fall-back (DAQP reported no optimum): ProxSuite's own
        defaults (10000 iterations, 1500 inner ones, infeasibility at 1e-4) at an absolute
        tolerance of 1e-9."""
        return cls(max_iter=10000, eps_abs=1e-9, max_iter_in=1500, eps_primal_inf=1e-4, eps_dual_inf=1e-4)


class QPResult(NamedTuple):
    """One back-end call: ``x`` (the back end's point, also when it failed), ``ok`` (it reports an
    optimum and x is finite), ``status`` (the back end's word for it), ``iterations``, ``method``
    (the back end's name), ``flag`` (DAQP's exit flag; 1 or 0 elsewhere) and ``lam`` (DAQP's
    multipliers, one per row of A; None elsewhere)."""

    x: np.ndarray
    ok: bool
    status: str
    iterations: int
    method: str
    flag: int = 0
    lam: np.ndarray | None = None


class QPBackend:
    """The interface: :meth:`solve` one QP (see the module docstring for the problem form).

    Args of :meth:`solve`: H (n, n), f (n), A (m, n), lo / hi (m), sense (m, int32; None: all
    inequalities); ``x0``: a primal warm start; ``key``: names a QP that comes back each tick (a
    persistent solver object keeps it); ``dual0``: DAQP's multiplier warm start; ``iter_limit``:
    this call's iteration cap (None: the settings'); ``prox``: DAQP's ``(eps_prox, eta_prox)`` for
    this call; ``psd``: H is known to be only semidefinite (DAQP: proximal-point iterations, eps_prox
    1e-6, unless the settings fix eps_prox; qpsolvers: ``psd_reg`` on H's zero diagonal).
    """

    name = ""

    def __init__(self, settings: QPSettings):
        self.settings = settings

    def solve(self, H, f, A, lo, hi, sense=None, *, x0=None, key=None, dual0=None, iter_limit=None,
              prox=None, psd: bool = False) -> QPResult:  # pragma: no cover - the interface
        raise NotImplementedError


class DaqpBackend(QPBackend):
    """DAQP (``daqp.solve``): one call per solve; see :class:`QPBackend`."""

    name = "daqp"

    def __init__(self, settings: QPSettings):
        super().__init__(settings)
        import daqp

        self._solve = daqp.solve
        kw: dict = dict(iter_limit=settings.max_iter, primal_tol=settings.eps_abs)
        if settings.time_limit is not None:
            kw["time_limit"] = settings.time_limit
        if settings.eps_prox is not None:
            kw["eps_prox"] = settings.eps_prox
        self._kw = kw

    def solve(self, H, f, A, lo, hi, sense=None, *, x0=None, key=None, dual0=None, iter_limit=None,
              prox=None, psd: bool = False) -> QPResult:
        kw = self._kw
        if prox is None and psd and self.settings.eps_prox is None:
            prox = (1e-6, 1e-12)  # proximal-point iterations: exact on a semidefinite H
        if iter_limit is not None or prox is not None:
            kw = dict(kw)
            if iter_limit is not None:
                kw["iter_limit"] = iter_limit
            if prox is not None:
                kw["eps_prox"], kw["eta_prox"] = prox
        if dual0 is not None:
            kw = dict(kw, dual_start=dual0)
        else:
            kw = dict(kw, primal_start=x0)
        if sense is None:
            sense = np.zeros(A.shape[0], dtype=np.int32)
        y, _, flag, info = self._solve(H, f, A, hi, lo, sense, **kw)
        flag = int(flag)
        y = np.asarray(y)
        ok = flag == 1
        return QPResult(y, ok, "solved" if ok else f"exit flag {flag}", int(info.get("iterations", 0)), "daqp",
                        flag, np.asarray(info["lam"]) if ok else None)

    def least_squares(self, A, lo, hi, sense, break_points) -> np.ndarray:
        """DAQP's hierarchical least-violation point of ``lo <= A x <= hi`` (rows in priority
        blocks ending at ``break_points``; no objective), with the settings' iteration cap and
        wall-clock guard (DAQP's default tolerances)."""
        kw: dict = dict(iter_limit=self.settings.max_iter)
        if self.settings.time_limit is not None:
            kw["time_limit"] = self.settings.time_limit
        x, _, _, _ = self._solve(None, None, A, hi, lo, sense, break_points, **kw)
        return np.asarray(x)


class ProxsuiteBackend(QPBackend):
    """ProxSuite's dense ProxQP, one persistent object per ``key`` (re-created when the row
    counts change), warm-started from ``x0`` (else its last solution); see :class:`QPBackend`."""

    name = "proxsuite"

    def __init__(self, settings: QPSettings):
        super().__init__(settings)
        import proxsuite

        self._px = proxsuite.proxqp
        self._qps: dict = {}

    def _new(self, n: int, neq: int, nin: int):
        s = self.settings
        qp = self._px.dense.QP(n, neq, nin)
        st = qp.settings
        st.eps_abs = s.eps_abs
        st.eps_rel = 0.0
        st.max_iter = s.max_iter if s.max_iter_alm is None else s.max_iter_alm
        st.max_iter_in = s.max_iter_in
        st.eps_primal_inf = s.eps_primal_inf
        st.eps_dual_inf = s.eps_dual_inf
        st.initial_guess = self._px.InitialGuess.WARM_START
        st.verbose = False
        return qp

    def solve(self, H, f, A, lo, hi, sense=None, *, x0=None, key=None, dual0=None, iter_limit=None,
              prox=None, psd: bool = False) -> QPResult:
        n = H.shape[0]
        if sense is None:
            Ae = be = None
            C, l, u = A, lo, hi
            neq, nin = 0, A.shape[0]
        else:
            eq = sense == EQ
            neq, nin = int(eq.sum()), int((~eq).sum())
            Ae, be = (A[eq], hi[eq]) if neq else (None, None)
            C, l, u = A[~eq], lo[~eq], hi[~eq]
        if not nin:
            C = l = u = None
        entry = self._qps.get(key)
        if entry is None or entry[0] != (n, neq, nin):
            qp = self._new(n, neq, nin)
            qp.init(H, f, Ae, be, C, l, u)
            self._qps[key] = ((n, neq, nin), qp)
            if x0 is None:
                x0 = np.zeros(n)
        else:
            qp = entry[1]
            qp.update(H, f, Ae, be, C, l, u)
            if x0 is None:
                x0 = qp.results.x
        qp.solve(x0, None, None)
        info = qp.results.info
        ok = info.status == self._px.QPSolverOutput.PROXQP_SOLVED
        x = qp.results.x.copy()
        return QPResult(x, bool(ok), "solved" if ok else str(info.status).rsplit(".", 1)[-1], int(info.iter),
                        "proxsuite", int(ok))


def _qpsolvers_options(solver: str, s: QPSettings, iter_limit: int | None) -> dict:
    """The settings in the words of the solvers whose names are known (others: their defaults)."""
    it = s.max_iter if iter_limit is None else iter_limit
    if solver == "osqp":
        return dict(eps_abs=s.eps_abs, eps_rel=0.0, max_iter=max(it, 10000), polish=True)
    if solver == "proxqp":
        return dict(eps_abs=s.eps_abs, eps_rel=0.0, max_iter=it)
    if solver == "daqp":
        return dict(primal_tol=s.eps_abs, iter_limit=it)
    return {}


class QpsolversBackend(QPBackend):
    """A qpsolvers solver (``backend="qpsolvers:<name>"``): each call builds a ``qpsolvers.Problem``
    (equality rows as ``A x = b``, each finite bound of the other rows as one row of ``G x <= h``)
    and calls ``qpsolvers.solve_problem``; a solver error counts as a failed call (``ok`` False,
    the status its message). osqp's cap is at least 10000 iterations (an ADMM method needs many
    at a 1e-9 tolerance; its solution is then polished on the active set)."""

    def __init__(self, solver: str, settings: QPSettings):
        super().__init__(settings)
        import qpsolvers

        installed = list(qpsolvers.available_solvers)
        if solver not in installed:
            raise InputError(f"QP back end 'qpsolvers:{solver}': qpsolvers has no solver {solver!r} installed; "
                             f"installed: {installed} (e.g. backend='qpsolvers:{installed[0]}')" if installed else
                             f"QP back end 'qpsolvers:{solver}': qpsolvers finds no solver installed "
                             f"(pip install osqp, quadprog, ...)")
        self._qps = qpsolvers
        self._sparse = solver not in qpsolvers.dense_solvers
        if self._sparse:
            from scipy.sparse import csc_matrix

            self._csc = csc_matrix
        self.solver = solver
        self.name = QPSOLVERS + solver

    def solve(self, H, f, A, lo, hi, sense=None, *, x0=None, key=None, dual0=None, iter_limit=None,
              prox=None, psd: bool = False) -> QPResult:
        s = self.settings
        if psd:
            H = H + s.psd_reg * np.diag((np.diag(H) == 0.0).astype(float))
        eq = np.zeros(A.shape[0], dtype=bool) if sense is None else sense == EQ
        Ci, li, ui = A[~eq], lo[~eq], hi[~eq]
        up, dn = ui < BIG / 2, li > -BIG / 2
        G = np.vstack([Ci[up], -Ci[dn]])
        h = np.concatenate([ui[up], -li[dn]])
        Ae = A[eq] if eq.any() else None
        G = G if h.size else None
        if self._sparse:  # (a sparse-only solver: csc matrices, as it takes them)
            sp = self._csc
            H, G, Ae = sp(H), None if G is None else sp(G), None if Ae is None else sp(Ae)
        problem = self._qps.Problem(H, f, G, h if h.size else None, Ae, hi[eq] if eq.any() else None)
        n = H.shape[0]
        try:
            sol = self._qps.solve_problem(problem, self.solver, initvals=x0,
                                          **_qpsolvers_options(self.solver, s, iter_limit))
        except Exception as exc:  # noqa: BLE001 - a solver's own error is a failed call, named
            return QPResult(np.full(n, np.nan) if x0 is None else np.asarray(x0, dtype=float), False,
                            f"{type(exc).__name__}: {exc}", 0, self.name)
        x = sol.x
        ok = bool(sol.found) and x is not None and bool(np.all(np.isfinite(x)))
        if x is None:
            x = np.full(n, np.nan) if x0 is None else np.asarray(x0, dtype=float)
        return QPResult(np.asarray(x, dtype=float), ok, "solved" if ok else "not found", 0, self.name, int(ok))


def backend_names() -> tuple[str, ...]:
    """The back ends that can be named here: the native ones and ``qpsolvers:<name>`` for every
    solver qpsolvers finds installed (none if qpsolvers is not installed)."""
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        return NATIVE
    return NATIVE + tuple(QPSOLVERS + s for s in qpsolvers.available_solvers)


def check_backend(name: str) -> str:
    """``name`` if it names a back end (a native one or ``"qpsolvers:<solver>"``; a qpsolvers
    solver is checked when its back end is made), else an :class:`InputError` listing them."""
    if isinstance(name, str) and (name in NATIVE or (name.startswith(QPSOLVERS) and len(name) > len(QPSOLVERS))):
        return name
    raise InputError(f"unknown QP back end {name!r}: use one of {backend_names()}")


def make_backend(name: str, settings: QPSettings) -> QPBackend:
    """The back end ``name`` (see :func:`check_backend`) with ``settings``. Raises
    :class:`InputError` for an unknown name or a qpsolvers solver that is not installed (the
    message lists the installed ones)."""
    check_backend(name)
    if name == "daqp":
        return DaqpBackend(settings)
    if name == "proxsuite":
        return ProxsuiteBackend(settings)
    return QpsolversBackend(name[len(QPSOLVERS):], settings)


__all__ = ["QPBackend", "QPResult", "QPSettings", "WALL_GUARD", "DaqpBackend", "ProxsuiteBackend", "QpsolversBackend",
           "make_backend", "check_backend", "backend_names", "EQ", "NATIVE"]
