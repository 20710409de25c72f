"""Joint-space torque controllers: joint impedance (PD + gravity) and computed torque.

Both work on a fixed-base robot (``tau`` has ``robot.na == robot.nv`` entries) with the dynamics
(docs/theory.md §6, §6.1)::

    M(q) q-ddot + b(q, q-dot) + g(q) = tau

**Joint impedance** (docs/theory.md §6.1)::

    tau* = Kp (q* - q) + Kd (q-dot* - q-dot) + g-hat(q)

With an exact g-hat and a constant q*, V = 1/2 q-dot^T M q-dot + 1/2 e^T Kp e is a Lyapunov
function and q -> q* (docs/theory.md §6.1). Without the gravity term the equilibrium sags by
``Kp^-1 g(q)`` (to first order). Gains are joint stiffness / damping in N m/rad, N m s/rad.

**Computed torque / inverse dynamics / feedback linearization** (docs/theory.md §6.2)::

    tau   = M-hat(q) y + n-hat(q, q-dot),        n = b + g  (``robot.nle``)
    y     = q-ddot* + Kp (q* - q) + Kd (q-dot* - q-dot)

With an exact model q-ddot = y, so the error obeys e-ddot + Kd e-dot + Kp e = 0: every joint is a
unit-mass spring-damper with natural frequency omega = sqrt(kp) and damping ratio
D = zeta = kd / (2 sqrt(kp)) (docs/theory.md §6; §6.2: Kp = diag(omega_n^2),
Kd = diag(2 zeta omega_n)). Gains here are in 1/s^2 and 1/s; :func:`gains_from_frequency` makes
them from (omega, zeta).

Torques beyond ``robot.tau_limit`` are clipped when ``clip=True`` (the default); the controller
then records which joints saturated in ``last_clipped`` and sets ``saturated``.
"""

from __future__ import annotations

import numpy as np

from .._validate import per_axis
from .._validate import vector
from ..errors import InputError, ModelError
from ..model.robot import RobotModel


def gains_from_frequency(omega, zeta=1.0) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) = (omega^2, 2 zeta omega) for e-ddot + kd e-dot + kp e = 0 (docs/theory.md §6.2).

    ``omega`` (rad/s) and ``zeta`` may be scalars or per-joint arrays; zeta = 1 is critical damping.
    """
    w = np.asarray(omega, dtype=float)
    z = np.asarray(zeta, dtype=float)
    if not (np.all(np.isfinite(w)) and np.all(w > 0)):
        raise InputError(f"omega must be positive and finite, got {omega}")
    if not (np.all(np.isfinite(z)) and np.all(z >= 0)):
        raise InputError(f"zeta must be non-negative and finite, got {zeta}")
    return w * w, 2.0 * z * w


def frequency_from_gains(kp, kd) -> tuple[np.ndarray, np.ndarray]:
    """(omega, zeta) = (sqrt(kp), kd / (2 sqrt(kp))), the inverse of :func:`gains_from_frequency`
    (docs/theory.md §6.2: omega = sqrt(k_p), D = k_d / (2 sqrt(k_p)))."""
    kp = np.asarray(kp, dtype=float)
    kd = np.asarray(kd, dtype=float)
    if not np.all(kp > 0):
        raise InputError(f"kp must be positive, got {kp}")
    w = np.sqrt(kp)
    return w, kd / (2.0 * w)




def clip_torque(ctrl, tau: np.ndarray) -> np.ndarray:
    """Clip ``tau`` to ``ctrl.tau_limit`` when ``ctrl.clip``; record ``last_clipped`` / ``saturated``."""
    if ctrl.clip:
        np.greater(np.abs(tau), ctrl.tau_limit, out=ctrl.last_clipped)
        ctrl.saturated = bool(ctrl.last_clipped.any())
        if ctrl.saturated:
            tau = np.clip(tau, -ctrl.tau_limit, ctrl.tau_limit)
    return tau


class _JointController:
    def __init__(self, robot: RobotModel, kp, kd, clip: bool):
        if robot.floating_base:
            raise ModelError(f"{type(self).__name__} needs a fixed-base robot; {robot.name!r} floats "
                             "(use the whole-body formulations for floating bases)")
        self.robot = robot
        n = robot.nv
        self.kp = per_axis(kp, n, "kp")
        self.kd = per_axis(kd, n, "kd")
        self.clip = bool(clip)
        self.tau_limit = np.asarray(robot.tau_limit, dtype=float).copy()
        self.last_clipped = np.zeros(n, dtype=bool)
        self.saturated = False
        self.last_tau_unclipped = np.zeros(n)

    def _refs(self, q, v, q_ref, v_ref, a_ref):
        n = self.robot.nv
        self.robot.update(q, v)
        q_ref = vector(q_ref, self.robot.nq, "q_ref")
        v_ref = np.zeros(n) if v_ref is None else vector(v_ref, n, "v_ref")
        a_ref = np.zeros(n) if a_ref is None else vector(a_ref, n, "a_ref")
        e = self.robot.difference(self.robot.q, q_ref)  # q_ref (-) q
        de = v_ref - self.robot.v
        return e, de, a_ref

    def _finish(self, tau: np.ndarray) -> np.ndarray:
        self.last_tau_unclipped[:] = tau
        return clip_torque(self, tau)


class JointImpedance(_JointController):
    """tau = Kp (q* - q) + Kd (q-dot* - q-dot) [+ g(q)] (docs/theory.md §6, §6.1).

    ``kp`` (N m/rad) and ``kd`` (N m s/rad): scalars or per-joint vectors. ``a_ref`` is accepted
    for a uniform interface and adds ``M a_ref`` as a feed-forward only if
    ``acceleration_feedforward=True`` (off by default: the textbook law has none).
    """

    def __init__(self, robot: RobotModel, kp, kd, gravity_compensation: bool = True, *,
                 acceleration_feedforward: bool = False, clip: bool = True):
        super().__init__(robot, kp, kd, clip)
        self.gravity_compensation = bool(gravity_compensation)
        self.acceleration_feedforward = bool(acceleration_feedforward)

    def compute(self, q, v, q_ref, v_ref=None, a_ref=None) -> np.ndarray:
        """Joint torques at state (q, v) (runs ``robot.update(q, v)``)."""
        e, de, a_ref = self._refs(q, v, q_ref, v_ref, a_ref)
        tau = self.kp * e + self.kd * de
        if self.gravity_compensation:
            tau = tau + self.robot.g
        if self.acceleration_feedforward:
            tau = tau + self.robot.M @ a_ref
        return self._finish(tau)


class ComputedTorque(_JointController):
    """tau = M (q-ddot* + Kp e + Kd e-dot) + nle (docs/theory.md §6.2 inverse dynamics control).

    ``kp`` (1/s^2) and ``kd`` (1/s): scalars or per-joint vectors, e.g. from
    ``gains_from_frequency(omega, zeta)``.
    """

    def __init__(self, robot: RobotModel, kp, kd, *, clip: bool = True):
        super().__init__(robot, kp, kd, clip)

    @classmethod
    def from_frequency(cls, robot: RobotModel, omega, zeta=1.0, **kw) -> "ComputedTorque":
        kp, kd = gains_from_frequency(omega, zeta)
        return cls(robot, kp, kd, **kw)

    def compute(self, q, v, q_ref, v_ref=None, a_ref=None) -> np.ndarray:
        """Joint torques at state (q, v) (runs ``robot.update(q, v)``)."""
        e, de, a_ref = self._refs(q, v, q_ref, v_ref, a_ref)
        y = a_ref + self.kp * e + self.kd * de
        self.last_acceleration = y
        tau = self.robot.M @ y + self.robot.nle
        return self._finish(tau)
