"""Quadruped runs: a locomotion scenario on a four-footed robot in MuJoCo, with playback, plots and a summary.

:func:`simulate` runs the scenario through the one closed loop (:func:`wbc.closed_loop.run_loop`:
pushes, sensor noise, latency, plant perturbations, recording, progress, viewer); this module
supplies the quadruped's part: the :class:`LocomotionController` after the scenario's base motion
(:class:`_Motion`), the recorded base velocity, contact forces and schedule, and the summary.
Control and simulation both at 1 kHz; the robot model, the controller and the plant are built
once and reused every tick. (``wbc run`` sends a stack here through :mod:`wbc.dispatch`.)

The summary (also ``summary.json``): ``fell`` (base below half its standing height, or roll or
pitch beyond 1.2 rad), ``mean_speed`` (heading frame, after the first second or 20 % of the run)
and ``commanded_speed``, ``base_height``, ``solver_failures`` (ticks with status "failed"),
``status_counts``, ``message`` (the last non-empty controller message on a status other than
"solved") and ``unexplained_statuses`` (ticks with such a status and an empty message),
``max_tau_over_limit``, ``max_friction_cone_violation_N``, ``seed``, ``pushes`` (those applied),
``perturbations`` (the non-default fields), ``terrain`` (a scenario's ``[[terrain]]`` features, where it
has some: then the fall test's base height is over the ground under the base and the friction cone
is each contact's, about its own normal), and the wall-clock fields :data:`TIMING_KEYS`
(``step_time_us``, ``wall_time_s``, ``realtime_factor``): everything but those is bit-identical
between two runs of one seed on one machine, unless a tick needed the ProxSuite fallback, whose
results vary at the rounding level with the process's heap layout (docs/decisions.md, "Run
reproducibility").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from .closed_loop import (TIMING_KEYS, LoopOptions, LoopResult, Record, build_plant, check_duration,  # noqa: F401
                          check_perturbations, check_seed, merge_gains, pushes_summary, resolve_robot, run_loop,
                          seeded_pushes, step_time_summary)
from .errors import ConfigError
from .gaits.command import InfeasibleCommandError, check_feasible
from .gaits.table import robot_gait_schedule
from .gaits.touchdown import BlindTerrain
from .quadruped_control import LocomotionController, LocomotionGains
from .mpc.feasibility import check_command as mpc_check_command
from .mpc.planner import MPCConfig
from .perturb import Perturbations
from .scenario import GaitSwitch, Scenario
from .trajectories import minimum_jerk_ramp
from .viewer.output import write_run

#: the plant builder under its former name (tests/test_perturb.py imports it from here)
_build_plant = build_plant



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


def locomotion_gains(scenario_gains: dict, overrides: dict | None) -> LocomotionGains:
    """The scenario's ``[gains]`` with ``overrides`` on top, by :class:`LocomotionGains` field name.

    Raises:
        ConfigError: an unknown name (with the close matches) or a non-number."""
    return merge_gains(LocomotionGains, scenario_gains, overrides, "locomotion gain")


class _Quadruped:
    """The quadruped family of :func:`wbc.closed_loop.run_loop`: the :class:`LocomotionController`
    (after the scenario's base motion), the base velocity, contact forces and schedule per tick,
    the friction cone's largest violation, and the fall test (base below half its standing height,
    or roll or pitch beyond 1.2 rad)."""

    def __init__(self, robot, ctl: LocomotionController, motion: _Motion | None, mu: float, terrain=None,
                 switches: list[GaitSwitch] | None = None):
        self.robot, self.ctl, self.motion, self.mu = robot, ctl, motion, mu
        self.terrain = terrain  # the base height of the fall test is over the ground under it
        self.feet = list(robot.profile.feet)
        self.terrain_cone_violation = 0.0  # on terrain: about each contact's own normal, per tick
        self.initial_schedule = ctl.scheduler.schedule
        # the scenario's [[gait_switch]]es: each asked for at the first tick at or after its time
        self.switches = list(switches or [])
        self._n_sw, self._next_sw = len(self.switches), 0
        self.switch_log: list[dict] = []

    def start(self, rec: Record) -> None:
        self.V, self.cmd = rec.add("base_v", (6,)), rec.add("command", (3,))
        self.forces, self.sched = rec.add("forces", (4, 3)), rec.add("schedule", (4,), bool)
        # with the MPC: the contact force reference the whole-body QP was given (the MPC's force)
        self.f_ref = rec.add("f_ref", (4, 3)) if self.ctl.mpc is not None else None
        # and the contact forces the QP planned (0 for a foot not in its contact set)
        self.f_wbc = rec.add("f_wbc", (4, 3)) if self.ctl.mpc is not None else None
        # with gait switches: the plant's contact flags per tick (each gait's contact_match)
        self.plant_contact = rec.add("plant_contact", (4,), bool) if self._n_sw else None

    def control(self, t, q, v, contact):
        if self._next_sw < self._n_sw and t >= self.switches[self._next_sw].time - 1e-9:
            self._switch(t)
        if self.motion is not None:
            self.motion(t, q, v)
        return self.ctl.compute(t, q, v, contact)

    def _switch(self, t: float) -> None:
        """Ask for the next scheduled gait switch at tick time ``t`` (the command from now on, the gait
        at its first phase-consistent instant; a switch to the schedule already running changes only
        the command) and log it: requested and tick time, the robot's schedule, the switch time."""
        sw = self.switches[self._next_sw]
        self._next_sw += 1
        ctl = self.ctl
        sched = robot_gait_schedule(sw.gait, ctl.base_height, sw.period, sw.duty)
        pend = ctl.scheduler.pending_switch
        waiting = pend is not None and pend[0] > t
        if waiting and self.switch_log:  # the previous switch not reached yet: this one replaces it
            self.switch_log[-1]["superseded"] = True
        if sched == ctl.scheduler.schedule_at(t)[0] and not waiting:
            ts = t
        else:
            ts = ctl.set_gait(sw.gait, t, sw.period, sw.duty)
        if sw.command is not None:
            ctl.set_command(*sw.command)
        self.switch_log.append({"time_s": sw.time, "requested_at_s": t, "gait": sched.name,
                                "period_s": sched.period, "duty": sched.duty,
                                "command": None if sw.command is None else list(sw.command),
                                "effective_s": ts})

    def record(self, k, q, v, out, plant) -> None:
        self.V[k] = v[:6]
        self.cmd[k] = self.ctl.command.value
        fdict = plant.contact_forces()
        forces = self.forces[k]
        for i, f in enumerate(self.feet):
            forces[i] = fdict[f]
        if self.terrain is not None:  # each contact's cone about its own normal (a riser's is horizontal)
            for _, n, F in plant.contact_normals():
                fn = float(F @ n)
                if fn > 1e-6:
                    ft = float(np.linalg.norm(F - fn * n))
                    self.terrain_cone_violation = max(self.terrain_cone_violation, ft - self.mu * fn)
        self.sched[k] = self.ctl.scheduler.state.stance
        if self.plant_contact is not None:
            cf = plant.foot_in_contact()
            self.plant_contact[k] = [cf[f] for f in self.feet]
        if self.f_ref is not None:
            for i, c in enumerate(self.ctl.contacts):
                self.f_ref[k, i] = c.f_ref
                f = out.forces.get(c.name) if out.forces else None
                if f is not None:
                    self.f_wbc[k, i] = np.reshape(f, -1)[:3]

    @property
    def cone_violation(self) -> float:
        """The largest ``|(F_x, F_y)| - mu F_z`` (N) over the recorded ticks and feet with
        ``F_z > 1e-6`` N, or 0 (from the recorded forces after the run: per tick and foot in the
        loop it cost ~1.5 us). On terrain, about each contact's own normal (recorded per tick)."""
        if self.terrain is not None:
            return self.terrain_cone_violation
        F = self.forces
        loaded = F[..., 2] > 1e-6
        if not loaded.any():
            return 0.0
        viol = np.hypot(F[..., 0], F[..., 1]) - self.mu * F[..., 2]
        return max(0.0, float(viol[loaded].max()))

    def fell(self, q) -> bool:
        _, _, z, qx, qy, qz, qw = q[:7].tolist()
        roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
        if self.terrain is not None:
            z -= self.terrain.height(q[0], q[1])
        return bool(z < 0.5 * self.ctl.base_height or abs(roll) > 1.2 or abs(pitch) > 1.2)


def _controller(sc: Scenario, robot, cmd, dt: float, gains: dict | None,
                gait: dict | None) -> LocomotionController:
    """The scenario's locomotion controller on ``robot`` (its planner and gait from
    :func:`gait_options`), its command checked against the gait and the planner's reach."""
    go = gait_options(sc, gait)
    ctl = LocomotionController(robot, gait=go["name"], period=go["period"], duty=go["duty"],
                               swing_height=sc.swing_height, mode=sc.mode, dt=dt,
                               gains=locomotion_gains(sc.gains, gains), planner=go["planner"],
                               mpc=MPCConfig.from_profile(robot.profile.mpc) if go["planner"] == "mpc" else None,
                               terrain=BlindTerrain() if sc.terrain is not None else None)
    _check_command(ctl, robot, go["planner"], cmd, ctl.scheduler.schedule)
    now = cmd
    for sw in sc.gait_switches:  # each switch's gait and command, checked before the run like the first
        now = sw.command if sw.command is not None else now
        try:
            _check_command(ctl, robot, go["planner"], now,
                           robot_gait_schedule(sw.gait, ctl.base_height, sw.period, sw.duty))
        except InfeasibleCommandError as exc:
            raise InfeasibleCommandError(f"[[gait_switch]] at {sw.time:g} s ({sw.gait}): {exc}") from None
    ctl.set_command(*cmd)
    return ctl


def _check_command(ctl: LocomotionController, robot, planner: str, cmd, sched) -> None:
    """Refuse (InfeasibleCommandError: the limit and the flags) a command ``cmd`` that gait ``sched``
    cannot follow under ``planner``: the MPC's reach (wbc.mpc.feasibility) or the Raibert footholds'
    (wbc.gaits.command)."""
    hip_r = float(max(np.linalg.norm(o[:2]) for o in ctl.hip_offsets))
    if planner == "mpc":
        mpc_check_command(cmd[0], cmd[1], cmd[2], sched, robot, hip_r)
        return
    try:
        check_feasible(cmd[0], cmd[1], cmd[2], sched, leg_length=ctl.leg_length,
                       hip_height=min(ctl.base_height, 0.95 * ctl.leg_length), hip_offset=hip_r)
    except InfeasibleCommandError as exc:
        raise InfeasibleCommandError(f"{exc} (planner raibert; flags: --period, --duty, --gait, "
                                     "--planner mpc)") from None


def gait_options(sc: Scenario, given: dict | None) -> dict:
    """The planner and gait of a run: ``given`` (keys ``planner``, ``name``, ``period``, ``duty``; None
    values keep the scenario's) over the scenario's ``[gait]`` (ConfigError on an unknown key).
    The planner defaults to the scenario's gait's: "mpc" for the gaits only the MPC runs
    (:data:`MPC_DEFAULT_GAITS`), also where a ``[[gait_switch]]`` goes to one, else "raibert"."""
    given = dict(given or {})
    bad = set(given) - {"planner", "name", "period", "duty"}
    if bad:
        raise ConfigError(f"unknown gait options {sorted(bad)}; known: planner, name, period, duty")
    out = {"name": sc.gait, "period": sc.period, "duty": sc.duty, "planner": getattr(sc, "planner", None)}
    if given.get("name") is not None and given["name"] != sc.gait:
        out["period"] = out["duty"] = None  # another gait: its own period and duty unless given
    out.update({k: v for k, v in given.items() if v is not None})
    if out["planner"] is None:
        gaits = [out["name"]] + [sw.gait for sw in sc.gait_switches]
        out["planner"] = "mpc" if any(g in MPC_DEFAULT_GAITS for g in gaits) else "raibert"
    return out


#: gaits whose default planner is the MPC (the Raibert planner does not run them: no flight phase)
MPC_DEFAULT_GAITS = ("flying_trot", "pace", "bound", "pronk", "gallop")


def simulate(sc: Scenario, *, robot_name: str | None = None, duration: float | None = None,
             command: tuple[float, float, float] | None = None, out_dir: Path | None = None,
             seed: int = 0, live: bool = False, progress: bool = True, write_files: bool = True,
             dt: float = 1e-3, perturb: Perturbations | None = None, record: bool = False,
             gains: dict | None = None, gait: dict | None = None) -> dict:
    """Run a locomotion scenario closed loop in MuJoCo; return the summary (see the module docstring).

    Args:
        sc: the scenario; robot_name: its robot by default (a quadruped profile name or path).
        duration: simulated seconds (default the scenario's; at most ``MAX_DURATION_S``).
        command: ``(vx, vy, wz)`` (m/s, m/s, rad/s; default the scenario's for the robot).
        out_dir: where playback.html, plots.png and summary.json go (with ``write_files``).
        seed: seeds the run's random parts through :class:`numpy.random.SeedSequence` (two
            independent streams: the scenario's random pushes, and the measurement noise).
        perturb: plant and sensor perturbations (:mod:`wbc.perturb`; its pushes are added to the
            scenario's). gains: :class:`LocomotionGains` fields overriding the scenario's.
        gait: the planner and gait options over the scenario's (:func:`gait_options`: planner,
            name, period, duty).
        record: the summary also gets ``"log"`` (numpy arrays, not written to summary.json).
        live, progress: a live meshcat viewer; the progress bar on stderr.

    Returns:
        The summary; one seed gives one summary, timing keys (``TIMING_KEYS``) aside (with the
        exception in the module docstring).

    Raises:
        ConfigError: a robot that is not a quadruped, a bad duration, seed, gain or perturbation,
            a ``[[gait_switch]]`` outside the run, or a command the gait (or a switch's) cannot follow."""
    seed = check_seed(seed)
    robot_name = robot_name or sc.robot
    robot = resolve_robot(robot_name)
    if robot.profile is None or len(robot.profile.feet) != 4:
        raise ConfigError(f"stack {sc.name!r} needs a quadruped profile (4 feet); {robot_name!r} is not one")
    duration = check_duration(sc.duration if duration is None else duration, dt)
    for sw in sc.gait_switches:
        if not 0.0 < sw.time < duration:
            raise ConfigError(f"stack {sc.name!r}: [[gait_switch]] at {sw.time:g} s ({sw.gait}) is outside the "
                              f"run (0, {duration:g}) s; give a longer duration or remove the switch")
    perturb = check_perturbations(perturb, robot)
    cmd = command if command is not None else sc.command_for(robot.name)
    ctl = _controller(sc, robot, cmd, dt, gains, gait)
    pushes, noise_rng = seeded_pushes(sc.pushes, perturb, duration, seed)
    plant, q0 = build_plant(robot, perturb, robot.standing_configuration(), dt, terrain=sc.terrain)
    motion = _Motion(sc.motion, ctl, robot, q0) if sc.motion else None
    mu = robot.profile.friction if perturb.ground_friction is None else perturb.ground_friction
    fam = _Quadruped(robot, ctl, motion, mu, sc.terrain, sc.gait_switches)
    res = run_loop(fam, plant, LoopOptions(duration, dt, pushes, perturb, noise_rng, record=record,
                                           progress=progress, live=live))
    a = res.arrays
    rpy, base_vel = _base_motion(a["q"], a["base_v"])
    summary = _summary(sc, fam, plant, res, cmd, seed, perturb, dt, rpy, base_vel)
    if sc.terrain is not None:
        summary["terrain"] = sc.terrain.describe()
    if sc.gait_switches:
        summary["gait_switches"] = fam.switch_log
        summary["segments"] = _segments(fam, a["t"], rpy, base_vel, a["command"], a["schedule"],
                                        a["plant_contact"], dt,
                                        res.fell_at)
    pred = None
    if ctl.mpc is not None:
        summary["mpc"] = ctl.mpc.stats()
        summary["solver_failures"] += ctl.mpc.failures
        pred = ctl.mpc.predictions.arrays()
        pred["dt"] = ctl.mpc.config.dt
    if motion is not None:
        summary["motion"] = motion.summary(a["t"], a["forces"], rpy, a["q"])
    if write_files and out_dir is not None:
        _write_files(out_dir, summary, sc, robot, a, dt, rpy, base_vel, pred)
    if record:
        summary["log"] = res.log()
        if pred is not None:  # the MPC's solves (wbc.mpc.record), the force reference and the realised force per tick
            summary["log"].update({k: v for k, v in pred.items() if k != "dt"}, f_ref=a["f_ref"], f_wbc=a["f_wbc"],
                                  forces=a["forces"])
    return summary


def _base_motion(Q: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll, pitch, yaw (rad) and the heading-frame base velocity ``(vx, vy, wz)`` of every tick,
    from the configurations and the base velocities (local frame, as Pinocchio's ``v[:6]``)."""
    Rs = np.array([pin.Quaternion(qk[3:7]).toRotationMatrix() for qk in Q])
    rpy = np.array([pin.rpy.matrixToRpy(R) for R in Rs])
    vw = np.einsum("kij,kj->ki", Rs, V[:, :3])
    ww = np.einsum("kij,kj->ki", Rs, V[:, 3:6])
    cy, sy = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
    return rpy, np.stack([cy * vw[:, 0] + sy * vw[:, 1], -sy * vw[:, 0] + cy * vw[:, 1], ww[:, 2]], axis=1)


def _mean_speed(T: np.ndarray, rpy: np.ndarray, base_vel: np.ndarray, settle: np.ndarray) -> np.ndarray:
    """The mean heading-frame velocity over the settled ticks; its turn rate is the heading's change
    (the world-z angular velocity also has the coning term of a rolling and pitching base, which is
    no turn)."""
    mean_speed = base_vel[settle].mean(axis=0) if settle.any() else base_vel.mean(axis=0)
    yaw_u = np.unwrap(rpy[:, 2])
    i0 = int(np.argmax(settle)) if settle.any() else 0
    span = T[-1] - T[i0]
    if span > 0:
        mean_speed[2] = (yaw_u[-1] - yaw_u[i0]) / span
    return mean_speed


def _segments(fam: _Quadruped, T: np.ndarray, rpy: np.ndarray, base_vel: np.ndarray, cmd: np.ndarray,
              sched: np.ndarray, contact: np.ndarray, dt: float, fell_at: float | None, settle: float = 0.5) -> list[dict]:
    """Per gait of a run with ``[[gait_switch]]``es: from its switch time (the run's start for the
    first) to the next, the gait, the mean heading-frame speed (:func:`_mean_speed`) and the mean
    recorded command over the segment after ``settle`` s (the first segment: after min(1 s, 20 %)
    of the run, as the summary's ``mean_speed``), and ``contact_match``: the fraction of those
    foot-ticks whose plant contact flag is the scheduler's stance flag."""
    dur = float(T[-1] + dt)
    marks = [(0.0, fam.initial_schedule.name)] + [(e["effective_s"], e["gait"]) for e in fam.switch_log
                                                  if not e.get("superseded") and e["effective_s"] < dur]
    out = []
    for j, (t_a, name) in enumerate(marks):
        t_b = marks[j + 1][0] if j + 1 < len(marks) else dur
        t_s = t_a + (min(1.0, 0.2 * dur) if j == 0 else settle)
        sel = (T >= t_s) & (T < t_b)
        seg = {"gait": name, "from_s": t_a, "to_s": t_b}
        if sel.any():
            ms = _mean_speed(T[sel], rpy[sel], base_vel[sel], np.ones(int(sel.sum()), dtype=bool))
            cm = cmd[sel].mean(axis=0)
            seg["mean_speed"] = {"vx": float(ms[0]), "vy": float(ms[1]), "wz": float(ms[2])}
            seg["mean_command"] = {"vx": float(cm[0]), "vy": float(cm[1]), "wz": float(cm[2])}
            seg["contact_match"] = float(np.mean(contact[sel] == sched[sel]))
        if fell_at is not None and t_a <= fell_at < t_b:
            seg["fell_at_s"] = fell_at
        out.append(seg)
    return out


def _summary(sc: Scenario, fam: _Quadruped, plant, res: LoopResult, cmd, seed: int, perturb: Perturbations,
             dt: float, rpy: np.ndarray, base_vel: np.ndarray) -> dict:
    """The run's summary (see the module docstring)."""
    a, robot, sched = res.arrays, fam.robot, fam.initial_schedule
    T, Q, taus, solve_us = a["t"], a["q"], a["tau"], a["step_us"]
    dur = float(T[-1] + dt)
    settle = T > min(1.0, 0.2 * dur)
    mean_speed = _mean_speed(T, rpy, base_vel, settle)
    zs = Q[settle, 2] if settle.any() else Q[:, 2]
    return {
        "robot": robot.name, "stack": sc.name, "gait": sched.name, "mode": sc.mode, "planner": fam.ctl.planner,
        "gait_schedule": {"period_s": sched.period, "duty": sched.duty, "offsets": list(sched.offsets)},
        "duration_s": dur, "control_dt": dt, "sim_dt": plant.dt, "fell": res.fell_at is not None,
        "distance_m": float(np.linalg.norm(Q[-1, :2] - Q[0, :2])),
        "mean_speed": {"vx": float(mean_speed[0]), "vy": float(mean_speed[1]), "wz": float(mean_speed[2])},
        "commanded_speed": {"vx": cmd[0], "vy": cmd[1], "wz": cmd[2]},
        "base_height": {"min": float(Q[:, 2].min()), "max": float(Q[:, 2].max()),
                        "settled_min": float(zs.min()), "settled_max": float(zs.max())},
        "max_friction_cone_violation_N": fam.cone_violation,
        "max_tau_over_limit": float(np.max(np.abs(taus) / robot.tau_limit)),
        "solver_failures": res.tally.failures, "contact_switches": fam.ctl.contact_switches,
        "step_time_us": step_time_summary(solve_us),
        "wall_time_s": res.wall_s, "realtime_factor": dur / res.wall_s if res.wall_s > 0 else float("inf"),
        "seed": seed, "pushes": pushes_summary(res.pushes),
        "perturbations": perturb.non_default(), "status_counts": res.tally.counts,
        "message": res.tally.message, "unexplained_statuses": res.tally.unexplained,
    }


def _write_files(out_dir, summary: dict, sc: Scenario, robot, a: dict, dt: float, rpy, base_vel,
                 pred: dict | None = None) -> None:
    """playback.html, plots.png and summary.json of a quadruped run; with the MPC's solves ``pred``
    the plots draw its forces and predicted CoM and the playback its force arrows and path."""
    from .viewer.overlays import mpc_overlay
    from .viewer.plots import plot_run

    feet = list(robot.profile.feet)
    overlay = None if pred is None else mpc_overlay(a["t"], feet, a["f_ref"], a["forces"], pred["mpc_t"],
                                                    pred["mpc_states"], robot.mass * 9.81)
    write_run(out_dir, summary, model=robot.model, visual_model=robot.visual_model, qs=a["q"], dt=dt,
              title=f"wbc {sc.name} {robot.name}", overlay=overlay,
              plot=lambda path: plot_run(path, t=a["t"], base_vel=base_vel, base_vel_cmd=a["command"],
                                         base_height=a["q"][:, 2], base_rpy=rpy, contact_forces=a["forces"],
                                         contact_schedule=a["schedule"], foot_names=feet,
                                         tau=a["tau"], tau_limit=robot.tau_limit, solve_time_us=a["step_us"],
                                         force_reference=a.get("f_ref"), prediction=pred,
                                         force_planned=a.get("f_wbc")))
