"""``simulate_system``: closed-loop runs of the non-legged systems (multirotors, aerial manipulators,
the mobile manipulator) with the same outputs as ``wbc.run.simulate``: ``playback.html``,
``plots.png`` and ``summary.json`` in ``out_dir``.

Scenario dict (a parsed ``tasks/*.toml``; only keys ``wbc.scenario`` already accepts are used, the
system settings live in ``[gains]``)::

    name = "step_xyz"; robot = "hector"; duration = 12.0
    [gains]
    controller = "qp"            # "qp" (whole-body ActuatedInverseDynamics) or "cascaded" (docs/theory.md §11.1)
    start = [0.0, 0.0, 1.0]      # initial / hover position (z-up world) [m]
    waypoints = [[0.5, 1.0, 0.0, 1.0, 0.0], ...]   # [t, x, y, z, yaw_deg] steps (hold after t)
    # profile gain overrides (pos_kp, att_wn, ...) may also go here

Dispatch: a robot whose profile has ``[actuation] type = "multirotor"`` (robots/hector.toml,
iris.toml, borinot.toml), a robot name ``mobile_ur5`` / ``mobile_3link``, or the fixed-wing
aircraft ``aerosonde`` (:mod:`wbc.systems.fixed_wing`; no robot profile, the airframe is
``Aircraft()``).

Fixed wing (``tasks/fly_bank.toml``)::

    name = "fly_bank"; robot = "aerosonde"; duration = 60.0
    [gains]
    system = "fixed_wing"        # optional, checked against the robot
    airspeed = 25.0              # V_c [m/s]
    bank_deg = 30.0              # commanded wind-axis bank phi of the steady turn [deg]
    altitude = 100.0             # h_c [m] (start altitude too)
    roll_in = 2.0                # straight and level until then [s], then the turn command
    fit_after = 30.0             # the steady window for the radius / rate fit starts here [s]
                                 # (default: halfway between roll_in and the end)
    # TurnAutopilot gains (k_phi, k_p, k_theta, k_q, k_h, k_hd, k_V, k_Vi, k_beta, k_r) may go here

The aircraft starts trimmed straight and level (``trim_level``), the :class:`TurnAutopilot` holds
altitude and airspeed and rolls into the coordinated turn at ``roll_in``; the summary compares
the measured turn radius (least-squares circle fit of the ground track) and turn rate (slope of
the track angle) with the closed form ``R = V^2 / (g tan phi)``, ``chi_dot = g tan(phi) / V``
(docs/theory.md §11.2).  The playback draws a box airframe (fuselage, wing, tail) on a Pinocchio free
flyer, world z up: ``(x, y, z) = (N, -E, h)``, body ``(x, y, z) = (forward, left, up)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validate import scalar, vector
from ..closed_loop import check_duration, resolve_robot, step_time_summary
from ..errors import ConfigError
from ..progress import Progress
from ..viewer.output import write_run
from ..viewer.plots import plot_tracking

__all__ = ["simulate_system", "is_system_robot"]

_GAIN_KEYS_RUNNER = {"controller", "start", "waypoints", "system", "target", "circle_radius", "circle_speed"}


FIXED_WING_ROBOTS = ("aerosonde",)
#: the control step (s) of each system's loop: the multirotor's MuJoCo tick, the mobile
#: manipulator's kinematic step and the fixed wing's RK4 step (a duration is at least one of them)
SYSTEM_DT = {"multirotor": 1e-3, "mobile_manipulator": 0.01, "fixed_wing": 0.01}
_MOBILE_KEYS = {"system", "target", "circle_radius", "circle_speed"}
_FW_KEYS = {"system", "airspeed", "bank_deg", "altitude", "roll_in", "fit_after"}
_FW_AUTOPILOT_KEYS = {"k_phi", "k_p", "k_theta", "k_q", "k_h", "k_hd", "k_V", "k_Vi", "k_beta", "k_r"}


def is_system_robot(robot_name: str) -> bool:
    """True for robots that ``simulate_system`` runs (multirotor profiles, mobile manipulators,
    the fixed-wing ``aerosonde``)."""
    if robot_name.startswith("mobile_") or robot_name in FIXED_WING_ROBOTS:
        return True
    from ..profiles import find_profile, load_profile

    path = Path(robot_name)
    p = load_profile(path) if path.suffix == ".toml" and path.is_file() else find_profile(robot_name)
    return bool(p is not None and p.actuation.get("type") == "multirotor")


def _setpoint_fn(start, waypoints):
    start = vector(start, 3, "[gains] start ([x, y, z], m)", error=ConfigError)
    if not isinstance(waypoints, (list, tuple)):
        raise ConfigError(f"[gains] waypoints must be a list of [t, x, y, z, yaw_deg], got {waypoints!r}")
    wps = [vector(w, 5, f"[gains] waypoint {i} ([t, x, y, z, yaw_deg])", error=ConfigError).tolist()
           for i, w in enumerate(waypoints)]
    wps.sort(key=lambda w: w[0])

    def sp(t):
        p, yaw = start.copy(), 0.0
        for w in wps:
            if t >= w[0]:
                p, yaw = np.array(w[1:4]), np.radians(w[4])
        return p, yaw
    return sp, wps


def simulate_system(scenario: dict, robot_name: str | None = None, duration: float | None = None,
                    out_dir: Path | str | None = None, progress: bool = True) -> dict:
    """Run a system scenario: a multirotor through the closed loop of :mod:`wbc.closed_loop`
    (:func:`wbc.systems.aerial.fly`), the kinematic mobile manipulator, the fixed wing's rigid-body
    integrator (see the module docstring).

    Args:
        scenario: the stack as a dict (parsed TOML; the system settings in ``[gains]``).
        robot_name: default ``scenario["robot"]``.
        duration: simulated seconds (default ``scenario["duration"]``), from the system's control
            step (:data:`SYSTEM_DT`) to ``MAX_DURATION_S``.
        out_dir: where playback.html, plots.png and summary.json go (None: nowhere).
        progress: the progress on stderr.

    Returns:
        The summary.

    Raises:
        ConfigError: no robot, a robot that is no system, a bad duration, an unknown ``[gains]`` key
            or a value of the wrong type or range (naming the key)."""
    if not isinstance(scenario, dict):
        raise ConfigError("simulate_system needs the scenario as a dict (parsed TOML)")
    robot_name = robot_name or scenario.get("robot")
    if not robot_name:
        raise ConfigError("no robot: give robot_name or a 'robot' key in the scenario")
    duration = scenario.get("duration", 5.0) if duration is None else duration
    gains = dict(scenario.get("gains", {}))
    return _dispatch(scenario, str(robot_name), duration, out_dir, gains, progress)


def _system(scenario: dict, robot_name: str, gains: dict) -> str:
    """Which system ``robot_name`` is (a key of :data:`SYSTEM_DT`); ConfigError where the stack's
    ``system`` says otherwise."""
    system = gains.get("system")
    if robot_name in FIXED_WING_ROBOTS or system == "fixed_wing":
        if robot_name not in FIXED_WING_ROBOTS:
            raise ConfigError(f"stack {scenario.get('name', '')!r} is a fixed-wing scenario (system = "
                              f"\"fixed_wing\"); robot {robot_name!r} is not an aircraft "
                              f"(known: {', '.join(FIXED_WING_ROBOTS)})")
        if system not in (None, "fixed_wing"):
            raise ConfigError(f"robot {robot_name!r} is a fixed-wing aircraft, but the stack says "
                              f"system = {system!r}")
        return "fixed_wing"
    if robot_name.startswith("mobile_"):
        if system not in (None, "mobile_manipulator"):
            raise ConfigError(f"robot {robot_name!r} is a mobile manipulator, but the stack says system = {system!r}")
        return "mobile_manipulator"
    return "multirotor"


def _dispatch(scenario: dict, robot_name: str, duration, out_dir, gains: dict, progress: bool) -> dict:
    """The system's simulation of ``robot_name`` (a multirotor in the closed loop of
    :mod:`wbc.closed_loop`; the kinematic mobile manipulator and the fixed wing's rigid-body
    integrator), ``duration`` checked against its control step (:data:`SYSTEM_DT`)."""
    kind = _system(scenario, robot_name, gains)
    duration = check_duration(duration, SYSTEM_DT[kind])
    run = {"fixed_wing": _fixed_wing, "mobile_manipulator": _mobile, "multirotor": _aerial}[kind]
    return run(scenario, robot_name, duration, out_dir, gains, progress)


def _timing(step_us, wall: float, simulated: float) -> dict:
    """The summary's timing keys as :func:`wbc.run.simulate` writes them (``TIMING_KEYS``): the
    tick's wall time (us, :func:`wbc.closed_loop.step_time_summary`), the run's wall time (s) and
    the real-time factor ``simulated / wall``."""
    return {"step_time_us": step_time_summary(np.asarray(step_us, dtype=float)), "wall_time_s": wall,
            "realtime_factor": simulated / wall if wall > 0 else float("inf")}


def _write(out_dir, robot, Q, dt, title, t, ref, meas, labels, units, summary):
    if out_dir is None:
        return
    write_run(out_dir, summary, model=robot.model, visual_model=robot.visual_model, qs=Q, dt=dt, title=title,
              plot=lambda path: plot_tracking(path, t, ref, meas, labels, title=title, units=units))


def _aerial(sc, robot_name, duration, out_dir, gains, progress: bool):
    from .aerial import CascadedFlightController, FlightGains, WholeBodyFlightController, fly, step_metrics

    robot = resolve_robot(robot_name)
    if robot.profile is None or robot.profile.actuation.get("type") != "multirotor":
        raise ConfigError(f"robot {robot_name!r} has no [actuation] type = \"multirotor\" in its profile")
    kind = str(gains.get("controller", "qp"))
    bad = [k for k in gains if k not in _GAIN_KEYS_RUNNER and k not in FlightGains.__dataclass_fields__]
    if bad:
        raise ConfigError(f"unknown [gains] keys {bad} for a multirotor stack; "
                          f"known: {sorted(_GAIN_KEYS_RUNNER | set(FlightGains.__dataclass_fields__))}")
    over = {k: scalar(v, f"[gains] {k}", error=ConfigError) for k, v in gains.items() if k not in _GAIN_KEYS_RUNNER}
    fg = FlightGains.from_profile(robot, **over)
    if kind == "qp":
        ctl = WholeBodyFlightController(robot, gains=fg)
    elif kind == "cascaded":
        ctl = CascadedFlightController(robot, gains=fg)
    else:
        raise ConfigError(f"controller must be 'qp' or 'cascaded', got {kind!r}")
    start = gains.get("start", [0.0, 0.0, 1.0])
    sp, wps = _setpoint_fn(start, gains.get("waypoints", []))
    dt = SYSTEM_DT["multirotor"]
    wall0 = time.perf_counter()
    L = fly(robot, ctl, sp, duration, dt=dt, progress=progress)
    wall = time.perf_counter() - wall0
    t = L["t"]
    meas = np.column_stack([L["p"], L["rpy"][:, 2]])
    ref = np.column_stack([L["p_des"], np.unwrap(L["yaw_des"])])
    steps = []
    prev = np.concatenate([np.asarray(start, float), [0.0]])
    for w in wps:
        if w[0] > t[-1]:
            break  # the run ended before this step (and the later ones: wps is sorted by time)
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
        **_timing(L["step_us"], wall, len(L["step_us"]) * dt),
    }
    _write(out_dir, robot, L["q"], dt, f"wbc {sc.get('name', '')} {robot.name} ({kind})", t, ref, meas,
           ["x [m]", "y [m]", "z [m]", "yaw [rad]"], "", summary)
    return summary


def _mobile(sc, robot_name, duration, out_dir, gains, progress: bool):
    """The kinematic mobile manipulator (:meth:`MobileManipulatorIK.run`: ``q <- q (+) qdot dt``, no
    MuJoCo plant): reach ``[gains] target`` (m), or the base on a circle of ``circle_radius`` (m) at
    ``circle_speed`` (m/s). Its tick time is the whole kinematic tick (the solve, the logs, the
    integration)."""
    from ..stack import Stack
    from ..tasks import FramePositionTask, PostureTask
    from .mobile_manipulator import MobileManipulatorIK, build_mobile_manipulator
    from .wheeled import circle_reference

    bad = sorted(k for k in gains if k not in _MOBILE_KEYS)
    if bad:
        raise ConfigError(f"unknown [gains] keys {bad} for a mobile manipulator stack; known: {sorted(_MOBILE_KEYS)}")
    arm = robot_name.split("_", 1)[1]
    robot = build_mobile_manipulator(arm)
    dt = SYSTEM_DT["mobile_manipulator"]
    robot.update(robot.q0, np.zeros(robot.nv))
    post = PostureTask(robot, joints=robot.joint_names[3:], gain=1.0)
    move = None
    if "target" in gains:
        tgt = vector(gains["target"], 3, "[gains] target ([x, y, z], m)", error=ConfigError)
        ee = FramePositionTask(robot.ee_frame, robot, gain=2.0, target=tgt)
        mm = MobileManipulatorIK(robot, Stack([[ee], [post]]))
    else:
        R = scalar(gains.get("circle_radius", 1.0), "[gains] circle_radius (m)", positive=True, error=ConfigError)
        V = scalar(gains.get("circle_speed", 0.5), "[gains] circle_speed (m/s)", error=ConfigError)
        mm = MobileManipulatorIK(robot, Stack([[post]]))

        def move(t, s):
            s.set_base_reference(*circle_reference(t, R, V))
    n = int(round(duration / dt))
    stamps = []  # wall clock at each tick's start, and at the end
    with Progress(n, progress) as bar:
        def on_step(t, s):
            stamps.append(time.perf_counter())
            if move is not None:
                move(t, s)
            bar.update()
        L = mm.run(robot.q0, duration, dt, on_step=on_step)
        stamps.append(time.perf_counter())
    if "target" in gains:
        ref, meas, labels = np.tile(tgt, (len(L["t"]), 1)), L["ee"], ["ee x [m]", "ee y [m]", "ee z [m]"]
        extra = {"final_ee_error_m": float(np.linalg.norm(L["ee"][-1] - tgt))}
    else:
        ref = np.array([circle_reference(t, R, V)[0][:2] for t in L["t"]])
        meas, labels = L["q"][:, :2], ["base x [m]", "base y [m]"]
        extra = {"final_base_error_m": float(np.linalg.norm(meas[-1] - ref[-1]))}
    summary = {"robot": robot.name, "stack": sc.get("name", ""), "system": "mobile_manipulator",
               "duration_s": duration, "control_dt": dt,
               "max_lateral_velocity_m_s": float(np.abs(L["lateral"]).max()), **extra,
               **_timing(1e6 * np.diff(stamps), stamps[-1] - stamps[0], n * dt)}
    _write(out_dir, robot, L["q"], dt, f"wbc {sc.get('name', '')} {robot.name}", L["t"], ref, meas, labels, "",
           summary)
    return summary


# --------------------------------------------------------------------------
# fixed wing
# --------------------------------------------------------------------------
_NED_TO_ZUP = np.diag([1.0, -1.0, -1.0])   # NED -> (N, -E, up); FRD -> (forward, left, up)


def aircraft_model(ac=None):
    """A Pinocchio free flyer with the aircraft's mass and inertia (``I_xz = 0``) and a box-shaped
    visual airframe (fuselage, wing, horizontal and vertical tail) for ``write_playback``.
    Returns ``(model, visual_model)``; body axes forward, left, up."""
    import pinocchio as pin

    try:
        import coal as fcl
    except ImportError:  # pragma: no cover - older pinocchio
        import hppfcl as fcl
    from .fixed_wing import Aircraft

    ac = ac or Aircraft()
    model = pin.Model()
    model.name = "aerosonde"
    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(jid, pin.Inertia(ac.mass, np.zeros(3), np.diag([ac.Ixx, ac.Iyy, ac.Izz])),
                            pin.SE3.Identity())
    model.addFrame(pin.Frame("base_link", jid, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    model.gravity.linear = np.array([0.0, 0.0, -ac.g])
    L = 2.0                               # fuselage length [m] (drawing only)
    parts = [  # name, half-size box dims (full lengths), centre, rgba
        ("fuselage", (L, 0.16, 0.16), (0.0, 0.0, 0.0), (0.85, 0.85, 0.9, 1.0)),
        ("wing", (ac.c * 1.3, ac.b, 0.03), (0.15, 0.0, 0.05), (0.2, 0.45, 0.85, 1.0)),
        ("htail", (0.25, 0.9, 0.02), (-0.85, 0.0, 0.02), (0.2, 0.45, 0.85, 1.0)),
        ("vtail", (0.3, 0.02, 0.35), (-0.85, 0.0, 0.2), (0.85, 0.2, 0.2, 1.0)),
        ("nose", (0.12, 0.3, 0.02), (L / 2, 0.0, 0.0), (0.1, 0.1, 0.1, 1.0)),   # propeller
    ]
    vm = pin.GeometryModel()
    for name, dims, pos, rgba in parts:
        go = pin.GeometryObject(name, jid, pin.SE3(np.eye(3), np.array(pos, float)), fcl.Box(*dims))
        go.meshColor = np.array(rgba)
        vm.addGeometryObject(go)
    return model, vm


def _aircraft_q(x) -> np.ndarray:
    """12-state rows -> free-flyer configurations (z-up world, FLU body)."""
    import pinocchio as pin

    from .multirotor import rot_zyx

    x = np.atleast_2d(x)
    Q = np.empty((len(x), 7))
    for k, xk in enumerate(x):
        R = _NED_TO_ZUP @ rot_zyx(*xk[6:9]) @ _NED_TO_ZUP
        Q[k, :3] = _NED_TO_ZUP @ xk[9:12]
        Q[k, 3:] = pin.Quaternion(R).coeffs()
    return Q


@dataclass(frozen=True)
class _TurnSettings:
    """A fixed-wing stack's ``[gains]``: airspeed ``V`` (m/s), ``bank`` (rad), altitude ``h_c`` (m),
    ``roll_in`` and ``fit_after`` (s), and the :class:`TurnAutopilot` gains."""

    V: float
    bank: float
    h_c: float
    roll_in: float
    fit_after: float
    autopilot: dict


def _turn_settings(gains: dict, duration: float) -> _TurnSettings:
    """The fixed-wing settings of ``gains`` (ConfigError naming the key on a bad one)."""
    bad = [k for k in gains if k not in _FW_KEYS | _FW_AUTOPILOT_KEYS]
    if bad:
        raise ConfigError(f"unknown [gains] keys {bad} for a fixed-wing stack; "
                          f"known: {sorted(_FW_KEYS | _FW_AUTOPILOT_KEYS)}")

    def num(key, default):
        return scalar(gains.get(key, default), f"[gains] {key}", error=ConfigError)

    V = num("airspeed", 25.0)
    bank = np.radians(num("bank_deg", 30.0))
    h_c = num("altitude", 100.0)
    roll_in = num("roll_in", 2.0)
    fit_after = num("fit_after", roll_in + 0.5 * (duration - roll_in))
    if not 0 < abs(bank) < np.radians(80):
        raise ConfigError(f"bank_deg must be nonzero and below 80 deg in magnitude, got {np.degrees(bank):g}")
    if not 0 <= roll_in < duration:
        raise ConfigError(f"roll_in = {roll_in:g} s must lie in [0, duration = {duration:g} s)")
    if not roll_in <= fit_after < duration:
        raise ConfigError(f"fit_after = {fit_after:g} s must lie in [roll_in, duration = {duration:g} s)")
    return _TurnSettings(V, bank, h_c, roll_in, fit_after, {k: num(k, 0.0) for k in gains if k in _FW_AUTOPILOT_KEYS})


def _fly_turn(ac, st: _TurnSettings, duration: float, dt: float, progress: bool):
    """Trim straight and level, fly ``duration`` s with RK4 steps of ``dt``, the turn commanded from
    ``roll_in``. Returns ``(X (n+1, 12), bank_cmd (n+1,), step_us (n,), trim_turning, wall_s)``."""
    from .fixed_wing import TrimError, TurnAutopilot, rk4_step, trim_level

    try:
        x = trim_level(st.V, ac).state.copy()
        ap = TurnAutopilot(ac, V_c=st.V, bank_c=0.0, h_c=st.h_c, **st.autopilot)
        trim_straight = ap.trim
        ap.set_turn(st.V, st.bank, st.h_c)       # checks the turn trims before flying
        trim_turning = ap.trim
        ap.trim = trim_straight
    except TrimError as e:
        raise ConfigError(f"cannot trim the aircraft at V = {st.V:g} m/s, bank {np.degrees(st.bank):g} deg: "
                          f"{e}") from None
    x[11] = -st.h_c
    n = int(round(duration / dt))
    X = np.empty((n + 1, 12))
    X[0] = x
    bank_cmd = np.zeros(n + 1)
    step_us = np.empty(n)
    wall0 = time.perf_counter()
    turning = False
    with Progress(n, progress) as bar:
        for k in range(n):
            t = k * dt
            if not turning and t >= st.roll_in - 1e-12:
                ap.trim = trim_turning
                ap.bank_c = st.bank
                turning = True
            bank_cmd[k] = ap.trim.phi
            c0 = time.perf_counter()
            u = ap(t, X[k])
            step_us[k] = (time.perf_counter() - c0) * 1e6
            X[k + 1] = rk4_step(X[k], u, dt, ac=ac)
            if not np.all(np.isfinite(X[k + 1])):
                raise ConfigError(f"fixed-wing simulation diverged at t = {t:.2f} s")
            bar.update()
    bank_cmd[n] = ap.trim.phi
    return X, bank_cmd, step_us, trim_turning, time.perf_counter() - wall0


def _fixed_wing(sc, robot_name, duration, out_dir, gains, progress: bool):
    from .fixed_wing import Aircraft, air_data, fit_circle, turn_radius, turn_rate
    from .multirotor import rot_zyx

    st = _turn_settings(gains, duration)
    ac = Aircraft()
    V, bank, h_c = st.V, st.bank, st.h_c
    dt = SYSTEM_DT["fixed_wing"]
    X, bank_cmd, step_us, trim_turning, wall = _fly_turn(ac, st, duration, dt, progress)
    t = np.arange(len(X)) * dt
    air = np.array([air_data(xk)[:3] for xk in X])      # V, alpha, beta
    h = -X[:, 11]
    vel = np.array([rot_zyx(*xk[6:9]) @ xk[0:3] for xk in X])
    chi = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    sel = t >= st.fit_after
    center, R = fit_circle(X[sel][:, 9:11])
    rate = float(np.polyfit(t[sel], chi[sel], 1)[0])
    R_cf, rate_cf = turn_radius(V, abs(bank), ac.g), turn_rate(V, abs(bank), ac.g)
    summary = {
        "robot": robot_name, "stack": sc.get("name", ""), "system": "fixed_wing", "controller": "TurnAutopilot",
        "duration_s": float(duration), "control_dt": dt,
        "airspeed_cmd_m_s": V, "bank_cmd_deg": float(np.degrees(bank)), "altitude_cmd_m": h_c,
        "roll_in_s": st.roll_in, "fit_window_s": [float(st.fit_after), float(duration)],
        "trim": {"alpha_deg": float(np.degrees(trim_turning.alpha)), "phi_deg": float(np.degrees(trim_turning.phi)),
                 "theta_deg": float(np.degrees(trim_turning.theta)),
                 "controls": [float(c) for c in trim_turning.controls],
                 "lift_over_weight": float(trim_turning.lift / ac.weight)},
        "turn_radius_m": float(R), "turn_radius_closed_form_m": R_cf,
        "turn_radius_rel_error": float(R / R_cf - 1.0),
        "turn_rate_deg_s": float(np.degrees(abs(rate))), "turn_rate_closed_form_deg_s": float(np.degrees(rate_cf)),
        "turn_rate_rel_error": float(abs(rate) / rate_cf - 1.0),
        "turn_center_NE_m": [float(center[0]), float(center[1])],
        "max_altitude_error_m": float(np.abs(h[sel] - h_c).max()),
        "max_airspeed_error_m_s": float(np.abs(air[sel, 0] - V).max()),
        "max_sideslip_deg": float(np.degrees(np.abs(air[sel, 2]).max())),
        "bank_deg_steady": float(np.degrees(np.mean(X[sel, 6]))),
        "max_bank_deg": float(np.degrees(np.abs(X[:, 6]).max())),
        "min_altitude_m": float(h.min()),
        **_timing(step_us, wall, len(step_us) * dt),
    }
    if out_dir is not None:
        model, vm = aircraft_model(ac)
        title = f"wbc {sc.get('name', '')} {robot_name}: {np.degrees(bank):g} deg bank at {V:g} m/s"
        stride = 5   # 20 Hz samples for the playback (it resamples to 30 fps anyway)
        ref = np.column_stack([np.full_like(t, h_c), np.full_like(t, V), np.degrees(bank_cmd)])
        meas = np.column_stack([h, air[:, 0], np.degrees(X[:, 6])])
        write_run(out_dir, summary, model=model, visual_model=vm, qs=_aircraft_q(X[::stride]), dt=dt * stride,
                  title=title, follow_frame="base_link", grid_spacing=10.0, camera_offset=(-7.0, -5.0, 2.5),
                  plot=lambda path: plot_tracking(path, t, ref, meas,
                                                  ["altitude h [m]", "airspeed V [m/s]", "bank phi [deg]"],
                                                  title=title + f"; R = {R:.1f} m (closed form {R_cf:.1f} m)"))
    return summary
