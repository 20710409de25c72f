"""Swing-foot reference trajectories (p, v, a) for a position task.

Quintic segments
----------------
Every piece is a quintic in the local time ``tau in [0, D]`` that meets position, velocity and
acceleration at both ends (the 5th-order extension of the cubic point-to-point interpolation,
Siciliano et al., *Robotics: Modelling, Planning and Control*, Springer 2009, ch. 4)::

    x(tau) = c0 + c1 tau + c2 tau^2 + c3 tau^3 + c4 tau^4 + c5 tau^5
    c0 = x0,  c1 = v0,  c2 = a0 / 2,   h = x1 - x0
    c3 = (20 h - (8 v1 + 12 v0) D - (3 a0 - a1) D^2) / (2 D^3)
    c4 = (-30 h + (14 v1 + 16 v0) D + (3 a0 - 2 a1) D^2) / (2 D^4)
    c5 = (12 h - 6 (v1 + v0) D + (a1 - a0) D^2) / (2 D^5)

With zero boundary velocities / accelerations this is the minimum-jerk profile
``x0 + h s(u)``, ``u = tau / D``, ``s`` of :func:`wbc.trajectories.minimum_jerk`.

Swing of duration T (t = time since lift-off)
---------------------------------------------
* horizontal (x, y): one minimum-jerk quintic from ``p_start`` to ``p_end`` over [0, T]:
  zero velocity and acceleration at lift-off and touchdown;
* vertical (z): two quintics, up from ``z_start`` to the apex ``z_apex = max(z_start, z_end) + height``
  at ``t = T/2`` (apex_fraction) and down to ``z_end``, each with zero velocity and acceleration at
  both ends (C2 at the apex, touchdown with zero vertical velocity);
* ``retarget(p_end, t)``: the remaining motion is re-planned from the current (p, v, a) with
  quintics that meet the new end with zero v and a at T (and, before the apex, a new apex):
  p, v and a stay continuous;
* ``t > T`` (late touchdown): the foot keeps descending below ``z_end`` with a velocity that ramps
  from 0 to ``-descent_speed`` over ``descent_ramp`` seconds (C2 blend ``v = -v_d S(tau / tau_r)``),
  then stays constant, until the scheduler declares contact.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..trajectories import minimum_jerk


def quintic_coefficients(x0, v0, a0, x1, v1, a1, D):
    """Coefficients ``(c0..c5)`` of the quintic meeting (x0, v0, a0) at 0 and (x1, v1, a1) at D > 0."""
    h = x1 - x0
    D2 = D * D
    D3 = D2 * D
    return (x0, v0, 0.5 * a0,
            (20.0 * h - (8.0 * v1 + 12.0 * v0) * D - (3.0 * a0 - a1) * D2) / (2.0 * D3),
            (-30.0 * h + (14.0 * v1 + 16.0 * v0) * D + (3.0 * a0 - 2.0 * a1) * D2) / (2.0 * D3 * D),
            (12.0 * h - 6.0 * (v1 + v0) * D + (a1 - a0) * D2) / (2.0 * D3 * D2))


def quintic_eval(c, tau):
    """(x, v, a) of quintic ``c`` at ``tau``."""
    c0, c1, c2, c3, c4, c5 = c
    x = c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
    v = c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5)))
    a = 2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5))
    return x, v, a


class SwingTrajectory:
    """Swing-foot reference from ``p_start`` to ``p_end`` (world, 3D) with apex ``height`` over ``duration``.

    ``SwingTrajectory(p_start, p_end, height, duration, apex_fraction=0.5, descent_speed=0.05,
    descent_ramp=0.02, min_retarget_time=0.01)``

    :meth:`evaluate` (time since lift-off) and :meth:`evaluate_s` (progress s = t / T) return
    ``(p, v, a)``: preallocated arrays overwritten by the next call (copy to keep them).
    Velocities / accelerations are per second in both.
    """

    def __init__(self, p_start, p_end, height: float, duration: float, apex_fraction: float = 0.5,
                 descent_speed: float = 0.05, descent_ramp: float = 0.02, min_retarget_time: float = 0.01):
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.a = np.zeros(3)
        self.p_start = np.zeros(3)
        self.p_end = np.zeros(3)
        self.reset(p_start, p_end, height, duration, apex_fraction, descent_speed, descent_ramp)
        self.min_retarget_time = float(min_retarget_time)

    def reset(self, p_start, p_end, height: float, duration: float, apex_fraction: float | None = None,
              descent_speed: float | None = None, descent_ramp: float | None = None) -> "SwingTrajectory":
        """Re-plan a new swing in place (no allocation); returns self."""
        ps = np.asarray(p_start, dtype=float).reshape(3)
        pe = np.asarray(p_end, dtype=float).reshape(3)
        if not (np.all(np.isfinite(ps)) and np.all(np.isfinite(pe))):
            raise InputError("swing: p_start and p_end must be finite 3-vectors")
        if not (math.isfinite(duration) and duration > 0.0):
            raise InputError(f"swing: duration must be > 0 s, got {duration}")
        if not (math.isfinite(height) and height >= 0.0):
            raise InputError(f"swing: height must be >= 0 m, got {height}")
        if apex_fraction is not None:
            if not (0.05 <= apex_fraction <= 0.95):
                raise InputError(f"swing: apex_fraction must be in [0.05, 0.95], got {apex_fraction}")
            self.apex_fraction = float(apex_fraction)
        if descent_speed is not None:
            if descent_speed < 0.0:
                raise InputError(f"swing: descent_speed must be >= 0, got {descent_speed}")
            self.descent_speed = float(descent_speed)
        if descent_ramp is not None:
            if descent_ramp <= 0.0:
                raise InputError(f"swing: descent_ramp must be > 0 s, got {descent_ramp}")
            self.descent_ramp = float(descent_ramp)
        self.p_start[:] = ps
        self.p_end[:] = pe
        self.height = float(height)
        self.duration = T = float(duration)
        self.t_apex = self.apex_fraction * T
        # horizontal: segment starting at t_h over D_h
        self._h0 = 0.0
        self._hc = [quintic_coefficients(ps[j], 0.0, 0.0, pe[j], 0.0, 0.0, T) for j in (0, 1)]
        self.z_apex = max(ps[2], pe[2]) + self.height
        self._up0 = 0.0
        self._up = quintic_coefficients(ps[2], 0.0, 0.0, self.z_apex, 0.0, 0.0, self.t_apex)
        self._dn = quintic_coefficients(self.z_apex, 0.0, 0.0, pe[2], 0.0, 0.0, T - self.t_apex)
        self._dn0 = self.t_apex
        return self

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, t: float, out=None):
        """(p, v, a) at ``t`` seconds after lift-off (clamped at 0; ``t > T``: late descent), written
        into ``out = (p, v, a)`` (three (3,) arrays, e.g. a task's target and feed-forward) or into
        the trajectory's own arrays."""
        T = self.duration
        p, v, a = (self.p, self.v, self.a) if out is None else out
        if t <= 0.0:
            t = 0.0
        if t >= T:
            p[0], p[1] = self.p_end[0], self.p_end[1]
            v[0] = v[1] = a[0] = a[1] = 0.0
            tau = t - T
            vd, tr = self.descent_speed, self.descent_ramp
            if tau < tr:
                x = tau / tr
                x2 = x * x
                S, dS, _ = minimum_jerk(x)
                # z = z_end - v_d tr int_0^x S, int_0^x S = x^6 - 3 x^5 + 5/2 x^4
                p[2] = self.p_end[2] - vd * tr * x2 * x2 * (x * (x - 3.0) + 2.5)
                v[2] = -vd * S
                a[2] = -vd / tr * dS
            else:
                p[2] = self.p_end[2] - vd * (0.5 * tr + (tau - tr))
                v[2] = -vd
                a[2] = 0.0
            return p, v, a
        tau = t - self._h0
        hx, hy = self._hc
        p[0], v[0], a[0] = quintic_eval(hx, tau)
        p[1], v[1], a[1] = quintic_eval(hy, tau)
        if t < self.t_apex:
            p[2], v[2], a[2] = quintic_eval(self._up, t - self._up0)
        else:
            p[2], v[2], a[2] = quintic_eval(self._dn, t - self._dn0)
        return p, v, a

    def evaluate_s(self, s: float):
        """(p, v, a) at swing progress ``s`` = t / T (v, a still per second)."""
        return self.evaluate(s * self.duration)

    # ------------------------------------------------------------------ re-planning
    def retarget(self, p_end, t: float) -> bool:
        """Move the touchdown point to ``p_end`` at ``t`` seconds after lift-off, keeping p, v, a continuous.

        The remaining horizontal motion (and the vertical one: the apex moves if the end height
        changes before the apex) is re-planned from the current (p, v, a) by quintics that meet the
        new end with zero velocity and acceleration at T. Ignored (returns False) when less than
        ``min_retarget_time`` is left or after touchdown time (re-planning over a vanishing horizon
        would need unbounded accelerations).
        """
        T = self.duration
        rem = T - t
        if rem < self.min_retarget_time:
            return False
        pe = np.asarray(p_end, dtype=float)
        if pe.size != 3:
            raise InputError(f"swing: retarget p_end must be a finite 3-vector, got shape {pe.shape}")
        # Python floats, no numpy temporaries: a re-plan every 20 ms of each swing allocates no array
        ex, ey, ez = pe.reshape(3).tolist() if pe.shape != (3,) else pe.tolist()
        if not (math.isfinite(ex) and math.isfinite(ey) and math.isfinite(ez)):
            raise InputError("swing: retarget p_end must be a finite 3-vector")
        t = max(t, 0.0)
        p, v, a = self.evaluate(t)
        (px, py, pz), (vx, vy, vz), (ax, ay, az) = p.tolist(), v.tolist(), a.tolist()
        self._hc = [quintic_coefficients(px, vx, ax, ex, 0.0, 0.0, rem),
                    quintic_coefficients(py, vy, ay, ey, 0.0, 0.0, rem)]
        self._h0 = t
        if ez != self.p_end[2]:
            if t < self.t_apex:
                self.z_apex = max(float(self.p_start[2]), ez) + self.height
                self._up = quintic_coefficients(pz, vz, az, self.z_apex, 0.0, 0.0, self.t_apex - t)
                self._up0 = t
                self._dn = quintic_coefficients(self.z_apex, 0.0, 0.0, ez, 0.0, 0.0, T - self.t_apex)
            else:
                self._dn = quintic_coefficients(pz, vz, az, ez, 0.0, 0.0, rem)
                self._dn0 = t
        self.p_end[:] = (ex, ey, ez)
        return True
