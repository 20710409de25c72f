"""The one formulation interface: update the model, then ``solve()``; one :class:`Solution` back.

Every formulation follows the same convention:

1. the caller runs ``robot.update(q, v)`` once per tick (one Pinocchio pass);
2. ``formulation.solve(dt=None)`` compiles its plan if the structure changed (stack, contacts,
   options), fills the plan's buffers in place (wbc/plan.py), makes one solver call
   (wbc/solvers/qp.py) and returns a :class:`~wbc.solution.Solution` with the named blocks, the
   status and the per-level diagnostics.

Subclasses say what their levels are (:meth:`level_specs`), what the named blocks of the
solution are (:meth:`values`) and how an answer is certified against the model
(:meth:`make_certifier`, wbc/certificate.py): a "solved" or "degraded" answer whose certificate
does not hold is returned as "failed", its message naming the check that broke.
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod

import numpy as np

from .._log import TickLog
from ..certificate import Certificate
from ..contact_forces import ForceKeys, force_keys
from ..errors import InputError
from ..model.robot import RobotModel
from ..plan import LevelSpec, Plan, check_finite, compile_plan, fill, structure_key
from ..solution import Solution
from ..solvers.qp import PlanSolver
from ..stack import Stack
from ..tasks.contact import Contact


class Formulation(ABC):
    """Base class of the plan-based formulations (IDK, inverse dynamics)."""

    level_kind: str = "acceleration"

    def __init__(self, robot: RobotModel, stack: Stack, *, backend: str, dt: float, **solver_kw):
        if not isinstance(stack, Stack):
            raise InputError(f"a formulation needs a wbc.stack.Stack, got {type(stack).__name__}")
        self.robot = robot
        self.stack = stack
        self.dt = _check_dt(dt)
        self.solver = PlanSolver(backend, **solver_kw)
        self._log = TickLog("wbc.solver")  # (fallbacks, degraded, infeasible and failed ticks, rate-limited)
        self.plan: Plan | None = None
        self._plan_key = None
        #: compiled plans by structure (a trot alternates between a few contact sets and swing
        #: tasks: each is compiled once, then reused at every switch)
        self._plans: dict[tuple, Plan] = {}
        self._version = 0  # bumped by changes of the formulation's own structure (contacts, options)
        self._certifiers: dict[int, tuple[Plan, object]] = {}  # per compiled plan (wbc/certificate.py)
        self._keys: tuple[tuple[str, ...], ForceKeys] | None = None  # the force keys of the last contact set
        for lv in stack.levels:
            for it in (*lv.tasks, *lv.constraints):
                self._check_item(it)

    # -------------------------------------------------------------- to implement
    @abstractmethod
    def level_specs(self) -> list[LevelSpec]:
        """The levels of the problem (hard ones first), for compilation."""

    @abstractmethod
    def values(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The named blocks of the solution x."""

    def contacts_for_plan(self) -> list[Contact]:
        return []

    def make_certifier(self, plan: Plan):
        """The certifier of this structure's answers (wbc/certificate.py), or None (no certificate)."""
        return None

    def certify(self, plan: Plan, x: np.ndarray, values: dict[str, np.ndarray], dt: float) -> Certificate | None:
        """The certificate of the answer ``x`` (its named blocks ``values``) against the model."""
        return None

    def _certifier(self, plan: Plan):
        """The plan's certifier, built once per compiled plan."""
        entry = self._certifiers.get(id(plan))
        if entry is None or entry[0] is not plan:
            if len(self._certifiers) >= 64:
                self._certifiers.pop(next(iter(self._certifiers)))
            entry = self._certifiers[id(plan)] = (plan, self.make_certifier(plan))
        return entry[1]

    def compile_options(self) -> dict:
        return {}

    # -------------------------------------------------------------- common
    def _check_item(self, it) -> None:
        r = it.robot
        if r is not None and r is not self.robot and r.model is not self.robot.model:
            raise InputError(f"{it.name!r} was built for robot {r.name!r}, not for {self.robot.name!r}")

    def _versioned(self) -> list:
        """The objects whose structure version the plan depends on (tasks; contacts)."""
        return [t for lv in self.stack.levels for t in lv.tasks]

    def _unchanged(self) -> bool:
        """True when nothing structural changed since the last tick (no allocation: this runs
        every tick)."""
        seen = self._plan_key
        if seen is None or seen[0] != self.stack.version or seen[1] != self._version:
            return False
        for obj, v in seen[2]:
            if obj._sver != v:
                return False
        return True

    def ensure_plan(self, dt: float) -> Plan:
        """This structure's plan: the current one, a cached one, or a new compilation."""
        if self.plan is not None and self._unchanged():
            return self.plan
        key = (self.stack.version, self._version, [(o, o._sver) for o in self._versioned()])
        specs = self.level_specs()
        contacts = self.contacts_for_plan()
        skey = (structure_key(specs, contacts), tuple(sorted(self.compile_options().items())))
        plan = self._plans.get(skey)
        if plan is None:
            for lv in specs:
                for it in (*lv.tasks, *lv.constraints):
                    self._check_item(it)
            plan = compile_plan(self.robot, specs, contacts, level_kind=self.level_kind, dt=dt, key=skey,
                                **self.compile_options())
            if len(self._plans) >= 64:  # a bound for formulations whose structure keeps changing
                self._plans.pop(next(iter(self._plans)))
            self._plans[skey] = plan
        self.plan, self._plan_key = plan, key
        return plan

    def solve(self, dt: float | None = None) -> Solution:
        """Solve this tick's problem (``robot.update(q, v)`` must have run); ``dt`` overrides the
        formulation's control period for this call."""
        t0 = time.perf_counter()
        r = self.robot
        if not r.updated:
            raise InputError("solve() before robot.update(q, v): the model has no state yet")
        dt = self.dt if dt is None else _check_dt(dt)
        plan = self.ensure_plan(dt)
        fill(plan, r, dt)
        t1 = time.perf_counter()
        try:
            check_finite(plan)
        except InputError as exc:
            self._log.record(logging.WARNING, "refused", "input refused: %s", exc)
            return Solution(np.zeros(plan.n), self.values(np.zeros(plan.n)), "failed", str(exc),
                            (time.perf_counter() - t0) * 1e6, contact_names=self._contact_names())
        out = self.solver.solve(plan)
        x, status, message = out.x, out.status, out.message
        t2 = time.perf_counter()
        values = self.values(x)
        cert = self.certify(plan, x, values, dt)
        if cert is not None and status in ("solved", "degraded") and not cert.holds:
            status, message = "failed", cert.message()
        t3 = time.perf_counter()
        if status != "solved" or ">" in self.solver.last_method:
            self._log.solution(status, self.solver.last_method, message)
        return Solution(x, values, status, message, time_us=(t3 - t0) * 1e6,
                        method=self.solver.last_method, iterations=out.iterations,
                        contact_names=self._contact_names(), fill_us=(t1 - t0) * 1e6, solve_us=(t2 - t1) * 1e6,
                        certificate=cert, certify_us=(t3 - t2) * 1e6, _snap=out.snapshot,
                        _force_keys=self._force_keys())

    def _contact_names(self) -> tuple[str, ...]:
        plan = self.plan
        return plan.contact_names if plan is not None else ()

    def _force_keys(self) -> ForceKeys:
        """The force keys of the plan's contacts (wbc/contact_forces.py), derived once per contact
        set: a tick's ``Solution.forces`` then costs one dict, ~1 us, not ~7."""
        names = self._contact_names()
        keys = self._keys
        if keys is None or keys[0] is not names:
            keys = self._keys = (names, force_keys(names))
        return keys[1]

    def n_variables(self) -> int:
        return self.ensure_plan(self.dt).n


def _check_dt(dt) -> float:
    try:
        v = float(dt)
    except (TypeError, ValueError):
        raise InputError(f"dt must be a number, got {dt!r}") from None
    if not (0.0 < v <= 1.0):
        raise InputError(f"dt must be in (0, 1] s, got {dt}")
    return v
