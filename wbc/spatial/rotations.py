r"""Rotation parametrizations (docs/theory.md §1.2, §1.3, §11.1).

Conventions
-----------
* ``C = C_AB`` maps coordinates in frame B to frame A: ``A_u = C_AB @ B_u``
  (docs/theory.md §1.2).  ``C_BA = C_AB^T``.
* Elementary rotations ``Cx, Cy, Cz`` are the active right-handed rotations of
  docs/theory.md §1.2.
* Euler sets are *intrinsic* (rotating-axes) sequences, i.e. the matrix is the
  product of elementary rotations in the order the letters are written::

      ZYZ:  C = Cz(a) Cy(b) Cz(g)      (proper Euler)
      ZXZ:  C = Cz(a) Cx(b) Cz(g)      (proper Euler)
      ZYX:  C = Cz(y) Cy(p) Cx(r)      (Tait-Bryan yaw-pitch-roll), angles [yaw, pitch, roll]
      XYZ:  C = Cx(a) Cy(b) Cz(g)      (Cardan)

  The angle vector is always ordered like the letters.  ``rpy_to_matrix`` /
  ``matrix_to_rpy`` give the ZYX matrix with the angles ordered
  ``[roll, pitch, yaw]`` as Pinocchio's ``pin.rpy.rpyToMatrix`` does.
* Angular velocity ``A_omega`` is defined by ``[A_omega]_x = Cdot C^T``
  (docs/theory.md §1.3) and the E matrices satisfy ``omega = E(chi) chidot``
  (world / A frame).
* Unit quaternions are stored **[w, x, y, z]** (scalar first, the textbook
  ``xi = (xi_0, xi_vec)``), Hamilton product, ``xi = (cos(theta/2), n sin(theta/2))``.
  MuJoCo uses the same [w, x, y, z] order; **Pinocchio uses [x, y, z, w]**
  (``pin.Quaternion(np.array([x, y, z, w]))``, ``q.coeffs()`` is xyzw), see
  :func:`quat_from_pin` / :func:`quat_to_pin`.

Corrections to commonly printed formulas
------------------------------------
* Header derivative rules: some texts write ``(sin x)' = -cos x`` and
  ``(cos x)' = sin x``; correct is ``(sin x)' = cos x``, ``(cos x)' = -sin x``.
* XYZ (Cardan) extraction, third angle: some texts write
  ``gamma = atan2(c12, -c11)``.  From ``C = Cx(a)Cy(b)Cz(g)``:
  ``c11 = cb cg``, ``c12 = -cb sg``, hence ``gamma = atan2(-c12, c11)``.
* Angle-axis: some texts write ``n = (c32-c23, c31-c13, c21-c12)/(2 sin theta)``;
  the second component must be ``c13 - c31`` (vee of the skew part
  ``(C - C^T)/2 = sin(theta) [n]_x``).  The formula is also ill-conditioned
  near ``theta = pi``; :func:`matrix_to_angle_axis` uses the symmetric part
  there.
* Quaternion extraction: the textbook sqrt-of-diagonal formula with
  ``sgn(.)`` factors loses precision when ``xi_0 -> 0`` (theta -> pi) and the
  sign functions become 0/noisy; :func:`matrix_to_quat` uses Shepperd's
  method (largest of the four squared components first).
* Body-frame Tait-Bryan rate map ``J_r`` (docs/theory.md §11.1): the textbook last row
  ``(0, -sin phi, sin phi cos theta)`` must be ``(0, -sin phi, cos phi cos theta)``;
  also the textbook labels are swapped (``B_omega_roll = (phi_dot, 0, 0)``, not
  ``psi_dot``; ``B_omega_yaw = [C_12 C_2B]^T (0, 0, psi_dot)``).  The textbook
  inverse ``J_r^{-1}`` is correct.

The ZYZ, ZXZ and ZYX extraction formulas of the textbook form are correct.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = [
    "SingularityError",
    "EULER_CONVENTIONS",
    "skew",
    "unskew",
    "is_rotation_matrix",
    "Cx",
    "Cy",
    "Cz",
    "euler_to_matrix",
    "matrix_to_euler",
    "zyz_to_matrix",
    "matrix_to_zyz",
    "zxz_to_matrix",
    "matrix_to_zxz",
    "zyx_to_matrix",
    "matrix_to_zyx",
    "xyz_to_matrix",
    "matrix_to_xyz",
    "rpy_to_matrix",
    "matrix_to_rpy",
    "euler_E",
    "euler_E_inv",
    "euler_E_dot",
    "euler_rates_to_omega",
    "omega_to_euler_rates",
    "body_rates_Jr",
    "body_rates_Jr_inv",
    "angle_axis_to_matrix",
    "matrix_to_angle_axis",
    "rotvec_exp",
    "rotvec_log",
    "rotvec_E",
    "rotvec_E_inv",
    "quat_normalize",
    "quat_multiply",
    "quat_conjugate",
    "quat_inverse",
    "quat_left_matrix",
    "quat_right_matrix",
    "quat_rotate",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_from_angle_axis",
    "quat_to_angle_axis",
    "quat_from_rotvec",
    "quat_to_rotvec",
    "quat_from_pin",
    "quat_to_pin",
]

#: default tolerance used to detect singular parametrization configurations
SINGULAR_TOL = 1e-9

EULER_CONVENTIONS = ("ZYZ", "ZXZ", "ZYX", "XYZ")


class SingularityError(InputError):
    """Raised when a parametrization map is evaluated at (or numerically too
    close to) one of its singular configurations, e.g. ZYX pitch = +-90 deg,
    ZYZ theta = 0 or a spherical-coordinate radius r = 0.  The message names
    the parametrization and the offending quantity."""


# --------------------------------------------------------------------------
# input validation helpers (shared by positions.py / transforms.py)
# --------------------------------------------------------------------------
def _as_vector(x, n: int, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array of shape ({n},)") from exc
    if a.shape != (n,):
        raise InputError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} contains non-finite values: {a}")
    return a


def _as_matrix(x, shape: tuple, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array of shape {shape}") from exc
    if a.shape != tuple(shape):
        raise InputError(f"{name} must have shape {tuple(shape)}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} contains non-finite values")
    return a


def _as_scalar(x, name: str) -> float:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a real scalar") from exc
    if a.shape != ():
        raise InputError(f"{name} must be a scalar, got shape {a.shape}")
    v = float(a)
    if not np.isfinite(v):
        raise InputError(f"{name} must be finite, got {v}")
    return v


def _as_rotation(C, name: str = "C", tol: float = 1e-6) -> np.ndarray:
    C = _as_matrix(C, (3, 3), name)
    if not is_rotation_matrix(C, tol):
        raise InputError(f"{name} is not a rotation matrix (C^T C != I or det != 1, tol={tol})")
    return C


def _conv(convention: str) -> str:
    if not isinstance(convention, str) or convention.upper() not in EULER_CONVENTIONS:
        raise InputError(f"convention must be one of {EULER_CONVENTIONS}, got {convention!r}")
    return convention.upper()


# --------------------------------------------------------------------------
# basics
# --------------------------------------------------------------------------
def skew(v) -> np.ndarray:
    r"""``[v]_x`` with ``[v]_x u = v x u`` (docs/theory.md §1.3)."""
    x, y, z = _as_vector(v, 3, "v")
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def unskew(S) -> np.ndarray:
    """Vee operator: vector of the skew-symmetric part of ``S``."""
    S = _as_matrix(S, (3, 3), "S")
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def is_rotation_matrix(C, tol: float = 1e-6) -> bool:
    """True if ``C`` is 3x3, finite, orthonormal and ``det(C) = +1`` within ``tol``."""
    C = np.asarray(C, dtype=float)
    if C.shape != (3, 3) or not np.all(np.isfinite(C)):
        return False
    return bool(np.allclose(C.T @ C, np.eye(3), atol=tol) and abs(np.linalg.det(C) - 1.0) < tol)


def Cx(phi) -> np.ndarray:
    """Elementary rotation about x (docs/theory.md §1.2)."""
    phi = _as_scalar(phi, "phi")
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def Cy(phi) -> np.ndarray:
    """Elementary rotation about y (docs/theory.md §1.2)."""
    phi = _as_scalar(phi, "phi")
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def Cz(phi) -> np.ndarray:
    """Elementary rotation about z (docs/theory.md §1.2)."""
    phi = _as_scalar(phi, "phi")
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_ELEM = {"X": Cx, "Y": Cy, "Z": Cz}


# --------------------------------------------------------------------------
# Euler angles
# --------------------------------------------------------------------------
def euler_to_matrix(angles, convention: str) -> np.ndarray:
    """Rotation matrix of an intrinsic Euler sequence, ``C = C_l1(a0) C_l2(a1) C_l3(a2)``
    for ``convention = 'l1 l2 l3'`` in ``('ZYZ', 'ZXZ', 'ZYX', 'XYZ')`` (docs/theory.md §1.2)."""
    conv = _conv(convention)
    a = _as_vector(angles, 3, "angles")
    return _ELEM[conv[0]](a[0]) @ _ELEM[conv[1]](a[1]) @ _ELEM[conv[2]](a[2])


def matrix_to_euler(C, convention: str, tol: float = SINGULAR_TOL) -> np.ndarray:
    r"""Euler angles of ``C`` for ``convention`` (docs/theory.md §1.2), using 1-based
    ``c_ij`` entries as in the textbook form:

    * ZYZ: ``[atan2(c23, c13), atan2(sqrt(c13^2+c23^2), c33), atan2(c32, -c31)]``,
      middle angle in ``[0, pi]``.
    * ZXZ: ``[atan2(c13, -c23), atan2(sqrt(c13^2+c23^2), c33), atan2(c31, c32)]``,
      middle angle in ``[0, pi]``.
    * ZYX: ``[atan2(c21, c11), atan2(-c31, sqrt(c32^2+c33^2)), atan2(c32, c33)]``,
      middle angle in ``[-pi/2, pi/2]``.
    * XYZ: ``[atan2(-c23, c33), atan2(c13, sqrt(c11^2+c12^2)), atan2(-c12, c11)]``,
      middle angle in ``[-pi/2, pi/2]`` (common misprint ``atan2(c12, -c11)`` fixed).

    At a singular configuration (gimbal lock: ``sin(b) = 0`` for proper sets,
    ``cos(b) = 0`` for Tait-Bryan/Cardan sets; detected with ``tol`` on the
    sqrt term) only the sum/difference of the first and third angles is
    defined; the third angle is then set to 0 and the first one absorbs the
    whole rotation, so ``euler_to_matrix(matrix_to_euler(C)) == C`` still holds.
    No division by ~0 happens.
    """
    conv = _conv(convention)
    C = _as_rotation(C)
    c = lambda i, j: C[i - 1, j - 1]  # noqa: E731  1-based like the textbook form
    if conv == "ZYZ":
        sb = np.hypot(c(1, 3), c(2, 3))
        b = np.arctan2(sb, c(3, 3))
        if sb < tol:  # b = 0 -> C = Cz(a+g);  b = pi -> C = Cz(a-g) Cy(pi)
            a = np.arctan2(c(2, 1), c(1, 1)) if c(3, 3) > 0 else np.arctan2(-c(1, 2), -c(1, 1))
            return np.array([a, b, 0.0])
        return np.array([np.arctan2(c(2, 3), c(1, 3)), b, np.arctan2(c(3, 2), -c(3, 1))])
    if conv == "ZXZ":
        sb = np.hypot(c(1, 3), c(2, 3))
        b = np.arctan2(sb, c(3, 3))
        if sb < tol:  # b = 0 -> Cz(a+g); b = pi -> Cz(a-g) Cx(pi); with g = 0 both give
            return np.array([np.arctan2(c(2, 1), c(1, 1)), b, 0.0])  # c11 = cos a, c21 = sin a
        return np.array([np.arctan2(c(1, 3), -c(2, 3)), b, np.arctan2(c(3, 1), c(3, 2))])
    if conv == "ZYX":
        cb = np.hypot(c(3, 2), c(3, 3))
        b = np.arctan2(-c(3, 1), cb)
        if cb < tol:  # pitch = +-pi/2: C = Cz(y) Cy(+-pi/2) Cx(r) depends on y -+ r only
            # with r = 0: c12 = -sin(y), c22 = cos(y)
            return np.array([np.arctan2(-c(1, 2), c(2, 2)), b, 0.0])
        return np.array([np.arctan2(c(2, 1), c(1, 1)), b, np.arctan2(c(3, 2), c(3, 3))])
    # XYZ
    cb = np.hypot(c(1, 1), c(1, 2))
    b = np.arctan2(c(1, 3), cb)
    if cb < tol:  # b = +-pi/2, g = 0: c32 = sin(a), c22 = cos(a)
        return np.array([np.arctan2(c(3, 2), c(2, 2)), b, 0.0])
    return np.array([np.arctan2(-c(2, 3), c(3, 3)), b, np.arctan2(-c(1, 2), c(1, 1))])


def zyz_to_matrix(angles) -> np.ndarray:
    """``Cz(a) Cy(b) Cz(g)`` (proper Euler ZYZ, docs/theory.md §1.2)."""
    return euler_to_matrix(angles, "ZYZ")


def matrix_to_zyz(C) -> np.ndarray:
    """Inverse of :func:`zyz_to_matrix`, ``b in [0, pi]``."""
    return matrix_to_euler(C, "ZYZ")


def zxz_to_matrix(angles) -> np.ndarray:
    """``Cz(a) Cx(b) Cz(g)`` (proper Euler ZXZ, docs/theory.md §1.2)."""
    return euler_to_matrix(angles, "ZXZ")


def matrix_to_zxz(C) -> np.ndarray:
    """Inverse of :func:`zxz_to_matrix`, ``b in [0, pi]``."""
    return matrix_to_euler(C, "ZXZ")


def zyx_to_matrix(angles) -> np.ndarray:
    """``Cz(yaw) Cy(pitch) Cx(roll)``, ``angles = [yaw, pitch, roll]`` (docs/theory.md §1.2)."""
    return euler_to_matrix(angles, "ZYX")


def matrix_to_zyx(C) -> np.ndarray:
    """Inverse of :func:`zyx_to_matrix`: ``[yaw, pitch, roll]``, pitch in ``[-pi/2, pi/2]``."""
    return matrix_to_euler(C, "ZYX")


def xyz_to_matrix(angles) -> np.ndarray:
    """``Cx(a) Cy(b) Cz(g)`` (Cardan XYZ, docs/theory.md §1.2)."""
    return euler_to_matrix(angles, "XYZ")


def matrix_to_xyz(C) -> np.ndarray:
    """Inverse of :func:`xyz_to_matrix`, ``b in [-pi/2, pi/2]`` (common misprint fixed, see module doc)."""
    return matrix_to_euler(C, "XYZ")


def rpy_to_matrix(rpy) -> np.ndarray:
    """``Cz(yaw) Cy(pitch) Cx(roll)`` with ``rpy = [roll, pitch, yaw]``; equals
    ``pin.rpy.rpyToMatrix(roll, pitch, yaw)`` and the docs/theory.md §11.1 ``C_EB``."""
    r, p, y = _as_vector(rpy, 3, "rpy")
    return euler_to_matrix([y, p, r], "ZYX")


def matrix_to_rpy(C) -> np.ndarray:
    """Inverse of :func:`rpy_to_matrix`: ``[roll, pitch, yaw]`` (pitch in ``[-pi/2, pi/2]``)."""
    y, p, r = matrix_to_euler(C, "ZYX")
    return np.array([r, p, y])


# --------------------------------------------------------------------------
# E matrices (world-frame angular velocity from Euler rates), docs/theory.md §1.3
# --------------------------------------------------------------------------
def _euler_singular_measure(conv: str, a) -> float:
    # proper sets: sin(b); Tait-Bryan / Cardan: cos(b)
    return np.sin(a[1]) if conv in ("ZYZ", "ZXZ") else np.cos(a[1])


def _check_euler_singular(conv: str, a, tol: float) -> float:
    m = _euler_singular_measure(conv, a)
    if abs(m) < tol:
        which = "sin" if conv in ("ZYZ", "ZXZ") else "cos"
        where = "0 or pi" if conv in ("ZYZ", "ZXZ") else "+-pi/2"
        raise SingularityError(
            f"Euler {conv} parametrization is singular: {which}(second angle) = {m:.3e} "
            f"(second angle = {a[1]:.6g} rad, singular at {where}); the rate map E is not invertible"
        )
    return m


def euler_E(angles, convention: str) -> np.ndarray:
    r"""``E_R(chi)`` with ``A_omega = E_R(chi) chidot`` (docs/theory.md §1.3).

    For an intrinsic sequence ``C = C_1(a0) C_2(a1) C_3(a2)`` with unit axes
    ``e_1, e_2, e_3``: ``omega = e_1 a0dot + C_1 e_2 a1dot + C_1 C_2 e_3 a2dot``,
    which gives (``c = cos``, ``s = sin``, angles ``[a, b, g]``):

    * ZYZ: ``[[0, -sa, ca sb], [0, ca, sa sb], [1, 0, cb]]``     (det = -sb)
    * ZXZ: ``[[0,  ca, sa sb], [0, sa, -ca sb], [1, 0, cb]]``    (det = sb)
    * ZYX: ``[[0, -sy, cy cp], [0, cy, sy cp], [1, 0, -sp]]``   (angles [y, p, r], det = -cp)
    * XYZ: ``[[1, 0, sb], [0, ca, -sa cb], [0, sa, ca cb]]``    (det = cb)

    ``E`` itself is always defined (no division); it is rank deficient at the
    singularities, where :func:`euler_E_inv` raises :class:`SingularityError`.
    """
    conv = _conv(convention)
    a = _as_vector(angles, 3, "angles")
    ca, sa, cb, sb = np.cos(a[0]), np.sin(a[0]), np.cos(a[1]), np.sin(a[1])
    if conv == "ZYZ":
        return np.array([[0.0, -sa, ca * sb], [0.0, ca, sa * sb], [1.0, 0.0, cb]])
    if conv == "ZXZ":
        return np.array([[0.0, ca, sa * sb], [0.0, sa, -ca * sb], [1.0, 0.0, cb]])
    if conv == "ZYX":
        return np.array([[0.0, -sa, ca * cb], [0.0, ca, sa * cb], [1.0, 0.0, -sb]])
    return np.array([[1.0, 0.0, sb], [0.0, ca, -sa * cb], [0.0, sa, ca * cb]])


def euler_E_inv(angles, convention: str, tol: float = SINGULAR_TOL) -> np.ndarray:
    r"""Closed-form ``E_R(chi)^{-1}`` (``chidot = E^{-1} omega``), derived by
    solving :func:`euler_E` row by row:

    * ZYZ: ``[[-ca cb/sb, -sa cb/sb, 1], [-sa, ca, 0], [ca/sb, sa/sb, 0]]``
    * ZXZ: ``[[-sa cb/sb, ca cb/sb, 1], [ca, sa, 0], [sa/sb, -ca/sb, 0]]``
    * ZYX: ``[[cy sp/cp, sy sp/cp, 1], [-sy, cy, 0], [cy/cp, sy/cp, 0]]``
    * XYZ: ``[[1, sa sb/cb, -ca sb/cb], [0, ca, sa], [0, -sa/cb, ca/cb]]``

    Raises :class:`SingularityError` if ``|sin b|`` (proper) or ``|cos b|``
    (Tait-Bryan/Cardan) is below ``tol``.
    """
    conv = _conv(convention)
    a = _as_vector(angles, 3, "angles")
    m = _check_euler_singular(conv, a, tol)
    ca, sa, cb, sb = np.cos(a[0]), np.sin(a[0]), np.cos(a[1]), np.sin(a[1])
    if conv == "ZYZ":
        return np.array([[-ca * cb / m, -sa * cb / m, 1.0], [-sa, ca, 0.0], [ca / m, sa / m, 0.0]])
    if conv == "ZXZ":
        return np.array([[-sa * cb / m, ca * cb / m, 1.0], [ca, sa, 0.0], [sa / m, -ca / m, 0.0]])
    if conv == "ZYX":
        return np.array([[ca * sb / m, sa * sb / m, 1.0], [-sa, ca, 0.0], [ca / m, sa / m, 0.0]])
    return np.array([[1.0, sa * sb / m, -ca * sb / m], [0.0, ca, sa], [0.0, -sa / m, ca / m]])


def euler_E_dot(angles, rates, convention: str) -> np.ndarray:
    r"""Time derivative ``Edot = sum_k dE/dchi_k chidot_k`` of :func:`euler_E`,
    so that the angular acceleration is ``omegadot = E chiddot + Edot chidot``."""
    conv = _conv(convention)
    a = _as_vector(angles, 3, "angles")
    d = _as_vector(rates, 3, "rates")
    ca, sa, cb, sb = np.cos(a[0]), np.sin(a[0]), np.cos(a[1]), np.sin(a[1])
    ad, bd = d[0], d[1]
    if conv == "ZYZ":
        return np.array(
            [
                [0.0, -ca * ad, -sa * sb * ad + ca * cb * bd],
                [0.0, -sa * ad, ca * sb * ad + sa * cb * bd],
                [0.0, 0.0, -sb * bd],
            ]
        )
    if conv == "ZXZ":
        return np.array(
            [
                [0.0, -sa * ad, ca * sb * ad + sa * cb * bd],
                [0.0, ca * ad, sa * sb * ad - ca * cb * bd],
                [0.0, 0.0, -sb * bd],
            ]
        )
    if conv == "ZYX":
        return np.array(
            [
                [0.0, -ca * ad, -sa * cb * ad - ca * sb * bd],
                [0.0, -sa * ad, ca * cb * ad - sa * sb * bd],
                [0.0, 0.0, -cb * bd],
            ]
        )
    return np.array(
        [
            [0.0, 0.0, cb * bd],
            [0.0, -sa * ad, -ca * cb * ad + sa * sb * bd],
            [0.0, ca * ad, -sa * cb * ad - ca * sb * bd],
        ]
    )


def euler_rates_to_omega(angles, rates, convention: str) -> np.ndarray:
    """World-frame angular velocity ``E(chi) chidot``."""
    return euler_E(angles, convention) @ _as_vector(rates, 3, "rates")


def omega_to_euler_rates(angles, omega, convention: str, tol: float = SINGULAR_TOL) -> np.ndarray:
    """Euler rates ``E(chi)^{-1} omega``; raises :class:`SingularityError` at gimbal lock."""
    return euler_E_inv(angles, convention, tol) @ _as_vector(omega, 3, "omega")


def body_rates_Jr(rpy) -> np.ndarray:
    r"""Body-frame Tait-Bryan rate map ``J_r`` of docs/theory.md §11.1:
    ``B_omega = J_r [phidot, thetadot, psidot]`` for ``C_EB = Cz(psi) Cy(theta) Cx(phi)``,
    ``rpy = [phi, theta, psi]`` (roll, pitch, yaw)::

        J_r = [[1,  0,     -s(theta)        ],
               [0,  c(phi), s(phi) c(theta) ],
               [0, -s(phi), c(phi) c(theta) ]]

    Derived as ``B_omega = e_x phidot + Cx(phi)^T e_y thetadot + (Cy(theta)Cx(phi))^T e_z psidot``.
    Common misprint fixed: the textbook (3,3) entry reads ``sin(phi) cos(theta)``; it is
    ``cos(phi) cos(theta)``.  Note ``J_r = C_EB^T E_ZYX`` with columns reordered.
    """
    phi, th, _ = _as_vector(rpy, 3, "rpy")
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    return np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])


def body_rates_Jr_inv(rpy, tol: float = SINGULAR_TOL) -> np.ndarray:
    r"""``J_r^{-1}`` of docs/theory.md §11.1 (the textbook inverse is correct)::

        [phidot, thetadot, psidot] = [[1, s(phi) t(theta), c(phi) t(theta)],
                                      [0, c(phi),         -s(phi)        ],
                                      [0, s(phi)/c(theta), c(phi)/c(theta)]] [p, q, r]

    Raises :class:`SingularityError` at gimbal lock ``|cos(theta)| < tol``
    (theta = +-90 deg).
    """
    phi, th, _ = _as_vector(rpy, 3, "rpy")
    ct = np.cos(th)
    if abs(ct) < tol:
        raise SingularityError(
            f"Tait-Bryan body rate map J_r (roll-pitch-yaw) is singular: cos(pitch) = {ct:.3e} "
            f"(pitch = {th:.6g} rad, gimbal lock at +-pi/2)"
        )
    cf, sf, st = np.cos(phi), np.sin(phi), np.sin(th)
    return np.array([[1.0, sf * st / ct, cf * st / ct], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


# --------------------------------------------------------------------------
# angle-axis / rotation vector
# --------------------------------------------------------------------------
def angle_axis_to_matrix(theta, n) -> np.ndarray:
    r"""Rodrigues: ``C = I + sin(theta) [n]_x + (1 - cos(theta)) [n]_x^2``.
    ``n`` is normalized; it must be non-zero."""
    theta = _as_scalar(theta, "theta")
    n = _as_vector(n, 3, "n")
    nn = np.linalg.norm(n)
    if nn < 1e-12:
        raise InputError("n (rotation axis) must be non-zero")
    K = skew(n / nn)
    return np.eye(3) + np.sin(theta) * K + (1.0 - np.cos(theta)) * (K @ K)


def matrix_to_angle_axis(C, tol: float = 1e-9):
    r"""``(theta, n)`` with ``theta in [0, pi]`` (docs/theory.md §1.2).

    ``theta = atan2(||vee(C - C^T)||/2, (tr C - 1)/2)`` (better conditioned than
    the textbook ``acos``), ``n = vee(C - C^T) / (2 sin theta)``, i.e.
    ``(c32 - c23, c13 - c31, c21 - c12) / (2 sin theta)`` (common misprint ``c31 - c13``
    fixed).  Near ``theta = pi`` the skew part vanishes and ``n`` is taken from
    the symmetric part ``(C + I)/2 = n n^T + cos(theta)(...)`` (largest
    column), with its sign fixed by the skew part.  For ``theta < tol`` the
    axis is undefined and ``[1, 0, 0]`` is returned.
    """
    phi = rotvec_log(C)
    theta = float(np.linalg.norm(phi))
    if theta < tol:
        return 0.0, np.array([1.0, 0.0, 0.0])
    return theta, phi / theta


def rotvec_exp(phi) -> np.ndarray:
    r"""Exponential map ``C = exp([phi]_x)`` of the rotation vector ``phi = theta n``
    (docs/theory.md §1.2 ``varphi = theta n``).  Rodrigues with
    ``A = sin(t)/t``, ``B = (1 - cos t)/t^2`` and Taylor series for ``t < 1e-4``
    (robust at 0); equals ``pin.exp3``."""
    phi = _as_vector(phi, 3, "phi")
    t2 = float(phi @ phi)
    t = np.sqrt(t2)
    if t < 1e-4:
        A = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
        B = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
    else:
        A = np.sin(t) / t
        B = (1.0 - np.cos(t)) / t2
    K = skew(phi)
    return np.eye(3) + A * K + B * (K @ K)


def rotvec_log(C) -> np.ndarray:
    r"""Logarithm ``phi = theta n`` of ``C``, ``theta in [0, pi]`` (inverse of
    :func:`rotvec_exp`, equals ``pin.log3``).

    * ``theta = atan2(||w||, (tr C - 1)/2)`` with ``w = vee(C - C^T)/2 = sin(theta) n``.
    * small angle: ``phi = w * theta / sin(theta)`` with a Taylor factor (robust at 0).
    * ``theta`` close to ``pi`` (``cos(theta) < -0.99``): ``n`` from the symmetric
      part ``S = (C + C^T)/2 = cos(theta) I + (1 - cos(theta)) n n^T``; take the
      column of ``S - cos(theta) I`` with the largest diagonal, normalize and give
      it the sign of ``w`` (if ``w ~ 0``, theta = pi and both signs are valid).
    """
    C = _as_rotation(C)
    w = 0.5 * np.array([C[2, 1] - C[1, 2], C[0, 2] - C[2, 0], C[1, 0] - C[0, 1]])
    s = np.linalg.norm(w)
    c = np.clip(0.5 * (np.trace(C) - 1.0), -1.0, 1.0)
    theta = np.arctan2(s, c)
    if c > -0.99:
        if theta < 1e-4:
            t2 = theta * theta
            f = 1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0  # theta / sin(theta)
        else:
            f = theta / s
        return f * w
    S = 0.5 * (C + C.T) - c * np.eye(3)  # = (1 - c) n n^T
    k = int(np.argmax(np.diag(S)))
    n = S[:, k] / np.sqrt(S[k, k] * (1.0 - c)) if S[k, k] > 0 else np.eye(3)[k]
    n /= np.linalg.norm(n)
    if n @ w < 0:
        n = -n
    return theta * n


def rotvec_E(phi) -> np.ndarray:
    r"""Rate map of the rotation vector: ``A_omega = E(phi) phidot`` for ``C = exp(phi)``.
    This is the left Jacobian of SO(3)::

        E = I + (1 - cos t)/t^2 [phi]_x + (t - sin t)/t^3 [phi]_x^2,  t = ||phi||

    with Taylor coefficients near 0."""
    phi = _as_vector(phi, 3, "phi")
    t2 = float(phi @ phi)
    t = np.sqrt(t2)
    if t < 1e-4:
        a = 0.5 - t2 / 24.0
        b = 1.0 / 6.0 - t2 / 120.0
    else:
        a = (1.0 - np.cos(t)) / t2
        b = (t - np.sin(t)) / (t2 * t)
    K = skew(phi)
    return np.eye(3) + a * K + b * (K @ K)


def rotvec_E_inv(phi, tol: float = 1e-6) -> np.ndarray:
    r"""Inverse of :func:`rotvec_E`::

        E^{-1} = I - 1/2 [phi]_x + (1/t^2 - (1 + cos t)/(2 t sin t)) [phi]_x^2

    Singular at ``t = 2 pi k`` (k >= 1), where :class:`SingularityError` is raised
    (``|sin(t/2)| < tol`` with ``t > pi``)."""
    phi = _as_vector(phi, 3, "phi")
    t2 = float(phi @ phi)
    t = np.sqrt(t2)
    if t > np.pi and abs(np.sin(0.5 * t)) < tol:
        raise SingularityError(
            f"rotation-vector parametrization is singular at |phi| = 2 pi k (|phi| = {t:.6g})"
        )
    if t < 1e-4:
        b = 1.0 / 12.0 + t2 / 720.0
    else:
        # 1/t^2 - (1 + cos t)/(2 t sin t) = 1/t^2 - cot(t/2)/(2 t)
        b = 1.0 / t2 - np.cos(0.5 * t) / (2.0 * t * np.sin(0.5 * t))
    K = skew(phi)
    return np.eye(3) - 0.5 * K + b * (K @ K)


# --------------------------------------------------------------------------
# unit quaternions, [w, x, y, z]
# --------------------------------------------------------------------------
def _as_quat(q, name: str = "q", tol: float = 1e-6) -> np.ndarray:
    q = _as_vector(q, 4, name)
    nq = np.linalg.norm(q)
    if abs(nq - 1.0) > tol:
        raise InputError(f"{name} must be a unit quaternion [w, x, y, z], |{name}| = {nq:.6g}")
    return q / nq


def quat_normalize(q) -> np.ndarray:
    """Return ``q / |q|`` (``q`` non-zero, [w, x, y, z])."""
    q = _as_vector(q, 4, "q")
    nq = np.linalg.norm(q)
    if nq < 1e-12:
        raise InputError("q must be non-zero to be normalized")
    return q / nq


def quat_left_matrix(q) -> np.ndarray:
    r"""Matrix ``[q]_L`` with ``q (x) p = [q]_L p`` (docs/theory.md §1.2)::

        [[w, -x, -y, -z],
         [x,  w, -z,  y],
         [y,  z,  w, -x],
         [z, -y,  x,  w]]
    """
    w, x, y, z = _as_vector(q, 4, "q")
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def quat_right_matrix(q) -> np.ndarray:
    r"""Matrix ``[q]_R`` with ``p (x) q = [q]_R p``."""
    w, x, y, z = _as_vector(q, 4, "q")
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


def quat_multiply(p, q) -> np.ndarray:
    r"""Hamilton product ``p (x) q`` ([w, x, y, z]); ``xi_AC = xi_AB (x) xi_BC``
    corresponds to ``C_AC = C_AB C_BC`` (docs/theory.md §1.2)."""
    q = _as_vector(q, 4, "q")
    return quat_left_matrix(p) @ q


def quat_conjugate(q) -> np.ndarray:
    """``(w, -x, -y, -z)``."""
    q = _as_vector(q, 4, "q")
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_inverse(q) -> np.ndarray:
    """``q^{-1} = conj(q) / |q|^2``; equals the conjugate for unit quaternions (docs/theory.md §1.2)."""
    q = _as_vector(q, 4, "q")
    n2 = float(q @ q)
    if n2 < 1e-24:
        raise InputError("q must be non-zero to be inverted")
    return quat_conjugate(q) / n2


def quat_rotate(q, v) -> np.ndarray:
    r"""``A_r`` from ``(0, A_r) = xi (x) (0, B_r) (x) xi^{-1}`` (docs/theory.md §1.2),
    evaluated as ``v + 2 w (u x v) + 2 u x (u x v)`` with ``u`` the vector part."""
    q = _as_quat(q)
    v = _as_vector(v, 3, "v")
    w, u = q[0], q[1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_matrix(q) -> np.ndarray:
    r"""``C(xi) = (2 w^2 - 1) I + 2 u u^T + 2 w [u]_x``, ``xi = (w, u)`` unit."""
    q = _as_quat(q)
    w, u = q[0], q[1:]
    return (2.0 * w * w - 1.0) * np.eye(3) + 2.0 * np.outer(u, u) + 2.0 * w * skew(u)


def matrix_to_quat(C) -> np.ndarray:
    r"""Unit quaternion [w, x, y, z] of ``C`` with ``w >= 0`` (Shepperd's method).

    The textbook formula (docs/theory.md §1.2) takes ``|xi_k| = sqrt(1 + 2 c_kk - tr C)/2``
    and the signs of the off-diagonal differences; here the largest of
    ``4w^2 = 1 + tr C``, ``4x^2 = 1 + c11 - c22 - c33``, ... is computed first
    and the other three components are obtained from off-diagonal sums /
    differences divided by it, which is well conditioned everywhere
    (including theta = pi).
    """
    C = _as_rotation(C)
    tr = np.trace(C)
    d = np.array([tr, C[0, 0], C[1, 1], C[2, 2]])
    k = int(np.argmax(d))
    if k == 0:
        r = np.sqrt(1.0 + tr)
        s = 0.5 / r
        q = np.array([0.5 * r, (C[2, 1] - C[1, 2]) * s, (C[0, 2] - C[2, 0]) * s, (C[1, 0] - C[0, 1]) * s])
    elif k == 1:
        r = np.sqrt(max(1.0 + C[0, 0] - C[1, 1] - C[2, 2], 0.0))
        s = 0.5 / r
        q = np.array([(C[2, 1] - C[1, 2]) * s, 0.5 * r, (C[0, 1] + C[1, 0]) * s, (C[0, 2] + C[2, 0]) * s])
    elif k == 2:
        r = np.sqrt(max(1.0 - C[0, 0] + C[1, 1] - C[2, 2], 0.0))
        s = 0.5 / r
        q = np.array([(C[0, 2] - C[2, 0]) * s, (C[0, 1] + C[1, 0]) * s, 0.5 * r, (C[1, 2] + C[2, 1]) * s])
    else:
        r = np.sqrt(max(1.0 - C[0, 0] - C[1, 1] + C[2, 2], 0.0))
        s = 0.5 / r
        q = np.array([(C[1, 0] - C[0, 1]) * s, (C[0, 2] + C[2, 0]) * s, (C[1, 2] + C[2, 1]) * s, 0.5 * r])
    if q[0] < 0:
        q = -q
    return q / np.linalg.norm(q)


def quat_from_angle_axis(theta, n) -> np.ndarray:
    """``xi = (cos(theta/2), n sin(theta/2))`` (docs/theory.md §1.2); ``n`` is normalized."""
    theta = _as_scalar(theta, "theta")
    n = _as_vector(n, 3, "n")
    nn = np.linalg.norm(n)
    if nn < 1e-12:
        raise InputError("n (rotation axis) must be non-zero")
    return np.concatenate([[np.cos(0.5 * theta)], np.sin(0.5 * theta) * n / nn])


def quat_to_angle_axis(q, tol: float = 1e-9):
    """``(theta, n)``, ``theta in [0, pi]`` (the double cover is resolved with ``w >= 0``)."""
    return matrix_to_angle_axis(quat_to_matrix(q), tol)


def quat_from_rotvec(phi) -> np.ndarray:
    """Quaternion of ``exp(phi)``: ``(cos(t/2), sin(t/2)/t phi)``, Taylor-safe at ``t -> 0``."""
    phi = _as_vector(phi, 3, "phi")
    t = float(np.linalg.norm(phi))
    if t < 1e-4:
        f = 0.5 - t * t / 48.0
    else:
        f = np.sin(0.5 * t) / t
    return np.concatenate([[np.cos(0.5 * t)], f * phi])


def quat_to_rotvec(q) -> np.ndarray:
    """Rotation vector (``|phi| <= pi``) of the unit quaternion ``q``."""
    return rotvec_log(quat_to_matrix(q))


def quat_from_pin(q_xyzw) -> np.ndarray:
    """Pinocchio order [x, y, z, w] (``pin.Quaternion.coeffs()``, free-flyer q[3:7])
    -> this module's [w, x, y, z] (also MuJoCo's order)."""
    q = _as_vector(q_xyzw, 4, "q_xyzw")
    return np.array([q[3], q[0], q[1], q[2]])


def quat_to_pin(q_wxyz) -> np.ndarray:
    """[w, x, y, z] -> Pinocchio order [x, y, z, w] (``pin.Quaternion(np.array([x, y, z, w]))``)."""
    q = _as_vector(q_wxyz, 4, "q_wxyz")
    return np.array([q[1], q[2], q[3], q[0]])
