"""Formulations: the control problem as a QP hierarchy, what its variables are (qdot for IDK; udot,
F, tau for inverse dynamics; udot, u for the actuated one; udot for the multi-objective OSC).

Each one's ``solve()`` returns a :class:`~wbc.solution.Solution` and reports a failure as its
status (never a raise: the convenience functions, :func:`~wbc.formulations.idk.solve_ik`, the
controllers' ``compute``, raise). :class:`IKSolver` and :class:`InverseDynamics` run on the
compiled plan (:mod:`wbc.plan`, :class:`~wbc.solvers.qp.PlanSolver`);
:class:`~wbc.formulations.actuated.ActuatedInverseDynamics` (rows B(q) u) and
:class:`~wbc.formulations.multi_objective.MultiObjectiveOSC` on the reference hierarchy
(:class:`~wbc.solvers.hqp.HierarchicalQP`). The closed-form control laws are :mod:`wbc.control_laws`.
"""

from .base import Formulation
from .idk import IKSolver, assemble_level, solve_ik
from .inverse_dynamics import InverseDynamics

__all__ = ["Formulation", "IKSolver", "InverseDynamics", "solve_ik", "assemble_level"]
