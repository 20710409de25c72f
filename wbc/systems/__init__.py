"""Non-manipulator systems: wheeled bases, multirotors, fixed-wing aircraft, DC motors.

Submodules (import them explicitly; nothing heavy is imported here):

* :mod:`wbc.systems.wheeled` -- unicycle / differential drive / bicycle
  kinematics, Kanayama tracking, no-slip rows for IDK (docs/theory.md §12).
* :mod:`wbc.systems.multirotor` -- quadrotor allocation, simulator,
  attitude / altitude / position control, hover power (docs/theory.md §11.1).
* :mod:`wbc.systems.fixed_wing` -- aircraft forces, 12-state simulator, trim,
  coordinated-turn autopilot (docs/theory.md §11.2).
* :mod:`wbc.systems.actuators` -- DC motor and decentralized joint control
  (docs/theory.md §10.1-§10.2).

Frames: multirotor and fixed-wing use NED world / FRD body (z down) and ZYX
Tait-Bryan angles; wheeled systems use a planar x-y world with CCW heading.
"""

from . import actuators, fixed_wing, multirotor, wheeled

__all__ = ["actuators", "fixed_wing", "multirotor", "wheeled"]
