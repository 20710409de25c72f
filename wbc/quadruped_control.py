"""A stepping quadruped: gait schedule + swing trajectories + Raibert footholds + inverse dynamics.

Per tick (``compute(t, q, v, contact)``): one model update (the tick's only Pinocchio pass), then
:meth:`LocomotionController.plan` (steps 1-3, which read that update's cache), then the QP (step 4):

1. the gait scheduler gives each foot its phase (stance / swing), with early and late touchdown
   from the measured ``contact`` flags;
2. the base reference integrates the velocity command (with acceleration limits);
3. stance feet are point contacts whose maximum normal force follows the scheduler's smooth contact
   weight (ramped to zero before lift-off, up from zero after touchdown); swing feet are position
   tasks tracking a swing trajectory whose touchdown point is re-planned from the Raibert heuristic;
4. the inverse-dynamics QP gives tau. ``mode="priority"`` (default) is a strict hierarchy of two
   levels: level 0 base pose + swing feet (weighted), level 1 posture + force regularisation
   (``priority_levels=3`` splits level 0 into base pose, then swing feet: there the base level
   used the swing legs' inertia to correct the base, a swing foot did not lift and go2 fell in
   roll after ~2.6 s at 0.5 m/s); ``mode="equal"`` puts all tasks on one weighted level (base
   weight 10 by default). With the MPC planner the force regularisation is the tracking of the
   MPC's forces and sits on level 0 beside the base task (``LocomotionGains.mpc_force_weight``).

Standing manoeuvres (gait ``stand``): :meth:`LocomotionController.shift_base` moves the base (and
with it the CoM) along a minimum-jerk ramp, :meth:`com_shift_for_support` gives the shift that puts
the CoM over the support triangle of the other three feet, :meth:`lift_foot` ramps one foot's
contact force to zero and lifts it (a swing task holds it ``height`` up), :meth:`place_foot` puts it
back and ramps its force up again. :meth:`set_base_offset` adds a per-tick base pose offset with
its velocity / acceleration feed-forward (position sway, roll / pitch attitude).

The planning side creates no arrays and keeps nothing from tick to tick in the steady state (only
a few short-lived Python lists and floats): the task targets and feed-forward terms are written
into the tasks' arrays in place (the planner computes them, so the checks of the
tasks' ``set_target`` are not repeated every tick), the per-tick sums run on Python floats, and
the stack and the formulation's contact set change only at a lift-off or a touchdown.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from .controller import ControlOutput, WholeBodyController
from .errors import ConfigError, InputError
from .formulations.inverse_dynamics import InverseDynamics
from .gaits.command import BaseReference, VelocityCommand
from .gaits.raibert import raibert_target
from .gaits.scheduler import GaitScheduler, make_gait, smoothstep5
from .gaits.swing import SwingTrajectory
from .gaits.touchdown import BlindTerrain, GroundEstimate
from .gaits.table import gait_spec, robot_gait_schedule, scaled_period
from .model.loader import require_feet
from .model.robot import RobotModel
from .mpc.planner import MPCConfig, MPCPlanner
from .stack import Stack
from .tasks.contact import PointContact
from .tasks.frame import FramePoseTask, FramePositionTask
from .tasks.posture import PostureTask
from .trajectories import MinimumJerkSegment


#: the planners of :class:`LocomotionController`: Raibert footholds over the integrated base reference,
#: or the convex MPC (wbc.mpc.planner)
PLANNERS = ("raibert", "mpc")

#: with the MPC planner the swing's touchdown point is not re-planned in the last ``MPC_SWING_FREEZE``
#: of the swing's duration (the Raibert planner's: the last 10 ms): a re-plan 10-30 ms before
#: touchdown asks the foot for speeds it does not track. go2 lateral trot 0.5 m/s, 5 s, 30
#: touchdowns: the foot met the ground moving |v_xy| 0.73 m/s (median), 0.33 m/s with it; the peak
#: realised f_z in the first 30 ms of a stance median 92 -> 74 N, max 124 -> 91 N (m g / 2 = 79 N).
#: A fixed 40 ms (half the a1 pace's 80 ms swing) cost the pace 0.71 -> 0.62 m/s (5 s); aiming 2 mm
#: below the ground instead of 5 mm also softened the vertical speed (0.67 -> 0.43 m/s) but the go2
#: flying trot at 2.5 m/s fell at 3.28 s with it (benchmarks/RESULTS.md, "Agile quadrupeds")
MPC_SWING_FREEZE = 0.2


@dataclass
class LocomotionGains:
    base_kp: float = 100.0
    base_kp_z: float = 200.0
    ori_kp: float = 200.0
    swing_kp: float = 400.0
    posture_kp: float = 20.0
    posture_weight: float = 1e-2
    swing_weight: float = 1.0
    #: None: 1 in mode="priority" (base and swing feet share level 0), 10 in mode="equal" (one level
    #: with the posture: with 1 the swing and posture rows pulled the base, solo12 sank and fell)
    base_weight: float | None = None
    force_reg: float = 1e-4
    #: with the MPC planner: the weight (1/N^2, against the base task's 1 per (m/s^2)^2) of each
    #: contact's force tracking ||F - F_mpc||^2 toward the MPC's force, on level 0 beside the base
    #: task, so the QP realises the MPC's forces; None: the force regularisation ``force_reg`` on the
    #: last level (as the Raibert planner does: there the base level decided the forces and a bound
    #: planned 98 N where the MPC asked 163 N). 0.1: 10 N of force error cost as 3 m/s^2 of base
    #: acceleration error (measured, go2 trot 1.5 m/s 3 s: rms QP - MPC f_z 33 N with None, 25 with
    #: 0.01, 18 with 0.1, 16 with 1; benchmarks/RESULTS.md)
    mpc_force_weight: float | None = 0.1


@dataclass
class _FootOverride:
    """A foot taken out of the scheduler's hands (lift_foot / place_foot)."""

    phase: str            # "unload" | "lift" | "place" | "load"
    t0: float
    ramp: float
    height: float = 0.05
    rise: float = 0.5
    ground: np.ndarray | None = None     # where the foot stood (touchdown point for place_foot)
    seg: MinimumJerkSegment | None = None
    place_time: float = 0.5
    f0: float | None = None              # normal force when the unload ramp started


class LocomotionController:
    """Whole-body locomotion controller for a quadruped profile (feet order FL, FR, HL, HR).

    ``gait``: a name of the gait table (wbc/gaits/gaits.toml) or a GaitSchedule. ``planner``:
    "raibert" (the base target integrates the command, Raibert footholds) or "mpc" (the convex MPC
    of :class:`wbc.mpc.planner.MPCPlanner` at its rate, ``mpc`` its MPCConfig: the base target is
    its prediction, each contact's force reference its force, the footholds use its predicted
    velocity; the standing manoeuvres' shift and offset do not apply). ``terrain``: a
    :class:`wbc.gaits.touchdown.BlindTerrain` to walk ground that is not flat, blind (footholds at
    the heights the feet found, a faster and longer late descent, the base height and pitch after
    the touchdowns; with the MPC only the footholds); None (default): flat ground. With the MPC the
    touchdown point is frozen for the last :data:`MPC_SWING_FREEZE` of a swing's duration."""

    def __init__(self, robot: RobotModel, *, gait: str = "trot", period: float | None = None,
                 duty: float | None = None, swing_height: float | None = None, mode: str = "priority",
                 dt: float = 1e-3, ramp: float = 0.02, gains: LocomotionGains | None = None,
                 backend: str = "daqp", max_acc: tuple[float, float] = (1.0, 1.0),
                 late_touchdown: float | None = None, n_faces: int = 4,
                 touchdown_depth: float = 0.005, priority_levels: int = 2, planner: str = "raibert",
                 mpc: MPCConfig | None = None, terrain: BlindTerrain | None = None):
        prof = require_feet(robot, 4, "LocomotionController")
        if mode not in ("priority", "equal"):
            raise ConfigError(f"mode must be 'priority' or 'equal', got {mode!r}")
        if planner not in PLANNERS:
            raise ConfigError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
        self.robot = robot
        self.dt = dt
        self.ramp = ramp
        self.mode = mode
        self.g = replace(gains) if gains is not None else LocomotionGains()  # a copy: defaults resolved below
        self.feet = list(prof.feet)
        q_stand = robot.standing_configuration()
        robot.update(q_stand, np.zeros(robot.nv))
        self.base_frame = prof.base_frame or robot.model.frames[2].name
        self.base_height = float(robot.frame_position(self.base_frame)[2])
        leg = self._leg_length(robot, q_stand)
        self.leg_length = leg
        self._init_gait(gait, period, duty, late_touchdown, swing_height)
        self.touchdown_depth = touchdown_depth
        self._init_hip_offsets(robot)
        mu = prof.friction
        track = planner == "mpc" and self.g.mpc_force_weight is not None
        self._build_stack(robot, mu, mode, n_faces, priority_levels,
                          self.g.mpc_force_weight if track else self.g.force_reg)
        # with the MPC the force regularisation pulls toward the MPC's forces (each contact's f_ref)
        self.formulation = InverseDynamics(robot, self.stack, list(self.contacts), backend=backend, dt=dt,
                                           force_reference="contact" if planner == "mpc" else "weight_share",
                                           force_reg_level=0 if track else None)
        self.controller = WholeBodyController(robot, self.formulation)
        self.command = VelocityCommand(max_acc=max_acc)
        self.reference = BaseReference(q_stand[0], q_stand[1], 0.0, self.base_height, command=self.command)
        self.planner = planner
        self.mpc = (MPCPlanner(robot, self.scheduler, self.command, self.feet, self.hip_offsets, self.base_frame,
                               mpc, mu, n_faces, ramp) if planner == "mpc" else None)
        if self.mpc is not None:
            self.mpc.base_reference = self.reference
        self._init_tick_state()
        self._init_terrain(terrain, late_touchdown, q_stand)

    # ------------------------------------------------------------------ construction steps
    def _init_gait(self, gait, period: float | None, duty: float | None, late_touchdown: float | None,
                   swing_height: float | None) -> None:
        """The gait scheduler and the swing height. ``gait`` a name of the gait table
        (wbc/gaits/gaits.toml) or a GaitSchedule as given; the period, unless given, is the preset's
        scaled to the robot size (equal Froude number to a 0.43 m leg, ``sqrt(h_base / 0.3)``), capped
        at 1.1x the preset; touchdown may be late by a third of the swing time (at most half the
        stance); the swing height is the gait's share of the base height, else a quarter of the base
        height, at most 8 cm (m)."""
        spec = gait_spec(gait) if isinstance(gait, str) else None
        sched = make_gait(spec.schedule if spec is not None else gait)
        if period is None and sched.name != "stand":
            # capped at 1.1x the preset: on heavy, torque-limited robots (anymal_c) a longer two-leg
            # stance saturated the knees and the robot fell; the preset period trots there
            period = scaled_period(sched.period, self.base_height)
        sch = make_gait(sched, period, duty)
        if late_touchdown is None:  # keep descending up to a third of the swing time past schedule
            late_touchdown = 0.0 if sch.duty >= 1.0 else min(0.33 * sch.swing_duration, 0.5 * sch.stance_duration)
        self.scheduler = GaitScheduler(sch, n_feet=4, max_extension=late_touchdown)
        # a quarter of the base height, at most 8 cm (higher swings of heavy legs saturate the stance legs)
        if swing_height is None and spec is not None and spec.swing_height is not None:
            swing_height = spec.swing_height * self.base_height
        self.swing_height = swing_height if swing_height is not None else min(0.25 * self.base_height, 0.08)

    def _init_terrain(self, terrain: BlindTerrain | None, late_touchdown: float | None, q_stand) -> None:
        """Blind walking on ground that is not flat (:mod:`wbc.gaits.touchdown`; None: flat ground,
        nothing changes): the ground estimate from the touchdowns, the swings' late descent speed and,
        unless ``late_touchdown`` is given, the late extension (``terrain.max_extension``, else half
        the stance)."""
        self.ground: GroundEstimate | None = None
        if terrain is None:
            return
        if not isinstance(terrain, BlindTerrain):
            raise ConfigError(f"terrain must be a wbc.gaits.touchdown.BlindTerrain, got {type(terrain).__name__}")
        sch = self.scheduler.schedule
        if late_touchdown is None and sch.duty < 1.0:
            ext = terrain.max_extension if terrain.max_extension is not None else 0.5 * sch.stance_duration
            self.scheduler = GaitScheduler(sch, n_feet=4, max_extension=ext)
            if self.mpc is not None:  # the MPC reads the scheduler's state: the one that is updated
                self.mpc.scheduler = self.scheduler
        for traj in self.trajs:
            traj.descent_speed = terrain.descent_speed
            traj.apex_fraction = terrain.apex_fraction
        xy = [(q_stand[0] + o[0], q_stand[1] + o[1]) for o in self.hip_offsets]
        self.ground = GroundEstimate(terrain, self.robot.profile.foot_radius, xy)

    def _ground_target(self, t: float, yaw: float, pos, vz, az, w0, w1, dw0, dw1):
        """The base target on the ground found so far: ``pos`` raised by the estimate's height (in
        place), the rotation ``Rz(yaw) Ry(pitch)``, and the feed-forward with the height's and the
        pitch's rates and accelerations added (world pitch axis ``(-sin yaw, cos yaw, 0)``)."""
        g = self.ground.base_offset(t, yaw)
        pos[2] += g.dz
        c, s = math.cos(yaw), math.sin(yaw)
        return (self.ground.rotation(yaw), vz + g.vz, az + g.az, w0 - s * g.wp, w1 + c * g.wp,
                dw0 - s * g.ap, dw1 + c * g.ap)

    def _init_hip_offsets(self, robot: RobotModel) -> None:
        """Each foot's position in the base frame at the standing configuration, with z = 0 (m): the
        Raibert footholds' and the MPC's hip offsets."""
        Tb = robot.frame_placement(self.base_frame)
        self.hip_offsets = []
        for f in self.feet:
            p = Tb.actInv(robot.frame_position(f))
            self.hip_offsets.append(np.array([p[0], p[1], 0.0]))

    def _build_stack(self, robot: RobotModel, mu: float, mode: str, n_faces: int, priority_levels: int,
                     reg_weight: float) -> None:
        """The point contacts (friction ``mu``, ``n_faces``-sided pyramids, normal force at most 2.5 m g),
        the base pose, swing and posture tasks (``base_weight`` resolved for ``mode``), and the stack's
        levels: ``mode="equal"`` all on level 0; ``priority_levels`` 2: base and swing on level 0, the
        posture on 1; 3: base 0, swing 1, posture 2."""
        mass = robot.mass
        fmax = 2.5 * mass * 9.81
        self.contacts = [PointContact(f, robot, mu=mu, n_faces=n_faces, f_max=fmax,
                                      reg_weight=reg_weight) for f in self.feet]
        g = self.g
        if g.base_weight is None:
            g.base_weight = 1.0 if mode == "priority" else 10.0
        self.base = FramePoseTask(self.base_frame, robot, name="base",
                                  kp=[g.base_kp, g.base_kp, g.base_kp_z, g.ori_kp, g.ori_kp, g.ori_kp],
                                  weight=g.base_weight)
        self.base.set_target_from_robot(robot)
        self.swing = [FramePositionTask(f, robot, name=f"swing:{f}", kp=g.swing_kp, weight=g.swing_weight)
                      for f in self.feet]
        self.posture = PostureTask(robot, kp=g.posture_kp, weight=g.posture_weight)
        self.stack = Stack()
        if priority_levels not in (2, 3):
            raise ConfigError(f"priority_levels must be 2 or 3, got {priority_levels}")
        self.priority_levels = priority_levels
        if mode == "equal":
            self._lv_base, self._lv_swing, self._lv_post = 0, 0, 0
        elif priority_levels == 3:
            self._lv_base, self._lv_swing, self._lv_post = 0, 1, 2
        else:
            self._lv_base, self._lv_swing, self._lv_post = 0, 0, 1
        self.stack.add(self.base, self._lv_base)
        self.stack._level(self._lv_post)
        self.stack.add(self.posture, self._lv_post)

    def _init_tick_state(self) -> None:
        """The per-tick state and buffers at rest: swing trajectories, the contact set's bit mask, the
        standing manoeuvres (foot overrides, base shift ramp, base pose offset) and the base target
        buffers."""
        self.trajs = [SwingTrajectory(np.zeros(3), np.zeros(3), self.swing_height, 0.1) for _ in self.feet]
        self.in_swing = [False] * 4
        self.swing_t0 = [0.0] * 4
        self.t_last = None
        self.contact_switches = 0
        self._target = np.zeros(3)
        # the contact set handed to the formulation, as a bit mask over the feet (bit i: foot i):
        # set_contacts is called only when it changes (a lift-off or a touchdown)
        self._active_mask = (1 << len(self.contacts)) - 1
        # standing manoeuvres: per-foot overrides, base shift ramp, per-tick base pose offset
        self.overrides: list[_FootOverride | None] = [None] * 4
        self._last_forces: dict = {}
        self._shift = MinimumJerkSegment(np.zeros(3), np.zeros(3), 0.0, 1e-6)
        self._shift_pva = (np.zeros(3), np.zeros(3), np.zeros(3))
        # base offset (position, velocity, acceleration; world) and roll / pitch with their rates, as
        # Python floats: the tick adds them to the reference in scalars
        self._off = [0.0] * 9
        self._rp = [0.0] * 6         # roll, pitch, roll rate, pitch rate, roll acc, pitch acc
        self._attitude = False       # any of _rp non-zero
        # base target buffers: the rotation (yaw only / with roll and pitch), the position
        self._R_yaw = np.eye(3)
        self._R_yaw_of = math.nan  # the yaw _R_yaw holds (rewritten only when the reference turns)
        self._R_att = np.eye(3)
        self._pos = np.zeros(3)

    @staticmethod
    def _leg_length(robot: RobotModel, q) -> float:
        d = robot.model.createData()
        pin.framesForwardKinematics(robot.model, d, q)
        f = robot.profile.feet[0]
        fid = robot.frame_id(f)
        # the hip: the parent joint three joints up the chain from the foot
        j = robot.model.frames[fid].parentJoint
        chain = []
        while j > 1:
            chain.append(j)
            j = robot.model.parents[j]
        hip = chain[-1]
        return float(np.linalg.norm(d.oMf[fid].translation - d.oMi[hip].translation)) * 1.05

    # ------------------------------------------------------------------ commands
    def set_command(self, vx: float, vy: float = 0.0, wz: float = 0.0) -> None:
        self.command.set(vx, vy, wz)

    def set_gait(self, gait, t: float, period: float | None = None, duty: float | None = None,
                 late_touchdown: float | None = None) -> float:
        """Switch to ``gait`` (a name of the gait table or a GaitSchedule) at the first phase-consistent
        instant >= ``t`` (:meth:`GaitScheduler.set_gait`), with the schedule the controller would have
        been built with: the preset's period scaled to the robot unless ``period`` is given
        (:func:`wbc.gaits.table.robot_gait_schedule`), ``duty`` if given, and the late-touchdown
        extension of the new gait (``late_touchdown`` [s], default as at construction: a third of
        the swing, at most half the stance; on terrain the BlindTerrain's, else half the stance).

        Returns:
            The switch time [s] (the MPC's contact schedule follows the new gait from then on).

        Raises:
            ConfigError: an unknown gait or inconsistent numbers."""
        sch = robot_gait_schedule(gait, self.base_height, period, duty)
        if late_touchdown is None:
            if sch.duty >= 1.0:
                late_touchdown = 0.0
            elif self.ground is not None and self.ground.cfg.max_extension is not None:
                late_touchdown = self.ground.cfg.max_extension
            elif self.ground is not None:
                late_touchdown = 0.5 * sch.stance_duration
            else:
                late_touchdown = min(0.33 * sch.swing_duration, 0.5 * sch.stance_duration)
        return self.scheduler.set_gait(sch, t, max_extension=late_touchdown)

    # ------------------------------------------------------------------ standing manoeuvres
    def foot_index(self, foot) -> int:
        """Index of ``foot``: 0..3, a foot frame name, or a leg label FL / FR / HL / HR."""
        if isinstance(foot, (int, np.integer)) and not isinstance(foot, bool):
            if 0 <= int(foot) < 4:
                return int(foot)
        elif isinstance(foot, str):
            if foot in self.feet:
                return self.feet.index(foot)
            labels = ["FL", "FR", "HL", "HR"]
            alias = {"RL": "HL", "RR": "HR", "LF": "FL", "RF": "FR", "LH": "HL", "RH": "HR"}
            lab = alias.get(foot.upper(), foot.upper())
            if lab in labels:
                return labels.index(lab)
        raise ConfigError(f"unknown foot {foot!r}: use 0..3, FL/FR/HL/HR or one of {self.feet}")

    def set_base_offset(self, position=None, velocity=None, acceleration=None, rpy=None, rpy_rate=None,
                        rpy_acc=None) -> None:
        """Offset of the base target from the integrated reference, with feed-forward.

        ``position`` / ``velocity`` / ``acceleration`` (3,) in world are added to the base reference;
        ``rpy`` (roll, pitch[, ignored yaw]) with its rates sets the base attitude target. Arguments
        left out keep their previous value (all start at zero).
        """
        for k, val in enumerate((position, velocity, acceleration)):
            if val is not None:
                a = np.asarray(val, dtype=float).reshape(-1)
                if a.size != 3 or not np.all(np.isfinite(a)):
                    raise ConfigError(f"base offset must be 3 finite numbers, got {val!r}")
                self._off[3 * k:3 * k + 3] = a.tolist()
        for k, val in enumerate((rpy, rpy_rate, rpy_acc)):
            if val is not None:
                a = np.asarray(val, dtype=float).reshape(-1)
                if a.size not in (2, 3) or not np.all(np.isfinite(a)):
                    raise ConfigError(f"base attitude must be (roll, pitch) finite numbers, got {val!r}")
                self._rp[2 * k:2 * k + 2] = a[:2].tolist()
        self._attitude = any(x != 0.0 for x in self._rp)

    @property
    def base_shift(self) -> np.ndarray:
        """The final value of the current base shift ramp (world xyz)."""
        return self._shift.end

    def shift_base(self, t: float, offset, duration: float = 1.0) -> None:
        """Move the base target by ``offset`` (xy or xyz, world, from the unshifted reference) along
        a minimum-jerk ramp from its current shift, starting at ``t``, over ``duration`` s."""
        off = np.zeros(3)
        o = np.asarray(offset, dtype=float).reshape(-1)
        if o.size not in (2, 3) or not np.all(np.isfinite(o)):
            raise ConfigError(f"base shift must be 2 or 3 finite numbers, got {offset!r}")
        if not duration > 0:
            raise ConfigError(f"shift duration must be > 0, got {duration}")
        off[:o.size] = o
        p, _, _ = self._shift.evaluate(t)
        self._shift.reset(p.copy(), off, t, duration)

    def com_shift_for_support(self, foot, q=None, fraction: float = 1.0) -> np.ndarray:
        """Base xy shift that puts the CoM over the centroid of the other three feet.

        ``fraction`` scales the move (1: all the way to the centroid). Uses the robot's current
        update (or ``q`` if given, with zero velocity).
        """
        i = self.foot_index(foot)
        r = self.robot
        if q is not None:
            r.update(q, np.zeros(r.nv))
        pts = np.array([r.frame_position(f)[:2] for j, f in enumerate(self.feet) if j != i])
        target = pts.mean(axis=0)
        com = np.asarray(r.com)[:2]
        cur = self._shift.end[:2]
        return cur + fraction * (target - com)

    def lift_foot(self, foot, t: float, height: float = 0.05, ramp: float = 0.3, rise: float = 0.5) -> None:
        """Take ``foot`` out of the support: ramp its maximum normal force from full to zero over
        ``ramp`` s starting at ``t``, then lift it ``height`` m straight up over ``rise`` s and
        hold it there (a swing position task) until :meth:`place_foot`. Only with gait ``stand``."""
        i = self.foot_index(foot)
        if self.scheduler.schedule.duty < 1.0:
            raise ConfigError(f"lift_foot needs the 'stand' gait (all feet scheduled down), the gait is "
                              f"{self.scheduler.schedule.name!r}")
        if self.overrides[i] is not None:
            raise ConfigError(f"foot {self.feet[i]} is already lifted or being placed")
        if not (0.0 < height < self.leg_length) or not ramp > 0 or not rise > 0:
            raise ConfigError(f"lift_foot: need 0 < height < leg length and ramp, rise > 0; got "
                              f"height {height}, ramp {ramp}, rise {rise}")
        lifted = sum(o is not None for o in self.overrides)
        if lifted >= 1:
            raise ConfigError("lift_foot: only one foot can be off the ground while standing")
        self.overrides[i] = _FootOverride("unload", float(t), float(ramp), float(height), float(rise))

    def place_foot(self, foot, t: float, duration: float = 0.5, ramp: float | None = None) -> None:
        """Put a lifted ``foot`` back where it stood: down over ``duration`` s from ``t`` (until the
        plant reports contact), then ramp its force back up over ``ramp`` s (default: the lift's)."""
        i = self.foot_index(foot)
        o = self.overrides[i]
        if o is None or o.phase not in ("unload", "lift"):
            raise ConfigError(f"place_foot: foot {self.feet[i]} is not lifted")
        if not duration > 0:
            raise ConfigError(f"place_foot: duration must be > 0, got {duration}")
        if ramp is not None:
            o.ramp = float(ramp)
        o.place_time = float(duration)
        if o.phase == "unload":  # not lifted yet: ramp the force back up from where it is
            w = (1.0 - smoothstep5((t - o.t0) / o.ramp)) * (o.f0 or 0.0)
            w /= min(self.robot.mass * 9.81, self.contacts[i].f_max)
            o.phase, o.t0 = "load", float(t) - o.ramp * self._inv_smooth(min(w, 1.0))
            return
        ground = o.ground.copy()
        ground[2] = self.robot.profile.foot_radius - self.touchdown_depth
        o.seg.reset(o.seg.evaluate(t)[0].copy(), ground, t, duration)
        o.phase, o.t0 = "place", float(t)

    @staticmethod
    def _inv_smooth(w: float) -> float:
        lo, hi = 0.0, 1.0
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if smoothstep5(mid) < w:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def foot_lifted(self, foot) -> bool:
        """Whether ``foot`` is out of the support (lifted, held or being placed)."""
        o = self.overrides[self.foot_index(foot)]
        return o is not None and o.phase in ("lift", "place")

    def _override_tick(self, i: int, t: float, contact) -> bool:
        """Advance foot i's override; True if the foot is a contact this tick (weight set)."""
        o = self.overrides[i]
        f = self.feet[i]
        c = self.contacts[i]
        r = self.robot
        if o.phase == "unload":
            if o.f0 is None:  # ramp from the force the foot carries now (the last solution's)
                fv = self._last_forces.get(c.name) if self._last_forces else None
                fn = float(np.dot(fv, c.normal)) if fv is not None else self.robot.mass * 9.81 / 4
                o.f0 = min(max(fn, 1e-3), c.f_max)
            w = 1.0 - smoothstep5((t - o.t0) / o.ramp)
            if w > 0.0 and t < o.t0 + o.ramp:
                c.weight = w * o.f0 / c.f_max
                return True
            o.phase = "lift"
            p0 = r.frame_position(f).copy()
            o.ground = p0.copy()
            o.seg = MinimumJerkSegment(p0, p0 + np.array([0.0, 0.0, o.height]), t, o.rise)
            self.stack.add(self.swing[i], self._lv_swing)
            self.in_swing[i] = True
            self.contact_switches += 1
        if o.phase == "place":
            touched = contact is not None and bool(contact[i]) and t - o.t0 > 0.5 * o.place_time
            if touched or t > o.t0 + 2.0 * o.place_time:
                self.stack.remove(self.swing[i].name)
                self.in_swing[i] = False
                self.contact_switches += 1
                o.phase, o.t0 = "load", t
        if o.phase == "load":  # up to the robot's weight along the ramp, then the full bound
            w = smoothstep5((t - o.t0) / o.ramp) * min(self.robot.mass * 9.81 / c.f_max, 1.0)
            if t >= o.t0 + o.ramp:
                self.overrides[i] = None
                w = 1.0
            c.weight = w
            return True
        # lift / hold / place: the swing task's target on the segment (written in place)
        task = self.swing[i]
        with task.edit_references() as refs:
            o.seg.evaluate(t, out=refs)
        return False

    # ------------------------------------------------------------------ per tick
    def _foothold(self, i: int, time_to_td: float) -> np.ndarray:
        """Raibert touchdown point of foot i (world), aimed ``touchdown_depth`` below the ground.

        Reads this tick's cached state (``robot.q``, ``robot.v``): the hip is the base position plus
        the hip offset turned by the base yaw, the base velocity is R(quat) v_lin. In Python floats:
        with pin.Quaternion, toRotationMatrix, R @ v and np.array a foothold cost 7.0 us, this 3.9 us
        (medians, interleaved, one process).
        """
        if self.mpc is not None:
            ref = self.reference
            p = self.mpc.foothold(self.t_last, i, time_to_td, ref.velocity, ref.yaw_rate,
                                  self.scheduler.state.stance_duration, self.base_height, 0.5 * self.leg_length,
                                  self.robot.profile.foot_radius - self.touchdown_depth)
            if self.ground is not None:
                p[2] += self.ground.ground_at(p[0], p[1], i)
            return p
        q, v = self.robot.q, self.robot.v
        x, y, _, qx, qy, qz, qw = q[:7].tolist()
        vx, vy, vz = v[:3].tolist()
        # rotation matrix of the unit quaternion (x, y, z, w), the rows used (world x, y)
        r00, r01, r02 = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy)
        r10, r11, r12 = 2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx)
        yaw = math.atan2(r10, r00)
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy, _ = self.hip_offsets[i]
        ref = self.reference
        p, _ = raibert_target((x + c * ox - s * oy, y + s * ox + c * oy, 0.0),
                              (r00 * vx + r01 * vy + r02 * vz, r10 * vx + r11 * vy + r12 * vz),
                              ref.velocity, ref.yaw_rate, self.scheduler.state.stance_duration,
                              self.base_height, time_to_touchdown=time_to_td, base_position_world=(x, y),
                              max_step=0.5 * self.leg_length, out=self._target)
        # aim slightly below the ground so that touchdown happens (late touchdown keeps descending)
        p[2] = self.robot.profile.foot_radius - self.touchdown_depth
        if self.ground is not None:  # blind: the ground where the feet found it
            p[2] += self.ground.ground_at(p[0], p[1], i)
        return p

    def _base_target(self, t: float) -> None:
        """Base pose target: the integrated reference + the shift ramp + the per-tick offset (+ roll /
        pitch), with its velocity and acceleration feed-forward, written into the base task in place.

        Sums in Python floats, written into the task's arrays without its set_target checks: the
        numpy sums and concatenates, rpyToMatrix of the yaw, pin.SE3 and set_target cost 31.5 us a
        tick, this 4.2 us (medians, interleaved, one process). With a roll / pitch offset (standing
        attitude manoeuvres, not the trot) pinocchio's RPY Jacobians are used.
        """
        ref = self.reference
        sp, sv, sa = self._shift.evaluate(t, out=self._shift_pva)
        o = self._off
        px, py, pz = ref.position.tolist()
        vx, vy, vz = ref.velocity.tolist()
        ax, ay, az = ref.acceleration.tolist()
        spx, spy, spz = sp.tolist()
        svx, svy, svz = sv.tolist()
        sax, say, saz = sa.tolist()
        task = self.base
        pos = self._pos
        pos[0], pos[1], pos[2] = px + spx + o[0], py + spy + o[1], pz + spz + o[2]
        yaw, wz, dwz = ref.yaw, ref.yaw_rate, ref.yaw_acc
        if self._attitude:
            rp = self._rp
            rpy = np.array([rp[0], rp[1], yaw])
            rpy_d = np.array([rp[2], rp[3], wz])
            rpy_dd = np.array([rp[4], rp[5], dwz])
            R = self._R_att
            R[:] = pin.rpy.rpyToMatrix(rpy)
            J = pin.rpy.computeRpyJacobian(rpy, pin.WORLD)
            Jd = pin.rpy.computeRpyJacobianTimeDerivative(rpy, rpy_d, pin.WORLD)
            w = J @ rpy_d
            dw = J @ rpy_dd + Jd @ rpy_d
            w0, w1, w2 = w.tolist()
            dw0, dw1, dw2 = dw.tolist()
        else:
            R = self._R_yaw
            if yaw != self._R_yaw_of:  # (four 2-D writes, 1.2 us: a straight walk keeps its yaw)
                c, s = math.cos(yaw), math.sin(yaw)
                R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
                self._R_yaw_of = yaw
            w0 = w1 = dw0 = dw1 = 0.0
            w2, dw2 = wz, dwz
        if self.ground is not None:
            R, vz, az, w0, w1, dw0, dw1 = self._ground_target(t, yaw, pos, vz, az, w0, w1, dw0, dw1)
        with task.edit_references() as (tgt, v_ref, a_ref):
            tgt.translation = pos
            tgt.rotation = R
            v_ref[:] = (vx + svx + o[3], vy + svy + o[4], vz + svz + o[5], w0, w1, w2)
            a_ref[:] = (ax + sax + o[6], ay + say + o[7], az + saz + o[8], dw0, dw1, dw2)

    def _mpc_tick(self, t: float, stance) -> None:
        """The MPC planner's part of a tick: solve at its rate, the base target from its prediction,
        the contact force references from its forces (wbc.mpc.planner)."""
        mpc = self.mpc
        mpc.update(t, stance, [self.trajs[i].p_end if self.in_swing[i] else None for i in range(4)])
        tg = mpc.body_target(t)
        with self.base.edit_references() as (tgt, v_ref, a_ref):
            tgt.translation = tg.pos
            tgt.rotation = tg.rot
            v_ref[:] = tg.vel
            a_ref[:] = tg.acc
        for i, c in enumerate(self.contacts):
            c.f_ref[:] = mpc.force(t, i)

    def plan(self, t: float, contact=None) -> None:
        """The planning side of one tick, before the QP: gait phases, base reference, base target,
        swing targets, footholds, contact weights and the contact set.

        Reads the robot's cache of this tick (call ``robot.update(q, v)`` first; :meth:`compute`
        does). In the steady state it creates no arrays: targets are written into the tasks in
        place, the stack and the formulation's contact set change only at a lift-off or a
        touchdown. ``contact``: measured contact flags per foot (early / late touchdown), or None.
        """
        r = self.robot
        dt = self.dt if self.t_last is None else max(t - self.t_last, 1e-6)
        self.t_last = t
        st = self.scheduler.update(t, contact)
        self.reference.step(dt)
        if self.mpc is not None:
            self._mpc_tick(t, st.stance)
        else:
            self._base_target(t)
        stance = st.stance.tolist()
        t_in = st.time_in_phase.tolist()
        t_left = st.time_left.tolist()
        ramp = self.ramp
        mask = 0
        for i in range(4):
            if self.overrides[i] is not None:
                if self._override_tick(i, t, contact):
                    mask |= 1 << i
                continue
            if stance[i]:
                if self.in_swing[i]:
                    if self.ground is not None:
                        self.ground.touchdown(i, r.frame_position(self.feet[i]))
                    self.stack.remove(self.swing[i].name)
                    self.in_swing[i] = False
                    self.contact_switches += 1
                self.contacts[i].weight = self.scheduler.ramp_weight(t_in[i], t_left[i], ramp)
                mask |= 1 << i
                continue
            tin = t_in[i]
            traj = self.trajs[i]
            if not self.in_swing[i]:  # lift-off: plan the swing from where the foot is
                self.in_swing[i] = True
                self.contact_switches += 1
                traj.reset(r.frame_position(self.feet[i]), self._foothold(i, st.swing_duration),
                           self.swing_height, st.swing_duration)
                if self.mpc is not None:  # the touchdown point frozen for the swing's last part
                    traj.min_retarget_time = max(0.01, MPC_SWING_FREEZE * st.swing_duration)
                self.stack.add(self.swing[i], self._lv_swing)
                self.swing_t0[i] = t
            elif int(tin / 0.02) != int((tin - dt) / 0.02):  # re-plan the touchdown point every 20 ms
                traj.retarget(self._foothold(i, max(t_left[i], 0.0)), tin)
            task = self.swing[i]
            with task.edit_references() as refs:
                traj.evaluate(tin, out=refs)
        if mask != self._active_mask:
            self._active_mask = mask
            self.formulation.set_contacts([c for i, c in enumerate(self.contacts) if mask >> i & 1])

    def compute(self, t: float, q, v, contact=None) -> ControlOutput:
        """One control tick: the model update (the one Pinocchio pass), :meth:`plan`, the QP."""
        t_tick = time.perf_counter()
        try:
            self.robot.update(q, v)  # the one Pinocchio pass of this tick: planning and the QP both read it
        except InputError:
            return self.controller.compute(t, q, v)  # reports the bad state, safe command
        self.plan(t, contact)
        out = self.controller.compute(t, q, v, updated=True)
        out.step_time_us = (time.perf_counter() - t_tick) * 1e6  # the whole tick: plan + update + QP
        self._last_forces = out.forces
        return out
