"""Scenario terrain: steps, slopes and stairs across the robot's path, as static MuJoCo geoms.

A scenario's ``[[terrain]]`` tables (``tasks/terrain_*.toml``) each give one feature; the ground
height is their sum, a function of the world x only (the features run across the path, +x is the
robot's heading at the start), over the band ``|y| <= half_width``:

* ``kind = "step"``: ``height`` (m, > 0 up, < 0 down) at ``x`` (m); with ``length`` (m) the ground
  comes back down (up) ``length`` further on (a platform or a trench):
  ``h(x) = height [x0 <= x < x0 + length]``;
* ``kind = "slope"``: ``angle`` (degrees, > 0 up along +x, |angle| < 45) from ``start`` over
  ``length`` (m, horizontal), then level: ``h(x) = tan(angle) clip(x - start, 0, length)``;
* ``kind = "stairs"``: ``count`` steps of ``rise`` (m, > 0 up, < 0 down) and ``run`` (m, > 0), the
  first riser at ``start``, a landing after the last: ``h(x) = rise clip(floor((x - start) / run)
  + 1, 0, count)``.

The sum ``h(x)`` is piecewise linear with jumps at the step edges; :meth:`Terrain.pieces` lists its
linear pieces and :meth:`Terrain.height` evaluates it (the same sum, read independently in
tests/test_terrain.py against MuJoCo's ``mj_ray``). :func:`add_terrain_geoms` puts one static geom per
piece that is above the lowest ground into a MuJoCo spec (a box for a level piece; a convex prism
mesh, exact, for a sloped one) and the floor plane at the lowest height; all collide with the feet
like the floor (contype 0, conaffinity 1). Outside the band the ground is the floor (the lowest height).

The robot starts at the origin on ground of height 0 (:meth:`Terrain.check_start`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ._validate import scalar
from .errors import ConfigError

#: the kinds of ``[[terrain]]`` tables and the keys each takes (``kind`` aside)
TERRAIN_KEYS = {"step": ("height", "x", "length"), "slope": ("angle", "start", "length"),
                "stairs": ("rise", "run", "count", "start")}
#: how far (m) the first and last level pieces reach along x
FAR = 50.0
#: steepest slope accepted (degrees): beyond it a foot of friction 0.7-1 slides anyway
MAX_SLOPE_DEG = 45.0
#: largest step height / stair rise (m) and stair count accepted
MAX_RISE = 1.0
MAX_STAIRS = 200


def _num(where: str, key: str, val, *, positive: bool = False, nonzero: bool = False) -> float:
    """``val`` as a finite float (ConfigError naming ``where: key``, expected vs received;
    :func:`wbc._validate.scalar`)."""
    x = scalar(val, f"{where}: {key}", positive=positive, error=ConfigError)
    if nonzero and x == 0:
        raise ConfigError(f"{where}: {key} must be non-zero, got 0")
    return x


def _rise(where: str, key: str, val) -> float:
    h = _num(where, key, val, nonzero=True)
    if abs(h) > MAX_RISE:
        raise ConfigError(f"{where}: {key} must be within +-{MAX_RISE:g} m, got {h:g}")
    return h


@dataclass(frozen=True)
class Step:
    """A step of ``height`` (m) at ``x`` (m); back after ``length`` (m, inf: never)."""

    height: float
    x: float
    length: float = math.inf

    def __post_init__(self) -> None:
        w = "terrain step"
        object.__setattr__(self, "height", _rise(w, "height", self.height))
        object.__setattr__(self, "x", _num(w, "x", self.x))
        if not (isinstance(self.length, (int, float)) and self.length == math.inf):
            object.__setattr__(self, "length", _num(w, "length", self.length, positive=True))

    def edges(self) -> list[float]:
        return [self.x] + ([self.x + self.length] if math.isfinite(self.length) else [])

    def height_at(self, x: np.ndarray) -> np.ndarray:
        return np.where((x >= self.x) & (x < self.x + self.length), self.height, 0.0)

    def slope_at(self, x: float) -> float:
        return 0.0


@dataclass(frozen=True)
class Slope:
    """A slope of ``angle`` (degrees) from ``start`` (m) over ``length`` (m, horizontal)."""

    angle: float
    start: float
    length: float

    def __post_init__(self) -> None:
        w = "terrain slope"
        a = _num(w, "angle", self.angle, nonzero=True)
        if abs(a) >= MAX_SLOPE_DEG:
            raise ConfigError(f"{w}: angle must be within +-{MAX_SLOPE_DEG:g} degrees, got {a:g}")
        object.__setattr__(self, "angle", a)
        object.__setattr__(self, "start", _num(w, "start", self.start))
        object.__setattr__(self, "length", _num(w, "length", self.length, positive=True))

    @property
    def gradient(self) -> float:
        """dh/dx on the slope, ``tan(angle)``."""
        return math.tan(math.radians(self.angle))

    def edges(self) -> list[float]:
        return [self.start, self.start + self.length]

    def height_at(self, x: np.ndarray) -> np.ndarray:
        return self.gradient * np.clip(x - self.start, 0.0, self.length)

    def slope_at(self, x: float) -> float:
        return self.gradient if self.start <= x < self.start + self.length else 0.0


@dataclass(frozen=True)
class Stairs:
    """``count`` steps of ``rise`` (m) and ``run`` (m), the first riser at ``start`` (m)."""

    rise: float
    run: float
    count: int
    start: float

    def __post_init__(self) -> None:
        w = "terrain stairs"
        object.__setattr__(self, "rise", _rise(w, "rise", self.rise))
        object.__setattr__(self, "run", _num(w, "run", self.run, positive=True))
        c = self.count
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 1 <= int(c) <= MAX_STAIRS:
            raise ConfigError(f"{w}: count must be a whole number in [1, {MAX_STAIRS}], got {c!r}")
        object.__setattr__(self, "count", int(c))
        object.__setattr__(self, "start", _num(w, "start", self.start))

    def edges(self) -> list[float]:
        return [self.start + j * self.run for j in range(self.count)]

    def height_at(self, x: np.ndarray) -> np.ndarray:
        n = np.floor((x - self.start) / self.run) + 1.0
        return self.rise * np.clip(n, 0.0, self.count)

    def slope_at(self, x: float) -> float:
        return 0.0


Feature = Step | Slope | Stairs
_KINDS = {"step": Step, "slope": Slope, "stairs": Stairs}


@dataclass(frozen=True)
class Piece:
    """One linear piece of the ground profile: ``z = z0 + (z1 - z0) (x - x0) / (x1 - x0)`` on
    ``[x0, x1)`` (m)."""

    x0: float
    x1: float
    z0: float
    z1: float


@dataclass(frozen=True)
class Terrain:
    """The sum of ``features`` over ``|y| <= half_width`` (m); see the module docstring."""

    features: tuple
    half_width: float = 5.0

    def __post_init__(self) -> None:
        feats = tuple(self.features)
        for f in feats:
            if not isinstance(f, (Step, Slope, Stairs)):
                raise ConfigError(f"terrain features must be Step, Slope or Stairs, got {f!r}")
        object.__setattr__(self, "features", feats)
        object.__setattr__(self, "half_width", _num("terrain", "half_width", self.half_width, positive=True))

    def height(self, x, y=0.0) -> np.ndarray | float:
        """Ground height (m) at world ``(x, y)`` (scalars or arrays): the features' sum inside the
        band, the floor (:attr:`floor_z`) outside it."""
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        h = np.zeros(np.broadcast(xa, ya).shape)
        for f in self.features:
            h = h + f.height_at(xa)
        h = np.where(np.abs(ya) <= self.half_width, h, self.floor_z)
        return float(h) if h.ndim == 0 else h

    def describe(self) -> list[dict]:
        """The features as ``[[terrain]]`` tables (``kind`` and its keys; an endless step's length
        left out): the summary's ``terrain``."""
        kinds = {Step: "step", Slope: "slope", Stairs: "stairs"}
        out = []
        for f in self.features:
            kind = kinds[type(f)]
            d = {"kind": kind, **{k: getattr(f, k) for k in TERRAIN_KEYS[kind]}}
            if d.get("length") == math.inf:
                del d["length"]
            out.append(d)
        return out

    def pieces(self) -> list[Piece]:
        """The linear pieces of the profile from ``-FAR`` to ``FAR`` (x), in order."""
        xs = sorted({e for f in self.features for e in f.edges() if -FAR < e < FAR})
        bounds = [-FAR] + xs + [FAR]
        out = []
        for a, b in zip(bounds[:-1], bounds[1:]):
            if b - a <= 1e-12:
                continue
            # read at the piece's middle (at an edge, floor((x - start) / run) may round either way)
            mid = 0.5 * (a + b)
            g = sum(f.slope_at(mid) for f in self.features)
            zm = float(sum(f.height_at(np.asarray(mid)) for f in self.features))
            z0 = zm - g * (mid - a)
            out.append(Piece(a, b, z0 if g else zm, zm + g * (b - mid) if g else zm))
        return out

    @property
    def floor_z(self) -> float:
        """The lowest ground height (m): the floor plane's."""
        return min([0.0] + [min(p.z0, p.z1) for p in self.pieces()])

    def check_start(self, points) -> None:
        """ConfigError unless the ground is at height 0 under every start point ((x, y), m)."""
        for p in points:
            h = self.height(float(p[0]), float(p[1]))
            if abs(h) > 1e-12:
                raise ConfigError(f"terrain: the robot starts on ground of height 0, but a foot at "
                                  f"x = {p[0]:.3f} m is on ground of height {h:g} m; start the features "
                                  "further ahead (x > the front feet)")


def parse_terrain(tables, where: str) -> Terrain | None:
    """The terrain of a scenario's ``[[terrain]]`` tables (None for none).

    Args:
        tables: a list of dicts, each with ``kind`` and the kind's keys (:data:`TERRAIN_KEYS`).
        where: the file, for the messages.

    Raises:
        ConfigError: not a list of tables, an unknown kind or key, a missing key, or a value of the
            wrong type or range (each naming the table, the key, and expected vs received)."""
    if tables is None:
        return None
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ConfigError(f"{where}: terrain must be a list of [[terrain]] tables, got {tables!r}")
    feats = []
    for i, t in enumerate(tables):
        at = f"{where}: [[terrain]] {i}"
        kind = t.get("kind")
        if kind not in _KINDS:
            raise ConfigError(f"{at}: kind must be one of {', '.join(map(repr, _KINDS))}, got {kind!r}")
        allowed = TERRAIN_KEYS[kind]
        bad = sorted(set(t) - set(allowed) - {"kind"})
        if bad:
            raise ConfigError(f"{at}: kind {kind!r} has unknown keys {bad}; allowed: {list(allowed)}")
        optional = {"length"} if kind == "step" else set()
        missing = [k for k in allowed if k not in t and k not in optional]
        if missing:
            raise ConfigError(f"{at}: kind {kind!r} needs {missing}")
        try:
            feats.append(_KINDS[kind](**{k: t[k] for k in allowed if k in t}))
        except ConfigError as exc:
            raise ConfigError(f"{at}: {exc}") from None
    return Terrain(tuple(feats)) if feats else None


def _prism(p: Piece, zb: float, w: float) -> np.ndarray:
    """The 8 vertices (x, y, z) of the prism under a sloped piece, down to ``zb``, |y| <= w."""
    v = []
    for x, z in ((p.x0, zb), (p.x0, p.z0), (p.x1, p.z1), (p.x1, zb)):
        for y in (-w, w):
            v.append((x, y, z))
    return np.array(v, dtype=float)


def add_terrain_geoms(spec, terrain: Terrain, *, friction: float, solref, solimp) -> list[str]:
    """Add ``terrain``'s static geoms to the MuJoCo ``spec`` (its floor plane named ``floor`` moves
    to :attr:`Terrain.floor_z`); returns the new geoms' names. A level piece above the floor is a
    box from the floor up to it; a sloped piece, a convex mesh prism (its hull is the piece's
    trapezoid times the band) from ``floor_z - 0.05`` up to the piece."""
    zf = terrain.floor_z
    w = terrain.half_width
    spec.geom("floor").pos = [0.0, 0.0, zf]
    names = []
    common = dict(contype=0, conaffinity=1, condim=3, friction=[friction, 0.005, 0.0001],
                  solref=list(solref), solimp=list(solimp))
    for k, p in enumerate(terrain.pieces()):
        name = f"terrain_{k}"
        if p.z0 == p.z1:
            if p.z0 <= zf:
                continue
            spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
                                    size=[0.5 * (p.x1 - p.x0), w, 0.5 * (p.z0 - zf)],
                                    pos=[0.5 * (p.x0 + p.x1), 0.0, 0.5 * (p.z0 + zf)], **common)
        else:
            spec.add_mesh(name=f"{name}_mesh", uservert=_prism(p, zf - 0.05, w).ravel().tolist())
            spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{name}_mesh", **common)
        names.append(name)
    return names
