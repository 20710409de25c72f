"""Closed-form control laws: a torque (or a Solution) from the state by a formula, no QP.

* :mod:`wbc.control_laws.joint_space` - joint impedance and computed torque (docs/theory.md §6.1, §6.2);
* :mod:`wbc.control_laws.operational_space` - single-frame operational space control and hybrid
  motion/force control (docs/theory.md §6.3 - §6.5, §6.8);
* :mod:`wbc.control_laws.floating_base` - the support-consistent projection, impacts and the
  closed-form floating-base OSC (docs/theory.md §5.4, §6.6, §6.7).

The optimisation formulations (their answer the solution of a QP hierarchy, with a status) are in
:mod:`wbc.formulations`; the equality-only least-squares solvers these laws use (pseudo-inverses)
are :mod:`wbc.solvers.closed_form`.
"""
