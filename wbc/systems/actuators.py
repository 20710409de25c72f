"""DC-motor actuator model and decentralized joint control.

Theory: docs/theory.md §10.1 (actuator model) and docs/theory.md §10.2 (decentralized joint control).

Model (motor side, gear ``q_m = K_r q``, ``tau = K_r tau_m``)::

    electrical:  v_a = R_a i_a + L_a di_a/dt + k_v w_m,     v_a = G_v v_c
    mechanical:  I w_m_dot = k_t i_a - F_m w_m - tau_load / K_r
    I = I_m + I_load / K_r^2    (motor-side inertia; the motor seen from the
                                 joint is K_r^2 I_m, :meth:`DCMotor.reflected_inertia`)

Transfer function voltage -> motor angle (``L_a = 0``, docs/theory.md §10.2)::

    M(s) = k_m / (s (1 + T_m s)),  k_m = k_t / (R_a F_m + k_t k_v),
                                    T_m = R_a I / (R_a F_m + k_t k_v)

which reduces to the textbook ``k_m = 1/k_v``, ``T_m = R_a I / (k_t k_v)`` for
``F_m = 0``.  With ``L_a > 0`` the electrical pole is kept (second order in
velocity).  Polynomials are numpy order (highest power first).

Modes
-----
* ``"voltage"`` (velocity generator, docs/theory.md §10.1): input ``v_c``; steady no-load
  speed ``w_m = G_v v_c / k_v`` (``F_m = 0``).
* ``"current"`` (torque generator, docs/theory.md §10.1 / §6.1): ideal current loop
  ``i_a = G_i v_c``, motor torque ``tau_m = k_t G_i v_c`` independent of speed.

Decentralized control (docs/theory.md §10.2, position feedback): ``C(s) = K_p (1 + s T_p) / s``
on the position error, forward path ``G(s) = k_m K_p (1 + s T_p) / (s^2 (1 + s T_m))``,
closed loop denominator ``T_m s^3 + s^2 + k_m K_p T_p s + k_m K_p``.  Routh:
stable iff ``T_p > T_m`` (for ``k_m K_p > 0``) -- the textbook design rule.

Robot plants (:class:`JointMotors`, :class:`DecentralizedPositionControl`)
--------------------------------------------------------------------------
:class:`JointMotors` is a bank of :class:`DCMotor` (one per actuated joint) for the motor hook of
:class:`wbc.plants.mujoco_plant.MujocoPlant` (``MujocoPlant(robot, motor=JointMotors(...))``):
``torque(cmd, qdot, dt)`` turns the command into the joint torque ``K_r (k_t i_a - F_m K_r qdot)``.
``mode="voltage"`` takes armature voltages, ``mode="torque"`` desired joint torques (current loop).
The reflected rotor inertia ``K_r^2 I_m`` cannot be added through a torque hook; it is a joint
armature instead: :meth:`JointMotors.apply_armature` writes it into ``robot.model.armature``
*before* the plant is built (the plant copies ``model.armature`` into MuJoCo's joint armature, and
Pinocchio's ``crba`` adds it to ``M``, so the controller's model sees the same inertia).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import factorial

import numpy as np

from ..errors import InputError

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
    "JointMotors",
    "DecentralizedPositionControl",
]


class UnstableDesignError(InputError):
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
            raise InputError("mode must be 'voltage' or 'current'")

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
        """``theta_m(s) / v_a(s)``; the textbook ``M(s) = k_m / (s (1 + T_m s))`` for ``L_a = 0``."""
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
        raise InputError("transfer function must be strictly proper once the step is added")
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
    """Closed loop ``theta / theta_ref`` of docs/theory.md §10.2 (unit feedback)::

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
    """docs/theory.md §10.2 design: choose ``T_p > T_m`` and ``K_p``.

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
        raise InputError("k_m and T_m must be positive")
    if T_p is not None or K_p is not None:
        if T_p is None or K_p is None:
            raise InputError("give both T_p and K_p, or a bandwidth")
        num, den = position_feedback_closed_loop(k_m, T_m, K_p, T_p)
        poles = np.roots(den)
        if T_p <= T_m or K_p <= 0:
            raise UnstableDesignError(
                f"T_p = {T_p:.4g} <= T_m = {T_m:.4g} (or K_p <= 0): Routh condition "
                f"k_m K_p T_p > k_m K_p T_m violated, closed-loop poles {poles}")
        return LoopDesign(K_p, T_p, num, den, poles, is_hurwitz(den))
    if bandwidth is None:
        raise InputError("give a bandwidth or (T_p, K_p)")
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
    """P position loop -> PI velocity loop (docs/theory.md §10.2, "PI control" with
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


# --------------------------------------------------------------------------
# motor bank for the MuJoCo plant hook
# --------------------------------------------------------------------------
class JointMotors:
    """One :class:`DCMotor` per actuated joint, as the ``motor`` hook of ``MujocoPlant``.

    ``torque(cmd, qdot, dt)`` is called by the plant once per physics step with the command vector
    (``na``) and the joint velocities; it integrates the armature currents over ``dt`` (``n_sub``
    sub-steps of at most ``dt_electrical``, joint speed held) and returns the joint torques::

        tau = K_r (k_t i_a - F_m K_r qdot)        (motor-side viscous friction F_m, reflected)

    Modes
    -----
    * ``"voltage"``: ``cmd`` = amplifier inputs ``v_c``; armature voltage
      ``v_a = clip(G_v v_c, +-V_max)``; ``L_a di/dt = v_a - R_a i - k_v K_r qdot`` integrated exactly
      (exponential, ZOH) for ``L_a > 0``, ``i = (v_a - k_v K_r qdot) / R_a`` for ``L_a = 0``;
      ``|i| <= i_max``.  With the joint-side inertia ``M_ii`` (including the armature) this is docs/theory.md §10.1's velocity generator, ``theta_m / v_c = k_m / (s (1 + T_m s))`` with ``I = M_ii / K_r^2``.
    * ``"torque"``: ``cmd`` = desired joint torques; current reference
      ``i_ref = cmd / (K_r k_t)`` (plus ``F_m K_r qdot / k_t`` if ``friction_compensation``); the
      closed current loop is first order, ``di/dt = w_c (i_ref - i)`` (``current_bandwidth`` w_c,
      rad/s), saturated by the current limit ``i_max`` and the voltage the driver can apply:
      ``L_a di/dt = v_a - R_a i - k_v K_r qdot`` with ``|v_a| <= V_max`` (``L_a > 0``) or
      ``|R_a i + k_v K_r qdot| <= V_max`` (``L_a = 0``).  ``w_c -> inf``, no limits, no friction:
      the ideal torque plant.

    ``motors``: one :class:`DCMotor` (copied for every joint, ``n`` needed) or a list; only the
    parameters are used (``k_t, k_v, R_a, K_r, I_m, F_m, L_a, G_v``), not the motor's own state or
    ``mode``.  ``V_max`` / ``i_max``: scalars or per-joint arrays (default unlimited).
    ``current`` (A), ``voltage`` (V, last applied) are per-joint state after each call;
    ``voltage_saturations`` / ``current_saturations`` count (call, joint) saturations.
    """

    def __init__(self, motors, n: int | None = None, *, mode: str = "voltage", V_max=np.inf,
                 i_max=np.inf, current_bandwidth: float = 2000.0, dt_electrical: float = 5e-5,
                 friction_compensation: bool = False):
        if mode not in ("voltage", "torque"):
            raise InputError("JointMotors mode must be 'voltage' or 'torque'")
        if isinstance(motors, DCMotor):
            if n is None:
                raise InputError("give n (number of joints) with a single DCMotor")
            motors = [motors] * int(n)
        motors = list(motors)
        if not motors or not all(isinstance(m, DCMotor) for m in motors):
            raise InputError("motors must be a DCMotor or a non-empty list of DCMotor")
        if n is not None and len(motors) != n:
            raise InputError(f"{len(motors)} motors for n = {n} joints")
        self.motors = motors
        self.n = len(motors)
        self.mode = mode
        a = lambda name: np.array([float(getattr(m, name)) for m in motors])  # noqa: E731
        self.k_t, self.k_v, self.R_a, self.K_r = a("k_t"), a("k_v"), a("R_a"), a("K_r")
        self.I_m, self.F_m, self.L_a, self.G_v = a("I_m"), a("F_m"), a("L_a"), a("G_v")
        if np.any(self.k_t <= 0) or np.any(self.R_a <= 0) or np.any(self.K_r <= 0) or np.any(self.L_a < 0):
            raise InputError("k_t, R_a, K_r must be positive and L_a >= 0")
        self.V_max = np.broadcast_to(np.asarray(V_max, float), (self.n,)).copy()
        self.i_max = np.broadcast_to(np.asarray(i_max, float), (self.n,)).copy()
        if np.any(self.V_max <= 0) or np.any(self.i_max <= 0):
            raise InputError("V_max and i_max must be positive")
        self.current_bandwidth = float(current_bandwidth)
        if not self.current_bandwidth > 0:
            raise InputError("current_bandwidth must be positive")
        self.dt_electrical = float(dt_electrical)
        self.friction_compensation = bool(friction_compensation)
        self.reset()

    # ---------------- parameters
    @property
    def reflected_inertia(self) -> np.ndarray:
        """``K_r^2 I_m`` per joint (kg m^2, joint side)."""
        return self.K_r**2 * self.I_m

    @property
    def stall_torque_per_volt(self) -> np.ndarray:
        """Joint torque per armature volt at zero speed, ``K_r k_t / R_a``."""
        return self.K_r * self.k_t / self.R_a

    def joint_damping(self) -> np.ndarray:
        """Joint-side viscous damping in voltage mode, ``K_r^2 (F_m + k_t k_v / R_a)``."""
        return self.K_r**2 * (self.F_m + self.k_t * self.k_v / self.R_a)

    def k_m_T_m(self, joint_inertia) -> tuple[np.ndarray, np.ndarray]:
        """docs/theory.md §10.2's ``(k_m, T_m)`` per joint for joint-side inertias ``joint_inertia`` (the
        diagonal of ``M``, armature included): ``I = M_ii / K_r^2``."""
        I = np.asarray(joint_inertia, float) / self.K_r**2
        den = self.R_a * self.F_m + self.k_t * self.k_v
        return self.k_t / den, self.R_a * I / den

    def apply_armature(self, robot, add: bool = False) -> np.ndarray:
        """Write ``K_r^2 I_m`` into ``robot.model.armature`` for the actuated dofs (``add=True``
        adds to what is there); returns the previous armature (to restore).  Call it before
        building ``MujocoPlant``: the plant copies ``model.armature`` into MuJoCo's joints, and
        Pinocchio's ``crba`` (``robot.M``) includes it from then on."""
        arm = robot.model.armature
        old = np.array(arm, float).copy()
        nb = robot.nb
        if robot.na != self.n:
            raise InputError(f"robot has {robot.na} actuated joints, JointMotors has {self.n}")
        new = old.copy()
        new[nb:nb + self.n] = (old[nb:nb + self.n] if add else 0.0) + self.reflected_inertia
        robot.model.armature = new
        return old

    def reset(self) -> None:
        self.current = np.zeros(self.n)
        self.voltage = np.zeros(self.n)
        self.voltage_saturations = 0
        self.current_saturations = 0

    # ---------------- plant hook
    def torque(self, cmd, qdot, dt) -> np.ndarray:
        cmd = np.asarray(cmd, float)
        qdot = np.asarray(qdot, float)
        if cmd.shape != (self.n,) or qdot.shape != (self.n,):
            raise InputError(f"JointMotors: cmd and qdot must have {self.n} entries")
        dt = float(dt)
        n_sub = max(1, int(np.ceil(dt / self.dt_electrical - 1e-9)))
        h = dt / n_sub
        wm = self.K_r * qdot
        emf = self.k_v * wm
        i = self.current
        induct = self.L_a > 0
        if self.mode == "voltage":
            va = self.G_v * cmd
            sat = np.abs(va) > self.V_max
            self.voltage_saturations += int(sat.sum())
            va = np.clip(va, -self.V_max, self.V_max)
            i_inf = (va - emf) / self.R_a
            if induct.any():
                tau_e = np.where(induct, self.L_a / self.R_a, 1.0)
                decay = np.exp(-dt / tau_e)
                i = np.where(induct, i_inf + (i - i_inf) * decay, i_inf)
            else:
                i = i_inf
            csat = np.abs(i) > self.i_max
            self.current_saturations += int(csat.sum())
            i = np.clip(i, -self.i_max, self.i_max)
            self.voltage = va
        else:
            i_ref = cmd / (self.K_r * self.k_t)
            if self.friction_compensation:
                i_ref = i_ref + self.F_m * wm / self.k_t
            i_ref = np.clip(i_ref, -self.i_max, self.i_max)
            # fast path: the exact first-order response over dt; the voltage it needs,
            # v = R_a i + L_a w_c (i_ref - i) + emf, is linear in i(t) (monotone), so checking both
            # ends of the interval suffices.  Otherwise sub-steps with the voltage limit.
            wc = self.current_bandwidth
            i_end = i_ref + (i - i_ref) * np.exp(-wc * dt)
            v0 = self.R_a * i + self.L_a * wc * (i_ref - i) + emf
            v1 = self.R_a * i_end + self.L_a * wc * (i_ref - i_end) + emf
            if np.all(np.abs(v0) <= self.V_max) and np.all(np.abs(v1) <= self.V_max):
                self.voltage = v1
                self.current = i_end
                return self.K_r * (self.k_t * i_end - self.F_m * wm)
            a = 1.0 - np.exp(-wc * h)
            L = np.where(induct, self.L_a, 1.0)
            sat_any = np.zeros(self.n, dtype=bool)
            for _ in range(n_sub):
                i_new = i + a * (i_ref - i)
                if induct.any():
                    # voltage limit bounds di/dt = (v_a - R_a i - emf) / L_a
                    lo = i + h * (-self.V_max - self.R_a * i - emf) / L
                    hi = i + h * (self.V_max - self.R_a * i - emf) / L
                    lo = np.where(induct, lo, -np.inf)
                    hi = np.where(induct, hi, np.inf)
                else:
                    lo = hi = None
                # static voltage limit for L_a = 0: |R_a i + emf| <= V_max
                lo0 = np.where(induct, -np.inf, (-self.V_max - emf) / self.R_a)
                hi0 = np.where(induct, np.inf, (self.V_max - emf) / self.R_a)
                if lo is None:
                    lo, hi = lo0, hi0
                else:
                    lo, hi = np.maximum(lo, lo0), np.minimum(hi, hi0)
                sat_any |= (i_new < lo) | (i_new > hi)
                i_new = np.clip(i_new, lo, hi)
                self.voltage = self.R_a * i_new + emf + self.L_a * (i_new - i) / h
                i = i_new
            self.voltage_saturations += int(sat_any.sum())
        self.current = np.asarray(i, float).copy()
        return self.K_r * (self.k_t * self.current - self.F_m * wm)

    __call__ = torque


@dataclass
class DecentralizedPositionControl:
    """docs/theory.md §10.2 per joint: ``v_c = C(s) (K_r q_ref - K_r q)`` with ``C(s) = K_p (1 + s T_p) / s``
    (:class:`PositionFeedbackController` on the motor angle ``theta = K_r q``), for
    :class:`JointMotors` in voltage mode.

    ``gravity_ff`` (optional, a callable ``q -> g(q)`` joint torques) adds the voltage that holds
    the gravity torque at rest, ``R_a g / (K_r k_t G_v)`` -- a disturbance compensation; without
    it the integral action still removes the steady error but the transient sags.

    :meth:`design` builds it from per-joint inertias with :func:`design_position_loop`
    (``T_p > T_m``; a bandwidth too high for ``T_m`` raises :class:`UnstableDesignError`).
    """

    motors: JointMotors
    K_p: np.ndarray
    T_p: np.ndarray
    gravity_ff: object = None
    u_max: float = np.inf
    designs: list = field(default_factory=list)

    def __post_init__(self):
        n = self.motors.n
        self.K_p = np.broadcast_to(np.asarray(self.K_p, float), (n,)).copy()
        self.T_p = np.broadcast_to(np.asarray(self.T_p, float), (n,)).copy()
        self.reset()

    @classmethod
    def design(cls, motors: JointMotors, joint_inertia, bandwidth, damping=0.7, gravity_ff=None,
               **kw) -> "DecentralizedPositionControl":
        km, Tm = motors.k_m_T_m(joint_inertia)
        bw = np.broadcast_to(np.asarray(bandwidth, float), (motors.n,))
        z = np.broadcast_to(np.asarray(damping, float), (motors.n,))
        ds = [design_position_loop(km[j], Tm[j], bandwidth=bw[j], damping=z[j]) for j in range(motors.n)]
        return cls(motors, [d.K_p for d in ds], [d.T_p for d in ds], gravity_ff=gravity_ff, designs=ds, **kw)

    def reset(self):
        self._int = np.zeros(self.motors.n)

    def closed_loop(self, j: int, joint_inertia):
        """docs/theory.md §10.2 ``W(s) = theta / theta_ref`` of joint ``j`` as ``(num, den)``."""
        km, Tm = self.motors.k_m_T_m(joint_inertia)
        return position_feedback_closed_loop(km[j], Tm[j], self.K_p[j], self.T_p[j])

    def __call__(self, q, q_ref, dt) -> np.ndarray:
        m = self.motors
        e = m.K_r * (np.asarray(q_ref, float) - np.asarray(q, float))
        self._int += e * dt
        u = self.K_p * (self.T_p * e + self._int)
        if self.gravity_ff is not None:
            u = u + m.R_a * np.asarray(self.gravity_ff(q), float) / (m.K_r * m.k_t * m.G_v)
        return np.clip(u, -self.u_max, self.u_max)
