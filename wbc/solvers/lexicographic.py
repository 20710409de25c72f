"""Strict levels in one DAQP call: the exact lexicographic problem (docs/theory.md §7.1).

The problem (the hard rows, then the soft levels k = 1..L in order)::

    lex-min over x of  ( V_1(x), ..., V_L(x), T(x) )   s.t. the hard rows
    V_k(x) = ||G_k x - g_k||^2 + dist(C_k x, [lo_k, hi_k])^2      (the level's value)
    T(x)   = sum_j t_j x_j^2                                     (the tie-break, below every level)

with G_k the level's (weighted) equality rows and C_k its inequality rows, as the plan stores them
(wbc/plan.py). DAQP's hierarchical mode (Arnström et al. 2022; ``daqp.solve`` with
``break_points``) solves lexicographic least violation exactly, but of *row-normalised* rows: a
row ``a^T y = b`` (or ``lo <= a^T y <= hi``) of a soft block counts ``(violation / ||a||)^2``, so
called on the plan's rows directly it solves another problem (14x off in the worst of 50 random
stacks, benchmarks/RESULTS.md). Here each level is rewritten so that all its rows have one norm c_k,
which makes DAQP's level objective V_k / c_k^2:

* its equality rows by an orthogonal transform W_k (which keeps ||G_k x - g_k||): with
  G_k G_k^T = U diag(lambda) U^T, the rows of U^T G_k are orthogonal, and a Sylvester-Hadamard matrix
  (entries +-1/sqrt(M), M the power of two >= m_k) mixes them, padded with zero rows, into M rows of
  equal norm c_k^2 = sum(lambda) / M (the Schur-Horn theorem; here without the Givens sequence of
  Chan and Li 1983): W_k = H_M[:, :m_k] U^T. When G_k G_k^T is diagonal (rows with disjoint
  supports: posture and force regularisation rows) U is the identity and no eigen-decomposition
  is made;
* its inequality rows by a slack s_i each: ``lo_i <= C_i x - c_k s_i <= hi_i`` joins the hard block
  (a free s meets it) and the level gets the unit row ``s_i = 0``, whose least violation is
  dist(C_i x, [lo_i, hi_i]) / c_k.

So DAQP's level k minimises V_k over the optimal set of the levels above, the plan's lexicographic
problem, with no hold band, no proximal term and no damping inside a level. The tie-break
``eps^2 ||x||^2 + plan.tiebreak`` comes below every level: a block of unit rows y_j = 0 over the
variables t names, with x = D y, D_j = sqrt(t_min / t_j) (so that they weigh t_j; every row is then
written in y, G D, before its norms are equalised), then unit rows
x_j = 0 over the others (the contact forces' tie-break leaves the accelerations to it). It picks one
point of the optimal set and never changes a level's value; what it does not do is trade a level's
accuracy for a smaller x near a singularity (the hard rows, e.g. velocity limits, bound x there). Measured on 200 random 8-variable stacks
with inequalities at every level: every level within 2e-8 relative of an independent exact solve
(tests/test_lexicographic.py).

The layout (rows, slack columns, Hadamard blocks) is fixed per plan; a tick copies the rows into
it (:meth:`DaqpHierarchy.solve`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

from .. import kernel

SOFT_OK = (1, 2)  #: DAQP exit flags of a solved hierarchy (2: optimal with soft rows violated)
#: a call's centre, (1 + RECENTRE) times the answer predicted from the last two (see
#: DaqpHierarchy.solve and _centred): 1e-3 measured best of
#: 1e-2 / 1e-3 / 1e-4 on 220 random stacks (worst level 0.023 / 0.077 / 0.2 of the 1e-6 tolerance);
#: centred at y1 itself DAQP stopped at a degenerate start on 24 of 100 (exit flag 3), at
#: (1 - RECENTRE) y1 on 1 of 60 (and the worst level was 0.17)
RECENTRE = 1e-3
#: a call whose answer is more than REFINE (1 + |y|) from its centre is followed by a second one
#: (the bias is ~rho_soft times that distance: 0.02 of the tolerance at 1e-3 |y| on random stacks).
#: 5e-2, not 1e-2: on 2 s solo12 and go2 trots the second call moved the answer by at most 1.3e-9
#: (1 + |y|) where the first landed within 5e-2 (649 ticks), and the worst level on 200 random
#: stacks stayed 0.0048 / 0.011 of the tolerance; the trot's DAQP calls 1.28 -> 1.09 a tick
REFINE = 5e-2
#: how closely the hierarchy's answer must meet the hard rows (after its polish), relative to
#: 1 + |bound|; else the per-level cascade solves the tick (its active set meets them to rounding)
HARD_EXACT = 1e-10
#: the polish moves x only when a hard row is missed by more than POLISH_TOL (1 + |bound|); the
#: inequalities within NEAR_BOUND (1 + |bound|) of a bound are held at it (see _polish)
POLISH_TOL = 1e-12
NEAR_BOUND = 1e-8


class HierarchyResult(NamedTuple):
    """One hierarchical solve: x (size n), whether DAQP solved it, its exit flag and iterations."""

    x: np.ndarray
    ok: bool
    flag: int
    iterations: int


def hadamard(M: int) -> np.ndarray:
    """The Sylvester-Hadamard matrix of size M (a power of two), scaled to be orthogonal."""
    if M == 0:
        return np.zeros((0, 0))
    H = np.ones((1, 1))
    while H.shape[0] < M:
        H = np.block([[H, H], [H, -H]])
    return H / np.sqrt(M)


class DaqpHierarchy:
    """The equal-norm hierarchy of one plan (see the module docstring), solved by one DAQP call.

    The last blocks: the tie-break's unit rows (the variables with t_j > 0), then unit rows on the
    other variables (min ||x_rest||^2 below it), so that every variable is fixed and the answer
    does not depend on where a call is centred (see :meth:`_centred`).

    Args:
        mh: the number of hard rows (the plan's first rows).
        n: the plan's variables.
        levels: each soft level's (equality rows, inequality rows), slices of the plan's rows.
        sense: the plan's row senses (5 equality, 0 inequality; DAQP's codes).
        tie: the tie-break weights t (size n, >= 0; all zero: no tie-break block).
        native: the fill and the polish in C++ (``wbc._kernel``, wbc/csrc/hierarchy.cpp); None: when
            the kernel is built and ``WBC_KERNEL`` is not 0 (:func:`wbc.kernel.enabled`). This
            Python path is the reference it is tested against (tests/test_lexicographic.py).
    """

    def __init__(self, mh: int, n: int, levels: list[tuple[slice, slice]], sense: np.ndarray, tie: np.ndarray,
                 native: bool | None = None):
        L = len(levels)
        me = np.array([eqs.stop - eqs.start for eqs, _ in levels], dtype=int)
        p = np.array([ins.stop - ins.start for _, ins in levels], dtype=int)
        M = np.array([_padded(int(m)) for m in me], dtype=int)
        tie_cols = np.flatnonzero(tie > 0.0)
        rest = np.flatnonzero(tie <= 0.0)  # (then min ||x_rest||^2: no direction left free)
        nt, nr, ps = tie_cols.size, rest.size, int(p.sum())
        rows = mh + ps + int((M + p).sum()) + nt + nr
        self.n, self.mh, self.M = n, mh, M
        self.hard_is_eq = sense[:mh] == 5  # (the polish of solve)
        A = np.zeros((rows, n + ps))
        self.lo, self.hi = np.zeros(rows), np.zeros(rows)
        self.sense = np.zeros(rows, dtype=np.int32)
        self.sense[:mh] = sense[:mh]
        # the soft equality rows, level by level: their transform W (block diagonal, Hadamard blocks
        # H_M[:, :m_k], times U_k^T per tick where a level's rows are not orthogonal) and rows
        eq_src = np.concatenate([np.arange(e.start, e.stop) for e, _ in levels] + [np.zeros(0, int)])
        self.eq_src = _as_slice(eq_src)
        self.n_eq = int(me.sum())
        self.W = np.zeros((int(M.sum()), self.n_eq))
        self.blocks = []  # per level with 2+ rows: (its W rows, its K block, H_M[:, :m_k])
        eq_dst, lvl_of_eq, sl_rows, sl_cols, sl_lvl, spec = [], [], [], [], [], []
        r, col, hb, e0, w0 = mh + ps, n, mh, 0, 0
        bps = [mh + ps]
        for k in range(L):
            eqs, ins = levels[k]
            spec.append((eqs.start, me[k], M[k], r, ins.start, p[k], hb, col))  # (the kernel's layout)
            Hd = hadamard(int(M[k]))[:, :me[k]]
            self.W[w0:w0 + M[k], e0:e0 + me[k]] = Hd
            if me[k] >= 2:
                self.blocks.append((slice(w0, w0 + M[k]), slice(e0, e0 + me[k]), Hd))
            eq_dst.append(np.arange(r, r + M[k]))
            lvl_of_eq.append(np.full(me[k], k))
            sl_rows.append(np.arange(hb, hb + p[k]))
            sl_cols.append(np.arange(col, col + p[k]))
            sl_lvl.append(np.full(p[k], k))
            A[r + M[k] + np.arange(p[k]), col + np.arange(p[k])] = 1.0  # s_i = 0
            r, col, hb, e0, w0 = r + M[k] + p[k], col + p[k], hb + p[k], e0 + me[k], w0 + M[k]
            bps.append(r)
        cat = np.concatenate
        self.eq_dst = _as_slice(cat(eq_dst))
        self.eq_starts = np.cumsum(np.r_[0, me[:-1]])[me > 0]  # (reduceat: each level's trace)
        self.eq_levels = np.flatnonzero(me > 0)
        lvl = cat(lvl_of_eq)
        self.off = (lvl[:, None] == lvl[None, :]) & ~np.eye(lvl.size, dtype=bool)  # within-level pairs
        off_level = np.broadcast_to(lvl[:, None], self.off.shape)[self.off]  # (grouped by level)
        multi = np.flatnonzero(me >= 2)  # the levels of self.blocks, in order
        self.off_starts = np.searchsorted(off_level, multi)
        self._bent = [False] * len(self.blocks)  # whose W block holds U_k^T (else H_M alone)
        self.ins_src = cat([np.arange(i.start, i.stop) for _, i in levels] + [np.zeros(0, int)])
        self.sl_rows, self.sl_cols, self.sl_lvl = cat(sl_rows), cat(sl_cols), cat(sl_lvl)
        self.c = np.ones(L)  # each level's row norm c_k (1: no equality row)
        self.filled = r  # the rows each fill writes (the tie-break's below them are constant)
        A[r + np.arange(nt), tie_cols] = 1.0  # y_j = 0 (tie-break)
        A[r + nt + np.arange(nr), rest] = 1.0  # x_j = 0 below it, for the variables it leaves out
        bps += [b for b, m in ((r + nt, nt), (r + nt + nr, nr)) if m]
        self.A = A
        self._zero = np.zeros(n + ps)
        self.y = self._zero  # the last answer (x / D, s): the next solve is centred next to it
        self.y_prev: np.ndarray | None = None  # the answer before it (None: no motion known)
        self._lo_c, self._hi_c = np.zeros(rows), np.zeros(rows)
        self.break_points = np.array(bps, dtype=np.int32)
        d = np.ones(n)
        if tie_cols.size:
            t = tie[tie_cols]
            d[tie_cols] = np.sqrt(t.min() / t)
        self.d = None if np.all(d == 1.0) else d  # x = D y (None: the identity)
        self._spec = np.array(spec, dtype=np.int64).reshape(-1, 8)
        self._native = kernel.hierarchy_enabled() if native is None else bool(native)
        self._handle = None  # the kernel's binding of the plan's buffers (see _bind)
        self._bound: tuple = ()

    def _bind(self, G: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        """The kernel's handle on these buffers (bound again if the caller passes other arrays)."""
        if self._bound and self._bound[0] is G and self._bound[1] is lo and self._bound[2] is hi:
            return
        d = np.zeros(0) if self.d is None else self.d
        self._handle = kernel.bind_hierarchy(G, lo, hi, self.A, self.lo, self.hi, d, self.hard_is_eq, self._spec,
                                             self.mh, np.array([POLISH_TOL, NEAR_BOUND, HARD_EXACT]))
        self._bound = (G, lo, hi)

    def fill(self, G: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
        """The plan's current rows into the layout; False if a level's equality rows are all zero
        (no norm to equalise). Native: one C++ call; else a fixed number of numpy calls, plus one
        eigen-decomposition per level whose rows are not orthogonal (its eigenvectors' largest
        entries made positive, as the kernel's are)."""
        if self._native:
            self._bind(G, lo, hi)
            return kernel.hierarchy_fill(self._handle)
        A, n, mh = self.A, self.n, self.mh
        if self.d is not None:  # the rows in y (x = D y): their norms are equalised there
            G = G * self.d
        np.copyto(A[:mh, :n], G[:mh])
        np.copyto(self.lo[:mh], lo[:mh])
        np.copyto(self.hi[:mh], hi[:mh])
        if self.n_eq:
            Ge = G[self.eq_src]
            K = Ge @ Ge.T
            tr = np.add.reduceat(K.diagonal(), self.eq_starts)
            if not tr.min() > 0.0:
                return False
            self.c[self.eq_levels] = np.sqrt(tr / self.M[self.eq_levels])
            if self.blocks:
                bent = np.add.reduceat(K[self.off] != 0.0, self.off_starts)
                for j, (wb, kb, Hd) in enumerate(self.blocks):  # (orthogonal rows: H_M alone, U = I)
                    if bent[j]:
                        np.matmul(Hd, _canonical(lapack.dsyev(K[kb, kb])[1]).T, out=self.W[wb, kb])
                        self._bent[j] = True
                    elif self._bent[j]:
                        self.W[wb, kb] = Hd
                        self._bent[j] = False
            dst = self.eq_dst
            if isinstance(dst, slice):  # (views: written in place)
                np.matmul(self.W, Ge, out=A[dst, :n])
                np.matmul(self.W, hi[self.eq_src], out=self.lo[dst])
                np.copyto(self.hi[dst], self.lo[dst])
            else:
                A[dst, :n] = self.W @ Ge
                self.lo[dst] = self.hi[dst] = self.W @ hi[self.eq_src]
        if self.ins_src.size:
            A[self.sl_rows, :n] = G[self.ins_src]
            A[self.sl_rows, self.sl_cols] = -self.c[self.sl_lvl]
            self.lo[self.sl_rows] = lo[self.ins_src]
            self.hi[self.sl_rows] = hi[self.ins_src]
        return True

    def solve(self, solve, G: np.ndarray, lo: np.ndarray, hi: np.ndarray, kw: dict) -> HierarchyResult:
        """The plan's rows (G, lo, hi: its current buffers) into the layout, then ``solve``
        (``daqp.solve``, DAQP's settings ``kw``) centred next to the answer predicted from the last
        two, y + (y - y_prev) (see :meth:`_centred`); again centred next to this answer when it is
        more than REFINE from the centre (the first tick, a jump). After a failure the next solve
        starts from the origin; after :meth:`restart` (the caller solved another plan in between)
        from the last answer, with no motion assumed. (Why the prediction: docs/decisions.md,
        "Exact strict levels".)"""
        n = self.n
        if not self.fill(G, lo, hi):
            return HierarchyResult(np.zeros(n), False, 0, 0)
        y_last = self.y
        c = (1.0 + RECENTRE) * (y_last if self.y_prev is None else 2.0 * y_last - self.y_prev)
        y, flag, it = self._centred(solve, kw, c)
        if flag not in SOFT_OK:
            self.y, self.y_prev = self._zero, None
            return HierarchyResult(np.zeros(n), False, flag, it)
        if float(np.abs(y - c).max()) > REFINE * (1.0 + float(np.abs(y).max())):
            y2, flag2, k = self._centred(solve, kw, (1.0 + RECENTRE) * y)
            it += k
            if flag2 in SOFT_OK:  # (else the first answer, biased by ~rho |y - c|)
                y = y2
        self.y, self.y_prev = y, y_last
        x = y[:n] * (1.0 if self.d is None else self.d)
        if mh := self.mh:
            if self._native:
                x = None if kernel.hierarchy_polish(self._handle, x) == 2 else x
            else:
                x = _polish(G[:mh], lo[:mh], hi[:mh], self.hard_is_eq, x)
            if x is None:  # (hard rows missed: the caller's per-level cascade holds them exactly)
                self.y, self.y_prev = self._zero, None
                return HierarchyResult(np.zeros(n), False, 0, it)
        return HierarchyResult(x, True, flag, it)

    def restart(self) -> None:
        """Forget the motion: the next solve is centred at the last answer (another plan was
        solved since, so the last two answers are not consecutive ticks)."""
        self.y_prev = None

    def _centred(self, solve, kw: dict, y0: np.ndarray) -> tuple[np.ndarray, int, int]:
        """One hierarchical call in the step y - y0: (y, exit flag, iterations).

        DAQP solves each soft level as the least-distance problem ``min ||d||^2 + ||v||^2 / rho``
        over the step d (v the level's violations, rho = ``rho_soft``, 1e-6; DAQP's
        src/hierarchical.c), so a level's violation is off its optimum by about rho times the step:
        from the origin, the certificate's conflicting ur5 levels ended 7.9e-6 rad/s off (a smaller
        rho made DAQP fail on random stacks). Centred within e of the answer the bias is ~rho e.
        :meth:`solve` centres a call at (1 + RECENTRE) times the last answer: e ~ 1e-3 |y|, and not
        at a vertex of the active rows (where DAQP's start is degenerate). No direction is left to
        the centre: the last blocks fix every variable (see the class docstring), else a direction
        that no row fixes would take the centre's value and grow by 1 + RECENTRE per tick."""
        b = self.A @ y0
        np.subtract(self.lo, b, out=self._lo_c)
        np.subtract(self.hi, b, out=self._hi_c)
        d, _, flag, info = solve(None, None, self.A, self._hi_c, self._lo_c, self.sense, self.break_points, **kw)
        y = y0 + np.asarray(d)
        flag = int(flag) if np.all(np.isfinite(y)) else 0
        return y, flag, int(info.get("iterations", 0))


def _polish(Gh: np.ndarray, lo: np.ndarray, hi: np.ndarray, eq: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x moved by the minimum-norm step onto the hard rows when it misses one by more than 1e-12
    (1 + |bound|) (equalities to their value, inequalities at or past a bound to it; one Cholesky
    solve, only then, or an SVD where the held rows are dependent): DAQP's hierarchy meets them to
    its primal tolerance, ~1e-9 in the rows' units (solo12 balance: 3.5e-9 N m on the dynamics rows
    before the centred call; a ur5 torque limit 8.4e-9 N m over, where the per-level cascade met it
    to rounding; on a solo12 trot 80% of ticks miss by more than 1e-12, median 1.5e-9). A step of
    that size moves a level's value by about as much (well inside its 1e-6 relative). None if the
    rows are still missed by more than HARD_EXACT (1 + |bound|) after it: a solo12 stance with
    torque limits where DAQP's hierarchy ended 4.3e-7 N m past a limit, and the step (on more held
    rows than variables) 1.1e-6."""
    g = Gh @ x
    target = np.clip(g, lo, hi)
    target[eq] = hi[eq]
    r = target - g
    if not (np.abs(r) > POLISH_TOL * (1.0 + np.abs(target))).any():
        return x
    # the rows to hold: the equalities, and the inequalities at or past a bound (within 1e-8 of it:
    # held at it, else the step pushed an active torque limit 1.7e-7 N m over)
    near_hi, near_lo = g >= hi - NEAR_BOUND * (1.0 + np.abs(hi)), g <= lo + NEAR_BOUND * (1.0 + np.abs(lo))
    target = np.where(near_hi, hi, np.where(near_lo, lo, target))
    target[eq] = hi[eq]
    rows = eq | near_hi | near_lo
    Gr, rr = Gh[rows], target[rows] - g[rows]
    scale = HARD_EXACT * (1.0 + np.minimum(np.abs(lo), np.abs(hi)))

    def meets(xc: np.ndarray) -> bool:
        gc = Gh @ xc
        miss = np.maximum(np.maximum(lo - gc, gc - hi), np.where(eq, np.abs(gc - hi), 0.0))
        return bool(np.all(miss <= scale))

    # the step dx = Gr^T (Gr Gr^T)^-1 rr by a Cholesky factor (15 us on 20 x 30 rows, against
    # 176 us for the SVD of lstsq on the test machine); held rows that are dependent (more than
    # the variables, or rank-deficient) leave Gr Gr^T singular: then the SVD's minimum-norm step
    dx = _min_norm_step(Gr, rr)
    if dx is not None and meets(x + dx):
        return x + dx
    dx = np.linalg.lstsq(Gr, rr, rcond=1e-12)[0]
    for xc in (x + dx, x):  # (the step, else x as it was, whichever meets the rows)
        if meets(xc):
            return xc
    return None


def _min_norm_step(Gr: np.ndarray, r: np.ndarray) -> np.ndarray | None:
    """The minimum-norm dx with Gr dx = r when Gr has full row rank (a Cholesky factor of
    Gr Gr^T, LAPACK dpotrf/dpotrs), else None."""
    c, info = lapack.dpotrf(Gr @ Gr.T)
    if info != 0:
        return None
    z, info = lapack.dpotrs(c, r)
    return Gr.T @ z if info == 0 and np.all(np.isfinite(z)) else None


def _canonical(U: np.ndarray) -> np.ndarray:
    """U's columns (eigenvectors) with the sign that makes each one's largest entry positive (the
    first such entry on a tie), in place: the kernel's convention (wbc/csrc/hierarchy.cpp)."""
    j = np.arange(U.shape[1])
    U[:, U[np.abs(U).argmax(axis=0), j] < 0.0] *= -1.0
    return U


def _as_slice(idx: np.ndarray):
    """A slice for consecutive indices (a view, no copy), else the index array."""
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _padded(m: int) -> int:
    """The power of two >= m (0 for 0)."""
    return 0 if m == 0 else 1 << (m - 1).bit_length()


__all__ = ["DaqpHierarchy", "HierarchyResult", "SOFT_OK", "hadamard"]
