"""The compiled kernel ``wbc._kernel``: the plan's fill in C++, and a one-call model pass.

:class:`PlanKernel` executes a compiled plan's fill (wbc/plan.py) in one C++ call per tick: the
gather of the frames and the rows of the built-in tasks (frame pose, position, orientation, CoM,
posture) and of the physics (contact motion, force Jacobian, dynamics, torque limits, friction,
force regularisation), in the same order of floating-point operations as the Python fill, which
stays the reference (``WBC_KERNEL=0`` selects it, see :func:`enabled`).

:func:`bind_hierarchy` binds the strict levels' per-tick work (wbc/solvers/lexicographic.py: the
equal-norm fill of DAQP's hierarchy, :func:`hierarchy_fill`, and the hard-row polish,
:func:`hierarchy_polish`; wbc/csrc/hierarchy.cpp).

:func:`model_update` gives RobotModel.update its one-call pass (the state checks, ``computeAllTerms``
and the copies of M, nle, g, b and the CoM).

:func:`gather` runs, in one C++ call on Pinocchio's own ``Model``/``Data``,

* ``computeAllTerms(q, v)`` (M symmetrised from its upper triangle, as the Python binding does) and
  ``updateFramePlacements``;
* for each frame id f_i of ``frame_ids``:

  - ``J[6i:6i+6] = J_f`` (6 x nv), the LOCAL_WORLD_ALIGNED frame Jacobian [linear; angular]:
    the frame origin's velocity in world axes is ``J_f v``;
  - ``pose[i] = (R[0,:], R[1,:], R[2,:], p)``, the world placement oMf (12 numbers, m);
  - ``acc[i] = J-dot_f v`` in LOCAL_WORLD_ALIGNED, the *classical* acceleration of the frame origin
    at zero generalized acceleration (``pin.getFrameClassicalAcceleration``: the spatial drift plus
    ``omega x v``), [linear (m/s^2); angular (rad/s^2)];

* ``M`` (nv x nv, full), ``nle = b + g`` (nv), ``com = c`` (3, m) and ``Jcom`` (3 x nv).

Every output is a preallocated float64 C-ordered array written in place. Every argument is checked at
the C++ boundary before any pointer is used (wbc/csrc/views.hpp: types, dtypes, dimensions, extents,
contiguity, writability, finiteness of q and v, frame ids in range, ``data`` created by ``model``);
the wrapper here raises what it reports as :class:`wbc.errors.InputError`.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass

import numpy as np
import pinocchio as pin  # loads libpinocchio_default and Boost.Python, which wbc._kernel links

from .errors import InputError

_IMPORT_ERROR = ""  # why wbc._kernel cannot be imported (empty when it can)
try:
    from . import _kernel
except ImportError as exc:  # a source checkout that was never built, or a broken build
    _kernel = None
    _IMPORT_ERROR = f"wbc._kernel (the compiled kernel) cannot be imported ({exc}); build it with " \
                    "`pip install .` (or `pip install -e .`) from the repository root"


def enabled() -> bool:
    """Whether compiled plans use the kernel: ``WBC_KERNEL=0`` selects the Python fill (the reference),
    ``WBC_KERNEL=1`` requires the kernel (ImportError when it is not built); unset, the kernel is used
    when it is built. Read when a plan is compiled."""
    flag = os.environ.get("WBC_KERNEL", "").strip()
    if flag == "0":
        return False
    if flag == "1" and _kernel is None:
        raise ImportError(_IMPORT_ERROR)
    return _kernel is not None


def model_update(model: pin.Model, data: pin.Data, q_buf: np.ndarray, v_buf: np.ndarray, M: np.ndarray,
                 nle: np.ndarray, g: np.ndarray, b: np.ndarray, com: np.ndarray, mass: float,
                 gravity: np.ndarray):
    """RobotModel.update's one-call pass bound to one robot when the kernel is enabled, else None.

    The pass (the state checks, computeAllTerms, M symmetrised, nle, g, b, com) is bound once to the
    robot's model, data and persistent buffers (``wbc._kernel.bind_model``: each checked once);
    the returned callable ``update(q, v, q_max, v_max, floating) -> int`` takes only what changes per
    call (0: done, 1: a state check failed, 2: M or nle not finite). Read when a robot is built (so
    ``WBC_KERNEL`` selects the model pass per robot and the fill per compiled plan).

    Raises:
        InputError: a buffer of the wrong dtype, shape or writability, or a mass that is not positive.
    """
    if not enabled():
        return None
    try:
        handle = _kernel.bind_model(model, data, q_buf, v_buf, M, nle, g, b, com, mass, gravity)
    except (TypeError, ValueError) as e:
        raise InputError(f"kernel.bind_model: {e}") from None
    return functools.partial(_kernel.update_model, handle)


def hierarchy_enabled() -> bool:
    """Whether :mod:`wbc.solvers.lexicographic` runs its fill and polish in the kernel: as
    :func:`enabled`, and the built kernel has them (one built before them has not)."""
    return enabled() and hasattr(_kernel, "bind_hierarchy")


def bind_hierarchy(G: np.ndarray, lo: np.ndarray, hi: np.ndarray, A: np.ndarray, a_lo: np.ndarray,
                   a_hi: np.ndarray, d: np.ndarray, hard_is_eq: np.ndarray, spec: np.ndarray, mh: int,
                   tols: np.ndarray):
    """The kernel's handle on a plan's row buffers (G, lo, hi) and a hierarchy layout's (A, a_lo,
    a_hi), for :func:`hierarchy_fill` and :func:`hierarchy_polish`: d the variables' scale (n, or
    empty), hard_is_eq the hard rows' equality mask (mh), spec one int64 row per soft level (eq0, me,
    M, dst, in0, p, srow, scol), tols (polish_tol, near_tol, hard_exact). Each array is checked once
    (dtype, shape, contiguity, every row range within what it indexes).

    Raises:
        InputError: an array or a range that does not fit."""
    _require()
    try:
        return _kernel.bind_hierarchy(G, lo, hi, A, a_lo, a_hi, d, hard_is_eq, spec, int(mh), tols)
    except (TypeError, ValueError) as exc:
        raise InputError(f"the strict levels' kernel: {exc}") from exc


def hierarchy_fill(handle) -> bool:
    """The bound plan's current rows into the bound layout (False: a level's equality rows are all
    zero)."""
    return _kernel.hierarchy_fill(handle)


def hierarchy_polish(handle, x: np.ndarray) -> int:
    """x (n, float64, written in place) moved onto the bound plan's hard rows: 0 unchanged, 1 moved,
    2 still missed by more than hard_exact (1 + |bound|)."""
    return _kernel.hierarchy_polish(handle, x)


def rows_finite(G: np.ndarray, lo: np.ndarray, hi: np.ndarray, sense: np.ndarray, max_row: float,
                big: float) -> bool:
    """Whether a plan's rows are within their bounds (wbc/plan.py check_finite's per-tick pass):
    every |G_ij| <= max_row, every equality row's target (sense 5) within max_row, lo >= -big and
    hi <= big, NaN failing each. (Only with the kernel built: plans with a kernel call it.)"""
    return _kernel.rows_finite(G, lo, hi, sense, max_row, big)


def _require() -> None:
    if _kernel is None:
        raise ImportError(_IMPORT_ERROR)


@dataclass(frozen=True)
class GatherBuffers:
    """The outputs of :func:`gather` for ``k`` frames of a model with ``nv`` velocity coordinates."""

    J: np.ndarray  # (6k, nv) LOCAL_WORLD_ALIGNED frame Jacobians, frame i in rows 6i..6i+5
    pose: np.ndarray  # (k, 12) R row-major, then p
    acc: np.ndarray  # (k, 6) classical acceleration at zero generalized acceleration [lin; ang]
    M: np.ndarray  # (nv, nv)
    nle: np.ndarray  # (nv,)
    com: np.ndarray  # (3,)
    Jcom: np.ndarray  # (3, nv)

    @classmethod
    def allocate(cls, nv: int, k: int) -> GatherBuffers:
        return cls(np.zeros((6 * k, nv)), np.zeros((k, 12)), np.zeros((k, 6)), np.zeros((nv, nv)),
                   np.zeros(nv), np.zeros(3), np.zeros((3, nv)))


def gather(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, frame_ids: np.ndarray,
           J: np.ndarray, pose: np.ndarray, acc: np.ndarray, M: np.ndarray, nle: np.ndarray,
           com: np.ndarray, Jcom: np.ndarray) -> None:
    """One Pinocchio pass at (q, v) and the per-frame terms, written into the given arrays.

    ``q`` (nq) and ``v`` (nv) are float64 arrays, ``frame_ids`` an int32 array of frame indices, the
    outputs preallocated float64 C-ordered arrays of the shapes in the module docstring (see
    :class:`GatherBuffers`). ``data`` is left as ``pin.computeAllTerms`` + ``pin.updateFramePlacements``
    leave it, so Python code that reads ``data`` afterwards sees the same state as on the Python path.

    The checks run in C++ before any pointer is used (they cost well under a microsecond, where the
    same checks in numpy would cost more than the pass itself); their error, naming the argument and
    what is wrong with it, is raised here as :class:`InputError`.
    """
    _require()
    try:
        _kernel.gather(model, data, q, v, frame_ids, J, pose, acc, M, nle, com, Jcom)
    except (TypeError, ValueError) as e:
        raise InputError(f"kernel.gather: {e}") from None


def gather_into(model: pin.Model, data: pin.Data, q, v, frame_ids, out: GatherBuffers) -> None:
    """:func:`gather` into the arrays of a :class:`GatherBuffers`."""
    gather(model, data, q, v, frame_ids, out.J, out.pose, out.acc, out.M, out.nle, out.com, out.Jcom)


#: the kernel's codes of a joint-limit block (wbc.plan.LimitBlock.kind; plan_fill.cpp's Limit::kind)
JOINT_LIMITS, JOINT_VELOCITY_LIMITS = 0, 1


def _i64(a: np.ndarray) -> np.ndarray:
    """An index array as the C-contiguous int64 the kernel reads (a view when it already is one)."""
    return np.ascontiguousarray(a, dtype=np.int64)


class PlanKernel:
    """The compiled fill of one plan (wbc/plan.py): ``fill`` is the twin of the Python path's
    ``gather`` + built-in task rows + ``_fill_physics`` (when ``plan.physics.filled``: whatever the
    contact set) + the rows of the joint limits (``plan.limit_blocks``: the plan decides which
    constraints these are, so this module imports no task class), in one C++ call.

    Binding converts what the plan keeps as Python objects into arrays once (orientation rows, 6D
    soles, friction blocks, joint-limit blocks: this object's attributes, the source "kernel") and
    hands the plan's records to C++, which reads every field through its one field table
    (wbc/csrc/plan_fill.cpp: "record.field", e.g. "tasks.sw" is ``plan.tasks.sw``) and checks each
    shape and each index against what it indexes. Each tick, :meth:`fill` copies what lives on the
    task, contact and limit objects (target rotations, ramp weights, Baumgarte anchors, force
    references, limit gains) into those arrays, then makes the one call. The caller syncs the tasks'
    gains and targets first (plan._sync_task) and fills the remaining Python entries
    (:attr:`py_constraints` and the plan's ``py_tasks``: a user's own tasks and constraints).
    """

    def __init__(self, plan, robot) -> None:
        _require()
        self._robot = robot
        self._bind(plan, robot)

    def _bind(self, plan, robot) -> None:
        """Convert what the plan keeps as Python objects into the kernel's own arrays, then bind every
        field by name (wbc/csrc/plan_fill.cpp's field table: "record.field" of the sources below)."""
        tk, ct, fr, fg = plan.tasks, plan.contact, plan.friction, plan.force_reg
        self.acc = plan.layout.level_kind == "acceleration"
        self._ori = [e for e in tk.entries if e.ori is not None]  # frame tasks with orientation rows
        self.ori = np.zeros((len(self._ori), 6), dtype=np.int64)
        for i, e in enumerate(self._ori):
            e0, e1, axes = e.ori.e0, e.ori.e1, e.ori.axes
            self.ori[i, :3] = e0, e1, e.slot
            self.ori[i, 3:3 + e1 - e0] = np.arange(3) if axes is None else axes
        self.ori_target = np.zeros((len(self._ori), 3, 3))
        index = {id(c): i for i, c in enumerate(ct.contacts)}
        self.sixd = np.array([(sj.slot, sj.f0) for sj in ct.soles], dtype=np.int64).reshape(-1, 2)
        # the soles' corners and friction parameters: copied from the contacts every tick (fill), as
        # the Python fill reads them every tick
        self.sixd_corners = np.zeros((len(ct.soles), 4, 3))
        self.fr6d = np.array([(sf.slot, sf.rows.start, sf.rows.stop, sf.col0, index[id(sf.contact)])
                              for sf in fr.soles], dtype=np.int64).reshape(-1, 5)
        self.fr6d_par = np.array([(sf.contact.mu, sf.contact.n_faces, sf.contact.f_min, sf.contact.f_max)
                                  for sf in fr.soles], dtype=float).reshape(-1, 4)
        self.reg_fref = np.zeros(fg.sw.shape[0])
        self._own_fref = fg.reference != "weight_share"
        self.weight_share = not self._own_fref
        self.has_kp = bool(ct.anchors)
        self.physics = plan.layout.physics.filled  # the plan's one decision (wbc.plan_records.PhysicsLayout)
        # joint limits (plan.limit_blocks: the built-in constraint classes, exactly, with their fixed
        # row count) run in C++ on their own arrays; every other constraint stays a Python entry
        self._limits = plan.limit_blocks
        native = {id(b.constraint) for b in self._limits}
        self.py_constraints = [e for e in plan.py_constraints if id(e.constraint) not in native]
        self.lim_par = np.zeros((len(self._limits), 2))
        self.lim_head = np.array([(b.kind, b.rows.start, b.rows.stop - b.rows.start) for b in self._limits],
                                 dtype=np.int64).reshape(-1, 3)
        sources = dict(plan=plan, layout=plan.layout, feat=plan.feat, tasks=tk, contact=ct, dyn=plan.dyn,
                       friction=fr, force_reg=fg, kernel=self, robot=robot)
        self._lim_arrays = []
        self._lim_decls = [b.constraint.limit_declaration for b in self._limits]  # (wbc/tasks/limits.py)
        for i, d in enumerate(self._lim_decls):
            arrays = d.arrays  # (idx, vmax[, lo, hi]: position limits)
            self._lim_arrays.append(arrays)
            sources[f"lim{i}_idx"], sources[f"lim{i}_vmax"] = arrays[0], arrays[1]
            if len(arrays) == 4:
                sources[f"lim{i}_lo"], sources[f"lim{i}_hi"] = arrays[2], arrays[3]
        try:
            self._handle = _kernel.bind_plan(sources, robot.model, robot.data)
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"kernel: cannot bind the plan: {e}") from None

    def _limits_rebound(self, decls: list) -> bool:
        """Whether a joint-limit constraint's declared arrays were replaced since binding (then rebind;
        a new declaration on the same arrays, e.g. a new gain, is kept as the bound one)."""
        for i, d in enumerate(decls):
            if d is not self._lim_decls[i]:
                if any(x is not y for x, y in zip(d.arrays, self._lim_arrays[i])):
                    return True
                self._lim_decls[i] = d
        return False

    def fill(self, plan, robot, dt: float) -> None:
        """This tick's built-in rows (``robot.update(q, v)`` has run; the tasks are synced)."""
        if robot is not self._robot:
            raise InputError("kernel: this plan was bound to another robot")
        decls = [b.constraint.limit_declaration for b in self._limits] if self._limits else ()  # tasks/limits.py
        if decls and self._limits_rebound(decls):
            self._bind(plan, robot)
        for i, e in enumerate(self._ori):
            np.copyto(self.ori_target[i], e.task.target_rotation())
        if self.physics:
            ct = plan.contact
            w = ct.cweights
            w[:] = [c.weight for c in ct.contacts]
            for a in ct.anchors:
                ct.anchor[a.rows] = a.contact.anchor
            for i, sj in enumerate(ct.soles):
                np.copyto(self.sixd_corners[i], sj.contact.corners)
            par = self.fr6d_par
            for i, sf in enumerate(plan.friction.soles):
                c = sf.contact
                if c.n_faces != par[i, 1]:
                    raise InputError(f"contact {c.name!r}: n_faces changed after its plan was compiled")
                par[i, 0], par[i, 2], par[i, 3] = c.mu, c.f_min, c.f_max
            if self._own_fref:
                ref = self.reg_fref
                for i, c in enumerate(ct.contacts):
                    ref[3 * i:3 * i + 3] = c.f_ref.reshape(-1, 3).sum(axis=0)
        if decls:
            par = self.lim_par
            for i, d in enumerate(decls):
                if self._limits[i].kind == JOINT_LIMITS:  # (velocity limits have no gain)
                    par[i, 0], par[i, 1] = d.gain, d.a_max
        try:
            _kernel.fill_plan(self._handle, robot.tau_limit, dt)
        except (TypeError, ValueError) as e:
            raise InputError(f"kernel: {e}") from None
