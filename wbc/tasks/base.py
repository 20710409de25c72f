"""The abstract task: an error, a Jacobian and a drift, read from the cached robot model.

A task with error e (target minus current, size m), Jacobian J (m x nv) and drift J-dot*v yields
linear rows for whichever level it is put on:

* velocity level (inverse differential kinematics, docs/theory.md §3.1-§3.5)::

      J qdot = v_ref + K e                                   (K: ``gain``, 1/s)

* acceleration level (OSC / inverse dynamics, docs/theory.md §6)::

      J udot = a_ref + Kp e + Kd (v_ref - J v) - J-dot v     (Kp, Kd: ``kp``, ``kd``)

The formulation (IDK, OSC, inverse dynamics) decides what the variables are; the same task object
serves all of them. ``mask`` selects rows (axes), ``weight`` weights them inside a level.

A built-in task declares its ``feature`` (wbc/tasks/features.py: a frame's pose / position /
orientation, the CoM, joints): e, J and J-dot v are then the feature's, read from the robot's cache
(the ``compute_*`` below); a user's own Task has no feature and implements the three ``compute_*``.
The two laws above are written twice, once per task here (:meth:`Task.velocity_rows`,
:meth:`Task.acceleration_rows`) and once vectorised over every built-in task of a compiled plan
(wbc/plan.py ``_fill_builtin``, from the index arrays that ``compile_plan`` derives from the same
feature declarations; the C++ kernel executes those arrays too): tests/test_plan.py
``test_plan_rows_equal_python_rows`` holds the plan's rows to these to 1e-12, tests/test_features.py
holds the features to Pinocchio.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .._validate import per_axis, vector
from ..errors import ConfigError, InputError
from ..model.robot import RobotModel
from .features import Feature

F64 = np.dtype(np.float64)  # (the cheap checks compare dtypes by identity: 30 ns)
_isfinite = math.isfinite
_MAX = 1.7976931348623157e308  # the largest finite float64


def read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (``a`` itself stays writable for its owner)."""
    v = a.view()
    v.flags.writeable = False
    return v


@dataclass(frozen=True, slots=True, eq=False)
class RowDeclaration:
    """Which of a task's ``full_dim`` axes give rows, as a compiled plan reads them (wbc/plan.py):
    ``axes`` the selected axes (ascending indices, from the mask), ``full`` every axis selected (the
    rows are the axes themselves: no selection copies). A new declaration with each mask.

    With it the plan reads only public state of a task: this declaration, the gains and weights
    (``weight``, ``kp``, ``kd``, ``gain``), the targets (``linear_target()``, ``target_rotation()``),
    the reference derivatives (``v_ref``, ``a_ref``) and the version counters
    (``param_version``, ``reference_version``, ``derivative_version``, ``structure_version``)."""

    axes: np.ndarray
    full: bool


class Task(ABC):
    """Base class of equality tasks (objectives). A built-in task sets :attr:`feature` and its
    ``target``; a subclass without a feature implements the three ``compute_*``."""

    #: what the rows read (wbc/tasks/features.py), set by a built-in task's constructor: its error,
    #: Jacobian and drift (the ``compute_*``) and the compiled plan's rows follow from it. None: a
    #: user's own task (a Python entry of the plan: its ``compute_*`` or ``*_rows`` methods)
    feature: Feature | None = None
    #: which variable block the rows act on: "motion" (qdot / udot) or "force" (contact forces)
    space: str = "motion"
    _full: bool = False  # set by set_mask: every row selected (no fancy-index copies)
    #: the robot a built-in task was built for (formulations refuse a task of another robot)
    robot: RobotModel | None = None
    #: version counters read by the compiled plan (wbc/plan.py): a changed gain or weight
    #: (``param_version``), target or reference derivative (``reference_version``; the derivatives
    #: v_ref, a_ref alone also advance ``derivative_version``) is copied into the plan's rows; a
    #: changed mask (``structure_version``) recompiles it. Read only: the setters, the properties and
    #: :meth:`edit_references` advance them (a subclass's own target setter calls
    #: :meth:`target_changed`).
    param_version: int = 0
    reference_version: int = 0
    derivative_version: int = 0
    _sver: int = 0
    #: the selected axes (:class:`RowDeclaration`; set by :meth:`set_mask`)
    rows_declaration: RowDeclaration
    _editor: "_ReferenceEditor | None" = None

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
        self._e = np.zeros(dim)  # (the error buffer of a feature task's compute_error)
        self._v_ref = np.zeros(dim)
        self._a_ref = np.zeros(dim)
        self.v_ref = read_only(self._v_ref)  # (set_reference_derivatives / edit_references write them)
        self.a_ref = read_only(self._a_ref)

    # --------------------------------------------------------------- gains and weights
    def _param(self, value, what: str) -> np.ndarray:
        """A gain or weight as a new float64 array of ``full_dim`` entries, each finite and >= 0.

        The cheap path (1.5 us for a scalar, 3 us for a vector, against 33-41 us for the full check;
        CPU time on a shared 2-core machine, benchmarks/target_setters.py): a Python float or int or
        a numpy float64 in [0, max float], or a float64 ndarray of ``(full_dim,)`` whose entries
        are >= 0 and finite. Anything else gets the full check (:func:`wbc._validate.per_axis`),
        which converts it or raises an :class:`~wbc.errors.InputError` naming the task and the
        setter. A new array each time (not a write into the old one): an array read from the
        property before keeps its values."""
        t = type(value)
        if t is float or t is int or t is np.float64:
            if 0.0 <= value <= _MAX:  # (False for NaN)
                a = np.empty(self.full_dim)
                a.fill(value)
                self.param_version += 1
                return a
        elif t is np.ndarray and value.dtype is F64 and value.shape == (self.full_dim,):
            v = value.tolist()
            if _isfinite(sum(v)) and min(v) >= 0.0:
                self.param_version += 1
                return value.copy()
        a = per_axis(value, self.full_dim, f"task {self.name!r} {what}")
        self.param_version += 1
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

    @property
    def structure_version(self) -> int:
        """Advanced by each :meth:`set_mask` (a compiled plan's structure key holds it)."""
        return self._sver

    def target_changed(self) -> None:
        """Mark the target as changed (every target setter calls it)."""
        self.reference_version += 1

    def _writable_target(self):
        """The target object that :meth:`edit_references` hands out (its writable buffer)."""
        return self._target

    def edit_references(self) -> "_ReferenceEditor":
        """Write the target, v_ref and a_ref in place (no allocation, no checks per element)::

            with task.edit_references() as (target, v_ref, a_ref):
                trajectory.evaluate(t, out=(target, v_ref, a_ref))

        The public ``target``, ``v_ref`` and ``a_ref`` arrays are read-only views (an in-place write
        raises instead of going unnoticed by the compiled plan); leaving the block tells the plan.
        (Values are not checked here, per tick: a non-finite one makes the next solve fail with the
        task named.) The editor is built once per task: a planning tick allocates nothing for it."""
        if self._editor is None:  # (built lazily: a subclass sets its target after Task.__init__)
            self._editor = _ReferenceEditor(self)
        return self._editor

    # --------------------------------------------------------------- e, J, J-dot v
    def compute_error(self, robot: RobotModel) -> np.ndarray:
        """e = target (-) current, size ``full_dim``: the feature's error against ``target``
        (:meth:`wbc.tasks.features.FrameFeature.error` etc.; the task's buffer, rewritten each call, or
        for an orientation a new array).

        Raises:
            ConfigError: a task without a feature that does not implement it."""
        return self._declared("compute_error").error(robot, self.target, self._e)

    def compute_jacobian(self, robot: RobotModel) -> np.ndarray:
        """J (full_dim x nv) with e-dot = -J v + (reference rate): the feature's (LOCAL_WORLD_ALIGNED
        for frames; the robot's cached array or a view of it: read only).

        Raises:
            ConfigError: a task without a feature that does not implement it."""
        return self._declared("compute_jacobian").jacobian(robot)

    def compute_drift(self, robot: RobotModel) -> np.ndarray:
        """J-dot v (full_dim): the feature's (the classical acceleration at zero u-dot for frames).

        Raises:
            ConfigError: a task without a feature that does not implement it."""
        return self._declared("compute_drift").drift(robot)

    def _declared(self, method: str):
        """The task's feature, for its ``method``; a ConfigError naming both when it has none."""
        f = self.feature
        if f is None:
            raise ConfigError(f"task {self.name!r} ({type(self).__name__}) declares no feature and does not "
                              f"implement {method}: a Task subclass without a feature (wbc/tasks/features.py) "
                              "implements compute_error, compute_jacobian and compute_drift")
        return f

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
        self.rows_declaration = RowDeclaration(read_only(self._rows), self._full)
        self._sver += 1
        self.param_version += 1
        self.reference_version += 1
        self.derivative_version += 1

    def _checked(self, x, buf: np.ndarray, what: str):
        """``x`` ready to be copied into ``buf`` (a reference buffer of the task's, 1-D).

        The cheap check: a float64 ``np.ndarray`` of ``buf``'s shape whose entries are finite
        passes as it is. Finite entries: their Python-float sum is finite (a NaN or an inf makes the
        sum NaN or inf; a finite vector whose sum overflows goes on to the full check, which
        accepts it). ``x.tolist()`` and ``sum`` cost 0.55 us on a 3-vector, ``np.isfinite(x).all()``
        2-10 us (numpy 2.4 on this machine: a ufunc call and a reduction). Anything else gets the
        full check (:func:`wbc._validate.vector`): converted (a list), or an
        :class:`~wbc.errors.InputError` naming the task, ``what`` (the setter and its argument),
        the expected size and what was received."""
        if type(x) is np.ndarray and x.dtype is F64 and x.shape == buf.shape and _isfinite(sum(x.tolist())):
            return x
        return vector(x, buf.shape[0], f"task {self.name!r} {what}")

    def set_reference_derivatives(self, velocity=None, acceleration=None) -> None:
        """Feed-forward velocity and acceleration of the reference (``full_dim`` each; None keeps
        the current one).

        Raises:
            InputError: a value that is not ``full_dim`` finite real numbers (the task is left
                unchanged).
        """
        self._set_refs(velocity, acceleration, "set_reference_derivatives")

    def _set_vector_target(self, x, velocity, acceleration, what: str) -> None:
        """``set_target`` of a task whose target is the 1-D buffer ``_target``: check ``x`` and the
        derivatives, then copy them and mark the references changed (a refused value changes
        nothing). 1-2 us for float64 ndarrays of the right size (:meth:`_checked`)."""
        buf = self._target
        # (the cheap check of _checked, inlined: a Python call is 0.1-0.2 us of the 2 us)
        if not (type(x) is np.ndarray and x.dtype is F64 and x.shape == buf.shape and _isfinite(sum(x.tolist()))):
            x = vector(x, buf.shape[0], f"task {self.name!r} {what}")
        if velocity is None and acceleration is None:
            self.reference_version += 1
        else:
            self._set_refs(velocity, acceleration, "set_target")
        buf[...] = x  # (0.5 us; np.copyto 0.75 us on a 3-vector)

    def _set_refs(self, velocity, acceleration, method: str) -> None:
        """Check both derivatives, then copy them (a refused one changes neither) and mark the
        references changed (the plan copies them on its next fill)."""
        v, a, vb, ab = velocity, acceleration, self._v_ref, self._a_ref
        # (the cheap check of _checked, inlined: 0.15 us a call saved on each)
        if v is not None and not (type(v) is np.ndarray and v.dtype is F64 and v.shape == vb.shape
                                  and _isfinite(sum(v.tolist()))):
            v = vector(v, vb.shape[0], f"task {self.name!r} {method}(velocity)")
        if a is not None and not (type(a) is np.ndarray and a.dtype is F64 and a.shape == ab.shape
                                  and _isfinite(sum(a.tolist()))):
            a = vector(a, ab.shape[0], f"task {self.name!r} {method}(acceleration)")
        if v is not None:
            vb[...] = v
        if a is not None:
            ab[...] = a
        self.reference_version += 1
        self.derivative_version += 1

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


class _ReferenceEditor:
    """The context manager of :meth:`Task.edit_references` (a class: a generator-based one
    allocated ~300 B per use, measured by the planning tick's tracemalloc test)."""

    __slots__ = ("task", "refs")

    def __init__(self, task: Task):
        self.task = task
        self.refs = (task._writable_target(), task._v_ref, task._a_ref)

    def __enter__(self):
        t = self.task
        tg = t._writable_target()
        if tg is not self.refs[0]:  # (a pose task's SE3 is replaced by set_target)
            self.refs = (tg, t._v_ref, t._a_ref)
        return self.refs

    def __exit__(self, *exc) -> bool:
        self.task.reference_version += 1
        self.task.derivative_version += 1
        return False


class Constraint(ABC):
    """Base class of inequality rows l <= C x <= u on the motion block (limits)."""

    space: str = "motion"
    robot: RobotModel | None = None  # the robot a built-in constraint was built for
    #: a constraint whose row count varies from tick to tick (collision pairs inside their
    #: influence distance) gives its largest row count here: the compiled plan reserves that many
    #: rows and leaves the unused ones inactive. None: the row count is constant.
    max_rows: int | None = None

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
