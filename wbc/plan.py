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
* ``level_start`` (L + 1), ``level_neq`` (L), ``level_hard`` (L): where each level's rows are;
* the *gather* arrays: ``frame_ids`` (the Pinocchio frames read each tick), ``Jfeat`` / ``drift`` /
  ``val`` (one row per *feature*: 6 per frame, 3 for the CoM, 1 per actuated joint);
* the *built-in task rows*: ``t_dst`` (rows of G), ``t_src`` (feature rows), per-row gains,
  weights, targets and reference derivatives (copied from the task objects only when they change);
* the physics index arrays of the inverse dynamics (contact features, force Jacobian sources,
  friction bound rows, force regularisation rows).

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
from .kernel import PlanKernel
from .kernel import enabled as kernel_enabled
from .model.robot import RobotModel
from .tasks.base import Constraint, Task
from .tasks.com import ComTask
from .tasks.contact import Contact, Contact6D, PointContact
from .tasks.frame import FrameOrientationTask, FramePoseTask, FramePositionTask
from .tasks.posture import PostureTask

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
VELOCITY, ACCELERATION = "velocity", "acceleration"

# row-block codes (what fills a block of rows; see fill())
PY_TASK, PY_CONSTRAINT, FRAME_TASK, COM_TASK, POSTURE_TASK, CONTACT_MOTION, DYNAMICS, TORQUE_LIMITS, \
    FRICTION, FORCE_REG = range(10)
#: tie-break weight of every contact force variable (1/N^2): fixes a sole's internal corner forces,
#: which no row determines, at a cost 1e-5 of the force regularisation's default weight
FORCE_TIEBREAK = 1e-10
BIG = 1e20  # bound magnitude standing for "no bound" (the QP back ends take finite bounds)
BUILTIN_TASKS = (FramePoseTask, FramePositionTask, FrameOrientationTask, ComTask, PostureTask)


@dataclass(eq=False)
class RowGroup:
    """A named block of rows (a task, a contact, the dynamics): for diagnostics and culprits."""

    name: str
    level: int
    start: int
    stop: int
    equality: bool
    code: int


@dataclass(eq=False)
class LevelSpec:
    """One level of a formulation's problem, before compilation."""

    name: str
    hard: bool = False
    tasks: list[Task] = field(default_factory=list)
    constraints: list[Constraint] = field(default_factory=list)
    #: physics blocks of the inverse dynamics on this level: "dynamics", "contact_motion",
    #: "friction", "torque_limits", "force_reg"
    physics: list[str] = field(default_factory=list)


@dataclass(eq=False)
class Plan:
    """Buffers and index arrays of one compiled problem (see the module docstring)."""

    key: tuple
    level_kind: str  # VELOCITY | ACCELERATION
    n: int
    nv: int
    nb: int
    nF: int
    blocks: dict[str, slice]
    G: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    sense: np.ndarray  # int32: 5 equality, 0 inequality (DAQP's convention)
    level_names: list[str]
    level_hard: np.ndarray
    level_start: np.ndarray
    level_neq: np.ndarray
    groups: list[RowGroup]
    # gather
    frame_ids: np.ndarray
    need_pose: np.ndarray
    frame_list: list  # [(frame id, need_pose)] as Python ints/bools (what Pinocchio's bindings take)
    pos: np.ndarray  # (k, 3)
    rot: np.ndarray  # (k, 3, 3)
    Jfeat: np.ndarray  # (K, nv)
    drift: np.ndarray  # (K,)
    val: np.ndarray  # (K,) current value of linear features (frame positions, CoM, joint positions)
    Jv: np.ndarray  # (K,)
    com_row: int  # first feature row of the CoM (-1: none)
    joint_row: int  # first feature row of the joints
    joint_q: np.ndarray  # indices in q of the actuated joints' positions
    # built-in tasks
    t_dst: np.ndarray  # rows of G of the built-in task rows (R)
    t_runs: list  # [(g0, g1, r0, r1)]: contiguous runs, G rows g0:g1 <- task rows r0:r1
    t_src: np.ndarray  # their feature rows
    t_sw: np.ndarray  # sqrt(weight)
    t_skp: np.ndarray  # sqrt(w) Kp
    t_skd: np.ndarray  # sqrt(w) Kd
    t_sgain: np.ndarray  # sqrt(w) K
    t_tgt: np.ndarray  # linear targets (frame positions, CoM, joint positions)
    t_c0: np.ndarray  # acceleration level: sqrt(w) (a_ref + Kd v_ref); velocity level: sqrt(w) v_ref
    t_J: np.ndarray  # (R, nv) work buffer
    t_e: np.ndarray
    t_rhs: np.ndarray
    t_tmp: np.ndarray
    t_entries: list  # [task, r0, r1, slot, ori (local rows 0..dim of orientation axes), pver, rver]
    t_pose: list  # [(pose task, r0, r1, axes)]: position targets read every tick (an SE3 edited in place)
    py_tasks: list  # [(task, dst slice)]
    py_constraints: list  # [(constraint, slice)]
    # inverse dynamics physics
    contacts: list[Contact]
    c_dst: np.ndarray  # rows of G of the contact motion rows
    c_runs: list  # contiguous runs of c_dst, as t_runs
    c_src: np.ndarray  # their feature rows
    c_J: np.ndarray  # (rows, nv) work buffer
    c_has_kd: bool
    c_kd: np.ndarray
    c_kp: np.ndarray
    c_anchor: np.ndarray
    c_rhs: np.ndarray
    c_anchor_entries: list  # [(point contact with kp, rows of c_dst)]
    jf_src: np.ndarray  # feature rows of the point contacts' force Jacobian rows (-1: 6D corner rows)
    jf_is_cJ: bool  # every contact is a point contact: J_f is the motion rows' Jacobian c_J
    jf_points: np.ndarray  # rows of J_f filled from the features
    Jf: np.ndarray  # (nF, nv)
    sixd: list  # [(contact, slot, F offset, W buffer)]
    dyn_rows: slice
    tl_rows: slice
    fr_normal_rows: np.ndarray  # rows of G bounding n.f of each contact point
    fr_point_fmax: np.ndarray  # f_max share of each such row (f_max, or f_max / 4 for 6D corners)
    fr_point_fmin: np.ndarray
    fr_point_contact: np.ndarray  # contact index of each such row
    fr6d: list  # [(contact, frame slot, rows, F offset, coef, basis buffer, block buffer, 4 corner views of G,
    #               its 4 entries in the fr_point_* arrays, cos(pi / n_faces))]
    reg_rows: slice  # 3 rows per contact: its net force (a point's force, a sole's corner sum)
    reg_contact: np.ndarray  # contact index of each row
    reg_sw: np.ndarray  # sqrt of each row's regularisation weight
    reg_coef: np.ndarray  # normal * sqrt(w): the reference row is reg_coef * (weight share)
    force_reference: str
    weight_mg: float
    eliminate_tau: bool
    torque_limits: bool
    cweights: np.ndarray  # contact ramp weights of this tick
    fmax_buf: np.ndarray
    fmin_buf: np.ndarray
    cw_share: np.ndarray  # (n contacts) work buffer
    tiebreak: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n,) Hessian diagonal tie-break
    contact_names: tuple = ()
    contact_slices: list = field(default_factory=list)
    eq_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))  # equality rows
    eq_buf: np.ndarray = field(default_factory=lambda: np.zeros(0))
    views: dict = field(default_factory=dict)  # preallocated views of the buffers (see _views)
    kernel: PlanKernel | None = None  # the compiled fill (wbc/kernel.py); None: the Python fill below

    @property
    def n_levels(self) -> int:
        return len(self.level_names)

    def level_rows(self, k: int) -> tuple[slice, slice]:
        """(equality rows, inequality rows) of level k."""
        s, e = int(self.level_start[k]), int(self.level_start[k + 1])
        q = s + int(self.level_neq[k])
        return slice(s, q), slice(q, e)


def structure_key(levels: list[LevelSpec], contacts: list[Contact], extra: tuple = ()) -> tuple:
    """What forces a recompile: the items, their row counts (masks) and the options."""
    items = []
    for lv in levels:
        items.append((lv.name, lv.hard, tuple(lv.physics),
                      tuple([(id(t), t.dim, t._sver) for t in lv.tasks]),
                      tuple([id(c) for c in lv.constraints])))
    return (tuple(items), tuple([(id(c), c.nf) for c in contacts]), extra)


def compile_plan(robot: RobotModel, levels: list[LevelSpec], contacts: list[Contact], *, level_kind: str,
                 dt: float, eliminate_tau: bool = True, torque_limits: bool = True,
                 force_reference: str = "weight_share", key: tuple = ()) -> Plan:
    """Build the plan of ``levels`` (its row layout, buffers and index arrays)."""
    nv, nb, na = robot.nv, robot.nb, robot.na
    acc = level_kind == ACCELERATION
    nF = sum(c.nf for c in contacts) if acc else 0
    n = nv + nF + (0 if (eliminate_tau or not acc) else na)
    blocks = {("udot" if acc else "qdot"): slice(0, nv)}
    off = nv
    for c in contacts if acc else []:
        blocks[c.name] = slice(off, off + c.nf)
        off += c.nf
    if acc and not eliminate_tau:
        blocks["tau"] = slice(nv + nF, n)

    # ---- frames to gather: built-in frame tasks and contacts
    slots: dict[int, int] = {}
    need_pose: list[bool] = []

    def slot(fid: int, pose: bool) -> int:
        if fid not in slots:
            slots[fid] = len(slots)
            need_pose.append(pose)
        elif pose:
            need_pose[slots[fid]] = True
        return slots[fid]

    for lv in levels:
        for t in lv.tasks:
            if isinstance(t, (FramePoseTask, FramePositionTask, FrameOrientationTask)):
                slot(t.frame_id, True)
    for c in contacts if acc else []:
        slot(c.frame_id, isinstance(c, Contact6D) or c.kp != 0.0)
    k = len(slots)
    uses_com = any(isinstance(t, ComTask) for lv in levels for t in lv.tasks)
    com_row = 6 * k if uses_com else -1
    joint_row = 6 * k + (3 if uses_com else 0)
    K = joint_row + na
    Jfeat = np.zeros((K, nv))
    Jfeat[np.arange(joint_row, K), nb + np.arange(na)] = 1.0
    qoff = 7 if robot.floating_base else 0

    # ---- rows, level by level
    m = 0
    groups: list[RowGroup] = []
    level_start, level_neq = [0], []
    t_rows: list[tuple] = []  # (dst, src, kp, kd, gain, w) per built-in task row
    t_entries, py_tasks, py_constraints = [], [], []
    t_pose = []  # (pose task, t_tgt start, stop, translation axes)
    c_dst, c_src, c_kd, c_kp = [], [], [], []
    c_anchor_entries = []  # (contact, rows in c_dst) of point contacts with a Baumgarte Kp
    fr_rows = []  # (contact index, friction rows of one contact)
    dyn_rows = tl_rows = reg_rows = slice(0, 0)
    nd = nb if eliminate_tau else nv
    rows_of_eq: list[tuple] = []

    def add(name, li, d, eq, code):
        nonlocal m
        groups.append(RowGroup(name, li, m, m + d, eq, code))
        m += d
        return slice(m - d, m)

    for li, lv in enumerate(levels):
        start = m
        # equality rows
        if "dynamics" in lv.physics and nd:
            dyn_rows = add("dynamics", li, nd, True, DYNAMICS)
        if "contact_motion" in lv.physics:
            for c in contacts:
                d = 3 if isinstance(c, PointContact) else 6
                sl = add(c.name, li, d, True, CONTACT_MOTION)
                s = slots[c.frame_id]
                c_dst.extend(range(sl.start, sl.stop))
                c_src.extend(range(6 * s, 6 * s + d))
                c_kd.extend([c.kd] * d)
                kp = c.kp if isinstance(c, PointContact) else 0.0
                if kp:
                    c_anchor_entries.append((c, slice(len(c_kp), len(c_kp) + d)))
                c_kp.extend([kp] * d)
        for t in lv.tasks:
            if t.dim == 0:
                continue
            sl = add(t.name, li, t.dim, True, FRAME_TASK)
            if isinstance(t, BUILTIN_TASKS):
                groups[-1].code = (COM_TASK if isinstance(t, ComTask) else
                                   POSTURE_TASK if isinstance(t, PostureTask) else FRAME_TASK)
                r0 = len(t_rows)
                if isinstance(t, ComTask):
                    src = com_row + t._rows
                    s = -1
                elif isinstance(t, PostureTask):
                    src = joint_row + t.joint_idx[t._rows]
                    s = -1
                else:
                    s = slots[t.frame_id]
                    feat = (np.arange(6) if isinstance(t, FramePoseTask) else
                            np.arange(3) if isinstance(t, FramePositionTask) else np.arange(3, 6))
                    src = 6 * s + feat[t._rows]
                for j, (dst, sr) in enumerate(zip(range(sl.start, sl.stop), src)):
                    t_rows.append((dst, int(sr)))
                ori = None
                if isinstance(t, (FramePoseTask, FrameOrientationTask)):
                    # rows of e that hold orientation axes, and which axes of log3(R* R^T) they are
                    o = 3 if isinstance(t, FramePoseTask) else 0
                    js = [j for j, r in enumerate(t._rows) if r >= o]
                    axes = np.array([int(t._rows[j]) - o for j in js], dtype=np.intp)
                    if js:
                        ori = (r0 + js[0], r0 + js[-1] + 1, None if axes.tolist() == [0, 1, 2] else axes)
                if isinstance(t, FramePoseTask):  # its SE3 target may be edited in place: read every tick
                    js = [j for j, r in enumerate(t._rows) if r < 3]
                    if js:
                        t_pose.append((t, r0 + js[0], r0 + js[-1] + 1,
                                       np.array([int(t._rows[j]) for j in js], dtype=np.intp)))
                t_entries.append([t, r0, r0 + t.dim, s, ori, -1, -1])
            else:
                groups[-1].code = PY_TASK
                py_tasks.append((t, sl))
        if "force_reg" in lv.physics and nF:
            reg_rows = add("force_regularization", li, 3 * len(contacts), True, FORCE_REG)
        level_neq.append(m - start)
        # inequality rows
        if "friction" in lv.physics:
            for ci, c in enumerate(contacts):
                C, _, _ = c.force_inequalities(np.eye(3))
                sl = add(f"friction:{c.name}", li, C.shape[0], False, FRICTION)
                fr_rows.append((ci, sl))
        if "torque_limits" in lv.physics and torque_limits and na:
            tl_rows = add("torque_limits", li, na, False, TORQUE_LIMITS)
        for cn in lv.constraints:
            if cn.max_rows is not None:
                d = int(cn.max_rows)
            else:
                _, lo_, _ = (cn.acceleration_bounds(robot, dt) if acc else cn.velocity_bounds(robot, dt))
                d = lo_.shape[0]
            sl = add(cn.name, li, d, False, PY_CONSTRAINT)
            py_constraints.append((cn, sl))
        level_start.append(m)

    G = np.zeros((m, n))
    lo = np.zeros(m)
    hi = np.zeros(m)
    sense = np.zeros(m, dtype=np.int32)
    for li in range(len(levels)):
        s = level_start[li]
        sense[s:s + level_neq[li]] = 5

    # constant blocks
    if dyn_rows.stop > dyn_rows.start and not eliminate_tau:
        G[dyn_rows, nv + nF:] = -robot.S.T
    if tl_rows.stop > tl_rows.start and not eliminate_tau:
        G[tl_rows, nv + nF:] = np.eye(na)
    # force regularisation: sqrt(w_reg) (F_net - F_ref) per contact, F_net the contact's net force
    # (a sole's 4 corners summed: its centre of pressure stays free, so a static humanoid reaches
    # its equilibrium with udot = 0; regularising each corner toward a quarter of the share put the
    # CoP at the sole centre and cost Talos |udot| = 0.69 at half-sitting)
    nc = len(contacts) if acc else 0
    reg_contact = np.repeat(np.arange(nc), 3)
    reg_sw = np.zeros(3 * nc)
    reg_coef = np.zeros(3 * nc)
    sixd = []
    jf_src = np.full(nF, -1, dtype=np.intp)
    foff = 0
    for ci, c in enumerate(contacts if acc else []):
        s = slots[c.frame_id]
        if isinstance(c, PointContact):
            jf_src[foff:foff + 3] = 6 * s + np.arange(3)
        else:
            # J_corners (12 x nv) = W (12 x 6) J6 with W = [I, -[R c_j]x] per corner
            W = np.zeros((12, 6))
            W[np.arange(12), np.tile(np.arange(3), 4)] = 1.0
            sixd.append((c, s, foff, W))
        sw = math.sqrt(c.reg_weight)
        reg_sw[3 * ci:3 * ci + 3] = sw
        reg_coef[3 * ci:3 * ci + 3] = sw * c.normal
        if reg_rows.stop > reg_rows.start:
            G[reg_rows.start + 3 * ci:reg_rows.start + 3 * ci + 3, nv + foff:nv + foff + c.nf] = \
                np.tile(sw * np.eye(3), (1, c.nf // 3))
        foff += c.nf
    # point-contact friction rows are constant; their normal-force rows' bounds follow the ramp
    fr_normal, fr_fmax, fr_fmin, fr_contact, fr6d = [], [], [], [], []
    for ci, sl in fr_rows:
        c = contacts[ci]
        f0 = blocks[c.name].start
        C, lo_c, hi_c = c.force_inequalities(np.eye(3))
        if isinstance(c, PointContact):
            G[sl, f0:f0 + c.nf] = C
            lo[sl], hi[sl] = np.maximum(lo_c, -BIG), np.minimum(hi_c, BIG)
            fr_normal.append(sl.stop - 1)
            fr_fmax.append(c.f_max)
            fr_fmin.append(c.f_min)
            fr_contact.append(ci)
        else:
            m1 = c.n_faces + 1
            # each corner's [pyramid; normal] rows = coef @ [t1; t2; n] (the basis of the sole normal)
            a = 2 * np.pi * np.arange(c.n_faces) / c.n_faces
            coef = np.zeros((m1, 3))
            coef[:-1, 0], coef[:-1, 1], coef[:-1, 2] = np.cos(a), np.sin(a), -c.mu * np.cos(np.pi / c.n_faces)
            coef[-1, 2] = 1.0
            blocks6 = [G[sl.start + j * m1:sl.start + (j + 1) * m1, f0 + 3 * j:f0 + 3 * j + 3] for j in range(4)]
            lo[sl], hi[sl] = -BIG, 0.0
            fidx = np.arange(len(fr_normal), len(fr_normal) + 4)
            for j in range(4):  # the normal rows' bounds follow the ramp, like a point contact's
                fr_normal.append(sl.start + j * m1 + c.n_faces)
                fr_fmax.append(c.f_max / 4)
                fr_fmin.append(c.f_min / 4)
                fr_contact.append(ci)
            fr6d.append((c, slots[c.frame_id], sl, f0, coef, np.zeros((3, 3)), np.zeros((m1, 3)), blocks6,
                         fidx, math.cos(math.pi / c.n_faces)))

    t_rows_a = np.array(t_rows, dtype=np.intp).reshape(-1, 2)
    R = t_rows_a.shape[0]
    plan = Plan(
        key=key, level_kind=level_kind, n=n, nv=nv, nb=nb, nF=nF, blocks=blocks, G=G, lo=lo, hi=hi,
        sense=sense, level_names=[lv.name for lv in levels],
        level_hard=np.array([lv.hard for lv in levels], dtype=bool),
        level_start=np.array(level_start, dtype=np.intp), level_neq=np.array(level_neq, dtype=np.intp),
        groups=groups, frame_ids=np.array(list(slots), dtype=np.intp),
        need_pose=np.array(need_pose, dtype=bool), frame_list=list(zip(slots, need_pose)), pos=np.zeros((k, 3)), rot=np.zeros((k, 3, 3)),
        Jfeat=Jfeat, drift=np.zeros(K), val=np.zeros(K), Jv=np.zeros(K), com_row=com_row,
        joint_row=joint_row, joint_q=qoff + np.arange(na),
        t_dst=t_rows_a[:, 0].copy(), t_runs=_runs(t_rows_a[:, 0]), t_src=t_rows_a[:, 1].copy(),
        t_sw=np.zeros(R), t_skp=np.zeros(R), t_skd=np.zeros(R), t_sgain=np.zeros(R), t_tgt=np.zeros(R),
        t_c0=np.zeros(R), t_J=np.zeros((R, nv)),
        t_e=np.zeros(R), t_rhs=np.zeros(R), t_tmp=np.zeros(R), t_entries=t_entries, t_pose=t_pose, py_tasks=py_tasks,
        py_constraints=py_constraints, contacts=list(contacts) if acc else [],
        c_dst=np.array(c_dst, dtype=np.intp), c_runs=_runs(np.array(c_dst, dtype=np.intp)),
        c_src=np.array(c_src, dtype=np.intp), c_J=np.zeros((len(c_dst), nv)), c_has_kd=any(c_kd),
        c_kd=np.array(c_kd, float), c_kp=np.array(c_kp, float), c_anchor=np.zeros(len(c_dst)),
        c_rhs=np.zeros(len(c_dst)), c_anchor_entries=c_anchor_entries, jf_src=jf_src,
        jf_is_cJ=bool(nF) and len(c_src) == nF and np.array_equal(np.array(c_src), jf_src),
        jf_points=np.flatnonzero(jf_src >= 0), Jf=np.zeros((nF, nv)), sixd=sixd, dyn_rows=dyn_rows,
        tl_rows=tl_rows, fr_normal_rows=np.array(fr_normal, dtype=np.intp),
        fr_point_fmax=np.array(fr_fmax, float), fr_point_fmin=np.array(fr_fmin, float),
        fr_point_contact=np.array(fr_contact, dtype=np.intp), fr6d=fr6d, reg_rows=reg_rows,
        reg_contact=reg_contact, reg_sw=reg_sw, reg_coef=reg_coef, force_reference=force_reference,
        weight_mg=float(robot.mass * np.linalg.norm(robot.gravity)), eliminate_tau=eliminate_tau,
        torque_limits=torque_limits, cweights=np.zeros(len(contacts) if acc else 0),
        fmax_buf=np.zeros(len(fr_normal)), fmin_buf=np.zeros(len(fr_normal)),
        cw_share=np.zeros(len(contacts) if acc else 0),
    )
    plan.views = _views(plan, robot)
    plan.tiebreak = np.zeros(n)
    plan.tiebreak[nv:nv + nF] = FORCE_TIEBREAK
    plan.contact_names = tuple(c.name for c in plan.contacts)
    plan.contact_slices = [blocks[c.name] for c in plan.contacts]
    plan.eq_idx = np.flatnonzero(sense == 5)
    plan.eq_buf = np.zeros(plan.eq_idx.size)
    plan.kernel = PlanKernel(plan, robot) if kernel_enabled() else None
    return plan


def _views(plan: Plan, robot: RobotModel) -> dict[str, np.ndarray]:
    """Views of the plan's (and the model's persistent) buffers that the fill writes every tick.

    Taken once: a slice assignment ``G[a:b, :nv] = X`` costs ~2.5 us from Python (index parsing),
    ``np.copyto(view, X)`` ~0.6 us (measured on the solo12 balance step)."""
    nv, nb, nF = plan.nv, plan.nb, plan.nF
    G, lo, hi, Jf = plan.G, plan.lo, plan.hi, plan.Jf
    M, h = robot._M, robot._nle
    V: dict = {
        "t_runs": [(G[g0:g1, :nv], lo[g0:g1], hi[g0:g1], plan.t_J[r0:r1], plan.t_rhs[r0:r1])
                   for g0, g1, r0, r1 in plan.t_runs],
        "c_runs": [(G[g0:g1, :nv], lo[g0:g1], hi[g0:g1],
                    (Jf if plan.jf_is_cJ else plan.c_J)[r0:r1], plan.c_rhs[r0:r1])
                   for g0, g1, r0, r1 in plan.c_runs],
    }
    c, j = plan.com_row, plan.joint_row
    Jft, dr, val = plan.Jfeat, plan.drift, plan.val
    # frame s: its 6 feature rows; the position rows' current value is the frame position itself
    V["frames"] = [(fid, pose, Jft[6 * s:6 * s + 6], dr[6 * s:6 * s + 6], val[6 * s:6 * s + 3], plan.rot[s])
                   for s, (fid, pose) in enumerate(plan.frame_list)]
    if c >= 0:
        V.update(com_J=Jft[c:c + 3], com_val=val[c:c + 3], com_drift=dr[c:c + 3])
    V["joint_val"] = val[j:]
    d, tl = plan.dyn_rows, plan.tl_rows
    if d.stop > d.start and plan.contacts:
        rows = slice(0, nb) if plan.eliminate_tau else slice(0, nv)
        V.update(dyn_GM=G[d, :nv], dyn_M=M[rows], dyn_GF=G[d, nv:nv + nF], dyn_JfT=Jf[:, rows].T,
                 dyn_h=h[rows], dyn_lo=lo[d], dyn_hi=hi[d])
    if tl.stop > tl.start and plan.contacts:
        if plan.eliminate_tau:
            V.update(tl_GM=G[tl, :nv], tl_M=M[nb:], tl_GF=G[tl, nv:nv + nF], tl_JfT=Jf[:, nb:].T,
                     tl_h=h[nb:], tl_lo=lo[tl], tl_hi=hi[tl])
        else:  # constant rows: tau itself within the limits
            lo[tl] = -robot.tau_limit
            hi[tl] = robot.tau_limit
    return V


# the entries of -[r]x in the 12 x 6 corner map W (rows 3j+a, columns 3+b): -[r]x = [[0, r2, -r1],
# [-r2, 0, r0], [r1, -r0, 0]] per corner
_SK_ROWS = np.array([3 * j + a for j in range(4) for a in (0, 0, 1, 1, 2, 2)])
_SK_COLS = np.array([3 + b for _ in range(4) for b in (1, 2, 0, 2, 0, 1)])
_SK_AXIS = np.array([2, 1, 2, 0, 1, 0])
_SK_SIGN = np.tile(np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0]), 4)


def _runs(dst: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Contiguous runs of the destination rows: [(g0, g1, r0, r1)] with dst[r0:r1] == g0:g1."""
    out = []
    r0 = 0
    for i in range(1, len(dst) + 1):
        if i == len(dst) or dst[i] != dst[i - 1] + 1:
            out.append((int(dst[r0]), int(dst[i - 1]) + 1, r0, i))
            r0 = i
    return out


# ---------------------------------------------------------------------------------------- fill
def _sync_task(plan: Plan, entry: list) -> None:
    """Copy a built-in task's gains, weights, targets and reference derivatives into its plan rows,
    pre-multiplied by sqrt(weight) (only when the task changed: its version counters)."""
    t, r0, r1 = entry[0], entry[1], entry[2]
    rows = t._rows
    sw = plan.t_sw[r0:r1]
    np.sqrt(t.weight[rows], out=sw)
    np.multiply(sw, t.kp[rows], out=plan.t_skp[r0:r1])
    np.multiply(sw, t.kd[rows], out=plan.t_skd[r0:r1])
    np.multiply(sw, t.gain[rows], out=plan.t_sgain[r0:r1])
    plan.t_tgt[r0:r1] = t.linear_target()[rows]
    if plan.level_kind == ACCELERATION:
        plan.t_c0[r0:r1] = sw * (t.a_ref[rows] + t.kd[rows] * t.v_ref[rows])
    else:
        plan.t_c0[r0:r1] = sw * t.v_ref[rows]
    entry[5], entry[6] = t._pver, t._rver


def gather(plan: Plan, robot: RobotModel) -> None:
    """Read this tick's frame Jacobians, drifts and poses (Pinocchio's cache of robot.update)."""
    model, data = robot.model, robot.data
    acc = plan.level_kind == ACCELERATION
    val = plan.val
    copyto, jac, cacc, oMf = np.copyto, pin.getFrameJacobian, pin.getFrameClassicalAcceleration, data.oMf
    for fid, pose, Jv, dv, pv, rv in plan.views["frames"]:
        copyto(Jv, jac(model, data, fid, LWA))
        if acc:
            copyto(dv, cacc(model, data, fid, LWA).vector)
        if pose:
            M = oMf[fid]
            copyto(pv, M.translation)
            copyto(rv, M.rotation)
    V = plan.views
    if plan.com_row >= 0:
        copyto(V["com_J"], data.Jcom)
        copyto(V["com_val"], robot.com)
        if acc:
            copyto(V["com_drift"], robot.com_drift)
    robot.q.take(plan.joint_q, out=V["joint_val"])


def fill(plan: Plan, robot: RobotModel, dt: float) -> None:
    """Write this tick's rows into the plan's buffers (robot.update(q, v) must have run)."""
    acc = plan.level_kind == ACCELERATION
    for entry in plan.t_entries:  # built-in tasks' changed gains, weights, targets -> their plan rows
        t = entry[0]
        if entry[5] != t._pver or entry[6] != t._rver:
            _sync_task(plan, entry)
    for t, r0, r1, axes in plan.t_pose:
        plan.t_tgt[r0:r1] = t.target.translation[axes]
    if plan.kernel is not None:  # the compiled twin of _fill_builtin and of the joint limits (wbc/kernel.py)
        plan.kernel.fill(plan, robot, dt)
        py_constraints = plan.kernel.py_constraints
    else:
        _fill_builtin(plan, robot)
        py_constraints = plan.py_constraints
    # ---- user tasks (python entries)
    G, lo, hi = plan.G, plan.lo, plan.hi
    for t, sl in plan.py_tasks:
        J, b = t.acceleration_rows(robot, dt) if acc else t.velocity_rows(robot, dt)
        sw = np.sqrt(t.row_weights())
        G[sl, :J.shape[1]] = J * sw[:, None]
        lo[sl] = b * sw
        hi[sl] = lo[sl]
    for cn, sl in py_constraints:
        C, l, u = cn.acceleration_bounds(robot, dt) if acc else cn.velocity_bounds(robot, dt)
        k, d = l.shape[0], sl.stop - sl.start
        if k == d:
            G[sl, :C.shape[1]] = C
            np.clip(l, -BIG, BIG, out=lo[sl])
            np.clip(u, -BIG, BIG, out=hi[sl])
        elif cn.max_rows is not None and k < d:  # the unused reserved rows: 0 in (-BIG, BIG)
            a = sl.start
            G[a:a + k, :C.shape[1]] = C
            np.clip(l, -BIG, BIG, out=lo[a:a + k])
            np.clip(u, -BIG, BIG, out=hi[a:a + k])
            G[a + k:sl.stop] = 0.0
            lo[a + k:sl.stop] = -BIG
            hi[a + k:sl.stop] = BIG
        else:
            raise InputError(f"constraint {cn.name!r} gave {k} rows where its plan has {d}: a constraint "
                             "whose row count varies sets max_rows")


def _fill_builtin(plan: Plan, robot: RobotModel) -> None:
    """The Python fill of the built-in rows (the reference of the kernel): gather, tasks, physics."""
    acc = plan.level_kind == ACCELERATION
    gather(plan, robot)
    # ---- built-in tasks (rows pre-multiplied by sqrt(w)):
    #      acceleration  a_ref + Kp e + Kd (v_ref - J v) - Jdot v ;  velocity  v_ref + K e
    if plan.t_dst.size:
        src, e, rhs, tmp = plan.t_src, plan.t_e, plan.t_rhs, plan.t_tmp
        plan.val.take(src, out=e)
        np.subtract(plan.t_tgt, e, out=e)
        for entry in plan.t_entries:  # orientation rows: e = log3(R* R^T) (world axes)
            ori = entry[4]
            if ori is not None:
                ev = pin.log3(entry[0].target_rotation() @ plan.rot[entry[3]].T)
                e[ori[0]:ori[1]] = ev if ori[2] is None else ev[ori[2]]
        if acc:
            np.dot(plan.Jfeat, robot.v, out=plan.Jv)
            plan.Jv.take(src, out=tmp)
            tmp *= plan.t_skd
            np.multiply(plan.t_skp, e, out=rhs)
            rhs -= tmp
            rhs += plan.t_c0
            plan.drift.take(src, out=tmp)
            tmp *= plan.t_sw
            rhs -= tmp
        else:
            np.multiply(plan.t_sgain, e, out=rhs)
            rhs += plan.t_c0
        tJ = plan.t_J
        plan.Jfeat.take(src, axis=0, out=tJ)
        tJ *= plan.t_sw[:, None]
        for Gv, lov, hiv, Jv, rv in plan.views["t_runs"]:
            np.copyto(Gv, Jv)
            np.copyto(lov, rv)
            np.copyto(hiv, rv)
    if acc and plan.contacts:
        _fill_physics(plan, robot)


def _fill_physics(plan: Plan, robot: RobotModel) -> None:
    """Dynamics, contact motion, friction, torque limits and force regularisation rows."""
    nv, nb, nF = plan.nv, plan.nb, plan.nF
    G, lo, hi = plan.G, plan.lo, plan.hi
    contacts = plan.contacts
    w = plan.cweights
    w[:] = [c.weight for c in contacts]
    # contact motion:  J_c udot = -Jdot_c v - Kd J_c v - Kp (r - r0)
    src = plan.c_src
    cJ = plan.Jf if plan.jf_is_cJ else plan.c_J
    if src.size:
        plan.Jfeat.take(src, axis=0, out=cJ)
        rhs = plan.c_rhs
        plan.drift.take(src, out=rhs)
        np.negative(rhs, out=rhs)
        if plan.c_has_kd:
            rhs -= plan.c_kd * (cJ @ robot.v)
        if plan.c_anchor_entries:
            for c, sl in plan.c_anchor_entries:
                plan.c_anchor[sl] = c.anchor
            rhs -= plan.c_kp * (plan.val[src] - plan.c_anchor)
        for Gv, lov, hiv, Jv, rv in plan.views["c_runs"]:
            np.copyto(Gv, Jv)
            np.copyto(lov, rv)
            np.copyto(hiv, rv)
    # force Jacobian: point rows from the features, 6D corners J_lin - [R c]x J_ang
    Jf = plan.Jf
    if not plan.jf_is_cJ:
        Jf[plan.jf_points] = plan.Jfeat[plan.jf_src[plan.jf_points]]
        for c, s, f0, W in plan.sixd:
            r = c.corners @ plan.rot[s].T  # (4, 3) corners in world axes
            # -[r]x in each corner's rows, columns 3:6 (v_corner = v + w x r = v - [r]x w)
            W[_SK_ROWS, _SK_COLS] = r[:, _SK_AXIS].ravel() * _SK_SIGN
            np.dot(W, plan.Jfeat[6 * s:6 * s + 6], out=Jf[f0:f0 + 12])
    V = plan.views
    if "dyn_GM" in V:  # eliminated tau: [M_u  -J_f,u^T] x = -h_u ; full: [M  -J_f^T  -S^T] x = -h
        np.copyto(V["dyn_GM"], V["dyn_M"])
        np.negative(V["dyn_JfT"], out=V["dyn_GF"])
        np.negative(V["dyn_h"], out=V["dyn_lo"])
        np.copyto(V["dyn_hi"], V["dyn_lo"])
    if "tl_GM" in V:  # tau = M_a udot + h_a - J_f,a^T F  within +-tau_max
        np.copyto(V["tl_GM"], V["tl_M"])
        np.negative(V["tl_JfT"], out=V["tl_GF"])
        tmax = robot.tau_limit
        np.add(tmax, V["tl_h"], out=V["tl_lo"])
        np.negative(V["tl_lo"], out=V["tl_lo"])
        np.subtract(tmax, V["tl_h"], out=V["tl_hi"])
    # friction: the normal-force rows' bounds follow the ramp weight (a sole's mu and force bounds are
    # read every tick, as its force_inequalities does); the 6D pyramid rows follow the sole's normal
    for c, _, _, _, coef, _, _, _, fidx, cpn in plan.fr6d:
        coef[:-1, 2] = -c.mu * cpn
        plan.fr_point_fmax[fidx] = 0.25 * c.f_max
        plan.fr_point_fmin[fidx] = 0.25 * c.f_min
    if plan.fr_normal_rows.size:
        fmax, fmin = plan.fmax_buf, plan.fmin_buf
        w.take(plan.fr_point_contact, out=fmax)
        fmax *= plan.fr_point_fmax
        hi[plan.fr_normal_rows] = fmax
        np.minimum(plan.fr_point_fmin, fmax, out=fmin)
        lo[plan.fr_normal_rows] = fmin
    for c, s, _, _, coef, B, Cc, blocks6, _, _ in plan.fr6d:  # pyramids about the sole's axes (R e_x, R e_y, R e_z)
        np.copyto(B, plan.rot[s].T)  # rows t1, t2, n: the sole's own axes
        np.dot(coef, B, out=Cc)
        for blk in blocks6:
            np.copyto(blk, Cc)
    # force regularisation  sqrt(w_reg) (F - F_ref)
    rg = plan.reg_rows
    if rg.stop > rg.start:
        ref = lo[rg]
        if plan.force_reference == "weight_share":
            tot = float(w.sum())
            cs = plan.cw_share
            np.multiply(w, plan.weight_mg / tot if tot > 0 else 0.0, out=cs)
            cs.take(plan.reg_contact, out=ref)
            ref *= plan.reg_coef  # sqrt(w_reg) x normal x share
        else:
            for i, c in enumerate(contacts):
                ref[3 * i:3 * i + 3] = c.f_ref.reshape(-1, 3).sum(axis=0)
            ref *= plan.reg_sw
        hi[rg] = ref


#: largest magnitude a matrix entry or an equality row's target may have (a task asking for
#: 1e10 m/s^2 is an overflowing gain or state, not a command): past it the tick is refused
MAX_ROW = 1e10


def check_finite(plan: Plan) -> None:
    """A few reductions over the buffers: a NaN, an inf or an absurd magnitude (an overflowing gain,
    a NaN target) is named instead of reaching the solver, whose run time such values do not bound.
    (NaN propagates through max/min; bounds of inequality rows are clipped to +-BIG.)"""
    G, lo, hi = plan.G, plan.lo, plan.hi
    e = plan.eq_buf
    hi.take(plan.eq_idx, out=e)
    g = max(float(G.max()), -float(G.min()))
    r = max(float(e.max()), -float(e.min())) if e.size else 0.0
    b = max(-float(lo.min()), float(hi.max()))
    if g <= MAX_ROW and r <= MAX_ROW and b <= BIG:  # (False for NaN)
        return
    big = lambda a: ~(np.abs(a) <= MAX_ROW)  # noqa: E731 - NaN and inf included
    bad = big(G).any(axis=1) | ((plan.sense == 5) & big(hi)) | ~(np.abs(lo) <= BIG) | ~(np.abs(hi) <= BIG)
    rows = np.flatnonzero(bad)
    names = sorted({g.name for g in plan.groups for r in rows if g.start <= r < g.stop}) or ["(unknown rows)"]
    raise InputError(f"non-finite or absurd rows (|entry| > {MAX_ROW:g}: an overflowing gain, a NaN "
                     f"target or state?) in: {', '.join(names)}")
