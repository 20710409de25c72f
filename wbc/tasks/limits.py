"""Joint limits as inequalities (hard constraints at level 0 by default).

Velocity level (IDK, one step dt ahead)::

    max(-v_max, g_p (q_lo - q) / dt) <= qdot_j <= min(v_max, g_p (q_hi - q) / dt)

Acceleration level (one step ahead with a viability margin): the joint must reach no further than
its limit after this step *and* be able to stop with deceleration ``a_max`` from there::

    q + v dt + 1/2 a dt^2 <= q_hi   and   v + a dt <= sqrt(2 a_max (q_hi - q - v dt))  (mirror for q_lo)
    -v_max <= v + a dt <= v_max
"""

from __future__ import annotations

import numpy as np

from ..model.robot import RobotModel
from .base import Constraint


class JointLimits(Constraint):
    """Joint position (and velocity) limits of the actuated joints with finite limits."""

    def __init__(self, robot: RobotModel, *, name: str = "joint_limits", gain: float = 0.5,
                 velocity: bool = True, a_max: float | None = None, margin: float = 0.0):
        super().__init__(name)
        self._qoff = 7 if robot.floating_base else 0
        # one-coordinate joints (revolute, prismatic): joint coordinate index (into q past the base)
        # and velocity index (into the joint velocities); an unbounded revolute joint (cos, sin) has
        # no position limit, and shifts every later coordinate by one against its velocity
        first = 2 if robot.floating_base else 1
        pairs = np.array([(jm.idx_q - self._qoff, jm.idx_v - robot.nb) for jm in robot.model.joints[first:]
                          if jm.nq == 1 and jm.nv == 1], dtype=int).reshape(-1, 2)
        lo, hi = robot.q_lower[pairs[:, 0]] + margin, robot.q_upper[pairs[:, 0]] - margin
        keep = np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 1e3)
        self.idx = pairs[keep, 0]   # joint coordinates (q past the base)
        self.vidx = pairs[keep, 1]  # joint velocities (v past the base)
        self.lo, self.hi = lo[keep], hi[keep]
        self.vmax = np.where(np.isfinite(robot.v_limit[self.vidx]), robot.v_limit[self.vidx], 1e3) \
            if velocity else np.full(self.idx.size, 1e3)
        self.gain = gain
        self.a_max = a_max if a_max is not None else 50.0
        self.C = np.zeros((self.idx.size, robot.nv))
        self.C[np.arange(self.idx.size), robot.nb + self.vidx] = 1.0

    def velocity_bounds(self, robot: RobotModel, dt: float):
        q = robot.q[self._qoff + self.idx]
        lo = np.maximum(-self.vmax, self.gain * (self.lo - q) / dt)
        hi = np.minimum(self.vmax, self.gain * (self.hi - q) / dt)
        return self.C, np.minimum(lo, hi), np.maximum(hi, lo)

    def acceleration_bounds(self, robot: RobotModel, dt: float):
        q = robot.q[self._qoff + self.idx]
        v = robot.v[robot.nb + self.vidx]
        # position after the step
        hi_p = 2.0 * (self.hi - q - v * dt) / dt**2
        lo_p = 2.0 * (self.lo - q - v * dt) / dt**2
        # viability: able to stop from the next state
        d_hi = np.maximum(self.hi - q - v * dt, 0.0)
        d_lo = np.maximum(q + v * dt - self.lo, 0.0)
        hi_v = (np.sqrt(2 * self.a_max * d_hi) - v) / dt
        lo_v = (-np.sqrt(2 * self.a_max * d_lo) - v) / dt
        hi_vm = (self.vmax - v) / dt
        lo_vm = (-self.vmax - v) / dt
        hi = np.minimum(np.minimum(hi_p, hi_v), hi_vm)
        lo = np.maximum(np.maximum(lo_p, lo_v), lo_vm)
        return self.C, np.minimum(lo, hi), np.maximum(hi, lo)


class JointVelocityLimits(Constraint):
    """|qdot_j| <= v_max (velocity level) / |v + a dt| <= v_max (acceleration level)."""

    def __init__(self, robot: RobotModel, *, name: str = "joint_velocity_limits", v_max=None):
        super().__init__(name)
        vmax = robot.v_limit if v_max is None else np.broadcast_to(np.asarray(v_max, float), (robot.na,))
        self.idx = np.flatnonzero(np.isfinite(vmax))
        self.vmax = np.asarray(vmax, float)[self.idx]
        self.C = np.zeros((self.idx.size, robot.nv))
        self.C[np.arange(self.idx.size), robot.nb + self.idx] = 1.0
        self.nb = robot.nb

    def velocity_bounds(self, robot: RobotModel, dt: float):
        return self.C, -self.vmax, self.vmax

    def acceleration_bounds(self, robot: RobotModel, dt: float):
        v = robot.v[self.nb + self.idx]
        return self.C, (-self.vmax - v) / dt, (self.vmax - v) / dt
