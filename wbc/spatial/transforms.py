r"""Homogeneous transforms (docs/theory.md §1.4).

``T_AB = [[C_AB, A_r_AB], [0, 1]]`` maps homogeneous coordinates of a point in
frame B to frame A: ``(A_r_AP, 1) = T_AB (B_r_BP, 1)``.  Its inverse is::

    T_AB^{-1} = T_BA = [[C_AB^T, -C_AB^T A_r_AB], [0, 1]],   -C_AB^T A_r_AB = B_r_BA

and transforms compose like rotations: ``T_AC = T_AB T_BC``.  The textbook
formulas are correct here.  ``to_pin`` / ``from_pin`` convert to and from
``pinocchio.SE3`` (same convention: ``M.rotation``, ``M.translation``,
``M.homogeneous``).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .rotations import _as_matrix, _as_rotation, _as_vector

__all__ = [
    "make_transform",
    "transform_rotation",
    "transform_translation",
    "transform_inverse",
    "transform_compose",
    "transform_point",
    "transform_vector",
    "transform_to_pin",
    "transform_from_pin",
]


def _as_transform(T, name: str = "T", tol: float = 1e-6) -> np.ndarray:
    T = _as_matrix(T, (4, 4), name)
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=tol):
        raise InputError(f"{name} last row must be [0, 0, 0, 1], got {T[3]}")
    _as_rotation(T[:3, :3], f"{name}[:3, :3]", tol)
    return T


def make_transform(C=None, r=None) -> np.ndarray:
    """``T = [[C, r], [0, 1]]`` (docs/theory.md §1.4); ``C`` defaults to I, ``r`` to 0."""
    Cm = np.eye(3) if C is None else _as_rotation(C, "C")
    rv = np.zeros(3) if r is None else _as_vector(r, 3, "r")
    T = np.eye(4)
    T[:3, :3] = Cm
    T[:3, 3] = rv
    return T


def transform_rotation(T) -> np.ndarray:
    """Rotation block ``C`` of ``T``."""
    return _as_transform(T)[:3, :3].copy()


def transform_translation(T) -> np.ndarray:
    """Translation ``r`` of ``T``."""
    return _as_transform(T)[:3, 3].copy()


def transform_inverse(T) -> np.ndarray:
    """``T^{-1} = [[C^T, -C^T r], [0, 1]]`` (docs/theory.md §1.4); no general 4x4 inverse."""
    T = _as_transform(T)
    C, r = T[:3, :3], T[:3, 3]
    Ti = np.eye(4)
    Ti[:3, :3] = C.T
    Ti[:3, 3] = -C.T @ r
    return Ti


def transform_compose(*Ts) -> np.ndarray:
    """``T_1 T_2 ... T_k`` (``T_AC = T_AB T_BC``); with no argument returns I."""
    out = np.eye(4)
    for i, T in enumerate(Ts):
        out = out @ _as_transform(T, f"Ts[{i}]")
    return out


def transform_point(T, p) -> np.ndarray:
    """``A_r_AP = C B_r_BP + A_r_AB`` for ``p`` of shape (3,) or (N, 3)."""
    T = _as_transform(T)
    P = np.asarray(p, dtype=float)
    if P.ndim == 1:
        P = _as_vector(P, 3, "p")
        return T[:3, :3] @ P + T[:3, 3]
    if P.ndim != 2 or P.shape[1] != 3:
        raise InputError(f"p must have shape (3,) or (N, 3), got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InputError("p contains non-finite values")
    return P @ T[:3, :3].T + T[:3, 3]


def transform_vector(T, v) -> np.ndarray:
    """Free vector (direction): only rotated, ``C v``."""
    T = _as_transform(T)
    return T[:3, :3] @ _as_vector(v, 3, "v")


def transform_to_pin(T):
    """4x4 homogeneous matrix -> ``pinocchio.SE3``."""
    import pinocchio as pin

    T = _as_transform(T)
    return pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())


def transform_from_pin(M) -> np.ndarray:
    """``pinocchio.SE3`` -> 4x4 homogeneous matrix."""
    return _as_transform(np.array(M.homogeneous), "M")
