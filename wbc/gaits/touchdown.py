"""Walking blind on ground that is not flat: the ground heights the feet found by touching it.

The controller does not know the terrain. Each foot reports where it touched down (the scheduler's
early and late touchdown from the plant's contact flags, :mod:`wbc.gaits.scheduler`; the swing's
late descent, :mod:`wbc.gaits.swing`), and :class:`GroundEstimate` keeps:

* ``foot_z[i]``: the ground height under foot ``i`` at its last touchdown, ``z_foot - r`` (foot
  frame height less the foot radius, m; 0 before the first);
* a memory of the last ``memory_size`` touchdown points ``(x, y, z_ground)``; the swing's planned
  touchdown height at a foothold ``(x, y)`` (:meth:`GroundEstimate.ground_at`) is the ground height
  of the most recent remembered touchdown within ``memory_radius`` of it (the hind feet step where
  the front feet found the ground), else the foot's own last touchdown height carried to the
  foothold along the heading at the slope ``b`` of the touchdown plane (below). A foot that meets the
  ground earlier switches to stance there (early touchdown), one that does not find it keeps
  descending at ``descent_speed`` for at most ``max_extension`` s (late touchdown);
* the base target (:meth:`GroundEstimate.base_offset`): its height follows the mean of ``foot_z``
  and its pitch the plane of the four touchdown points, ``pitch = -pitch_gain atan(b)`` with ``b``
  the least-squares slope of ``z_ground`` against the distance along the heading, both through a
  critically damped second-order filter of time constant ``tau`` (``x'' = (u - x) / tau^2 -
  2 x' / tau``, semi-implicit Euler each tick), whose velocity and acceleration are the feed-forward.

Everything per tick is Python floats on preallocated lists (no arrays).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

#: steepest touchdown-plane slope a foothold's height is extrapolated with (tan 30 deg)
MAX_GRADIENT = math.tan(math.radians(30.0))


@dataclass(frozen=True)
class BlindTerrain:
    """How the locomotion controller walks ground it does not know (module docstring).

    Attributes:
        descent_speed: late-touchdown descent speed below the planned touchdown height (m/s).
        max_extension: longest late-touchdown extension (s); None: half the gait's stance.
        memory_radius: a remembered touchdown this close (m, horizontal) gives a foothold's height.
        memory_size: touchdown points remembered.
        tau: time constant of the base height and pitch filters (s).
        pitch_gain: the fraction of the touchdown plane's slope the base pitch follows (0: level).
        extrapolate: a foothold with no remembered touchdown near it is planned on the touchdown
            plane's slope from the foot's last touchdown (False: at that touchdown's height).
        apex_fraction: the swing's apex at this fraction of the swing time (later: the foot stays
            high while it moves forward and comes down steeper, clear of a riser).
    """

    descent_speed: float = 0.6
    max_extension: float | None = None
    memory_radius: float = 0.05
    memory_size: int = 32
    tau: float = 0.1
    pitch_gain: float = 1.0
    extrapolate: bool = True
    apex_fraction: float = 0.5

    def __post_init__(self) -> None:
        for k in ("descent_speed", "memory_radius", "tau"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"BlindTerrain: {k} must be a number > 0, got {v!r}")
        if self.max_extension is not None and not (math.isfinite(self.max_extension) and self.max_extension > 0):
            raise ConfigError(f"BlindTerrain: max_extension must be > 0 s or None, got {self.max_extension!r}")
        if isinstance(self.memory_size, bool) or not isinstance(self.memory_size, int) or self.memory_size < 4:
            raise ConfigError(f"BlindTerrain: memory_size must be a whole number >= 4, got {self.memory_size!r}")
        if not (math.isfinite(self.apex_fraction) and 0.05 <= self.apex_fraction <= 0.95):
            raise ConfigError(f"BlindTerrain: apex_fraction must be in [0.05, 0.95], got {self.apex_fraction!r}")
        if not (math.isfinite(self.pitch_gain) and 0.0 <= self.pitch_gain <= 1.0):
            raise ConfigError(f"BlindTerrain: pitch_gain must be in [0, 1], got {self.pitch_gain!r}")


@dataclass
class BaseOffset:
    """The base target's change for the ground found so far: height ``dz`` (m) with its rate and
    acceleration, pitch (rad, about the heading frame's y) with its rate and acceleration."""

    dz: float = 0.0
    vz: float = 0.0
    az: float = 0.0
    pitch: float = 0.0
    wp: float = 0.0
    ap: float = 0.0


class GroundEstimate:
    """The ground the feet found (module docstring): ``n_feet`` feet of radius ``foot_radius`` (m)
    starting at ``start_xy`` (their (x, y), m) on ground of height 0."""

    def __init__(self, cfg: BlindTerrain, foot_radius: float, start_xy):
        self.cfg = cfg
        self.r = float(foot_radius)
        self.points = [(float(x), float(y), 0.0) for x, y in start_xy]  # each foot's last touchdown
        self.foot_z = [0.0] * len(self.points)
        self.memory: list[tuple[float, float, float]] = list(self.points)
        self.off = BaseOffset()
        self._t: float | None = None
        self.R = np.eye(3)
        self._slope, self._c, self._s = 0.0, 1.0, 0.0  # the touchdown plane's slope, the heading

    def touchdown(self, i: int, p) -> None:
        """Foot ``i`` touched down with its frame at ``p`` (world, m)."""
        x, y, z = float(p[0]), float(p[1]), float(p[2]) - self.r
        self.foot_z[i] = z
        self.points[i] = (x, y, z)
        self.memory.append((x, y, z))
        if len(self.memory) > self.cfg.memory_size:
            del self.memory[0]

    def ground_at(self, x: float, y: float, i: int) -> float:
        """The planned ground height (m) at a foothold ``(x, y)`` of foot ``i``: the most recent
        remembered touchdown within ``memory_radius``, else the foot's own last one carried along
        the heading at the touchdown plane's slope (``extrapolate``; the slope at most
        ``MAX_GRADIENT``)."""
        r2 = self.cfg.memory_radius ** 2
        for px, py, pz in reversed(self.memory):
            if (px - x) ** 2 + (py - y) ** 2 <= r2:
                return pz
        px, py, pz = self.points[i]
        if not self.cfg.extrapolate:
            return pz
        g = max(-MAX_GRADIENT, min(MAX_GRADIENT, self._slope))
        return pz + g * (self._c * (x - px) + self._s * (y - py))

    def _targets(self, yaw: float) -> tuple[float, float]:
        """(height, pitch) the base follows: the mean touchdown height; minus the pitch gain times the
        arctangent of the least-squares slope of the touchdown heights along the heading."""
        c, s = math.cos(yaw), math.sin(yaw)
        n = len(self.points)
        d = [c * px + s * py for px, py, _ in self.points]
        z = [pz for _, _, pz in self.points]
        dm, zm = sum(d) / n, sum(z) / n
        sdd = sum((di - dm) ** 2 for di in d)
        b = sum((di - dm) * (zi - zm) for di, zi in zip(d, z)) / sdd if sdd > 1e-9 else 0.0
        self._slope, self._c, self._s = b, c, s
        return zm, -self.cfg.pitch_gain * math.atan(b)

    def base_offset(self, t: float, yaw: float) -> BaseOffset:
        """Advance the height and pitch filters to ``t`` (s) toward the touchdowns' height and pitch at
        heading ``yaw`` (rad); returns the offset (updated in place)."""
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        o = self.off
        if dt > 0.0:
            zt, pt = self._targets(yaw)
            w = 1.0 / self.cfg.tau
            o.az = w * w * (zt - o.dz) - 2.0 * w * o.vz
            o.vz += dt * o.az
            o.dz += dt * o.vz
            o.ap = w * w * (pt - o.pitch) - 2.0 * w * o.wp
            o.wp += dt * o.ap
            o.pitch += dt * o.wp
        return o

    def rotation(self, yaw: float) -> np.ndarray:
        """``Rz(yaw) Ry(pitch)`` of the current offset, written into a buffer (3 x 3)."""
        cy, sy = math.cos(yaw), math.sin(yaw)
        cp, sp = math.cos(self.off.pitch), math.sin(self.off.pitch)
        R = self.R
        R[0, 0], R[0, 1], R[0, 2] = cy * cp, -sy, cy * sp
        R[1, 0], R[1, 1], R[1, 2] = sy * cp, cy, sy * sp
        R[2, 0], R[2, 1], R[2, 2] = -sp, 0.0, cp
        return R
