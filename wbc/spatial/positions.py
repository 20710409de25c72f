r"""Position parametrizations and their rate maps (docs/theory.md §1.1).

For every parametrization ``chi_P`` of a position ``r`` there is a linear map
``rdot = E_P(chi_P) chidot_P`` and, away from singularities,
``chidot_P = E_P(chi_P)^{-1} rdot``.

* Cartesian ``chi = [x, y, z]``: ``E_P = I``.
* Cylindrical ``chi = [rho, theta, z]``: ``r = [rho c(theta), rho s(theta), z]``::

      E_P = [[c, -rho s, 0], [s, rho c, 0], [0, 0, 1]]
      E_P^{-1} = [[c, s, 0], [-s/rho, c/rho, 0], [0, 0, 1]]      singular at rho = 0

* Spherical ``chi = [r, theta, phi]`` with ``theta`` the azimuth (about z, from x)
  and ``phi`` the polar angle measured from +z::

      r_vec = [r c(theta) s(phi), r s(theta) s(phi), r c(phi)]
      E_P = [[c(theta) s(phi), -r s(theta) s(phi), r c(theta) c(phi)],
             [s(theta) s(phi),  r c(theta) s(phi), r s(theta) c(phi)],
             [c(phi),           0,                 -r s(phi)        ]]

  The columns are ``e_r``, ``r s(phi) e_theta`` and ``r e_phi`` with the
  orthonormal basis ``e_r``, ``e_theta = [-s(theta), c(theta), 0]``,
  ``e_phi = [c(theta) c(phi), s(theta) c(phi), -s(phi)]``, hence::

      E_P^{-1} = [[c(theta) s(phi),        s(theta) s(phi),        c(phi)    ],
                  [-s(theta)/(r s(phi)),   c(theta)/(r s(phi)),    0         ],
                  [c(theta) c(phi)/r,      s(theta) c(phi)/r,      -s(phi)/r ]]

  singular at ``r = 0`` and ``sin(phi) = 0`` (on the z axis).

Corrections to commonly printed formulas (docs/theory.md §1.1, spherical coordinates): the textbook
position map ``[r c(theta) s(phi), r s(theta) c(phi), z]`` must read
``[r c(theta) s(phi), r s(theta) s(phi), r c(phi)]``; in its ``E_P`` the
(2,3) entry ``r c(theta) s(phi)`` must be ``r s(theta) c(phi)`` and the third
row starts with ``cos(phi)`` (not ``cos(theta)``); its inverse is garbled
(rows mixed up, (3,2) entry ``c(theta) s(phi)/r`` must be ``s(theta) c(phi)/r``).
All maps here were re-derived and are checked against finite differences in
the tests.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .rotations import SINGULAR_TOL, SingularityError, _as_vector

__all__ = [
    "POSITION_KINDS",
    "cylindrical_to_cartesian",
    "cartesian_to_cylindrical",
    "spherical_to_cartesian",
    "cartesian_to_spherical",
    "E_P_cartesian",
    "E_P_cartesian_inv",
    "E_P_cylindrical",
    "E_P_cylindrical_inv",
    "E_P_spherical",
    "E_P_spherical_inv",
    "position_to_cartesian",
    "cartesian_to_position",
    "E_P",
    "E_P_inv",
]

POSITION_KINDS = ("cartesian", "cylindrical", "spherical")


def cylindrical_to_cartesian(chi) -> np.ndarray:
    """``[rho, theta, z] -> [rho cos(theta), rho sin(theta), z]`` (docs/theory.md §1.1)."""
    rho, th, z = _as_vector(chi, 3, "chi")
    return np.array([rho * np.cos(th), rho * np.sin(th), z])


def cartesian_to_cylindrical(r) -> np.ndarray:
    """``[x, y, z] -> [rho, theta, z]`` with ``rho >= 0``, ``theta = atan2(y, x)``.
    On the z axis (rho = 0) theta is undefined and 0 is returned."""
    x, y, z = _as_vector(r, 3, "r")
    return np.array([np.hypot(x, y), np.arctan2(y, x), z])


def spherical_to_cartesian(chi) -> np.ndarray:
    """``[r, theta, phi] -> [r c(theta) s(phi), r s(theta) s(phi), r c(phi)]``
    (corrected docs/theory.md §1.1 map; theta azimuth, phi polar angle from +z)."""
    r, th, ph = _as_vector(chi, 3, "chi")
    return np.array([r * np.cos(th) * np.sin(ph), r * np.sin(th) * np.sin(ph), r * np.cos(ph)])


def cartesian_to_spherical(p) -> np.ndarray:
    """``[x, y, z] -> [r, theta, phi]``, ``r >= 0``, ``theta = atan2(y, x)``,
    ``phi = atan2(sqrt(x^2 + y^2), z) in [0, pi]``.  At the origin / on the
    z axis the undefined angles are returned as 0."""
    x, y, z = _as_vector(p, 3, "p")
    rho = np.hypot(x, y)
    return np.array([np.sqrt(rho * rho + z * z), np.arctan2(y, x), np.arctan2(rho, z)])


def E_P_cartesian(chi=None) -> np.ndarray:
    """Cartesian rate map ``E_P = I`` (docs/theory.md §1.1)."""
    if chi is not None:
        _as_vector(chi, 3, "chi")
    return np.eye(3)


def E_P_cartesian_inv(chi=None) -> np.ndarray:
    """``E_P^{-1} = I``."""
    return E_P_cartesian(chi)


def E_P_cylindrical(chi) -> np.ndarray:
    """Cylindrical ``E_P`` (docs/theory.md §1.1, correct as usually printed)."""
    rho, th, _ = _as_vector(chi, 3, "chi")
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -rho * s, 0.0], [s, rho * c, 0.0], [0.0, 0.0, 1.0]])


def E_P_cylindrical_inv(chi, tol: float = SINGULAR_TOL) -> np.ndarray:
    """Cylindrical ``E_P^{-1}``; raises :class:`SingularityError` if ``|rho| < tol``."""
    rho, th, _ = _as_vector(chi, 3, "chi")
    if abs(rho) < tol:
        raise SingularityError(f"cylindrical coordinates are singular at rho = 0 (rho = {rho:.3e})")
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, s, 0.0], [-s / rho, c / rho, 0.0], [0.0, 0.0, 1.0]])


def E_P_spherical(chi) -> np.ndarray:
    """Spherical ``E_P = d r_vec / d chi`` (derived, see module doc)."""
    r, th, ph = _as_vector(chi, 3, "chi")
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ph), np.sin(ph)
    return np.array(
        [
            [ct * sp, -r * st * sp, r * ct * cp],
            [st * sp, r * ct * sp, r * st * cp],
            [cp, 0.0, -r * sp],
        ]
    )


def E_P_spherical_inv(chi, tol: float = SINGULAR_TOL) -> np.ndarray:
    """Spherical ``E_P^{-1}``; raises :class:`SingularityError` if ``|r| < tol``
    or ``|sin(phi)| < tol``."""
    r, th, ph = _as_vector(chi, 3, "chi")
    if abs(r) < tol:
        raise SingularityError(f"spherical coordinates are singular at r = 0 (r = {r:.3e})")
    sp = np.sin(ph)
    if abs(sp) < tol:
        raise SingularityError(
            f"spherical coordinates are singular at sin(phi) = 0 (on the z axis), sin(phi) = {sp:.3e}"
        )
    ct, st, cp = np.cos(th), np.sin(th), np.cos(ph)
    return np.array(
        [
            [ct * sp, st * sp, cp],
            [-st / (r * sp), ct / (r * sp), 0.0],
            [ct * cp / r, st * cp / r, -sp / r],
        ]
    )


def _kind(kind: str) -> str:
    if not isinstance(kind, str) or kind.lower() not in POSITION_KINDS:
        raise InputError(f"kind must be one of {POSITION_KINDS}, got {kind!r}")
    return kind.lower()


def position_to_cartesian(chi, kind: str) -> np.ndarray:
    """Cartesian position of ``chi`` for ``kind`` in ``POSITION_KINDS``."""
    k = _kind(kind)
    if k == "cartesian":
        return _as_vector(chi, 3, "chi").copy()
    return cylindrical_to_cartesian(chi) if k == "cylindrical" else spherical_to_cartesian(chi)


def cartesian_to_position(r, kind: str) -> np.ndarray:
    """Parametrization ``chi`` of the Cartesian position ``r``."""
    k = _kind(kind)
    if k == "cartesian":
        return _as_vector(r, 3, "r").copy()
    return cartesian_to_cylindrical(r) if k == "cylindrical" else cartesian_to_spherical(r)


def E_P(chi, kind: str) -> np.ndarray:
    """``E_P(chi)`` for ``kind``."""
    k = _kind(kind)
    return {"cartesian": E_P_cartesian, "cylindrical": E_P_cylindrical, "spherical": E_P_spherical}[k](chi)


def E_P_inv(chi, kind: str, tol: float = SINGULAR_TOL) -> np.ndarray:
    """``E_P(chi)^{-1}`` for ``kind``; raises :class:`SingularityError` at singularities."""
    k = _kind(kind)
    if k == "cartesian":
        return E_P_cartesian_inv(chi)
    if k == "cylindrical":
        return E_P_cylindrical_inv(chi, tol)
    return E_P_spherical_inv(chi, tol)
