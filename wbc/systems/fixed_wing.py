"""Fixed-wing aircraft: aerodynamics, 12-state simulator, trim and autopilot.

Theory: docs/theory.md §11.2 (fixed-wing aerodynamics, body-axis equations, steady
level coordinated turn).

Conventions
-----------
* World: NED (``N, E, D``; altitude ``h = -D``), body: FRD, rotation
  ``C_EB = Rz(psi) Ry(theta) Rx(phi)`` -- the same as
  :mod:`wbc.systems.multirotor`.
* State (12): ``x = [u, v, w, p, q, r, phi, theta, psi, N, E, D]`` with
  ``(u, v, w)`` body velocity w.r.t. ground, ``(p, q, r)`` body rates.
* Air-relative velocity ``v_r = (u, v, w) - C_EB^T W`` (``W``: wind, NED),
  ``V = |v_r|``, ``alpha = atan2(w_r, u_r)``, ``beta = asin(v_r / V)``.
* Forces as in the textbook translation equations (stability axes, lift and
  drag projected with ``alpha``)::

      X = F_T cos(eps) - D cos(alpha) + L sin(alpha)
      Y = Y_aero
      Z = F_T sin(eps) - D sin(alpha) - L cos(alpha)

  so the thrust incidence ``eps`` is measured from ``x_B`` towards ``+z_B``
  (the textbook sign).  ``F_T = throttle * thrust_max`` with ``throttle`` in [0, 1].
* Rotation: the textbook simplified Euler equations with ``I_xz = 0``.
* Controls ``(delta_a, delta_e, delta_r, throttle)`` in rad, rad, rad, [0, 1].
  Signs follow the derivatives: positive ``delta_a`` rolls right
  (``Cl_da > 0``), positive ``delta_e`` is trailing edge down, nose down
  (``Cm_de < 0``), positive ``delta_r`` yaws nose left (``Cn_dr < 0``).
* Kinematics: ``chi_dot = J_r^{-1} omega`` (docs/theory.md §11.2); evaluation with
  ``|cos(theta)| < 1e-6`` raises :class:`GimbalLockError`.

Default parameters are loosely based on the Aerosonde small UAV of
R. Beard, T. McLain, *Small Unmanned Aircraft*, Princeton 2012, App. E
(rounded, ``I_xz`` dropped, ``CY_dr = CY_p = CY_r = 0``); they are an
assumption, not a validated model.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InfeasibleError, InputError
from .multirotor import (GRAVITY, GimbalLockError, euler_rates_from_body_rates,
                         euler_zyx_from_rot, rot_x, rot_y, rot_z, rot_zyx)

__all__ = [
    "Aircraft",
    "TrimError",
    "TrimResult",
    "air_data",
    "forces_and_moments",
    "dynamics",
    "rk4_step",
    "simulate",
    "trim_level",
    "trim_turn",
    "min_speed",
    "turn_radius",
    "turn_rate",
    "TurnAutopilot",
    "fit_circle",
    "GimbalLockError",
]

IDX = dict(u=0, v=1, w=2, p=3, q=4, r=5, phi=6, theta=7, psi=8, N=9, E=10, D=11)


class TrimError(InfeasibleError):
    """Trim did not converge or needs controls / alpha outside their limits."""


@dataclass
class Aircraft:
    mass: float = 13.5
    Ixx: float = 0.8244
    Iyy: float = 1.135
    Izz: float = 1.759
    S: float = 0.55            # wing area, m^2
    b: float = 2.9             # span, m
    c: float = 0.19            # mean chord, m
    rho: float = 1.2682
    g: float = GRAVITY
    # lift / drag / side force
    CL0: float = 0.23
    CL_alpha: float = 5.61
    CL_q: float = 7.95
    CL_de: float = 0.13
    CL_max: float = 1.4
    alpha_stall: float = np.radians(15.0)
    CD0: float = 0.03
    k: float = 0.023           # induced drag, CD = CD0 + k CL^2  (k = 1/(pi e AR))
    CY_beta: float = -0.98
    CY_p: float = 0.0
    CY_r: float = 0.0
    CY_dr: float = 0.0
    # roll
    Cl_beta: float = -0.12
    Cl_p: float = -0.26
    Cl_r: float = 0.14
    Cl_da: float = 0.17
    Cl_dr: float = 0.0024
    # pitch
    Cm0: float = -0.02338
    Cm_alpha: float = -0.38
    Cm_q: float = -3.6
    Cm_de: float = -0.5
    # yaw
    Cn_beta: float = 0.073
    Cn_p: float = -0.069
    Cn_r: float = -0.095
    Cn_da: float = -0.011
    Cn_dr: float = -0.069
    # propulsion
    thrust_max: float = 60.0
    eps: float = 0.0           # thrust incidence (rad), positive towards +z_B
    delta_max: float = np.radians(30.0)

    @property
    def weight(self) -> float:
        return self.mass * self.g

    def stall_speed(self, phi: float = 0.0) -> float:
        """``V_min = sqrt(2 m g / (rho S CL_max cos(phi)))``."""
        return min_speed(phi, self)


def air_data(state, wind=(0.0, 0.0, 0.0)):
    """``(V, alpha, beta, v_r)`` from the state and the NED wind."""
    x = np.asarray(state, float)
    R = rot_zyx(x[6], x[7], x[8])
    vr = x[0:3] - R.T @ np.asarray(wind, float)
    V = float(np.linalg.norm(vr))
    if V < 1e-6:
        raise InputError("airspeed ~ 0: aerodynamic angles undefined")
    alpha = float(np.arctan2(vr[2], vr[0]))
    beta = float(np.arcsin(np.clip(vr[1] / V, -1.0, 1.0)))
    return V, alpha, beta, vr


def _aero(ac: Aircraft, V, alpha, beta, pqr, controls):
    da, de, dr, dt = controls
    p, q, r = pqr
    qbar = 0.5 * ac.rho * V * V
    ph, qh, rh = p * ac.b / (2 * V), q * ac.c / (2 * V), r * ac.b / (2 * V)
    CL = ac.CL0 + ac.CL_alpha * alpha + ac.CL_q * qh + ac.CL_de * de
    CD = ac.CD0 + ac.k * CL * CL
    CY = ac.CY_beta * beta + ac.CY_p * ph + ac.CY_r * rh + ac.CY_dr * dr
    Cl = ac.Cl_beta * beta + ac.Cl_p * ph + ac.Cl_r * rh + ac.Cl_da * da + ac.Cl_dr * dr
    Cm = ac.Cm0 + ac.Cm_alpha * alpha + ac.Cm_q * qh + ac.Cm_de * de
    Cn = ac.Cn_beta * beta + ac.Cn_p * ph + ac.Cn_r * rh + ac.Cn_da * da + ac.Cn_dr * dr
    L = qbar * ac.S * CL
    D = qbar * ac.S * CD
    Y = qbar * ac.S * CY
    M = qbar * ac.S * np.array([ac.b * Cl, ac.c * Cm, ac.b * Cn])
    FT = np.clip(dt, 0.0, 1.0) * ac.thrust_max
    return L, D, Y, FT, M


def forces_and_moments(state, controls, wind=(0.0, 0.0, 0.0), ac: Aircraft | None = None) -> dict:
    """Aerodynamic + thrust forces (body, N, gravity excluded) and moments.

    Returns a dict with ``F`` (3,), ``M`` (3,) = (L_m, M_m, N_m), and the
    scalars ``L, D, Y, T, V, alpha, beta``.
    """
    ac = ac or Aircraft()
    x = np.asarray(state, float)
    V, alpha, beta, _ = air_data(x, wind)
    L, D, Y, FT, M = _aero(ac, V, alpha, beta, x[3:6], controls)
    ca, sa = np.cos(alpha), np.sin(alpha)
    F = np.array([FT * np.cos(ac.eps) - D * ca + L * sa, Y, FT * np.sin(ac.eps) - D * sa - L * ca])
    return dict(F=F, M=M, L=L, D=D, Y=Y, T=FT, V=V, alpha=alpha, beta=beta)


def dynamics(state, controls, wind=(0.0, 0.0, 0.0), ac: Aircraft | None = None) -> np.ndarray:
    """12-state derivative (docs/theory.md §11.2 translation/rotation/kinematics)."""
    ac = ac or Aircraft()
    x = np.asarray(state, float)
    u, v, w, p, q, r, phi, theta, psi = x[:9]
    fm = forces_and_moments(x, controls, wind, ac)
    F, M = fm["F"], fm["M"]
    g, m = ac.g, ac.mass
    ct, st, cf, sf = np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    udot = r * v - q * w + F[0] / m - g * st
    vdot = p * w - r * u + F[1] / m + g * sf * ct
    wdot = q * u - p * v + F[2] / m + g * cf * ct
    pdot = (M[0] - q * r * (ac.Izz - ac.Iyy)) / ac.Ixx
    qdot = (M[1] - p * r * (ac.Ixx - ac.Izz)) / ac.Iyy
    rdot = (M[2] - p * q * (ac.Iyy - ac.Ixx)) / ac.Izz
    eul_dot = euler_rates_from_body_rates(phi, theta, (p, q, r))
    pos_dot = rot_zyx(phi, theta, psi) @ np.array([u, v, w]) + np.asarray(wind, float)
    return np.concatenate([[udot, vdot, wdot, pdot, qdot, rdot], eul_dot, pos_dot])


def rk4_step(state, controls, dt, wind=(0.0, 0.0, 0.0), ac: Aircraft | None = None) -> np.ndarray:
    ac = ac or Aircraft()
    f = lambda s: dynamics(s, controls, wind, ac)  # noqa: E731
    k1 = f(state)
    k2 = f(state + 0.5 * dt * k1)
    k3 = f(state + 0.5 * dt * k2)
    k4 = f(state + dt * k3)
    return np.asarray(state, float) + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def simulate(x0, controller, T, dt=0.01, wind=(0.0, 0.0, 0.0), ac: Aircraft | None = None):
    """Integrate with RK4; ``controller(t, x) -> controls`` (ZOH).  Returns ``(t, X, Uc)``."""
    ac = ac or Aircraft()
    n = int(round(T / dt))
    X = np.empty((n + 1, 12))
    Uc = np.empty((n, 4))
    X[0] = x0
    for k in range(n):
        Uc[k] = controller(k * dt, X[k])
        X[k + 1] = rk4_step(X[k], Uc[k], dt, wind, ac)
    return np.arange(n + 1) * dt, X, Uc


# --------------------------------------------------------------------------
# closed-form turn relations (docs/theory.md §11.2)
# --------------------------------------------------------------------------
def min_speed(phi: float = 0.0, ac: Aircraft | None = None) -> float:
    """``V_min(phi) = V_min0 sqrt(1 / cos(phi))``, ``V_min0 = sqrt(2 m g / (rho S CL_max))``."""
    ac = ac or Aircraft()
    c = np.cos(phi)
    if c <= 0:
        raise InputError("bank angle must satisfy |phi| < 90 deg")
    V0 = np.sqrt(2 * ac.mass * ac.g / (ac.rho * ac.S * ac.CL_max))
    return float(V0 * np.sqrt(1.0 / c))


def turn_radius(V, phi, g=GRAVITY) -> float:
    """``R = V^2 / (g tan(phi))``."""
    return float(V * V / (g * np.tan(phi)))


def turn_rate(V, phi, g=GRAVITY) -> float:
    """``psi_dot = V / R = g tan(phi) / V``."""
    return float(g * np.tan(phi) / V)


# --------------------------------------------------------------------------
# trim
# --------------------------------------------------------------------------
@dataclass
class TrimResult:
    state: np.ndarray          # 12-state at the trim (N = E = D = 0, track angle 0; Euler psi != 0 when alpha, phi != 0)
    controls: np.ndarray       # (delta_a, delta_e, delta_r, throttle)
    V: float
    bank: float                # wind-axis bank angle mu (= phi of the textbook form)
    alpha: float
    beta: float
    turn_rate: float
    residual: np.ndarray       # [u,v,w,p,q,r]_dot and Y/(m g) at the solution
    lift: float
    thrust: float
    side_force: float

    @property
    def phi(self) -> float:
        """Tait-Bryan roll angle of the trim (``tan phi = tan mu / cos alpha`` for beta = 0)."""
        return float(self.state[6])

    @property
    def theta(self) -> float:
        return float(self.state[7])


def _turn_state(V, mu, alpha, beta, Omega):
    """Level (gamma = 0) turn at track angle chi = 0: body orientation and rates.

    ``C_EB = C_EW C_WB`` with ``C_EW = Rx(mu)`` (wind-axis bank, heading 0,
    flight path 0) and body->wind ``C_WB = Rz(-beta) Ry(alpha)``; ``omega_B =
    C_EB^T (0, 0, Omega)``.
    """
    C_EB = rot_x(mu) @ rot_z(-beta) @ rot_y(alpha)
    vB = V * np.array([np.cos(alpha) * np.cos(beta), np.sin(beta), np.sin(alpha) * np.cos(beta)])
    wB = C_EB.T @ np.array([0.0, 0.0, Omega])
    eul = euler_zyx_from_rot(C_EB)
    return np.concatenate([vB, wB, eul, np.zeros(3)])


def trim_turn(V: float, phi: float, ac: Aircraft | None = None, tol: float = 1e-10,
              max_iter: int = 60) -> TrimResult:
    """Steady, level, coordinated turn (docs/theory.md §11.2).

    ``phi`` is the bank angle of the textbook turn diagram, i.e. the roll of
    the wind axes about the velocity vector.  Coordination (``Y = 0``) and
    level flight give ``psi_dot = g tan(phi) / V``, ``R = V^2 / (g tan phi)``
    and ``L + F_T sin(alpha - eps) = m g / cos(phi)`` (``L = m g / cos phi``
    when thrust is neglected, as in the textbook form).

    Unknowns ``(alpha, beta, delta_a, delta_e, delta_r, throttle)`` are
    solved by damped Gauss-Newton (Levenberg-Marquardt, finite-difference
    Jacobian, numpy only) on the residuals ``[u,v,w,p,q,r]_dot = 0`` and
    ``Y / (m g) = 0``.  Raises :class:`TrimError` on non-convergence, stall
    (alpha > alpha_stall), throttle outside [0, 1] or surfaces beyond
    ``delta_max``.  ``trim_level(V) = trim_turn(V, 0)``.
    """
    ac = ac or Aircraft()
    if not abs(phi) < np.radians(80):
        raise TrimError("bank angle must be below 80 deg")
    Omega = ac.g * np.tan(phi) / V
    qbar = 0.5 * ac.rho * V * V
    CL_req = ac.mass * ac.g / (np.cos(phi) * qbar * ac.S)
    a0 = (CL_req - ac.CL0) / ac.CL_alpha
    D0 = qbar * ac.S * (ac.CD0 + ac.k * CL_req**2)
    z = np.array([a0, 0.0, 0.0, -(ac.Cm0 + ac.Cm_alpha * a0) / ac.Cm_de, 0.0, D0 / ac.thrust_max])
    scale = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])

    def res(z):
        alpha, beta, da, de, dr, dt = z
        x = _turn_state(V, phi, alpha, beta, Omega)
        ctrl = (da, de, dr, dt)
        xd = dynamics(x, ctrl, ac=ac)
        fm = forces_and_moments(x, ctrl, ac=ac)
        return np.concatenate([xd[:6], [fm["Y"] / ac.weight]]) * scale

    lam = 1e-3
    r = res(z)
    cost = r @ r
    for _ in range(max_iter):
        if np.sqrt(cost) < tol:
            break
        J = np.empty((r.size, z.size))
        for j in range(z.size):
            h = 1e-7 * max(1.0, abs(z[j]))
            dz = np.zeros_like(z)
            dz[j] = h
            J[:, j] = (res(z + dz) - res(z - dz)) / (2 * h)
        A = J.T @ J
        g = J.T @ r
        improved = False
        for _ in range(20):
            step = np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), -g)
            zn = z + step
            rn = res(zn)
            cn = rn @ rn
            if cn < cost:
                z, r, cost = zn, rn, cn
                lam = max(lam / 10, 1e-12)
                improved = True
                break
            lam *= 10
        if not improved:
            break
    if not np.sqrt(cost) < max(tol, 1e-8):
        raise TrimError(f"trim did not converge: |residual| = {np.sqrt(cost):.3e}")
    alpha, beta, da, de, dr, dt = z
    if alpha > ac.alpha_stall:
        raise TrimError(f"trim alpha {np.degrees(alpha):.1f} deg beyond stall; V = {V} is below "
                        f"V_min(phi) = {min_speed(phi, ac):.2f} m/s?")
    if not 0.0 <= dt <= 1.0:
        raise TrimError(f"trim needs throttle {dt:.3f} outside [0, 1]")
    if max(abs(da), abs(de), abs(dr)) > ac.delta_max:
        raise TrimError(f"trim surfaces {np.degrees([da, de, dr])} deg beyond delta_max")
    x = _turn_state(V, phi, alpha, beta, Omega)
    fm = forces_and_moments(x, (da, de, dr, dt), ac=ac)
    return TrimResult(state=x, controls=np.array([da, de, dr, dt]), V=float(V), bank=float(phi),
                      alpha=float(alpha), beta=float(beta), turn_rate=float(Omega),
                      residual=r / scale, lift=float(fm["L"]), thrust=float(fm["T"]),
                      side_force=float(fm["Y"]))


def trim_level(V: float, ac: Aircraft | None = None, **kw) -> TrimResult:
    """Steady straight level flight at airspeed ``V`` (``trim_turn(V, 0)``)."""
    return trim_turn(V, 0.0, ac, **kw)


# --------------------------------------------------------------------------
# autopilot
# --------------------------------------------------------------------------
def fit_circle(xy: np.ndarray):
    """Algebraic (Kasa) least-squares circle fit; returns ``(center (2,), radius)``."""
    xy = np.asarray(xy, float)
    A = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
    rhs = (xy**2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    c = sol[:2]
    return c, float(np.sqrt(sol[2] + c @ c))


@dataclass
class TurnAutopilot:
    """Bank / altitude / airspeed / coordination autopilot around a trim.

    * aileron, bank hold: ``dCl = k_phi (phi_c - phi) - k_p (p - p_ref)``
    * elevator, altitude -> pitch: ``theta_c = theta_ref + k_h (h_c - h) - k_hd h_dot``,
      ``dCm = k_theta (theta_c - theta) - k_q (q - q_ref)``
    * throttle, airspeed PI: ``dt = dt_ref + k_V (V_c - V) + k_Vi int(V_c - V)``
    * rudder, coordination: ``dCn = k_beta beta - k_r (r - r_ref)``

    The coefficient demands are converted to surface deflections through the
    control derivatives (``delta = delta_ref + dC / C_delta``), so the signs
    hold for any sign convention of the surfaces.  Feed-forward (``*_ref``)
    comes from :func:`trim_turn` for the commanded bank.
    """

    ac: Aircraft = field(default_factory=Aircraft)
    V_c: float = 25.0
    bank_c: float = 0.0
    h_c: float = 0.0
    k_phi: float = 0.6
    k_p: float = 0.25
    k_theta: float = 0.8
    k_q: float = 0.35
    k_h: float = 0.02
    k_hd: float = 0.04
    k_V: float = 0.08
    k_Vi: float = 0.02
    k_beta: float = 0.3
    k_r: float = 0.1
    max_dtheta: float = np.radians(10.0)

    def __post_init__(self):
        self._int_V = 0.0
        self._t_last = None
        self.set_turn(self.V_c, self.bank_c, self.h_c)

    def set_turn(self, V_c: float, bank_c: float, h_c: float | None = None):
        """Command airspeed, wind-axis bank (the textbook phi) and altitude."""
        self.V_c, self.bank_c = float(V_c), float(bank_c)
        if h_c is not None:
            self.h_c = float(h_c)
        self.trim = trim_turn(self.V_c, self.bank_c, self.ac)

    def __call__(self, t: float, x: np.ndarray, wind=(0.0, 0.0, 0.0)) -> np.ndarray:
        ac, tr = self.ac, self.trim
        V, alpha, beta, _ = air_data(x, wind)
        dtt = 0.0 if self._t_last is None else t - self._t_last
        self._t_last = t
        phi, theta = x[6], x[7]
        p, q, r = x[3:6]
        p_ref, q_ref, r_ref = tr.state[3:6]
        h = -x[11]
        hdot = -(rot_zyx(*x[6:9]) @ x[0:3])[2]
        theta_c = tr.theta + np.clip(self.k_h * (self.h_c - h) - self.k_hd * hdot,
                                     -self.max_dtheta, self.max_dtheta)
        dCl = self.k_phi * (tr.phi - phi) - self.k_p * (p - p_ref)
        dCm = self.k_theta * (theta_c - theta) - self.k_q * (q - q_ref)
        dCn = self.k_beta * beta - self.k_r * (r - r_ref)
        eV = self.V_c - V
        self._int_V = float(np.clip(self._int_V + eV * dtt, -50.0, 50.0))
        da0, de0, dr0, dt0 = tr.controls
        dm = ac.delta_max
        return np.array([
            np.clip(da0 + dCl / ac.Cl_da, -dm, dm),
            np.clip(de0 + dCm / ac.Cm_de, -dm, dm),
            np.clip(dr0 + dCn / ac.Cn_dr, -dm, dm),
            np.clip(dt0 + self.k_V * eV + self.k_Vi * self._int_V, 0.0, 1.0),
        ])
