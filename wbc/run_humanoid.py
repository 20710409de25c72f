"""Closed-loop humanoid runs: a walking scenario on a biped in MuJoCo, with playback, plots and a summary.

``simulate_humanoid(...)`` has the signature of :func:`wbc.run.simulate` (``wbc run`` dispatches a
scenario to it when the robot's profile has two flat soles). Control and simulation run at 1 kHz.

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

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import ConfigError
from .gaits.support import polygon_margin, support_polygon
from .plants.mujoco_plant import MujocoPlant
from .scenario import Scenario
from .walking import WalkingController, WalkingGains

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
        tau += wr[3:] + np.cross(o, wr[:3])
    return np.array([-tau[1] / f[2], tau[0] / f[2]]) if f[2] > 1e-6 else np.full(2, np.nan), float(f[2])


def simulate_humanoid(sc: Scenario, *, robot_name: str | None = None, duration: float | None = None,
                      command: tuple[float, float, float] | None = None, out_dir: Path | None = None,
                      seed: int = 0, live: bool = False, progress: bool = True, write_files: bool = True,
                      dt: float = 1e-3) -> dict:
    """Run scenario ``sc`` on a humanoid; returns the summary dict (and writes the files)."""
    from .run import resolve_robot  # (wbc.run dispatches here: imported at call time)

    robot_name = robot_name or sc.robot
    robot = resolve_robot(robot_name)  # a profile name or a profile .toml path, as for the quadrupeds
    prof = robot.profile
    if prof is None or len(prof.feet) != 2 or not robot.floating_base:
        raise ConfigError(f"stack {sc.name!r} needs a humanoid profile (2 feet); {robot_name!r} is not one")
    if prof.sole is None:
        raise ConfigError(f"robot {robot_name!r} has no soles: humanoid walking needs flat feet "
                          "([feet] sole = [lxp, lxn, lyp, lyn] in its profile)")
    if sc.gait not in HUMANOID_GAITS:
        raise ConfigError(f"stack {sc.name!r}: gait {sc.gait!r} is a quadruped gait; a humanoid takes "
                          f"{', '.join(map(repr, HUMANOID_GAITS))}")
    duration = sc.duration if duration is None else duration
    if not (math.isfinite(duration) and duration >= dt):
        raise ConfigError(f"duration must be at least one control step ({dt:g} s), got {duration}")
    cmd = command if command is not None else sc.command_for(robot.name)
    gains = WalkingGains(**{k: v for k, v in sc.gains.items() if hasattr(WalkingGains, k)})
    t_single = None
    t_double = None
    if sc.period is not None:  # [gait] period = step period, duty = single-support fraction
        duty = 0.8 if sc.duty is None else float(sc.duty)
        t_single, t_double = float(sc.period) * duty, float(sc.period) * (1 - duty)
    ctl = WalkingController(robot, mode=sc.mode, dt=dt, gains=gains, t_single=t_single, t_double=t_double,
                            swing_height=sc.swing_height)
    ctl.planner.check_command(*cmd)
    plant = MujocoPlant(robot, dt=dt)
    q0 = plant.standing_configuration()
    plant.reset(q0)
    if sc.gait == "stand" and any(cmd):
        raise ConfigError(f"stack {sc.name!r}: gait 'stand' takes no velocity command, got {cmd}")
    ctl.set_command(*cmd)
    feet = list(prof.feet)
    torso = ctl.torso_frame
    n = int(round(duration / dt))
    T = np.zeros(n)
    Q = np.zeros((n, robot.nq))
    log = {k: np.full((n, 2), np.nan) for k in ("com", "xi", "xi_ref", "p_ref", "p_cmd", "zmp")}
    com_z = np.zeros(n)
    margin = np.full(n, np.nan)
    single = np.zeros(n, dtype=bool)
    swing_foot = np.full(n, -1)
    forces = np.zeros((n, 2, 3))
    foot_xy = np.zeros((n, 2, 2))
    foot_yaw = np.zeros((n, 2))
    torso_rp = np.zeros((n, 2))
    taus = np.zeros((n, robot.na))
    tick_us = np.zeros(n)
    vel = np.zeros((n, 3))
    vel_cmd = np.zeros((n, 3))
    status = {"solved": 0, "degraded": 0, "failed": 0}
    pushes = [(float(p.get("start", 2.0)), float(p.get("every", 0.0)), np.asarray(p["velocity"], float))
              for p in sc.pushes]
    next_push = [p[0] for p in pushes]
    push_log = []
    h0 = float(q0[2])
    fell = None
    viewer = None
    if live:
        from .viewer.playback import LiveViewer

        try:
            viewer = LiveViewer(robot.model, robot.visual_model)
        except Exception as exc:  # noqa: BLE001 - the run goes on without it
            print(f"wbc: warning: live viewer unavailable ({type(exc).__name__}: {exc}); running without it",
                  file=sys.stderr, flush=True)
    bar_last = -1
    wall0 = time.perf_counter()
    k_end = n
    for k in range(n):
        t = k * dt
        for i, (start, every, dv) in enumerate(pushes):
            if next_push[i] is not None and t >= next_push[i]:
                plant.apply_base_impulse(dv)
                push_log.append((t, dv.tolist()))
                next_push[i] = next_push[i] + every if every > 0 else None
        q, v = plant.state()
        cf = plant.foot_in_contact()
        out = ctl.compute(t, q, v, [cf[f] for f in feet])
        status[out.status] += 1
        # logs at the state the controller saw (robot updated with q, v)
        T[k], Q[k] = t, q
        log["com"][k] = robot.com[:2]
        com_z[k] = robot.com[2]
        log["xi"][k], log["xi_ref"][k], log["p_ref"][k], log["p_cmd"][k] = ctl.xi, ctl.xi_ref, ctl.p_ref, ctl.p_cmd
        Rt = robot.frame_placement(torso).rotation
        rpy = pin.rpy.matrixToRpy(Rt)
        torso_rp[k] = rpy[:2]
        Rb = pin.Quaternion(np.asarray(q[3:7])).toRotationMatrix()
        vw = Rb @ v[:3]
        yaw = math.atan2(Rb[1, 0], Rb[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        vel[k] = (c * vw[0] + s * vw[1], -s * vw[0] + c * vw[1], (Rb @ v[3:6])[2])
        vel_cmd[k] = ctl.command.value
        for i, f in enumerate(feet):
            foot_xy[k, i] = robot.frame_position(f)[:2]
            Rf = robot.frame_placement(f).rotation
            foot_yaw[k, i] = math.atan2(Rf[1, 0], Rf[0, 0])
        swing_foot[k] = -1 if ctl.swinging is None else ctl.swinging
        taus[k] = out.tau
        tick_us[k] = out.step_time_us
        origins = {f: robot.frame_position(f).copy() for f in feet}
        plant.step(out.tau)
        # measured ZMP after the step (the contact forces of the torques just applied)
        W = plant.foot_wrenches()
        zmp, fz = _zmp(W, origins)
        log["zmp"][k] = zmp
        for i, f in enumerate(feet):
            forces[k, i] = W[f][:3]
        # support: the soles in contact with the floor in the plant
        incontact = [i for i, f in enumerate(feet) if W[f][2] > 1e-3 * ctl.mass_g]
        single[k] = len(incontact) == 1 and ctl.swinging is not None
        if incontact and np.all(np.isfinite(zmp)):
            poses = [ctl._pose_of(feet[i]) for i in incontact]
            margin[k] = polygon_margin(zmp, support_polygon(poses, prof.sole))
        if viewer is not None and k % 33 == 0:
            viewer.display(q)
        if progress and n > 0:
            pct = int(100 * (k + 1) / n)
            if pct != bar_last:
                bar_last = pct
                sys.stderr.write(f"\r  simulating [{'#' * (pct // 4)}{'-' * (25 - pct // 4)}] {pct:3d}%")
                if pct == 100:
                    sys.stderr.write("\n")
                sys.stderr.flush()
        if q[2] < h0 - 0.25 * ctl.com_height or Rt[2, 2] < math.cos(0.5):
            fell = t
            k_end = k + 1
            break
    wall = time.perf_counter() - wall0
    if viewer is not None:
        viewer.close()
    sl = slice(0, k_end)
    T, Q = T[sl], Q[sl]
    for key in log:
        log[key] = log[key][sl]
    com_z, margin, single, swing_foot = com_z[sl], margin[sl], single[sl], swing_foot[sl]
    forces, foot_xy, foot_yaw, torso_rp, taus, tick_us, vel, vel_cmd = (
        a[sl] for a in (forces, foot_xy, foot_yaw, torso_rp, taus, tick_us, vel, vel_cmd))
    dur = float(T[-1] + dt)
    # foot slip: per stance interval (touchdown + 20 ms .. lift-off) of each foot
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
    first_lift = lifts[0][0] if lifts else None
    moving = T >= (first_lift if first_lift is not None else min(1.0, 0.2 * dur))
    mean_v = vel[moving].mean(axis=0) if moving.any() else vel.mean(axis=0)
    if moving.sum() > 10:
        # mean velocity: least-squares slope of the pelvis position (in the start heading), which
        # averages out the lateral sway; the yaw rate from the unwrapped heading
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
        if abs(mean_v[2]) > 0.05:  # turning: the mean heading-frame velocity (whole steps average the sway)
            mean_v[:2] = vel[moving, :2].mean(axis=0)
    ss = single & np.isfinite(margin)
    summary = {
        "robot": robot.name, "stack": sc.name, "gait": "biped", "mode": sc.mode, "controller": "dcm",
        "duration_s": dur, "control_dt": dt, "sim_dt": plant.dt, "fell": fell is not None, "fell_at_s": fell,
        "distance_m": float(np.linalg.norm(Q[-1, :2] - Q[0, :2])),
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
        "dcm_error_max_m": float(np.nanmax(np.linalg.norm(log["xi"] - log["xi_ref"], axis=1))),
        "max_tau_over_limit": float(np.max(np.abs(taus) / robot.tau_limit)), "torque_clips": plant.torque_clips,
        "status": status, "solver_failures": status["failed"],
        "pushes": push_log,
        "step_time_us": {"median": float(np.median(tick_us)), "p99": float(np.percentile(tick_us, 99)),
                         "max": float(tick_us.max())},
        "wall_time_s": wall, "realtime_factor": dur / wall if wall > 0 else float("inf"),
    }
    if write_files and out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        from .viewer.playback import write_playback

        write_playback(out_dir / "playback.html", robot.model, robot.visual_model, Q, dt,
                       title=f"wbc {sc.name} {robot.name}")
        from .viewer.biped_plots import plot_biped

        stance = np.stack([swing_foot != 0, swing_foot != 1], axis=1)
        plot_biped(out_dir / "plots.png", t=T, com=log["com"], zmp=log["zmp"], zmp_ref=log["p_ref"],
                   dcm=log["xi"], dcm_ref=log["xi_ref"], foot_xy=foot_xy, stance=stance, sole=prof.sole,
                   foot_yaw=foot_yaw, base_vel=vel, base_vel_cmd=vel_cmd, torso_rp=torso_rp, margin=margin,
                   single=single, contact_forces=forces, foot_names=feet, tau=taus, tau_limit=robot.tau_limit,
                   tick_us=tick_us, title=f"wbc {sc.name} {robot.name}")
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
