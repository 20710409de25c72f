"""The closed loop of every MuJoCo run: a controller on a robot in MuJoCo, one tick per control step.

:func:`run_loop` is written once for the quadrupeds (:mod:`wbc.run`), the humanoids
(:mod:`wbc.run_humanoid`) and the multirotors (:func:`wbc.systems.aerial.fly`); a :class:`Family`
supplies only its controller step, its recorder fields, its fall test and (in its own module) its
summary. Per tick ``k`` (``t = k dt``):

1. the pushes that are due (``t >= Push.time``) change the base's world-frame velocity
   (:meth:`MujocoPlant.apply_base_impulse`);
2. the plant's state ``(q, v)`` and the measurement ``(q_m, v_m)``: the state with the
   perturbations' encoder and IMU noise (:class:`Sensors`, :mod:`wbc.perturb`);
3. the controller: ``Family.control(t, q_m, v_m, contact)`` with the plant's foot contact flags;
4. the plant step with ``motor_strength`` times the joint torque (and the rotor thrusts, unscaled,
   of a multirotor's output's ``thrust``) of ``latency_ticks`` ticks ago;
5. the recording (time, state, torque, tick time; the family's fields), the live viewer (every
   33rd tick), the progress (:class:`wbc.progress.Progress`) and the fall test (the run stops at
   the first tick that fell).

The plant carries the perturbations' terrain, friction and masses (:func:`build_plant`). The run's
inputs are checked here too: :func:`check_duration` (at most :data:`MAX_DURATION_S`),
:func:`check_seed`, :func:`resolve_robot`.
"""

from __future__ import annotations

import collections
import dataclasses
import difflib
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
import pinocchio as pin

from .errors import ConfigError
from .model.loader import load_robot
from .perturb import (ENCODER_VELOCITY_NOISE, PATCH_HEIGHT, Perturbations, Push, friction_patch_box, scenario_pushes,
                      terrain_step_ahead)
from .plants.mujoco_plant import MujocoPlant
from .profiles import load_profile
from .progress import Progress

log = logging.getLogger("wbc")

#: longest simulated duration a run accepts (s). A legged run keeps every tick (about 430 bytes a
#: tick for a quadruped, twice that while the summary and the plots are made) and replays them in
#: playback.html, so 600 s at 1 kHz is about 0.5 GB of memory and ten minutes of wall time
MAX_DURATION_S = 600.0
#: summary keys that hold wall-clock measurements (they differ between two runs of one seed)
TIMING_KEYS = ("step_time_us", "wall_time_s", "realtime_factor")
#: the live viewer shows every this many ticks (about 30 frames per simulated second at 1 kHz)
VIEWER_EVERY = 33


def check_duration(duration: float, dt: float) -> float:
    """``duration`` (s) as a float in ``[dt, MAX_DURATION_S]``.

    Raises:
        ConfigError: not a number, not finite, or outside that range."""
    if isinstance(duration, bool) or not isinstance(duration, (int, float, np.floating, np.integer)):
        raise ConfigError(f"duration must be a number of seconds, got {duration!r}")
    duration = float(duration)
    if not (math.isfinite(duration) and dt <= duration <= MAX_DURATION_S):
        raise ConfigError(f"duration must be between one control step ({dt:g} s) and {MAX_DURATION_S:g} s, "
                          f"got {duration:g}")
    return duration


def check_seed(seed) -> int:
    """A seed for :class:`numpy.random.SeedSequence`: a non-negative integer (ConfigError otherwise)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def resolve_robot(name_or_path: str):
    """The robot of ``--robot``: a profile path (``*.toml``: the profile is read from that file, its
    model from its ``[source]``), a profile name, an example-robot-data name or a URDF path.

    Raises:
        ConfigError: a ``*.toml`` path that does not exist (the loader's ModelError otherwise)."""
    p = Path(str(name_or_path))
    if p.suffix == ".toml":
        if not p.is_file():
            raise ConfigError(f"robot profile {p} does not exist")
        prof = load_profile(p)
        return load_robot(prof.name, profile=prof)
    return load_robot(name_or_path)


def merge_gains(cls, scenario_gains: dict, overrides: dict | None, what: str):
    """A ``cls`` (a gains dataclass) from the scenario's ``[gains]`` with ``overrides`` on top, by
    field name.

    Raises:
        ConfigError: an unknown name (with the close matches; ``what`` names the kind, e.g.
            "locomotion gain") or a value that is neither None nor a finite number."""
    names = {f.name for f in dataclasses.fields(cls)}
    merged = {**scenario_gains, **(overrides or {})}
    for k, val in merged.items():
        if k not in names:
            close = difflib.get_close_matches(k, sorted(names), n=2)
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
            raise ConfigError(f"unknown {what} {k!r}{hint} (known: {', '.join(sorted(names))})")
        if val is not None and (isinstance(val, bool) or not isinstance(val, (int, float))
                                or not math.isfinite(val)):
            raise ConfigError(f"{what} {k} must be a finite number, got {val!r}")
    return cls(**merged)


def check_perturbations(perturb: Perturbations | None, robot) -> Perturbations:
    """``perturb`` (None: none) checked against ``robot``: a friction patch names one of its feet."""
    perturb = Perturbations() if perturb is None else perturb
    if not isinstance(perturb, Perturbations):
        raise ConfigError(f"perturb must be a wbc.perturb.Perturbations, got {type(perturb).__name__}")
    feet = robot.profile.feet if robot.profile is not None else ()
    if perturb.friction_patch is not None and perturb.friction_patch[0] not in feet:
        raise ConfigError(f"perturbation friction_patch: {robot.name} has no foot {perturb.friction_patch[0]!r}; "
                          f"feet: {', '.join(feet) or 'none'}")
    return perturb


def seeded_pushes(tables: list[dict], perturb: Perturbations, duration: float,
                  seed: int) -> tuple[tuple[Push, ...], np.random.Generator]:
    """A run's pushes and its measurement noise generator from one seed.

    ``seed`` spawns two independent streams (:class:`numpy.random.SeedSequence`): the first draws
    the scenario's random pushes (``tables``: its ``[[push]]`` tables, :func:`wbc.perturb.scenario_pushes`
    over ``[0, duration)``), the second is returned for the measurement noise. Returns the
    scenario's pushes and ``perturb``'s, sorted by time, and that generator."""
    push_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(check_seed(seed)).spawn(2))
    pushes = sorted([p for d in tables for p in scenario_pushes(d, duration, push_rng)] + list(perturb.pushes),
                    key=lambda p: p.time)
    return tuple(pushes), noise_rng


class Sensors:
    """What the controller measures: the plant's state with the perturbations' encoder and IMU noise
    (see :mod:`wbc.perturb`). The orientation noise turns the base by ``exp(n)`` (base frame) and the
    joint noise shifts the joints, both through ``pin.integrate`` with a displacement whose linear
    part is zero (so the base position is exact)."""

    def __init__(self, robot, perturb: Perturbations, rng: np.random.Generator):
        self.model, self.rng = robot.model, rng
        nv = robot.nv
        self.sq = np.zeros(nv)  # per-coordinate std of the configuration displacement
        self.sv = np.zeros(nv)  # per-coordinate std of the velocity noise
        self.sq[3:6] = perturb.imu_noise
        self.sv[3:6] = perturb.rate_noise
        self.sq[6:] = perturb.encoder_noise
        self.sv[6:] = ENCODER_VELOCITY_NOISE * perturb.encoder_noise
        self.on = perturb.noisy

    def __call__(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self.on:
            return q, v
        n = self.rng.standard_normal((2, self.sq.size))
        return pin.integrate(self.model, q, self.sq * n[0]), v + self.sv * n[1]


def build_plant(robot, perturb: Perturbations, q0: np.ndarray | None, dt: float, terrain=None,
                **plant_options) -> tuple[MujocoPlant, np.ndarray]:
    """The MuJoCo plant with the perturbations' terrain, friction and masses, and the start state.

    ``q0``: the start configuration; None: the plant's own standing configuration (the one for its
    foot geometry: flat soles stand lower than the profile's spheres). With a friction patch the
    robot starts ``PATCH_HEIGHT`` higher (the patched foot on the patch, the others 1 mm above the
    floor). ``terrain``: a scenario's :class:`wbc.terrain.Terrain` (None: flat; the perturbation's
    ``terrain_step`` is one too, :func:`wbc.perturb.terrain_step_ahead`, and not both), the ground
    under the start feet at height 0 (ConfigError otherwise). ``plant_options`` go to :class:`MujocoPlant`
    (e.g. ``thrusters``). Returns
    ``(plant, q0)``, the plant reset to ``q0`` at rest."""
    q_feet = robot.standing_configuration() if q0 is None else q0
    robot.update(q_feet, np.zeros(robot.nv))
    feet = robot.profile.feet if robot.profile is not None else ()
    foot_xy = {f: robot.frame_position(f)[:2].copy() for f in feet}
    if perturb.terrain_step != 0.0:
        if terrain is not None:
            raise ConfigError("the scenario has [[terrain]]: leave the perturbation terrain_step at 0")
        terrain = terrain_step_ahead(foot_xy, perturb.terrain_step)
    boxes = []
    if perturb.friction_patch is not None:
        foot, pmu = perturb.friction_patch
        boxes.append(friction_patch_box(foot_xy, foot, pmu))
    if terrain is not None:
        terrain.check_start(foot_xy.values())
        plant_options["terrain"] = terrain
    plant = MujocoPlant(robot, dt=dt, floor_friction=perturb.ground_friction, obstacles=boxes or None,
                        **plant_options)
    q0 = (plant.standing_configuration() if q0 is None else q0).copy()
    if perturb.friction_patch is not None:
        q0[2] += PATCH_HEIGHT
    if perturb.link_mass_scale != 1.0:
        plant.scale_masses(perturb.link_mass_scale)
    if perturb.payload_mass > 0:
        plant.add_payload(perturb.payload_mass, perturb.payload_offset)
    plant.reset(q0)
    return plant, q0


class Record:
    """Per-tick arrays of a run, preallocated for ``n`` ticks: :meth:`add` one, :meth:`trimmed` after a
    run that stopped at ``k_end`` ticks."""

    def __init__(self, n: int):
        self.n = n
        self.arrays: dict[str, np.ndarray] = {}

    def add(self, name: str, shape: tuple = (), dtype=float, fill=0.0) -> np.ndarray:
        """A new array of ``n`` rows of ``shape`` filled with ``fill``."""
        a = np.full((self.n, *shape), fill, dtype=dtype)
        self.arrays[name] = a
        return a

    def trimmed(self, k_end: int) -> dict[str, np.ndarray]:
        """The first ``k_end`` rows of every array, by name."""
        return {k: a[:k_end] for k, a in self.arrays.items()}


class Family(Protocol):
    """What a robot family (quadruped, humanoid) supplies to :func:`run_loop`."""

    robot: object

    def start(self, rec: Record) -> None:
        """Add the family's per-tick fields to ``rec`` (before the first tick)."""

    def control(self, t: float, q: np.ndarray, v: np.ndarray, contact: list[bool]):
        """The controller's output (``tau``, ``status``, ``message``, ``step_time_us``) at the measurement."""

    def record(self, k: int, q: np.ndarray, v: np.ndarray, out, plant: MujocoPlant) -> None:
        """Record tick ``k`` (after the plant step; ``q, v``: the true state the tick started from)."""

    def fell(self, q: np.ndarray) -> bool:
        """Whether the robot has fallen at the true state ``q`` (the run stops there)."""


@dataclass
class StatusTally:
    """The controller's statuses over a run: ``counts`` by status (in order of first appearance),
    ``failures`` (status "failed"), ``message`` (the last non-empty message of a status other than
    "solved") and ``unexplained`` (such ticks with an empty message)."""

    counts: dict[str, int] = field(default_factory=dict)
    failures: int = 0
    message: str = ""
    unexplained: int = 0

    def add(self, status: str, message: str) -> None:
        self.counts[status] = self.counts.get(status, 0) + 1
        if status == "failed":
            self.failures += 1
        if status != "solved":
            if message:
                self.message = message
            else:
                self.unexplained += 1


@dataclass
class LoopResult:
    """What :func:`run_loop` measured: ``ticks`` run (fewer than asked after a fall), ``fell_at``
    (the time of the tick that fell, None), the ``pushes`` applied, the statuses, the wall time
    (s) and the per-tick arrays (``t``, ``q``, ``tau``, ``step_us``, the family's; with ``record``
    also ``v``, ``contact``, ``status``)."""

    ticks: int
    fell_at: float | None
    pushes: tuple[Push, ...]
    tally: StatusTally
    wall_s: float
    arrays: dict[str, np.ndarray]

    def log(self) -> dict[str, np.ndarray]:
        """A recorded run's per-tick log (the summary's ``"log"``): ``t, q, v, tau, command,
        contact, status``."""
        return {k: self.arrays[k] for k in ("t", "q", "v", "tau", "command", "contact", "status")}


@dataclass(frozen=True)
class LoopOptions:
    """How :func:`run_loop` runs: ``duration`` and ``dt`` (s), the ``pushes`` (sorted by time),
    ``perturb`` (the plant's and the sensors' perturbations), ``noise_rng`` (the measurement noise's
    generator), ``record`` (also keep ``v``, the contact flags and the statuses), ``progress`` and
    ``live`` (a meshcat viewer)."""

    duration: float
    dt: float
    pushes: tuple[Push, ...]
    perturb: Perturbations
    noise_rng: np.random.Generator
    record: bool = False
    progress: bool = True
    live: bool = False


def open_viewer(robot, live: bool):
    """A live meshcat viewer of ``robot`` if ``live`` (None otherwise, or if it cannot start: the run
    goes on without it, with a warning)."""
    if not live:
        return None
    from .viewer.playback import LiveViewer

    try:
        return LiveViewer(robot.model, robot.visual_model)
    except Exception as exc:  # noqa: BLE001 - the run goes on without it
        log.warning("live viewer unavailable (%s: %s); running without it", type(exc).__name__, exc)
        return None


def run_loop(fam: Family, plant: MujocoPlant, opt: LoopOptions) -> LoopResult:
    """Run ``fam`` closed loop on ``plant`` (see the module docstring); return what it measured."""
    robot, dt = fam.robot, opt.dt
    n = int(round(opt.duration / dt))
    rec = Record(n)
    T, Q = rec.add("t"), rec.add("q", (robot.nq,))
    taus, step_us = rec.add("tau", (robot.na,)), rec.add("step_us")
    feet = list(robot.profile.feet) if robot.profile is not None else []
    if opt.record:
        V, contact_log, status_log = rec.add("v", (robot.nv,)), rec.add("contact", (len(feet),), bool), []
    fam.start(rec)
    sensors = Sensors(robot, opt.perturb, opt.noise_rng)
    rest = (np.zeros(robot.na), None if plant.thrusters is None else np.zeros(len(plant.thrusters.positions)))
    latency = collections.deque([rest] * opt.perturb.latency_ticks)  # (tau, thrust) of the ticks before
    strength = opt.perturb.motor_strength
    pushes, ipush, tally, fell_at, k_end = opt.pushes, 0, StatusTally(), None, n
    viewer = open_viewer(robot, opt.live)
    bar = Progress(n, opt.progress)
    wall0 = time.perf_counter()
    try:
        for k in range(n):
            t = k * dt
            while ipush < len(pushes) and t >= pushes[ipush].time:
                plant.apply_base_impulse(pushes[ipush].velocity)
                ipush += 1
            q, v = plant.state()
            qm, vm = sensors(q, v)
            cf = plant.foot_in_contact()
            flags = [cf[f] for f in feet]
            out = fam.control(t, qm, vm, flags)
            tally.add(out.status, out.message)
            latency.append((out.tau, getattr(out, "thrust", None)))
            tau, thrust = latency.popleft()
            plant.step(strength * tau, thrust=thrust)
            T[k], Q[k], taus[k], step_us[k] = t, q, out.tau, out.step_time_us
            if opt.record:
                V[k], contact_log[k] = v, flags
                status_log.append(out.status)
            fam.record(k, q, v, out, plant)
            if viewer is not None and k % VIEWER_EVERY == 0:
                viewer.display(q)
            bar.update()
            if fam.fell(q):
                fell_at, k_end = t, k + 1
                break
    finally:
        bar.close()
        if viewer is not None:
            viewer.close()
            log.info("live viewer closed (the run ended); playback.html replays it")
    arrays = rec.trimmed(k_end)
    if opt.record:
        arrays["status"] = np.asarray(status_log, dtype=str)
    return LoopResult(k_end, fell_at, pushes[:ipush], tally, time.perf_counter() - wall0, arrays)


def pushes_summary(pushes: tuple[Push, ...]) -> list[dict]:
    """The applied pushes as summary.json lists them: ``{"time": s, "velocity": [m/s] * 3}``."""
    return [{"time": p.time, "velocity": list(p.velocity)} for p in pushes]


def step_time_summary(step_us: np.ndarray) -> dict:
    """The control tick's wall time (us): median, p90, p99, max."""
    return {"median": float(np.median(step_us)), "p90": float(np.percentile(step_us, 90)),
            "p99": float(np.percentile(step_us, 99)), "max": float(step_us.max())}
