"""Divergent component of motion (DCM) planning over a piecewise-linear ZMP reference.

Model: the linear inverted pendulum (LIPM, Kajita et al. 2001) of a CoM at constant height z0 over a
zero-moment point p (horizontal, 2D)::

    x'' = w^2 (x - p),        w = sqrt(g / z0) = 1 / Tc

With p constant its solution is ``x(t) = p + (x0 - p) cosh(t/Tc) + Tc x0' sinh(t/Tc)``. The divergent
component of motion (the capture point of Pratt et al. 2006; Englsberger, Ott and Albu-Schaeffer,
"Three-dimensional bipedal walking control based on divergent component of motion", IEEE T-RO
31(2), 2015) splits it into a stable and an unstable first-order system::

    xi = x + x' / w,      xi' = w (xi - p)   (unstable),      x' = w (xi - x)   (stable)

Planning (Englsberger et al. 2015, Sec. III, with the ZMP as the VRP of a constant-height CoM): over
a segment where the ZMP moves linearly, ``p(t) = p0 + pd (t - t0)``, the DCM is exactly::

    xi(t) = p(t) + pd / w + (xi(t1) - p1 - pd / w) exp(w (t - t1))

so a footstep plan (ZMP constant at the stance sole's centre in single support, linear from one sole
to the next in double support, to the feet's midpoint at the end) is turned into a DCM reference by
one backward pass from the terminal condition xi(T) = p(T) (at rest over the last ZMP). The CoM
follows from the stable part; over a linear-ZMP segment it is also closed form
(:func:`lipm_flow`): ``x(t) = p(t) + (x0 - p0) cosh(w t) + (x0' - pd) / w sinh(w t)``.

Feedback (Englsberger et al. 2015, Sec. IV): with the measured DCM xi, the ZMP command::

    p_cmd = p_ref + (1 + k / w) (xi - xi_ref)

makes the DCM error decay as exp(-k t) (xi' = w (xi - p_cmd) => (xi - xi_ref)' = -k (xi - xi_ref)),
and the CoM acceleration that realises it in the LIPM is ``x'' = w^2 (x - p_cmd)``
(:func:`dcm_control`). The whole-body QP tracks that acceleration; its contact constraints keep the
actual ZMP inside the support polygon (an infeasible p_cmd is clipped there by the QP).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError


def lipm_omega(com_height: float, gravity: float = 9.81) -> float:
    """w = sqrt(g / z0) (1/s) of a LIPM at CoM height ``com_height`` (m) above the ZMP plane."""
    if not (math.isfinite(com_height) and com_height > 0 and math.isfinite(gravity) and gravity > 0):
        raise InputError(f"LIPM needs a positive CoM height and gravity, got z0 = {com_height}, g = {gravity}")
    return math.sqrt(gravity / com_height)


def lipm_flow(x0, xd0, p0, pd, t: float, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact LIPM state (x, x') at ``t`` from (x0, x0') at 0 under the ZMP ``p(s) = p0 + pd s``.

    ``x(t) = p(t) + (x0 - p0) cosh(w t) + (x0' - pd) / w sinh(w t)`` (with pd = 0 and p0 = 0 this is
    x0 cosh(t/Tc) + Tc x0' sinh(t/Tc)); ``x'(t) = pd + (x0 - p0) w sinh(w t) + (x0' - pd) cosh(w t)``.
    """
    x0, xd0, p0, pd = (np.asarray(a, dtype=float) for a in (x0, xd0, p0, pd))
    ch, sh = math.cosh(omega * t), math.sinh(omega * t)
    x = p0 + pd * t + (x0 - p0) * ch + (xd0 - pd) / omega * sh
    xd = pd + (x0 - p0) * omega * sh + (xd0 - pd) * ch
    return x, xd


def dcm_control(xi, xi_ref, p_ref, com, omega: float, k: float) -> tuple[np.ndarray, np.ndarray]:
    """ZMP command and CoM acceleration of the DCM tracking law (module docstring).

    Returns ``(p_cmd, com_acc)`` with ``p_cmd = p_ref + (1 + k / w) (xi - xi_ref)`` and
    ``com_acc = w^2 (com - p_cmd)`` (2D, m and m/s^2)."""
    xi, xi_ref, p_ref, com = (np.asarray(a, dtype=float) for a in (xi, xi_ref, p_ref, com))
    p_cmd = p_ref + (1.0 + k / omega) * (xi - xi_ref)
    return p_cmd, omega * omega * (com - p_cmd)


@dataclass(frozen=True)
class ZmpSegment:
    """ZMP moving linearly from ``p0`` (at ``t0``) to ``p1`` (at ``t1``), 2D, world (m, s)."""

    t0: float
    t1: float
    p0: np.ndarray
    p1: np.ndarray

    @property
    def rate(self) -> np.ndarray:
        return (self.p1 - self.p0) / (self.t1 - self.t0)

    def zmp(self, t: float) -> np.ndarray:
        u = (t - self.t0) / (self.t1 - self.t0)
        return self.p0 + u * (self.p1 - self.p0)


class DCMPlan:
    """DCM reference of a piecewise-linear ZMP plan (Englsberger et al. 2015; module docstring).

    ``DCMPlan(segments, omega)``: contiguous :class:`ZmpSegment` s (each ``t1`` the next ``t0``);
    before the first and after the last segment the ZMP is held at its end value, and the terminal
    DCM is the last ZMP (the robot comes to rest there). :meth:`evaluate` gives
    ``(xi_ref, xi_ref', p_ref)`` at any time.
    """

    def __init__(self, segments: list[ZmpSegment], omega: float):
        if not segments:
            raise InputError("a DCM plan needs at least one ZMP segment")
        if not (math.isfinite(omega) and omega > 0):
            raise InputError(f"DCM plan: omega must be > 0, got {omega}")
        for a, b in zip(segments, segments[1:]):
            if abs(a.t1 - b.t0) > 1e-9:
                raise InputError(f"DCM plan: ZMP segments are not contiguous ({a.t1} then {b.t0})")
        for s in segments:
            if not s.t1 > s.t0:
                raise InputError(f"DCM plan: a ZMP segment needs t1 > t0, got [{s.t0}, {s.t1}]")
        self.segments = [ZmpSegment(float(s.t0), float(s.t1), np.asarray(s.p0, float).copy(),
                                    np.asarray(s.p1, float).copy()) for s in segments]
        self.omega = float(omega)
        # backward pass: the DCM at each segment's end (xi_end) from the terminal condition
        n = len(self.segments)
        self.xi_end = [np.zeros(2) for _ in range(n)]
        xi = self.segments[-1].p1.copy()
        for i in range(n - 1, -1, -1):
            s = self.segments[i]
            self.xi_end[i] = xi.copy()
            xi = self._xi_on(s, xi, s.t0)
        self.xi_start = xi

    @property
    def t_start(self) -> float:
        return self.segments[0].t0

    @property
    def t_end(self) -> float:
        return self.segments[-1].t1

    def _xi_on(self, s: ZmpSegment, xi1: np.ndarray, t: float) -> np.ndarray:
        b = s.rate / self.omega
        return s.zmp(t) + b + (xi1 - s.p1 - b) * math.exp(self.omega * (t - s.t1))

    def segment_index(self, t: float) -> int:
        """Index of the segment holding ``t`` (clamped to the plan)."""
        for i, s in enumerate(self.segments):
            if t < s.t1:
                return i
        return len(self.segments) - 1

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(xi_ref, xi_ref', p_ref)`` at ``t`` (2D world; m, m/s, m)."""
        w = self.omega
        if t >= self.t_end:
            p = self.segments[-1].p1.copy()
            return p.copy(), np.zeros(2), p
        if t <= self.t_start:
            # before the plan: the DCM that reaches xi_start under the first ZMP held constant
            p = self.segments[0].p0.copy()
            xi = p + (self.xi_start - p) * math.exp(w * (t - self.t_start))
            return xi, w * (xi - p), p
        i = self.segment_index(t)
        s = self.segments[i]
        xi = self._xi_on(s, self.xi_end[i], t)
        p = s.zmp(t)
        return xi, w * (xi - p), p

    def com_trajectory(self, x0, t0: float, times) -> np.ndarray:
        """CoM positions (len(times) x 2) of the LIPM started at ``x0`` at ``t0`` on the plan's DCM
        (x' = w (xi - x) at t0), integrated exactly segment by segment with :func:`lipm_flow`."""
        w = self.omega
        x = np.asarray(x0, float).copy()
        xd = w * (self.evaluate(t0)[0] - x)
        tc = float(t0)
        # break points: the segment boundaries after t0
        bps = sorted({b for s in self.segments for b in (s.t0, s.t1) if b > tc})
        out = []
        for t in np.asarray(times, float):
            while bps and bps[0] <= t:
                x, xd = self._flow(x, xd, tc, bps[0])
                tc = bps.pop(0)
            xt, _ = self._flow(x, xd, tc, t)
            out.append(xt)
        return np.asarray(out)

    def _flow(self, x, xd, ta: float, tb: float):
        if tb <= ta:
            return x, xd
        if ta >= self.t_end or ta < self.t_start:
            p = self.evaluate(ta)[2]
            return lipm_flow(x, xd, p, np.zeros(2), tb - ta, self.omega)
        s = self.segments[self.segment_index(ta)]
        return lipm_flow(x, xd, s.zmp(ta), s.rate, tb - ta, self.omega)
