"""A controller a user calls every tick: ``compute(t, q, v)`` -> torques and a status.

It owns a robot model, a formulation (inverse dynamics over a stack, with contacts) and its solver
objects; nothing is rebuilt per tick and nothing is global, so two controllers on two robots in one
process do not interfere. When the QP fails or the state is bad, it returns a *safe command*
(joint damping plus gravity compensation of the joints, clipped to the limits) and says so.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ._log import TickLog
from .errors import InputError
from .formulations.inverse_dynamics import InverseDynamics
from .model.robot import RobotModel
from .solution import LevelReport, Solution


@dataclass
class ControlOutput:
    """One tick's command: ``tau`` (N m, within the limits), the accelerations and contact forces the
    QP planned, ``status`` ("solved" | "degraded": clipped or a soft level uncertified | "failed": the
    safe command), ``message`` (why, unless solved) and the QP's :class:`~wbc.solution.Solution`."""

    tau: np.ndarray
    udot: np.ndarray
    forces: dict[str, np.ndarray]
    status: str
    message: str = ""
    step_time_us: float = 0.0
    solution: Solution | None = field(default=None, repr=False)

    @property
    def levels(self) -> list[LevelReport]:
        """Per-level reports of the tick's QP, computed on first read (a tick that nobody inspects
        does not pay for them: 60-150 us on Talos)."""
        return [] if self.solution is None else self.solution.levels


class WholeBodyController:
    """Inverse-dynamics whole-body controller (see :class:`InverseDynamics`)."""

    def __init__(self, robot: RobotModel, formulation: InverseDynamics, *, safe_damping: float | None = None):
        self.robot = robot
        self.formulation = formulation
        kd = robot.profile.gain("joint_kd", 1.0) if robot.profile else 1.0
        self.safe_damping = kd if safe_damping is None else safe_damping
        self.failures = 0
        self._log = TickLog("wbc.controller")  # (refused states, clipped torques, rate-limited)

    def safe_command(self, q=None, v=None) -> np.ndarray:
        """Joint damping (+ joint gravity compensation when the state is usable), within limits."""
        r = self.robot
        tau = np.zeros(r.na)
        if v is not None and np.all(np.isfinite(v)) and len(v) == r.nv:
            tau -= self.safe_damping * np.asarray(v)[r.nb:]
        return np.clip(tau, -r.tau_limit, r.tau_limit)

    def compute(self, t: float, q, v, *, updated: bool = False) -> ControlOutput:
        """Torques for state (q, v). ``updated=True``: the caller already ran ``robot.update(q, v)``
        this tick (e.g. to plan footholds from the same cache), so no second Pinocchio pass."""
        t0 = time.perf_counter()
        r = self.robot
        try:
            if not updated:
                r.update(q, v)
        except InputError as exc:
            self.failures += 1
            self._log.record(logging.WARNING, "state", "bad state refused, safe command sent: %s", exc)
            return ControlOutput(self.safe_command(None, v), np.zeros(r.nv), {}, "failed",
                                 message=f"bad state: {exc}", step_time_us=(time.perf_counter() - t0) * 1e6)
        res = self.formulation.solve()
        st = res.status
        if st not in ("solved", "degraded") or not np.all(np.isfinite(res.tau)):
            self.failures += 1
            why = res.message or res.culprit() or "no finite torque"
            return ControlOutput(self.safe_command(q, v), np.zeros(r.nv), {}, "failed", message=f"QP {st}: {why}",
                                 step_time_us=(time.perf_counter() - t0) * 1e6, solution=res)
        tau = np.clip(res.tau, -r.tau_limit, r.tau_limit)
        excess = float((np.abs(res.tau) - r.tau_limit).max())  # how far the clip moved a torque (N m)
        clipped = excess > 1e-3 * float(r.tau_limit.max())
        status = "solved" if st == "solved" and not clipped else "degraded"
        if clipped:
            self._log.record(logging.DEBUG, "clip", "torques clipped to the limits by up to %.3g N m", excess)
        msg = "" if status == "solved" else (f"torques clipped to the limits by up to {excess:.3g} Nm" if clipped
                                             else res.message or "a soft level was not certified optimal")
        return ControlOutput(tau, res.udot, res.forces, status, message=msg,
                             step_time_us=(time.perf_counter() - t0) * 1e6, solution=res)
