"""Joint limits as inequalities (hard constraints at level 0 by default).

Velocity level (IDK, one step dt ahead)::

    max(-v_max, g_p (q_lo - q) / dt) <= qdot_j <= min(v_max, g_p (q_hi - q) / dt)

Acceleration level (one step ahead with a viability margin): the joint must reach no further than
its limit after this step *and* be able to stop with deceleration ``a_max`` from there::

    q + v dt + 1/2 a dt^2 <= q_hi   and   v + a dt <= sqrt(2 a_max (q_hi - q - v dt))  (mirror for q_lo)
    -v_max <= v + a dt <= v_max

Each of the two classes declares what its rows are (:attr:`JointLimits.limit_declaration`, a
:class:`LimitDeclaration`: the kind of law and the arrays it reads), which the compiled plan
(wbc/plan.py ``_limit_blocks``) and the kernel's binding (wbc/kernel.py) read instead of the class
and its field names; the kernel's fill of these rows is held to :meth:`JointLimits.velocity_bounds`
/ ``acceleration_bounds`` by tests/test_kernel.py.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass

import numpy as np

from .._validate import boolean, real, robot_model, scalar
from ..errors import InputError
from ..model.robot import RobotModel
from .base import Constraint


#: the laws of a :class:`LimitDeclaration` (its ``kind``): position (and velocity) limits with the
#: viability bound, or velocity limits alone
POSITION_LIMITS, VELOCITY_LIMITS = "position", "velocity"


@dataclass(frozen=True, slots=True, eq=False)
class LimitDeclaration:
    """What a built-in joint-limit constraint's rows read: its law and the arrays themselves (the
    constraint's own objects, so an in-place edit of them is read; assigning one of the constraint's
    declared attributes builds a new declaration, :class:`_Declared`).

    Attributes:
        kind: POSITION_LIMITS (:class:`JointLimits`) or VELOCITY_LIMITS (:class:`JointVelocityLimits`).
        idx: the limited joints' entries past the floating base (int): of q (position limits) and of
            v (both kinds; a velocity limit reads no q).
        vidx: their entries of v past the base (``idx`` itself for velocity limits; it differs from
            ``idx`` only behind an unbounded revolute (cos, sin) joint).
        vmax: (len(idx),) velocity bounds (rad/s | m/s).
        lo, hi: (len(idx),) position bounds (rad | m), margins applied; None for velocity limits.
        gain: the fraction of the distance to a limit closed per step (0 for velocity limits).
        a_max: the braking deceleration of the viability bound (rad/s^2; 0 for velocity limits).
    """

    kind: str
    idx: np.ndarray
    vidx: np.ndarray
    vmax: np.ndarray
    lo: np.ndarray | None
    hi: np.ndarray | None
    gain: float
    a_max: float

    @property
    def arrays(self) -> tuple:
        """The arrays a compiled fill binds: (idx, vmax) and, for position limits, (lo, hi)."""
        return (self.idx, self.vmax) if self.lo is None else (self.idx, self.vmax, self.lo, self.hi)

    @property
    def q_is_v(self) -> bool:
        """Whether q and v share the joints' indices (a compiled fill indexes them alike)."""
        return self.vidx is self.idx or bool(np.array_equal(self.idx, self.vidx))


def _own_law(obj, cls) -> bool:
    """Whether ``obj``'s bounds are ``cls``'s (a subclass that overrides them declares nothing)."""
    t = type(obj)
    return t.velocity_bounds is cls.velocity_bounds and t.acceleration_bounds is cls.acceleration_bounds


_UNBUILT = object()  # (a declaration not built since the declared attributes last changed)
#: the attributes a LimitDeclaration reads
_DECLARED = frozenset({"idx", "vidx", "vmax", "lo", "hi", "gain", "a_max"})


class _Declared(Constraint):
    """A constraint whose :attr:`limit_declaration` is built once and again only after one of the
    declared attributes is assigned (the kernel reads it every tick: a cached record costs one
    attribute read, a new one 3 us)."""

    _decl = _UNBUILT

    def __setattr__(self, name: str, value) -> None:
        object.__setattr__(self, name, value)
        if name in _DECLARED:
            object.__setattr__(self, "_decl", _UNBUILT)

    @property
    def limit_declaration(self) -> LimitDeclaration | None:
        """Its rows' declaration (:class:`LimitDeclaration`), or None for a subclass that overrides
        the bounds (its rows are its own methods')."""
        d = self._decl
        if d is _UNBUILT:
            d = self._decl = self._declare()
        return d

    @abstractmethod
    def _declare(self) -> LimitDeclaration | None:
        """The declaration of the current attributes (None: the rows are the methods' own)."""


class JointLimits(_Declared):
    """Joint position (and velocity) limits of the actuated joints with finite limits."""

    def __init__(self, robot: RobotModel, *, name: str = "joint_limits", gain: float = 0.5,
                 velocity: bool = True, a_max: float | None = None, margin: float = 0.0):
        """``gain`` in (0, 1] (the fraction of the distance to a limit closed per step), ``a_max`` > 0
        (rad/s^2, the braking deceleration of the viability bound, default 50), ``margin`` >= 0 (rad | m,
        kept from each limit; it must leave every limited joint a non-empty range), ``velocity``: also
        bound |qdot| by the model's velocity limits. Bad values raise :class:`InputError` naming the task."""
        super().__init__(name)
        who = f"constraint {name!r}"
        self.robot = robot_model(robot, who)
        gain = scalar(gain, f"{who} gain", positive=True)
        if gain > 1.0:
            raise InputError(f"{who}: gain must be in (0, 1] (a fraction of the distance to the limit), got {gain}")
        margin = scalar(margin, f"{who} margin", nonnegative=True)
        a_max = 50.0 if a_max is None else scalar(a_max, f"{who} a_max", positive=True)
        velocity = boolean(velocity, f"{who} velocity", error=InputError)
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
        empty = self.vidx[self.lo > self.hi]
        if empty.size:
            raise InputError(f"{who}: margin {margin} leaves no room between the limits of joints "
                             f"{[robot.joint_names[i] for i in empty]}")
        self.vmax = np.where(np.isfinite(robot.v_limit[self.vidx]), robot.v_limit[self.vidx], 1e3) \
            if velocity else np.full(self.idx.size, 1e3)
        self.gain = gain
        self.a_max = a_max
        self.C = np.zeros((self.idx.size, robot.nv))
        self.C[np.arange(self.idx.size), robot.nb + self.vidx] = 1.0

    def _declare(self) -> LimitDeclaration | None:
        """POSITION_LIMITS on its arrays (None: a subclass with its own bounds)."""
        if not _own_law(self, JointLimits):
            return None
        return LimitDeclaration(POSITION_LIMITS, self.idx, self.vidx, self.vmax, self.lo, self.hi, self.gain,
                                self.a_max)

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


class JointVelocityLimits(_Declared):
    """|qdot_j| <= v_max (velocity level) / |v + a dt| <= v_max (acceleration level)."""

    def __init__(self, robot: RobotModel, *, name: str = "joint_velocity_limits", v_max=None):
        """``v_max``: > 0 (rad/s | m/s), one value or one per actuated joint, inf = no limit; default the
        model's velocity limits. Bad values raise :class:`InputError` naming the constraint."""
        super().__init__(name)
        who = f"constraint {name!r}"
        self.robot = robot_model(robot, who)
        if v_max is None:
            vmax = robot.v_limit
        else:
            vmax = real(v_max, f"{who} v_max")
            if vmax.ndim == 0:
                vmax = np.full(robot.na, float(vmax))
            if vmax.shape != (robot.na,):
                raise InputError(f"{who}: v_max must be one value or {robot.na} (one per actuated joint), "
                                 f"got shape {vmax.shape}")
            if np.any(np.isnan(vmax)) or np.any(vmax <= 0):
                raise InputError(f"{who}: v_max must be > 0 (inf: no limit), got {vmax.tolist()}")
        self.idx = np.flatnonzero(np.isfinite(vmax))
        self.vmax = np.asarray(vmax, float)[self.idx]
        self.C = np.zeros((self.idx.size, robot.nv))
        self.C[np.arange(self.idx.size), robot.nb + self.idx] = 1.0
        self.nb = robot.nb

    def _declare(self) -> LimitDeclaration | None:
        """VELOCITY_LIMITS on its arrays (None: a subclass with its own bounds)."""
        if not _own_law(self, JointVelocityLimits):
            return None
        return LimitDeclaration(VELOCITY_LIMITS, self.idx, self.idx, self.vmax, None, None, 0.0, 0.0)

    def velocity_bounds(self, robot: RobotModel, dt: float):
        return self.C, -self.vmax, self.vmax

    def acceleration_bounds(self, robot: RobotModel, dt: float):
        v = robot.v[self.nb + self.idx]
        return self.C, (-self.vmax - v) / dt, (self.vmax - v) / dt
