"""The compiled problem: a plan built once per structure and filled in place every tick.

A formulation (IDK, inverse dynamics) describes its problem as an ordered list of levels, each a
list of *row blocks*: equality rows ``A x = b`` (tasks, dynamics, contact motion, force
regularisation) and inequality rows ``lo <= C x <= hi`` (friction, torque and joint limits, user
constraints). :func:`compile_plan` turns that description into a :class:`Plan`, a plain data
structure of preallocated buffers and index arrays:

* ``G`` (m x n): every row of every level, level by level, the level's equality rows first; the
  equality rows are pre-multiplied by the square root of their weight (so the solver sees the
  weighted least-squares objective ``sum_i w_i (A_i x - b_i)^2 = ||G_i x - g_i||^2``);
* ``lo``, ``hi`` (m): bounds; an equality row has ``lo == hi == sqrt(w) b``;
* the frozen layout (:class:`~wbc.plan_records.PlanLayout`: n, the variable blocks, the level
  table ``level_start`` (L + 1) / ``level_neq`` / ``level_hard``, the row groups, the senses);
* one record per row block (wbc/plan_records.py), each holding its index arrays and preallocated
  buffers: ``feat`` (the gather: the Pinocchio frames read each tick, and ``Jfeat`` / ``drift`` /
  ``val``, one row per *feature*: 6 per frame, 3 for the CoM, 1 per actuated joint), ``tasks`` (the
  built-in task rows: rows of G ``dst`` from feature rows ``src``, per-row gains, weights, targets
  and reference derivatives, copied from the task objects only when they change), ``contact``,
  ``dyn``, ``friction`` and ``force_reg`` (the physics of the inverse dynamics), laid out by one
  :class:`PhysicsLayout` that the compile, this module's fill and the kernel's binding all read:
  every compiled row is filled, whatever the contact set (zero contacts included);
* a built-in task is one that declares a feature (``task.feature``, wbc/tasks/features.py: a
  frame's pose / position / orientation, the CoM, joints): the feature says which feature rows its
  rows read, its orientation and pose entries and its row group's code; the plan reads no task class;
* a contact declares its rows too (``contact.declaration``, wbc/tasks/contact.py: its motion
  feature's rows, the anchor gain, point force or sole corners, nf, its friction rows), and a
  joint-limit constraint its law and arrays (``limit_declaration``, wbc/tasks/limits.py, which the
  kernel fills natively): the plan reads no contact or limit class either;
* named entries (no positional tuples): the built-in tasks' :class:`~wbc.plan_records.TaskEntry`,
  a user's :class:`~wbc.plan_records.PyTaskEntry` / :class:`~wbc.plan_records.PyConstraintEntry`.

:func:`fill` executes the plan for the current model state: one gather of the frames, then a fixed
number of vectorised numpy operations (no per-row Python loop, no allocation of problem-sized
arrays). A user's own :class:`~wbc.tasks.base.Task` or :class:`~wbc.tasks.base.Constraint` fills
its rows through its Python methods (a *python entry* of the plan). The equations are those of
``docs/theory.md`` (tasks §3, contacts and dynamics §5-§6). This Python fill is the reference
implementation that a compiled kernel must reproduce.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .errors import InputError
from .kernel import JOINT_LIMITS, JOINT_VELOCITY_LIMITS, PlanKernel, rows_finite
from .kernel import enabled as kernel_enabled
from .model.robot import RobotModel
from .plan_records import (AnchorEntry, ComView, ContactRows, DynamicsRows, DynView, Features, ForceRegRows,
                           FrameView, FrictionRows, LevelTable, LimitBlock, OrientationRows, PhysicsLayout, Plan,
                           PlanLayout, PlanViews, PoseEntry, PyConstraintEntry, PyTaskEntry, RowGroup, Run, RunView,
                           SoleFriction, SoleJacobian, TaskEntry, TaskEntryViews, TaskRows, TorqueLimitView)
from .tasks.base import Constraint, Task
from .tasks.contact import POINT_FORCE, Contact, pyramid_coefficients, sole_force_map
from .tasks.features import ANGULAR, ComFeature, Feature, FrameFeature, JointFeature
from .tasks.limits import POSITION_LIMITS, VELOCITY_LIMITS

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
VELOCITY, ACCELERATION = "velocity", "acceleration"

# row-block codes (what fills a block of rows; see fill())
PY_TASK, PY_CONSTRAINT, FRAME_TASK, COM_TASK, POSTURE_TASK, CONTACT_MOTION, DYNAMICS, TORQUE_LIMITS, \
    FRICTION, FORCE_REG = range(10)
#: tie-break weight of every contact force variable (1/N^2): fixes a sole's internal corner forces,
#: which no row determines, at a cost 1e-5 of the force regularisation's default weight
FORCE_TIEBREAK = 1e-10
BIG = 1e20  # bound magnitude standing for "no bound" (the QP back ends take finite bounds)
#: the row-group code of a built-in task (one whose ``feature`` is set: the plan fills its rows from
#: that declaration, wbc/tasks/features.py), by the kind of its feature; a task without a feature is
#: a Python entry (PY_TASK: its own ``velocity_rows`` / ``acceleration_rows``)
TASK_CODE = {FrameFeature: FRAME_TASK, ComFeature: COM_TASK, JointFeature: POSTURE_TASK}
#: the kernel's code of a joint-limit block (wbc/kernel.py), by the kind of the constraint's
#: ``limit_declaration`` (wbc/tasks/limits.py)
LIMIT_CODE = {POSITION_LIMITS: JOINT_LIMITS, VELOCITY_LIMITS: JOINT_VELOCITY_LIMITS}


@dataclass(eq=False)
class LevelSpec:
    """One level of a formulation's problem, before compilation."""

    name: str
    hard: bool = False
    tasks: list[Task] = field(default_factory=list)
    constraints: list[Constraint] = field(default_factory=list)
    #: physics blocks of the inverse dynamics on this level (PHYSICS_BLOCKS: "dynamics",
    #: "contact_motion", "friction", "torque_limits", "force_reg"; which of them have rows for a given
    #: contact set and options: physics_layout)
    physics: list[str] = field(default_factory=list)


def _limit_blocks(py_constraints: list[PyConstraintEntry]) -> list[LimitBlock]:
    """The constraints that declare a joint-limit law (``limit_declaration``, wbc/tasks/limits.py:
    JointLimits, JointVelocityLimits) with a fixed row count: the kernel fills their rows from the
    declared arrays. A position limit whose joint coordinates are not its velocity indices (behind an
    unbounded revolute (cos, sin) joint) stays a Python entry: the kernel indexes q and v alike."""
    out = []
    for e in py_constraints:
        cn = e.constraint
        d = getattr(cn, "limit_declaration", None)  # (a user's Constraint declares none)
        if cn.max_rows is None and d is not None and d.q_is_v:
            out.append(LimitBlock(cn, e.rows, LIMIT_CODE[d.kind]))
    return out


#: the physics blocks a level may ask for (LevelSpec.physics)
PHYSICS_BLOCKS = ("dynamics", "contact_motion", "friction", "torque_limits", "force_reg")


def structure_key(levels: list[LevelSpec], contacts: list[Contact], extra: tuple = ()) -> tuple:
    """What forces a recompile: the items, their row counts (masks) and the options."""
    items = []
    for lv in levels:
        items.append((lv.name, lv.hard, tuple(lv.physics),
                      tuple([(id(t), t.dim, t.structure_version) for t in lv.tasks]),
                      tuple([id(c) for c in lv.constraints])))
    return (tuple(items), tuple([(id(c), c.nf) for c in contacts]), extra)


def physics_layout(levels: list[LevelSpec], contacts: list[Contact], *, acc: bool, nb: int, nv: int,
                   eliminate_tau: bool, torque_limits: bool) -> PhysicsLayout:
    """The physics blocks of a structure (see :class:`PhysicsLayout`); none at the velocity level.

    Raises:
        InputError: a level asks for a block that does not exist (a misspelt name would compile no row).
    """
    asked = {b for lv in levels for b in lv.physics}
    unknown = sorted(asked.difference(PHYSICS_BLOCKS))
    if unknown:
        raise InputError(f"unknown physics blocks {unknown}; known: {list(PHYSICS_BLOCKS)}")
    if not acc:
        return PhysicsLayout()
    nF = sum(c.nf for c in contacts)
    return PhysicsLayout(
        dynamics=(nb if eliminate_tau else nv) if "dynamics" in asked else 0,
        contact_motion=sum(c.declaration.motion_dim for c in contacts) if "contact_motion" in asked else 0,
        friction=len(contacts) if "friction" in asked else 0,
        torque_limits=nv - nb if ("torque_limits" in asked and torque_limits) else 0,
        force_reg=3 * len(contacts) if ("force_reg" in asked and nF) else 0,
        nF=nF)


def compile_plan(robot: RobotModel, levels: list[LevelSpec], contacts: list[Contact], *, level_kind: str,
                 dt: float, eliminate_tau: bool = True, torque_limits: bool = True,
                 force_reference: str = "weight_share", key: tuple = ()) -> Plan:
    """Build the plan of ``levels`` (its row layout, buffers and index arrays).

    Args:
        robot: the model, updated at the current state (a user's rows are evaluated once here).
        levels: the formulation's levels, hard ones first.
        contacts: the active contacts (acceleration level only; ignored at the velocity level).
        level_kind: ``"velocity"`` (x = q-dot) or ``"acceleration"`` (x = (u-dot, F[, tau])).
        dt: the control period (s) the constraints' bounds are evaluated with.
        eliminate_tau: the reduced form (tau recovered from the actuated rows) or the full form.
        torque_limits: whether the torque-limit rows exist.
        force_reference: ``"weight_share"`` or ``"contact"`` (the force regularisation's reference).
        key: the structure key the plan is cached under.

    Returns:
        The :class:`Plan`, its kernel bound when the compiled kernel is enabled.

    Raises:
        InputError: a user task's or constraint's rows do not have its declared shape
            (:func:`check_user_rows`), or a level names an unknown physics block.
    """
    acc = level_kind == ACCELERATION
    contacts = list(contacts) if acc else []
    layout = physics_layout(levels, contacts, acc=acc, nb=robot.nb, nv=robot.nv, eliminate_tau=eliminate_tau,
                            torque_limits=torque_limits)
    n, blocks = _variables(robot, contacts, acc, eliminate_tau)
    feat = _features(robot, levels, contacts)
    rows = _Rows(feat.slots, feat.com_row, feat.joint_row)
    for li, lv in enumerate(levels):
        _level_rows(rows, robot, li, lv, contacts, layout, acc, dt)
    check_user_rows(robot, rows.py_tasks, rows.py_constraints, acc, dt)
    G, lo, hi = np.zeros((rows.m, n)), np.zeros(rows.m), np.zeros(rows.m)
    sense = np.zeros(rows.m, dtype=np.int32)
    for s, neq in zip(rows.level_start, rows.level_neq):
        sense[s:s + neq] = 5
    forces = _force_blocks(G, rows, robot, contacts, eliminate_tau)
    fric = _friction_blocks(G, lo, hi, rows, contacts, blocks)
    plan = _assemble(robot, levels, contacts, key=key, level_kind=level_kind, n=n, blocks=blocks, G=G, lo=lo,
                     hi=hi, sense=sense, feat=feat, rows=rows, forces=forces, fric=fric, layout=layout,
                     eliminate_tau=eliminate_tau, torque_limits=torque_limits, force_reference=force_reference)
    plan.kernel = PlanKernel(plan, robot) if kernel_enabled() else None
    return plan


def _variables(robot: RobotModel, contacts: list[Contact], acc: bool, eliminate_tau: bool
               ) -> tuple[int, dict[str, slice]]:
    """The decision variables: (their count n, the named blocks: q-dot or u-dot, each contact's
    forces, tau in the full form)."""
    nv = robot.nv
    nF = sum(c.nf for c in contacts)
    n = nv + nF + (0 if (eliminate_tau or not acc) else robot.na)
    blocks = {("udot" if acc else "qdot"): slice(0, nv)}
    off = nv
    for c in contacts:
        blocks[c.name] = slice(off, off + c.nf)
        off += c.nf
    if acc and not eliminate_tau:
        blocks["tau"] = slice(nv + nF, n)
    return n, blocks


@dataclass(eq=False)
class _Features:
    """The gathered features: frame slots (built-in frame tasks and contacts, 6 rows each), the CoM
    (3 rows) and the actuated joints (1 row each), stacked in the feature Jacobian Jfeat (K x nv)."""

    slots: dict[int, int]  # frame id -> slot
    need_pose: list[bool]
    com_row: int
    joint_row: int
    Jfeat: np.ndarray


def _features(robot: RobotModel, levels: list[LevelSpec], contacts: list[Contact]) -> _Features:
    """The feature block: a slot per frame that a built-in task's :class:`FrameFeature` or a contact
    names (its placement gathered where the feature or the contact reads it), the CoM's rows where a
    task's feature is the :class:`ComFeature`, the actuated joints' rows always."""
    slots: dict[int, int] = {}
    need_pose: list[bool] = []

    def slot(fid: int, pose: bool) -> None:
        if fid not in slots:
            slots[fid] = len(slots)
            need_pose.append(pose)
        elif pose:
            need_pose[slots[fid]] = True

    feats = [t.feature for lv in levels for t in lv.tasks if t.feature is not None]
    for f in feats:
        if type(f) is FrameFeature:
            slot(f.frame_id, f.needs_placement)
    for c in contacts:
        slot(c.frame_id, c.declaration.needs_placement)
    k = len(slots)
    uses_com = any(type(f) is ComFeature for f in feats)
    com_row = 6 * k if uses_com else -1
    joint_row = 6 * k + (3 if uses_com else 0)
    K = joint_row + robot.na
    Jfeat = np.zeros((K, robot.nv))
    Jfeat[np.arange(joint_row, K), robot.nb + np.arange(robot.na)] = 1.0
    return _Features(slots, need_pose, com_row, joint_row, Jfeat)


@dataclass(eq=False)
class _Rows:
    """The rows of a plan as :func:`compile_plan` lays them out, level by level (each level's
    equality rows first); the lists become the plan's index arrays."""

    slots: dict[int, int]
    com_row: int
    joint_row: int
    m: int = 0
    groups: list[RowGroup] = field(default_factory=list)
    level_start: list[int] = field(default_factory=lambda: [0])
    level_neq: list[int] = field(default_factory=list)
    t_dst: list[int] = field(default_factory=list)  # G row of each built-in task row
    t_src: list[int] = field(default_factory=list)  # its feature row
    t_entries: list[TaskEntry] = field(default_factory=list)
    t_pose: list[PoseEntry] = field(default_factory=list)
    py_tasks: list[PyTaskEntry] = field(default_factory=list)
    py_constraints: list[PyConstraintEntry] = field(default_factory=list)
    c_dst: list[int] = field(default_factory=list)
    c_src: list[int] = field(default_factory=list)
    c_kd: list[float] = field(default_factory=list)
    c_kp: list[float] = field(default_factory=list)
    c_anchor_entries: list[AnchorEntry] = field(default_factory=list)
    fr_rows: list[tuple[int, slice]] = field(default_factory=list)  # (contact index, its friction rows)
    dyn_rows: slice = field(default_factory=lambda: slice(0, 0))
    tl_rows: slice = field(default_factory=lambda: slice(0, 0))
    reg_rows: slice = field(default_factory=lambda: slice(0, 0))

    def add(self, name: str, li: int, d: int, eq: bool, code: int) -> slice:
        self.groups.append(RowGroup(name, li, self.m, self.m + d, eq, code))
        self.m += d
        return slice(self.m - d, self.m)


def _level_rows(rows: _Rows, robot: RobotModel, li: int, lv: LevelSpec, contacts: list[Contact],
                layout: PhysicsLayout, acc: bool, dt: float) -> None:
    """Level ``li``'s rows: equality rows (dynamics, contact motion, tasks, force regularisation),
    then inequality rows (friction, torque limits, constraints)."""
    start = rows.m
    if "dynamics" in lv.physics and layout.dynamics:
        rows.dyn_rows = rows.add("dynamics", li, layout.dynamics, True, DYNAMICS)
    if "contact_motion" in lv.physics:
        for c in contacts:
            _contact_motion_rows(rows, li, c)
    for t in lv.tasks:
        if t.dim == 0:
            continue
        f = t.feature
        sl = rows.add(t.name, li, t.dim, True, PY_TASK if f is None else TASK_CODE[type(f)])
        if f is None:
            rows.py_tasks.append(PyTaskEntry(t, sl))
        else:
            _builtin_task_rows(rows, t, f, sl)
    if "force_reg" in lv.physics and layout.force_reg:
        rows.reg_rows = rows.add("force_regularization", li, layout.force_reg, True, FORCE_REG)
    rows.level_neq.append(rows.m - start)
    if "friction" in lv.physics:
        for ci, c in enumerate(contacts):
            d = c.declaration.friction_rows
            rows.fr_rows.append((ci, rows.add(f"friction:{c.name}", li, d, False, FRICTION)))
    if "torque_limits" in lv.physics and layout.torque_limits:
        rows.tl_rows = rows.add("torque_limits", li, layout.torque_limits, False, TORQUE_LIMITS)
    for cn in lv.constraints:
        if cn.max_rows is not None:
            d = int(cn.max_rows)
        else:
            _, lo_, _ = (cn.acceleration_bounds(robot, dt) if acc else cn.velocity_bounds(robot, dt))
            if _shape(lo_) is None or lo_.ndim != 1:
                raise _shape_error("constraint", cn, "acceleration_bounds" if acc else "velocity_bounds",
                                   "the lower bound l", ("k",), lo_)
            d = lo_.shape[0]
        rows.py_constraints.append(PyConstraintEntry(cn, rows.add(cn.name, li, d, False, PY_CONSTRAINT)))
    rows.level_start.append(rows.m)


def _contact_motion_rows(rows: _Rows, li: int, c: Contact) -> None:
    """A contact's motion rows J_c u-dot = -J-dot_c v - Kd J_c v - Kp (r - r0), from its declaration
    (wbc/tasks/contact.py :class:`~wbc.tasks.contact.ContactDeclaration`): the rows ``motion.cols`` of
    its frame's slot (3 linear: a point; 6: a sole), the anchor gain Kp (a point's ``kp``)."""
    decl = c.declaration
    d = decl.motion_dim
    sl = rows.add(c.name, li, d, True, CONTACT_MOTION)
    s = rows.slots[c.frame_id]
    rows.c_dst.extend(range(sl.start, sl.stop))
    rows.c_src.extend(int(k) for k in 6 * s + decl.motion.cols)
    rows.c_kd.extend([c.kd] * d)
    kp = decl.anchor_gain
    if kp:
        rows.c_anchor_entries.append(AnchorEntry(c, slice(len(rows.c_kp), len(rows.c_kp) + d)))
    rows.c_kp.extend([kp] * d)


def _builtin_task_rows(rows: _Rows, t: Task, f: Feature, sl: slice) -> None:
    """A built-in task's rows, from its feature declaration ``f`` (wbc/tasks/features.py): G rows
    ``sl`` from the feature rows ``base + f.cols[axes]`` (a frame's slot 6 s, the CoM's rows, the
    joints' rows), its orientation entry (the axes whose column is angular: their error is log3)
    and, for a target that is a placement (the pose), its pose entry (the translation read every tick)."""
    r0 = len(rows.t_dst)
    axes = t.rows_declaration.axes  # the selected axes (wbc.tasks.base.RowDeclaration)
    cols = f.cols[axes]
    s = rows.slots[f.frame_id] if type(f) is FrameFeature else -1
    base = 6 * s if s >= 0 else rows.com_row if type(f) is ComFeature else rows.joint_row
    rows.t_dst.extend(range(sl.start, sl.stop))
    rows.t_src.extend(int(c) for c in base + cols)
    ori = None
    if s >= 0:
        # rows of e that hold orientation axes, and which axes of log3(R* R^T) they are
        js = [j for j, c in enumerate(cols) if c >= ANGULAR]
        oax = np.array([int(cols[j]) - ANGULAR for j in js], dtype=np.intp)
        if js:
            ori = OrientationRows(r0 + js[0], r0 + js[-1] + 1, None if oax.tolist() == [0, 1, 2] else oax)
        if f.target_is_placement:  # its SE3 target may be edited in place: read every tick
            js = [j for j, c in enumerate(cols) if c < ANGULAR]
            if js:
                rows.t_pose.append(PoseEntry(t, r0 + js[0], r0 + js[-1] + 1,
                                             np.array([int(cols[j]) for j in js], dtype=np.intp)))
    rows.t_entries.append(TaskEntry(t, r0, r0 + t.dim, s, ori, t.rows_declaration))


@dataclass(eq=False)
class _ForceBlocks:
    """The contact forces' constant rows and index arrays: force regularisation (3 rows per
    contact: its net force), the point contacts' force Jacobian sources, the soles' corner maps."""

    reg_contact: np.ndarray
    reg_sw: np.ndarray
    reg_coef: np.ndarray
    jf_src: np.ndarray
    sixd: list[SoleJacobian]


def _force_blocks(G: np.ndarray, rows: _Rows, robot: RobotModel, contacts: list[Contact],
                  eliminate_tau: bool) -> _ForceBlocks:
    """Write the constant blocks of G (the full form's -S^T and tau columns, the force
    regularisation's selection) and build the force index arrays."""
    nv, na = robot.nv, robot.na
    nF = sum(c.nf for c in contacts)
    if rows.dyn_rows.stop > rows.dyn_rows.start and not eliminate_tau:
        G[rows.dyn_rows, nv + nF:] = -robot.S.T
    if rows.tl_rows.stop > rows.tl_rows.start and not eliminate_tau:
        G[rows.tl_rows, nv + nF:] = np.eye(na)
    # force regularisation: sqrt(w_reg) (F_net - F_ref) per contact, F_net the contact's net force
    # (a sole's 4 corners summed: its centre of pressure stays free, so a static humanoid reaches
    # its equilibrium with udot = 0; regularising each corner toward a quarter of the share put the
    # CoP at the sole centre and cost Talos |udot| = 0.69 at half-sitting)
    nc = len(contacts)
    out = _ForceBlocks(np.repeat(np.arange(nc, dtype=np.int64), 3), np.zeros(3 * nc), np.zeros(3 * nc),
                       np.full(nF, -1, dtype=np.int64), [])
    rg = rows.reg_rows
    foff = 0
    for ci, c in enumerate(contacts):
        s = rows.slots[c.frame_id]
        decl = c.declaration
        if decl.force is POINT_FORCE:  # J_f = the frame origin's position rows
            out.jf_src[foff:foff + 3] = 6 * s + decl.motion.cols
        else:  # the corners: J_f (12 x nv) = W (12 x 6) J6, W = [I, -[R c_j]x] per corner (sole_force_map)
            W = np.zeros((12, 6))
            W[np.arange(12), np.tile(np.arange(3), 4)] = 1.0
            out.sixd.append(SoleJacobian(c, s, foff, W))
        sw = math.sqrt(c.reg_weight)
        out.reg_sw[3 * ci:3 * ci + 3] = sw
        out.reg_coef[3 * ci:3 * ci + 3] = sw * c.normal
        if rg.stop > rg.start:
            G[rg.start + 3 * ci:rg.start + 3 * ci + 3, nv + foff:nv + foff + c.nf] = \
                np.tile(sw * np.eye(3), (1, c.nf // 3))
        foff += c.nf
    return out


@dataclass(eq=False)
class _FrictionBlocks:
    """The friction rows' index arrays: the normal-force rows (whose bounds follow the contact's ramp
    weight) and the soles' pyramid records (:class:`~wbc.plan_records.SoleFriction`)."""

    normal: list[int] = field(default_factory=list)
    fmax: list[float] = field(default_factory=list)
    fmin: list[float] = field(default_factory=list)
    contact: list[int] = field(default_factory=list)
    fr6d: list[SoleFriction] = field(default_factory=list)


def _friction_blocks(G: np.ndarray, lo: np.ndarray, hi: np.ndarray, rows: _Rows, contacts: list[Contact],
                     blocks: dict[str, slice]) -> _FrictionBlocks:
    """Point-contact friction rows are constant (written here); their normal-force rows' bounds follow
    the ramp. A sole's rows follow its normal (each corner's [pyramid; normal] = coef @ [t1; t2; n])."""
    out = _FrictionBlocks()
    for ci, sl in rows.fr_rows:
        c = contacts[ci]
        decl = c.declaration
        f0 = blocks[c.name].start
        if decl.force is POINT_FORCE:  # constant rows: the pyramid about the world normal
            C, lo_c, hi_c = c.force_inequalities(np.eye(3))
            G[sl, f0:f0 + c.nf] = C
            lo[sl], hi[sl] = np.maximum(lo_c, -BIG), np.minimum(hi_c, BIG)
            out.normal.append(sl.stop - 1)
            out.fmax.append(c.f_max)
            out.fmin.append(c.f_min)
            out.contact.append(ci)
            continue
        p, m1 = decl.n_points, c.n_faces + 1  # the sole's corners, each [pyramid; normal]
        coef = pyramid_coefficients(c.mu, c.n_faces)  # each corner's rows: coef @ [t1; t2; n] (fill)
        blocks6 = [G[sl.start + j * m1:sl.start + (j + 1) * m1, f0 + 3 * j:f0 + 3 * j + 3] for j in range(p)]
        lo[sl], hi[sl] = -BIG, 0.0
        fidx = np.arange(len(out.normal), len(out.normal) + p)
        for j in range(p):  # the normal rows' bounds follow the ramp, like a point contact's (a share)
            out.normal.append(sl.start + j * m1 + c.n_faces)
            out.fmax.append(c.f_max / p)
            out.fmin.append(c.f_min / p)
            out.contact.append(ci)
        out.fr6d.append(SoleFriction(c, rows.slots[c.frame_id], sl, f0, coef, np.zeros((3, 3)), np.zeros((m1, 3)),
                                     blocks6, fidx, math.cos(math.pi / c.n_faces)))
    return out


def _assemble(robot: RobotModel, levels: list[LevelSpec], contacts: list[Contact], *, key: tuple,
              level_kind: str, n: int, blocks: dict[str, slice], G: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              sense: np.ndarray, feat: _Features, rows: _Rows, forces: _ForceBlocks, fric: _FrictionBlocks,
              layout: PhysicsLayout, eliminate_tau: bool, torque_limits: bool, force_reference: str) -> Plan:
    """The :class:`Plan` of the laid-out rows: its layout, records, work buffers and views (no kernel yet)."""
    nv, nF, na = robot.nv, layout.nF, robot.na
    tiebreak = np.zeros(n)
    tiebreak[nv:nv + nF] = FORCE_TIEBREAK
    eq_idx = np.flatnonzero(sense == 5)
    plan_layout = PlanLayout(
        key=key, level_kind=level_kind, n=n, nv=nv, nb=robot.nb, nF=nF, blocks=blocks,
        levels=LevelTable([lv.name for lv in levels], np.array([lv.hard for lv in levels], dtype=bool),
                          np.array(rows.level_start, dtype=np.intp), np.array(rows.level_neq, dtype=np.intp)),
        groups=rows.groups, sense=sense, eq_idx=eq_idx, tiebreak=tiebreak, physics=layout,
        eliminate_tau=eliminate_tau, torque_limits=torque_limits, contact_names=tuple(c.name for c in contacts),
        contact_slices=[blocks[c.name] for c in contacts])
    plan = Plan(
        layout=plan_layout, G=G, lo=lo, hi=hi, feat=_feature_record(robot, feat),
        tasks=_task_record(rows, nv), contact=_contact_record(rows, forces, contacts, nF, nv),
        dyn=DynamicsRows(rows.dyn_rows, rows.tl_rows),
        friction=FrictionRows(np.array(fric.normal, dtype=np.int64), np.array(fric.fmax, float),
                              np.array(fric.fmin, float), np.array(fric.contact, dtype=np.int64), fric.fr6d,
                              np.zeros(len(fric.normal)), np.zeros(len(fric.normal))),
        force_reg=ForceRegRows(rows.reg_rows, forces.reg_contact, forces.reg_sw, forces.reg_coef,
                               np.zeros(len(contacts)), force_reference,
                               float(robot.mass * np.linalg.norm(robot.gravity))),
        py_tasks=rows.py_tasks, py_constraints=rows.py_constraints, limit_blocks=_limit_blocks(rows.py_constraints),
        views=None, eq_buf=np.zeros(eq_idx.size))
    plan.views = _views(plan, robot)
    return plan


def _feature_record(robot: RobotModel, feat: _Features) -> Features:
    """The gather record of the laid-out features (its buffers zeroed)."""
    k, K = len(feat.slots), feat.Jfeat.shape[0]
    return Features(
        frame_ids=np.array(list(feat.slots), dtype=np.int64), need_pose=np.array(feat.need_pose, dtype=bool),
        frame_list=list(zip(feat.slots, feat.need_pose)), rot=np.zeros((k, 3, 3)), Jfeat=feat.Jfeat,
        drift=np.zeros(K), val=np.zeros(K), Jv=np.zeros(K), com_row=feat.com_row, joint_row=feat.joint_row,
        joint_q=(7 if robot.floating_base else 0) + np.arange(robot.na, dtype=np.int64))


def _task_record(rows: _Rows, nv: int) -> TaskRows:
    """The built-in task rows' record (gains and targets zero until the first sync)."""
    dst, R = np.array(rows.t_dst, dtype=np.int64), len(rows.t_dst)
    tk = TaskRows(
        dst=dst, src=np.array(rows.t_src, dtype=np.int64), runs=_runs(dst), sw=np.zeros(R), skp=np.zeros(R),
        skd=np.zeros(R), sgain=np.zeros(R), tgt=np.zeros(R), c0=np.zeros(R), J=np.zeros((R, nv)), e=np.zeros(R),
        rhs=np.zeros(R), tmp=np.zeros(R), entries=rows.t_entries, pose=rows.t_pose)
    for e in tk.entries:  # each entry's rows of the per-row arrays (what _sync_task writes)
        sl = slice(e.r0, e.r1)
        e.views = TaskEntryViews(tk.sw[sl], tk.skp[sl], tk.skd[sl], tk.sgain[sl], tk.tgt[sl], tk.c0[sl],
                                 np.zeros(e.r1 - e.r0))
    return tk


def _contact_record(rows: _Rows, forces: _ForceBlocks, contacts: list[Contact], nF: int, nv: int) -> ContactRows:
    """The contacts' record: motion rows and force Jacobian."""
    c_dst, c_src = np.array(rows.c_dst, dtype=np.int64), np.array(rows.c_src, dtype=np.int64)
    return ContactRows(
        contacts=contacts, dst=c_dst, src=c_src, runs=_runs(c_dst), J=np.zeros((len(c_dst), nv)),
        has_kd=any(rows.c_kd), kd=np.array(rows.c_kd, float), kp=np.array(rows.c_kp, float),
        anchor=np.zeros(len(c_dst)), rhs=np.zeros(len(c_dst)), anchors=rows.c_anchor_entries, jf_src=forces.jf_src,
        jf_is_cJ=bool(nF) and len(c_src) == nF and np.array_equal(c_src, forces.jf_src),
        jf_points=np.flatnonzero(forces.jf_src >= 0), Jf=np.zeros((nF, nv)), soles=forces.sixd,
        cweights=np.zeros(len(contacts)))


def _views(plan: Plan, robot: RobotModel) -> PlanViews:
    """Views of the plan's (and the model's persistent) buffers that the fill writes every tick.

    Taken once: a slice assignment ``G[a:b, :nv] = X`` costs ~2.5 us from Python (index parsing),
    ``np.copyto(view, X)`` ~0.6 us (measured on the solo12 balance step)."""
    nv, nb, nF = plan.nv, plan.nb, plan.nF
    G, lo, hi, ct, ft, tk = plan.G, plan.lo, plan.hi, plan.contact, plan.feat, plan.tasks
    Jf = ct.Jf
    M, h = robot._M, robot._nle
    cJ = Jf if ct.jf_is_cJ else ct.J
    t_runs = [RunView(G[r.g0:r.g1, :nv], lo[r.g0:r.g1], hi[r.g0:r.g1], tk.J[r.r0:r.r1], tk.rhs[r.r0:r.r1])
              for r in tk.runs]
    c_runs = [RunView(G[r.g0:r.g1, :nv], lo[r.g0:r.g1], hi[r.g0:r.g1], cJ[r.r0:r.r1], ct.rhs[r.r0:r.r1])
              for r in ct.runs]
    c, j = ft.com_row, ft.joint_row
    Jft, dr, val = ft.Jfeat, ft.drift, ft.val
    # frame s: its 6 feature rows; the position rows' current value is the frame position itself
    frames = [FrameView(fid, pose, Jft[6 * s:6 * s + 6], dr[6 * s:6 * s + 6], val[6 * s:6 * s + 3], ft.rot[s])
              for s, (fid, pose) in enumerate(ft.frame_list)]
    com = ComView(Jft[c:c + 3], val[c:c + 3], dr[c:c + 3]) if c >= 0 else None
    d, tl = plan.dyn.dynamics, plan.dyn.torque_limits
    dyn = tlv = None
    if plan.physics.dynamics:  # (whatever the contact set: J_f has nF = 0 rows without contacts)
        rows = slice(0, plan.physics.dynamics)  # nb (tau eliminated) or nv (full form)
        dyn = DynView(G[d, :nv], M[rows], G[d, nv:nv + nF], Jf[:, rows].T, h[rows], lo[d], hi[d])
    if plan.physics.torque_limits:
        tlv = TorqueLimitView(lo[tl], hi[tl])
        if plan.layout.eliminate_tau:
            tlv.GM, tlv.M, tlv.GF, tlv.JfT, tlv.h = G[tl, :nv], M[nb:], G[tl, nv:nv + nF], Jf[:, nb:].T, h[nb:]
    return PlanViews(t_runs, c_runs, frames, com, val[j:], dyn, tlv)


def _runs(dst: np.ndarray) -> list[Run]:
    """Contiguous runs of the destination rows: [Run(g0, g1, r0, r1)] with dst[r0:r1] == g0:g1."""
    out = []
    r0 = 0
    for i in range(1, len(dst) + 1):
        if i == len(dst) or dst[i] != dst[i - 1] + 1:
            out.append(Run(int(dst[r0]), int(dst[i - 1]) + 1, r0, i))
            r0 = i
    return out


# ------------------------------------------------------------------------------ user rows
def _shape(x) -> tuple | None:
    """The shape of an array (None for what is not one: a list, a scalar, None)."""
    return x.shape if isinstance(x, np.ndarray) else None


def _shape_error(kind: str, item, method: str, what: str, expected: tuple, got) -> InputError:
    """The error of a user row of the wrong shape: names the item, the method, the expected and the
    received shapes."""
    seen = f"shape {got.shape}" if isinstance(got, np.ndarray) else f"a {type(got).__name__}, not an array"
    return InputError(f"{kind} {item.name!r}: {method}() returned {what} of {seen}, expected shape {expected}")


def _expect(kind: str, item, method: str, what: str, x, expected: tuple) -> None:
    if _shape(x) != expected:
        raise _shape_error(kind, item, method, what, expected, x)


def check_user_rows(robot: RobotModel, py_tasks: list[PyTaskEntry], py_constraints: list[PyConstraintEntry],
                    acc: bool, dt: float) -> None:
    """The rows of a user's own tasks and constraints (the plan's Python entries) against their
    declared sizes, once when their plan is compiled (the fill repeats the cheap shape compare of the
    rows every tick):

    * a task of ``full_dim`` rows (``dim`` selected by its mask): ``compute_error`` (full_dim,),
      ``compute_jacobian`` (full_dim, nv), at the acceleration level ``compute_drift`` (full_dim,);
      its rows (``velocity_rows`` / ``acceleration_rows``) (dim, nv) and (dim,), ``row_weights`` (dim,);
    * a constraint: ``C`` (k, nv), ``l`` and ``u`` (k,), k <= ``max_rows`` where it is set.

    Raises:
        InputError: naming the task or constraint, the method, the expected and the received shapes.
    """
    nv = robot.nv
    for pt in py_tasks:
        t = pt.task
        f, d = t.full_dim, t.dim
        _expect("task", t, "compute_error", "the error e", t.compute_error(robot), (f,))
        _expect("task", t, "compute_jacobian", "the Jacobian J", t.compute_jacobian(robot), (f, nv))
        if acc:
            _expect("task", t, "compute_drift", "the drift J-dot v", t.compute_drift(robot), (f,))
        method = "acceleration_rows" if acc else "velocity_rows"
        J, b = t.acceleration_rows(robot, dt) if acc else t.velocity_rows(robot, dt)
        _expect("task", t, method, "J", J, (d, nv))
        _expect("task", t, method, "b", b, (d,))
        _expect("task", t, "row_weights", "the weights", t.row_weights(), (d,))
    for pc in py_constraints:
        cn, sl = pc.constraint, pc.rows
        method = "acceleration_bounds" if acc else "velocity_bounds"
        C, lo, hi = cn.acceleration_bounds(robot, dt) if acc else cn.velocity_bounds(robot, dt)
        _check_bounds(cn, method, C, lo, hi, nv, sl.stop - sl.start)


def _check_bounds(cn, method: str, C, lo, hi, nv: int, rows: int) -> int:
    """A constraint's (C, l, u): l of shape (k,), C (k, nv), u (k,), k <= the rows its plan holds
    (equal unless it sets max_rows). Returns k."""
    k = lo.shape[0] if _shape(lo) is not None and lo.ndim == 1 else -1
    if k < 0:
        raise _shape_error("constraint", cn, method, "the lower bound l", ("k",), lo)
    _expect("constraint", cn, method, "C", C, (k, nv))
    _expect("constraint", cn, method, "the upper bound u", hi, (k,))
    if k != rows and not (cn.max_rows is not None and k < rows):
        raise InputError(f"constraint {cn.name!r} gave {k} rows where its plan has {rows}: a constraint "
                         "whose row count varies sets max_rows")
    return k


# ---------------------------------------------------------------------------------------- fill
def _sync_task(plan: Plan, entry: TaskEntry) -> None:
    """Copy a built-in task's gains, weights, targets and reference derivatives into its plan rows,
    pre-multiplied by sqrt(weight) (only when the task changed: its version counters).

    Reads the task's public declaration only (:class:`~wbc.tasks.base.RowDeclaration`, the gain,
    weight, target and reference properties, the version counters) and writes the entry's
    preallocated views (:class:`~wbc.plan_records.TaskEntryViews`): the gains when
    ``param_version`` moved, the reference rows ``c0`` when the gains or the derivatives
    (``derivative_version``) did, the target always. A new target alone (the common per-tick change)
    is one copy: no arithmetic, no selection copy for a task whose mask selects every axis."""
    t, v = entry.task, entry.views
    if entry.pver != t.param_version:
        _sync_gains(entry)
    if entry.dver != t.derivative_version:
        _sync_derivatives(plan, entry)
    if entry.decl.full:
        v.tgt[...] = t.linear_target()  # (0.5 us; np.copyto 0.75 us on a 3-vector)
    else:
        t.linear_target().take(entry.decl.axes, out=v.tgt)
    entry.rver = t.reference_version


def _sync_gains(entry: TaskEntry) -> None:
    """sqrt(w), sqrt(w) Kp, sqrt(w) Kd, sqrt(w) K of the entry's rows (then c0, which reads them)."""
    t, v = entry.task, entry.views
    rows = entry.decl.axes
    w, kp, kd, gain = (t.weight, t.kp, t.kd, t.gain) if entry.decl.full else         (t.weight[rows], t.kp[rows], t.kd[rows], t.gain[rows])
    np.sqrt(w, out=v.sw)
    np.multiply(v.sw, kp, out=v.skp)
    np.multiply(v.sw, kd, out=v.skd)
    np.multiply(v.sw, gain, out=v.sgain)
    entry.pver = t.param_version
    entry.dver = -1  # (c0 reads sqrt(w) and Kd)


def _sync_derivatives(plan: Plan, entry: TaskEntry) -> None:
    """c0 = sqrt(w) (a_ref + Kd v_ref) (acceleration level) or sqrt(w) v_ref (velocity level)."""
    t, v = entry.task, entry.views
    rows = entry.decl.axes
    full = entry.decl.full
    v_ref = t.v_ref if full else t.v_ref[rows]
    if plan.layout.level_kind == ACCELERATION:
        np.multiply(t.kd if full else t.kd[rows], v_ref, out=v.tmp)
        np.add(t.a_ref if full else t.a_ref[rows], v.tmp, out=v.tmp)
        np.multiply(v.sw, v.tmp, out=v.c0)
    else:
        np.multiply(v.sw, v_ref, out=v.c0)
    entry.dver = t.derivative_version


def gather(plan: Plan, robot: RobotModel) -> None:
    """Read this tick's frame Jacobians, drifts and poses (Pinocchio's cache of robot.update)."""
    model, data = robot.model, robot.data
    acc = plan.layout.level_kind == ACCELERATION
    copyto, jac, cacc, oMf = np.copyto, pin.getFrameJacobian, pin.getFrameClassicalAcceleration, data.oMf
    V = plan.views
    for f in V.frames:
        fid = f.fid
        copyto(f.J, jac(model, data, fid, LWA))
        if acc:
            copyto(f.drift, cacc(model, data, fid, LWA).vector)
        if f.pose:
            M = oMf[fid]
            copyto(f.pos, M.translation)
            copyto(f.rot, M.rotation)
    com = V.com
    if com is not None:
        copyto(com.J, data.Jcom)
        copyto(com.val, robot.com)
        if acc:
            copyto(com.drift, robot.com_drift)
    robot.q.take(plan.feat.joint_q, out=V.joint_val)


def fill(plan: Plan, robot: RobotModel, dt: float) -> None:
    """Write this tick's rows into the plan's buffers (robot.update(q, v) must have run)."""
    acc = plan.layout.level_kind == ACCELERATION
    tk = plan.tasks
    for entry in tk.entries:  # built-in tasks' changed gains, weights, targets -> their plan rows
        t = entry.task
        if entry.pver != t.param_version or entry.rver != t.reference_version:
            _sync_task(plan, entry)
    for pe in tk.pose:
        tk.tgt[pe.r0:pe.r1] = pe.task.target.translation[pe.axes]
    if plan.kernel is not None:  # the compiled twin of _fill_builtin and of the joint limits (wbc/kernel.py)
        plan.kernel.fill(plan, robot, dt)
        py_constraints = plan.kernel.py_constraints
    else:
        _fill_builtin(plan, robot)
        py_constraints = plan.py_constraints
    # ---- user tasks (python entries)
    G, lo, hi, nv = plan.G, plan.lo, plan.hi, plan.layout.nv
    for pt in plan.py_tasks:  # (shapes compared every tick: a wrong one is named, never broadcast)
        t, sl = pt.task, pt.rows
        J, b = t.acceleration_rows(robot, dt) if acc else t.velocity_rows(robot, dt)
        d = sl.stop - sl.start
        if getattr(J, "shape", None) != (d, nv) or getattr(b, "shape", None) != (d,):
            method = "acceleration_rows" if acc else "velocity_rows"
            _expect("task", t, method, "J", J, (d, nv))
            _expect("task", t, method, "b", b, (d,))
        sw = np.sqrt(t.row_weights())
        G[sl, :nv] = J * sw[:, None]
        lo[sl] = b * sw
        hi[sl] = lo[sl]
    for pc in py_constraints:
        cn, sl = pc.constraint, pc.rows
        C, l, u = cn.acceleration_bounds(robot, dt) if acc else cn.velocity_bounds(robot, dt)
        d = sl.stop - sl.start
        if getattr(C, "shape", None) == (d, nv) and getattr(l, "shape", None) == (d,) == getattr(u, "shape", None):
            k = d  # (the common case, a shape compare; otherwise the checks that name what is wrong)
        else:
            k = _check_bounds(cn, "acceleration_bounds" if acc else "velocity_bounds", C, l, u, nv, d)
        if k == d:
            G[sl, :nv] = C
            np.clip(l, -BIG, BIG, out=lo[sl])
            np.clip(u, -BIG, BIG, out=hi[sl])
        else:  # (max_rows) the unused reserved rows: 0 in (-BIG, BIG)
            a = sl.start
            G[a:a + k, :nv] = C
            np.clip(l, -BIG, BIG, out=lo[a:a + k])
            np.clip(u, -BIG, BIG, out=hi[a:a + k])
            G[a + k:sl.stop] = 0.0
            lo[a + k:sl.stop] = -BIG
            hi[a + k:sl.stop] = BIG


def _fill_builtin(plan: Plan, robot: RobotModel) -> None:
    """The Python fill of the built-in rows (the reference of the kernel): gather, tasks, physics.

    The task rows are the laws of wbc/tasks/base.py vectorised over every built-in task: e from the
    feature rows ``src`` that compile_plan derived from each task's feature declaration
    (``target - value``, log3 on the orientation entries' rows), J and J-dot v gathered once for
    all. The per-task law is :meth:`~wbc.tasks.base.Task.velocity_rows` /
    :meth:`~wbc.tasks.base.Task.acceleration_rows` (the same feature, read through
    wbc/tasks/features.py); tests/test_plan.py ``test_plan_rows_equal_python_rows`` holds the two
    to each other (1e-12), tests/test_kernel.py this fill and the C++ one."""
    acc = plan.layout.level_kind == ACCELERATION
    gather(plan, robot)
    # ---- built-in tasks (rows pre-multiplied by sqrt(w)):
    #      acceleration  a_ref + Kp e + Kd (v_ref - J v) - Jdot v ;  velocity  v_ref + K e
    tk, ft = plan.tasks, plan.feat
    if tk.dst.size:
        src, e, rhs, tmp = tk.src, tk.e, tk.rhs, tk.tmp
        ft.val.take(src, out=e)
        np.subtract(tk.tgt, e, out=e)
        for entry in tk.entries:  # orientation rows: e = log3(R* R^T) (world axes)
            ori = entry.ori
            if ori is not None:
                ev = pin.log3(entry.task.target_rotation() @ ft.rot[entry.slot].T)
                e[ori.e0:ori.e1] = ev if ori.axes is None else ev[ori.axes]
        if acc:
            np.dot(ft.Jfeat, robot.v, out=ft.Jv)
            ft.Jv.take(src, out=tmp)
            tmp *= tk.skd
            np.multiply(tk.skp, e, out=rhs)
            rhs -= tmp
            rhs += tk.c0
            ft.drift.take(src, out=tmp)
            tmp *= tk.sw
            rhs -= tmp
        else:
            np.multiply(tk.sgain, e, out=rhs)
            rhs += tk.c0
        tJ = tk.J
        ft.Jfeat.take(src, axis=0, out=tJ)
        tJ *= tk.sw[:, None]
        for rv in plan.views.t_runs:
            np.copyto(rv.G, rv.J)
            np.copyto(rv.lo, rv.rhs)
            np.copyto(rv.hi, rv.rhs)
    if plan.layout.physics.filled:
        _fill_physics(plan, robot)


def _fill_physics(plan: Plan, robot: RobotModel) -> None:
    """Contact motion and force Jacobian rows, then the dynamics (:func:`_fill_dynamics`) and the
    rows on the forces (:func:`_fill_forces`): every physics block the plan has (PhysicsLayout)."""
    ct, ft = plan.contact, plan.feat
    ct.cweights[:] = [c.weight for c in ct.contacts]
    # contact motion:  J_c udot = -Jdot_c v - Kd J_c v - Kp (r - r0)
    src = ct.src
    cJ = ct.Jf if ct.jf_is_cJ else ct.J
    if src.size:
        ft.Jfeat.take(src, axis=0, out=cJ)
        rhs = ct.rhs
        ft.drift.take(src, out=rhs)
        np.negative(rhs, out=rhs)
        if ct.has_kd:
            rhs -= ct.kd * (cJ @ robot.v)
        if ct.anchors:
            for a in ct.anchors:
                ct.anchor[a.rows] = a.contact.anchor
            rhs -= ct.kp * (ft.val[src] - ct.anchor)
        for rv in plan.views.c_runs:
            np.copyto(rv.G, rv.J)
            np.copyto(rv.lo, rv.rhs)
            np.copyto(rv.hi, rv.rhs)
    # force Jacobian: point rows from the features, 6D corners J_lin - [R c]x J_ang
    Jf = ct.Jf
    if not ct.jf_is_cJ:
        Jf[ct.jf_points] = ft.Jfeat[ct.jf_src[ct.jf_points]]
        for sj in ct.soles:
            s, f0 = sj.slot, sj.f0
            # W = [I, -[R c_j]x] per corner (v_corner = v + w x r = v - [r]x w), the contact's own map
            np.dot(sole_force_map(sj.contact.corners, ft.rot[s], sj.W), ft.Jfeat[6 * s:6 * s + 6], out=Jf[f0:f0 + 12])
    _fill_dynamics(plan, robot)
    _fill_forces(plan)


def _fill_dynamics(plan: Plan, robot: RobotModel) -> None:
    """The equations of motion's rows and the torque limits' (M, h and J_f of this tick)."""
    d, tl = plan.views.dyn, plan.views.tl
    if d is not None:  # eliminated tau: [M_u  -J_f,u^T] x = -h_u ; full: [M  -J_f^T  -S^T] x = -h
        np.copyto(d.GM, d.M)
        np.negative(d.JfT, out=d.GF)
        np.negative(d.h, out=d.lo)
        np.copyto(d.hi, d.lo)
    if tl is not None and tl.GM is not None:  # tau = M_a udot + h_a - J_f,a^T F  within +-tau_max
        np.copyto(tl.GM, tl.M)
        np.negative(tl.JfT, out=tl.GF)
        tmax = robot.tau_limit
        np.add(tmax, tl.h, out=tl.lo)
        np.negative(tl.lo, out=tl.lo)
        np.subtract(tmax, tl.h, out=tl.hi)
    elif tl is not None:  # full form: the tau block itself within +-tau_max (the limit read every tick)
        np.negative(robot.tau_limit, out=tl.lo)
        np.copyto(tl.hi, robot.tau_limit)


def _fill_forces(plan: Plan) -> None:
    """The rows on the contact forces: friction (bounds and the soles' pyramids), force
    regularisation toward the weight share or the contacts' own references."""
    lo, hi, w, contacts = plan.lo, plan.hi, plan.contact.cweights, plan.contact.contacts
    fr, rot = plan.friction, plan.feat.rot
    # friction: the normal-force rows' bounds follow the ramp weight (a sole's mu and force bounds are
    # read every tick, as its force_inequalities does); the 6D pyramid rows follow the sole's normal
    for sf in fr.soles:
        c = sf.contact
        sf.coef[:-1, 2] = -c.mu * sf.cos_n
        fr.point_fmax[sf.fidx] = 0.25 * c.f_max
        fr.point_fmin[sf.fidx] = 0.25 * c.f_min
    if fr.normal_rows.size:
        fmax, fmin = fr.fmax_buf, fr.fmin_buf
        w.take(fr.point_contact, out=fmax)
        fmax *= fr.point_fmax
        hi[fr.normal_rows] = fmax
        np.minimum(fr.point_fmin, fmax, out=fmin)
        lo[fr.normal_rows] = fmin
    for sf in fr.soles:  # pyramids about the sole's axes (R e_x, R e_y, R e_z)
        np.copyto(sf.basis, rot[sf.slot].T)  # rows t1, t2, n: the sole's own axes
        np.dot(sf.coef, sf.basis, out=sf.block)
        for blk in sf.corners:
            np.copyto(blk, sf.block)
    # force regularisation  sqrt(w_reg) (F - F_ref)
    fg = plan.force_reg
    rg = fg.rows
    if rg.stop > rg.start:
        ref = lo[rg]
        if fg.reference == "weight_share":
            tot = float(w.sum())
            cs = fg.share
            np.multiply(w, fg.weight_mg / tot if tot > 0 else 0.0, out=cs)
            cs.take(fg.contact, out=ref)
            ref *= fg.coef  # sqrt(w_reg) x normal x share
        else:
            for i, c in enumerate(contacts):
                ref[3 * i:3 * i + 3] = c.f_ref.reshape(-1, 3).sum(axis=0)
            ref *= fg.sw
        hi[rg] = ref


#: largest magnitude a matrix entry or an equality row's target may have (a task asking for
#: 1e10 m/s^2 is an overflowing gain or state, not a command): past it the tick is refused
MAX_ROW = 1e10
_MAX_ROW2 = MAX_ROW * MAX_ROW


def check_finite(plan: Plan) -> None:
    """A NaN, an inf or an absurd magnitude (an overflowing gain, a NaN target) is named instead of
    reaching the solver, whose run time such values do not bound.

    Refused: an entry of G or an equality row's target with |.| > MAX_ROW (or NaN), a lower bound
    below -BIG or an upper one above BIG (or NaN). Per tick, one pass over the buffers in the kernel
    (``rows_finite``: 12.6 -> 3.1 us CPU on solo12 standing, 77 x 30 rows); without it, sums of
    squares stand for the maxima (sum_ij G_ij^2 <= MAX_ROW^2 implies every |G_ij| <= MAX_ROW; NaN
    and inf fail it), then the exact maxima, each comparison written so that NaN fails it; where
    these fail, the rows at fault are named. (Bounds of inequality rows are clipped to +-BIG, which
    keeps a NaN.)"""
    G, lo, hi = plan.G, plan.lo, plan.hi
    if plan.kernel is not None:
        if rows_finite(G, lo, hi, plan.sense, MAX_ROW, BIG):
            return
    elif np.vdot(G, G) <= _MAX_ROW2 and lo.min() >= -BIG and hi.max() <= BIG:
        if hi @ hi <= _MAX_ROW2:
            return
        e = hi.take(plan.eq_idx, out=plan.eq_buf)
        if e @ e <= _MAX_ROW2:
            return
    e = hi.take(plan.eq_idx, out=plan.eq_buf)
    g = max(float(G.max()), -float(G.min()))
    r = max(float(e.max()), -float(e.min())) if e.size else 0.0
    if g <= MAX_ROW and r <= MAX_ROW and float(lo.min()) >= -BIG and float(hi.max()) <= BIG:  # (False for NaN)
        return
    big = lambda a: ~(np.abs(a) <= MAX_ROW)  # noqa: E731 - NaN and inf included
    bad = big(G).any(axis=1) | ((plan.sense == 5) & big(hi)) | ~(np.abs(lo) <= BIG) | ~(np.abs(hi) <= BIG)
    rows = np.flatnonzero(bad)
    names = sorted({g.name for g in plan.groups for r in rows if g.start <= r < g.stop}) or ["(unknown rows)"]
    raise InputError(f"non-finite or absurd rows (|entry| > {MAX_ROW:g}: an overflowing gain, a NaN "
                     f"target or state?) in: {', '.join(names)}")
