"""Solvers: the plan's solver (wbc.solvers.qp), the strict-priority reference hierarchy
(wbc.solvers.hqp), the one QP back-end layer both use (wbc.solvers.backends) and closed-form
equality-only solvers."""

from .backends import QPBackend, QPResult, QPSettings, backend_names, make_backend
from .hqp import HierarchicalQP, LevelRows

__all__ = ["HierarchicalQP", "LevelRows", "QPBackend", "QPResult", "QPSettings",
           "backend_names", "make_backend"]
