"""The typed records of a compiled plan (wbc/plan.py): a frozen layout and named row blocks.

The split follows crocoddyl's (a stateless *model* and a preallocated *data* object, Mastalli et
al. 2020): :class:`PlanLayout` is what a structure is (its variables, levels, row groups and
senses) and never changes after :func:`wbc.plan.compile_plan`; the row-block records
(:class:`Features`, :class:`TaskRows`, :class:`ContactRows`, :class:`DynamicsRows`,
:class:`FrictionRows`, :class:`ForceRegRows`) hold the index arrays and the preallocated buffers
that one fill writes every tick; :class:`Plan` holds the problem buffers ``G``, ``lo``, ``hi`` and
one of each record. Every record entry that used to be a positional tuple is a small named
dataclass (``slots=True``: an attribute read costs what a tuple index does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tasks.base import Constraint, RowDeclaration, Task
from .tasks.contact import Contact


@dataclass(eq=False)
class RowGroup:
    """A named block of rows (a task, a contact, the dynamics): for diagnostics and culprits."""

    name: str
    level: int
    start: int
    stop: int
    equality: bool
    code: int


@dataclass(frozen=True)
class PhysicsLayout:
    """Which physics blocks of the inverse dynamics a structure has, by row count (0: none).

    The one decision that :func:`wbc.plan.compile_plan` (which rows exist), :func:`wbc.plan.fill`
    (which rows it writes) and the kernel's binding (wbc/kernel.py) all read, so that every compiled
    row is filled whatever the contact set, zero contacts included (docs/theory.md §5-§6):

    * ``dynamics``: the equations of motion ``M u-dot + h = S^T tau + J_f^T F``, their nb unactuated
      rows (tau eliminated) or all nv rows (full form), on every acceleration-level plan that asks;
    * ``contact_motion``: ``J_c u-dot = -J-dot_c v ...``, 3 rows per point contact, 6 per sole;
    * ``friction``: the number of contacts whose pyramids and normal-force bounds exist (each has
      its own row count, ``force_inequalities``);
    * ``torque_limits``: na rows ``-tau_max <= tau <= tau_max`` (tau from the actuated rows when it is
      eliminated, the tau block itself otherwise);
    * ``force_reg``: 3 rows per contact (its net force toward its reference), only with forces;
    * ``nF``: the number of contact force variables.
    """

    dynamics: int = 0
    contact_motion: int = 0
    friction: int = 0
    torque_limits: int = 0
    force_reg: int = 0
    nF: int = 0

    @property
    def filled(self) -> bool:
        """Whether a tick runs the physics fill: a physics row exists, or contact forces do (the
        force Jacobian J_f that the solution's torques read)."""
        return bool(self.dynamics or self.contact_motion or self.friction or self.torque_limits
                    or self.force_reg or self.nF)


@dataclass(frozen=True, eq=False)
class LimitBlock:
    """A built-in joint-limit constraint whose rows the compiled kernel fills on the arrays its
    ``limit_declaration`` names (wbc/tasks/limits.py :class:`~wbc.tasks.limits.LimitDeclaration`:
    ``idx``, ``vmax`` and, for position limits, ``lo``, ``hi``, ``gain``, ``a_max``), at ``rows`` of G;
    ``kind``: JOINT_LIMITS or JOINT_VELOCITY_LIMITS (wbc/kernel.py; wbc.plan.LIMIT_CODE of the
    declared kind)."""

    constraint: Constraint
    rows: slice
    kind: int


# ------------------------------------------------------------------------------ the layout
@dataclass(frozen=True, eq=False, slots=True)
class LevelTable:
    """Where each of the L levels' rows are: level k holds rows ``start[k]:start[k + 1]`` of G, its
    ``neq[k]`` equality rows first; ``hard[k]``: a hard level (its rows must hold)."""

    names: list[str]
    hard: np.ndarray  # (L,) bool
    start: np.ndarray  # (L + 1,) intp
    neq: np.ndarray  # (L,) intp


@dataclass(frozen=True, eq=False, slots=True)
class PlanLayout:
    """What a compiled structure is (constant after compilation; the "model" of the split).

    ``x`` has ``n`` variables: the motion block (``nv``: q-dot or u-dot), ``nF`` contact forces, and
    tau in the full form (``blocks`` names them); ``nb`` unactuated velocity coordinates. ``sense``
    is DAQP's (int32: 5 an equality row, 0 an inequality row); ``eq_idx`` the equality rows;
    ``tiebreak`` the (n,) Hessian diagonal tie-break of the contact forces (wbc.plan.FORCE_TIEBREAK)."""

    key: tuple
    level_kind: str  # wbc.plan.VELOCITY | wbc.plan.ACCELERATION
    n: int
    nv: int
    nb: int
    nF: int
    blocks: dict[str, slice]
    levels: LevelTable
    groups: list[RowGroup]
    sense: np.ndarray
    eq_idx: np.ndarray
    tiebreak: np.ndarray
    physics: PhysicsLayout
    eliminate_tau: bool
    torque_limits: bool
    contact_names: tuple
    contact_slices: list


# ------------------------------------------------------------------------------ entries
@dataclass(slots=True, eq=False)
class Run:
    """A contiguous run of a block's destination rows: G rows ``g0:g1`` <- block rows ``r0:r1``."""

    g0: int
    g1: int
    r0: int
    r1: int


@dataclass(slots=True, eq=False)
class OrientationRows:
    """The orientation rows of a frame task: task-block rows ``e0:e1`` of e hold the ``axes`` of
    ``log3(R* R^T)`` (None: all three, in order)."""

    e0: int
    e1: int
    axes: np.ndarray | None


@dataclass(slots=True, eq=False)
class TaskEntryViews:
    """A built-in task's rows of the task block's per-row arrays (views), and a work buffer."""

    sw: np.ndarray
    skp: np.ndarray
    skd: np.ndarray
    sgain: np.ndarray
    tgt: np.ndarray
    c0: np.ndarray
    tmp: np.ndarray


@dataclass(slots=True, eq=False)
class TaskEntry:
    """A built-in task's rows ``r0:r1`` of the task block; ``slot``: its frame's gather slot (-1:
    the CoM or the joints); ``ori``: its orientation rows; ``decl``: the task's row declaration it
    was compiled for; ``pver``, ``rver``, ``dver``: the task's version counters (parameters,
    references, derivatives) when its rows were last synced (wbc.plan._sync_task); ``views``: its
    rows of the task block's arrays."""

    task: Task
    r0: int
    r1: int
    slot: int
    ori: OrientationRows | None
    decl: RowDeclaration
    pver: int = -1
    rver: int = -1
    dver: int = -1
    views: TaskEntryViews | None = None


@dataclass(slots=True, eq=False)
class PoseEntry:
    """A pose task's position rows ``r0:r1`` of the task block, the translation ``axes`` its
    (in-place editable) SE3 target gives them: read every tick."""

    task: Task
    r0: int
    r1: int
    axes: np.ndarray


@dataclass(slots=True, eq=False)
class PyTaskEntry:
    """A user's own task, filled through its Python methods into ``rows`` of G."""

    task: Task
    rows: slice


@dataclass(slots=True, eq=False)
class PyConstraintEntry:
    """A user's own constraint (or a built-in one the kernel does not fill), rows ``rows`` of G."""

    constraint: Constraint
    rows: slice


@dataclass(slots=True, eq=False)
class AnchorEntry:
    """A point contact with a Baumgarte Kp: its anchor goes to rows ``rows`` of the contact block."""

    contact: Contact
    rows: slice


@dataclass(slots=True, eq=False)
class SoleJacobian:
    """A sole (6D contact) in the force Jacobian: its frame's gather ``slot``, its forces from
    offset ``f0`` of F, ``W`` the 12 x 6 corner map ``[I, -[R c_j]x]`` (a work buffer)."""

    contact: Contact
    slot: int
    f0: int
    W: np.ndarray


@dataclass(slots=True, eq=False)
class SoleFriction:
    """A sole's friction rows ``rows`` of G: per corner ``[pyramid; normal] = coef @ [t1; t2; n]``.

    ``slot``: its frame's gather slot; ``col0``: the first column of its forces in G; ``coef``
    ((n_faces + 1) x 3), ``basis`` (3 x 3) and ``block`` ((n_faces + 1) x 3) work buffers;
    ``corners``: the 4 corner blocks of G (views); ``fidx``: its 4 entries in the friction record's
    point arrays; ``cos_n``: cos(pi / n_faces)."""

    contact: Contact
    slot: int
    rows: slice
    col0: int
    coef: np.ndarray
    basis: np.ndarray
    block: np.ndarray
    corners: list[np.ndarray]
    fidx: np.ndarray
    cos_n: float


# ------------------------------------------------------------------------------ row blocks
@dataclass(slots=True, eq=False)
class Features:
    """The gather: ``k`` frames (6 feature rows each: [linear; angular]), the CoM (3 rows from
    ``com_row``, -1: none) and the actuated joints (1 row each from ``joint_row``), stacked in
    ``Jfeat`` (K x nv), with their drifts J-dot v, current values (frame positions, CoM, joint
    positions) and ``Jv`` = Jfeat v (work buffer)."""

    frame_ids: np.ndarray  # (k,) int64
    need_pose: np.ndarray  # (k,) bool
    frame_list: list  # [(frame id, need_pose)] as Python ints/bools (what Pinocchio's bindings take)
    rot: np.ndarray  # (k, 3, 3)
    Jfeat: np.ndarray  # (K, nv)
    drift: np.ndarray  # (K,)
    val: np.ndarray  # (K,)
    Jv: np.ndarray  # (K,)
    com_row: int
    joint_row: int
    joint_q: np.ndarray  # (na,) int64: indices in q of the actuated joints' positions


@dataclass(slots=True, eq=False)
class TaskRows:
    """The built-in tasks' R rows: G rows ``dst`` from feature rows ``src``; per-row sqrt(w)
    (``sw``), sqrt(w) Kp, Kd, K (``skp``, ``skd``, ``sgain``), linear targets (``tgt``) and
    ``c0`` (acceleration level: sqrt(w) (a_ref + Kd v_ref); velocity level: sqrt(w) v_ref), copied
    from the tasks only when they change; ``J``, ``e``, ``rhs``, ``tmp``: work buffers."""

    dst: np.ndarray  # (R,) int64
    src: np.ndarray  # (R,) int64
    runs: list[Run]
    sw: np.ndarray
    skp: np.ndarray
    skd: np.ndarray
    sgain: np.ndarray
    tgt: np.ndarray
    c0: np.ndarray
    J: np.ndarray  # (R, nv)
    e: np.ndarray
    rhs: np.ndarray
    tmp: np.ndarray
    entries: list[TaskEntry]
    pose: list[PoseEntry]


@dataclass(slots=True, eq=False)
class ContactRows:
    """The contacts: their motion rows (G rows ``dst`` from feature rows ``src``, gains ``kd``,
    ``kp``, Baumgarte anchors) and the force Jacobian ``Jf`` (nF x nv): point rows from feature rows
    ``jf_src`` (-1: a sole's corner rows, from ``soles``); ``jf_is_cJ``: every contact is a point
    contact, J_f is the motion rows' Jacobian; ``cweights``: this tick's ramp weights."""

    contacts: list[Contact]
    dst: np.ndarray  # int64
    src: np.ndarray  # int64
    runs: list[Run]
    J: np.ndarray  # (rows, nv) work buffer
    has_kd: bool
    kd: np.ndarray
    kp: np.ndarray
    anchor: np.ndarray
    rhs: np.ndarray
    anchors: list[AnchorEntry]
    jf_src: np.ndarray  # (nF,) int64
    jf_is_cJ: bool
    jf_points: np.ndarray
    Jf: np.ndarray
    soles: list[SoleJacobian]
    cweights: np.ndarray


@dataclass(slots=True, eq=False)
class DynamicsRows:
    """The equations of motion's rows ``dynamics`` and the torque limits' rows ``torque_limits``
    (empty slices: none)."""

    dynamics: slice
    torque_limits: slice


@dataclass(slots=True, eq=False)
class FrictionRows:
    """The friction rows: the rows ``normal_rows`` bounding n.f of each contact point (their share
    ``point_fmax`` / ``point_fmin`` of the contact's bounds, ``point_contact`` its index) and the
    soles' pyramids; ``fmax_buf``, ``fmin_buf``: work buffers."""

    normal_rows: np.ndarray  # int64
    point_fmax: np.ndarray
    point_fmin: np.ndarray
    point_contact: np.ndarray  # int64
    soles: list[SoleFriction]
    fmax_buf: np.ndarray
    fmin_buf: np.ndarray


@dataclass(slots=True, eq=False)
class ForceRegRows:
    """The force regularisation's rows ``rows`` (3 per contact: its net force toward the
    ``reference``, "weight_share" of ``weight_mg`` or the contacts' own): each row's contact
    (``contact``), sqrt of its weight (``sw``), ``coef`` = normal * sqrt(w); ``share``: work buffer."""

    rows: slice
    contact: np.ndarray  # int64
    sw: np.ndarray
    coef: np.ndarray
    share: np.ndarray
    reference: str
    weight_mg: float


# ------------------------------------------------------------------------------ views
@dataclass(slots=True, eq=False)
class RunView:
    """A run's views: G rows (motion columns), their lo and hi, the block's Jacobian and rhs rows."""

    G: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    J: np.ndarray
    rhs: np.ndarray


@dataclass(slots=True, eq=False)
class FrameView:
    """A gathered frame: its id, whether its pose is read, its 6 feature rows of Jfeat and drift, its
    position rows of val, its rotation."""

    fid: int
    pose: bool
    J: np.ndarray
    drift: np.ndarray
    pos: np.ndarray
    rot: np.ndarray


@dataclass(slots=True, eq=False)
class ComView:
    """The CoM's feature rows of Jfeat, val and drift."""

    J: np.ndarray
    val: np.ndarray
    drift: np.ndarray


@dataclass(slots=True, eq=False)
class DynView:
    """The dynamics rows' views: ``G[rows, :nv]`` <- M rows, ``G[rows, nv:nv+nF]`` <- -J_f^T rows,
    lo = hi = -h."""

    GM: np.ndarray
    M: np.ndarray
    GF: np.ndarray
    JfT: np.ndarray
    h: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


@dataclass(slots=True, eq=False)
class TorqueLimitView:
    """The torque-limit rows' views: their bounds; with tau eliminated (``GM`` not None) also their
    M, -J_f^T and h blocks."""

    lo: np.ndarray
    hi: np.ndarray
    GM: np.ndarray | None = None
    M: np.ndarray | None = None
    GF: np.ndarray | None = None
    JfT: np.ndarray | None = None
    h: np.ndarray | None = None


@dataclass(slots=True, eq=False)
class PlanViews:
    """Preallocated views of the plan's (and the model's persistent) buffers that the Python fill
    writes every tick (a slice assignment from Python costs ~2.5 us, ``np.copyto(view, X)`` ~0.6 us)."""

    t_runs: list[RunView]
    c_runs: list[RunView]
    frames: list[FrameView]
    com: ComView | None
    joint_val: np.ndarray
    dyn: DynView | None
    tl: TorqueLimitView | None


# ------------------------------------------------------------------------------ the plan
@dataclass(eq=False, slots=True)
class Plan:
    """One compiled problem: the frozen ``layout``, the problem buffers ``G`` (m x n), ``lo``,
    ``hi`` (m), one record per row block, the Python entries and the kernel (None: the Python fill).

    The properties below forward the layout's fields that the solver reads (``plan.n``,
    ``plan.sense``, the level table...)."""

    layout: PlanLayout
    G: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    feat: Features
    tasks: TaskRows
    contact: ContactRows
    dyn: DynamicsRows
    friction: FrictionRows
    force_reg: ForceRegRows
    py_tasks: list[PyTaskEntry]
    py_constraints: list[PyConstraintEntry]
    limit_blocks: list[LimitBlock]  # the joint limits a kernel fills natively
    views: PlanViews
    eq_buf: np.ndarray  # work buffer of check_finite
    kernel: object | None = None  # wbc.kernel.PlanKernel

    # the layout, as the solver and the formulations read it
    n = property(lambda self: self.layout.n)
    nv = property(lambda self: self.layout.nv)
    nb = property(lambda self: self.layout.nb)
    nF = property(lambda self: self.layout.nF)
    key = property(lambda self: self.layout.key)
    level_kind = property(lambda self: self.layout.level_kind)
    blocks = property(lambda self: self.layout.blocks)
    sense = property(lambda self: self.layout.sense)
    eq_idx = property(lambda self: self.layout.eq_idx)
    tiebreak = property(lambda self: self.layout.tiebreak)
    groups = property(lambda self: self.layout.groups)
    physics = property(lambda self: self.layout.physics)
    level_names = property(lambda self: self.layout.levels.names)
    level_hard = property(lambda self: self.layout.levels.hard)
    level_start = property(lambda self: self.layout.levels.start)
    level_neq = property(lambda self: self.layout.levels.neq)
    contacts = property(lambda self: self.contact.contacts)
    contact_names = property(lambda self: self.layout.contact_names)
    contact_slices = property(lambda self: self.layout.contact_slices)
    Jf = property(lambda self: self.contact.Jf)

    @property
    def n_levels(self) -> int:
        return len(self.layout.levels.names)

    def level_rows(self, k: int) -> tuple[slice, slice]:
        """(equality rows, inequality rows) of level k."""
        lv = self.layout.levels
        s, e = int(lv.start[k]), int(lv.start[k + 1])
        q = s + int(lv.neq[k])
        return slice(s, q), slice(q, e)

