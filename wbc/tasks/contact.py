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
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .._validate import robot_model, scalar, vector
from ..errors import InputError
from ..model.robot import RobotModel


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


def friction_pyramid(mu: float, n_faces: int, normal: np.ndarray) -> np.ndarray:
    """Rows G (n_faces x 3) with G f <= 0 <=> f inside the pyramid inscribed in the cone |f_t| <= mu f_n.

    Face k: (cos a_k t1 + sin a_k t2) . f - mu cos(pi / n_faces) n . f <= 0, a_k = 2 pi k / n_faces
    (the inscribed pyramid's faces are at distance mu cos(pi/n) from the axis).
    """
    if n_faces < 3:
        raise InputError(f"a friction pyramid needs at least 3 faces, got {n_faces}")
    if not mu > 0:
        raise InputError(f"friction coefficient must be positive, got {mu}")
    n = normal / np.linalg.norm(normal)
    t1 = np.cross(n, [1.0, 0, 0]) if abs(n[0]) < 0.9 else np.cross(n, [0, 1.0, 0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    a = 2 * np.pi * np.arange(n_faces) / n_faces
    # a_0 = 0: with 4 faces the normals are +-t1, +-t2, i.e. |f_t1|, |f_t2| <= mu cos(pi/4) f_n
    mu_in = mu * np.cos(np.pi / n_faces)
    return np.cos(a)[:, None] * t1 + np.sin(a)[:, None] * t2 - mu_in * n[None, :]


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

    @abstractmethod
    def motion_rows(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        """(J_c, b_c) with J_c u-dot = b_c: the contact does not move."""

    @abstractmethod
    def force_jacobian(self, robot: RobotModel) -> np.ndarray:
        """J_f (nf x nv): the generalized force of F_c is J_f^T F_c."""

    @abstractmethod
    def force_inequalities(self, rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, lo, hi) on F_c; ``rotation``: the contact frame's world rotation (6D contacts)."""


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

    def motion_rows(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        fid = self.frame_id
        J = robot.frame_jacobian(fid)[:3]
        if self.kd:
            b = J @ robot.v
            b *= self.kd
            b += robot.frame_drift(fid)[:3]
        else:
            b = robot.frame_drift(fid)[:3].copy()
        if self.kp:
            e = robot.frame_position(fid) - self.anchor
            e *= self.kp
            b += e
        np.negative(b, out=b)
        return J, b

    def force_jacobian(self, robot: RobotModel) -> np.ndarray:
        """J_f (nf x nv): generalized force J_f^T F."""
        return robot.frame_jacobian(self.frame_id)[:3]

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

    def motion_rows(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        J = robot.frame_jacobian(self.frame_id)
        b = -robot.frame_drift(self.frame_id)
        if self.kd:
            b = b - self.kd * (J @ robot.v)
        return J, b

    def force_jacobian(self, robot: RobotModel) -> np.ndarray:
        """Corner point Jacobians: J_corner = J_lin - [R c]_x J_ang (LOCAL_WORLD_ALIGNED)."""
        J = robot.frame_jacobian(self.frame_id)
        R = robot.frame_placement(self.frame_id).rotation
        out = np.empty((12, J.shape[1]))
        for i, c in enumerate(self.corners):
            r = R @ c
            # v_corner = v + w x r = v - [r]x w
            out[3 * i:3 * i + 3] = J[:3] - np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]) @ J[3:]
        return out

    def force_inequalities(self, rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, lo, hi) on the 4 corner forces: each in its friction pyramid about the sole's own axes
        (``rotation``: the sole's world rotation, identity when None; faces along +-x, +-y of the sole,
        |f_x|, |f_y| <= mu cos(pi/4) f_n with 4 faces, as TSID's sole pyramid), and
        f_min/4 <= n.f_corner <= w f_max / 4."""
        R = np.eye(3) if rotation is None else rotation
        n = R[:, 2]
        a = 2 * np.pi * np.arange(self.n_faces) / self.n_faces
        G = (np.cos(a)[:, None] * R[:, 0] + np.sin(a)[:, None] * R[:, 1]
             - self.mu * np.cos(np.pi / self.n_faces) * n[None, :])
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
        """Net [force; torque] at the frame origin (world axes) from the 4 corner forces."""
        R = robot.frame_placement(self.frame_id).rotation
        f = F.reshape(4, 3)
        tau = sum(np.cross(R @ c, fi) for c, fi in zip(self.corners, f))
        return np.concatenate([f.sum(0), tau])

    def __repr__(self) -> str:
        return f"Contact6D({self.frame!r}, mu={self.mu})"
