"""Formulations: what the variables are (qdot for IDK; udot, F, tau for inverse dynamics / OSC)."""

from .idk import IKResult, IKSolver, assemble_level, solve_ik

__all__ = ["IKSolver", "IKResult", "solve_ik", "assemble_level"]
