"""Closed-loop runs: a scenario on a robot in MuJoCo, with playback, plots and a summary.

:func:`run_stack` is what ``wbc run`` calls: it sends a stack to its simulation by kind
(:func:`stack_kind`: an IK task stack, a system, or a legged scenario). :func:`simulate` runs a
legged scenario: control and simulation both at 1 kHz; the robot model, the controller and the
plant are built once and reused every tick. Per tick: the scenario's pushes that are due, the
plant's state, the measurement (:mod:`wbc.perturb`'s noise), the scenario's base motion, the
controller, and the plant step with the torque of ``latency_ticks`` ticks ago.

The summary (also ``summary.json``): ``fell`` (base below half its standing height, or roll or
pitch beyond 1.2 rad), ``mean_speed`` (heading frame, after the first second or 20 % of the run)
and ``commanded_speed``, ``base_height``, ``solver_failures`` (ticks with status "failed"),
``status_counts``, ``message`` (the last non-empty controller message on a status other than
"solved") and ``unexplained_statuses`` (ticks with such a status and an empty message),
``max_tau_over_limit``, ``max_friction_cone_violation_N``, ``seed``, ``pushes`` (those applied),
``perturbations`` (the non-default fields), and the wall-clock fields :data:`TIMING_KEYS`
(``step_time_us``, ``wall_time_s``, ``realtime_factor``): everything but those is bit-identical
between two runs of one seed on one machine, unless a tick needed the ProxSuite fallback (a
DAQP result that misses the hard rows: ``status_counts`` cannot tell, the solver's
``last_method`` can), whose results vary at the rounding level with the process's heap layout (3
of the 120 push-recovery runs, each after a push that made it fall; see ``PlanSolver._cascade``).
"""

from __future__ import annotations

import collections
import dataclasses
import difflib
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import ConfigError
from .gaits.command import InfeasibleCommandError, check_feasible
from .locomotion import LocomotionController, LocomotionGains
from .model.loader import load_robot
from .mpc.feasibility import check_command as mpc_check_command
from .mpc.planner import MPCConfig
from .perturb import (ENCODER_VELOCITY_NOISE, PATCH_HEIGHT, Perturbations, friction_patch_box, scenario_pushes,
                      terrain_boxes)
from .plants.mujoco_plant import MujocoPlant
from .profiles import load_profile
from .progress import Progress
from .scenario import Scenario, is_ik_stack, load_scenario, scenario_path
from .trajectories import minimum_jerk_ramp
from .viewer.output import write_run

log = logging.getLogger("wbc")


class _Motion:
    """Scenario base motions, called every tick before the controller.

    * ``sway``: base position offset ``a sin(w t)`` along ``axis`` (x, y or z), faded in over the
      first half period, with velocity and acceleration feed-forward;
    * ``attitude``: base roll and / or pitch ``a sin(w t)`` (``axis`` roll, pitch or both: pitch a
      quarter period behind roll), faded in likewise, with angular feed-forward;
    * ``three_legs``: shift the CoM over the other three feet' triangle, ramp ``foot``'s force to
      zero, lift it ``height`` m and hold it ``hold`` s, put it back, shift back.
    """

    def __init__(self, m: dict, ctl: LocomotionController, robot, q0):
        self.m, self.ctl = m, ctl
        self.kind = m["kind"]
        self.w = 2 * math.pi * float(m.get("frequency", 0.5))
        self.info: dict = {"kind": self.kind}
        self.ref: list = []  # sway / attitude: the reference offset of each tick
        if self.kind == "sway":
            self.a = float(m.get("amplitude", 0.03))
            axis = m.get("axis", "y")
            if axis not in ("x", "y", "z"):
                raise ConfigError(f"motion sway: axis must be x, y or z, got {axis!r}")
            self.ax = "xyz".index(axis)
        elif self.kind == "attitude":
            self.a = float(m.get("amplitude", 0.2))
            axis = m.get("axis", "both")
            if axis not in ("roll", "pitch", "both"):
                raise ConfigError(f"motion attitude: axis must be roll, pitch or both, got {axis!r}")
            self.axis = axis
            if not 0 < abs(self.a) < 0.6:
                raise ConfigError(f"motion attitude: amplitude must be in (0, 0.6) rad, got {self.a}")
        elif self.kind == "three_legs":
            if ctl.scheduler.schedule.duty < 1.0:
                raise ConfigError("motion three_legs needs gait 'stand'")
            self.foot = ctl.foot_index(m.get("foot", "HR"))
            self.height = float(m.get("height", 0.05))
            self.t_shift = float(m.get("start", 0.5))
            self.T_shift = float(m.get("shift_time", 1.0))
            self.hold = float(m.get("hold", 3.0))
            self.ramp = float(m.get("ramp", 0.3))
            self.rise = 0.5
            self.t_lift = self.t_shift + self.T_shift + 0.2
            self.t_place = self.t_lift + self.ramp + self.rise + self.hold
            self.T_place = 0.5
            self.t_back = self.t_place + self.T_place + self.ramp + 0.3
            self.step = 0
            robot.update(q0, np.zeros(robot.nv))
            self.shift = ctl.com_shift_for_support(self.foot, fraction=float(m.get("fraction", 1.0)))
            self.info.update(foot=ctl.feet[self.foot], height_m=self.height, shift_m=self.shift.tolist(),
                             lift_s=self.t_lift, place_s=self.t_place, end_s=self.t_back + self.T_shift)
            self.clear = []
        else:  # pragma: no cover - scenario.py validates
            raise ConfigError(f"unknown motion kind {self.kind!r}")

    def __call__(self, t: float, q, v) -> None:
        ctl, w = self.ctl, self.w
        if self.kind in ("sway", "attitude"):
            e, de, dde = minimum_jerk_ramp(t, 0.0, math.pi / w)  # fade-in
            s, c = math.sin(w * t), math.cos(w * t)
            x, xd, xdd = e * s, de * s + e * w * c, dde * s + 2 * de * w * c - e * w * w * s
            if self.kind == "sway":
                p, pv, pa = np.zeros(3), np.zeros(3), np.zeros(3)
                p[self.ax], pv[self.ax], pa[self.ax] = self.a * x, self.a * xd, self.a * xdd
                ctl.set_base_offset(p, pv, pa)
            else:
                # both: pitch a quarter period behind roll (a circle in roll-pitch once faded in)
                s2, c2 = math.sin(w * t - math.pi / 2), math.cos(w * t - math.pi / 2)
                y, yd, ydd = e * s2, de * s2 + e * w * c2, dde * s2 + 2 * de * w * c2 - e * w * w * s2
                if self.axis == "roll":
                    y = yd = ydd = 0.0
                elif self.axis == "pitch":
                    x, xd, xdd, y, yd, ydd = 0.0, 0.0, 0.0, x, xd, xdd
                a = self.a
                ctl.set_base_offset(rpy=(a * x, a * y), rpy_rate=(a * xd, a * yd), rpy_acc=(a * xdd, a * ydd))
                self.ref.append((a * x, a * y))
            if self.kind == "sway":
                self.ref.append(p[self.ax])
            return
        # three_legs: a timeline of events
        if self.step == 0 and t >= self.t_shift:
            ctl.shift_base(t, self.shift, self.T_shift)
            self.step = 1
        elif self.step == 1 and t >= self.t_lift:
            ctl.lift_foot(self.foot, t, self.height, ramp=self.ramp, rise=self.rise)
            self.step = 2
        elif self.step == 2 and t >= self.t_place:
            ctl.place_foot(self.foot, t, self.T_place)
            self.step = 3
        elif self.step == 3 and t >= self.t_back and ctl.overrides[self.foot] is None:
            ctl.shift_base(t, np.zeros(2), self.T_shift)
            self.step = 4
        if self.step == 2 and t >= self.t_lift + self.ramp + self.rise:
            self.clear.append(ctl.robot.frame_position(ctl.feet[self.foot])[2] - ctl.robot.profile.foot_radius)

    def summary(self, T=None, forces=None, rpy=None, Q=None) -> dict:
        if self.kind == "three_legs":
            cl = np.asarray(self.clear) if self.clear else np.zeros(1)
            fmax = 0.0
            if T is not None and forces is not None:
                hold = (T >= self.t_lift + self.ramp + self.rise) & (T < self.t_place)
                if hold.any():
                    fmax = float(np.abs(forces[hold, self.foot, 2]).max())
            self.info.update(held_s=len(self.clear) * self.ctl.dt, clearance_min_m=float(cl.min()),
                             clearance_max_m=float(cl.max()), lifted_force_max_N=fmax,
                             completed=self.step >= 4)
        else:
            self.info.update(amplitude=self.a, frequency=self.w / (2 * math.pi))
            ref = np.asarray(self.ref, dtype=float)
            n = min(len(ref), len(rpy) if rpy is not None else 0)
            if self.kind == "attitude" and n:
                meas = rpy[:n, :2]
                self.info.update(max_roll=float(np.abs(meas[:, 0]).max()), max_pitch=float(np.abs(meas[:, 1]).max()),
                                 rms_error_rad=float(np.sqrt(np.mean(np.sum((meas - ref[:n]) ** 2, axis=1)))))
            elif self.kind == "sway" and n and Q is not None:
                meas = Q[:n, self.ax] - Q[0, self.ax]
                self.info.update(max_offset_m=float(np.abs(meas).max()),
                                 rms_error_m=float(np.sqrt(np.mean((meas - ref[:n]) ** 2))))
        return self.info


#: longest simulated duration a run accepts (s). A legged run keeps every tick (about 430 bytes a
#: tick for a quadruped, twice that while the summary and the plots are made) and replays them in
#: playback.html, so 600 s at 1 kHz is about 0.5 GB of memory and ten minutes of wall time
MAX_DURATION_S = 600.0
#: summary keys that hold wall-clock measurements (they differ between two runs of one seed)
TIMING_KEYS = ("step_time_us", "wall_time_s", "realtime_factor")


def check_duration(duration: float, dt: float) -> float:
    """``duration`` (s) as a float in ``[dt, MAX_DURATION_S]``; ConfigError otherwise."""
    if isinstance(duration, bool) or not isinstance(duration, (int, float, np.floating, np.integer)):
        raise ConfigError(f"duration must be a number of seconds, got {duration!r}")
    duration = float(duration)
    if not (math.isfinite(duration) and dt <= duration <= MAX_DURATION_S):
        raise ConfigError(f"duration must be between one control step ({dt:g} s) and {MAX_DURATION_S:g} s, "
                          f"got {duration:g}")
    return duration


def resolve_robot(name_or_path: str):
    """The robot of ``--robot``: a profile path (``*.toml``: the profile is read from that file, its
    model from its ``[source]``), a profile name, an example-robot-data name or a URDF path."""
    p = Path(str(name_or_path))
    if p.suffix == ".toml":
        if not p.is_file():
            raise ConfigError(f"robot profile {p} does not exist")
        prof = load_profile(p)
        return load_robot(prof.name, profile=prof)
    return load_robot(name_or_path)


def check_seed(seed) -> int:
    """A seed for :class:`numpy.random.SeedSequence`: a non-negative integer."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def locomotion_gains(scenario_gains: dict, overrides: dict | None) -> LocomotionGains:
    """The scenario's ``[gains]`` with ``overrides`` on top, by :class:`LocomotionGains` field name
    (ConfigError on an unknown name or a non-number)."""
    names = {f.name for f in dataclasses.fields(LocomotionGains)}
    merged = {**scenario_gains, **(overrides or {})}
    for k, val in merged.items():
        if k not in names:
            close = difflib.get_close_matches(k, sorted(names), n=2)
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
            raise ConfigError(f"unknown locomotion gain {k!r}{hint} (known: {', '.join(sorted(names))})")
        if val is not None and (isinstance(val, bool) or not isinstance(val, (int, float))
                                or not math.isfinite(val)):
            raise ConfigError(f"locomotion gain {k} must be a finite number, got {val!r}")
    return LocomotionGains(**merged)


class _Sensors:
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


def _build_plant(robot, perturb: Perturbations, q0: np.ndarray, dt: float) -> tuple[MujocoPlant, np.ndarray]:
    """The MuJoCo plant with the perturbations' terrain, friction and masses, and the start state."""
    robot.update(q0, np.zeros(robot.nv))
    foot_xy = {f: robot.frame_position(f)[:2].copy() for f in robot.profile.feet}
    mu = perturb.ground_friction if perturb.ground_friction is not None else robot.profile.friction
    boxes, floor_z = terrain_boxes(foot_xy, perturb.terrain_step, mu)
    q0 = q0.copy()
    if perturb.friction_patch is not None:
        foot, pmu = perturb.friction_patch
        boxes.append(friction_patch_box(foot_xy, foot, pmu))
        q0[2] += PATCH_HEIGHT  # the patched foot starts on the patch, the others 1 mm above the floor
    plant = MujocoPlant(robot, dt=dt, floor_friction=perturb.ground_friction, obstacles=boxes or None)
    if floor_z != 0.0:
        plant.set_floor_height(floor_z)
    if perturb.link_mass_scale != 1.0:
        plant.scale_masses(perturb.link_mass_scale)
    if perturb.payload_mass > 0:
        plant.add_payload(perturb.payload_mass, perturb.payload_offset)
    plant.reset(q0)
    return plant, q0


def simulate(sc: Scenario, *, robot_name: str | None = None, duration: float | None = None,
             command: tuple[float, float, float] | None = None, out_dir: Path | None = None,
             seed: int = 0, live: bool = False, progress: bool = True, write_files: bool = True,
             dt: float = 1e-3, perturb: Perturbations | None = None, record: bool = False,
             gains: dict | None = None, gait: dict | None = None) -> dict:
    """Run a locomotion scenario closed loop in MuJoCo; return the summary (see the module docstring).

    ``seed`` seeds the run's random parts through :class:`numpy.random.SeedSequence` (two
    independent streams: the scenario's random pushes, and the measurement noise), so one seed gives
    one run and the summary, timing keys (:data:`TIMING_KEYS`) aside, is bit-identical between runs
    on one machine (with the exception in the module docstring). ``perturb``: plant and sensor
    perturbations (:mod:`wbc.perturb`; its pushes are added to the scenario's). ``record``: the summary also gets ``"log"`` (numpy arrays, not written
    to summary.json). ``gains``: :class:`LocomotionGains` fields overriding the scenario's. ``gait``: the
    planner and gait options over the scenario's (:func:`gait_options`: planner, name, period, duty)."""
    perturb = Perturbations() if perturb is None else perturb
    if not isinstance(perturb, Perturbations):
        raise ConfigError(f"perturb must be a wbc.perturb.Perturbations, got {type(perturb).__name__}")
    seed = check_seed(seed)
    robot_name = robot_name or sc.robot
    robot = resolve_robot(robot_name)
    if robot.profile is None or len(robot.profile.feet) != 4:
        raise ConfigError(f"stack {sc.name!r} needs a quadruped profile (4 feet); {robot_name!r} is not one")
    duration = check_duration(sc.duration if duration is None else duration, dt)
    if perturb.friction_patch is not None and perturb.friction_patch[0] not in robot.profile.feet:
        raise ConfigError(f"perturbation friction_patch: {robot.name} has no foot {perturb.friction_patch[0]!r}; "
                          f"feet: {', '.join(robot.profile.feet)}")
    cmd = command if command is not None else sc.command_for(robot.name)
    go = gait_options(sc, gait)
    ctl = LocomotionController(robot, gait=go["name"], period=go["period"], duty=go["duty"],
                               swing_height=sc.swing_height, mode=sc.mode, dt=dt,
                               gains=locomotion_gains(sc.gains, gains), planner=go["planner"],
                               mpc=MPCConfig.from_profile(robot.profile.mpc) if go["planner"] == "mpc" else None)
    sched = ctl.scheduler.schedule
    hip_r = float(max(np.linalg.norm(o[:2]) for o in ctl.hip_offsets))
    if go["planner"] == "mpc":
        mpc_check_command(cmd[0], cmd[1], cmd[2], sched, robot, hip_r)
    else:
        try:
            check_feasible(cmd[0], cmd[1], cmd[2], sched, leg_length=ctl.leg_length,
                           hip_height=min(ctl.base_height, 0.95 * ctl.leg_length), hip_offset=hip_r)
        except InfeasibleCommandError as exc:
            raise InfeasibleCommandError(f"{exc} (planner raibert; flags: --period, --duty, --gait, "
                                         "--planner mpc)") from None
    push_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    pushes = sorted([p for d in sc.pushes for p in scenario_pushes(d, duration, push_rng)] + list(perturb.pushes),
                    key=lambda p: p.time)
    plant, q0 = _build_plant(robot, perturb, robot.standing_configuration(), dt)
    sensors = _Sensors(robot, perturb, noise_rng)
    ctl.set_command(*cmd)
    viewer = None
    if live:
        from .viewer.playback import LiveViewer

        try:
            viewer = LiveViewer(robot.model, robot.visual_model)
        except Exception as exc:  # noqa: BLE001 - the run goes on without it
            log.warning("live viewer unavailable (%s: %s); running without it", type(exc).__name__, exc)

    n = int(round(duration / dt))
    feet = list(robot.profile.feet)
    T = np.zeros(n)
    Q = np.zeros((n, robot.nq))
    Vfull = np.zeros((n, robot.nv)) if record else None
    V = np.zeros((n, 6))  # base velocity (local frame, as pinocchio's v[:6])
    base_vel_cmd = np.zeros((n, 3))
    forces = np.zeros((n, 4, 3))
    sched_log = np.zeros((n, 4), dtype=bool)
    contact_log = np.zeros((n, 4), dtype=bool) if record else None
    status_log: list[str] = []
    taus = np.zeros((n, robot.na))
    solve_us = np.zeros(n)
    failures = 0
    status_counts: dict[str, int] = {}
    last_message = ""
    unexplained = 0  # ticks whose status is not "solved" and whose message is empty
    cone_violation = 0.0
    fell = False
    mu = robot.profile.friction if perturb.ground_friction is None else perturb.ground_friction
    ipush = 0
    latency = collections.deque([np.zeros(robot.na)] * perturb.latency_ticks)
    strength = perturb.motor_strength
    motion = _Motion(sc.motion, ctl, robot, q0) if sc.motion else None
    bar = Progress(n, progress)
    wall0 = time.perf_counter()
    k_end = n
    try:
        for k in range(n):
            t = k * dt
            while ipush < len(pushes) and t >= pushes[ipush].time:
                plant.apply_base_impulse(pushes[ipush].velocity)
                ipush += 1
            q, v = plant.state()
            qm, vm = sensors(q, v)
            if motion is not None:
                motion(t, qm, vm)
            cf = plant.foot_in_contact()
            flags = [cf[f] for f in feet]
            out = ctl.compute(t, qm, vm, flags)
            status_counts[out.status] = status_counts.get(out.status, 0) + 1
            if out.status == "failed":
                failures += 1
            if out.status != "solved":
                if out.message:
                    last_message = out.message
                else:
                    unexplained += 1
            latency.append(out.tau)
            plant.step(strength * latency.popleft())
            T[k] = t
            Q[k] = q
            V[k] = v[:6]
            if record:
                Vfull[k] = v
                contact_log[k] = flags
                status_log.append(out.status)
            base_vel_cmd[k] = ctl.command.value
            fdict = plant.contact_forces()
            for i, f in enumerate(feet):
                F = fdict[f]
                forces[k, i] = F
                if F[2] > 1e-6:
                    cone_violation = max(cone_violation, float(np.hypot(F[0], F[1]) - mu * F[2]))
            sched_log[k] = ctl.scheduler.state.stance
            taus[k] = out.tau
            solve_us[k] = out.step_time_us
            if viewer is not None and k % 33 == 0:
                viewer.display(q)
            bar.update()
            qx, qy, qz, qw = q[3], q[4], q[5], q[6]
            roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
            pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
            if q[2] < 0.5 * ctl.base_height or abs(roll) > 1.2 or abs(pitch) > 1.2:
                fell = True
                k_end = k + 1
                break
    finally:
        bar.close()
        if viewer is not None:
            viewer.close()
            log.info("live viewer closed (the run ended); playback.html replays it")
    wall = time.perf_counter() - wall0
    sl = slice(0, k_end)
    T, Q, V, base_vel_cmd = T[sl], Q[sl], V[sl], base_vel_cmd[sl]
    # logged quantities, vectorised after the run: base rotations, roll/pitch/yaw, heading-frame velocity
    Rs = np.array([pin.Quaternion(qk[3:7]).toRotationMatrix() for qk in Q])
    rpy = np.array([pin.rpy.matrixToRpy(R) for R in Rs])
    vw = np.einsum("kij,kj->ki", Rs, V[:, :3])
    ww = np.einsum("kij,kj->ki", Rs, V[:, 3:6])
    cy, sy = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
    base_vel = np.stack([cy * vw[:, 0] + sy * vw[:, 1], -sy * vw[:, 0] + cy * vw[:, 1], ww[:, 2]], axis=1)
    forces, sched_log, taus, solve_us = forces[sl], sched_log[sl], taus[sl], solve_us[sl]
    dur = float(T[-1] + dt)
    dist = float(np.linalg.norm(Q[-1, :2] - Q[0, :2]))
    settle = T > min(1.0, 0.2 * dur)
    mean_speed = base_vel[settle].mean(axis=0) if settle.any() else base_vel.mean(axis=0)
    # mean turn rate: the heading's change (the world-z angular velocity also has the coning term of
    # a rolling and pitching base, which is no turn)
    yaw_u = np.unwrap(rpy[:, 2])
    i0 = int(np.argmax(settle)) if settle.any() else 0
    span = T[-1] - T[i0]
    if span > 0:
        mean_speed[2] = (yaw_u[-1] - yaw_u[i0]) / span
    summary = {
        "robot": robot.name, "stack": sc.name, "gait": sched.name, "mode": sc.mode, "planner": ctl.planner,
        "gait_schedule": {"period_s": sched.period, "duty": sched.duty, "offsets": list(sched.offsets)},
        "duration_s": dur, "control_dt": dt, "sim_dt": plant.dt, "fell": fell,
        "distance_m": dist, "mean_speed": {"vx": float(mean_speed[0]), "vy": float(mean_speed[1]),
                                           "wz": float(mean_speed[2])},
        "commanded_speed": {"vx": cmd[0], "vy": cmd[1], "wz": cmd[2]},
        "base_height": {"min": float(Q[:, 2].min()), "max": float(Q[:, 2].max()),
                        "settled_min": float(Q[settle, 2].min()) if settle.any() else float(Q[:, 2].min()),
                        "settled_max": float(Q[settle, 2].max()) if settle.any() else float(Q[:, 2].max())},
        "max_friction_cone_violation_N": cone_violation,
        "max_tau_over_limit": float(np.max(np.abs(taus) / robot.tau_limit)),
        "solver_failures": failures, "contact_switches": ctl.contact_switches,
        "step_time_us": {"median": float(np.median(solve_us)), "p90": float(np.percentile(solve_us, 90)),
                         "p99": float(np.percentile(solve_us, 99)),
                         "max": float(solve_us.max())},
        "wall_time_s": wall, "realtime_factor": dur / wall if wall > 0 else float("inf"),
        "seed": seed, "pushes": [{"time": p.time, "velocity": list(p.velocity)} for p in pushes[:ipush]],
        "perturbations": _perturb_summary(perturb), "status_counts": status_counts,
        "message": last_message, "unexplained_statuses": unexplained,
    }
    if ctl.mpc is not None:
        summary["mpc"] = ctl.mpc.stats()
        summary["solver_failures"] += ctl.mpc.failures
    if motion is not None:
        summary["motion"] = motion.summary(T, forces, rpy, Q)
    log_arrays = None
    if record:
        log_arrays = {"t": T, "q": Q, "v": Vfull[sl], "tau": taus, "command": base_vel_cmd,
                      "contact": contact_log[sl], "status": np.asarray(status_log, dtype=str)}
    if write_files and out_dir is not None:
        from .viewer.plots import plot_run

        write_run(out_dir, summary, model=robot.model, visual_model=robot.visual_model, qs=Q, dt=dt,
                  title=f"wbc {sc.name} {robot.name}",
                  plot=lambda path: plot_run(path, t=T, base_vel=base_vel, base_vel_cmd=base_vel_cmd,
                                             base_height=Q[:, 2], base_rpy=rpy, contact_forces=forces,
                                             contact_schedule=sched_log, foot_names=feet, tau=taus,
                                             tau_limit=robot.tau_limit, solve_time_us=solve_us))
    if log_arrays is not None:
        summary["log"] = log_arrays
    return summary


def gait_options(sc: Scenario, given: dict | None) -> dict:
    """The planner and gait of a run: ``given`` (keys ``planner``, ``name``, ``period``, ``duty``; None
    values keep the scenario's) over the scenario's ``[gait]`` (ConfigError on an unknown key).
    The planner defaults to the scenario's gait's: "mpc" for the gaits only the MPC runs
    (:data:`MPC_DEFAULT_GAITS`), else "raibert"."""
    given = dict(given or {})
    bad = set(given) - {"planner", "name", "period", "duty"}
    if bad:
        raise ConfigError(f"unknown gait options {sorted(bad)}; known: planner, name, period, duty")
    out = {"name": sc.gait, "period": sc.period, "duty": sc.duty, "planner": getattr(sc, "planner", None)}
    if given.get("name") is not None and given["name"] != sc.gait:
        out["period"] = out["duty"] = None  # another gait: its own period and duty unless given
    out.update({k: v for k, v in given.items() if v is not None})
    if out["planner"] is None:
        out["planner"] = "mpc" if out["name"] in MPC_DEFAULT_GAITS else "raibert"
    return out


#: gaits whose default planner is the MPC (the Raibert planner does not run them: no flight phase)
MPC_DEFAULT_GAITS = ("flying_trot", "pace", "bound", "pronk", "gallop")


def _perturb_summary(p: Perturbations) -> dict:
    """The non-default perturbation fields (the pushes are listed in the summary's ``pushes``)."""
    d, default = dataclasses.asdict(p), dataclasses.asdict(Perturbations())
    return {k: list(val) if isinstance(val, tuple) else val
            for k, val in d.items() if k != "pushes" and val != default[k]}


def stack_kind(stack: str, robot: str | None = None) -> str:
    """What runs ``stack`` (a ``tasks/*.toml`` name or path) on ``robot`` (default: the stack's):
    ``"ik"`` (a task stack, ``kind = "ik"``), ``"system"`` (a multirotor, fixed-wing or mobile
    manipulator robot) or ``"legged"`` (a quadruped scenario)."""
    if is_ik_stack(stack):
        return "ik"
    from .systems.runner import is_system_robot

    return "system" if is_system_robot(robot or load_scenario(stack).robot) else "legged"


def run_stack(stack: str, *, robot: str | None = None, duration: float | None = None,
              command: tuple[float, float, float] | None = None, out_dir: Path | None = None, seed: int = 0,
              live: bool = False, progress: bool = True, gait: dict | None = None) -> tuple[str, dict]:
    """Run a stack (a ``tasks/*.toml`` name or path) by its kind; return ``(kind, summary)``.

    The one dispatch of ``wbc run``:

    * ``"ik"``: a task stack (``kind = "ik"``), run kinematically by :func:`wbc.config.run_ik_stack`;
      its summary goes to ``out_dir/summary.json``;
    * ``"system"``: a multirotor, fixed-wing or mobile-manipulator robot
      (:func:`wbc.systems.runner.simulate_system`);
    * ``"legged"``: a legged scenario in MuJoCo: :func:`simulate` for a quadruped,
      :func:`wbc.run_humanoid.simulate_humanoid` for a biped (two soles).

    Every kind writes its files with :func:`wbc.viewer.output.write_run` and accepts durations up to
    :data:`MAX_DURATION_S`. ``command`` and ``live`` apply to legged scenarios only (a ConfigError
    elsewhere, so neither is silently ignored); the other kinds have no random parts to seed."""
    if duration is not None:
        duration = check_duration(duration, 1e-3)
    seed = check_seed(seed)
    kind = stack_kind(stack, robot)
    if kind == "ik":
        from .config import run_ik_stack

        check_legged_options(stack, kind, command=command, live=live)
        s = run_ik_stack(stack, duration=duration, robot=None if robot is None else resolve_robot(robot))
        s = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in s.items()}
        if out_dir is not None:
            write_run(out_dir, s)
        return "ik", s
    sc = load_scenario(stack)
    robot = robot or sc.robot
    if kind == "system":
        from .systems.runner import simulate_system

        check_legged_options(stack, kind, command=command, live=live)
        if sys.version_info >= (3, 11):
            import tomllib
        else:  # pragma: no cover
            import tomli as tomllib
        raw = tomllib.loads(scenario_path(stack).read_text())
        return "system", simulate_system(raw, robot, duration, out_dir, progress=progress)
    from .run_humanoid import is_humanoid, simulate_humanoid

    run = simulate_humanoid if is_humanoid(robot) else simulate  # a biped walks, a quadruped trots
    kw = {"gait": gait} if gait and any(v is not None for v in gait.values()) else {}
    if kw and run is not simulate:
        raise ConfigError("--planner, --gait, --period and --duty apply to quadruped scenarios")
    return "legged", run(sc, robot_name=robot, duration=duration, command=command, out_dir=out_dir,
                         seed=seed, live=live, progress=progress, **kw)


def check_legged_options(stack: str, kind: str, *, command=None, live: bool = False) -> None:
    """ConfigError when a legged-only option (``command``, ``live``) is set for a stack of another
    ``kind`` (see :func:`stack_kind`), so that no option is silently ignored."""
    if kind == "legged":
        return
    given = [name for name, v in (("--command", command), ("--live", live)) if v is not None and v is not False]
    if given:
        raise ConfigError(f"{' and '.join(given)} {'apply' if len(given) > 1 else 'applies'} to legged "
                          f"(quadruped) scenarios; {stack!r} is {'an IK task stack' if kind == 'ik' else 'a system stack'}")
