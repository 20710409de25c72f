"""``simulate_system``: closed-loop runs of the non-legged systems (multirotors, aerial manipulators,
the mobile manipulator) with the same outputs as ``wbc.run.simulate``: ``playback.html``,
``plots.png`` and ``summary.json`` in ``out_dir``.

Scenario dict (a parsed ``tasks/*.toml``; only keys ``wbc.scenario`` already accepts are used, the
system settings live in ``[gains]``)::

    name = "step_xyz"; robot = "hector"; duration = 12.0
    [gains]
    controller = "qp"            # "qp" (whole-body ActuatedInverseDynamics) or "cascaded" (seed §6)
    start = [0.0, 0.0, 1.0]      # initial / hover position (z-up world) [m]
    waypoints = [[0.5, 1.0, 0.0, 1.0, 0.0], ...]   # [t, x, y, z, yaw_deg] steps (hold after t)
    # profile gain overrides (pos_kp, att_wn, ...) may also go here

Dispatch: a robot whose profile has ``[actuation] type = "multirotor"`` (robots/hector.toml,
iris.toml, borinot.toml), or a robot name ``mobile_ur5`` / ``mobile_3link``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError

__all__ = ["simulate_system", "is_system_robot"]

_GAIN_KEYS_RUNNER = {"controller", "start", "waypoints", "system", "target", "circle_radius", "circle_speed"}


def is_system_robot(robot_name: str) -> bool:
    """True for robots that ``simulate_system`` runs (multirotor profiles, mobile manipulators)."""
    if robot_name.startswith("mobile_"):
        return True
    from ..profiles import find_profile

    p = find_profile(robot_name)
    return bool(p is not None and p.actuation.get("type") == "multirotor")


def _bar(enabled):
    if callable(enabled):
        return enabled
    last = [-1]

    def f(frac):
        if not enabled:
            return
        pct = int(100 * frac)
        if pct != last[0]:
            last[0] = pct
            sys.stderr.write(f"\r  simulating [{'#' * (pct // 4)}{'-' * (25 - pct // 4)}] {pct:3d}%")
            if pct >= 100:
                sys.stderr.write("\n")
            sys.stderr.flush()
    return f


def _setpoint_fn(start, waypoints):
    start = np.asarray(start, float)
    wps = []
    for w in waypoints:
        w = [float(x) for x in w]
        if len(w) != 5:
            raise ConfigError(f"waypoint {w}: expected [t, x, y, z, yaw_deg]")
        wps.append(w)
    wps.sort(key=lambda w: w[0])

    def sp(t):
        p, yaw = start.copy(), 0.0
        for w in wps:
            if t >= w[0]:
                p, yaw = np.array(w[1:4]), np.radians(w[4])
        return p, yaw
    return sp, wps


def simulate_system(scenario: dict, robot_name: str | None = None, duration: float | None = None,
                    out_dir: Path | str | None = None, progress=True) -> dict:
    """Run ``scenario`` (a dict as parsed from TOML) on ``robot_name`` (default ``scenario["robot"]``)
    for ``duration`` s (default ``scenario["duration"]``); write playback.html, plots.png and
    summary.json into ``out_dir`` (if given); return the summary."""
    if not isinstance(scenario, dict):
        raise ConfigError("simulate_system needs the scenario as a dict (parsed TOML)")
    robot_name = robot_name or scenario.get("robot")
    if not robot_name:
        raise ConfigError("no robot: give robot_name or a 'robot' key in the scenario")
    duration = float(scenario.get("duration", 5.0) if duration is None else duration)
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration must be positive, got {duration}")
    gains = dict(scenario.get("gains", {}))
    bar = _bar(progress)
    if str(robot_name).startswith("mobile_"):
        return _mobile(scenario, robot_name, duration, out_dir, gains, bar)
    return _aerial(scenario, robot_name, duration, out_dir, gains, bar)


def _write(out_dir, robot, Q, dt, title, t, ref, meas, labels, units, summary):
    if out_dir is None:
        return
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from ..viewer.playback import write_playback
    from ..viewer.plots import plot_tracking

    write_playback(out / "playback.html", robot.model, robot.visual_model, Q, dt, title=title)
    plot_tracking(out / "plots.png", t, ref, meas, labels, title=title, units=units)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))


def _aerial(sc, robot_name, duration, out_dir, gains, bar):
    from ..model.loader import load_robot
    from .aerial import CascadedFlightController, FlightGains, WholeBodyFlightController, fly, step_metrics

    robot = load_robot(robot_name)
    if robot.profile is None or robot.profile.actuation.get("type") != "multirotor":
        raise ConfigError(f"robot {robot_name!r} has no [actuation] type = \"multirotor\" in its profile")
    kind = str(gains.get("controller", "qp"))
    over = {k: float(v) for k, v in gains.items() if k not in _GAIN_KEYS_RUNNER}
    bad = [k for k in over if k not in FlightGains.__dataclass_fields__]
    if bad:
        raise ConfigError(f"unknown [gains] keys {bad} for a multirotor stack; "
                          f"known: {sorted(_GAIN_KEYS_RUNNER | set(FlightGains.__dataclass_fields__))}")
    fg = FlightGains.from_profile(robot, **over)
    if kind == "qp":
        ctl = WholeBodyFlightController(robot, gains=fg)
    elif kind == "cascaded":
        ctl = CascadedFlightController(robot, gains=fg)
    else:
        raise ConfigError(f"controller must be 'qp' or 'cascaded', got {kind!r}")
    start = gains.get("start", [0.0, 0.0, 1.0])
    if len(start) != 3:
        raise ConfigError(f"start must be [x, y, z], got {start}")
    sp, wps = _setpoint_fn(start, gains.get("waypoints", []))
    dt = 1e-3
    wall0 = time.perf_counter()
    n = int(round(duration / dt))

    def sp_bar(t, _n=n):
        k = int(round(t / dt))
        if k % 50 == 0 or k == _n - 1:
            bar((k + 1) / _n)
        return sp(t)
    L = fly(robot, ctl, sp_bar, duration, dt=dt)
    bar(1.0)
    wall = time.perf_counter() - wall0
    t = L["t"]
    meas = np.column_stack([L["p"], L["rpy"][:, 2]])
    ref = np.column_stack([L["p_des"], np.unwrap(L["yaw_des"])])
    steps = []
    prev = np.concatenate([np.asarray(start, float), [0.0]])
    for w in wps:
        tgt = np.array([w[1], w[2], w[3], np.radians(w[4])])
        nxt = [x[0] for x in wps if x[0] > w[0]]
        t_end = nxt[0] if nxt else t[-1] + dt
        sel = t < t_end
        for ax, lab in enumerate(("x", "y", "z", "yaw")):
            if abs(tgt[ax] - prev[ax]) > 1e-9:
                m = step_metrics(t[sel], meas[sel, ax], prev[ax], tgt[ax], w[0])
                steps.append({"axis": lab, "t": w[0], "from": float(prev[ax]), "to": float(tgt[ax]), **m})
        prev = tgt
    err = np.linalg.norm(meas[:, :3] - ref[:, :3], axis=1)
    summary = {
        "robot": robot.name, "stack": sc.get("name", ""), "system": "multirotor", "controller": kind,
        "duration_s": float(t[-1] + dt), "control_dt": dt, "steps": steps,
        "final_position_error_m": float(err[-1]), "max_position_error_m": float(err.max()),
        "max_tilt_deg": float(np.degrees(np.abs(L["rpy"][:, :2]).max())),
        "thrust_clips": int(L["thrust_clips"]),
        "max_w_over_wmax": float(np.sqrt(np.max(L["w2"])) / ctl.th.w_max),
        "step_time_us": {"median": float(np.median(L["step_us"])), "p90": float(np.percentile(L["step_us"], 90)),
                         "max": float(np.max(L["step_us"]))},
        "wall_time_s": wall, "realtime_factor": float(t[-1] / wall) if wall > 0 else float("inf"),
    }
    _write(out_dir, robot, L["q"], dt, f"wbc {sc.get('name', '')} {robot.name} ({kind})", t, ref, meas,
           ["x [m]", "y [m]", "z [m]", "yaw [rad]"], "", summary)
    return summary


def _mobile(sc, robot_name, duration, out_dir, gains, bar):
    from ..stack import Stack
    from ..tasks import FramePositionTask, PostureTask
    from .mobile_manipulator import MobileManipulatorIK, build_mobile_manipulator
    from .wheeled import circle_reference

    arm = robot_name.split("_", 1)[1]
    robot = build_mobile_manipulator(arm)
    dt = 0.01
    robot.update(robot.q0, np.zeros(robot.nv))
    post = PostureTask(robot, joints=robot.joint_names[3:], gain=1.0)
    wall0 = time.perf_counter()
    if "target" in gains:
        tgt = np.asarray(gains["target"], float)
        if tgt.shape != (3,):
            raise ConfigError(f"target must be [x, y, z], got {gains['target']}")
        ee = FramePositionTask(robot.ee_frame, robot, gain=2.0, target=tgt)
        mm = MobileManipulatorIK(robot, Stack([[ee], [post]]))
        L = mm.run(robot.q0, duration, dt, on_step=lambda t, s: bar(t / duration))
        ref, meas, labels = np.tile(tgt, (len(L["t"]), 1)), L["ee"], ["ee x [m]", "ee y [m]", "ee z [m]"]
        extra = {"final_ee_error_m": float(np.linalg.norm(L["ee"][-1] - tgt))}
    else:
        R, V = float(gains.get("circle_radius", 1.0)), float(gains.get("circle_speed", 0.5))
        mm = MobileManipulatorIK(robot, Stack([[post]]))

        def on_step(t, s):
            bar(t / duration)
            s.set_base_reference(*circle_reference(t, R, V))
        L = mm.run(robot.q0, duration, dt, on_step=on_step)
        ref = np.array([circle_reference(t, R, V)[0][:2] for t in L["t"]])
        meas, labels = L["q"][:, :2], ["base x [m]", "base y [m]"]
        extra = {"final_base_error_m": float(np.linalg.norm(meas[-1] - ref[-1]))}
    bar(1.0)
    summary = {"robot": robot.name, "stack": sc.get("name", ""), "system": "mobile_manipulator",
               "duration_s": duration, "control_dt": dt,
               "max_lateral_velocity_m_s": float(np.abs(L["lateral"]).max()), **extra,
               "wall_time_s": time.perf_counter() - wall0}
    _write(out_dir, robot, L["q"], dt, f"wbc {sc.get('name', '')} {robot.name}", L["t"], ref, meas, labels, "",
           summary)
    return summary
