"""Closed-loop runs: a scenario on a robot in MuJoCo, with playback, plots and a summary.

``simulate(...)`` is what ``wbc run`` calls. Control and simulation both run at 1 kHz; the robot
model, the controller and the plant are built once and reused every tick.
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
from .gaits.command import check_feasible
from .gaits.scheduler import make_gait
from .locomotion import LocomotionController, LocomotionGains
from .model.loader import load_robot
from .plants.mujoco_plant import MujocoPlant
from .scenario import Scenario


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.last = total, enabled and total > 0, -1

    def __call__(self, k: int) -> None:
        if not self.enabled:
            return
        pct = int(100 * (k + 1) / self.total)
        if pct != self.last:
            self.last = pct
            bar = "#" * (pct // 4) + "-" * (25 - pct // 4)
            sys.stderr.write(f"\r  simulating [{bar}] {pct:3d}%")
            if pct == 100:
                sys.stderr.write("\n")
            sys.stderr.flush()


def simulate(sc: Scenario, *, robot_name: str | None = None, duration: float | None = None,
             command: tuple[float, float, float] | None = None, out_dir: Path | None = None,
             seed: int = 0, live: bool = False, progress: bool = True, write_files: bool = True,
             dt: float = 1e-3) -> dict:
    robot_name = robot_name or sc.robot
    robot = load_robot(robot_name)
    if robot.profile is None or len(robot.profile.feet) != 4:
        raise ConfigError(f"stack {sc.name!r} needs a quadruped profile (4 feet); {robot_name!r} is not one")
    duration = sc.duration if duration is None else duration
    if not duration > 0:
        raise ConfigError(f"duration must be positive, got {duration}")
    cmd = command if command is not None else sc.command_for(robot.name)
    gains = LocomotionGains(**{k: v for k, v in sc.gains.items() if hasattr(LocomotionGains, k)})
    ctl = LocomotionController(robot, gait=sc.gait, period=sc.period, duty=sc.duty,
                               swing_height=sc.swing_height, mode=sc.mode, dt=dt, gains=gains)
    sched = ctl.scheduler.schedule
    check_feasible(cmd[0], cmd[1], cmd[2], sched, leg_length=ctl.leg_length,
                   hip_height=min(ctl.base_height, 0.95 * ctl.leg_length),
                   hip_offset=float(max(np.linalg.norm(o[:2]) for o in ctl.hip_offsets)))
    plant = MujocoPlant(robot, dt=dt)
    q0 = robot.standing_configuration()
    plant.reset(q0)
    rng = np.random.default_rng(seed)
    ctl.set_command(*cmd)
    viewer = None
    if live:
        from .viewer.playback import LiveViewer

        viewer = LiveViewer(robot.model, robot.visual_model)

    n = int(round(duration / dt))
    feet = list(robot.profile.feet)
    T = np.zeros(n)
    Q = np.zeros((n, robot.nq))
    base_vel = np.zeros((n, 3))
    base_vel_cmd = np.zeros((n, 3))
    rpy = np.zeros((n, 3))
    forces = np.zeros((n, 4, 3))
    sched_log = np.zeros((n, 4), dtype=bool)
    taus = np.zeros((n, robot.na))
    solve_us = np.zeros(n)
    failures = 0
    cone_violation = 0.0
    fell = False
    mu = robot.profile.friction
    pushes = [(float(p.get("start", 2.0)), float(p.get("every", 0.0)), np.asarray(p["velocity"], float))
              for p in sc.pushes]
    next_push = [p[0] for p in pushes]
    motion = sc.motion
    y_anchor = q0[:3].copy()
    bar = _Progress(n, progress)
    wall0 = time.perf_counter()
    k_end = n
    for k in range(n):
        t = k * dt
        for i, (start, every, dv) in enumerate(pushes):
            if next_push[i] is not None and t >= next_push[i]:
                plant.apply_base_impulse(dv * (1.0 if rng is None else 1.0))
                next_push[i] = next_push[i] + every if every > 0 else None
        q, v = plant.state()
        if motion is not None:
            w = 2 * math.pi * float(motion.get("frequency", 0.5))
            a = float(motion.get("amplitude", 0.03))
            if motion["kind"] == "sway":
                ax = {"x": 0, "y": 1, "z": 2}[motion.get("axis", "y")]
                ctl.reference.position[ax] = (y_anchor[ax] if ax < 2 else ctl.base_height) + a * math.sin(w * t)
        cf = plant.foot_in_contact()
        out = ctl.compute(t, q, v, [cf[f] for f in feet])
        if out.status == "failed":
            failures += 1
        plant.step(out.tau)
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        T[k] = t
        Q[k] = q
        vw = R @ v[:3]
        yaw = math.atan2(R[1, 0], R[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        base_vel[k] = (c * vw[0] + s * vw[1], -s * vw[0] + c * vw[1], (R @ v[3:6])[2])
        base_vel_cmd[k] = ctl.command.value
        rpy[k] = pin.rpy.matrixToRpy(R)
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
        bar(k)
        if q[2] < 0.5 * ctl.base_height or abs(rpy[k, 0]) > 1.2 or abs(rpy[k, 1]) > 1.2:
            fell = True
            k_end = k + 1
            break
    wall = time.perf_counter() - wall0
    sl = slice(0, k_end)
    T, Q, base_vel, base_vel_cmd, rpy = T[sl], Q[sl], base_vel[sl], base_vel_cmd[sl], rpy[sl]
    forces, sched_log, taus, solve_us = forces[sl], sched_log[sl], taus[sl], solve_us[sl]
    dur = float(T[-1] + dt)
    dist = float(np.linalg.norm(Q[-1, :2] - Q[0, :2]))
    settle = T > min(1.0, 0.2 * dur)
    mean_speed = base_vel[settle].mean(axis=0) if settle.any() else base_vel.mean(axis=0)
    summary = {
        "robot": robot.name, "stack": sc.name, "gait": sched.name, "mode": sc.mode,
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
                         "max": float(solve_us.max())},
        "wall_time_s": wall, "realtime_factor": dur / wall if wall > 0 else float("inf"),
    }
    if write_files and out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        from .viewer.playback import write_playback

        write_playback(out_dir / "playback.html", robot.model, robot.visual_model, Q, dt,
                       title=f"wbc {sc.name} {robot.name}")
        try:
            from .viewer.plots import plot_run

            plot_run(out_dir / "plots.png", t=T, base_vel=base_vel, base_vel_cmd=base_vel_cmd,
                     base_height=Q[:, 2], base_rpy=rpy, contact_forces=forces, contact_schedule=sched_log,
                     foot_names=feet, tau=taus, tau_limit=robot.tau_limit, solve_time_us=solve_us)
        except NotImplementedError:
            pass
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
