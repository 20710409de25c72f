"""The abstract task: an error, a Jacobian and a drift, read from the cached robot model.

A task with error e (target minus current, size m), Jacobian J (m x nv) and drift J-dot*v yields
linear rows for whichever level it is put on:

* velocity level (inverse differential kinematics, seed 000 §2.5-§2.8)::

      J qdot = v_ref + K e                                   (K: ``gain``, 1/s)

* acceleration level (OSC / inverse dynamics, seed 000 §5)::

      J udot = a_ref + Kp e + Kd (v_ref - J v) - J-dot v     (Kp, Kd: ``kp``, ``kd``)

The formulation (IDK, OSC, inverse dynamics) decides what the variables are; the same task object
serves all of them. ``mask`` selects rows (axes), ``weight`` weights them inside a level.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .._validate import per_axis, vector
from ..errors import InputError
from ..model.robot import RobotModel




class Task(ABC):
    """Base class of equality tasks (objectives). Subclasses implement the three ``compute_*``."""

    #: which variable block the rows act on: "motion" (qdot / udot) or "force" (contact forces)
    space: str = "motion"
    _full: bool = False  # set by set_mask: every row selected (no fancy-index copies)
    #: the robot a built-in task was built for (formulations refuse a task of another robot)
    robot: RobotModel | None = None
    # version counters read by the compiled plan (wbc/plan.py): a changed gain or weight (_pver),
    # target or reference derivative (_rver) is copied into the plan's rows; a changed mask
    # (_sver) recompiles it. Set them through the setters and properties, not by writing arrays.
    _pver: int = 0
    _rver: int = 0
    _sver: int = 0

    def __init__(
        self,
        name: str,
        dim: int,
        *,
        gain: float | np.ndarray = 1.0,
        kp: float | np.ndarray = 100.0,
        kd: float | np.ndarray | None = None,
        weight: float | np.ndarray = 1.0,
        mask: np.ndarray | list[bool] | None = None,
    ):
        self.name = name
        self.full_dim = dim
        self.gain = gain
        self.kp = kp
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else kd
        self.weight = weight
        self.set_mask(mask)
        self.v_ref = np.zeros(dim)
        self.a_ref = np.zeros(dim)

    # --------------------------------------------------------------- gains and weights
    def _param(self, value, what: str) -> np.ndarray:
        a = per_axis(value, self.full_dim, f"task {self.name!r} {what}")
        if np.any(a < 0):
            raise InputError(f"task {self.name!r}: {what} must be >= 0, got {value}")
        self._pver += 1
        return a

    @property
    def gain(self) -> np.ndarray:
        """Velocity-level gain K (1/s), per axis."""
        return self._gain

    @gain.setter
    def gain(self, value) -> None:
        self._gain = self._param(value, "gain")

    @property
    def kp(self) -> np.ndarray:
        """Acceleration-level stiffness Kp (1/s^2), per axis."""
        return self._kp

    @kp.setter
    def kp(self, value) -> None:
        self._kp = self._param(value, "kp")

    @property
    def kd(self) -> np.ndarray:
        """Acceleration-level damping Kd (1/s), per axis (default 2 sqrt(Kp): critical damping)."""
        return self._kd

    @kd.setter
    def kd(self, value) -> None:
        self._kd = self._param(value, "kd")

    @property
    def weight(self) -> np.ndarray:
        """Row weights inside the task's level (>= 0), per axis."""
        return self._weight

    @weight.setter
    def weight(self, value) -> None:
        self._weight = self._param(value, "weight")

    def _touch_target(self) -> None:
        """Mark the target as changed (called by every target setter)."""
        self._rver += 1

    # --------------------------------------------------------------- to implement
    @abstractmethod
    def compute_error(self, robot: RobotModel) -> np.ndarray:
        """e = target (-) current, size ``full_dim``."""

    @abstractmethod
    def compute_jacobian(self, robot: RobotModel) -> np.ndarray:
        """J (full_dim x nv) with e-dot = -J v + (reference rate)."""

    @abstractmethod
    def compute_drift(self, robot: RobotModel) -> np.ndarray:
        """J-dot v (full_dim)."""

    # --------------------------------------------------------------- common
    def set_mask(self, mask) -> None:
        if mask is None:
            self.mask = np.ones(self.full_dim, dtype=bool)
        else:
            m = np.asarray(mask, dtype=bool)
            if m.shape != (self.full_dim,):
                raise InputError(f"task {self.name!r}: mask must have {self.full_dim} entries, got {m.shape}")
            self.mask = m
        self._rows = np.flatnonzero(self.mask)
        self.dim = int(self._rows.size)
        self._full = self.dim == self.full_dim  # fast path: no row selection (no copies)
        self._sver += 1
        self._pver += 1
        self._rver += 1

    def set_reference_derivatives(self, velocity=None, acceleration=None) -> None:
        """Feed-forward velocity and acceleration of the reference (full_dim each)."""
        if velocity is not None:
            self.v_ref[:] = vector(velocity, self.full_dim, f"task {self.name!r} reference velocity")
        if acceleration is not None:
            self.a_ref[:] = vector(acceleration, self.full_dim, f"task {self.name!r} reference acceleration")
        self._rver += 1

    def velocity_rows(self, robot: RobotModel, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(J, v_ref + K e), masked. With the full mask J is the model's cached array (read only)."""
        J = self.compute_jacobian(robot)
        e = self.compute_error(robot)
        b = self.gain * e
        b += self.v_ref
        if self._full:
            return J, b
        r = self._rows
        return J[r], b[r]

    def acceleration_rows(self, robot: RobotModel, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(J, a_ref + Kp e + Kd (v_ref - J v) - J-dot v), masked. With the full mask J is the model's
        cached array (read only)."""
        J = self.compute_jacobian(robot)
        e = self.compute_error(robot)
        de = self.v_ref - J @ robot.v
        de *= self.kd
        b = self.kp * e
        b += self.a_ref
        b += de
        b -= self.compute_drift(robot)
        if self._full:
            return J, b
        r = self._rows
        return J[r], b[r]

    def row_weights(self) -> np.ndarray:
        return self.weight if self._full else self.weight[self._rows]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim})"


class Constraint(ABC):
    """Base class of inequality rows l <= C x <= u on the motion block (limits)."""

    space: str = "motion"
    robot: RobotModel | None = None  # the robot a built-in constraint was built for

    def __init__(self, name: str):
        self.name = name

    @abstractmethod
    def velocity_bounds(self, robot: RobotModel, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, l, u) on qdot."""

    @abstractmethod
    def acceleration_bounds(self, robot: RobotModel, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, l, u) on udot."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"
