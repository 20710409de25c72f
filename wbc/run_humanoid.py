"""Closed-loop humanoid runs: a walking scenario on a biped in MuJoCo, with playback, plots and a summary.

``simulate_humanoid(...)`` has the signature of :func:`wbc.run.simulate` (``wbc run`` dispatches a
scenario to it when the robot's profile has two flat soles, :mod:`wbc.dispatch`) and runs through
the same closed loop (:func:`wbc.closed_loop.run_loop`: pushes, sensor noise, latency, plant
perturbations, progress, viewer); this module supplies the :class:`WalkingController`, the
humanoid's per-tick fields and its summary. Control and simulation run at 1 kHz.

Measured per tick and summarised:

* the measured ZMP from the plant's sole wrenches (:meth:`MujocoPlant.foot_wrenches`, torques
  about each sole origin on the floor): ``p = (-tau_y, tau_x) / f_z`` of the summed wrench about
  the world origin, and its signed margin to the support polygon (the stance sole in single
  support, the hull of both soles in double support; :mod:`wbc.gaits.support`);
* the CoM, the measured and reference DCM and the ZMP reference and command of the controller;
* foot slip: for every stance interval of a foot (from 20 ms after its touchdown, when the contact
  has settled, to its next lift-off), the largest horizontal displacement of the sole frame;
* the torso's roll and pitch, the mean speed (after the first step), steps, the control tick.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from .closed_loop import (LoopOptions, LoopResult, Record, build_plant, check_duration, check_perturbations,
                          check_seed, merge_gains, pushes_summary, resolve_robot, run_loop, seeded_pushes,
                          step_time_summary)
from .errors import ConfigError
from .gaits.support import polygon_margin, support_polygon
from .perturb import Perturbations
from .scenario import Scenario
from .viewer.output import write_run
from .biped_walking import WalkingController, WalkingGains

#: gaits a humanoid scenario may name (a quadruped gait such as "trot" is a ConfigError)
HUMANOID_GAITS = ("walk", "biped", "stand")


def is_humanoid(robot_name: str) -> bool:
    """Whether ``robot_name`` (a profile name or a profile .toml path) is a floating-base robot
    with two feet: what :func:`simulate_humanoid` runs (it then checks the soles)."""
    from .profiles import find_profile, load_profile

    p = Path(robot_name)
    prof = load_profile(p) if p.suffix == ".toml" and p.is_file() else find_profile(robot_name)
    return prof is not None and len(prof.feet) == 2 and bool(prof.floating_base)


def _zmp(W: dict, origins: dict) -> tuple[np.ndarray, float]:
    """Measured ZMP (xy) and total normal force from the plant's foot wrenches (torques about the
    sole origins ``origins``, on the floor), moved to the world origin: tau_o = sum tau_i + o_i x f_i."""
    f = np.zeros(3)
    tau = np.zeros(3)
    for name, o in origins.items():
        wr = W[name]
        f += wr[:3]
        # tau_i + o_i x f_i in Python floats (np.cross costs ~10 us on 3-vectors; the same products)
        (o0, o1, o2), (f0, f1, f2), (t0, t1, t2) = o.tolist(), wr[:3].tolist(), wr[3:].tolist()
        tau[0] += t0 + (o1 * f2 - o2 * f1)
        tau[1] += t1 + (o2 * f0 - o0 * f2)
        tau[2] += t2 + (o0 * f1 - o1 * f0)
    return np.array([-tau[1] / f[2], tau[0] / f[2]]) if f[2] > 1e-6 else np.full(2, np.nan), float(f[2])


class _Humanoid:
    """The humanoid family of :func:`wbc.closed_loop.run_loop`: the :class:`WalkingController`, its
    CoM, DCM and ZMP references, the measured ZMP and its support-polygon margin, the feet and the
    torso per tick, and the fall test (base 0.25 CoM heights below its start, or the torso tilted
    beyond 0.5 rad)."""

    def __init__(self, robot, ctl: WalkingController, h0: float):
        self.robot, self.ctl, self.h0 = robot, ctl, h0
        self.feet = list(robot.profile.feet)
        self.torso_up = 1.0  # the torso's z axis' world z component at the last tick

    def start(self, rec: Record) -> None:
        self.log = {k: rec.add(k, (2,), fill=np.nan) for k in ("com", "xi", "xi_ref", "p_ref", "p_cmd", "zmp")}
        self.com_z, self.margin = rec.add("com_z"), rec.add("margin", fill=np.nan)
        self.single, self.swing = rec.add("single", (), bool), rec.add("swing_foot", (), int, -1)
        self.forces, self.foot_xy = rec.add("forces", (2, 3)), rec.add("foot_xy", (2, 2))
        self.foot_yaw, self.torso_rp = rec.add("foot_yaw", (2,)), rec.add("torso_rp", (2,))
        self.vel, self.cmd = rec.add("vel", (3,)), rec.add("command", (3,))

    def control(self, t, q, v, contact):
        return self.ctl.compute(t, q, v, contact)

    def record(self, k, q, v, out, plant) -> None:
        robot, ctl, log = self.robot, self.ctl, self.log
        log["com"][k] = robot.com[:2]  # the state the controller saw (robot updated with q, v)
        self.com_z[k] = robot.com[2]
        log["xi"][k], log["xi_ref"][k], log["p_ref"][k], log["p_cmd"][k] = ctl.xi, ctl.xi_ref, ctl.p_ref, ctl.p_cmd
        Rt = robot.frame_placement(ctl.torso_frame).rotation
        self.torso_up = Rt[2, 2]
        self.torso_rp[k] = pin.rpy.matrixToRpy(Rt)[:2]
        Rb = pin.Quaternion(np.asarray(q[3:7])).toRotationMatrix()
        vw = Rb @ v[:3]
        yaw = math.atan2(Rb[1, 0], Rb[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        self.vel[k] = (c * vw[0] + s * vw[1], -s * vw[0] + c * vw[1], (Rb @ v[3:6])[2])
        self.cmd[k] = ctl.command.value
        for i, f in enumerate(self.feet):
            self.foot_xy[k, i] = robot.frame_position(f)[:2]
            Rf = robot.frame_placement(f).rotation
            self.foot_yaw[k, i] = math.atan2(Rf[1, 0], Rf[0, 0])
        self.swing[k] = -1 if ctl.swinging is None else ctl.swinging
        self._record_zmp(k, plant)

    def _record_zmp(self, k: int, plant) -> None:
        """The measured ZMP of the plant step just made, its margin and the support phase."""
        robot, ctl, feet = self.robot, self.ctl, self.feet
        origins = {f: robot.frame_position(f).copy() for f in feet}
        W = plant.foot_wrenches()
        zmp, _ = _zmp(W, origins)
        self.log["zmp"][k] = zmp
        for i, f in enumerate(feet):
            self.forces[k, i] = W[f][:3]
        # support: the soles in contact with the floor in the plant
        incontact = [i for i, f in enumerate(feet) if W[f][2] > 1e-3 * ctl.mass_g]
        self.single[k] = len(incontact) == 1 and ctl.swinging is not None
        if incontact and np.all(np.isfinite(zmp)):
            poses = [ctl._pose_of(feet[i]) for i in incontact]
            self.margin[k] = polygon_margin(zmp, support_polygon(poses, robot.profile.sole))

    def fell(self, q) -> bool:
        return bool(q[2] < self.h0 - 0.25 * self.ctl.com_height or self.torso_up < math.cos(0.5))


def _controller(sc: Scenario, robot, robot_name: str, cmd, dt: float, gains: dict | None) -> WalkingController:
    """The scenario's walking controller on ``robot`` with the scenario's ``[gains]`` and ``gains`` on
    top (:class:`WalkingGains` fields; checked: soles, a biped gait, the gains, the command)."""
    prof = robot.profile
    if prof is None or len(prof.feet) != 2 or not robot.floating_base:
        raise ConfigError(f"stack {sc.name!r} needs a humanoid profile (2 feet); {robot_name!r} is not one")
    if prof.sole is None:
        raise ConfigError(f"robot {robot_name!r} has no soles: humanoid walking needs flat feet "
                          "([feet] sole = [lxp, lxn, lyp, lyn] in its profile)")
    if sc.gait not in HUMANOID_GAITS:
        raise ConfigError(f"stack {sc.name!r}: gait {sc.gait!r} is a quadruped gait; a humanoid takes "
                          f"{', '.join(map(repr, HUMANOID_GAITS))}")
    gains = merge_gains(WalkingGains, sc.gains, gains, "walking gain")
    t_single = None
    t_double = None
    if sc.period is not None:  # [gait] period = step period, duty = single-support fraction
        duty = 0.8 if sc.duty is None else float(sc.duty)
        t_single, t_double = float(sc.period) * duty, float(sc.period) * (1 - duty)
    ctl = WalkingController(robot, mode=sc.mode, dt=dt, gains=gains, t_single=t_single, t_double=t_double,
                            swing_height=sc.swing_height)
    ctl.planner.check_command(*cmd)
    if sc.gait == "stand" and any(cmd):
        raise ConfigError(f"stack {sc.name!r}: gait 'stand' takes no velocity command, got {cmd}")
    ctl.set_command(*cmd)
    return ctl


def simulate_humanoid(sc: Scenario, *, robot_name: str | None = None, duration: float | None = None,
                      command: tuple[float, float, float] | None = None, out_dir: Path | None = None,
                      seed: int = 0, live: bool = False, progress: bool = True, write_files: bool = True,
                      dt: float = 1e-3, perturb: Perturbations | None = None, record: bool = False,
                      gains: dict | None = None) -> dict:
    """Run scenario ``sc`` on a humanoid; return the summary dict (and write the files).

    The arguments are those of :func:`wbc.run.simulate` (``perturb``: pushes, plant perturbations,
    sensor noise and latency of :mod:`wbc.perturb`; ``record``: the summary also gets ``"log"``;
    ``gains``: :class:`WalkingGains` fields overriding the scenario's ``[gains]``).

    Raises:
        ConfigError: a robot without two soles, a quadruped gait, a bad duration, seed, command,
            gain (an unknown name too) or perturbation."""
    seed = check_seed(seed)
    robot_name = robot_name or sc.robot
    robot = resolve_robot(robot_name)  # a profile name or a profile .toml path, as for the quadrupeds
    duration = check_duration(sc.duration if duration is None else duration, dt)
    cmd = command if command is not None else sc.command_for(robot.name)
    ctl = _controller(sc, robot, robot_name, cmd, dt, gains)
    perturb = check_perturbations(perturb, robot)
    pushes, noise_rng = seeded_pushes(sc.pushes, perturb, duration, seed)
    plant, q0 = build_plant(robot, perturb, None, dt)
    fam = _Humanoid(robot, ctl, float(q0[2]))
    res = run_loop(fam, plant, LoopOptions(duration, dt, pushes, perturb, noise_rng, record=record,
                                           progress=progress, live=live))
    summary = _summary(sc, fam, plant, res, cmd, dt) | {"seed": seed, "perturbations": perturb.non_default()}
    if write_files and out_dir is not None:
        _write_files(out_dir, summary, sc, robot, res.arrays, dt)
    if record:
        summary["log"] = res.log()
    return summary


def _foot_slips(ctl: WalkingController, T: np.ndarray, foot_xy: np.ndarray, dur: float) -> list[float]:
    """The largest horizontal sole displacement (m) of every stance interval of each foot (from
    20 ms after its touchdown, when the contact has settled, to its next lift-off)."""
    slips = []
    lifts = [(te, i) for te, kind, i in ctl.events if kind == "lift"]
    touches = [(te, i) for te, kind, i in ctl.events if kind == "touch"]
    for i in range(2):
        starts = [0.0] + [te + 0.02 for te, j in touches if j == i]
        for t0 in starts:
            ends = [te for te, j in lifts if j == i and te > t0]
            t1 = ends[0] if ends else dur
            m = (T >= t0) & (T < t1)
            if m.sum() > 1:
                d = foot_xy[m, i] - foot_xy[m, i][0]
                slips.append(float(np.linalg.norm(d, axis=1).max()))
    return slips


def _mean_velocity(ctl: WalkingController, T: np.ndarray, Q: np.ndarray, vel: np.ndarray, dur: float) -> np.ndarray:
    """The mean ``(vx, vy, wz)`` after the first lift-off: the least-squares slope of the pelvis
    position (in the start heading), which averages out the lateral sway, and of the unwrapped
    heading; while turning (|wz| > 0.05 rad/s) the mean heading-frame velocity (whole steps
    average the sway)."""
    lifts = [te for te, kind, _ in ctl.events if kind == "lift"]
    moving = T >= (lifts[0] if lifts else min(1.0, 0.2 * dur))
    mean_v = vel[moving].mean(axis=0) if moving.any() else vel.mean(axis=0)
    if moving.sum() > 10:
        i0 = int(np.argmax(moving))
        Tm = T[moving]
        yaw_u = np.unwrap([math.atan2(R[1, 0], R[0, 0]) for R in
                           (pin.Quaternion(x[3:7]).toRotationMatrix() for x in Q[moving])])
        c, s = math.cos(yaw_u[0]), math.sin(yaw_u[0])
        d = Q[moving, :2] - Q[i0, :2]
        A = np.vstack([Tm - Tm[0], np.ones_like(Tm)]).T
        mean_v[0] = np.linalg.lstsq(A, c * d[:, 0] + s * d[:, 1], rcond=None)[0][0]
        mean_v[1] = np.linalg.lstsq(A, -s * d[:, 0] + c * d[:, 1], rcond=None)[0][0]
        mean_v[2] = np.linalg.lstsq(A, yaw_u, rcond=None)[0][0]
        if abs(mean_v[2]) > 0.05:
            mean_v[:2] = vel[moving, :2].mean(axis=0)
    return mean_v


def _summary(sc: Scenario, fam: _Humanoid, plant, res: LoopResult, cmd, dt: float) -> dict:
    """The run's summary (see the module docstring)."""
    a, robot, ctl = res.arrays, fam.robot, fam.ctl
    T, Q, margin, torso_rp, com_z = a["t"], a["q"], a["margin"], a["torso_rp"], a["com_z"]
    dur = float(T[-1] + dt)
    slips = _foot_slips(ctl, T, a["foot_xy"], dur)
    mean_v = _mean_velocity(ctl, T, Q, a["vel"], dur)
    ss = a["single"] & np.isfinite(margin)
    status = {k: res.tally.counts.get(k, 0) for k in ("solved", "degraded", "failed")}
    return {
        "robot": robot.name, "stack": sc.name, "gait": "biped", "mode": sc.mode, "controller": "dcm",
        "duration_s": dur, "control_dt": dt, "sim_dt": plant.dt, "fell": res.fell_at is not None,
        "fell_at_s": res.fell_at, "distance_m": float(np.linalg.norm(Q[-1, :2] - Q[0, :2])),
        "mean_speed": {"vx": float(mean_v[0]), "vy": float(mean_v[1]), "wz": float(mean_v[2])},
        "commanded_speed": {"vx": cmd[0], "vy": cmd[1], "wz": cmd[2]},
        "steps": ctl.step_count, "capture_steps": ctl.capture_steps,
        "step_period_s": ctl.planner.period, "t_single_s": ctl.planner.t_single, "t_double_s": ctl.planner.t_double,
        "swing_height_m": ctl.swing_height,
        "zmp_margin_single_support_min_m": float(margin[ss].min()) if ss.any() else None,
        "zmp_margin_min_m": float(np.nanmin(margin)) if np.isfinite(margin).any() else None,
        "zmp_outside_ticks_single_support": int((margin[ss] < 0).sum()) if ss.any() else 0,
        "foot_slip_max_m": max(slips) if slips else 0.0,
        "foot_slip_mean_m": float(np.mean(slips)) if slips else 0.0,
        "torso_roll": [float(torso_rp[:, 0].min()), float(torso_rp[:, 0].max())],
        "torso_pitch": [float(torso_rp[:, 1].min()), float(torso_rp[:, 1].max())],
        "com_height": [float(com_z.min()), float(com_z.max())],
        "dcm_error_max_m": float(np.nanmax(np.linalg.norm(a["xi"] - a["xi_ref"], axis=1))),
        "max_tau_over_limit": float(np.max(np.abs(a["tau"]) / robot.tau_limit)), "torque_clips": plant.torque_clips,
        "status": status, "solver_failures": res.tally.failures, "pushes": pushes_summary(res.pushes),
        "step_time_us": step_time_summary(a["step_us"]),
        "wall_time_s": res.wall_s, "realtime_factor": dur / res.wall_s if res.wall_s > 0 else float("inf"),
    }


def _write_files(out_dir, summary: dict, sc: Scenario, robot, a: dict, dt: float) -> None:
    """playback.html, plots.png and summary.json of a humanoid run."""
    from .viewer.biped_plots import plot_biped

    prof, swing = robot.profile, a["swing_foot"]
    stance = np.stack([swing != 0, swing != 1], axis=1)
    title = f"wbc {sc.name} {robot.name}"
    write_run(out_dir, summary, model=robot.model, visual_model=robot.visual_model, qs=a["q"], dt=dt, title=title,
              plot=lambda path: plot_biped(
                  path, t=a["t"], com=a["com"], zmp=a["zmp"], zmp_ref=a["p_ref"], dcm=a["xi"], dcm_ref=a["xi_ref"],
                  foot_xy=a["foot_xy"], stance=stance, sole=prof.sole, foot_yaw=a["foot_yaw"], base_vel=a["vel"],
                  base_vel_cmd=a["command"], torso_rp=a["torso_rp"], margin=a["margin"], single=a["single"],
                  contact_forces=a["forces"], foot_names=list(prof.feet), tau=a["tau"], tau_limit=robot.tau_limit,
                  tick_us=a["step_us"], title=title))
