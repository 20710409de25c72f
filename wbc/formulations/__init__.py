"""Formulations: what the variables are (qdot for IDK; udot, F, tau for inverse dynamics / OSC)."""

from .base import Formulation
from .idk import IKSolver, assemble_level, solve_ik
from .inverse_dynamics import InverseDynamics

__all__ = ["Formulation", "IKSolver", "InverseDynamics", "solve_ik", "assemble_level"]
