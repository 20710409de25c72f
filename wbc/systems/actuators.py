"""DC-motor actuator model and decentralized joint control.

Theory: seed 001 §6.1 (actuator model) and §6.2 (decentralized joint control).

Model (motor side, gear ``q_m = K_r q``, ``tau = K_r tau_m``)::

    electrical:  v_a = R_a i_a + L_a di_a/dt + k_v w_m,     v_a = G_v v_c
    mechanical:  I w_m_dot = k_t i_a - F_m w_m - tau_load / K_r
    I = I_m + I_load / K_r^2    (motor-side inertia; the motor seen from the
                                 joint is K_r^2 I_m, :meth:`DCMotor.reflected_inertia`)

Transfer function voltage -> motor angle (``L_a = 0``, seed §6.2)::

    M(s) = k_m / (s (1 + T_m s)),  k_m = k_t / (R_a F_m + k_t k_v),
                                    T_m = R_a I / (R_a F_m + k_t k_v)

which reduces to the seed's ``k_m = 1/k_v``, ``T_m = R_a I / (k_t k_v)`` for
``F_m = 0``.  With ``L_a > 0`` the electrical pole is kept (second order in
velocity).  Polynomials are numpy order (highest power first).

Modes
-----
* ``"voltage"`` (velocity generator, §6.1.1): input ``v_c``; steady no-load
  speed ``w_m = G_v v_c / k_v`` (``F_m = 0``).
* ``"current"`` (torque generator, §6.1.2 / §6.3): ideal current loop
  ``i_a = G_i v_c``, motor torque ``tau_m = k_t G_i v_c`` independent of speed.

Decentralized control (§6.2.1, position feedback): ``C(s) = K_p (1 + s T_p) / s``
on the position error, forward path ``G(s) = k_m K_p (1 + s T_p) / (s^2 (1 + s T_m))``,
closed loop denominator ``T_m s^3 + s^2 + k_m K_p T_p s + k_m K_p``.  Routh:
stable iff ``T_p > T_m`` (for ``k_m K_p > 0``) -- the seed's design rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import factorial

import numpy as np

__all__ = [
    "DCMotor",
    "UnstableDesignError",
    "step_response_from_tf",
    "is_hurwitz",
    "position_feedback_closed_loop",
    "position_velocity_closed_loop",
    "design_position_loop",
    "design_position_velocity_loop",
    "PositionFeedbackController",
    "PositionVelocityController",
]


class UnstableDesignError(ValueError):
    """Requested decentralized-loop parameters give an unstable closed loop."""


@dataclass
class DCMotor:
    k_t: float = 0.05      # torque constant, N m / A
    k_v: float = 0.05      # back-emf constant, V s / rad
    R_a: float = 1.0       # armature resistance, Ohm
    K_r: float = 50.0      # gear ratio (q_m = K_r q)
    I_m: float = 2e-5      # rotor inertia, kg m^2
    F_m: float = 0.0       # viscous friction (motor side), N m s / rad
    L_a: float = 0.0       # armature inductance, H (0: electrical dynamics neglected)
    G_v: float = 1.0       # voltage amplifier gain
    G_i: float = 1.0       # current amplifier gain (torque-generator mode)
    mode: str = "voltage"  # "voltage" (velocity generator) or "current" (torque generator)
    I_load: float = 0.0    # load inertia at the joint side, kg m^2
    # state
    theta: float = 0.0
    omega: float = 0.0
    current: float = 0.0

    def __post_init__(self):
        if self.mode not in ("voltage", "current"):
            raise ValueError("mode must be 'voltage' or 'current'")

    # ---------------- parameters
    def reflected_inertia(self) -> float:
        """Rotor inertia seen at the joint, ``K_r^2 I_m``."""
        return self.K_r**2 * self.I_m

    @property
    def inertia(self) -> float:
        """Motor-side total inertia ``I = I_m + I_load / K_r^2``."""
        return self.I_m + self.I_load / self.K_r**2

    @property
    def k_m(self) -> float:
        return self.k_t / (self.R_a * self.F_m + self.k_t * self.k_v)

    @property
    def T_m(self) -> float:
        return self.R_a * self.inertia / (self.R_a * self.F_m + self.k_t * self.k_v)

    def tf_velocity(self):
        """``w_m(s) / v_a(s)`` as ``(num, den)``."""
        I, F = self.inertia, self.F_m
        if self.mode == "current":  # w / v_c, torque k_t G_i v_c
            return np.array([self.k_t * self.G_i]), np.array([I, F])
        if self.L_a > 0:
            den = np.polymul([self.L_a, self.R_a], [I, F]) + np.array([0.0, 0.0, self.k_t * self.k_v])
            return np.array([self.k_t]), den
        return np.array([self.k_m]), np.array([self.T_m, 1.0])

    def tf_position(self):
        """``theta_m(s) / v_a(s)``; seed's ``M(s) = k_m / (s (1 + T_m s))`` for ``L_a = 0``."""
        num, den = self.tf_velocity()
        return num, np.polymul(den, [1.0, 0.0])

    # ---------------- simulation
    def _deriv(self, s, u, tau_load):
        th, w, i = s
        I = self.inertia
        if self.mode == "current":
            i = self.G_i * u
            di = 0.0
        elif self.L_a > 0:
            di = (self.G_v * u - self.R_a * i - self.k_v * w) / self.L_a
        else:
            i = (self.G_v * u - self.k_v * w) / self.R_a
            di = 0.0
        dw = (self.k_t * i - self.F_m * w - tau_load / self.K_r) / I
        return np.array([w, dw, di]), i

    def step(self, u: float, dt: float, tau_load: float = 0.0) -> tuple[float, float]:
        """Advance one RK4 step under input ``u`` (``v_c``; voltage or current
        command depending on ``mode``) and joint-side load torque.  Returns
        ``(theta_m, omega_m)``."""
        s = np.array([self.theta, self.omega, self.current])
        k1, _ = self._deriv(s, u, tau_load)
        k2, _ = self._deriv(s + 0.5 * dt * k1, u, tau_load)
        k3, _ = self._deriv(s + 0.5 * dt * k2, u, tau_load)
        k4, _ = self._deriv(s + dt * k3, u, tau_load)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        _, i = self._deriv(s, u, tau_load)
        self.theta, self.omega = float(s[0]), float(s[1])
        self.current = float(s[2]) if (self.mode == "voltage" and self.L_a > 0) else float(i)
        return self.theta, self.omega

    @property
    def joint_position(self) -> float:
        return self.theta / self.K_r

    def joint_torque(self) -> float:
        """Torque delivered at the joint, ``K_r k_t i_a`` (before friction)."""
        return self.K_r * self.k_t * self.current

    def steady_speed(self, u: float) -> float:
        """No-load steady motor speed in voltage mode (velocity generator)."""
        return float(self.k_m * self.G_v * u)


# --------------------------------------------------------------------------
# transfer-function helpers
# --------------------------------------------------------------------------
def _group_roots(roots, tol=1e-6):
    groups = []
    for r in roots:
        for gr in groups:
            if abs(r - gr[0]) < tol * max(1.0, abs(gr[0])):
                gr[1] += 1
                break
        else:
            groups.append([r, 1])
    return groups


def step_response_from_tf(num, den, t, amplitude: float = 1.0) -> np.ndarray:
    """Analytic step response of ``num(s)/den(s)`` from its poles.

    Partial fractions of ``Y(s) = A num(s) / (s den(s))`` with repeated poles
    handled (``c_k t^{k-1} e^{p t} / (k-1)!``).  Requires a proper TF.
    """
    num = np.atleast_1d(np.asarray(num, float))
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
    D = np.polymul(den, [1.0, 0.0])
    if len(num) >= len(D):
        raise ValueError("transfer function must be strictly proper once the step is added")
    lead = D[0]
    num = num / lead
    D = D / lead
    t = np.asarray(t, float)
    y = np.zeros_like(t, dtype=complex)
    groups = _group_roots(np.roots(D))
    for gi, (p, m) in enumerate(groups):
        # Q(s) = D(s) / (s - p)^m  (monic) ; N/Q and its derivatives at p
        Q = np.array([1.0 + 0j])
        for gj, (p2, m2) in enumerate(groups):
            if gj == gi:
                continue
            for _ in range(m2):
                Q = np.polymul(Q, [1.0, -p2])
        fn, fd = num.astype(complex), Q
        for j in range(m):
            c = np.polyval(fn, p) / np.polyval(fd, p) / factorial(j)
            k = m - j  # coefficient of 1/(s-p)^k
            y += c * t ** (k - 1) / factorial(k - 1) * np.exp(p * t)
            fn, fd = (np.polysub(np.polymul(np.polyder(fn), fd), np.polymul(fn, np.polyder(fd))),
                      np.polymul(fd, fd))
    return amplitude * y.real


def is_hurwitz(den, tol: float = 0.0) -> bool:
    """All roots of ``den`` strictly in the open left half plane."""
    r = np.roots(np.trim_zeros(np.asarray(den, float), "f"))
    return bool(np.all(r.real < -tol))


def position_feedback_closed_loop(k_m, T_m, K_p, T_p):
    """Closed loop ``theta / theta_ref`` of seed §6.2.1 (unit feedback)::

        W(s) = k_m K_p (1 + s T_p) / (T_m s^3 + s^2 + k_m K_p T_p s + k_m K_p)
    """
    num = np.array([k_m * K_p * T_p, k_m * K_p])
    den = np.array([T_m, 1.0, k_m * K_p * T_p, k_m * K_p])
    return num, den


def position_velocity_closed_loop(k_m, T_m, K_P, K_V, T_V):
    """P position loop around a PI velocity loop ``K_V (1 + s T_V)/s``::

        W(s) = k_m K_V K_P (1 + s T_V) /
               (T_m s^3 + (1 + k_m K_V T_V) s^2 + k_m K_V (1 + K_P T_V) s + k_m K_V K_P)

    With ``T_V = T_m`` the motor pole cancels: ``w_n^2 = k_m K_V K_P``,
    ``2 zeta w_n = k_m K_V``.
    """
    num = k_m * K_V * K_P * np.array([T_V, 1.0])
    den = np.array([T_m, 1 + k_m * K_V * T_V, k_m * K_V * (1 + K_P * T_V), k_m * K_V * K_P])
    return num, den


@dataclass
class LoopDesign:
    K_p: float
    T_p: float
    num: np.ndarray
    den: np.ndarray
    poles: np.ndarray
    stable: bool


def design_position_loop(k_m: float, T_m: float, bandwidth: float | None = None,
                         damping: float = 0.7, T_p: float | None = None,
                         K_p: float | None = None) -> LoopDesign:
    """Seed §6.2.1 design: choose ``T_p > T_m`` and ``K_p``.

    * Given ``bandwidth`` (natural frequency ``w_n``, rad/s) and ``damping``
      ``zeta``: place the closed-loop poles at ``s^2 + 2 zeta w_n s + w_n^2``
      and a real pole ``-a``, ``a = 1/T_m - 2 zeta w_n``, giving
      ``T_p = 1/a + 2 zeta / w_n`` (> T_m always) and ``K_p = T_m a w_n^2 / k_m``.
      Requires ``w_n < 1 / (2 zeta T_m)``; otherwise :class:`UnstableDesignError`.
    * Given explicit ``T_p`` and ``K_p``: checks them; ``T_p <= T_m`` is refused
      with :class:`UnstableDesignError` (Routh: closed loop unstable /
      marginal).
    """
    if k_m <= 0 or T_m <= 0:
        raise ValueError("k_m and T_m must be positive")
    if T_p is not None or K_p is not None:
        if T_p is None or K_p is None:
            raise ValueError("give both T_p and K_p, or a bandwidth")
        num, den = position_feedback_closed_loop(k_m, T_m, K_p, T_p)
        poles = np.roots(den)
        if T_p <= T_m or K_p <= 0:
            raise UnstableDesignError(
                f"T_p = {T_p:.4g} <= T_m = {T_m:.4g} (or K_p <= 0): Routh condition "
                f"k_m K_p T_p > k_m K_p T_m violated, closed-loop poles {poles}")
        return LoopDesign(K_p, T_p, num, den, poles, is_hurwitz(den))
    if bandwidth is None:
        raise ValueError("give a bandwidth or (T_p, K_p)")
    wn, z = float(bandwidth), float(damping)
    a = 1.0 / T_m - 2 * z * wn
    if a <= 0:
        raise UnstableDesignError(
            f"bandwidth {wn:.4g} rad/s too high for T_m = {T_m:.4g} s with zeta = {z}: "
            f"needs w_n < 1/(2 zeta T_m) = {1 / (2 * z * T_m):.4g} rad/s")
    Tp = 1.0 / a + 2 * z / wn
    Kp = T_m * a * wn**2 / k_m
    num, den = position_feedback_closed_loop(k_m, T_m, Kp, Tp)
    return LoopDesign(Kp, Tp, num, den, np.roots(den), is_hurwitz(den))


def design_position_velocity_loop(k_m: float, T_m: float, omega_n: float, zeta: float = 1.0):
    """``T_V = T_m`` (cancel the motor pole), ``K_V = 2 zeta w_n / k_m``,
    ``K_P = w_n / (2 zeta)``.  Returns ``(K_P, K_V, T_V)``."""
    return omega_n / (2 * zeta), 2 * zeta * omega_n / k_m, T_m


@dataclass
class PositionFeedbackController:
    """Discrete PI on position error, ``u = K_p (e + (1/T_p) ... )``.

    Implements ``C(s) = K_p (1 + s T_p) / s = K_p T_p + K_p / s``:
    ``u = K_p T_p e + K_p int(e)``; ``e = theta_ref - theta`` (motor side).
    """

    K_p: float
    T_p: float
    u_max: float = np.inf
    _int: float = field(default=0.0, repr=False)

    def __call__(self, theta_ref: float, theta: float, dt: float) -> float:
        e = theta_ref - theta
        self._int += e * dt
        return float(np.clip(self.K_p * self.T_p * e + self.K_p * self._int, -self.u_max, self.u_max))


@dataclass
class PositionVelocityController:
    """P position loop -> PI velocity loop (seed §6.2, "PI control" with
    ``K_c = K_V, T_c = T_V``): ``w_ref = K_P (theta_ref - theta)``,
    ``u = K_V T_V e_w + K_V int(e_w)``."""

    K_P: float
    K_V: float
    T_V: float
    u_max: float = np.inf
    _int: float = field(default=0.0, repr=False)

    def __call__(self, theta_ref: float, theta: float, omega: float, dt: float) -> float:
        ew = self.K_P * (theta_ref - theta) - omega
        self._int += ew * dt
        return float(np.clip(self.K_V * (self.T_V * ew + self._int), -self.u_max, self.u_max))
