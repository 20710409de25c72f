"""Multirotor (quadrotor) model, control allocation, simulator and controllers.

Theory: docs/theory.md §11.1 (Rotorcraft).

Conventions (read this first)
-----------------------------
* World frame ``E``: **NED** (x north, y east, z *down*).  Gravity is
  ``+g`` along ``E z`` exactly as usually printed (``B F_G = C_EB^T [0, 0, m g]``).
  Altitude is ``h = -z``.
* Body frame ``B``: **FRD** (x forward, y right, z *down*), origin at the CoM.
  Rotor thrust acts along ``-z_B`` (``B F_aero = sum [0, 0, -T_i]``).
* Rotation: Tait-Bryan ZYX, ``C_EB = Rz(psi) Ry(theta) Rx(phi)`` (docs/theory.md §11.1).
  Quaternions are stored scalar-first ``(w, x, y, z)`` and represent ``C_EB``.
* Rotor numbering of the default "+" quad (docs/theory.md §11.1, moment vector
  ``B M_T = [l (T4 - T2), l (T1 - T3), 0]``):
  rotor 1 front (+x_B), rotor 2 right (+y_B), rotor 3 rear (-x_B),
  rotor 4 left (-y_B).  In code rotors are 0-indexed (rotor 1 is index 0).
* Spin direction ``spin[i] = +1`` means the rotor angular velocity points
  along ``+z_B`` (clockwise seen from above, since z_B points down); its drag
  reaction torque on the body is ``-spin[i] * d * w_i^2`` about ``z_B``.
  The default quad uses ``spin = (+1, -1, +1, -1)`` which reproduces the
  textbook ``U4 = d (-w1^2 + w2^2 - w3^2 + w4^2)``.
* Virtual inputs ``U = [U1, U2, U3, U4]``: ``U1`` total thrust (N, along
  ``-z_B``), ``U2, U3, U4`` body moments about ``x_B, y_B, z_B`` (N m).

Corrections to commonly printed formulas
----------------------
* ``J_r`` (docs/theory.md §11.1): the (3,3) entry is printed as ``sin(phi) cos(theta)``;
  deriving ``B omega = (phi_dot, 0, 0) + Rx(phi)^T (0, theta_dot, 0)
  + (Ry(theta) Rx(phi))^T (0, 0, psi_dot)`` gives ``cos(phi) cos(theta)``.
  Some texts also swap the labels "roll" and "yaw" in the rate sum.
* ``U3`` (docs/theory.md §11.1): printed as ``l b (w3^2 - w1^2)``, which contradicts the
  moment vector ``l (T1 - T3)`` for the pitch axis.  With rotor 1
  at the front and z_B down, ``r_1 x (0, 0, -T_1) = (0, l T_1, 0)``, so the
  consistent value is ``U3 = l b (w1^2 - w3^2)``, which we use.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..spatial.rotations import (Cx, Cy, Cz, SingularityError, body_rates_Jr, body_rates_Jr_inv, matrix_to_quat,
                                 matrix_to_rpy, quat_normalize, quat_to_matrix, rpy_to_matrix)

GRAVITY = 9.81
GIMBAL_EPS = 1e-6

__all__ = [
    "GRAVITY",
    "GimbalLockError",
    "InfeasibleAllocationError",
    "rot_x",
    "rot_y",
    "rot_z",
    "rot_zyx",
    "euler_zyx_from_rot",
    "quat_to_rot",
    "rot_to_quat",
    "quat_from_euler",
    "euler_rates_matrix",
    "euler_rates_from_body_rates",
    "Multirotor",
    "AttitudePD",
    "AltitudePD",
    "PositionController",
    "hover_power",
    "rotor_disk_area",
    "figure_of_merit",
]


class GimbalLockError(SingularityError):
    """Raised when the Tait-Bryan rate map is evaluated at |cos(theta)| < 1e-6."""


class InfeasibleAllocationError(InputError):
    """Raised when a virtual-input demand needs rotor speeds outside [0, w_max]."""


# --------------------------------------------------------------------------
# rotations: the maths is wbc.spatial.rotations'; here the names of this module's convention
# (``C_EB = Rz(psi) Ry(theta) Rx(phi)``, quaternions (w, x, y, z)) and its gimbal-lock policy
# (raise at |cos(theta)| < GIMBAL_EPS rather than pick one of the equivalent angle sets)
# --------------------------------------------------------------------------
rot_x, rot_y, rot_z = Cx, Cy, Cz


def _check_gimbal(cos_theta: float, theta: float) -> None:
    if abs(cos_theta) < GIMBAL_EPS:
        raise GimbalLockError(
            f"gimbal lock: |cos(theta)| = {abs(cos_theta):.3e} < {GIMBAL_EPS:g} at theta = "
            f"{np.degrees(theta):.4f} deg; Tait-Bryan roll and yaw are not separable, Euler rates undefined"
        )


def rot_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """``C_EB = Rz(psi) Ry(theta) Rx(phi)`` (:func:`wbc.spatial.rotations.rpy_to_matrix`)."""
    return rpy_to_matrix((phi, theta, psi))


def euler_zyx_from_rot(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rot_zyx`: ``(phi, theta, psi)`` (:func:`wbc.spatial.rotations.matrix_to_rpy`).

    Raises :class:`GimbalLockError` when ``|cos(theta)| < 1e-6``."""
    R = np.asarray(R, dtype=float)
    _check_gimbal(float(np.hypot(R[2, 1], R[2, 2])), float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))))
    return matrix_to_rpy(R)


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion ``(w, x, y, z)``, normalised first."""
    return quat_to_matrix(quat_normalize(q))


def rot_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix
    (:func:`wbc.spatial.rotations.matrix_to_quat`)."""
    return matrix_to_quat(R)


def quat_from_euler(phi: float, theta: float, psi: float) -> np.ndarray:
    return matrix_to_quat(rot_zyx(phi, theta, psi))


def euler_rates_matrix(phi: float, theta: float) -> np.ndarray:
    """``J_r`` with ``B omega = J_r (phi_dot, theta_dot, psi_dot)``
    (:func:`wbc.spatial.rotations.body_rates_Jr`); ``det(J_r) = cos(theta)``."""
    return body_rates_Jr((phi, theta, 0.0))


def euler_rates_from_body_rates(phi: float, theta: float, omega: np.ndarray) -> np.ndarray:
    """``chi_dot = J_r^{-1} B omega`` (:func:`wbc.spatial.rotations.body_rates_Jr_inv`).

    Raises :class:`GimbalLockError` if ``|cos(theta)| < 1e-6``; never divides by a smaller cosine.
    """
    _check_gimbal(float(np.cos(theta)), float(theta))
    return body_rates_Jr_inv((phi, theta, 0.0), tol=GIMBAL_EPS) @ np.asarray(omega, dtype=float)


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


# --------------------------------------------------------------------------
# hover power
# --------------------------------------------------------------------------
def rotor_disk_area(radius: float, n_rotors: int = 1) -> float:
    """Total actuator-disk area ``n pi R^2``."""
    return float(n_rotors * np.pi * radius**2)


def hover_power(m: float, rho: float, A: float, g: float = GRAVITY) -> float:
    """Ideal (momentum-theory) hover power ``P = (m g)^{3/2} / sqrt(2 rho A)``.

    ``A`` is the *total* disk area of all rotors (equal thrust sharing among
    n rotors of area A/n gives the same value), docs/theory.md §11.1.
    """
    if m <= 0 or rho <= 0 or A <= 0:
        raise InputError("hover_power needs m > 0, rho > 0, A > 0")
    return float((m * g) ** 1.5 / np.sqrt(2.0 * rho * A))


def figure_of_merit(ideal: float, actual: float) -> float:
    """``FM = ideal power / actual power`` (docs/theory.md §11.1).  Must be in (0, 1].

    Raises ``ValueError`` for non-positive powers or ``actual < ideal``
    (a propeller cannot beat momentum theory).
    """
    if ideal <= 0 or actual <= 0:
        raise InputError("powers must be positive")
    fm = ideal / actual
    if fm > 1.0 + 1e-12:
        raise InputError(f"actual power {actual} below ideal {ideal}: FM = {fm:.3f} > 1 is unphysical")
    return float(fm)


# --------------------------------------------------------------------------
# model
# --------------------------------------------------------------------------
# Assumed default propulsion data (documented assumptions, not in the URDFs):
#  hector: "+" quad, l = 0.215 m (hector_quadrotor arm length), thrust
#          coefficient b = 1.5e-5 N s^2 (order of the hector_quadrotor_propulsion
#          CT0 coefficient), drag coefficient d = 2.5e-7 N m s^2 (d/b ~ 0.017 m),
#          w_max = 800 rad/s  (hover at ~490 rad/s).
#  iris:   rotor positions read from the URDF frames ``iris__rotor_{0..3}``;
#          spin directions, b = 8.54858e-6, d = 0.016 b, w_max = 1100 rad/s
#          follow the PX4 SITL gazebo iris model (rotor 0/1 CCW, 2/3 CW).
_DEFAULTS = {
    "hector": dict(arm_length=0.215, b=1.5e-5, d=2.5e-7, w_max=800.0),
    "iris": dict(arm_length=None, b=8.54858e-6, d=0.016 * 8.54858e-6, w_max=1100.0),
}

_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


@dataclass
class Multirotor:
    """Rigid multirotor with n fixed, coplanar-axis rotors (thrust along -z_B).

    Parameters
    ----------
    mass : kg.  inertia : 3x3 about the CoM in B (FRD).
    rotor_positions : (n, 3) rotor hub positions in B (FRD), m.
    spin : (n,) +1 if rotor spins about +z_B, -1 otherwise.
    b : thrust coefficient, ``T_i = b w_i^2``.  d : drag-torque coefficient,
    ``Q_i = d w_i^2``.  w_max : max rotor speed (rad/s).
    """

    mass: float
    inertia: np.ndarray
    rotor_positions: np.ndarray
    spin: np.ndarray
    b: float
    d: float
    w_max: float
    g: float = GRAVITY
    name: str = "multirotor"
    arm_length: float = field(default=float("nan"))

    def __post_init__(self):
        self.inertia = np.array(self.inertia, dtype=float).reshape(3, 3)
        self.rotor_positions = np.array(self.rotor_positions, dtype=float).reshape(-1, 3)
        self.spin = np.array(self.spin, dtype=float).reshape(-1)
        if self.spin.shape[0] != self.rotor_positions.shape[0]:
            raise InputError("spin and rotor_positions must have the same length")
        if not np.all(np.isin(self.spin, (-1.0, 1.0))):
            raise InputError("spin entries must be +1 or -1")
        if np.isnan(self.arm_length):
            self.arm_length = float(np.mean(np.linalg.norm(self.rotor_positions[:, :2], axis=1)))
        self._A = self.allocation_matrix()
        self._Apinv = np.linalg.pinv(self._A)

    # ---------------- construction
    @property
    def n_rotors(self) -> int:
        return int(self.rotor_positions.shape[0])

    @property
    def w_sq_max(self) -> float:
        return float(self.w_max**2)

    @classmethod
    def plus_quad(cls, mass, inertia, l, b, d, w_max, name="quad+", g=GRAVITY) -> "Multirotor":
        """docs/theory.md §11.1 "+" quad: rotors 1..4 at front, right, rear, left; spin (+,-,+,-)."""
        pos = l * np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]])
        return cls(mass, inertia, pos, np.array([1.0, -1.0, 1.0, -1.0]), b, d, w_max,
                   g=g, name=name, arm_length=float(l))

    @classmethod
    def from_example_robot_data(cls, name: str = "hector", *, arm_length=None, b=None, d=None,
                                w_max=None, rotor_positions=None, spin=None) -> "Multirotor":
        """Mass and inertia from the Pinocchio model of ``example_robot_data``.

        Mass is the total model mass, inertia the root body's rotational
        inertia about its CoM (the URDF links are merged by fixed joints into
        the free-flyer body).  The URDF body frame is FLU (z up); it is
        converted to FRD with ``diag(1, -1, -1)``.

        Rotor layout comes from the arguments, else from the defaults above
        (``hector``: "+" quad with l = 0.215 m; ``iris``: rotor frames of the
        URDF).  All propulsion constants are assumptions, see ``_DEFAULTS``.
        """
        import example_robot_data as erd
        import pinocchio as pin

        key = name.lower()
        robot = erd.load(key)
        model = robot.model
        if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
            raise InputError(f"{name}: root joint is not a free flyer")
        Y = model.inertias[1]
        mass = float(pin.computeTotalMass(model))
        inertia = _FLU_TO_FRD @ np.asarray(Y.inertia) @ _FLU_TO_FRD.T
        dflt = _DEFAULTS.get(key, dict(arm_length=0.2, b=1e-5, d=1.6e-7, w_max=1000.0))
        b = dflt["b"] if b is None else b
        d = dflt["d"] if d is None else d
        w_max = dflt["w_max"] if w_max is None else w_max
        if rotor_positions is None and arm_length is None and key == "iris":
            frames = [f"iris__rotor_{i}" for i in range(4)]
            com = np.asarray(Y.lever)
            rotor_positions = np.array([
                _FLU_TO_FRD @ (np.asarray(model.frames[model.getFrameId(f)].placement.translation) - com)
                for f in frames])
            rotor_positions[:, 2] = 0.0  # vertical hub offset does not enter the allocation
            # PX4 iris: rotors 0, 1 CCW seen from above (spin about -z_B), 2, 3 CW.
            spin = np.array([-1.0, -1.0, 1.0, 1.0]) if spin is None else spin
            return cls(mass, inertia, rotor_positions, spin, b, d, w_max, name=key)
        if rotor_positions is None:
            l = dflt["arm_length"] if arm_length is None else arm_length
            if l is None:
                l = 0.2
            mr = cls.plus_quad(mass, inertia, l, b, d, w_max, name=key)
            if spin is not None:
                mr = cls(mass, inertia, mr.rotor_positions, spin, b, d, w_max, name=key, arm_length=l)
            return mr
        if spin is None:
            raise InputError("give spin directions together with rotor_positions")
        return cls(mass, inertia, rotor_positions, spin, b, d, w_max, name=key)

    # ---------------- allocation
    def allocation_matrix(self) -> np.ndarray:
        """``A`` (4 x n) with ``U = A w^2``; column i is
        ``[b, -y_i b, x_i b, -spin_i d]`` (thrust, roll, pitch, yaw moments).

        For the default "+" quad this is::

            U1 = b (w1^2 + w2^2 + w3^2 + w4^2)
            U2 = l b (w4^2 - w2^2)
            U3 = l b (w1^2 - w3^2)        (the textbook U3 sign fixed)
            U4 = d (-w1^2 + w2^2 - w3^2 + w4^2)
        """
        P = self.rotor_positions
        return np.vstack([
            np.full(self.n_rotors, self.b),
            -P[:, 1] * self.b,
            P[:, 0] * self.b,
            -self.spin * self.d,
        ])

    def mix(self, w_sq: np.ndarray) -> np.ndarray:
        """Rotor squared speeds -> virtual inputs ``[U1, U2, U3, U4]``."""
        return self._A @ np.asarray(w_sq, dtype=float)

    def allocate(self, U: np.ndarray, mode: str = "raise", weights=(1.0, 1.0, 1.0, 0.05),
                 tol: float = 1e-9) -> np.ndarray:
        """Virtual inputs ``U`` -> rotor squared speeds ``w^2`` (n,).

        ``mode="raise"``: exact inverse (pseudo-inverse for n > 4); raises
        :class:`InfeasibleAllocationError` if any ``w_i^2`` leaves
        ``[0, w_max^2]`` (relative tolerance ``tol``).
        ``mode="clip"``: saturated allocation.  For a quad, U1..U3 are met
        exactly if possible and the yaw moment is the closest feasible one
        (yaw is given up first); if U1..U3 alone are infeasible (or n != 4),
        bounded weighted least squares ``min ||W (A w^2 - U)||`` s.t.
        ``0 <= w^2 <= w_max^2`` (rows normalised, ``weights`` per row).
        """
        U = np.asarray(U, dtype=float).reshape(4)
        x = self._Apinv @ U
        hi = self.w_sq_max
        slack = tol * hi
        if np.all(x >= -slack) and np.all(x <= hi + slack):
            return np.clip(x, 0.0, hi)
        if mode == "raise":
            bad = [i for i in range(self.n_rotors) if x[i] < -slack or x[i] > hi + slack]
            raise InfeasibleAllocationError(
                f"demand U = {U} needs w^2 = {x} (rotors {bad} outside [0, {hi:.4g}]); "
                "reduce the demand or use mode='clip'"
            )
        if mode != "clip":
            raise InputError("mode must be 'raise' or 'clip'")
        if self.n_rotors == 4:
            x_q = self._yaw_last(U)
            if x_q is not None:
                return x_q
            weights = np.array([weights[0], weights[1], weights[2], 0.0])
        return self._bounded_ls(U, np.asarray(weights, dtype=float), x)

    def _yaw_last(self, U):
        """Quad: meet U1..U3 exactly, then the closest feasible yaw moment.

        With 4 rotors the set {A[:3] w^2 = U[:3]} is a line ``x_p + t n``; the
        box clips it to an interval of ``t``; yaw picks the point on it.
        Returns None if U1..U3 alone are infeasible.
        """
        A3 = self._A[:3]
        x_p = np.linalg.lstsq(A3, U[:3], rcond=None)[0]
        n = np.linalg.svd(A3)[2][-1]
        hi = self.w_sq_max
        lo_t, hi_t = -np.inf, np.inf
        for xi, ni in zip(x_p, n):
            if abs(ni) < 1e-15:
                if xi < -1e-9 * hi or xi > hi * (1 + 1e-9):
                    return None
                continue
            a, b = (0.0 - xi) / ni, (hi - xi) / ni
            lo_t, hi_t = max(lo_t, min(a, b)), min(hi_t, max(a, b))
        if lo_t > hi_t:
            return None
        a4n = self._A[3] @ n
        t = (U[3] - self._A[3] @ x_p) / a4n if abs(a4n) > 0 else 0.0
        return np.clip(x_p + np.clip(t, lo_t, hi_t) * n, 0.0, hi)

    def _bounded_ls(self, U, weights, x0):
        hi = self.w_sq_max
        # scale: z = w^2 / hi in [0, 1]; rows normalised by their magnitude
        scale_rows = 1.0 / np.maximum(np.abs(self._A).max(axis=1) * hi, 1e-300)
        W = weights * scale_rows
        M = (W[:, None] * self._A) * hi
        y = W * U
        H = M.T @ M
        gvec = M.T @ y
        Lc = np.linalg.eigvalsh(H).max()
        z = np.clip(x0 / hi, 0.0, 1.0)
        zk, t = z.copy(), 1.0
        for _ in range(3000):
            z_new = np.clip(zk - (H @ zk - gvec) / Lc, 0.0, 1.0)
            t_new = 0.5 * (1 + np.sqrt(1 + 4 * t * t))
            zk = z_new + (t - 1) / t_new * (z_new - z)
            if np.max(np.abs(z_new - z)) < 1e-12:
                z = z_new
                break
            z, t = z_new, t_new
        return z * hi

    def hover_w_sq(self) -> np.ndarray:
        """Squared rotor speeds at hover, ``A^+ [m g, 0, 0, 0]``
        (``m g / (4 b)`` each for a symmetric quad)."""
        return self.allocate(np.array([self.mass * self.g, 0.0, 0.0, 0.0]))

    # ---------------- dynamics
    # state x = [p_E (3), quat C_EB (w,x,y,z) (4), v_B (3), omega_B (3)]
    @staticmethod
    def make_state(p=(0, 0, 0), euler=(0, 0, 0), v_body=(0, 0, 0), omega=(0, 0, 0)) -> np.ndarray:
        return np.concatenate([np.asarray(p, float), quat_from_euler(*euler),
                               np.asarray(v_body, float), np.asarray(omega, float)])

    def dynamics_virtual(self, x: np.ndarray, U: np.ndarray) -> np.ndarray:
        """State derivative under virtual inputs (docs/theory.md §11.1 body dynamics)::

            m (v_dot + omega x v) = C_EB^T [0,0,m g] + [0,0,-U1]
            I omega_dot + omega x I omega = [U2, U3, U4]
        """
        q = x[3:7]
        v = x[7:10]
        w = x[10:13]
        R = quat_to_rot(q)
        F = R.T @ np.array([0.0, 0.0, self.mass * self.g]) + np.array([0.0, 0.0, -U[0]])
        vdot = F / self.mass - np.cross(w, v)
        wdot = np.linalg.solve(self.inertia, np.asarray(U[1:4]) - np.cross(w, self.inertia @ w))
        qw, qx, qy, qz = q
        # q_dot = 0.5 q (x) (0, omega_B)
        Omega = np.array([[0, -w[0], -w[1], -w[2]], [w[0], 0, w[2], -w[1]],
                          [w[1], -w[2], 0, w[0]], [w[2], w[1], -w[0], 0]])
        qdot = 0.5 * Omega @ q
        return np.concatenate([R @ v, qdot, vdot, wdot])

    def dynamics(self, x: np.ndarray, w_sq: np.ndarray) -> np.ndarray:
        """State derivative for rotor squared speeds (clipped to [0, w_max^2])."""
        return self.dynamics_virtual(x, self.mix(np.clip(w_sq, 0.0, self.w_sq_max)))

    def step(self, x: np.ndarray, w_sq: np.ndarray, dt: float) -> np.ndarray:
        """One RK4 step with zero-order-hold rotor speeds; quaternion renormalised."""
        f = lambda s: self.dynamics(s, w_sq)  # noqa: E731
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        xn = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xn[3:7] /= np.linalg.norm(xn[3:7])
        if xn[3] < 0:
            xn[3:7] *= -1
        return xn

    @staticmethod
    def euler(x: np.ndarray) -> np.ndarray:
        return euler_zyx_from_rot(quat_to_rot(x[3:7]))

    @staticmethod
    def velocity_world(x: np.ndarray) -> np.ndarray:
        return quat_to_rot(x[3:7]) @ x[7:10]


# --------------------------------------------------------------------------
# controllers (docs/theory.md §11.1 "3 separate control loops", altitude and position control)
# --------------------------------------------------------------------------
@dataclass
class AttitudePD:
    """docs/theory.md §11.1 attitude PD on Tait-Bryan angles::

        U2 = kp_roll (phi_d - phi)   - kd_roll phi_dot
        U3 = kp_pitch(theta_d-theta) - kd_pitch theta_dot
        U4 = kp_yaw (psi_d - psi)    - kd_yaw psi_dot      (yaw error wrapped)

    Gains are in N m / rad and N m s / rad.  :meth:`from_bandwidth` sets
    ``kp = I w_n^2``, ``kd = 2 zeta w_n I`` per axis.  The Euler rates come
    from ``J_r^{-1}`` and raise :class:`GimbalLockError` near theta = +-90 deg.
    """

    kp: np.ndarray
    kd: np.ndarray

    @classmethod
    def from_bandwidth(cls, inertia, wn=(12.0, 12.0, 6.0), zeta=(0.9, 0.9, 0.9)) -> "AttitudePD":
        I = np.diag(np.asarray(inertia, dtype=float).reshape(3, 3))
        wn = np.asarray(wn, float)
        zeta = np.asarray(zeta, float)
        return cls(kp=I * wn**2, kd=2 * zeta * wn * I)

    def __call__(self, euler, euler_des, omega_body) -> np.ndarray:
        phi, theta, psi = euler
        rates = euler_rates_from_body_rates(phi, theta, omega_body)
        e = np.asarray(euler_des, float) - np.asarray(euler, float)
        e[2] = _wrap(e[2])
        return np.asarray(self.kp) * e - np.asarray(self.kd) * rates


@dataclass
class AltitudePD:
    """Altitude PD producing U1 (NED: altitude h = -z)::

        a_z,des = kp (z_d - z) + kd (z_dot_d - z_dot)
        U1 = m (g - a_z,des) / (cos phi cos theta)

    (``m z_ddot = m g - U1 cos(phi) cos(theta)`` in NED).  U1 >= 0.
    """

    kp: float = 4.0
    kd: float = 4.0

    def __call__(self, mr: Multirotor, z, zdot, z_des, zdot_des=0.0, phi=0.0, theta=0.0) -> float:
        a = self.kp * (z_des - z) + self.kd * (zdot_des - zdot)
        c = np.cos(phi) * np.cos(theta)
        if c < 0.2:
            c = 0.2  # do not blow up the thrust at large tilt
        return float(max(0.0, mr.mass * (mr.g - a) / c))


@dataclass
class PositionController:
    """Cascaded position control (docs/theory.md §11.1).

    position error -> desired world acceleration (PD, critically damped by
    default) -> desired thrust vector ``f = m (a_des - g e_z)`` (NED) ->
    desired roll/pitch for the commanded yaw (exact ZYX extraction, tilt
    limited) and ``U1 = -f . z_B`` -> :class:`AttitudePD` for U2..U4
    (includes yaw control) -> allocation with saturation (``mode="clip"``).
    """

    mr: Multirotor
    kp: np.ndarray = field(default_factory=lambda: np.array([4.0, 4.0, 6.25]))
    kd: np.ndarray = field(default_factory=lambda: np.array([4.0, 4.0, 5.0]))
    attitude: AttitudePD | None = None
    max_tilt: float = np.radians(35.0)

    def __post_init__(self):
        if self.attitude is None:
            self.attitude = AttitudePD.from_bandwidth(self.mr.inertia)
        self.kp = np.asarray(self.kp, float)
        self.kd = np.asarray(self.kd, float)

    def virtual_inputs(self, x, p_des, yaw_des=0.0, v_des=(0, 0, 0), a_ff=(0, 0, 0)) -> np.ndarray:
        mr = self.mr
        R = quat_to_rot(x[3:7])
        p = x[0:3]
        v = R @ x[7:10]
        a_des = self.kp * (np.asarray(p_des) - p) + self.kd * (np.asarray(v_des) - v) + np.asarray(a_ff)
        f = mr.mass * (a_des - np.array([0.0, 0.0, mr.g]))  # desired force from rotors, world
        # the rotor force must point up (negative z in NED); limit tilt
        fz = min(f[2], -0.1 * mr.mass * mr.g)
        fh = f[:2]
        max_h = abs(fz) * np.tan(self.max_tilt)
        nh = np.linalg.norm(fh)
        if nh > max_h:
            fh = fh * (max_h / nh)
        f = np.array([fh[0], fh[1], fz])
        zb_des = -f / np.linalg.norm(f)
        t = rot_z(yaw_des).T @ zb_des  # = [s_th c_ph, -s_ph, c_th c_ph]
        phi_d = float(np.arcsin(np.clip(-t[1], -1.0, 1.0)))
        theta_d = float(np.arctan2(t[0], t[2]))
        U1 = max(0.0, float(-f @ R[:, 2]))
        euler = euler_zyx_from_rot(R)
        U = np.empty(4)
        U[0] = U1
        U[1:] = self.attitude(euler, (phi_d, theta_d, yaw_des), x[10:13])
        return U

    def __call__(self, x, p_des, yaw_des=0.0, v_des=(0, 0, 0), a_ff=(0, 0, 0)) -> np.ndarray:
        """Returns rotor squared speeds (saturated)."""
        return self.mr.allocate(self.virtual_inputs(x, p_des, yaw_des, v_des, a_ff), mode="clip")
