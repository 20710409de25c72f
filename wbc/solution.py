"""The one result type of every formulation: the solution, its named blocks, the status, the levels.

Diagnostics are computed from the rows of the tick when they are first read: a control loop that
never reads ``levels`` or ``culprit`` pays for one matrix-vector product (which the status check
needs anyway) and two small copies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .certificate import Certificate
from .contact_forces import ContactForces, ForceKeys
from .plan import FORCE_REG

#: statuses, best first: "solved" (every level optimal, the hard rows hold to the stated tolerance),
#: "degraded" (the hard rows hold, a soft level's optimum could not be certified), "infeasible"
#: (a hard row cannot be met: the culprit is named), "failed" (the back end gave no usable answer,
#: or its answer fails the model's certificate, wbc/certificate.py: the message names the check)
STATUSES = ("solved", "degraded", "infeasible", "failed")


class LevelReport:
    """Per-level diagnostics: weighted residual of the equality rows, worst inequality violation,
    active inequalities, the row group with the largest error (``worst``), the back end that solved
    the level (``method``).

    ``met``: the level holds, not only optimally: its task residual (the weighted equality rows,
    without the force regularisation, which is a preference and never "met") is within
    ``tol (1 + max |target|)`` and its inequality violation within ``tol`` (the solver's ``hard_tol``,
    in the rows' own units). A soft level in conflict with the levels above is solved to its
    optimum ("ok", the solution "solved") and not met: ``state`` says "optimal, not met".
    """

    __slots__ = ("name", "hard", "n_eq", "n_in", "residual", "violation", "active", "worst", "status",
                 "method", "iterations", "time_us", "met", "task_residual")

    def __init__(self, name: str, hard: bool, n_eq: int, n_in: int, residual: float, violation: float,
                 active: int, worst: str, status: str, method: str = "", iterations: int = 0,
                 time_us: float = 0.0, met: bool | None = None, task_residual: float | None = None):
        self.name, self.hard, self.n_eq, self.n_in = name, hard, n_eq, n_in
        self.residual, self.violation, self.active, self.worst = residual, violation, active, worst
        self.status, self.method, self.iterations, self.time_us = status, method, iterations, time_us
        self.task_residual = residual if task_residual is None else task_residual
        self.met = (status == "ok") if met is None else bool(met)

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
                f"state={self.state!r}, method={self.method!r})")


#: the met tolerance of a reference-hierarchy level (its rows are not kept: absolute, the solvers'
#: default hard_tol)
HQP_MET_TOL = 1e-5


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
        worst, wv = "", -1.0
        for g in s.groups:
            if g.level != k or g.stop == g.start:
                continue
            if g.equality:
                gv = float(np.abs(s.Gx[g.start:g.stop] - s.hi[g.start:g.stop]).max())
            else:
                gv = float(np.maximum(s.lo[g.start:g.stop] - s.Gx[g.start:g.stop],
                                      s.Gx[g.start:g.stop] - s.hi[g.start:g.stop]).max())
            if gv > wv:
                worst, wv = g.name, gv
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
        for rep in self.levels:
            if rep.status != "ok":
                return (f"level {rep.name!r}: {rep.status}, worst row group {rep.worst!r} "
                        f"(residual {rep.residual:.3g}, violation {rep.violation:.3g})")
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

    @classmethod
    def from_hqp(cls, res, values: dict[str, np.ndarray], contact_names: tuple[str, ...] = ()) -> "Solution":
        """The Solution of a formulation solved by the reference :class:`~wbc.solvers.hqp.HierarchicalQP`
        (its per-level reports converted)."""
        reps = [LevelReport(r.name, False, r.n_eq, r.n_in, r.residual, r.violation, r.active, r.worst,
                            r.status, r.method, r.iterations, r.time_us,
                            met=r.status == "ok" and r.violation <= HQP_MET_TOL and r.residual <= HQP_MET_TOL)
                for r in res.levels]
        msg = "" if res.status == "solved" else (res.culprit() or res.status)
        return cls(res.x, values, res.status, msg, res.time_us, "hqp", 0, contact_names, _levels=reps)
