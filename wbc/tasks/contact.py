"""Contacts: point (3D) and 6D (a rectangular sole), friction pyramids, force bounds and ramps.

A contact contributes (docs/theory.md §5.2):

* motion rows (hard):  J_c u-dot + J-dot_c u = -Kd J_c u - Kp (r_c - r_c0)
  (the plain J_c u-dot + J-dot_c u = 0 with a small Baumgarte stabilisation, Kp = Kd = 0 by default)
* force variables F_c whose generalized force is J_f^T F_c: for a point contact F_c is the 3D force
  at the point (J_f = J_c, linear rows); for a 6D contact F_c are 4 corner forces of the sole
  (J_f = stacked corner Jacobians), which makes the centre-of-pressure and yaw-torque limits
  follow from the corner friction pyramids;
* inequalities on F_c: each point force inside a friction pyramid with ``n_faces`` faces inscribed in
  the Coulomb cone of coefficient mu, and f_min <= n . f <= w f_max with the ramp weight w in [0, 1]
  (w ramps to 0 before lift-off and back up after touchdown so forces never jump).

What a contact's rows are is declared once (:attr:`Contact.declaration`, a
:class:`ContactDeclaration`: its motion feature, anchor gain, force map, nf, friction rows): the
contact's own :meth:`~Contact.motion_rows` and :meth:`~Contact.force_jacobian` compute from it, and
the compiled plan (wbc/plan.py) reads it, not the contact's class. The laws the plan vectorises are
the functions here (:func:`sole_force_map`, :func:`pyramid_coefficients`); tests/test_plan.py
``test_plan_rows_equal_python_rows`` holds the plan's rows to the methods, and
tests/test_contact_declaration.py both to Pinocchio and hand derivations.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .._validate import robot_model, scalar, vector
from ..errors import InputError
from ..model.robot import RobotModel
from .features import POSE, POSITION, FrameFeature

#: how a contact's force variables map to its frame's wrench (:attr:`ContactDeclaration.force`):
#: one 3D force at the frame origin, or 3D forces at a sole's 4 corners
POINT_FORCE, SOLE_CORNERS = "point_force", "sole_corners"


def _friction(mu, n_faces, who: str) -> tuple[float, int]:
    """(mu, n_faces) checked: mu > 0 and finite (a Coulomb coefficient), n_faces an integer >= 3."""
    mu = scalar(mu, f"{who} friction coefficient mu", positive=True)
    if isinstance(n_faces, (bool, np.bool_)) or not isinstance(n_faces, (int, np.integer)) or n_faces < 3:
        raise InputError(f"{who}: n_faces (friction pyramid faces) must be an integer >= 3, got {n_faces!r}")
    return mu, int(n_faces)


def _force_bounds(f_min, f_max, who: str) -> tuple[float, float]:
    """(f_min, f_max) checked: finite, 0 <= f_min <= f_max (N; a contact pushes, never pulls)."""
    lo = scalar(f_min, f"{who} f_min (N)", nonnegative=True)
    hi = scalar(f_max, f"{who} f_max (N)", positive=True)
    if lo > hi:
        raise InputError(f"{who}: f_min {lo} > f_max {hi}")
    return lo, hi


def pyramid_coefficients(mu: float, n_faces: int) -> np.ndarray:
    """A friction pyramid's rows in its own basis (t1, t2, n): ((n_faces + 1) x 3).

    Face k (rows 0..n_faces-1): [cos a_k, sin a_k, -mu cos(pi / n_faces)], a_k = 2 pi k / n_faces (the
    pyramid inscribed in the cone |f_t| <= mu f_n has its faces at distance mu cos(pi/n) from the
    axis); the last row [0, 0, 1] is the normal force n . f. The one law of every pyramid of wbc: a
    point contact's (:func:`friction_pyramid`, about its world normal), a sole corner's
    (:meth:`Contact6D.force_inequalities`, about the sole's axes) and the compiled plan's (wbc/plan.py,
    the sole's rows ``coef @ [t1; t2; n]`` every tick, held to ``force_inequalities`` by
    tests/test_contact_declaration.py)."""
    a = 2 * np.pi * np.arange(n_faces) / n_faces
    coef = np.zeros((n_faces + 1, 3))
    coef[:-1, 0], coef[:-1, 1], coef[:-1, 2] = np.cos(a), np.sin(a), -mu * np.cos(np.pi / n_faces)
    coef[-1, 2] = 1.0
    return coef


def pyramid_rows(coef: np.ndarray, t1: np.ndarray, t2: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The rows G (k x 3) of the coefficients ``coef`` (k x 3, :func:`pyramid_coefficients`) in the
    world basis t1, t2, n (unit 3-vectors): G_k = coef_k0 t1 + coef_k1 t2 + coef_k2 n."""
    return coef[:, 0:1] * t1 + coef[:, 1:2] * t2 + coef[:, 2:3] * n


def friction_pyramid(mu: float, n_faces: int, normal: np.ndarray) -> np.ndarray:
    """Rows G (n_faces x 3) with G f <= 0 <=> f inside the pyramid inscribed in the cone |f_t| <= mu f_n.

    Face k: (cos a_k t1 + sin a_k t2) . f - mu cos(pi / n_faces) n . f <= 0, a_k = 2 pi k / n_faces
    (:func:`pyramid_coefficients`; t1, t2 two world tangents of the normal n).
    """
    if n_faces < 3:
        raise InputError(f"a friction pyramid needs at least 3 faces, got {n_faces}")
    if not mu > 0:
        raise InputError(f"friction coefficient must be positive, got {mu}")
    n = normal / np.linalg.norm(normal)
    t1 = np.cross(n, [1.0, 0, 0]) if abs(n[0]) < 0.9 else np.cross(n, [0, 1.0, 0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    # a_0 = 0: with 4 faces the normals are +-t1, +-t2, i.e. |f_t1|, |f_t2| <= mu cos(pi/4) f_n
    return pyramid_rows(pyramid_coefficients(mu, n_faces)[:-1], t1, t2, n)


# the entries -[r_i]x of a sole's force map (sole_force_map): row 3 i + a, column 3 + b, from axis
# _SK_AXIS of r_i with sign _SK_SIGN ([[0, r2, -r1], [-r2, 0, r0], [r1, -r0, 0]] per corner)
_SK_ROWS = np.array([3 * j + a for j in range(4) for a in (0, 0, 1, 1, 2, 2)])
_SK_COLS = np.array([3 + b for _ in range(4) for b in (1, 2, 0, 2, 0, 1)])
_SK_AXIS = np.array([2, 1, 2, 0, 1, 0])
_SK_SIGN = np.tile(np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0]), 4)


def sole_force_map(corners: np.ndarray, rotation: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """W (12 x 6): a sole's 4 corner forces against its frame's twist and wrench (docs/theory.md §5.2).

    Corner i at r_i = R c_i from the frame origin (world axes) moves at v + omega x r_i =
    ``[I, -[r_i]x] [v; omega]``, so its point Jacobian is rows 3 i..3 i + 2 of W J_frame (J_frame the
    LOCAL_WORLD_ALIGNED frame Jacobian, ``[linear; angular]``) and the corner forces F (12,) exert the
    frame wrench ``W^T F = [sum f_i; sum r_i x f_i]`` (N, N m; about the frame origin, world axes). The one
    implementation of the map: :meth:`Contact.force_jacobian`, :meth:`Contact6D.wrench` and the
    compiled plan's fill (wbc/plan.py, ``out`` its preallocated W) call it.

    Args:
        corners: (4, 3) corner positions in the sole frame (m).
        rotation: (3, 3) the sole frame's world rotation R.
        out: a (12, 6) array whose identity columns 0..2 are already written (None: a new one).

    Returns:
        W (``out`` where given).
    """
    if out is None:
        out = np.zeros((12, 6))
        out[np.arange(12), np.tile(np.arange(3), 4)] = 1.0
    r = corners @ rotation.T  # (4, 3) corners in world axes
    out[_SK_ROWS, _SK_COLS] = r[:, _SK_AXIS].ravel() * _SK_SIGN
    return out


@dataclass(frozen=True, slots=True, eq=False)
class ContactDeclaration:
    """What a contact's rows are, declared once (:attr:`Contact.declaration`): what the compiled plan
    (wbc/plan.py) reads of a contact, and what the contact's own row methods compute from.

    Attributes:
        motion: the feature its motion rows hold still (:class:`~wbc.tasks.features.FrameFeature`):
            the frame origin's position (a point contact: 3 rows, linear) or the frame's pose (a
            sole: 6 rows [linear; angular]); its ``cols`` are the rows of the frame's 6 gathered ones.
        anchor_gain: the Baumgarte stiffness Kp (1/s^2) of the position error r - r0 in the motion
            rows (a point contact's ``kp``; 0 for a sole, which has none).
        force: how the force variables map to the frame wrench: POINT_FORCE (one 3D force at the
            frame origin, J_f = the position rows J_P) or SOLE_CORNERS (3D forces at the 4 corners,
            J_f = W J_frame, :func:`sole_force_map`).
        nf: the number of force variables (3 or 12).
        n_points: the force points (1 or 4), each with its own friction pyramid and normal-force row.
        n_faces: the faces of each pyramid.
    """

    motion: FrameFeature
    anchor_gain: float
    force: str
    nf: int
    n_points: int
    n_faces: int

    @property
    def motion_dim(self) -> int:
        """The motion rows: 3 (a point) or 6 (a sole)."""
        return self.motion.dim

    @property
    def needs_placement(self) -> bool:
        """Whether the rows read the frame placement oMf: the anchor error reads its position, a sole's
        corners and pyramids its rotation."""
        return self.force is SOLE_CORNERS or self.anchor_gain != 0.0

    @property
    def friction_rows(self) -> int:
        """The friction rows: per force point, its ``n_faces`` pyramid rows and its normal-force row."""
        return self.n_points * (self.n_faces + 1)


class _PlanConstant:
    """A contact parameter that is a constant of the compiled plan's rows: set through
    :func:`wbc._validate.scalar` (finite, >= 0; InputError naming the contact) and bumping the
    contact's structure version, so the formulation recompiles its plan."""

    def __init__(self, doc: str):
        self.__doc__ = doc

    def __set_name__(self, owner, name: str) -> None:
        self.name, self.slot = name, "_" + name

    def __get__(self, obj, owner=None):
        return self if obj is None else getattr(obj, self.slot)

    def __set__(self, obj, value) -> None:
        setattr(obj, self.slot, scalar(value, f"contact {obj.name!r} {self.name}", nonnegative=True))
        obj._sver += 1


class Contact(ABC):
    """A rigid contact of a robot frame with the environment (the explicit contact interface).

    It owns ``nf`` force variables F_c (generalized force J_f^T F_c), motion rows that keep the
    contact still, and inequalities on F_c. Every attribute the formulations read is set by the
    constructor: ``name``, ``frame``, ``frame_id``, ``nf``, ``normal`` (world unit normal), ``mu``,
    ``f_min``, ``f_max``, ``kp``, ``kd``, ``reg_weight``, ``weight`` (force ramp in [0, 1]),
    ``f_ref`` (force reference of the regularisation, size nf) and ``robot``.
    """

    name: str
    frame: str
    frame_id: int
    nf: int
    kind: str
    robot: RobotModel | None = None
    #: structure version read by the formulations' compiled plans: bumped when the regularisation
    #: weight or the Baumgarte gains change (they are constants of the plan's rows)
    _sver: int = 0

    reg_weight = _PlanConstant("weight of the force regularisation of the contact's net force (1/N^2)")
    kp = _PlanConstant("Baumgarte stiffness of the contact motion rows (1/s^2)")
    kd = _PlanConstant("Baumgarte damping of the contact motion rows (1/s)")

    _decl: ContactDeclaration | None = None
    _decl_key: tuple = ()

    @abstractmethod
    def _declare(self) -> ContactDeclaration:
        """This contact's declaration, built from its current parameters."""

    @property
    def declaration(self) -> ContactDeclaration:
        """What this contact's rows are (:class:`ContactDeclaration`), rebuilt when a plan constant
        (``kp``, ``kd``, ``reg_weight``: the structure version) or ``n_faces`` changes."""
        key = (self._sver, self.n_faces)
        if self._decl_key != key:
            self._decl, self._decl_key = self._declare(), key
        return self._decl

    def motion_rows(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        """(J_c, b_c) with J_c u-dot = b_c: the declared motion feature does not move (docs/theory.md
        §5.2), b_c = -(J-dot_c v + Kd J_c v + Kp (r - r0)) (Kp: the declaration's ``anchor_gain``,
        r - r0 the frame origin's offset from ``anchor``, m). J_c is the feature's Jacobian (the
        robot's cached array or a view of its rows). The compiled plan's vectorised fill of the same
        rows is held to this method by tests/test_plan.py ``test_plan_rows_equal_python_rows`` and
        tests/test_contact_declaration.py (to 1e-12)."""
        d = self.declaration
        m = d.motion
        J = m.jacobian(robot)
        if self.kd:
            b = J @ robot.v
            b *= self.kd
            b += m.drift(robot)
        else:
            b = m.drift(robot).copy()
        if d.anchor_gain:
            e = robot.frame_position(self.frame_id) - self.anchor
            e *= d.anchor_gain
            b += e
        np.negative(b, out=b)
        return J, b

    def force_jacobian(self, robot: RobotModel) -> np.ndarray:
        """J_f (nf x nv): the generalized force of F_c is J_f^T F_c. A point force: the frame origin's
        position rows J_P (the robot's cached rows); a sole's corners: W J_frame
        (:func:`sole_force_map`). Held to the plan's fill as :meth:`motion_rows` is."""
        d = self.declaration
        if d.force is POINT_FORCE:
            return d.motion.jacobian(robot)
        R = robot.frame_placement(self.frame_id).rotation
        return sole_force_map(self.corners, R) @ robot.frame_jacobian(self.frame_id)

    @abstractmethod
    def force_inequalities(self, rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, lo, hi) on F_c (``declaration.friction_rows`` rows); ``rotation``: the contact frame's
        world rotation (6D contacts)."""


class PointContact(Contact):
    """A point (3D) contact at a frame origin (a foot sphere centre)."""

    kind = "point"

    def __init__(self, frame: str, robot: RobotModel, *, name: str | None = None, mu: float = 0.7,
                 n_faces: int = 4, normal=(0.0, 0.0, 1.0), f_min: float = 0.0, f_max: float = 1e3,
                 kp: float = 0.0, kd: float = 0.0, reg_weight: float = 1e-5):
        """Arguments (checked here, :class:`InputError` naming the contact): ``mu`` > 0 finite,
        ``n_faces`` >= 3 (integer), ``normal`` a finite non-zero 3-vector (world, normalised here),
        0 <= ``f_min`` <= ``f_max`` < inf (N, along the normal), ``kp``, ``kd`` >= 0 (1/s^2, 1/s),
        ``reg_weight`` >= 0."""
        self.name = name or f"contact:{frame}"
        who = f"contact {self.name!r}"
        self.robot = robot_model(robot, who)
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.nf = 3
        self.mu, self.n_faces = _friction(mu, n_faces, who)
        nrm = vector(normal, 3, f"{who} normal")
        length = float(np.linalg.norm(nrm))
        if not length > 1e-9:
            raise InputError(f"{who}: normal must be a non-zero vector, got {nrm.tolist()}")
        self.normal = nrm / length
        self.f_min, self.f_max = _force_bounds(f_min, f_max, who)
        self.kp, self.kd, self.reg_weight = kp, kd, reg_weight  # (checked by _PlanConstant)
        self.weight = 1.0  # force ramp factor in [0, 1]
        self.anchor = np.zeros(3)
        self.f_ref = np.zeros(3)
        self._G = friction_pyramid(self.mu, self.n_faces, self.normal)

    def set_anchor_from_robot(self, robot: RobotModel) -> None:
        self.anchor[:] = robot.frame_position(self.frame_id)

    def set_force_reference(self, f) -> None:
        self.f_ref[:] = vector(f, 3, f"contact {self.name!r} force reference")

    def _declare(self) -> ContactDeclaration:
        """The frame origin's position held still (3 rows, anchored by ``kp``), one force at it."""
        return ContactDeclaration(FrameFeature(self.frame_id, POSITION), self.kp, POINT_FORCE, 3, 1, self.n_faces)

    def force_inequalities(self, rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, lo, hi) on F: pyramid rows <= 0 and f_min <= n.f <= w f_max (``rotation`` unused:
        the normal is the world one given at construction)."""
        G = self._G
        k = G.shape[0] + 1
        C = np.empty((k, 3))
        C[:-1] = G
        C[-1] = self.normal
        hi = np.zeros(k)
        lo = np.full(k, -np.inf)
        fmax = self.weight * self.f_max
        lo[-1] = min(self.f_min, fmax)
        hi[-1] = fmax
        return C, lo, hi

    def __repr__(self) -> str:
        return f"PointContact({self.frame!r}, mu={self.mu})"


class Contact6D(Contact):
    """A flat rectangular contact (a humanoid sole) with 4 corner forces.

    Corners at (+lxp | -lxn, +lyp | -lyn) in the contact frame (z = normal). The motion rows keep the
    whole frame (6D) still; each corner force lies in its own friction pyramid.
    """

    kind = "6d"

    def __init__(self, frame: str, robot: RobotModel, *, name: str | None = None, mu: float = 0.3,
                 lxp: float = 0.1, lxn: float = 0.11, lyp: float = 0.069, lyn: float = 0.069,
                 n_faces: int = 4, f_min: float = 0.0, f_max: float = 1e4, kd: float = 0.0,
                 reg_weight: float = 1e-5):
        """Arguments (checked here, :class:`InputError` naming the contact): ``mu`` > 0 finite,
        ``n_faces`` >= 3, the sole half-lengths ``lxp, lxn, lyp, lyn`` > 0 finite (m), 0 <= ``f_min``
        <= ``f_max`` < inf (N, the total normal force), ``kd``, ``reg_weight`` >= 0. (A sole has no
        position feedback ``kp``: its motion rows hold the whole frame still, damped by ``kd``.)"""
        self.name = name or f"contact6d:{frame}"
        who = f"contact {self.name!r}"
        self.robot = robot_model(robot, who)
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.nf = 12
        self.mu, self.n_faces = _friction(mu, n_faces, who)
        self.f_min, self.f_max = _force_bounds(f_min, f_max, who)
        self._kp = 0.0
        self.kd, self.reg_weight = kd, reg_weight  # (checked by _PlanConstant)
        self.weight = 1.0
        lxp, lxn, lyp, lyn = (scalar(x, f"{who} sole size {k} (m)", positive=True)
                              for k, x in (("lxp", lxp), ("lxn", lxn), ("lyp", lyp), ("lyn", lyn)))
        self.corners = np.array([[lxp, lyp, 0.0], [lxp, -lyn, 0.0], [-lxn, -lyn, 0.0], [-lxn, lyp, 0.0]])
        self.anchor = None
        self.f_ref = np.zeros(12)
        self.normal = np.array([0.0, 0.0, 1.0])

    def set_anchor_from_robot(self, robot: RobotModel) -> None:
        self.anchor = robot.frame_placement(self.frame_id).copy()

    @property
    def kp(self) -> float:
        """0: a sole has no position feedback (see the constructor)."""
        return 0.0

    @kp.setter
    def kp(self, value: float) -> None:
        if float(value) != 0.0:
            raise InputError(f"contact {self.name!r}: a 6D contact takes no kp (its rows hold the sole still)")

    def _declare(self) -> ContactDeclaration:
        """The frame's pose held still (6 rows, no anchor), forces at the 4 corners."""
        return ContactDeclaration(FrameFeature(self.frame_id, POSE), 0.0, SOLE_CORNERS, 12, 4, self.n_faces)

    def force_inequalities(self, rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, lo, hi) on the 4 corner forces: each in its friction pyramid about the sole's own axes
        (``rotation``: the sole's world rotation, identity when None; faces along +-x, +-y of the sole,
        |f_x|, |f_y| <= mu cos(pi/4) f_n with 4 faces, as TSID's sole pyramid), and
        f_min/4 <= n.f_corner <= w f_max / 4."""
        R = np.eye(3) if rotation is None else rotation
        n = R[:, 2]
        G = pyramid_rows(pyramid_coefficients(self.mu, self.n_faces)[:-1], R[:, 0], R[:, 1], n)
        m = self.n_faces + 1
        C = np.zeros((4 * m, 12))
        lo = np.full(4 * m, -np.inf)
        hi = np.zeros(4 * m)
        fmax = self.weight * self.f_max / 4
        for i in range(4):
            C[i * m:i * m + self.n_faces, 3 * i:3 * i + 3] = G
            C[i * m + self.n_faces, 3 * i:3 * i + 3] = n
            lo[i * m + self.n_faces] = min(self.f_min / 4, fmax)
            hi[i * m + self.n_faces] = fmax
        return C, lo, hi

    def wrench(self, F: np.ndarray, robot: RobotModel) -> np.ndarray:
        """Net [force; torque] (N, N m) at the frame origin (world axes) from the 4 corner forces F
        (12,): W^T F = [sum f_i; sum (R c_i) x f_i] (:func:`sole_force_map`)."""
        return sole_force_map(self.corners, robot.frame_placement(self.frame_id).rotation).T @ F

    def __repr__(self) -> str:
        return f"Contact6D({self.frame!r}, mu={self.mu})"
