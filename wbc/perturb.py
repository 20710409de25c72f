"""Perturbations of a closed-loop run: pushes, plant changes, sensor noise, latency and terrain.

A :class:`Perturbations` acts on the MuJoCo plant and on the measurements the controller reads; the
model the controller uses is never changed (that is the point: the controller meets a world that
differs from its model). :func:`wbc.run.simulate` applies them as follows:

* ``pushes``: at ``Push.time`` the base's world-frame linear velocity jumps by ``Push.velocity``
  (an impulse ``m dv``, :meth:`wbc.plants.mujoco_plant.MujocoPlant.apply_base_impulse`);
* ``payload_mass`` / ``payload_offset``: a point mass rigidly fixed to the base at the offset (base
  frame); the base body's mass, centre of mass and inertia become those of the union
  (:meth:`MujocoPlant.add_payload`);
* ``link_mass_scale``: every body's mass and rotational inertia times the scale (centres of mass
  unchanged, :meth:`MujocoPlant.scale_masses`);
* ``ground_friction``: the sliding friction of the floor and the feet (MuJoCo takes the larger of
  the two geoms', so both are set);
* ``motor_strength``: the plant applies ``motor_strength * tau`` (then clips to the torque limits);
* ``latency_ticks``: the plant applies, at tick k, the torque computed at tick ``k - latency_ticks``
  (zero torque for the first ``latency_ticks`` ticks);
* ``encoder_noise`` (rad): Gaussian noise of that std on every measured joint position, and of
  std ``ENCODER_VELOCITY_NOISE * encoder_noise`` (rad/s) on every joint velocity: a velocity
  estimate low-passed at 50 rad/s from the noisy encoder has about that noise;
* ``imu_noise``: the measured base orientation is turned by ``exp(n)``, ``n ~ N(0, imu_noise^2 I3)``
  (rad, base frame), and the measured base angular rate gets ``N(0, imu_noise^2)`` per axis (rad/s),
  or ``N(0, imu_rate_noise^2)`` where ``imu_rate_noise`` is given (an IMU's attitude estimate and
  its gyro have noises of different sizes: e.g. 2e-3 rad and 1e-2 rad/s).
  Base position and linear velocity stay exact (a state estimator's output is assumed);
* ``friction_patch = (foot, mu)``: a 1 mm thick box of friction ``mu`` on the floor under that
  foot's start position (see :func:`friction_patch_box`);
* ``terrain_step = h``: a region of the ground of height ``h`` (a step up, ``h > 0``) or depth ``-h``
  (a hole, ``h < 0``) ahead of the robot: a scenario terrain's :class:`wbc.terrain.Step`
  (:func:`terrain_step_ahead`), so the plant builds it as it builds ``[[terrain]]``.

Noise draws come from the run's seeded generator, so one seed gives one run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ._validate import scalar
from .errors import ConfigError
from .terrain import Step, Terrain

#: joint velocity noise std per rad of encoder noise std (1/s)
ENCODER_VELOCITY_NOISE = 50.0
#: thickness of a friction patch above the floor (m): the foot touches the patch only, not the floor
PATCH_HEIGHT = 1e-3
#: half width of a friction patch (m), capped at 0.4 of the smallest distance between two feet
PATCH_HALF_SIZE = 0.15
#: a step or hole starts this far (m) ahead of the front feet and is this long along the heading
TERRAIN_GAP = 0.1
TERRAIN_LENGTH = 0.6
#: a step or hole spans |y| <= this (m) across the heading (beyond it, the ground is the floor)
TERRAIN_HALF_WIDTH = 5.0
#: largest |terrain_step| (m) and latency (ticks) accepted
MAX_TERRAIN_STEP = 0.5
MAX_LATENCY_TICKS = 1000


def _number(name: str, x, *, positive: bool = False, nonnegative: bool = False) -> float:
    """``x`` as a finite float (> 0 where ``positive``, >= 0 where ``nonnegative``), else a
    ConfigError naming ``perturbation <name>`` (:func:`wbc._validate.scalar`)."""
    return scalar(x, f"perturbation {name}", positive=positive, nonnegative=nonnegative, error=ConfigError)


def _vec3(name: str, v) -> tuple[float, float, float]:
    try:
        vals = tuple(v)
    except TypeError:
        raise ConfigError(f"perturbation {name} must be 3 numbers, got {v!r}") from None
    if len(vals) != 3:
        raise ConfigError(f"perturbation {name} must be 3 numbers, got {len(vals)}")
    return tuple(_number(f"{name}[{i}]", x) for i, x in enumerate(vals))  # type: ignore[return-value]


def _step_height(h) -> float:
    """``terrain_step`` (m) as a float within ``+-MAX_TERRAIN_STEP`` (ConfigError otherwise)."""
    h = _number("terrain_step", h)
    if abs(h) > MAX_TERRAIN_STEP:
        raise ConfigError(f"perturbation terrain_step must be within +-{MAX_TERRAIN_STEP} m, got {h}")
    return h


@dataclass(frozen=True)
class Push:
    """An impulse on the base: at ``time`` (s) its world-frame linear velocity changes by
    ``velocity`` (m/s)."""

    time: float
    velocity: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "time", _number("Push.time", self.time, nonnegative=True))
        object.__setattr__(self, "velocity", _vec3("Push.velocity", self.velocity))


@dataclass(frozen=True)
class Perturbations:
    """What differs between the controller's model and the world (see the module docstring)."""

    pushes: tuple[Push, ...] = ()
    payload_mass: float = 0.0
    payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    link_mass_scale: float = 1.0
    ground_friction: float | None = None
    motor_strength: float = 1.0
    latency_ticks: int = 0
    encoder_noise: float = 0.0
    imu_noise: float = 0.0
    friction_patch: tuple[str, float] | None = None
    terrain_step: float = 0.0
    #: rad/s, std of the angular-rate noise when it differs from ``imu_noise`` (None: ``imu_noise``)
    imu_rate_noise: float | None = None

    def __post_init__(self) -> None:
        try:
            pushes = tuple(self.pushes)
        except TypeError:
            raise ConfigError(f"perturbation pushes must be a sequence of Push, got {self.pushes!r}") from None
        for p in pushes:
            if not isinstance(p, Push):
                raise ConfigError(f"perturbation pushes must hold Push objects, got {p!r}")
        set_ = object.__setattr__
        set_(self, "pushes", tuple(sorted(pushes, key=lambda p: p.time)))
        set_(self, "payload_mass", _number("payload_mass", self.payload_mass, nonnegative=True))
        set_(self, "payload_offset", _vec3("payload_offset", self.payload_offset))
        set_(self, "link_mass_scale", _number("link_mass_scale", self.link_mass_scale, positive=True))
        if self.ground_friction is not None:
            set_(self, "ground_friction", _number("ground_friction", self.ground_friction, positive=True))
        set_(self, "motor_strength", _number("motor_strength", self.motor_strength, positive=True))
        lat = self.latency_ticks
        if isinstance(lat, bool) or not isinstance(lat, (int, np.integer)):
            raise ConfigError(f"perturbation latency_ticks must be an integer, got {lat!r}")
        if not 0 <= int(lat) <= MAX_LATENCY_TICKS:
            raise ConfigError(f"perturbation latency_ticks must be in [0, {MAX_LATENCY_TICKS}], got {lat}")
        set_(self, "latency_ticks", int(lat))
        set_(self, "encoder_noise", _number("encoder_noise", self.encoder_noise, nonnegative=True))
        set_(self, "imu_noise", _number("imu_noise", self.imu_noise, nonnegative=True))
        if self.imu_rate_noise is not None:
            set_(self, "imu_rate_noise", _number("imu_rate_noise", self.imu_rate_noise, nonnegative=True))
        if self.friction_patch is not None:
            try:
                foot, mu = self.friction_patch
            except (TypeError, ValueError):
                raise ConfigError(f"perturbation friction_patch must be (foot name, mu), "
                                  f"got {self.friction_patch!r}") from None
            if not isinstance(foot, str) or not foot:
                raise ConfigError(f"perturbation friction_patch: foot must be a frame name, got {foot!r}")
            set_(self, "friction_patch", (foot, _number("friction_patch mu", mu, positive=True)))
        set_(self, "terrain_step", _step_height(self.terrain_step))

    @property
    def rate_noise(self) -> float:
        """The std of the measured base angular rate's noise (rad/s)."""
        return self.imu_noise if self.imu_rate_noise is None else self.imu_rate_noise

    def non_default(self) -> dict:
        """The fields that differ from their defaults, by name (tuples as lists: the summary's
        ``perturbations``; the pushes are left out, a run's summary lists those it applied)."""
        d, default = dataclasses.asdict(self), dataclasses.asdict(Perturbations())
        return {k: list(val) if isinstance(val, tuple) else val
                for k, val in d.items() if k != "pushes" and val != default[k]}

    @property
    def noisy(self) -> bool:
        """Whether the measurements get noise."""
        return self.encoder_noise > 0 or self.imu_noise > 0 or self.rate_noise > 0


def random_pushes(rng: np.random.Generator, *, speed: float, start: float, every: float, until: float,
                  jitter: float | None = None, size_spread: float = 0.0) -> tuple[Push, ...]:
    """Horizontal pushes of random direction: the k-th at ``start + k every + U(-jitter, jitter)``
    (``jitter`` defaults to ``every / 4``), for times in ``[0, until)``, of size
    ``speed * U(1 - size_spread, 1 + size_spread)`` (m/s) along an azimuth ``U(0, 2 pi)``.

    The draws are made in a fixed order (time, azimuth, size per push), so one generator state gives
    one sequence."""
    speed = _number("push speed", speed, nonnegative=True)
    start = _number("push start", start, nonnegative=True)
    every = _number("push every", every, positive=True)
    until = _number("push until", until, nonnegative=True)
    jitter = every / 4 if jitter is None else _number("push jitter", jitter, nonnegative=True)
    size_spread = _number("push size_spread", size_spread, nonnegative=True)
    if size_spread >= 1:
        raise ConfigError(f"push size_spread must be < 1, got {size_spread}")
    out = []
    k = 0
    while start + k * every - jitter < until:
        t = start + k * every + rng.uniform(-jitter, jitter)
        az = rng.uniform(0.0, 2 * math.pi)
        s = speed * rng.uniform(1 - size_spread, 1 + size_spread)
        if 0 <= t < until:
            out.append(Push(t, (s * math.cos(az), s * math.sin(az), 0.0)))
        k += 1
    return tuple(out)


def scenario_pushes(push: dict, until: float, rng: np.random.Generator) -> tuple[Push, ...]:
    """The pushes of one ``[[push]]`` table of a scenario over ``[0, until)``.

    ``start`` (s, default 2), ``every`` (s, 0: once), ``velocity`` (m/s, world frame). With
    ``random = true`` each occurrence is drawn from ``rng``: its time jittered by ``U(-every/4,
    every/4)`` (``U(-0.25, 0.25)`` s for a single push), its horizontal part turned to an azimuth
    ``U(0, 2 pi)`` and its size scaled by ``U(0.75, 1.25)`` (the vertical part kept); without it,
    the nominal pushes."""
    if "velocity" not in push:
        raise ConfigError("[[push]] needs velocity = [vx, vy, vz] (m/s)")
    start = _number("push start", push.get("start", 2.0), nonnegative=True)
    every = _number("push every", push.get("every", 0.0), nonnegative=True)
    dv = np.asarray(_vec3("push velocity", push["velocity"]), dtype=float)
    rand = push.get("random", False)
    if not isinstance(rand, bool):
        raise ConfigError(f"push random must be true or false, got {rand!r}")
    times = [start] if every == 0 else list(start + every * np.arange(max(0, math.ceil((until - start) / every))))
    jitter = every / 4 if every > 0 else 0.25
    out = []
    for t in times:
        v = dv
        if rand:
            t = t + rng.uniform(-jitter, jitter)
            az = rng.uniform(0.0, 2 * math.pi)
            s = rng.uniform(0.75, 1.25)
            h = s * float(np.hypot(dv[0], dv[1]))
            v = np.array([h * math.cos(az), h * math.sin(az), dv[2]])
        if 0 <= t < until:
            out.append(Push(float(t), tuple(float(x) for x in v)))
    return tuple(out)


def _box(name: str, lo, hi, mu: float) -> dict:
    """A world box (a :class:`MujocoPlant` obstacle dict) spanning the corners ``lo`` and ``hi``."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    return {"name": name, "size": 0.5 * (hi - lo), "pos": 0.5 * (hi + lo), "friction": float(mu)}


def friction_patch_box(foot_xy: dict[str, np.ndarray], foot: str, mu: float) -> dict:
    """The low-friction patch under ``foot``: a box ``PATCH_HEIGHT`` thick on the floor, from
    ``a`` behind to ``TERRAIN_LENGTH`` ahead (+x) of the foot's start position and ``a`` to each
    side, ``a = min(PATCH_HALF_SIZE, 0.4 d)`` with ``d`` the smallest distance between two feet (so
    at the start no other foot is on it). Its friction is ``mu`` (the patch has priority over the
    foot, so the contact takes the patch's ``mu``).

    ``foot_xy``: each foot's start position (x, y) in the world (m)."""
    if foot not in foot_xy:
        raise ConfigError(f"perturbation friction_patch: unknown foot {foot!r}; feet: {sorted(foot_xy)}")
    pts = np.array([np.asarray(p, dtype=float)[:2] for p in foot_xy.values()])
    d = min(float(np.linalg.norm(pts[i] - pts[j])) for i in range(len(pts)) for j in range(i + 1, len(pts)))
    a = min(PATCH_HALF_SIZE, 0.4 * d)
    x, y = np.asarray(foot_xy[foot], dtype=float)[:2]
    return _box("friction_patch", (x - a, y - a, 0.0), (x + TERRAIN_LENGTH, y + a, PATCH_HEIGHT), mu)


def terrain_step_ahead(foot_xy: dict[str, np.ndarray], h: float) -> Terrain | None:
    """The ``terrain_step`` perturbation as a scenario terrain (None for ``h = 0``).

    A :class:`wbc.terrain.Step` of ``height = h`` (m; a step up for ``h > 0``, a hole of depth
    ``-h`` for ``h < 0``) over ``x0 <= x < x0 + TERRAIN_LENGTH``, ``x0`` = the front feet's x +
    ``TERRAIN_GAP`` (+x is the robot's heading at the start), across the band
    ``|y| <= TERRAIN_HALF_WIDTH``: ``h(x) = h [x0 <= x < x0 + TERRAIN_LENGTH]`` (the ground is 0
    elsewhere in the band; :func:`wbc.terrain.add_terrain_geoms` drops the floor plane to ``h`` under
    a hole).

    Args:
        foot_xy: each foot's start position (x, y) in the world (m), at least one.
        h: the step's height (m), within ``+-MAX_TERRAIN_STEP``.

    Raises:
        ConfigError: no feet, or ``h`` out of range."""
    if not foot_xy:
        raise ConfigError("perturbation terrain_step: the robot has no feet (its profile names none) to place "
                          "the step ahead of")
    h = _step_height(h)
    if h == 0.0:
        return None
    x0 = max(float(np.asarray(p, dtype=float)[0]) for p in foot_xy.values()) + TERRAIN_GAP
    return Terrain((Step(h, x0, TERRAIN_LENGTH),), half_width=TERRAIN_HALF_WIDTH)
