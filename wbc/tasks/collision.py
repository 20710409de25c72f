"""Collision avoidance as inequality rows: self-collision and obstacles, at any level of a stack.

For each pair (o1, o2) of convex or mesh geometries, coal gives the distance d (m, negative when
they overlap, for convex shapes), the witness points p1 on o1 and p2 on o2 and the unit normal n
from o1 to o2, so that d = n^T (p2 - p1). Holding the witness points fixed on their bodies, the
rate of the distance is

    d-dot = n^T (v_p2 - v_p1) = J_d v,   J_d = n^T (J_p2 - J_p1)                      (1 x nv)

with J_p the Jacobian of a body point p (world axes): for a point on the body of joint j,
J_p = J_lin,j - [p]x J_ang,j with J_j the joint's spatial Jacobian at the world origin, so
n^T J_p = n^T J_lin,j + (p x n)^T J_ang,j (docs/theory.md §8.1).

Velocity level (IDK), the velocity damper of Faverjon & Tournassoud (1987), as used by Kanoun,
Lamiraux & Wieber (2011), for every pair with d < d_i (docs/theory.md §8.2)::

    J_d qdot >= -xi (d - d_s) / (d_i - d_s)

``xi`` (m/s) is the largest approach speed allowed at the influence distance d_i; the speed
allowed shrinks linearly to zero at the safety distance d_s, and a pair inside d_s is pushed
apart. In discrete time (q+ = q + qdot dt) the linearized distance after the step is
d + J_d qdot dt; the rate xi / (d_i - d_s) is capped at 1/dt so that the one-step prediction never
crosses d_s (for xi dt < d_i - d_s the cap is inactive). A pair found inside the margin (d < d_s)
must back out within one step, at up to xi: J_d qdot >= min((d_s - d) / dt, xi).

Acceleration level (inverse dynamics, OSC), a second-order damper (docs/theory.md §8.3)::

    d-ddot >= -k_d d-dot - k_p (d - d_s),   d-ddot = J_d udot + a_d

with the drift a_d = n^T (a_p2 - a_p1), a_p the classical acceleration of the (body-fixed) witness
point at zero generalized acceleration, a_p = a_lin + alpha x p + omega x v_p (world axes). The
normal's rate n-dot^T (v_p2 - v_p1) is dropped (coal gives no shape curvature): it is zero when the
normal is set by a plane or by the face of a body that does not rotate, the non-negative curvature
term |v_t|^2 / rho for a point moving past a fixed sphere, and in general a second-order term of
either sign. With k_d = 2 sqrt(k_p) (critical damping), a pair that enters d_i approaching at speed
v0 never crosses d_s if v0 <= sqrt(k_p) (d_i - d_s); the default k_p is chosen from ``xi`` with that
criterion and a factor 2 margin, k_p = (2 xi / (d_i - d_s))^2.

Only pairs with d < d_i give a row, so the number of rows follows the number of active pairs
(zero rows when every pair is far). A cheap bounding-sphere test (the geometries' local AABB
spheres, or the signed distance of the sphere to a plane) skips coal's narrow phase for pairs that
cannot be within d_i.

Pairs: ``self_collision=True`` takes every pair of robot geometries on different, non-adjacent
joints (joint j and its parent are adjacent; so are two geometries on one joint), minus the pairs
the SRDF's ``disable_collisions`` lists (``srdf=``, via ``pinocchio.removeCollisionPairs``).
Obstacles (:class:`Shape` with ``frame=None``) are attached to the universe and paired with every
robot geometry (or those named in ``links``). ``pairs=`` gives the pairs explicitly by geometry
name instead. Shapes with a ``frame`` are attached to the robot (a tool, a safety ball around a
hand).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from .._validate import matrix, vector
from ..errors import InputError, ModelError
from ..model.robot import RobotModel
from .base import Constraint

SHAPE_KINDS = ("sphere", "box", "capsule", "plane")
_WORLD = pin.ReferenceFrame.WORLD
_EPS = np.zeros((3, 3, 3))  # Levi-Civita symbol: (a x b)_i = eps_ijk a_j b_k
_EPS[0, 1, 2] = _EPS[1, 2, 0] = _EPS[2, 0, 1] = 1.0
_EPS[0, 2, 1] = _EPS[2, 1, 0] = _EPS[1, 0, 2] = -1.0


@dataclass(frozen=True)
class Shape:
    """A primitive collision shape: fixed in the world (``frame=None``, an obstacle) or on a robot frame.

    ``size``: sphere (radius,), box (half extents hx, hy, hz), capsule (radius, half length along
    the local z axis), plane (): the plane through ``position`` with unit ``normal``; the solid side
    is the half space behind the normal. Lengths in metres; ``position``/``rotation`` are the shape's
    placement in the world (obstacle) or in the frame (attached).
    Build one with :meth:`sphere`, :meth:`box`, :meth:`capsule` or :meth:`plane`.
    """

    name: str
    kind: str
    size: tuple[float, ...]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    frame: str | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"shape name must be a non-empty string, got {self.name!r}")
        if self.kind not in SHAPE_KINDS:
            raise InputError(f"shape {self.name!r}: kind must be one of {SHAPE_KINDS}, got {self.kind!r}")
        n = {"sphere": 1, "box": 3, "capsule": 2, "plane": 0}[self.kind]
        size = np.asarray(self.size, dtype=float).reshape(-1)
        if size.shape != (n,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise InputError(f"shape {self.name!r} ({self.kind}): size needs {n} positive numbers, got {self.size}")
        vector(self.position, 3, f"shape {self.name!r} position")
        R = matrix(self.rotation, (3, 3), f"shape {self.name!r} rotation")
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise InputError(f"shape {self.name!r}: rotation is not a rotation matrix")
        nrm = vector(self.normal, 3, f"shape {self.name!r} normal")
        if self.kind == "plane" and abs(float(np.linalg.norm(nrm)) - 1.0) > 1e-9:
            raise InputError(f"shape {self.name!r}: plane normal must be a unit vector, got {self.normal}")

    # ------------------------------------------------------------------ constructors
    @staticmethod
    def _pose(position, rotation):
        p = tuple(float(x) for x in vector(position, 3, "shape position"))
        R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        return p, tuple(tuple(float(x) for x in row) for row in np.atleast_2d(R))

    @classmethod
    def sphere(cls, name: str, radius: float, position=(0.0, 0.0, 0.0), *, frame: str | None = None) -> "Shape":
        p, R = cls._pose(position, None)
        return cls(name, "sphere", (float(radius),), p, R, frame=frame)

    @classmethod
    def box(cls, name: str, half_extents, position=(0.0, 0.0, 0.0), rotation=None, *,
            frame: str | None = None) -> "Shape":
        p, R = cls._pose(position, rotation)
        return cls(name, "box", tuple(float(x) for x in np.asarray(half_extents, float).reshape(-1)), p, R, frame=frame)

    @classmethod
    def capsule(cls, name: str, radius: float, half_length: float, position=(0.0, 0.0, 0.0), rotation=None, *,
                frame: str | None = None) -> "Shape":
        p, R = cls._pose(position, rotation)
        return cls(name, "capsule", (float(radius), float(half_length)), p, R, frame=frame)

    @classmethod
    def plane(cls, name: str, normal=(0.0, 0.0, 1.0), point=(0.0, 0.0, 0.0)) -> "Shape":
        """The world plane through ``point`` with unit ``normal`` (free side in front, solid behind)."""
        nrm = np.asarray(normal, dtype=float)
        nn = float(np.linalg.norm(nrm)) if nrm.shape == (3,) else 0.0
        if not (math.isfinite(nn) and nn > 0):
            raise InputError(f"shape {name!r}: plane normal must be a non-zero 3-vector, got {normal}")
        p, R = cls._pose(point, None)
        return cls(name, "plane", (), p, R, normal=tuple(float(x) for x in nrm / nn))

    # ------------------------------------------------------------------ coal geometry
    def geometry(self) -> coal.CollisionGeometry:
        """The coal shape in the shape's own frame."""
        s = self.size
        if self.kind == "sphere":
            return coal.Sphere(s[0])
        if self.kind == "box":
            return coal.Box(2 * s[0], 2 * s[1], 2 * s[2])
        if self.kind == "capsule":
            return coal.Capsule(s[0], 2 * s[1])
        n = np.asarray(self.normal)
        return coal.Halfspace(n, float(n @ np.asarray(self.position)))

    def placement(self) -> pin.SE3:
        if self.kind == "plane":  # the half space is written in world coordinates
            return pin.SE3.Identity()
        return pin.SE3(np.asarray(self.rotation), np.asarray(self.position))


@dataclass
class _Pair:
    name: str
    i1: int  # geometry indices in the constraint's own geometry model
    i2: int
    pair_index: int  # index in the geometry model's collision pairs


@dataclass
class _GeometryIds:
    """Indices in the constraint's geometry model: the robot's geometries (its own and the attached
    shapes) and the obstacles (on the universe)."""

    robot: list[int]
    obstacles: list[int]


def _checked_shapes(name: str, obstacles, attached) -> list[Shape]:
    """The obstacles then the attached shapes, checked: all :class:`Shape` objects, obstacles without a
    frame, attached shapes with one and not planes (InputError naming the constraint otherwise)."""
    shapes: list[Shape] = []
    for s in obstacles:
        if not isinstance(s, Shape):
            raise InputError(f"collision {name!r}: obstacles must be wbc.tasks.Shape objects, got {s!r}")
        if s.frame is not None:
            raise InputError(f"collision {name!r}: obstacle {s.name!r} has a frame; pass it in attached=")
        shapes.append(s)
    for s in attached:
        if not isinstance(s, Shape):
            raise InputError(f"collision {name!r}: attached shapes must be wbc.tasks.Shape objects, got {s!r}")
        if s.frame is None:
            raise InputError(f"collision {name!r}: attached shape {s.name!r} needs frame=")
        if s.kind == "plane":
            raise InputError(f"collision {name!r}: a plane cannot be attached to a robot frame ({s.name!r})")
        shapes.append(s)
    return shapes


def _add_shapes(name: str, robot: RobotModel, gm: pin.GeometryModel, shapes: list[Shape],
                n_robot: int) -> _GeometryIds:
    """Add ``shapes`` to ``gm`` (obstacles on the universe at their world placement, attached shapes on
    their frame's parent joint at the frame placement times the shape's); a name already in ``gm`` is
    an InputError. Returns the robot geometries (the first ``n_robot`` and the attached) and the
    obstacles."""
    model = robot.model
    names = {g.name for g in gm.geometryObjects}
    obstacle_ids: list[int] = []
    robot_ids = list(range(n_robot))
    for s in shapes:
        if s.name in names:
            raise InputError(f"collision {name!r}: geometry name {s.name!r} is used twice")
        names.add(s.name)
        if s.frame is None:
            joint, frame, M = 0, 0, s.placement()
        else:
            fid = robot.frame_id(s.frame)
            fr = model.frames[fid]
            joint, frame, M = fr.parentJoint, fid, fr.placement * s.placement()
        gid = gm.addGeometryObject(pin.GeometryObject(s.name, joint, frame, M, s.geometry()))
        (obstacle_ids if s.frame is None else robot_ids).append(gid)
    return _GeometryIds(robot_ids, obstacle_ids)


class CollisionAvoidance(Constraint):
    """Keep pairs of geometries at least ``d_safe`` apart (inequality rows over the nv motion columns).

    Parameters (lengths in m):

    * ``obstacles``: :class:`Shape` objects fixed in the world (``frame=None``);
    * ``attached``: :class:`Shape` objects on robot frames (``frame="tool0"``), added to the robot's
      collision geometry;
    * ``self_collision``: add the robot's self pairs (non-adjacent joints, minus the SRDF's
      disabled pairs when ``srdf`` is given);
    * ``links``: robot geometries paired with the obstacles, by geometry name (``"panda_hand_0"``)
      or link name (``"panda_hand"``: all its geometries); default every robot geometry not fixed to
      the world;
    * ``pairs``: explicit ``(name1, name2)`` pairs; when given, no pair is added automatically;
    * ``convex_hulls``: use the convex hull of each mesh (default; conservative and about 10x faster
      in coal), or the meshes themselves;
    * ``d_safe`` d_s, ``d_influence`` d_i > d_s, ``xi`` (m/s) the velocity damper's speed at d_i;
      ``kp`` (1/s^2), ``kd`` (1/s) of the second-order damper (defaults: see the module docstring).

    A name that is not a geometry of the robot or of the shapes raises :class:`ModelError`.
    After each call, ``distances`` holds the distance of every pair (``inf`` where the bounding
    spheres showed the pair is beyond d_i) and ``active`` the number of rows.
    """

    def __init__(self, robot: RobotModel, *, obstacles: list[Shape] | tuple = (), attached: list[Shape] | tuple = (),
                 self_collision: bool = False, srdf: str | Path | None = None,
                 links: list[str] | None = None, pairs: list[tuple[str, str]] | None = None,
                 d_safe: float = 0.02, d_influence: float = 0.1, xi: float = 0.5,
                 kp: float | None = None, kd: float | None = None, convex_hulls: bool = True,
                 name: str = "collision"):
        super().__init__(name)
        if robot.collision_model is None:
            raise ModelError(f"robot {robot.name!r} has no collision model: collision avoidance needs one")
        self._set_gains(name, d_safe, d_influence, xi, kp, kd)
        gm = robot.collision_model.copy()
        gm.removeAllCollisionPairs()  # the loader's pairs; this constraint chooses its own
        n_robot = gm.ngeoms
        if convex_hulls:
            self._hulls(gm)
        shapes = _checked_shapes(name, obstacles, attached)
        ids = _add_shapes(name, robot, gm, shapes, n_robot)
        self.geometry_model = gm
        self.obstacles = {s.name: s for s in shapes if s.frame is None}
        wanted = self._wanted_pairs(robot, ids, pairs, self_collision, srdf, links)
        self._register_pairs(gm, wanted)
        self._bounding_spheres(gm)
        self._pair_tables(robot)

    # ------------------------------------------------------------------ construction steps
    def _set_gains(self, name: str, d_safe: float, d_influence: float, xi: float,
                   kp: float | None, kd: float | None) -> None:
        """Check and store the damper's distances d_s < d_i (m), speed ``xi`` (m/s) and the
        second-order gains: ``kp = (2 xi / (d_i - d_s))^2`` (1/s^2) and ``kd = 2 sqrt(kp)`` (1/s) unless
        given (module docstring). Raises InputError on a non-finite or out-of-order value."""
        for val, what in ((d_safe, "d_safe"), (d_influence, "d_influence"), (xi, "xi")):
            if not math.isfinite(val):
                raise InputError(f"collision {name!r}: {what} must be finite, got {val}")
        if not d_influence > d_safe:
            raise InputError(f"collision {name!r}: d_influence ({d_influence}) must exceed d_safe ({d_safe})")
        if not xi > 0:
            raise InputError(f"collision {name!r}: xi must be positive, got {xi}")
        self.d_safe = float(d_safe)
        self.d_influence = float(d_influence)
        self.xi = float(xi)
        self.kp = float(kp) if kp is not None else (2.0 * self.xi / (self.d_influence - self.d_safe)) ** 2
        if not (math.isfinite(self.kp) and self.kp > 0):  # (before the sqrt of the default kd)
            raise InputError(f"collision {name!r}: kp must be positive, got {self.kp}")
        self.kd = float(kd) if kd is not None else 2.0 * math.sqrt(self.kp)
        if not (math.isfinite(self.kp) and self.kp > 0 and math.isfinite(self.kd) and self.kd >= 0):
            raise InputError(f"collision {name!r}: kp must be positive and kd non-negative, got {self.kp}, {self.kd}")

    def _wanted_pairs(self, robot: RobotModel, ids: _GeometryIds, pairs, self_collision: bool, srdf,
                      links: list[str] | None) -> list[tuple[int, int]]:
        """The geometry index pairs to watch: ``pairs`` by name when given; else the self pairs (with
        ``self_collision``) and every moving robot geometry (or those of ``links``) against every
        obstacle. Duplicates are left in (:meth:`_register_pairs` drops them)."""
        name, gm = self.name, self.geometry_model
        wanted: list[tuple[int, int]] = []
        if pairs is not None:
            for p in pairs:
                if not (isinstance(p, (tuple, list)) and len(p) == 2):
                    raise InputError(f"collision {name!r}: a pair is two geometry names, got {p!r}")
                a, b = (self._geometry_index(x, robot) for x in p)
                if a == b:
                    raise InputError(f"collision {name!r}: pair {p!r} names one geometry twice")
                wanted.append((a, b))
            return wanted
        if self_collision:
            wanted += self._self_pairs(robot, ids.robot, srdf)
        elif srdf is not None:
            raise InputError(f"collision {name!r}: srdf= only filters self-collision pairs (self_collision=True)")
        if links is None:
            movers = [g for g in ids.robot if gm.geometryObjects[g].parentJoint != 0]
        else:
            movers = sorted({g for x in links for g in self._link_geometries(x, robot, ids.robot)})
        wanted += [(g, o) for o in ids.obstacles for g in movers]
        return wanted

    def _register_pairs(self, gm: pin.GeometryModel, wanted: list[tuple[int, int]]) -> None:
        """Add each distinct pair of ``wanted`` to ``gm`` (first occurrence kept, either order counts
        once), build ``geometry_data`` with GJK's tolerance at 1e-9 and list the pairs in ``pairs``."""
        seen = set()
        self.pairs: list[_Pair] = []
        for a, b in wanted:
            key = (min(a, b), max(a, b))
            if key in seen:
                continue
            seen.add(key)
            gm.addCollisionPair(pin.CollisionPair(a, b))
        self.geometry_data = pin.GeometryData(gm)
        for req in self.geometry_data.distanceRequests:
            # GJK's default 1e-6 stops with witness points (and a normal) a few 1e-3 off between hulls,
            # which shows in J_d; 1e-9 makes J_d match the distance's derivative to 1e-9, at no
            # measurable cost (a few more GJK iterations)
            req.gjk_tolerance = 1e-9
        for k, cp in enumerate(gm.collisionPairs):
            a, b = cp.first, cp.second
            ga, gb = gm.geometryObjects[a], gm.geometryObjects[b]
            self.pairs.append(_Pair(f"{ga.name}|{gb.name}", a, b, k))

    def _bounding_spheres(self, gm: pin.GeometryModel) -> None:
        """Per geometry: its parent joint and bounding sphere in the joint's frame (centre, radius; m)
        from coal's local AABB, or for a plane (half space) its world normal and offset."""
        ng = gm.ngeoms
        self._gjoint = np.array([g.parentJoint for g in gm.geometryObjects], dtype=int)
        self._gcentre = np.zeros((ng, 3))
        self._gradius = np.zeros(ng)
        self._gplane = np.zeros(ng, dtype=bool)
        self._gnormal = np.zeros((ng, 3))
        self._goffset = np.zeros(ng)
        for g, go in enumerate(gm.geometryObjects):
            geo = go.geometry
            if isinstance(geo, coal.Halfspace):
                self._gplane[g] = True
                self._gnormal[g] = np.asarray(geo.n, dtype=float)
                self._goffset[g] = float(geo.d)
                continue
            geo.computeLocalAABB()
            self._gcentre[g] = go.placement.act(np.asarray(geo.aabb_center, dtype=float))
            self._gradius[g] = float(geo.aabb_radius)

    def _pair_tables(self, robot: RobotModel) -> None:
        """The pairs' geometry and joint indices as arrays, the geometries the pairs use (the bounds are
        computed for these only) and their joints, and the per-call outputs (``distances`` inf,
        ``witness``, ``normals``, ``active`` 0)."""
        self.max_rows = len(self.pairs)  # rows only for the pairs inside d_i: at most one per pair
        P = len(self.pairs)
        self._i1 = np.array([p.i1 for p in self.pairs], dtype=int)
        self._i2 = np.array([p.i2 for p in self.pairs], dtype=int)
        self._j1 = self._gjoint[self._i1]
        self._j2 = self._gjoint[self._i2]
        # the geometries the pairs use (the bounds are computed for these only) and their joints
        self._gsel = np.unique(np.concatenate((self._i1, self._i2))) if P else np.zeros(0, dtype=int)
        self._k1 = np.searchsorted(self._gsel, self._i1)
        self._k2 = np.searchsorted(self._gsel, self._i2)
        self._joints = sorted({int(j) for j in self._gjoint[self._gsel]} - {0})
        self._zero6 = np.zeros((6, robot.nv))
        self.distances = np.full(P, np.inf)
        self.witness = np.zeros((P, 2, 3))
        self.normals = np.zeros((P, 3))
        self.active = 0
        self._nv = robot.nv

    @staticmethod
    def _hulls(gm: pin.GeometryModel) -> None:
        """Replace every mesh by its convex hull (qhull through coal): the hull contains the mesh, so
        its distance is a lower bound of the mesh's, and a convex pair's distance is a convex function
        of their relative translation, so the damper's linear prediction never overestimates it (a
        non-convex mesh sliding past an obstacle can lose a few mm per contact feature)."""
        for go in gm.geometryObjects:
            geo = go.geometry
            if isinstance(geo, coal.BVHModelBase):
                geo.buildConvexHull(False, "Qt")
                go.geometry = geo.convex

    # ------------------------------------------------------------------ pair selection
    def _geometry_index(self, x: str, robot: RobotModel) -> int:
        gm = self.geometry_model
        if not isinstance(x, str):
            raise InputError(f"collision {self.name!r}: geometry names are strings, got {x!r}")
        if gm.existGeometryName(x):
            return int(gm.getGeometryId(x))
        cands = [g.name for g in gm.geometryObjects]
        close = difflib.get_close_matches(x, cands, n=4)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else f"; geometries: {cands}"
        raise ModelError(f"collision {self.name!r}: robot {robot.name!r} has no collision geometry {x!r}{hint}")

    def _link_geometries(self, x: str, robot: RobotModel, robot_ids: list[int]) -> list[int]:
        gm = self.geometry_model
        if gm.existGeometryName(x):
            gid = int(gm.getGeometryId(x))
            if gid in robot_ids:
                return [gid]
        hits = [g for g in robot_ids if robot.model.frames[gm.geometryObjects[g].parentFrame].name == x]
        if hits:
            return hits
        return [self._geometry_index(x, robot)]  # raises, naming the closest geometries

    def _self_pairs(self, robot: RobotModel, robot_ids: list[int], srdf) -> list[tuple[int, int]]:
        """Robot geometry pairs on different, non-adjacent joints, minus the SRDF's disabled pairs."""
        model, gm = robot.model, self.geometry_model
        parents = model.parents
        tmp = pin.GeometryModel()
        for g in robot_ids:
            tmp.addGeometryObject(gm.geometryObjects[g])
        for a in range(len(robot_ids)):
            for b in range(a + 1, len(robot_ids)):
                ja = gm.geometryObjects[robot_ids[a]].parentJoint
                jb = gm.geometryObjects[robot_ids[b]].parentJoint
                if ja == jb or parents[ja] == jb or parents[jb] == ja:
                    continue
                tmp.addCollisionPair(pin.CollisionPair(a, b))
        if srdf is not None:
            path = Path(srdf)
            if not path.is_file():
                raise ModelError(f"collision {self.name!r}: SRDF file not found: {srdf}")
            try:
                pin.removeCollisionPairs(model, tmp, str(path), False)
            except Exception as exc:
                raise ModelError(f"collision {self.name!r}: could not read SRDF {srdf}: {exc}") from exc
        return [(robot_ids[cp.first], robot_ids[cp.second]) for cp in tmp.collisionPairs]

    # ------------------------------------------------------------------ obstacles
    def move_obstacle(self, name: str, position, rotation=None) -> None:
        """Move a world obstacle (sphere, box, capsule) to a new placement for the next steps."""
        s = self.obstacles.get(name)
        if s is None:
            raise ModelError(f"collision {self.name!r}: no obstacle {name!r}; obstacles: {sorted(self.obstacles)}")
        if s.kind == "plane":
            raise InputError(f"collision {self.name!r}: plane {name!r} cannot be moved; build a new constraint")
        p = vector(position, 3, f"obstacle {name!r} position")
        R = np.eye(3) if rotation is None else matrix(rotation, (3, 3), f"obstacle {name!r} rotation")
        gid = int(self.geometry_model.getGeometryId(name))
        go = self.geometry_model.geometryObjects[gid]
        go.placement = pin.SE3(R, p)
        self._gcentre[gid] = go.placement.act(np.asarray(go.geometry.aabb_center, dtype=float))

    # ------------------------------------------------------------------ the rows
    def _lower_bounds(self, robot: RobotModel) -> np.ndarray:
        """A lower bound of every pair's distance from the bounding spheres (a plane: the signed
        distance of the sphere's centre minus its radius), vectorized over the pairs."""
        d = robot.data
        R = np.empty((robot.model.njoints, 3, 3))
        t = np.empty((robot.model.njoints, 3))
        R[0], t[0] = np.eye(3), 0.0
        for j in self._joints:
            M = d.oMi[j]
            R[j], t[j] = M.rotation, M.translation
        g = self._gsel
        jg = self._gjoint[g]
        c = np.einsum("gij,gj->gi", R[jg], self._gcentre[g]) + t[jg]  # centres of the used geometries
        i1, i2, k1, k2 = self._i1, self._i2, self._k1, self._k2
        p1, p2 = self._gplane[i1], self._gplane[i2]
        lb = np.linalg.norm(c[k1] - c[k2], axis=1) - self._gradius[i1] - self._gradius[i2]
        if p1.any() or p2.any():
            ip = np.where(p1, i1, i2)  # the plane
            kb = np.where(p1, k2, k1)  # the bounded shape
            rb = self._gradius[np.where(p1, i2, i1)]
            side = np.einsum("ki,ki->k", self._gnormal[ip], c[kb]) - self._goffset[ip] - rb
            lb = np.where(p1 | p2, side, lb)
        return lb

    def _distances(self, robot: RobotModel) -> np.ndarray:
        """Indices of the pairs closer than d_i; fills ``distances``, ``witness`` and ``normals``."""
        self.distances[:] = np.inf
        if not self.pairs:
            return np.zeros(0, dtype=int)
        cand = np.flatnonzero(self._lower_bounds(robot) < self.d_influence)
        if cand.size == 0:
            return cand
        gm, gd = self.geometry_model, self.geometry_data
        pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
        W, N, D = self.witness, self.normals, self.distances
        for k in cand.tolist():
            res = pin.computeDistance(gm, gd, self.pairs[k].pair_index)
            D[k] = res.min_distance
            W[k, 0] = res.getNearestPoint1()
            W[k, 1] = res.getNearestPoint2()
            N[k] = res.normal
        act = cand[D[cand] < self.d_influence]
        if act.size:
            gap = W[act, 1] - W[act, 0]
            g = np.linalg.norm(gap, axis=1)
            ok = (D[act] > 1e-9) & (g > 1e-9)
            N[act[ok]] = gap[ok] / g[ok, None]
            for k in act[~ok].tolist():  # touching or overlapping: coal's normal or a fallback
                N[k] = self._normal(k, gd.oMg)
        return act

    def _normal(self, k: int, oMg) -> np.ndarray:
        """Unit normal from o1 to o2 for a touching or overlapping pair: coal's normal (convex shapes),
        else (meshes, where coal gives none) a plane's normal, or the direction from o1's
        bounding-sphere centre to o2's."""
        n = self.normals[k]
        nn = float(np.linalg.norm(n))
        if math.isfinite(nn) and nn > 0.5:
            return n / nn
        i1, i2 = int(self._i1[k]), int(self._i2[k])
        if self._gplane[i1] or self._gplane[i2]:
            return self._gnormal[i1].copy() if self._gplane[i1] else -self._gnormal[i2]
        n = oMg[i2].act(self._gcentre[i2]) - oMg[i1].act(self._gcentre[i1])
        nn = float(np.linalg.norm(n))
        if nn < 1e-12:
            raise ModelError(f"collision {self.name!r}: pair {self.pairs[k].name!r} overlaps with no "
                             f"separating direction")
        return n / nn

    @staticmethod
    def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Row-wise a x b of (k, 3) arrays: one einsum with the Levi-Civita symbol (np.cross and
        column-wise formulas cost several numpy calls each)."""
        return np.einsum("ijk,nj,nk->ni", _EPS, a, b)

    def _jacobians(self, robot: RobotModel, act: np.ndarray):
        """(J1, J2): (k, 6, nv) world spatial Jacobians of the pairs' joints (zero on the universe)."""
        j1, j2 = self._j1[act].tolist(), self._j2[act].tolist()
        J = {0: self._zero6}
        for j in set(j1) | set(j2):
            if j:
                J[j] = pin.getJointJacobian(robot.model, robot.data, j, _WORLD)
        return np.stack([J[j] for j in j1]), np.stack([J[j] for j in j2])

    def _rows(self, robot: RobotModel, act: np.ndarray):
        """C (k x nv): J_d = n^T (J_p2 - J_p1) with n^T J_p = n^T J_lin + (p x n)^T J_ang."""
        J1, J2 = self._jacobians(robot, act)
        N, P1, P2 = self.normals[act], self.witness[act, 0], self.witness[act, 1]
        C = np.einsum("ki,kin->kn", N, J2[:, :3] - J1[:, :3])
        C += np.einsum("ki,kin->kn", self._cross(P2, N), J2[:, 3:])
        C -= np.einsum("ki,kin->kn", self._cross(P1, N), J1[:, 3:])
        return C, J1, J2, N, P1, P2

    def velocity_bounds(self, robot: RobotModel, dt: float):
        """(J_d, -xi (d - d_s) / (d_i - d_s), +inf) for the pairs with d < d_i (on qdot)."""
        act = self._distances(robot)
        self.active = int(act.size)
        if not act.size:
            return np.zeros((0, self._nv)), np.zeros(0), np.zeros(0)
        C = self._rows(robot, act)[0]
        rate = min(self.xi / (self.d_influence - self.d_safe), 1.0 / dt)
        e = self.distances[act] - self.d_safe
        lo = -rate * e
        inside = e < 0.0  # inside the margin: back out within one step, at up to xi
        lo[inside] = np.minimum(-e[inside] / dt, self.xi)
        return C, lo, np.full(act.size, np.inf)

    def acceleration_bounds(self, robot: RobotModel, dt: float):
        """(J_d, -kd d-dot - kp (d - d_s) - a_d, +inf) for the pairs with d < d_i (on udot)."""
        act = self._distances(robot)
        self.active = int(act.size)
        if not act.size:
            return np.zeros((0, self._nv)), np.zeros(0), np.zeros(0)
        C, J1, J2, N, P1, P2 = self._rows(robot, act)
        data, v = robot.data, robot.v
        j1, j2 = self._j1[act].tolist(), self._j2[act].tolist()
        A = {0: np.zeros(6)}  # world spatial acceleration (at the world origin) at zero udot
        for j in set(j1) | set(j2):
            if j:
                A[j] = data.oMi[j].act(data.a[j]).vector
        drift = np.zeros(act.size)
        for Jk, Pk, jk, sign in ((J2, P2, j2, 1.0), (J1, P1, j1, -1.0)):
            V = Jk @ v  # (k, 6) world spatial velocity [v; omega] at the world origin
            Ak = np.stack([A[j] for j in jk])
            w = V[:, 3:]
            vp = V[:, :3] + self._cross(w, Pk)
            ap = Ak[:, :3] + self._cross(Ak[:, 3:], Pk) + self._cross(w, vp)
            drift += sign * np.einsum("ki,ki->k", N, ap)
        e = self.distances[act] - self.d_safe
        lo = -self.kd * (C @ v) - self.kp * e - drift
        return C, lo, np.full(act.size, np.inf)

    @property
    def min_distance(self) -> float:
        """The smallest distance found at the last call (inf if every pair was beyond d_i)."""
        return float(self.distances.min()) if self.distances.size else math.inf

    def pair_names(self) -> list[str]:
        return [p.name for p in self.pairs]

    def __repr__(self) -> str:
        return f"CollisionAvoidance({self.name!r}, pairs={len(self.pairs)}, d_safe={self.d_safe})"
