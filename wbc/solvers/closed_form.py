"""Closed-form solvers for equality-only stacks (docs/theory.md §3.1-§3.2, §3.3).

These are the textbook formulas, written plainly; the hierarchical QP reproduces them (tested).
"""

from __future__ import annotations

import numpy as np


def pinv(J: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Moore-Penrose pseudo-inverse J^+ = V Sigma^+ U^T (SVD; = J^T (J J^T)^-1 at full row rank)."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    keep = s > rtol * (s[0] if s.size else 1.0)
    inv = np.zeros_like(s)
    inv[keep] = 1.0 / s[keep]
    return (Vt.T * inv) @ U.T


def damped_pinv(J: np.ndarray, damping: float) -> np.ndarray:
    """Damped least squares J^T (J J^T + lambda^2 I)^-1 (docs/theory.md §3.1, §3.3), via the SVD:
    sigma_i -> sigma_i / (sigma_i^2 + lambda^2). Minimizes ||w - J qdot||^2 + lambda^2 ||qdot||^2."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    return (Vt.T * (s / (s * s + damping**2))) @ U.T


def weighted_pinv(J: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Weighted least squares (J^T W J)^+ J^T W (docs/theory.md §3.2): minimizes ||W^1/2 (w - J qdot)||^2,
    the minimum-norm solution among the minimizers."""
    sw = np.sqrt(np.asarray(W, float))
    return pinv(sw[:, None] * J) * sw[None, :]


def _pinv_floor(J: np.ndarray, rtol: float) -> np.ndarray:
    """Pseudo-inverse keeping singular values s > rtol * max(1, s_max): the rank decision of the
    hierarchical QP (a relative threshold alone would invert the ~1e-12 singular values that a
    task keeps after projection into a nullspace it nearly leaves, and blow the step up)."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    keep = s > rtol * max(1.0, s[0] if s.size else 0.0)
    inv = np.zeros_like(s)
    inv[keep] = 1.0 / s[keep]
    return (Vt.T * inv) @ U.T


def prioritized(tasks: list[tuple[np.ndarray, np.ndarray]], rtol: float = 1e-10) -> np.ndarray:
    """Recursive nullspace prioritization (docs/theory.md §3.2, §6):

        qdot_i = (J_i Nbar_i)^+ (w_i - J_i sum_{k<i} Nbar_k qdot_k),  qdot = sum_i Nbar_i qdot_i

    with Nbar_i the projector onto the nullspace of the stacked [J_1; ...; J_{i-1}], updated
    recursively as Nbar_{i+1} = Nbar_i - (J_i Nbar_i)^+ (J_i Nbar_i) (the projector onto
    null(J_i Nbar_i) within range(Nbar_i)). The rank of each projected J_i Nbar_i is decided with
    s > rtol * max(1, s_max), the rule of :class:`wbc.solvers.hqp.HierarchicalQP` (rank_tol):
    J_i Nbar_i has the singular values of the HQP's J_i Z_i, so both make the same rank decisions.
    """
    n = tasks[0][0].shape[1]
    qdot = np.zeros(n)
    N = np.eye(n)
    for J, w in tasks:
        JN = J @ N
        P = _pinv_floor(JN, rtol)
        qdot = qdot + N @ (P @ (w - J @ qdot))
        N = N - P @ JN
    return qdot
