"""A stepping quadruped: gait schedule + swing trajectories + Raibert footholds + inverse dynamics.

Per tick (``compute(t, q, v, contact)``):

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
   weight 10 by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from .controller import ControlOutput, WholeBodyController
from .errors import ConfigError
from .formulations.inverse_dynamics import InverseDynamics
from .gaits.command import BaseReference, VelocityCommand
from .gaits.footstep import raibert_target
from .gaits.scheduler import GaitScheduler, make_gait
from .gaits.swing import SwingTrajectory
from .model.robot import RobotModel
from .stack import Stack
from .tasks.contact import PointContact
from .tasks.frame import FramePoseTask, FramePositionTask
from .tasks.posture import PostureTask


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


class LocomotionController:
    """Whole-body locomotion controller for a quadruped profile (feet order FL, FR, HL, HR)."""

    def __init__(self, robot: RobotModel, *, gait: str = "trot", period: float | None = None,
                 duty: float | None = None, swing_height: float | None = None, mode: str = "priority",
                 dt: float = 1e-3, ramp: float = 0.02, gains: LocomotionGains | None = None,
                 backend: str = "daqp", max_acc: tuple[float, float] = (1.0, 1.0),
                 late_touchdown: float | None = None, n_faces: int = 4,
                 touchdown_depth: float = 0.005, priority_levels: int = 2):
        prof = robot.profile
        if prof is None or len(prof.feet) != 4 or not robot.floating_base:
            raise ConfigError(f"robot {robot.name!r} is not a quadruped profile with 4 feet")
        if mode not in ("priority", "equal"):
            raise ConfigError(f"mode must be 'priority' or 'equal', got {mode!r}")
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
        # gait timing scaled to the robot size (equal Froude number to a 0.43 m leg at the preset period)
        sched = make_gait(gait)
        if period is None and sched.name != "stand":
            # capped at 1.1x the preset: on heavy, torque-limited robots (anymal_c) a longer two-leg
            # stance saturated the knees and the robot fell; the preset period trots there
            period = sched.period * min(math.sqrt(max(self.base_height, 0.1) / 0.3), 1.1)
        sch = make_gait(gait, period, duty)
        if late_touchdown is None:  # keep descending up to a third of the swing time past schedule
            late_touchdown = 0.0 if sch.duty >= 1.0 else min(0.33 * sch.swing_duration, 0.5 * sch.stance_duration)
        self.scheduler = GaitScheduler(sch, n_feet=4, max_extension=late_touchdown)
        self.touchdown_depth = touchdown_depth
        # a quarter of the base height, at most 8 cm (higher swings of heavy legs saturate the stance legs)
        self.swing_height = swing_height if swing_height is not None else min(0.25 * self.base_height, 0.08)
        Tb = robot.frame_placement(self.base_frame)
        self.hip_offsets = []
        for f in self.feet:
            p = Tb.actInv(robot.frame_position(f))
            self.hip_offsets.append(np.array([p[0], p[1], 0.0]))
        mass = robot.mass
        mu = prof.friction
        fmax = 2.5 * mass * 9.81
        self.contacts = [PointContact(f, robot, mu=mu, n_faces=n_faces, f_max=fmax,
                                      reg_weight=self.g.force_reg) for f in self.feet]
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
        self.formulation = InverseDynamics(robot, self.stack, list(self.contacts), backend=backend, dt=dt)
        self.controller = WholeBodyController(robot, self.formulation)
        self.command = VelocityCommand(max_acc=max_acc)
        self.reference = BaseReference(q_stand[0], q_stand[1], 0.0, self.base_height, command=self.command)
        self.trajs = [SwingTrajectory(np.zeros(3), np.zeros(3), self.swing_height, 0.1) for _ in self.feet]
        self.in_swing = [False] * 4
        self.swing_t0 = [0.0] * 4
        self.t_last = None
        self.contact_switches = 0
        self._yaw0 = 0.0
        self._target = np.zeros(3)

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

    def set_gait(self, name: str, t: float) -> None:
        self.scheduler.set_gait(name, t)

    # ------------------------------------------------------------------ per tick
    def _base_yaw_rot(self) -> np.ndarray:
        return pin.rpy.rpyToMatrix(0.0, 0.0, self.reference.yaw)

    def _hip_world(self, i: int, q) -> np.ndarray:
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        yaw = math.atan2(R[1, 0], R[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        o = self.hip_offsets[i]
        return np.array([q[0] + c * o[0] - s * o[1], q[1] + s * o[0] + c * o[1], 0.0])

    def _foothold(self, i: int, q, v_world, time_to_td: float) -> np.ndarray:
        st = self.scheduler.state
        p, _ = raibert_target(self._hip_world(i, q), v_world, self.reference.velocity, self.reference.yaw_rate,
                              st.stance_duration, self.base_height, time_to_touchdown=time_to_td,
                              base_position_world=q[:3], max_step=0.5 * self.leg_length, out=self._target)
        # aim slightly below the ground so that touchdown happens (late touchdown keeps descending)
        p[2] = self.robot.profile.foot_radius - self.touchdown_depth
        return p

    def compute(self, t: float, q, v, contact=None) -> ControlOutput:
        r = self.robot
        dt = self.dt if self.t_last is None else max(t - self.t_last, 1e-6)
        self.t_last = t
        st = self.scheduler.update(t, contact)
        self.reference.step(dt)
        ref = self.reference
        # base target
        R = self._base_yaw_rot()
        self.base.set_target(pin.SE3(R, ref.position.copy()),
                             velocity=np.concatenate([ref.velocity, [0.0, 0.0, ref.yaw_rate]]),
                             acceleration=np.concatenate([ref.acceleration, [0.0, 0.0, ref.yaw_acc]]))
        Rb = pin.Quaternion(np.asarray(q[3:7])).toRotationMatrix()
        v_world = Rb @ np.asarray(v[:3])
        # feet: contacts and swing tasks
        r.update(q, v)
        active = []
        for i, f in enumerate(self.feet):
            c = self.contacts[i]
            if st.stance[i]:
                if self.in_swing[i]:
                    self.stack.remove(self.swing[i].name)
                    self.in_swing[i] = False
                    self.contact_switches += 1
                c.weight = self.scheduler.contact_weight(t, i, self.ramp)
                active.append(c)
            else:
                tin = st.time_in_phase[i]
                if not self.in_swing[i]:
                    self.in_swing[i] = True
                    self.contact_switches += 1
                    p0 = r.frame_position(f).copy()
                    pe = self._foothold(i, q, v_world, st.swing_duration)
                    self.trajs[i].reset(p0, pe, self.swing_height, st.swing_duration)
                    self.stack.add(self.swing[i], self._lv_swing)
                    self.swing_t0[i] = t
                elif int(tin / 0.02) != int((tin - dt) / 0.02):
                    pe = self._foothold(i, q, v_world, max(st.time_left[i], 0.0))
                    self.trajs[i].retarget(pe, tin)
                p, vel, acc = self.trajs[i].evaluate(tin)
                self.swing[i].set_target(p, vel, acc)
        self.formulation.set_contacts(active)
        return self.controller.compute(t, q, v)
