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
from .trajectories import minimum_jerk_ramp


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


def simulate(sc: Scenario, *, robot_name: str | None = None, duration: float | None = None,
             command: tuple[float, float, float] | None = None, out_dir: Path | None = None,
             seed: int = 0, live: bool = False, progress: bool = True, write_files: bool = True,
             dt: float = 1e-3) -> dict:
    robot_name = robot_name or sc.robot
    robot = load_robot(robot_name)
    if robot.profile is None or len(robot.profile.feet) != 4:
        raise ConfigError(f"stack {sc.name!r} needs a quadruped profile (4 feet); {robot_name!r} is not one")
    duration = sc.duration if duration is None else duration
    if not (math.isfinite(duration) and duration >= dt):
        raise ConfigError(f"duration must be at least one control step ({dt:g} s), got {duration}")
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

        try:
            viewer = LiveViewer(robot.model, robot.visual_model)
        except Exception as exc:  # noqa: BLE001 - the run goes on without it
            print(f"wbc: warning: live viewer unavailable ({type(exc).__name__}: {exc}); running without it",
                  file=sys.stderr, flush=True)

    n = int(round(duration / dt))
    feet = list(robot.profile.feet)
    T = np.zeros(n)
    Q = np.zeros((n, robot.nq))
    V = np.zeros((n, 6))  # base velocity (local frame, as pinocchio's v[:6])
    base_vel_cmd = np.zeros((n, 3))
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
    motion = _Motion(sc.motion, ctl, robot, q0) if sc.motion else None
    bar = _Progress(n, progress)
    wall0 = time.perf_counter()
    k_end = n
    try:
        for k in range(n):
            t = k * dt
            for i, (start, every, dv) in enumerate(pushes):
                if next_push[i] is not None and t >= next_push[i]:
                    plant.apply_base_impulse(dv * (1.0 if rng is None else 1.0))
                    next_push[i] = next_push[i] + every if every > 0 else None
            q, v = plant.state()
            if motion is not None:
                motion(t, q, v)
            cf = plant.foot_in_contact()
            out = ctl.compute(t, q, v, [cf[f] for f in feet])
            if out.status == "failed":
                failures += 1
            plant.step(out.tau)
            T[k] = t
            Q[k] = q
            V[k] = v[:6]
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
            bar(k)
            qx, qy, qz, qw = q[3], q[4], q[5], q[6]
            roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
            pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
            if q[2] < 0.5 * ctl.base_height or abs(roll) > 1.2 or abs(pitch) > 1.2:
                fell = True
                k_end = k + 1
                break
    finally:
        if viewer is not None:
            viewer.close()
            print("[wbc] live viewer closed (the run ended); playback.html replays it", flush=True)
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
                         "p99": float(np.percentile(solve_us, 99)),
                         "max": float(solve_us.max())},
        "wall_time_s": wall, "realtime_factor": dur / wall if wall > 0 else float("inf"),
    }
    if motion is not None:
        summary["motion"] = motion.summary(T, forces, rpy, Q)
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
