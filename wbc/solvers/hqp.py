"""Strictly prioritized (lexicographic) least squares with inequalities at every level.

Level k (k = 0 first) is the problem (seed 000 §5 "Quadratic minimization", Kanoun et al. 2011,
Escande et al. 2014)::

    min_{x, w}  || W_k^{1/2} (A_k x - b_k) ||^2 + || w ||^2 (+ lambda^2 ||x - x_{k-1}||^2)
    s.t.        l_k <= C_k x - w <= u_k                               (own inequalities, slack w)
                A_j x = A_j x*_j                       for j < k     (higher equalities kept)
                l'_j <= C_j x <= u'_j                  for j < k     (higher inequalities, relaxed
                                                                      by their optimal slack)

Higher-level equalities are kept *exactly* by working in their nullspace: x = x*_{k-1} + Z_k z with
Z_k an orthonormal basis of null([A_0; ...; A_{k-1}] (weighted, reduced)) (the recursive nullspace
projection of seed 000 §2.6 / §5 "with prioritization", in basis form). Each level is then a small
problem in z: an SVD least-squares solve when no inequality is in play (the closed-form path; with
damping lambda it is the damped pseudo-inverse of seed 000 §2.5), and otherwise a dense QP solved by
ProxSuite (one persistent, warm-started object per level), DAQP or any qpsolvers back end.

The priority property holds by construction: level k is solved before and independently of the
levels below it, and nothing below can change A_k x or the slack of level k.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

_INF = 1e20


@dataclass
class LevelRows:
    """The rows of one level over the formulation's variables x (size n)."""

    name: str
    A: np.ndarray  # (m, n) objective rows
    b: np.ndarray  # (m,)
    w: np.ndarray  # (m,) row weights (the objective is sum w_i (A_i x - b_i)^2)
    C: np.ndarray  # (p, n) inequality rows
    lo: np.ndarray  # (p,)
    hi: np.ndarray  # (p,)
    eq_names: list[tuple[str, slice]] = field(default_factory=list)
    in_names: list[tuple[str, slice]] = field(default_factory=list)
    hard: bool = False

    @staticmethod
    def empty(name: str, n: int, hard: bool = False) -> "LevelRows":
        z = np.zeros((0, n))
        e = np.zeros(0)
        return LevelRows(name, z, e, e, z.copy(), e.copy(), e.copy(), hard=hard)


@dataclass
class LevelReport:
    name: str
    residual: float = 0.0  # || W^1/2 (A x - b) || at the solution
    violation: float = 0.0  # max inequality violation of this level's rows at the solution
    n_eq: int = 0
    n_in: int = 0
    active: int = 0  # inequalities at a bound (within 1e-7)
    iterations: int = 0
    time_us: float = 0.0
    method: str = ""  # "lstsq" | backend name | "skipped" (no freedom left)
    status: str = "ok"  # "ok" | "failed" | "infeasible"
    worst: str = ""  # name of the task/constraint with the largest residual / violation
    rank: int = 0


@dataclass
class HQPResult:
    x: np.ndarray
    levels: list[LevelReport]
    status: str  # "solved" | "degraded" (a soft level's QP failed) | "infeasible" (hard level not met)
    #              | "failed" (the hard level's QP failed)
    time_us: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status in ("solved", "degraded")

    def culprit(self) -> str:
        for rep in self.levels:
            if rep.status != "ok":
                return f"level {rep.name!r}: {rep.status}, worst row group {rep.worst!r} " \
                       f"(residual {rep.residual:.3g}, violation {rep.violation:.3g})"
        return ""


def _group_worst(values: np.ndarray, names: list[tuple[str, slice]]) -> str:
    if values.size == 0 or not names:
        return ""
    best, best_v = "", -1.0
    for name, sl in names:
        v = float(np.max(np.abs(values[sl]))) if values[sl].size else 0.0
        if v > best_v:
            best, best_v = name, v
    return best


class HierarchicalQP:
    """Lexicographic solver over a list of :class:`LevelRows` (see the module docstring).

    backend: "proxsuite" (default), "daqp", or "qpsolvers:<name>" for any qpsolvers solver.
    damping: lambda of the damped least squares at each level (0 for the exact hierarchy).
    closed_form: use the SVD least-squares path for levels with no inequality in play.
    """

    def __init__(self, backend: str = "daqp", *, damping: float = 0.0, closed_form: bool = True,
                 eps_abs: float = 1e-9, rank_tol: float = 1e-9, feas_tol: float = 1e-3, max_iter: int = 1000,
                 eps_prox: float | None = None, qp_reg: float = 1e-10):
        if not (backend in ("proxsuite", "daqp") or backend.startswith("qpsolvers:")):
            raise InputError(f"unknown QP back end {backend!r}: use 'proxsuite', 'daqp' or 'qpsolvers:<name>'")
        if backend.startswith("qpsolvers:"):
            import qpsolvers

            name = backend.split(":", 1)[1]
            if name not in qpsolvers.available_solvers:
                raise InputError(f"qpsolvers has no solver {name!r}; available: {qpsolvers.available_solvers}")
        self.backend = backend
        self.damping = float(damping)
        self.closed_form = closed_form
        self.eps_abs = eps_abs
        self.rank_tol = rank_tol
        self.feas_tol = feas_tol
        self.max_iter = max_iter
        self.eps_prox = eps_prox
        self.qp_reg = qp_reg
        self._qps: dict[int, tuple[tuple[int, int], object]] = {}
        self._x_prev: np.ndarray | None = None

    # ------------------------------------------------------------------ QP back ends
    def _solve_qp(self, k: int, H, g, C, lo, hi, y0) -> tuple[np.ndarray, int, bool]:
        if self.backend == "proxsuite":
            return self._proxsuite(k, H, g, C, lo, hi, y0)
        if self.backend == "daqp":
            import daqp

            lo_c = np.maximum(lo, -_INF)
            hi_c = np.minimum(hi, _INF)
            sense = np.zeros(C.shape[0], dtype=np.int32)
            kw = {"eps_prox": self.eps_prox} if self.eps_prox is not None else {}
            kw["primal_tol"] = self.eps_abs
            y, _, flag, info = daqp.solve(H, g, C, hi_c, lo_c, sense, primal_start=y0, iter_limit=self.max_iter, **kw)
            return np.asarray(y), int(info.get("iterations", 0)), flag >= 1
        import qpsolvers

        name = self.backend.split(":", 1)[1]
        fin_hi, fin_lo = hi < _INF / 2, lo > -_INF / 2
        G = np.vstack([C[fin_hi], -C[fin_lo]])
        h = np.concatenate([hi[fin_hi], -lo[fin_lo]])
        y = qpsolvers.solve_qp(H, g, G if G.size else None, h if h.size else None, solver=name, initvals=y0)
        if y is None:
            return y0, 0, False
        return np.asarray(y), 0, True

    def _proxsuite(self, k, H, g, C, lo, hi, y0):
        import proxsuite

        dims = (H.shape[0], C.shape[0])
        entry = self._qps.get(k)
        lo_c, hi_c = np.maximum(lo, -_INF), np.minimum(hi, _INF)
        if entry is None or entry[0] != dims:
            qp = proxsuite.proxqp.dense.QP(dims[0], 0, dims[1])
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = max(self.max_iter, 10000)
            qp.settings.eps_dual_inf = 1e-3  # the reduced QPs are bounded (slacks, regularisation)
            qp.settings.eps_primal_inf = 1e-6
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START
            qp.settings.verbose = False
            qp.init(H, g, None, None, C, lo_c, hi_c)
            self._qps[k] = (dims, qp)
        else:
            qp = entry[1]
            qp.update(H, g, None, None, C, lo_c, hi_c)
        qp.solve(y0, None, None)
        info = qp.results.info
        ok = info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        return qp.results.x.copy(), int(info.iter), ok

    # ------------------------------------------------------------------ the hierarchy
    def solve(self, levels: list[LevelRows], n: int | None = None) -> HQPResult:
        t_start = time.perf_counter()
        if not levels:
            raise InputError("the stack has no level")
        n = levels[0].A.shape[1] if n is None else n
        x = np.zeros(n)
        x_prev = self._x_prev if self._x_prev is not None and self._x_prev.shape == (n,) else x
        Z: np.ndarray | None = None  # None = identity
        acc_C: list[np.ndarray] = []
        acc_lo: list[np.ndarray] = []
        acc_hi: list[np.ndarray] = []
        reports: list[LevelReport] = []
        status = "solved"
        lam2 = self.damping**2
        last = len(levels) - 1
        for k, L in enumerate(levels):
            t0 = time.perf_counter()
            rep = LevelReport(L.name, n_eq=L.A.shape[0], n_in=L.C.shape[0])
            for arr, nm in ((L.A, "A"), (L.b, "b"), (L.C, "C"), (L.w, "w")):
                if not np.all(np.isfinite(arr)):
                    raise InputError(f"level {L.name!r}: NaN or inf in the rows ({nm}) of "
                                     f"{[s for s, _ in (L.eq_names if nm != 'C' else L.in_names)]}")
            if np.any(np.isnan(L.lo)) or np.any(np.isnan(L.hi)):
                raise InputError(f"level {L.name!r}: NaN in the inequality bounds of {[s for s, _ in L.in_names]}")
            if np.any(L.w < 0):
                raise InputError(f"level {L.name!r}: negative row weights in {[s for s, _ in L.eq_names]}")
            r = n if Z is None else Z.shape[1]
            sw = np.sqrt(L.w)
            Aw = L.A * sw[:, None]
            bw = L.b * sw
            p = L.C.shape[0]
            n_acc = sum(c.shape[0] for c in acc_C)
            if r == 0:
                rep.method = "skipped"
            else:
                AZ = Aw if Z is None else Aw @ Z
                res = bw - Aw @ x
                svd = None
                z = None
                if self.closed_form:
                    # Closed-form (damped) least squares; it is the level's optimum whenever it
                    # also satisfies every inequality in play (then no slack is needed).
                    if AZ.shape[0]:
                        U, s, Vt = np.linalg.svd(AZ, full_matrices=True)
                        svd = (s, Vt)
                        if lam2 == 0.0:
                            keep = s > self.rank_tol * max(1.0, s[0]) if s.size else s > 0
                            inv = np.zeros_like(s)
                            inv[keep] = 1.0 / s[keep]
                        else:
                            inv = s / (s * s + lam2)
                        z_ls = Vt[: s.size].T @ (inv * (U[:, : s.size].T @ res))
                    else:
                        z_ls = np.zeros(r)
                    if p == 0 and n_acc == 0:
                        z = z_ls
                    else:
                        x_try = x + (z_ls if Z is None else Z @ z_ls)
                        ok = True
                        tol = 1e-9
                        for Ca, la, ha in zip(acc_C, acc_lo, acc_hi):
                            cx = Ca @ x_try
                            if np.any(cx < la - tol) or np.any(cx > ha + tol):
                                ok = False
                                break
                        if ok and p:
                            cx = L.C @ x_try
                            ok = not (np.any(cx < L.lo - tol) or np.any(cx > L.hi + tol))
                        if ok:
                            z = z_ls
                    if z is not None:
                        rep.method = "lstsq"
                if z is None:
                    rep.method = self.backend
                    reg = lam2 + (min(self.qp_reg, 1e-10) if L.hard else self.qp_reg)
                    if self.backend == "proxsuite":
                        # ProxSuite's ALM stalls (or reports dual infeasibility) on the nearly
                        # singular reduced Hessians of levels with fewer rows than free variables
                        reg = max(reg, 1e-8)
                    H = np.zeros((r + p, r + p))
                    H[:r, :r] = AZ.T @ AZ
                    H[np.arange(r), np.arange(r)] += reg
                    H[np.arange(r, r + p), np.arange(r, r + p)] = 1.0
                    g = np.zeros(r + p)
                    g[:r] = -(AZ.T @ res)
                    Cq = np.zeros((n_acc + p, r + p))
                    lo = np.empty(n_acc + p)
                    hi = np.empty(n_acc + p)
                    if n_acc:
                        Ca = np.vstack(acc_C)
                        Cx = Ca @ x
                        Cq[:n_acc, :r] = Ca if Z is None else Ca @ Z
                        lo[:n_acc] = np.concatenate(acc_lo) - Cx
                        hi[:n_acc] = np.concatenate(acc_hi) - Cx
                    if p:
                        Ckx = L.C @ x
                        Cq[n_acc:, :r] = L.C if Z is None else L.C @ Z
                        Cq[n_acc:, r:] = -np.eye(p)
                        lo[n_acc:] = L.lo - Ckx
                        hi[n_acc:] = L.hi - Ckx
                    y0 = np.zeros(r + p)
                    y0[:r] = (x_prev - x) if Z is None else Z.T @ (x_prev - x)
                    y, rep.iterations, ok = self._solve_qp(k, H, g, Cq, lo, hi, y0)
                    if (not ok or not np.all(np.isfinite(y))) and self.backend in ("daqp", "proxsuite"):
                        # Each back end has failure modes the other does not: DAQP (primal active
                        # set) can stall on degenerate bounds (lo == hi, a contact whose force ramp
                        # is at 0); ProxSuite's ALM stalls or reports dual infeasibility on nearly
                        # singular reduced Hessians. Retry once with the other; the report says so.
                        other = "proxsuite" if self.backend == "daqp" else "daqp"
                        saved = self.backend
                        self.backend = other
                        try:
                            y, it2, ok = self._solve_qp(k, H, g, Cq, lo, hi, y0)
                        finally:
                            self.backend = saved
                        rep.iterations += it2
                        rep.method = f"{saved}>{other}"
                    if not ok or not np.all(np.isfinite(y)):
                        # keep the higher levels' solution (z = 0): the hard level failing is a
                        # failure, a soft level failing degrades the result
                        rep.status = "failed"
                        if L.hard:
                            status = "failed"
                        elif status == "solved":
                            status = "degraded"
                        y = np.zeros(r + p)
                    z = y[:r]
                x = x + (z if Z is None else Z @ z)
                if k < last and AZ.shape[0]:
                    if svd is None:
                        _, s, Vt = np.linalg.svd(AZ, full_matrices=True)
                    else:
                        s, Vt = svd
                    rank = int(np.sum(s > self.rank_tol * max(1.0, s[0]))) if s.size else 0
                    rep.rank = rank
                    N = Vt[rank:].T
                    Z = N if Z is None else Z @ N
            if p:
                v = L.C @ x
                acc_C.append(L.C)
                # relax by the optimal slack (and a hair more, so that x stays strictly feasible
                # for the QPs below despite rounding)
                eps = 1e-9 * (1.0 + np.abs(v))
                acc_lo.append(np.minimum(L.lo, v - eps))
                acc_hi.append(np.maximum(L.hi, v + eps))
            rep.time_us = (time.perf_counter() - t0) * 1e6
            reports.append(rep)
        # Diagnostics at the final solution.
        for L, rep in zip(levels, reports):
            sw = np.sqrt(L.w)
            e = sw * (L.A @ x - L.b)
            rep.residual = float(np.linalg.norm(e))
            viol = np.zeros(0)
            if L.C.shape[0]:
                Cx = L.C @ x
                viol = np.maximum(L.lo - Cx, 0.0) + np.maximum(Cx - L.hi, 0.0)
                rep.violation = float(viol.max())
                rep.active = int(np.sum((np.abs(Cx - L.lo) < 1e-6) | (np.abs(Cx - L.hi) < 1e-6)))
            if rep.violation > 0 or rep.residual > 0:
                worst_eq = _group_worst(e, L.eq_names)
                worst_in = _group_worst(viol, L.in_names)
                rep.worst = worst_in if rep.violation > np.abs(e).max(initial=0.0) else worst_eq
            if L.hard and (rep.residual > self.feas_tol * max(1.0, np.linalg.norm(L.b))
                           or rep.violation > self.feas_tol) and rep.status == "ok":
                rep.status = "infeasible"
                if status == "solved":
                    status = "infeasible"
        self._x_prev = x.copy()
        return HQPResult(x, reports, status, (time.perf_counter() - t_start) * 1e6)
