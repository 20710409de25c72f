"""Multiple operational-space objectives as one formulation (docs/theory.md §6.6).

Fixed-base robots, joint dynamics ``M q-ddot + nle = tau``. The task accelerations
J_i q-ddot = w-dot*_i - J-dot_i q-dot (``Task.acceleration_rows``, LOCAL_WORLD_ALIGNED) are solved
for q-ddot either with equal priority (one stacked, weighted, damped pseudo-inverse) or with strict
priority (the reference hierarchy :class:`~wbc.solvers.hqp.HierarchicalQP`, each level in the
nullspace of the levels above, inequalities honoured), then ``tau = M q-ddot + nle``.
:class:`MultiObjectiveOSC` takes the same task objects and :class:`~wbc.stack.Stack` as the IDK
solver. The closed-form single-frame laws (OSC, hybrid motion/force) are
:mod:`wbc.control_laws.operational_space`.
"""

from __future__ import annotations

import numpy as np

from ..certificate import EOM_JOINTS, RTOL, TORQUE, Certificate, check, model_certificate
from ..control_laws.joint_space import clip_torque
from ..control_laws.operational_space import require_fixed_base
from ..errors import ConfigError, InputError, ModelError
from ..model.robot import RobotModel
from ..solution import Solution
from ..solvers.hqp import HierarchicalQP
from ..stack import Stack
from .idk import assemble_level

CERT_ATOL = 1e-5  # the certificate's absolute tolerance (N m; the solvers' default hard_tol)


def _joint_certificate(robot: RobotModel, udot: np.ndarray, tau: np.ndarray) -> Certificate:
    """The fixed-base equations of motion ``M q-ddot + nle - tau`` (N m, within ``1e-5 + 1e-9
    (|M q-ddot| + |nle| + |tau|)``) and the torque-limit margin ``min(tau_max - |tau|)``, reported,
    not required (the controller clips; :mod:`wbc.certificate`)."""
    Mu = robot.M @ udot
    res = Mu + robot.nle - tau
    s = float(np.abs(Mu).max() + np.abs(robot.nle).max() + np.abs(tau).max()) if tau.size else 0.0
    lim = robot.tau_limit
    fin = np.abs(lim[np.isfinite(lim)])
    return model_certificate([
        (check(EOM_JOINTS), float(np.abs(res).max()) if res.size else 0.0, CERT_ATOL + RTOL * s),
        (check(TORQUE, required=False), float((lim - np.abs(tau)).min()) if tau.size else np.inf,
         CERT_ATOL + RTOL * (float(fin.max()) if fin.size else 0.0)),
    ])


class MultiObjectiveOSC:
    """Joint torques from a stack of acceleration tasks (docs/theory.md §6.6).

    Each task gives J_i q-ddot = a_ref + Kp e + Kd (v_ref - J_i v) - J-dot_i v (``Task.acceleration_rows``).

    * ``mode="priority"``: the stack's levels in strict priority, solved by
      :class:`~wbc.solvers.hqp.HierarchicalQP` (each level in the nullspace of those above; the
      levels' inequality constraints are honoured);
    * ``mode="equal"``: every task of every level in one weighted least-squares problem, solved in
      closed form by the damped stacked pseudo-inverse
      ``q-ddot = A_w^T (A_w A_w^T + lambda^2 I)^-1 b_w`` (``A_w = W^1/2 A``); inequality
      constraints are not allowed here.

    Then ``tau = M q-ddot + nle`` (fixed base). :meth:`solve` returns the
    :class:`~wbc.solution.Solution` (blocks "udot", "tau"); ``last`` holds the last one.
    """

    def __init__(self, robot: RobotModel, stack: Stack, mode: str = "priority", *, damping: float = 1e-6,
                 backend: str = "proxsuite", clip: bool = True):
        require_fixed_base(robot, "MultiObjectiveOSC")
        if mode not in ("priority", "equal"):
            raise ConfigError(f"mode must be 'priority' or 'equal', got {mode!r}")
        self.robot = robot
        self.stack = stack
        self.mode = mode
        self.damping = float(damping)
        self.clip = bool(clip)
        self.tau_limit = np.asarray(robot.tau_limit, dtype=float).copy()
        self.solver = HierarchicalQP(backend, damping=self.damping) if mode == "priority" else None
        self.last: Solution | None = None
        self.last_clipped = np.zeros(robot.nv, dtype=bool)
        self.saturated = False

    def levels(self, dt: float):
        n = self.robot.nv
        return [assemble_level(lv.name, lv.tasks, lv.constraints, self.robot, dt, "acceleration", n)
                for lv in self.stack.levels]

    def solve(self, dt: float | None = None) -> Solution:
        """q-ddot and tau = M q-ddot + nle (unclipped) for the updated robot.

        Returns:
            The :class:`~wbc.solution.Solution` (blocks "udot", "tau"; a status, never a raise, when
            the hierarchy is not solved: ``info["hierarchy"]`` keeps its status, ``message`` its
            culprit; "failed" when the answer fails its certificate).

        Raises:
            ConfigError: a stack with no level, or inequalities under ``mode="equal"``."""
        dt = 1e-3 if dt is None else float(dt)
        levels = self.levels(dt)
        if not levels:
            raise ConfigError("the stack has no level")
        r = self.robot
        if self.mode == "priority":
            res = self.solver.solve(levels, r.nv)
            udot = res.x.copy()
            res.values = {"udot": udot, "tau": r.M @ udot + r.nle}
            res.certificate = _joint_certificate(r, udot, res.tau)
            res.info["hierarchy"] = res.status
            if res.status != "solved":
                res.message = f"MultiObjectiveOSC: the hierarchy was not solved: {res.culprit()}"
            self.last = res
        else:
            if any(L.C.shape[0] for L in levels):
                raise ConfigError("mode='equal' is the closed-form stacked pseudo-inverse: it takes no "
                                  "inequality constraints (use mode='priority')")
            A = np.vstack([L.A for L in levels])
            b = np.concatenate([L.b for L in levels])
            sw = np.sqrt(np.concatenate([L.w for L in levels]))
            Aw, bw = A * sw[:, None], b * sw
            U, s, Vt = np.linalg.svd(Aw, full_matrices=False)
            lam2 = self.damping**2
            inv = s / (s * s + lam2) if lam2 > 0 else np.where(s > 1e-9 * max(1.0, s.max(initial=0)), 1 / np.where(s > 0, s, 1), 0)
            udot = Vt.T @ (inv * (U.T @ bw))
            tau = r.M @ udot + r.nle
            self.last = Solution(udot, {"udot": udot, "tau": tau}, "solved", method="pinv",
                                 certificate=_joint_certificate(r, udot, tau))
        cert = self.last.certificate
        if self.last.status in ("solved", "degraded") and not cert.holds:
            self.last.status, self.last.message = "failed", cert.message()
        return self.last

    def compute(self, q=None, v=None, dt: float = 1e-3) -> np.ndarray:
        """The torque (clipped to ``robot.tau_limit`` with ``clip``) at ``q``, ``v`` (or the updated
        state): the convenience of :meth:`solve`.

        Raises:
            ModelError: the hierarchy was not solved (the message names the culprit level).
            InputError: only one of q, v given."""
        if q is not None or v is not None:
            if q is None or v is None:
                raise InputError("pass both q and v (or neither, after robot.update)")
            self.robot.update(q, v)
        sol = self.solve(dt)
        if sol.info.get("hierarchy", "solved") != "solved":
            raise ModelError(f"MultiObjectiveOSC: the hierarchy was not solved: {sol.culprit()}")
        return clip_torque(self, sol.tau)
