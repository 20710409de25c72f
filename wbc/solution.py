"""The one result type of every formulation: the solution, its named blocks, the status, the levels.

Diagnostics are computed from the rows of the tick when they are first read: a control loop that
never reads ``levels`` or ``culprit`` pays for one matrix-vector product (which the status check
needs anyway) and two small copies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .contact_forces import ContactForces

#: statuses, best first: "solved" (every level optimal, the hard rows hold to the stated tolerance),
#: "degraded" (the hard rows hold, a soft level's optimum could not be certified), "infeasible"
#: (a hard row cannot be met: the culprit is named), "failed" (the back end gave no usable answer)
STATUSES = ("solved", "degraded", "infeasible", "failed")


class LevelReport:
    """Per-level diagnostics: weighted residual of the equality rows, worst inequality violation,
    active inequalities, the row group with the largest error (``worst``)."""

    __slots__ = ("name", "hard", "n_eq", "n_in", "residual", "violation", "active", "worst", "status",
                 "method", "iterations", "time_us")

    def __init__(self, name: str, hard: bool, n_eq: int, n_in: int, residual: float, violation: float,
                 active: int, worst: str, status: str, method: str = "", iterations: int = 0,
                 time_us: float = 0.0):
        self.name, self.hard, self.n_eq, self.n_in = name, hard, n_eq, n_in
        self.residual, self.violation, self.active, self.worst = residual, violation, active, worst
        self.status, self.method, self.iterations, self.time_us = status, method, iterations, time_us

    def __repr__(self) -> str:
        return (f"LevelReport({self.name!r}, residual={self.residual:.3g}, violation={self.violation:.3g}, "
                f"n_eq={self.n_eq}, n_in={self.n_in}, active={self.active}, status={self.status!r})")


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


def _levels(s: RowSnapshot, status: str, method: str, iterations: int) -> list[LevelReport]:
    out = []
    for k, name in enumerate(s.level_names):
        a, e = int(s.level_start[k]), int(s.level_start[k + 1])
        q = a + int(s.level_neq[k])
        r = s.Gx[a:q] - s.hi[a:q]
        res = math.sqrt(float(r @ r)) if r.size else 0.0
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
        out.append(LevelReport(name, hard, q - a, e - q, res, v, act, worst, st, method, iterations))
    return out


@dataclass(eq=False)
class Solution:
    """A formulation's answer for one tick.

    ``x``: the variables; ``values``: its named blocks and derived quantities ("qdot" for IDK;
    "udot", "tau" and one entry per contact for inverse dynamics); ``status`` (see STATUSES) and
    ``message`` (never empty unless solved); ``levels``: per-level reports, computed on first read.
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
    _snap: RowSnapshot | None = field(default=None, repr=False)
    _levels: list[LevelReport] | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.status in ("solved", "degraded")

    @property
    def levels(self) -> list[LevelReport]:
        if self._levels is None:
            self._levels = [] if self._snap is None else _levels(self._snap, self.status, self.method,
                                                                 self.iterations)
        return self._levels

    def culprit(self) -> str:
        """The first level that is not ok and its worst row group ("" when all are ok)."""
        for rep in self.levels:
            if rep.status != "ok":
                return (f"level {rep.name!r}: {rep.status}, worst row group {rep.worst!r} "
                        f"(residual {rep.residual:.3g}, violation {rep.violation:.3g})")
        return self.message if self.status != "solved" else ""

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
        return ContactForces(self.values, self.contact_names)

    @classmethod
    def from_hqp(cls, res, values: dict[str, np.ndarray], contact_names: tuple[str, ...] = ()) -> "Solution":
        """The Solution of a formulation solved by the reference :class:`~wbc.solvers.hqp.HierarchicalQP`
        (its per-level reports converted)."""
        reps = [LevelReport(r.name, False, r.n_eq, r.n_in, r.residual, r.violation, r.active, r.worst,
                            r.status, r.method, r.iterations, r.time_us) for r in res.levels]
        msg = "" if res.status == "solved" else (res.culprit() or res.status)
        return cls(res.x, values, res.status, msg, res.time_us, "hqp", 0, contact_names, _levels=reps)
