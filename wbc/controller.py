"""A controller a user calls every tick: ``compute(t, q, v)`` -> torques and a status.

It owns a robot model, a formulation (inverse dynamics over a stack, with contacts) and its solver
objects; nothing is rebuilt per tick and nothing is global, so two controllers on two robots in one
process do not interfere. When the QP fails or the state is bad, it returns a *safe command*
(joint damping, clipped to the limits) and says so. A command whose torques had to be clipped to the
limits is "degraded", and says which joints (``ControlOutput.tau_qp`` keeps the QP's torques).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ._log import TickLog
from .errors import InputError
from .formulations.inverse_dynamics import InverseDynamics
from .model.robot import RobotModel
from .solution import LevelReport, Solution


#: how far (N m) the clip may move a torque before the tick is reported clipped: the solvers' hard-row
#: tolerance (``PlanSolver.hard_tol``, 1e-5 in the rows' units), within which the QP's own torque-limit
#: rows already hold
CLIP_TOL = 1e-5


@dataclass
class ControlOutput:
    """One tick's command.

    ``tau`` (na, N m): what to send, within ``robot.tau_limit``; ``tau_qp`` (na, N m): the torques
    before the clip (the QP's on a "solved" / "degraded" tick, the safe command's on a "failed" one);
    ``clipped`` (na, bool): the joints whose torque the clip moved by more than :data:`CLIP_TOL`
    (``|tau_qp_j| > tau_limit_j + CLIP_TOL``); ``udot`` (nv) and ``forces`` (per contact, N) as the QP
    planned them; ``status`` (the :data:`~wbc.solution.STATUSES` of the controller): "solved" (the
    QP solved and no joint was clipped), "degraded" (a command from the QP, but torques had to be
    clipped, the message naming the joints and by how much, or a soft level was not certified
    optimal), "failed" (the safe command); ``message`` (why, unless solved) and the QP's
    :class:`~wbc.solution.Solution`."""

    tau: np.ndarray
    udot: np.ndarray
    forces: dict[str, np.ndarray]
    status: str
    message: str = ""
    step_time_us: float = 0.0
    solution: Solution | None = field(default=None, repr=False)
    tau_qp: np.ndarray | None = field(default=None, repr=False)
    clipped: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_clipped(self) -> int:
        """How many joints the clip moved by more than :data:`CLIP_TOL` this tick."""
        return 0 if self.clipped is None else int(np.count_nonzero(self.clipped))

    @property
    def levels(self) -> list[LevelReport]:
        """Per-level reports of the tick's QP, computed on first read (a tick that nobody inspects
        does not pay for them: 60-150 us on Talos)."""
        return [] if self.solution is None else self.solution.levels


def _all_finite(x: np.ndarray) -> bool:
    """Whether every entry of the vector ``x`` is finite: the Python-float sum of its entries is
    (0.8 us for 12 entries where ``np.all(np.isfinite(x))`` costs 3.7-6 us: an array and a
    reduction), else the entries decide (a sum of finite entries past 1e308)."""
    return math.isfinite(sum(x.tolist())) or bool(np.isfinite(x).all())


class WholeBodyController:
    """Inverse-dynamics whole-body controller (see :class:`InverseDynamics`)."""

    def __init__(self, robot: RobotModel, formulation: InverseDynamics, *, safe_damping: float | None = None):
        self.robot = robot
        self.formulation = formulation
        kd = robot.profile.gain("joint_kd", 1.0) if robot.profile else 1.0
        self.safe_damping = kd if safe_damping is None else safe_damping
        self.failures = 0
        self._log = TickLog("wbc.controller")  # (refused states, clipped torques, rate-limited)

    def _safe_raw(self, v) -> np.ndarray:
        """-kd v_joints (zero when v is unusable), before the clip (na, N m)."""
        r = self.robot
        tau = np.zeros(r.na)
        if v is not None and np.all(np.isfinite(v)) and len(v) == r.nv:
            tau -= self.safe_damping * np.asarray(v)[r.nb:]
        return tau

    def safe_command(self, q=None, v=None) -> np.ndarray:
        """Joint damping ``clip(-kd v_joints, +-tau_limit)`` (N m); zero when v is unusable."""
        r = self.robot
        return np.clip(self._safe_raw(v), -r.tau_limit, r.tau_limit)

    def _failed(self, t0: float, v, message: str, solution: Solution | None = None) -> ControlOutput:
        self.failures += 1
        r = self.robot
        raw = self._safe_raw(v)
        tau = np.clip(raw, -r.tau_limit, r.tau_limit)
        return ControlOutput(tau, np.zeros(r.nv), {}, "failed", message=message,
                             step_time_us=(time.perf_counter() - t0) * 1e6, solution=solution, tau_qp=raw,
                             clipped=np.abs(raw) > r.tau_limit + CLIP_TOL)

    def compute(self, t: float, q, v, *, updated: bool = False) -> ControlOutput:
        """Torques for state (q, v). ``updated=True``: the caller already ran ``robot.update(q, v)``
        this tick (e.g. to plan footholds from the same cache), so no second Pinocchio pass.

        The QP's torques are clipped to ``robot.tau_limit``; a clip of more than :data:`CLIP_TOL`
        makes the tick "degraded" with the message "torques clipped on joints [...] by up to X N m"
        (``out.tau_qp`` keeps the QP's torques, ``out.clipped`` the joints)."""
        t0 = time.perf_counter()
        r = self.robot
        try:
            if not updated:
                r.update(q, v)
        except InputError as exc:
            self._log.record(logging.WARNING, "state", "bad state refused, safe command sent: %s", exc)
            return self._failed(t0, v, f"bad state: {exc}")
        res = self.formulation.solve()
        st = res.status
        if st not in ("solved", "degraded") or not _all_finite(res.tau):
            why = res.message or res.culprit() or "no finite torque"
            return self._failed(t0, v, f"QP {st}: {why}", res)
        tau_qp = res.tau  # this tick's own array (Solution blocks are not reused)
        lim = r.tau_limit
        excess = np.abs(tau_qp)
        excess -= lim  # how far the clip moves each torque (N m)
        worst = max(excess.tolist(), default=0.0)  # (Python floats: tau is finite)
        # the clip changes nothing unless a torque is beyond its limit (then tau is clip's own array)
        tau = np.clip(tau_qp, -lim, lim) if worst > 0.0 else tau_qp.copy()
        clipped = excess > CLIP_TOL
        msg = ""
        if worst > CLIP_TOL:
            idx = np.flatnonzero(clipped)
            names = [r.joint_names[j] for j in idx] if len(r.joint_names) == r.na else idx.tolist()
            msg = f"torques clipped on joints {names} by up to {worst:.3g} N m"
            self._log.record(logging.DEBUG, "clip", "%s", msg)
        if st != "solved":
            why = res.message or "a soft level was not certified optimal"
            msg = f"{msg}; {why}" if msg else why
        status = "solved" if not msg else "degraded"
        return ControlOutput(tau, res.udot, res.forces, status, message=msg,
                             step_time_us=(time.perf_counter() - t0) * 1e6, solution=res, tau_qp=tau_qp,
                             clipped=clipped)
