r"""Trajectory generation (point-to-point profiles and operational-space paths as in Siciliano,
Sciavicco, Villani, Oriolo, *Robotics: Modelling, Planning and Control*, Springer 2009, ch. 4).

Every trajectory object has ``.sample(t) -> (pos, vel, acc)`` with ``t`` a
scalar or a 1-D array of times; array ``t`` of shape ``(N,)`` gives outputs of
shape ``(N,) + value_shape``.  Times are absolute: a trajectory of duration
``tf`` that starts at ``t0`` is defined on ``[t0, t0 + tf]``; outside that
interval it **holds its boundary value with zero velocity and acceleration**
(so with non-zero boundary velocities of a cubic the velocity jumps there).

Joint-space / scalar profiles (``q`` scalar or a vector, element-wise):

* :class:`CubicPTP` -- cubic point-to-point with boundary velocities.
* :class:`TrapezoidalPTP` -- 2-1-2 profile (constant acceleration, cruise,
  constant deceleration) from either the acceleration or the cruise velocity,
  with its feasibility conditions.
* :class:`QuinticPTP` -- minimum-jerk quintic, zero boundary velocity and
  acceleration.

The minimum-jerk polynomial itself (:func:`minimum_jerk`, :func:`minimum_jerk_ramp`,
:class:`MinimumJerkSegment`, allocation-free for per-tick use) lives here once; the
locomotion planner, the gait scheduler's force ramps and the swing foot use it.

Operational space, driven by a timing law ``s(t)`` (any of the scalar
profiles above, giving the arc length ``s`` and its derivatives):

* :class:`LinearSegment` -- ``p(s) = p_i + s (p_f - p_i)/||p_f - p_i||``.
* :class:`CircularPath` -- ``p(s) = c + R [rho cos(s/rho), rho sin(s/rho), 0]``.
* :class:`EulerAttitude` -- linear interpolation of Euler angles.
* :class:`GeodesicAttitude` -- constant-axis (SLERP-like) interpolation
  ``C(s) = C_i exp(s n)`` via :func:`wbc.spatial.rotvec_log` / ``rotvec_exp``.

Formulas (each checked against finite differences in the tests)
---------------------------------------------------------------
* cubic boundary system: ``q(t_i) = q_i, q(t_f) = q_f, qdot(t_i) = qdot_i,
  qdot(t_f) = qdot_f``.
* 2-1-2: the mid-point is ``q_m = (q_f + q_i)/2`` at ``t_f / 2``.
* circle: ``pdot = R [-sdot sin(s/rho), sdot cos(s/rho), 0]``,
  ``pddot = R [-sdot^2/rho cos - sddot sin, -sdot^2/rho sin + sddot cos, 0]``.
"""

from __future__ import annotations

import math

import numpy as np

from ._validate import vector
from .errors import InputError
from .spatial.rotations import (
    _as_rotation,
    _as_vector,
    euler_E,
    euler_E_dot,
    euler_to_matrix,
    rotvec_exp,
    rotvec_log,
    _conv,
)

__all__ = [
    "CubicPTP",
    "TrapezoidalPTP",
    "QuinticPTP",
    "minimum_jerk",
    "minimum_jerk_ramp",
    "MinimumJerkSegment",
    "make_timing",
    "LinearSegment",
    "CircularPath",
    "EulerAttitude",
    "GeodesicAttitude",
]


# ------------------------------------------------------------------ helpers
def _pos_scalar(x, name: str) -> float:
    try:
        v = float(np.asarray(x, dtype=float))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a real scalar") from exc
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be finite and > 0, got {v}")
    return v


def _finite_scalar(x, name: str) -> float:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a real scalar") from exc
    if a.shape != () or not np.isfinite(a):
        raise InputError(f"{name} must be a finite scalar, got {x!r}")
    return float(a)


def _values(x, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric (scalar or 1-D array)") from exc
    if a.ndim > 1:
        raise InputError(f"{name} must be a scalar or 1-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} contains non-finite values")
    return a


def _times(t) -> tuple:
    try:
        a = np.asarray(t, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError("t must be a real scalar or 1-D array") from exc
    if a.ndim > 1:
        raise InputError(f"t must be a scalar or 1-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError("t contains non-finite values")
    return np.atleast_1d(a), a.ndim == 0


def _out(x: np.ndarray, scalar_t: bool):
    return x[0] if scalar_t else x


class _PTP:
    """Common machinery of scalar / element-wise point-to-point profiles."""

    def __init__(self, qi, qf, tf, t0=0.0):
        self.qi = _values(qi, "qi")
        self.qf = _values(qf, "qf")
        try:
            np.broadcast_shapes(self.qi.shape, self.qf.shape)
        except ValueError as exc:
            raise InputError(f"qi {self.qi.shape} and qf {self.qf.shape} shapes differ") from exc
        shape = np.broadcast_shapes(self.qi.shape, self.qf.shape)
        self.qi = np.broadcast_to(self.qi, shape).copy()
        self.qf = np.broadcast_to(self.qf, shape).copy()
        self.tf = _pos_scalar(tf, "tf")
        self.t0 = _finite_scalar(t0, "t0")
        self.shape = shape

    @property
    def duration(self) -> float:
        return self.tf

    @property
    def start(self):
        return self.qi.copy() if self.shape else float(self.qi)

    @property
    def end(self):
        return self.qf.copy() if self.shape else float(self.qf)

    def _eval(self, tau):  # tau: (N, 1) or (N,) relative time in [0, tf]
        raise NotImplementedError

    def sample(self, t):
        """``(q, qdot, qddot)`` at ``t`` (scalar or (N,)); shapes ``t.shape + q.shape``."""
        ts, scalar_t = _times(t)
        tau = ts - self.t0
        eps = 1e-12 * max(1.0, self.tf, abs(self.t0))  # round-off at the end points
        before, after = tau < -eps, tau > self.tf + eps
        tc = np.clip(tau, 0.0, self.tf)
        tc = tc.reshape((-1,) + (1,) * len(self.shape))
        q, qd, qdd = self._eval(tc)
        q = np.broadcast_to(q, (len(ts),) + self.shape).copy()
        qd = np.broadcast_to(qd, q.shape).copy()
        qdd = np.broadcast_to(qdd, q.shape).copy()
        hold = before | after
        if np.any(hold):
            q[before] = self.qi
            q[after] = self.qf
            qd[hold] = 0.0
            qdd[hold] = 0.0
        return _out(q, scalar_t), _out(qd, scalar_t), _out(qdd, scalar_t)

    def __call__(self, t):
        return self.sample(t)[0]


class CubicPTP(_PTP):
    r"""Cubic point-to-point ``q(t) = a3 tau^3 + a2 tau^2 + a1 tau + a0``,
    ``tau = t - t0`` with ``q(0) = qi``, ``q(tf) = qf``,
    ``qdot(0) = qdi``, ``qdot(tf) = qdf``::

        a0 = qi,  a1 = qdi,
        a2 = (3 (qf - qi) - (2 qdi + qdf) tf) / tf^2,
        a3 = (-2 (qf - qi) + (qdi + qdf) tf) / tf^3

    With zero boundary velocities this is the minimum-``int tau^2 dt``
    (rest-to-rest, unit inertia) solution.
    """

    def __init__(self, qi, qf, tf, qdi=0.0, qdf=0.0, t0=0.0):
        super().__init__(qi, qf, tf, t0)
        self.qdi = np.broadcast_to(_values(qdi, "qdi"), self.shape).copy()
        self.qdf = np.broadcast_to(_values(qdf, "qdf"), self.shape).copy()
        D, T = self.qf - self.qi, self.tf
        self.a0 = self.qi
        self.a1 = self.qdi
        self.a2 = (3.0 * D - (2.0 * self.qdi + self.qdf) * T) / T**2
        self.a3 = (-2.0 * D + (self.qdi + self.qdf) * T) / T**3

    def _eval(self, t):
        q = ((self.a3 * t + self.a2) * t + self.a1) * t + self.a0
        qd = (3.0 * self.a3 * t + 2.0 * self.a2) * t + self.a1
        qdd = 6.0 * self.a3 * t + 2.0 * self.a2
        return q, qd, qdd


class TrapezoidalPTP(_PTP):
    r"""2-1-2 (trapezoidal velocity) profile.

    Give exactly one of

    * ``qdd_c``: the acceleration magnitude; feasible iff
      ``|qdd_c| >= 4 |qf - qi| / tf^2``, then
      ``t_c = tf/2 - 1/2 sqrt((tf^2 |qdd_c| - 4 |qf - qi|) / |qdd_c|)``;
    * ``qd_c``: the cruise-velocity magnitude; feasible iff
      ``|qf - qi| / tf < |qd_c| <= 2 |qf - qi| / tf``, then
      ``t_c = (qi - qf + qd_c tf) / qd_c`` and
      ``qdd_c = qd_c^2 / (qi - qf + qd_c tf)`` (signs taken along ``qf - qi``).

    The profile needs ``sgn(qdd_c) = sgn(qf - qi)``: the given values are used
    as magnitudes and the sign of ``qf - qi`` is applied.  Equality in the
    acceleration bound (or ``|qd_c| = 2|qf - qi|/tf``) gives the triangular
    bang-bang profile ``t_c = tf/2``.  Components with ``qf == qi`` are constant.
    Infeasible data raise ``ValueError``.  With ``a = sgn(qf - qi) |qdd_c|``::

        q(t) = qi + a t^2 / 2                  0 <= t <= t_c
             = qi + a t_c (t - t_c / 2)        t_c < t <= tf - t_c
             = qf - a (tf - t)^2 / 2           tf - t_c < t <= tf
    """

    def __init__(self, qi, qf, tf, qdd_c=None, qd_c=None, t0=0.0):
        super().__init__(qi, qf, tf, t0)
        if (qdd_c is None) == (qd_c is None):
            raise InputError("give exactly one of qdd_c (acceleration) or qd_c (cruise velocity)")
        D = self.qf - self.qi
        aD = np.abs(D)
        sgn = np.sign(D)
        T = self.tf
        moving = aD > 0
        rtol = 1e-12
        if qdd_c is not None:
            acc = np.abs(np.broadcast_to(_values(qdd_c, "qdd_c"), self.shape)).astype(float)
            amin = 4.0 * aD / T**2
            bad = moving & (acc < amin * (1.0 - rtol))
            if np.any(bad):
                raise InputError(
                    "infeasible 2-1-2 profile: need |qdd_c| >= 4|qf - qi|/tf^2 "
                    f"(|qdd_c| = {acc[bad] if acc.ndim else acc}, bound = {amin[bad] if amin.ndim else amin})"
                )
            with np.errstate(divide="ignore", invalid="ignore"):
                disc = np.where(moving, np.maximum(T**2 * acc - 4.0 * aD, 0.0) / np.where(acc > 0, acc, 1.0), 0.0)
            tc = np.where(moving, 0.5 * T - 0.5 * np.sqrt(disc), 0.0)
        else:
            vel = np.abs(np.broadcast_to(_values(qd_c, "qd_c"), self.shape)).astype(float)
            vmin, vmax = aD / T, 2.0 * aD / T
            bad = moving & ((vel <= vmin) | (vel > vmax * (1.0 + rtol)))
            if np.any(bad):
                raise InputError(
                    "infeasible 2-1-2 profile: need |qf - qi|/tf < |qd_c| <= 2|qf - qi|/tf "
                    f"(|qd_c| = {vel[bad] if vel.ndim else vel}, bounds = "
                    f"({vmin[bad] if vmin.ndim else vmin}, {vmax[bad] if vmax.ndim else vmax}])"
                )
            vel = np.minimum(vel, vmax)
            with np.errstate(divide="ignore", invalid="ignore"):
                den = np.where(moving, vel * T - aD, 1.0)
                tc = np.where(moving, den / np.where(moving, vel, 1.0), 0.0)
                acc = np.where(moving, vel**2 / den, 0.0)
        self.t_c = np.minimum(tc, 0.5 * T)
        self.qdd_c = sgn * np.where(moving, acc, 0.0)
        self.qd_c = self.qdd_c * self.t_c

    def _eval(self, t):
        a, tc, T = self.qdd_c, self.t_c, self.tf
        acc_phase = t <= tc
        dec_phase = t > T - tc
        q = np.where(
            acc_phase,
            self.qi + 0.5 * a * t**2,
            np.where(dec_phase, self.qf - 0.5 * a * (T - t) ** 2, self.qi + a * tc * (t - 0.5 * tc)),
        )
        qd = np.where(acc_phase, a * t, np.where(dec_phase, a * (T - t), a * tc))
        qdd = np.where(acc_phase, a, np.where(dec_phase, -a, 0.0))
        return q, qd, qdd


def minimum_jerk(u):
    r"""The minimum-jerk (quintic) time scaling and its first two derivatives in ``u``::

        s(u)   = 10 u^3 - 15 u^4 + 6 u^5
        s'(u)  = 30 u^2 (1 - u)^2
        s''(u) = 60 u (1 - u) (1 - 2 u)

    the rest-to-rest polynomial with s(0) = 0, s(1) = 1 and zero first and second derivatives at
    both ends (Flash & Hogan 1985, the minimum of the integrated squared jerk). ``u`` is a float or
    an array (no clamping: the caller maps time to ``u``). Returns ``(s, s', s'')``.

    This is the one copy of the polynomial: :class:`QuinticPTP`, :class:`MinimumJerkSegment`,
    :func:`minimum_jerk_ramp`, the gait scheduler's contact-force ramps and the swing foot's late
    descent evaluate it here.
    """
    u2 = u * u
    w = 1.0 - u
    return u2 * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u2 * w * w, 60.0 * u * w * (1.0 - 2.0 * u)


def minimum_jerk_ramp(t: float, t0: float, T: float) -> tuple[float, float, float]:
    """``(s, ds/dt, d2s/dt2)`` of the 0 -> 1 minimum-jerk ramp over ``[t0, t0 + T]`` (T > 0 s).

    ``s = s(u)`` of :func:`minimum_jerk` with ``u = (t - t0) / T``; before ``t0`` it holds 0, after
    ``t0 + T`` it holds 1, both with zero derivatives (the ramp is C2 at both ends). Python floats in
    and out: the per-tick scalar path of the planners.
    """
    u = (t - t0) / T
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    s, ds, dds = minimum_jerk(u)
    return s, ds / T, dds / (T * T)


class MinimumJerkSegment:
    r"""Minimum-jerk segment ``p0 -> p1`` (3-vectors, world) over ``[t0, t0 + T]``::

        p(t) = p0 + s(u) (p1 - p0),  v = s'(u) / T (p1 - p0),  a = s''(u) / T^2 (p1 - p0),
        u = (t - t0) / T

    with ``s`` of :func:`minimum_jerk`; it holds ``p0`` before ``t0`` and ``p1`` after, at rest.
    :meth:`reset` re-plans in place and :meth:`evaluate` writes into preallocated arrays (its own,
    or ``out=(p, v, a)``): no allocation per call. ``T`` [s] must be > 0.
    """

    def __init__(self, p0, p1, t0: float, T: float):
        self.p0 = np.zeros(3)
        self.d = np.zeros(3)
        self._d = [0.0, 0.0, 0.0]       # the same as Python floats (scalar evaluation)
        self._p0 = [0.0, 0.0, 0.0]
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        self._a = np.zeros(3)
        self.reset(p0, p1, t0, T)

    def reset(self, p0, p1, t0: float, T: float) -> "MinimumJerkSegment":
        """Re-plan the segment in place; returns self."""
        a0 = vector(p0, 3, "minimum-jerk segment p0")
        a1 = vector(p1, 3, "minimum-jerk segment p1")
        t0, T = float(t0), float(T)
        if not (math.isfinite(t0) and math.isfinite(T) and T > 0.0):
            raise InputError(f"minimum-jerk segment: need a finite t0 and a duration T > 0 s, got t0 {t0}, T {T}")
        self.t0, self.T = t0, T
        self.p0[:] = a0
        np.subtract(a1, a0, out=self.d)
        for j in range(3):
            self._p0[j] = float(a0[j])
            self._d[j] = float(a1[j] - a0[j])
        return self

    @property
    def end(self) -> np.ndarray:
        """The end point ``p1`` (a new array)."""
        return self.p0 + self.d

    def done(self, t: float) -> bool:
        return t >= self.t0 + self.T

    def evaluate(self, t: float, out=None):
        """``(p, v, a)`` at time ``t`` (s), written into ``out = (p, v, a)`` or the segment's own
        arrays (overwritten by the next call): 9 scalar writes, no numpy temporaries."""
        p, v, a = (self._p, self._v, self._a) if out is None else out
        s, ds, dds = minimum_jerk_ramp(t, self.t0, self.T)
        p0, d = self._p0, self._d
        for j in range(3):
            dj = d[j]
            p[j] = p0[j] + s * dj
            v[j] = ds * dj
            a[j] = dds * dj
        return p, v, a


class QuinticPTP(_PTP):
    r"""Minimum-jerk quintic with zero boundary velocity and acceleration::

        q = qi + (qf - qi) s(u),  qdot = (qf - qi) s'(u) / tf,  qddot = (qf - qi) s''(u) / tf^2,
        u = (t - t0) / tf,  s of :func:`minimum_jerk`
    """

    def _eval(self, t):
        s, ds, dds = minimum_jerk(t / self.tf)
        D = self.qf - self.qi
        return self.qi + D * s, D * (ds / self.tf), D * (dds / self.tf**2)


def make_timing(length, tf, profile: str = "cubic", qdd_c=None, qd_c=None, t0: float = 0.0):
    r"""Timing law ``s(t)`` from ``0`` to ``length`` in time ``tf``:
    ``profile`` is ``"cubic"`` (rest-to-rest), ``"trapezoidal"`` (needs ``qdd_c``
    or ``qd_c`` for ``s``) or ``"quintic"``."""
    length = _finite_scalar(length, "length")
    p = str(profile).lower()
    if p == "cubic":
        return CubicPTP(0.0, length, tf, t0=t0)
    if p in ("trapezoidal", "trapezoid", "212", "2-1-2"):
        return TrapezoidalPTP(0.0, length, tf, qdd_c=qdd_c, qd_c=qd_c, t0=t0)
    if p in ("quintic", "minimum_jerk", "min_jerk"):
        return QuinticPTP(0.0, length, tf, t0=t0)
    raise InputError(f"profile must be 'cubic', 'trapezoidal' or 'quintic', got {profile!r}")


def _check_timing(timing, name="timing", length=None):
    if not hasattr(timing, "sample"):
        raise InputError(f"{name} must have a .sample(t) -> (s, sdot, sddot) method")
    if length is not None and hasattr(timing, "start") and hasattr(timing, "end"):
        s0, s1 = np.asarray(timing.start, float), np.asarray(timing.end, float)
        if s0.shape != () or s1.shape != ():
            raise InputError(f"{name} must be a scalar timing law s(t)")
        tol = 1e-9 * max(1.0, abs(length))
        if abs(float(s0)) > tol or abs(float(s1) - length) > tol:
            raise InputError(f"{name} must run from s = 0 to s = {length:.6g}, got {float(s0):.6g} -> {float(s1):.6g}")
    return timing


def _sample_s(timing, t):
    s, sd, sdd = timing.sample(t)
    return np.asarray(s, float), np.asarray(sd, float), np.asarray(sdd, float)


# ------------------------------------------------------------------ paths
class LinearSegment:
    r"""Straight segment driven by a timing law::

        p = p_i + s t_hat,  pdot = sdot t_hat,  pddot = sddot t_hat,
        t_hat = (p_f - p_i)/||p_f - p_i||

    ``timing`` must run from ``s = 0`` to ``||p_f - p_i||``; see
    :meth:`from_profile`.
    """

    def __init__(self, p_i, p_f, timing):
        self.p_i = _as_vector(p_i, 3, "p_i")
        self.p_f = _as_vector(p_f, 3, "p_f")
        d = self.p_f - self.p_i
        self.length = float(np.linalg.norm(d))
        self.tangent = d / self.length if self.length > 0 else np.zeros(3)
        self.timing = _check_timing(timing, "timing", self.length)

    @classmethod
    def from_profile(cls, p_i, p_f, tf, profile="cubic", qdd_c=None, qd_c=None, t0=0.0):
        L = float(np.linalg.norm(_as_vector(p_f, 3, "p_f") - _as_vector(p_i, 3, "p_i")))
        return cls(p_i, p_f, make_timing(L, tf, profile, qdd_c, qd_c, t0))

    def sample(self, t):
        """``(p, pdot, pddot)``, each ``(3,)`` or ``(N, 3)``."""
        s, sd, sdd = _sample_s(self.timing, t)
        p = self.p_i + s[..., None] * self.tangent
        return p, sd[..., None] * self.tangent, sdd[..., None] * self.tangent


class CircularPath:
    r"""Circle of radius ``rho`` about ``center`` in the plane of ``rotation``
    (see the module doc)::

        p(s) = c + R [rho cos(s/rho), rho sin(s/rho), 0]
        pdot = R [-sdot sin(s/rho), sdot cos(s/rho), 0]
        pddot = R [-sdot^2/rho cos(s/rho) - sddot sin(s/rho),
                   -sdot^2/rho sin(s/rho) + sddot cos(s/rho), 0]

    ``s`` is the arc length from the point ``c + rho R e_x``; the speed is
    ``|sdot|``.  Any scalar timing law works (e.g. ``make_timing(2 pi rho, tf)``
    for a full turn).
    """

    def __init__(self, center, radius, rotation=None, timing=None):
        self.center = _as_vector(center, 3, "center")
        self.radius = _pos_scalar(radius, "radius")
        self.rotation = np.eye(3) if rotation is None else _as_rotation(rotation, "rotation")
        if timing is None:
            raise InputError("timing must be given (e.g. make_timing(arc_length, tf))")
        self.timing = _check_timing(timing)

    @classmethod
    def from_profile(cls, center, radius, rotation, arc_length, tf, profile="cubic", qdd_c=None, qd_c=None, t0=0.0):
        return cls(center, radius, rotation, make_timing(arc_length, tf, profile, qdd_c, qd_c, t0))

    def sample(self, t):
        """``(p, pdot, pddot)``, each ``(3,)`` or ``(N, 3)``."""
        s, sd, sdd = _sample_s(self.timing, t)
        rho, R = self.radius, self.rotation
        c, sn = np.cos(s / rho), np.sin(s / rho)
        z = np.zeros_like(s)
        p_loc = np.stack([rho * c, rho * sn, z], axis=-1)
        v_loc = np.stack([-sd * sn, sd * c, z], axis=-1)
        a_loc = np.stack([-(sd**2) / rho * c - sdd * sn, -(sd**2) / rho * sn + sdd * c, z], axis=-1)
        return self.center + p_loc @ R.T, v_loc @ R.T, a_loc @ R.T


# ------------------------------------------------------------------ attitude
class EulerAttitude:
    r"""Linear interpolation of Euler angles::

        phi(s) = phi_i + s (phi_f - phi_i)/||phi_f - phi_i||,
        phidot = sdot (...)/||...||,  phiddot = sddot (...)/||...||

    ``sample`` returns ``(phi, phidot, phiddot)`` (angles of ``convention``);
    :meth:`rotation`, :meth:`angular_velocity` (world frame, ``E(phi) phidot``)
    and :meth:`angular_acceleration` (``E phiddot + Edot phidot``) give the
    physical quantities.  Note the rotation does not follow a geodesic.
    ``timing`` must run from 0 to ``||phi_f - phi_i||``.
    """

    def __init__(self, phi_i, phi_f, timing, convention: str = "ZYX"):
        self.convention = _conv(convention)
        self.phi_i = _as_vector(phi_i, 3, "phi_i")
        self.phi_f = _as_vector(phi_f, 3, "phi_f")
        d = self.phi_f - self.phi_i
        self.length = float(np.linalg.norm(d))
        self.direction = d / self.length if self.length > 0 else np.zeros(3)
        self.timing = _check_timing(timing, "timing", self.length)

    @classmethod
    def from_profile(cls, phi_i, phi_f, tf, convention="ZYX", profile="cubic", qdd_c=None, qd_c=None, t0=0.0):
        L = float(np.linalg.norm(_as_vector(phi_f, 3, "phi_f") - _as_vector(phi_i, 3, "phi_i")))
        return cls(phi_i, phi_f, make_timing(L, tf, profile, qdd_c, qd_c, t0), convention)

    def sample(self, t):
        s, sd, sdd = _sample_s(self.timing, t)
        u = self.direction
        return self.phi_i + s[..., None] * u, sd[..., None] * u, sdd[..., None] * u

    def rotation(self, t):
        phi, _, _ = self.sample(t)
        if phi.ndim == 1:
            return euler_to_matrix(phi, self.convention)
        return np.array([euler_to_matrix(p, self.convention) for p in phi])

    def angular_velocity(self, t):
        phi, phid, _ = self.sample(t)
        if phi.ndim == 1:
            return euler_E(phi, self.convention) @ phid
        return np.array([euler_E(p, self.convention) @ v for p, v in zip(phi, phid)])

    def angular_acceleration(self, t):
        phi, phid, phidd = self.sample(t)
        conv = self.convention
        f = lambda p, v, a: euler_E(p, conv) @ a + euler_E_dot(p, v, conv) @ v  # noqa: E731
        if phi.ndim == 1:
            return f(phi, phid, phidd)
        return np.array([f(p, v, a) for p, v, a in zip(phi, phid, phidd)])


class GeodesicAttitude:
    r"""Geodesic (constant-axis, SLERP-like) attitude interpolation.

    With ``phi = log(C_i^T C_f) = theta n`` (:func:`wbc.spatial.rotvec_log`,
    ``theta in [0, pi]``, the shortest rotation) and a timing law ``s(t)`` from
    0 to ``theta``::

        C(t) = C_i exp(s(t) n)
        omega(t) = C_i n sdot(t)          (world frame; exp(s n) n = n)
        omegadot(t) = C_i n sddot(t)

    ``sample`` returns ``(C, omega, omegadot)``, shapes ``(3, 3), (3,), (3,)`` or
    with a leading ``N``.  A quaternion SLERP between the same end points gives
    the same rotations.
    """

    def __init__(self, C_i, C_f, timing):
        self.C_i = _as_rotation(C_i, "C_i")
        self.C_f = _as_rotation(C_f, "C_f")
        phi = rotvec_log(self.C_i.T @ self.C_f)
        self.angle = float(np.linalg.norm(phi))
        self.axis = phi / self.angle if self.angle > 0 else np.array([1.0, 0.0, 0.0])
        self.axis_world = self.C_i @ self.axis if self.angle > 0 else np.zeros(3)
        self.timing = _check_timing(timing, "timing", self.angle)

    @classmethod
    def from_profile(cls, C_i, C_f, tf, profile="cubic", qdd_c=None, qd_c=None, t0=0.0):
        th = float(np.linalg.norm(rotvec_log(_as_rotation(C_i, "C_i").T @ _as_rotation(C_f, "C_f"))))
        return cls(C_i, C_f, make_timing(th, tf, profile, qdd_c, qd_c, t0))

    def sample(self, t):
        s, sd, sdd = _sample_s(self.timing, t)
        if s.ndim == 0:
            C = self.C_i @ rotvec_exp(float(s) * self.axis)
        else:
            C = np.array([self.C_i @ rotvec_exp(si * self.axis) for si in s])
        return C, sd[..., None] * self.axis_world, sdd[..., None] * self.axis_world
