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

**Friction feed-forward** (both controllers, ``friction=JointFriction(...)``): the joints' friction
torque -(F_c tanh(v / v_eps) + F_v v) (:mod:`wbc.model.friction`) is cancelled by adding its negative
to the command, evaluated at the reference velocity q-dot* (``friction_velocity="reference"``, the
default: smooth, no feedback of velocity noise through the steep tanh) or at the measured one
(``"measured"``). The rotor armature is in ``robot.M`` (``model.armature``), so the computed torque
law models it.

Torques beyond ``robot.tau_limit`` are clipped when ``clip=True`` (the default); the controller
then records which joints saturated in ``last_clipped`` and sets ``saturated``.
"""

from __future__ import annotations

import numpy as np

from .._validate import per_axis
from .._validate import vector
from ..errors import InputError, ModelError
from ..model.friction import JointFriction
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
    def __init__(self, robot: RobotModel, kp, kd, clip: bool, friction: JointFriction | None = None,
                 friction_velocity: str = "reference"):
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
        if friction is not None and (not isinstance(friction, JointFriction) or friction.n != n):
            raise InputError(f"friction must be a wbc.model.JointFriction of {n} joints, got {friction!r}")
        if friction_velocity not in ("reference", "measured"):
            raise InputError(f"friction_velocity must be 'reference' or 'measured', got {friction_velocity!r}")
        self.friction = friction
        self.friction_velocity = friction_velocity
        self._v_ref = np.zeros(n)

    def _refs(self, q, v, q_ref, v_ref, a_ref):
        n = self.robot.nv
        self.robot.update(q, v)
        q_ref = vector(q_ref, self.robot.nq, "q_ref")
        v_ref = np.zeros(n) if v_ref is None else vector(v_ref, n, "v_ref")
        a_ref = np.zeros(n) if a_ref is None else vector(a_ref, n, "a_ref")
        e = self.robot.difference(self.robot.q, q_ref)  # q_ref (-) q
        de = v_ref - self.robot.v
        self._v_ref[:] = v_ref
        return e, de, a_ref

    def _finish(self, tau: np.ndarray) -> np.ndarray:
        if self.friction is not None:  # cancel F_c tanh(v / v_eps) + F_v v
            tau = tau + self.friction.torque(self._v_ref if self.friction_velocity == "reference" else self.robot.v)
        self.last_tau_unclipped[:] = tau
        return clip_torque(self, tau)


class JointImpedance(_JointController):
    """tau = Kp (q* - q) + Kd (q-dot* - q-dot) [+ g(q)] (docs/theory.md §6, §6.1).

    ``kp`` (N m/rad) and ``kd`` (N m s/rad): scalars or per-joint vectors. ``a_ref`` is accepted
    for a uniform interface and adds ``M a_ref`` as a feed-forward only if
    ``acceleration_feedforward=True`` (off by default: the textbook law has none). ``friction``: a
    :class:`~wbc.model.friction.JointFriction` whose torque is added as a feed-forward (module
    docstring).
    """

    def __init__(self, robot: RobotModel, kp, kd, gravity_compensation: bool = True, *,
                 acceleration_feedforward: bool = False, clip: bool = True,
                 friction: JointFriction | None = None, friction_velocity: str = "reference"):
        super().__init__(robot, kp, kd, clip, friction, friction_velocity)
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
    ``gains_from_frequency(omega, zeta)``. ``friction``: a :class:`~wbc.model.friction.JointFriction`
    whose torque is added as a feed-forward (module docstring); M includes the armature.
    """

    def __init__(self, robot: RobotModel, kp, kd, *, clip: bool = True,
                 friction: JointFriction | None = None, friction_velocity: str = "reference"):
        super().__init__(robot, kp, kd, clip, friction, friction_velocity)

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
