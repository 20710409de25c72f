"""The one result type of every formulation: the solution, its named blocks, the status, the levels.

Diagnostics are computed from the rows of the tick when they are first read: a control loop that
never reads ``levels`` or ``culprit`` pays for one matrix-vector product (which the status check
needs anyway) and two small copies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from .certificate import Certificate
from .contact_forces import ContactForces, ForceKeys
from .plan import FORCE_REG

#: statuses, best first: "solved" (every level optimal, the hard rows hold to the stated tolerance),
#: "degraded" (the hard rows hold, a soft level's optimum could not be certified), "infeasible"
#: (a hard row cannot be met: the culprit is named), "failed" (the back end gave no usable answer,
#: or its answer fails the model's certificate, wbc/certificate.py: the message names the check)
STATUSES = ("solved", "degraded", "infeasible", "failed")


#: the met tolerance of a level whose report does not carry one (absolute, the solvers' default
#: ``hard_tol``): the reference hierarchy's levels (its rows are not in a plan)
MET_TOL = 1e-5


class LevelReport:
    """Per-level diagnostics, the one report type of both solvers (:class:`~wbc.solvers.qp.PlanSolver`
    through :class:`RowSnapshot`, :class:`~wbc.solvers.hqp.HierarchicalQP` directly): weighted
    residual of the equality rows, worst inequality violation, active inequalities (within 1e-6),
    the row group with the largest error (``worst``), the back end that solved the level
    (``method``: a back-end name, "lstsq" for the closed form, "skipped" when no freedom was left),
    ``rank`` (the rank of the level's rows in the nullspace of those above; 0 where not computed).

    ``met``: the level holds, not only optimally: its task residual (the weighted equality rows,
    without the force regularisation, which is a preference and never "met") is within
    ``tol (1 + max |target|)`` and its inequality violation within ``tol`` (the solver's ``hard_tol``,
    in the rows' own units; :data:`MET_TOL` absolute where the report is given no ``met``). A soft
    level in conflict with the levels above is solved to its optimum ("ok", the solution "solved")
    and not met: ``state`` says "optimal, not met".

    A report may be lazy: ``residual``, ``violation``, ``active``, ``worst`` are then computed on
    first read by its ``source`` (an object with ``fill(report)``, which sets the private numbers,
    and ``worst(report) -> str``), so a control loop that never reads them does not pay for them.
    """

    __slots__ = ("name", "hard", "n_eq", "n_in", "_residual", "_violation", "_active", "_worst", "status",
                 "method", "iterations", "time_us", "_met", "_task_residual", "rank", "_source", "_worst_source")

    def __init__(self, name: str, hard: bool = False, n_eq: int = 0, n_in: int = 0, residual: float = 0.0,
                 violation: float = 0.0, active: int = 0, worst: str = "", status: str = "ok", method: str = "",
                 iterations: int = 0, time_us: float = 0.0, met: bool | None = None,
                 task_residual: float | None = None, rank: int = 0, source=None):
        self.name, self.hard, self.n_eq, self.n_in = name, bool(hard), n_eq, n_in
        self._residual, self._violation, self._active, self._worst = residual, violation, active, worst
        self.status, self.method, self.iterations, self.time_us = status, method, iterations, time_us
        self._task_residual = task_residual
        self._met = None if met is None else bool(met)
        self.rank = rank
        self._source = source  # fills the numbers on first read (None: they are set)
        self._worst_source = None  # names ``worst`` on first read (set by the source's fill)

    def diagnose(self) -> None:
        """Compute the lazy numbers now (a no-op when they are set)."""
        src = self._source
        if src is not None:
            self._source = None
            self._worst_source = src
            src.fill(self)

    @property
    def residual(self) -> float:
        """|| W^1/2 (A x - b) || of the level's equality rows at the solution."""
        self.diagnose()
        return self._residual

    @property
    def violation(self) -> float:
        """The largest violation of the level's inequality rows at the solution (>= 0)."""
        self.diagnose()
        return self._violation

    @property
    def active(self) -> int:
        """The level's inequalities at a bound (within 1e-6)."""
        self.diagnose()
        return self._active

    @property
    def worst(self) -> str:
        """The row group with the largest error ("" when none has one)."""
        self.diagnose()
        src = self._worst_source
        if src is not None:
            self._worst_source = None
            self._worst = src.worst(self)
        return self._worst

    @property
    def task_residual(self) -> float:
        """The residual without the force regularisation rows (a preference, never "met")."""
        return self.residual if self._task_residual is None else self._task_residual

    @property
    def met(self) -> bool:
        """The level holds (see the class docstring)."""
        if self._met is not None:
            return self._met
        return self.status == "ok" and self.violation <= MET_TOL and self.residual <= MET_TOL

    @property
    def state(self) -> str:
        """"met", "optimal, not met" (a soft level solved to its optimum that does not hold), or the
        status ("infeasible", "failed", "degraded")."""
        if self.status != "ok":
            return self.status
        return "met" if self.met else "optimal, not met"

    def __repr__(self) -> str:
        return (f"LevelReport({self.name!r}, residual={self.residual:.3g}, violation={self.violation:.3g}, "
                f"n_eq={self.n_eq}, n_in={self.n_in}, active={self.active}, status={self.status!r}, "
                f"state={self.state!r}, method={self.method!r}, rank={self.rank})")


def worst_group(err: np.ndarray, groups: Iterable[tuple[str, slice]]) -> tuple[str, float]:
    """The row group with the largest row error: (name, its largest entry of ``err``), ("", -1.0)
    when no group has a row. ``err``: one error per row (|G x - g| for an equality row,
    ``max(lo - C x, C x - hi)`` for an inequality one, signed: negative inside its bounds);
    ``groups``: (name, rows) pairs; the first of equal ones is kept. The one rule behind every
    "worst row group" of the solvers (the levels' reports, the hard rows' least-violation point)."""
    best, best_v = "", -1.0
    for name, sl in groups:
        if sl.stop > sl.start:
            v = float(err[sl].max())
            if v > best_v:
                best, best_v = name, v
    return best, best_v


def first_failed_level(levels: list[LevelReport]) -> str:
    """The first level that is not ok, with its worst row group, residual and violation ("" when
    every level is ok): the message of an unsolved answer."""
    for rep in levels:
        if rep.status != "ok":
            return (f"level {rep.name!r}: {rep.status}, worst row group {rep.worst!r} "
                    f"(residual {rep.residual:.3g}, violation {rep.violation:.3g})")
    return ""


@dataclass(eq=False)
class RowSnapshot:
    """What the diagnostics need of one tick: G x and the bounds (copies), the row layout."""

    Gx: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    level_names: list[str]
    level_hard: np.ndarray
    level_start: np.ndarray
    level_neq: np.ndarray
    groups: list  # plan.RowGroup (constant per structure)
    tol: float
    #: the back end that produced each level's answer (None: the solution's method for all)
    level_methods: list[str] | None = None


def _levels(s: RowSnapshot, status: str, method: str, iterations: int) -> list[LevelReport]:
    out = []
    for k, name in enumerate(s.level_names):
        a, e = int(s.level_start[k]), int(s.level_start[k + 1])
        q = a + int(s.level_neq[k])
        r = s.Gx[a:q] - s.hi[a:q]
        res = math.sqrt(float(r @ r)) if r.size else 0.0
        tres, tmax = res, 0.0  # the task rows' residual, without the force regularisation (a preference)
        for g in s.groups:
            if g.level == k and g.code == FORCE_REG and g.stop > g.start:
                rg = r[g.start - a:g.stop - a]
                tres = math.sqrt(max(tres * tres - float(rg @ rg), 0.0))
        if q > a:
            tg = s.hi[a:q].copy()
            for g in s.groups:
                if g.level == k and g.code == FORCE_REG:
                    tg[g.start - a:g.stop - a] = 0.0
            tmax = float(np.abs(tg).max())
        dlo = s.lo[q:e] - s.Gx[q:e]
        dhi = s.Gx[q:e] - s.hi[q:e]
        viol = np.maximum(dlo, dhi)
        v = max(float(viol.max()), 0.0) if viol.size else 0.0
        act = int(np.count_nonzero(np.minimum(np.abs(dlo), np.abs(dhi)) < 1e-6)) if viol.size else 0
        err = np.concatenate([np.abs(r), viol])  # the level's row errors (rows a..e)
        worst, _ = worst_group(err, ((g.name, slice(g.start - a, g.stop - a)) for g in s.groups if g.level == k))
        hard = bool(s.level_hard[k])
        if hard:
            st = "ok" if max(v, float(np.abs(r).max()) if r.size else 0.0) <= s.tol else "infeasible"
        else:
            st = "ok" if status in ("solved", "degraded") else status
        met = st == "ok" and v <= s.tol and tres <= s.tol * (1.0 + tmax)
        lm = s.level_methods[k] if s.level_methods is not None and k < len(s.level_methods) else method
        out.append(LevelReport(name, hard, q - a, e - q, res, v, act, worst, st, lm or method, iterations,
                               met=met, task_residual=tres))
    return out


@dataclass(eq=False)
class Solution:
    """A formulation's answer for one tick.

    ``x``: the variables; ``values``: its named blocks and derived quantities ("qdot" for IDK;
    "udot", "tau" and one entry per contact for inverse dynamics); ``status`` (see STATUSES) and
    ``message`` (never empty unless solved); ``levels``: per-level reports, computed on first read;
    ``unmet_levels``: the soft levels only optimal, not met; ``certificate``: the answer checked
    against the model (:class:`~wbc.certificate.Certificate`: named residuals and margins), None
    where the formulation has none; ``method``: the back end(s) that produced the answer
    ("proxsuite+daqp": DAQP solved the levels ProxSuite failed; "daqp>hqp": a fallback).
    """

    x: np.ndarray
    values: dict[str, np.ndarray]
    status: str
    message: str = ""
    time_us: float = 0.0
    method: str = ""
    iterations: int = 0
    contact_names: tuple[str, ...] = ()
    info: dict = field(default_factory=dict)  # formulation-specific diagnostics
    fill_us: float = 0.0  # the plan's fill (including the frame gather)
    solve_us: float = 0.0  # the solver call(s) and the hard-row check
    #: the answer checked against the model (wbc/certificate.py), None where the formulation has none
    certificate: Certificate | None = None
    certify_us: float = 0.0  # the named blocks and the certificate
    _snap: RowSnapshot | None = field(default=None, repr=False)
    _levels: list[LevelReport] | None = field(default=None, repr=False)
    #: the force_keys of contact_names, where the formulation keeps them (None: derived when read)
    _force_keys: ForceKeys | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.status in ("solved", "degraded")

    @property
    def levels(self) -> list[LevelReport]:
        if self._levels is None:
            self._levels = [] if self._snap is None else _levels(self._snap, self.status, self.method,
                                                                 self.iterations)
        return self._levels

    @property
    def unmet_levels(self) -> list[str]:
        """The soft levels solved to their optimum that do not hold (:attr:`LevelReport.met`): a
        best-effort lower level, in conflict with the levels above, as opposed to one that holds."""
        return [rep.name for rep in self.levels if not rep.hard and rep.status == "ok" and not rep.met]

    def culprit(self) -> str:
        """The first level that is not ok and its worst row group; on a solved answer, the first
        soft level that is only optimal ("optimal, not met", with its residual and violation);
        "" when every level holds."""
        failed = first_failed_level(self.levels)
        if failed:
            return failed
        if self.status != "solved":
            return self.message
        for rep in self.levels:
            if not rep.hard and not rep.met:
                return (f"level {rep.name!r}: optimal, not met, worst row group {rep.worst!r} "
                        f"(task residual {rep.task_residual:.3g}, violation {rep.violation:.3g})")
        return ""

    # named blocks
    @property
    def qdot(self) -> np.ndarray:
        return self.values["qdot"]

    @property
    def udot(self) -> np.ndarray:
        return self.values["udot"]

    @property
    def tau(self) -> np.ndarray:
        return self.values["tau"]

    @property
    def forces(self) -> ContactForces:
        """Contact forces keyed by frame as the plant and the profile name them (``"FL_FOOT"``; a
        contact given a name keeps it); the old ``"contact:FL_FOOT"`` keys are aliases for one
        release; a missing key raises :class:`~wbc.contact_forces.UnknownContactError` naming the
        keys that exist."""
        return ContactForces(self.values, self.contact_names, self._force_keys)
