"""Strictly prioritized (lexicographic) least squares with inequalities at every level.

Level k (k = 0 first) is the problem (docs/theory.md §7.1, Kanoun et al. 2011,
Escande et al. 2014)::

    min_{x, w}  || W_k^{1/2} (A_k x - b_k) ||^2 + || w ||^2 (+ lambda^2 ||x - x_{k-1}||^2)
    s.t.        l_k <= C_k x - w <= u_k                               (own inequalities, slack w)
                A_j x = A_j x*_j                       for j < k     (higher equalities kept)
                l'_j <= C_j x <= u'_j                  for j < k     (higher inequalities, relaxed
                                                                      by their optimal slack)

Higher-level equalities are kept *exactly* by working in their nullspace: x = x*_{k-1} + Z_k z with
Z_k an orthonormal basis of null([A_0; ...; A_{k-1}] (weighted, reduced)) (the recursive nullspace
projection of docs/theory.md §3.2 / §6.6, in basis form). Each level is then a small
problem in z: an SVD least-squares solve when no inequality is in play (the closed-form path; with
damping lambda it is the damped pseudo-inverse of docs/theory.md §3.1), and otherwise a dense QP solved by
ProxSuite (persistent, warm-started objects per level and stage), DAQP or any qpsolvers back end.
The QP is posed in the SVD coordinates of the level (row space of A_k Z_k scaled to an identity
Hessian, plus its nullspace) and solved in two exact stages (optimal objective, then the
minimum-norm point on the optimal set), so it reproduces the closed form with no regularisation.

The priority property holds by construction: level k is solved before and independently of the
levels below it, and nothing below can change A_k x or the slack of level k.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..solution import LevelReport, Solution, first_failed_level, worst_group
from .backends import NATIVE, QPBackend, QPSettings, check_backend, make_backend

_INF = 1e20
PROX_EPS = 1e-12  #: ProxSuite's eps_abs on the reduced QPs (see HierarchicalQP.__init__)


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


class _LevelDiagnostics:
    """A level's diagnostics at the solution x, computed when its report is first read (the
    ``source`` of a lazy :class:`~wbc.solution.LevelReport`): ``fill`` sets the residual
    || W^1/2 (A x - b) ||, the largest inequality violation and the active inequalities, ``worst``
    names the row group with the largest error (:func:`~wbc.solution.worst_group`)."""

    __slots__ = ("L", "Aw", "bw", "x", "e", "viol")

    def __init__(self, L: LevelRows, Aw: np.ndarray, bw: np.ndarray, x: np.ndarray):
        self.L, self.Aw, self.bw, self.x = L, Aw, bw, x
        self.e = self.viol = None

    def fill(self, rep: LevelReport) -> None:
        L, Aw, bw, x = self.L, self.Aw, self.bw, self.x
        if bw.size:
            e = Aw @ x - bw
            rep._residual = math.sqrt(float(e @ e))
        else:
            e = bw
        viol = None
        if L.C.shape[0]:
            Cx = L.C @ x
            dlo = L.lo - Cx
            dhi = Cx - L.hi
            viol = np.maximum(dlo, dhi)  # (clipped at 0 when the names are looked up)
            rep._violation = max(float(np.maximum.reduce(viol)), 0.0)
            np.abs(dlo, out=dlo)
            np.abs(dhi, out=dhi)
            rep._active = int(np.count_nonzero(np.minimum(dlo, dhi) < 1e-6))
        self.e, self.viol = e, viol
        self.Aw = self.bw = self.x = None

    def worst(self, rep: LevelReport) -> str:
        if not (rep._violation > 0 or rep._residual > 0):
            return rep._worst
        e = np.abs(self.e)
        viol = np.zeros(0) if self.viol is None else np.maximum(self.viol, 0.0)
        worst_eq, _ = worst_group(e, self.L.eq_names)
        worst_in, _ = worst_group(viol, self.L.in_names)
        return worst_in if rep._violation > e.max(initial=0.0) else worst_eq


class HierarchicalQP:
    """Lexicographic solver over a list of :class:`LevelRows` (see the module docstring).

    backend: "daqp" (default), "proxsuite", or "qpsolvers:<name>" for any solver qpsolvers finds
    installed (one back-end layer, :mod:`wbc.solvers.backends`, shared with the plan's solver).
    damping: lambda of the damped least squares at each level (0 for the exact hierarchy).
    closed_form: use the SVD least-squares path for levels with no inequality in play.
    retry_other: retry a failed QP once with the other of DAQP / ProxSuite.
    qp_reg: the weight a qpsolvers back end adds to a semidefinite H's zero diagonal
    (:attr:`QPSettings.psd_reg`); the native back ends need none: the reduced QPs are posed in
    well-scaled coordinates (see :meth:`_qp_level`) and solved exactly. The back ends' settings:
    :meth:`QPSettings.for_hierarchy`.
    """

    def __init__(self, backend: str = "daqp", *, damping: float = 0.0, closed_form: bool = True,
                 eps_abs: float = 1e-9, rank_tol: float = 1e-9, feas_tol: float = 1e-3, max_iter: int = 1000,
                 eps_prox: float | None = None, qp_reg: float = 1e-10, time_limit: float | None = None,
                 retry_other: bool = True):
        check_backend(backend)
        self.backend = backend
        self.damping = float(damping)
        self.closed_form = closed_form
        self.eps_abs = eps_abs
        self.rank_tol = rank_tol
        self.feas_tol = feas_tol
        self.max_iter = max_iter
        self.eps_prox = eps_prox
        self.qp_reg = qp_reg
        #: CPU seconds (``time.thread_time``) one ``solve`` may take (None: no limit): no QP starts once
        #: it is spent (that level then fails: "degraded", or "failed" for a hard one); DAQP's own
        #: wall-clock limit is 10 x it, a guard against a starved process only
        self.time_limit = time_limit
        #: retry a failed QP once with the other of DAQP / ProxSuite (off: the result depends on
        #: DAQP alone, bit for bit; ProxSuite's results vary at the rounding level with the heap
        #: layout of the process, see PlanSolver._cascade)
        self.retry_other = bool(retry_other)
        self._deadline: float | None = None
        self._settings = QPSettings.for_hierarchy(max_iter, eps_abs, time_limit, eps_prox, qp_reg)
        # ProxSuite's reduced QPs at eps_abs 1e-9 left levels up to 4e-4 relative off the
        # lexicographic optimum on random 8-variable stacks (25 of 60 past the 1e-6 of issue 21);
        # refined at PROX_EPS (1e-12) from that answer the worst was 3.5e-7 (see _solve_qp; from
        # the start at 1e-12, 2 of 60 levels did not converge)
        self._prox_settings = replace(self._settings, eps_abs=min(eps_abs, PROX_EPS))
        self._backends: dict[str, QPBackend] = {}
        self._qp(backend)  # (a qpsolvers solver that is not installed: an InputError now)
        self._x_prev: np.ndarray | None = None

    # ------------------------------------------------------------------ QP back ends
    def _qp(self, name: str) -> QPBackend:
        """The back end ``name`` with this solver's settings (made once)."""
        b = self._backends.get(name)
        if b is None:
            settings = self._prox_settings if name == "proxsuite:fine" else self._settings
            b = self._backends[name] = make_backend(name.split(":fine")[0], settings)
        return b

    def _solve_qp(self, name: str, k, H, g, C, lo, hi, y0, psd: bool = False) -> tuple[np.ndarray, int, bool]:
        """One QP ``lo <= C y <= hi`` (all inequalities) with the back end ``name``, unless the
        time budget is spent: (y, iterations, ok)."""
        if self._deadline is not None and self._deadline - time.thread_time() <= 0:
            return y0, 0, False
        lo, hi = np.maximum(lo, -_INF), np.minimum(hi, _INF)
        r = self._qp(name).solve(H, g, C, lo, hi, x0=y0, key=k, psd=psd)
        if name.startswith("qpsolvers:") and not r.ok:
            return y0, 0, False
        if name == "proxsuite" and r.ok:
            # refined from its answer at PROX_EPS (kept if that does not converge)
            r2 = self._qp("proxsuite:fine").solve(H, g, C, lo, hi, x0=r.x, key=k, psd=psd)
            if r2.ok and np.all(np.isfinite(r2.x)):
                return r2.x, r.iterations + r2.iterations, True
        return r.x, r.iterations, r.ok or r.flag >= 1

    def _solve_qp_fb(self, key, H, g, C, lo, hi, y0, psd: bool):
        """One QP with the configured back end, retried once with the other of DAQP / ProxSuite
        on failure (if ``retry_other``). Returns (y, iterations, ok, method)."""
        y, it, ok = self._solve_qp(self.backend, key, H, g, C, lo, hi, y0, psd)
        method = self.backend
        if (not ok or not np.all(np.isfinite(y))) and self.retry_other and self.backend in NATIVE:
            # Each back end has failure modes the other does not: DAQP (primal active set) can
            # stall on degenerate bounds (lo == hi, a contact whose force ramp is at 0); ProxSuite's
            # ALM can stall on hard problems. Retry once with the other; the report says so.
            other = "proxsuite" if self.backend == "daqp" else "daqp"
            y, it2, ok = self._solve_qp(other, key, H, g, C, lo, hi, y0, psd)
            it += it2
            method = f"{self.backend}>{other}"
        return y, it, bool(ok and np.all(np.isfinite(y))), method

    def _qp_level(self, k, L, AZ, res, Z, x, x_prev, acc_C, acc_lo, acc_hi, lam2):
        """The level's QP in well-scaled reduced coordinates, solved exactly.

        With AZ = U S V^T (rank rk), z = V_r D u + N c, D = (S^2 + lambda^2)^-1/2: the objective
        ||AZ z - res||^2 + lambda^2 ||z||^2 + ||w||^2 is ||u - D S U_r^T res||^2 + lambda^2 ||c||^2
        + ||w||^2 up to a constant (identity Hessian in (u, w), whatever the conditioning of AZ),
        and c (the nullspace of AZ) enters only the inequalities. Stage A solves this (positive
        semidefinite without damping: the back ends' proximal iterations are exact there), which
        fixes the optimal (u, w) uniquely; stage B then picks the minimum-norm c on the optimal set
        (u, w fixed; the closed form's tie-break), so the result is the closed-form / lexicographic
        solution with no regularisation bias. Returns (z, (s, Vt), ok, iterations, method)."""
        r = AZ.shape[1]
        sc = self._scaled_svd(AZ, res, lam2)
        rk = sc.rank
        nc = r - rk
        qp = _reduced_qp(L, sc, r, Z, x, acc_C, acc_lo, acc_hi, lam2)
        y0 = _reduced_start(sc, Z, x, x_prev, r, L.C.shape[0])
        nq = qp.C.shape[0]
        psd = nc > 0 and lam2 == 0.0  # (reg_c = lam2: stage A is exact on the semidefinite H)
        if nq == 0:
            # unconstrained: the optimum is u = t, c = 0 (no back end needed)
            y, it, ok, method = -qp.g, 0, True, self.backend
        else:
            y, it, ok, method = self._solve_qp_fb((k, 0), qp.H, qp.g, qp.C, qp.lo, qp.hi, y0, psd)
        if not ok:
            return None, sc.svd, False, it, method
        if psd and nq:
            it += self._min_norm_nullspace(k, qp, y, rk, r)
        z = y[:r] if sc.B is None else sc.B @ y[:r]
        return z, sc.svd, True, it, method

    def _scaled_svd(self, AZ: np.ndarray, res: np.ndarray, lam2: float) -> _ScaledSvd:
        """The SVD coordinates of the level (see :meth:`_qp_level`): AZ = U S V^T, its rank rk
        (relative to ``rank_tol`` without damping, every nonzero singular value with it),
        D = (S_r^2 + lambda^2)^-1/2, the target t = D S_r U_r^T res of u, and B mapping (u, c) to z
        (None: the identity, when the level has no objective row)."""
        if not AZ.shape[0]:
            return _ScaledSvd(0, None, np.zeros(0), np.zeros(0), None, None)
        U, s, Vt = np.linalg.svd(AZ, full_matrices=True)
        if lam2 == 0.0:
            rk = int(np.count_nonzero(s > self.rank_tol * max(1.0, s[0]))) if s.size else 0
        else:
            rk = int(np.count_nonzero(s > 0.0))
        sr = s[:rk]
        D = 1.0 / np.sqrt(sr * sr + lam2)
        t = D * sr * (U[:, :rk].T @ res)
        B = Vt.T.copy()
        B[:, :rk] *= D
        return _ScaledSvd(rk, Vt, D, t, (s, Vt), B)

    def _min_norm_nullspace(self, k, qp: _ReducedQP, y: np.ndarray, rk: int, r: int) -> int:
        """Stage B of :meth:`_qp_level`: min ||c||^2 with (u, w) fixed at stage A's optimum ``y``,
        over the rows that involve c; writes c into ``y[rk:r]`` (kept at stage A's c if this QP
        fails). Returns its iterations."""
        Cq, lo, hi = qp.C, qp.lo, qp.hi
        nc = r - rk
        Cc = Cq[:, rk:r]
        rows = np.flatnonzero(np.abs(Cc).max(axis=1) > 0.0)
        c_a = y[rk:r]
        if not rows.size:
            y[rk:r] = 0.0
            return 0
        Cc = Cc[rows]
        fixed = Cq[rows] @ y - Cc @ c_a
        v = Cc @ c_a
        loB = np.minimum(lo[rows] - fixed, v)  # stage A's c stays feasible
        hiB = np.maximum(hi[rows] - fixed, v)
        yB, it2, okB, _ = self._solve_qp_fb((k, 1), np.eye(nc), np.zeros(nc), Cc, loB, hiB, c_a, False)
        if okB:
            y[rk:r] = yB
        return it2

    # ------------------------------------------------------------------ the hierarchy
    def _check_rows(self, L: LevelRows) -> None:
        """NaN / inf / negative-weight checks. One reduction per array on the fast path; the
        detailed (naming) checks run only when a sum is not finite (or a bound is NaN)."""
        A, b, C, w = L.A, L.b, L.C, L.w
        add = np.add.reduce
        s = float(add(A, axis=None)) + float(add(b)) + float(add(w)) if b.size else 0.0
        if C.size:
            s += float(add(C, axis=None))
        if not math.isfinite(s):
            for arr, nm in ((A, "A"), (b, "b"), (C, "C"), (w, "w")):
                if not np.all(np.isfinite(arr)):
                    raise InputError(f"level {L.name!r}: NaN or inf in the rows ({nm}) of "
                                     f"{[s for s, _ in (L.eq_names if nm != 'C' else L.in_names)]}")
        if L.lo.size and math.isnan(float(add(L.lo)) + float(add(L.hi))) \
                and (np.any(np.isnan(L.lo)) or np.any(np.isnan(L.hi))):
            raise InputError(f"level {L.name!r}: NaN in the inequality bounds of {[s for s, _ in L.in_names]}")
        if w.size and float(np.minimum.reduce(w)) < 0:
            raise InputError(f"level {L.name!r}: negative row weights in {[s for s, _ in L.eq_names]}")

    def _ls_qr(self, AZ: np.ndarray, res: np.ndarray, need_null: bool):
        """Undamped least squares by one Householder QR when AZ has full rank with a margin.

        Returns (z, N, rank) with z the (minimum-norm) least-squares solution of AZ z = res and N an
        orthonormal basis of null(AZ) (None when not needed), or None when the (estimated)
        condition is too close to the rank threshold: then the caller takes the SVD path, so the
        rank decisions are the SVD's. The test: sigma_min >~ rcond ||R||_F / m (LAPACK's 1-norm
        condition estimate of R) must exceed 1e3 rank_tol max(1, sigma_max), sigma_max <= ||R||_F.
        """
        m, r = AZ.shape
        lp = _lapack()
        if lp is None:
            return None
        fro = math.sqrt(float(np.einsum("ij,ij->", AZ, AZ)))
        if not fro > 0.0:
            return None
        if m <= r:
            F = np.zeros((r, r), order="F")
            F[:, :m] = AZ.T  # trailing zero columns: their reflectors are the identity, Q comes out r x r
            qr, tau, _, info = lp.dgeqrf(F, overwrite_a=1)
            k = m
        else:
            qr, tau, _, info = lp.dgeqrf(AZ)
            k = r
        if info != 0:
            return None
        R = qr[:k, :k]
        rc, info = lp.dtrcon(R, norm="1", uplo="U", diag="N")
        if info != 0 or not rc * fro / max(m, r) > 1e3 * self.rank_tol * max(1.0, fro):
            return None
        if m <= r:
            y, info = lp.dtrtrs(R, res, lower=0, trans=1)  # R^T y = res
            if info != 0:
                return None
            if not need_null:
                yy = np.zeros((r, 1))
                yy[:m, 0] = y
                z, _, info = lp.dormqr("L", "N", qr, tau, yy, lwork=64, overwrite_c=1)  # Q [y; 0]
                return z[:, 0], None, m
            Q, _, info = lp.dorgqr(qr, tau, overwrite_a=1)
            z = Q[:, :m] @ y
            return z, Q[:, m:], m
        c, _, info = lp.dormqr("L", "T", qr, tau, res[:, None], lwork=64)  # Q^T res
        y, info = lp.dtrtrs(R, c[:r, 0], lower=0, trans=0)
        if info != 0:
            return None
        return y, (np.zeros((r, 0)) if need_null else None), r

    def solve(self, levels: list[LevelRows], n: int | None = None) -> Solution:
        """Solve the stack ``levels`` (level 0 first) over n variables (default: the columns of
        level 0's rows): each level in the nullspace Z of the equalities above, by the closed form
        when it meets every inequality in play, else by its reduced QP (:meth:`_qp_level`); then
        the higher inequalities are relaxed by their optimal slack (see the module docstring).

        Returns:
            The :class:`~wbc.solution.Solution` (the result type of every solver): ``x``, no named
            blocks (the formulation adds them), ``status`` "solved", "degraded" (a soft level's QP
            failed: the levels above are kept), "infeasible" (a hard level is not met to
            ``feas_tol``) or "failed" (the hard level's QP failed), ``message`` (the first level
            that is not ok), ``method`` "hqp", one :class:`~wbc.solution.LevelReport` per level.

        Raises:
            InputError: an empty stack, NaN / inf rows or negative row weights."""
        t_start = time.perf_counter()
        self._deadline = None if self.time_limit is None else time.thread_time() + self.time_limit
        if not levels:
            raise InputError("the stack has no level")
        n = levels[0].A.shape[1] if n is None else n
        x = np.zeros(n)
        x_prev = self._x_prev if self._x_prev is not None and self._x_prev.shape == (n,) else x
        Z: np.ndarray | None = None  # None = identity
        held = _HeldInequalities()  # the inequalities of the levels above, as they come
        reports: list[LevelReport] = []
        weighted: list[tuple[np.ndarray, np.ndarray]] = []
        status = "solved"
        lam2 = self.damping**2
        last = len(levels) - 1
        perf = time.perf_counter
        for k, L in enumerate(levels):
            t0 = perf()
            m, p = L.A.shape[0], L.C.shape[0]
            rep = LevelReport(L.name, L.hard, n_eq=m, n_in=p)
            self._check_rows(L)
            r = n if Z is None else Z.shape[1]
            Aw, bw = _weighted_rows(L)
            weighted.append((Aw, bw))
            if r == 0:
                rep.method = "skipped"
            else:
                AZ = Aw if Z is None else Aw @ Z
                res = bw - Aw @ x if m else bw
                step = self._level_step(k, L, AZ, res, Z, x, x_prev, held, lam2, k < last, rep)
                if not step.ok:
                    # keep the higher levels' solution (z = 0): the hard level failing is a
                    # failure, a soft level failing degrades the result
                    if L.hard:
                        status = "failed"
                    elif status == "solved":
                        status = "degraded"
                if step.z is not None:
                    x = x + (step.z if Z is None else Z @ step.z)
                if k < last and m:
                    N = self._level_nullspace(AZ, step, lam2, rep)
                    Z = N if Z is None else Z @ N
            if p:
                held.add(L, x)
            rep.time_us = (perf() - t0) * 1e6
            reports.append(rep)
        status = self._final_diagnostics(levels, reports, weighted, x, status)
        message = "" if status == "solved" else (first_failed_level(reports) or status)
        return Solution(x, {}, status, message, (perf() - t_start) * 1e6, "hqp",
                        sum(rep.iterations for rep in reports), _levels=reports)

    def _level_step(self, k: int, L: LevelRows, AZ, res, Z, x, x_prev, held: _HeldInequalities,
                    lam2: float, need_null: bool, rep: LevelReport) -> _LevelStep:
        """Level k's step z (in the coordinates of Z): the closed form if ``closed_form`` and it
        meets every inequality in play, else the level's QP (:meth:`_qp_level`). Sets the report's
        method, iterations and (a failed QP: z None) status."""
        if self.closed_form:
            step = self._closed_form(L, AZ, res, Z, x, held, lam2, need_null)
            if step.ok:
                rep.method = "lstsq"
                return step
        rep.method = self.backend
        z, svd, ok, rep.iterations, rep.method = self._qp_level(
            k, L, AZ, res, Z, x, x_prev, held.C, held.lo, held.hi, lam2)
        if not ok:
            rep.status = "failed"
            z = None
        return _LevelStep(ok, z, svd, None)

    def _closed_form(self, L: LevelRows, AZ, res, Z, x, held: _HeldInequalities, lam2: float,
                     need_null: bool) -> _LevelStep:
        """Closed-form (damped) least squares z = AZ^+ res (one QR when well conditioned and
        undamped, else the SVD; docs/theory.md §3.1); it is the level's optimum whenever x + Z z
        also satisfies every inequality in play to 1e-9 (then no slack is needed). ``ok``: it
        does; z None: the zero step (no objective row)."""
        m, p = L.A.shape[0], L.C.shape[0]
        svd = None
        fast = None
        if m:
            if lam2 == 0.0:
                fast = self._ls_qr(AZ, res, need_null)
            if fast is not None:
                z_ls = fast[0]
            else:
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
            z_ls = None  # zero step
        if p == 0 and held.n == 0:
            return _LevelStep(True, z_ls, svd, fast)
        x_try = x if z_ls is None else x + (z_ls if Z is None else Z @ z_ls)
        ok = True
        vmax = np.maximum.reduce
        tol = 1e-9
        if held.n:
            cx = held.C @ x_try
            ok = float(vmax(np.maximum(held.lo - cx, cx - held.hi))) <= tol
        if ok and p:
            cx = L.C @ x_try
            ok = float(vmax(np.maximum(L.lo - cx, cx - L.hi))) <= tol
        return _LevelStep(ok, z_ls if ok else None, svd, fast)

    def _level_nullspace(self, AZ: np.ndarray, step: _LevelStep, lam2: float, rep: LevelReport) -> np.ndarray:
        """An orthonormal basis N of null(AZ) (the levels below then work in Z N), from the QR or
        SVD the step already made, else from a new one; sets ``rep.rank``."""
        fast, svd = step.fast, step.svd
        if fast is not None:
            rep.rank = fast[2]
            return fast[1]
        if svd is None:
            # (the QP path or damping) the nullspace from the SVD
            fast = self._ls_qr(AZ, np.zeros(AZ.shape[0]), True) if lam2 == 0.0 else None
            if fast is not None:
                rep.rank = fast[2]
                return fast[1]
            _, s, Vt = np.linalg.svd(AZ, full_matrices=True)
            svd = (s, Vt)
        s, Vt = svd
        rank = int(np.sum(s > self.rank_tol * max(1.0, s[0]))) if s.size else 0
        rep.rank = rank
        return Vt[rank:].T

    def _final_diagnostics(self, levels: list[LevelRows], reports: list[LevelReport],
                           weighted: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray, status: str) -> str:
        """Diagnostics at the final solution: now for the hard levels (their status depends on
        them: "infeasible" past ``feas_tol``), on first read for the others. Keeps x for the next
        solve's warm start. Returns the stack's status."""
        # (A copy of x: the result's x may be changed by the caller; the weighted rows Aw, bw are
        # this solve's own arrays. Levels with inequalities are done now, as the caller may reuse
        # its C, lo, hi.)
        xd = x.copy()
        for L, rep, (Aw, bw) in zip(levels, reports, weighted):
            rep._source = _LevelDiagnostics(L, Aw, bw, xd)
            if L.hard or L.C.shape[0]:
                rep.diagnose()
                if L.hard and (rep._residual > self.feas_tol * max(1.0, math.sqrt(float(L.b @ L.b)))
                               or rep._violation > self.feas_tol) and rep.status == "ok":
                    rep.status = "infeasible"
                    if status == "solved":
                        status = "infeasible"
        self._x_prev = xd
        return status


class _ScaledSvd(NamedTuple):
    """A level's SVD coordinates (see :meth:`HierarchicalQP._qp_level`)."""

    rank: int  #: rk, the rank of AZ
    Vt: np.ndarray | None  #: V^T of AZ = U S V^T (None: no objective row)
    D: np.ndarray  #: (S_r^2 + lambda^2)^-1/2, size rk
    t: np.ndarray  #: the target of u: D S_r U_r^T res
    svd: tuple[np.ndarray, np.ndarray] | None  #: (s, Vt), reused for the level's nullspace
    B: np.ndarray | None  #: maps (u, c) to z (None: the identity)


class _ReducedQP(NamedTuple):
    """Stage A of a level's QP over y = (u, c, w): ``min 1/2 y^T H y + g^T y, lo <= C y <= hi``."""

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def _reduced_qp(L: LevelRows, sc: _ScaledSvd, r: int, Z, x, acc_C, acc_lo, acc_hi, lam2: float) -> _ReducedQP:
    """Stage A's QP (see :meth:`HierarchicalQP._qp_level`): identity Hessian in (u, w), lambda^2 on
    c (r: the size of z); the higher levels' relaxed inequalities (widened to keep z = 0 feasible despite their solver
    tolerance), then the level's own ones with their slack w, all about the current x."""
    p = L.C.shape[0]
    rk, B = sc.rank, sc.B
    n_acc = 0 if acc_C is None else acc_C.shape[0]
    nq = n_acc + p
    H = np.zeros((r + p, r + p))
    dg = np.arange(r + p)
    H[dg, dg] = 1.0
    H[dg[rk:r], dg[rk:r]] = lam2
    g = np.zeros(r + p)
    g[:rk] = -sc.t
    Cq = np.zeros((nq, r + p))
    lo = np.empty(nq)
    hi = np.empty(nq)
    if n_acc:
        Cx = acc_C @ x
        CZ = acc_C if Z is None else acc_C @ Z
        Cq[:n_acc, :r] = CZ if B is None else CZ @ B
        # (z = 0 stays feasible despite the higher levels' solver tolerance)
        np.minimum(acc_lo - Cx, 0.0, out=lo[:n_acc])
        np.maximum(acc_hi - Cx, 0.0, out=hi[:n_acc])
    if p:
        Ckx = L.C @ x
        CZ = L.C if Z is None else L.C @ Z
        Cq[n_acc:, :r] = CZ if B is None else CZ @ B
        Cq[n_acc:, r:] = -np.eye(p)
        lo[n_acc:] = L.lo - Ckx
        hi[n_acc:] = L.hi - Ckx
    return _ReducedQP(H, g, Cq, lo, hi)


def _reduced_start(sc: _ScaledSvd, Z, x, x_prev, r: int, p: int) -> np.ndarray:
    """The warm start of stage A: the last solve's solution x_prev in the coordinates (u, c, w)
    (u = D^-1 V_r^T z0, c = N^T z0 with z0 = Z^T (x_prev - x); w = 0)."""
    z0 = (x_prev - x) if Z is None else Z.T @ (x_prev - x)
    y0 = np.zeros(r + p)
    if sc.Vt is None:
        y0[:r] = z0
    else:
        rk = sc.rank
        vz = sc.Vt @ z0
        y0[:rk] = vz[:rk] / sc.D
        y0[rk:r] = vz[rk:]
    return y0


class _LevelStep(NamedTuple):
    """One level's step: whether it was solved, z (None: no step) and the factorisation it made
    (``svd``: (s, Vt) of AZ; ``fast``: :meth:`HierarchicalQP._ls_qr`'s (z, N, rank)), reused
    for the level's nullspace."""

    ok: bool
    z: np.ndarray | None
    svd: tuple[np.ndarray, np.ndarray] | None
    fast: tuple | None


@dataclass
class _HeldInequalities:
    """The inequalities of the levels solved so far, stacked as they come, each relaxed by its
    optimal slack (C None: none yet)."""

    C: np.ndarray | None = None
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None

    @property
    def n(self) -> int:
        return 0 if self.C is None else self.C.shape[0]

    def add(self, L: LevelRows, x: np.ndarray) -> None:
        """Hold level L's inequalities at the solution x: ``[min(lo, C x), max(hi, C x)]``."""
        v = L.C @ x
        # relax by the optimal slack (and a hair more, so that x stays strictly feasible
        # for the QPs below despite rounding)
        eps = 1e-10 + 1e-12 * np.abs(v)
        lo_k = np.minimum(L.lo, v - eps)
        hi_k = np.maximum(L.hi, v + eps)
        if self.C is None:
            self.C, self.lo, self.hi = L.C, lo_k, hi_k
        else:
            self.C = np.vstack((self.C, L.C))
            self.lo = np.concatenate((self.lo, lo_k))
            self.hi = np.concatenate((self.hi, hi_k))


def _weighted_rows(L: LevelRows) -> tuple[np.ndarray, np.ndarray]:
    """(W^1/2 A, W^1/2 b) of the level (its own arrays when it has no objective row)."""
    if not L.A.shape[0]:
        return L.A, L.b
    sw = np.sqrt(L.w)
    return L.A * sw[:, None], L.b * sw


def _lapack():
    """scipy.linalg.lapack (scipy comes with qpsolvers), or None (then the SVD path is used). The
    first call imports scipy (~240 ms here): :class:`~wbc.solvers.qp.PlanSolver` makes it when it
    is built, not at the first failing tick whose fallback needs it (measured: a 214 ms G1 tick)."""
    try:
        from scipy.linalg import lapack
    except ImportError:  # pragma: no cover
        return None
    return lapack
