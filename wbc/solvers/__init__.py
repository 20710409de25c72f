"""Solvers: the strict-priority hierarchical QP and closed-form equality-only solvers."""

from .hqp import HierarchicalQP, HQPResult, LevelReport, LevelRows

__all__ = ["HierarchicalQP", "HQPResult", "LevelReport", "LevelRows"]
