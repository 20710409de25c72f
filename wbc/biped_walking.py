"""A walking humanoid: footsteps + DCM plan + swing feet + inverse dynamics on two 6D soles.

Per tick (``compute(t, q, v, contact)``):

1. the velocity command (:class:`~wbc.gaits.command.VelocityCommand`, acceleration limited) is
   stepped; footsteps (:class:`~wbc.gaits.biped_footsteps.FootstepPlanner`) are planned ``horizon``
   steps ahead at every step boundary (and at the start and stop of a walk);
2. the ZMP plan of those steps gives the DCM reference (:class:`~wbc.gaits.dcm.DCMPlan`,
   Englsberger et al. 2015); the measured DCM ``xi = c + c' / w`` is fed back into a ZMP command
   ``p_cmd = p_ref + (1 + k / w) (xi - xi_ref)``, kept inside the current support polygon (less
   ``zmp_margin``; while a sole's force bound is ramped the polygon blends toward the loaded sole,
   :meth:`WalkingController._clamp_zmp`), and the CoM task asks for the LIPM acceleration
   ``w^2 (c - p_cmd)`` horizontally plus the shift of the whole body's ZMP by the centroidal
   angular-momentum rate, ``(-Ldot_y, Ldot_x) / (m z)`` (Ldot of the swing leg's joint
   accelerations in the previous tick's solution, low-passed; without it the swing leg's Ldot
   moved the measured ZMP of G1 by up to 10 cm, onto the sole's toe or heel edge), and holds the
   CoM height;
3. feet: stance soles are :class:`~wbc.tasks.contact.Contact6D` (corner forces in friction
   pyramids: CoP inside the sole, friction and yaw torque limits) whose normal-force bound
   ``weight * f_max`` ramps (smoothstep, over the double support) to zero before a lift-off and up
   from zero after a touchdown; the swing sole is a :class:`~wbc.tasks.frame.FramePoseTask` on a
   :class:`~wbc.gaits.swing.SwingTrajectory` (apex ``swing_height`` above the floor at mid-swing,
   zero velocity and acceleration at lift-off; it lands flat at ``touchdown_depth`` below the floor
   with zero velocity, i.e. it touches the floor just before the end at a few mm/s, and keeps
   descending at 0.05 m/s when it is late) with the yaw on a minimum-jerk quintic;
4. the inverse-dynamics QP (:class:`~wbc.formulations.inverse_dynamics.InverseDynamics`, torque
   limits on) gives tau. ``mode="priority"``: level 0 CoM + pelvis and torso orientation + swing
   sole, level 1 posture + force regularisation (strict priorities); ``mode="equal"``: all on one
   level with weights (``LocomotionGains``-like :class:`WalkingGains`).

Capture steps (Pratt et al. 2006; Englsberger et al. 2015, step adjustment): while standing, when
the measured DCM leaves the support polygon shrunk by ``capture_margin`` (5 cm) the controller
steps (unloading the swing foot over ``capture_unload`` s, a swing of ``capture_t_single`` s, half
the nominal single support) with the foot on the side the DCM moves to (the right one for a
sagittal push), placing the new sole's centre where the DCM is predicted at touchdown with the ZMP
saturated on the stance sole, ``xi_td = p + (xi - p) exp(w t_td)``, then closes the feet; while
walking, the touchdown point of the swing foot is moved by the DCM error predicted at touchdown,
``(xi - xi_ref) exp(w t_left)`` (its part beyond ``step_adjust_deadband``), within the step limits.

Step timing (lift-off gate, in the spirit of Khadiv et al. 2016 and Griffin et al. 2017): the step
location alone cannot absorb a lateral push toward the stance side (G1, 6 cm wide soles: the DCM
goes past the stance sole, the swing foot lands inside it, and the DCM then sits so far toward the
next swing side that even the widest step lands under it, not beyond it). So in the double support
after a touchdown the next lift-off waits while the DCM predicted at that step's touchdown, with
the CoP on the stance sole's inner edge, ``a + (d - a) exp(w T_single)``, lies laterally beyond the
farthest landing less ``lift_gate_margin`` (0.1 m); meanwhile the DCM feedback puts the ZMP on the
far sole's edge and the DCM moves back over the stance foot. At most ``lift_gate_max_delay``
(0.3 s) per step: the sagittal DCM keeps moving forward while the feet stand (a first version that
froze the next swing foot's unloading ramp where it was, instead of starting it over, held 0.85 s
with the ZMP near the stance sole and G1 fell forward; with the restart the hold after the first
push of walk_push is 0.126 s). Nominal walking never triggers it (G1 predicts 0.10 m against 0.29 m).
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
from .gaits.command import VelocityCommand
from .gaits.dcm import DCMPlan, ZmpSegment, dcm_control, lipm_omega
from .gaits.biped_footsteps import LEFT, RIGHT, FootstepPlanner, Step, StepLimits, foot_point, zmp_segments
from .gaits.scheduler import smoothstep5
from .gaits.support import ShrunkPolygon, project_to_polygon, project_to_shrunk, shrunk, support_polygon
from .gaits.swing import SwingTrajectory, quintic_coefficients, quintic_eval
from .model.robot import RobotModel
from .stack import Stack
from .tasks.com import ComTask
from .tasks.contact import Contact6D
from .tasks.frame import FrameOrientationTask, FramePoseTask
from .tasks.posture import PostureTask


@dataclass
class WalkingGains:
    com_kp_z: float = 100.0
    dcm_k: float = 3.0            #: DCM error decay rate k (1/s)
    ori_kp: float = 100.0         #: pelvis and torso orientation
    swing_kp: float = 600.0
    posture_kp: float = 20.0
    posture_weight: float = 1.0
    #: mode "equal" weights (one level); in "priority" mode every level-0 task has weight 1
    com_weight: float = 100.0
    ori_weight: float = 10.0
    swing_weight: float = 100.0
    force_reg: float = 1e-5
    #: angular-momentum feedforward: the CoM acceleration command is offset by the angular-momentum
    #: rate of the swing leg's joint accelerations in the previous tick's solution (low-passed,
    #: ``ldot_tau`` s) so the ZMP of the whole body (not only of the LIPM) sits at the ZMP command;
    #: 0 turns it off
    ldot_ff: float = 1.0
    ldot_tau: float = 0.005


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _yaw_of(R: np.ndarray) -> float:
    return math.atan2(R[1, 0], R[0, 0])


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _check_biped(robot: RobotModel, mode: str, horizon: int) -> None:
    """A ConfigError unless ``robot`` is a floating-base biped profile with two flat soles, ``mode`` is
    "priority" or "equal" and the planning ``horizon`` is at least one step."""
    prof = robot.profile
    if prof is None or not robot.floating_base or len(prof.feet) != 2:
        raise ConfigError(f"robot {robot.name!r} is not a biped profile with 2 feet (a humanoid)")
    if prof.sole is None:
        raise ConfigError(f"robot {robot.name!r} has no soles: walking needs flat feet "
                          "([feet] sole = [lxp, lxn, lyp, lyn] in its profile)")
    if mode not in ("priority", "equal"):
        raise ConfigError(f"mode must be 'priority' or 'equal', got {mode!r}")
    if horizon < 1:
        raise ConfigError(f"horizon must be >= 1 step, got {horizon}")


def _leg_columns(m: pin.Model, feet: list[str]) -> list[np.ndarray]:
    """For each foot frame, the velocity columns of its leg's joints (every joint that supports the
    frame's parent joint, less the universe (0) and the floating base (1)): the leg's share of the
    centroidal momentum matrix A_g."""
    out = []
    for f in feet:
        jid = m.frames[m.getFrameId(f)].parentJoint
        cols = []
        for j in m.supports[jid]:
            if j > 1:  # not the universe (0) nor the floating base (1)
                cols.extend(range(m.joints[j].idx_v, m.joints[j].idx_v + m.joints[j].nv))
        out.append(np.array(cols, dtype=int))
    return out


class WalkingController:
    """Whole-body walking controller for a biped profile with two flat soles (module docstring)."""

    def __init__(self, robot: RobotModel, *, mode: str = "priority", dt: float = 1e-3,
                 gains: WalkingGains | None = None, backend: str = "daqp", max_acc=(0.5, 0.5),
                 max_yaw_acc: float = 1.0, horizon: int = 3, t_single: float | None = None,
                 t_double: float | None = None, swing_height: float | None = None, zmp_margin: float = 0.01,
                 touchdown_depth: float = 0.003, capture_margin: float = 0.05,
                 step_adjust_deadband: float = 0.02, torso_frame: str | None = None, damping: float = 0.0,
                 capture_t_single: float | None = None, capture_unload: float = 0.05,
                 min_sole_gap: float = 0.06, lift_gate_margin: float = 0.1, lift_gate_max_delay: float = 0.3):
        _check_biped(robot, mode, horizon)
        prof = robot.profile
        self.robot, self.dt, self.mode, self.horizon = robot, float(dt), mode, int(horizon)
        self.g = replace(gains) if gains is not None else WalkingGains()
        w = prof.walk
        need = {"step_width", "max_step_length", "max_step_lateral", "max_step_yaw"} - set(w)
        if need:
            raise ConfigError(f"robot {robot.name!r}: its profile's [walk] table lacks {sorted(need)}")
        self._init_feet_and_planner(prof, t_single, t_double, swing_height)
        self._init_step_rules(w, touchdown_depth=touchdown_depth, zmp_margin=zmp_margin,
                              capture_margin=capture_margin, capture_unload=capture_unload,
                              capture_t_single=capture_t_single, step_adjust_deadband=step_adjust_deadband,
                              min_sole_gap=min_sole_gap, lift_gate_margin=lift_gate_margin,
                              lift_gate_max_delay=lift_gate_max_delay)
        self._init_standing(robot, prof, torso_frame)
        self._build_stack(robot, prof, backend, dt, damping)
        self.command = VelocityCommand(max_acc=max_acc, max_yaw_acc=max_yaw_acc)
        self.traj = SwingTrajectory(np.zeros(3), np.zeros(3), self.swing_height, self.planner.t_single)
        self._yaw_c = quintic_coefficients(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
        self._init_state()
        # the velocity columns of each leg's joints (pelvis to sole): the swing leg's share of A_g
        self._leg_cols = _leg_columns(robot.model, self.feet)

    # ------------------------------------------------------------------ construction steps
    def _init_feet_and_planner(self, prof, t_single: float | None, t_double: float | None,
                               swing_height: float | None) -> None:
        """The feet [left, right], their sole rectangle (``sole_centre``: its centre in the foot frame,
        m) and the footstep planner from the profile's ``[walk]`` table (``t_single``, ``t_double``
        and ``swing_height`` override the table's, which default to 0.8 s, 0.2 s and 0.05 m)."""
        w = prof.walk
        self.feet = list(prof.feet)  # [left, right]
        self.sole = prof.sole
        lxp, lxn, lyp, lyn = self.sole
        self.sole_centre = np.array([0.5 * (lxp - lxn), 0.5 * (lyp - lyn)])
        self.planner = FootstepPlanner(
            w["step_width"], t_single or w.get("t_single", 0.8), t_double or w.get("t_double", 0.2),
            StepLimits(w["max_step_length"], w["max_step_lateral"], w["max_step_yaw"]))
        self.swing_height = swing_height if swing_height is not None else w.get("swing_height", 0.05)

    def _init_step_rules(self, w: dict, *, touchdown_depth: float, zmp_margin: float, capture_margin: float,
                         capture_unload: float, capture_t_single: float | None, step_adjust_deadband: float,
                         min_sole_gap: float, lift_gate_margin: float, lift_gate_max_delay: float) -> None:
        """The touchdown, ZMP, capture-step, step-adjustment and lift-off-gate settings (module
        docstring; lengths in m, times in s); ``w`` the profile's ``[walk]`` table."""
        _, _, lyp, lyn = self.sole
        self.touchdown_depth = float(touchdown_depth)
        self.zmp_margin = float(zmp_margin)
        self.capture_margin = float(capture_margin)
        self.capture_unload = float(capture_unload)
        self.capture_t_single = (0.5 * self.planner.t_single if capture_t_single is None
                                 else float(capture_t_single))
        self.step_adjust_deadband = float(step_adjust_deadband)
        #: the narrowest lateral distance of a walking step's touchdown moved by the DCM error from
        #: the stance foot: the nominal width, or a sole's width plus ``min_sole_gap`` between the
        #: soles when that is narrower (G1: 0.12 m for its 0.237 m width; after a lateral push toward
        #: the stance side the swing foot lands under the DCM instead of a full width away). A
        #: standing capture step keeps the nominal width (measured on G1's stand_push: held 2 of 2
        #: with it, fell 3 of 3 with 0.12 m)
        self.min_step_width = min(w["step_width"], (lyp + lyn) + float(min_sole_gap))
        #: lift-off gate (step timing): the double support before a walking step's lift-off is held
        #: while the DCM predicted at that step's touchdown (CoP on the stance sole's inner edge) lies
        #: laterally beyond the farthest landing point (width + max_lateral from the stance foot) less
        #: ``lift_gate_margin``, at most ``lift_gate_max_delay`` s per step (:meth:`_lift_gate`)
        self.lift_gate_margin = float(lift_gate_margin)
        self.lift_gate_max_delay = float(lift_gate_max_delay)
        self._cop_inner = [lyp - self.zmp_margin, lyn - self.zmp_margin]  # CoP reach toward +y, -y
        self.lift_delays = 0.0   # total seconds of lift-off delay (the gate)

    def _init_standing(self, robot: RobotModel, prof, torso_frame: str | None) -> None:
        """The LIPM of the standing configuration: ``mass_g`` = m |g| (N), ``com_height`` (the CoM
        above the soles' mean height, m), ``omega = sqrt(|g| / com_height)`` (1/s); the base and torso
        frames (``torso_frame`` overrides the profile's; a ConfigError when neither names one)."""
        q_stand = robot.standing_configuration()
        robot.update(q_stand, np.zeros(robot.nv))
        self.mass_g = robot.mass * float(np.linalg.norm(robot.gravity))
        foot_z = float(np.mean([robot.frame_position(f)[2] for f in self.feet]))
        self.com_height = float(robot.com[2]) - foot_z
        self.omega = lipm_omega(self.com_height, float(np.linalg.norm(robot.gravity)))
        self.base_frame = prof.base_frame
        self.torso_frame = torso_frame or prof.torso_frame
        if self.torso_frame is None:
            raise ConfigError(f"robot {robot.name!r}: name its torso frame (torso_frame = \"...\" in its "
                              "profile, or torso_frame=)")

    def _build_stack(self, robot: RobotModel, prof, backend: str, dt: float, damping: float) -> None:
        """The two sole contacts (normal-force bound 2 body weights), the CoM, pelvis, torso, swing and
        posture tasks, the stack (level 0 CoM + orientations, the posture on level 1 in "priority"
        mode, all on level 0 in "equal" mode), the inverse-dynamics formulation and its controller.
        Built once; the stack changes only by adding / removing the swing task."""
        g = self.g
        lxp, lxn, lyp, lyn = self.sole
        f_max = 2.0  # the soles' normal-force bound, in body weights
        #: the weak sole's share of the weight is at most its normal-force bound w f_max / (m g)
        self._blend_gain = f_max
        self.contacts = [Contact6D(f, robot, mu=prof.friction, lxp=lxp, lxn=lxn, lyp=lyp, lyn=lyn,
                                   f_max=f_max * self.mass_g, reg_weight=g.force_reg) for f in self.feet]
        eq = self.mode == "equal"
        self.com = ComTask(robot, kp=[0.0, 0.0, g.com_kp_z], kd=[0.0, 0.0, 2 * math.sqrt(g.com_kp_z)],
                           weight=g.com_weight if eq else 1.0)
        self.pelvis = FrameOrientationTask(self.base_frame, robot, name="pelvis", kp=g.ori_kp,
                                           weight=g.ori_weight if eq else 1.0)
        self.torso = FrameOrientationTask(self.torso_frame, robot, name="torso", kp=g.ori_kp,
                                          weight=g.ori_weight if eq else 1.0)
        self.swing = [FramePoseTask(f, robot, name=f"swing:{f}", kp=g.swing_kp,
                                    weight=g.swing_weight if eq else 1.0) for f in self.feet]
        self.posture = PostureTask(robot, kp=g.posture_kp, weight=g.posture_weight)
        self._lv_top, self._lv_post = (0, 0) if eq else (0, 1)
        self.stack = Stack()
        for task in (self.com, self.pelvis, self.torso):
            self.stack.add(task, self._lv_top)
        self.stack.add(self.posture, self._lv_post)
        self.formulation = InverseDynamics(robot, self.stack, list(self.contacts), backend=backend, dt=dt,
                                           regularization=damping)
        self.controller = WholeBodyController(robot, self.formulation)

    def _init_state(self) -> None:
        """The walking state at rest: the soles' floor poses (x, y, yaw) and the virtual body between
        them, no steps, no swing, and a DCM plan that holds the ZMP (and the DCM) at the feet's
        midpoint."""
        self.feet_pose = [self._pose_of(f) for f in self.feet]   # the soles' (x, y, yaw) on the floor
        self._hulls: dict[tuple, ShrunkPolygon] = {}  # shrunk support polygons by margin and poses (_support)
        self.body = np.array([*(0.5 * (self.feet_pose[0][:2] + self.feet_pose[1][:2])),
                              0.5 * (self.feet_pose[0][2] + self.feet_pose[1][2])])
        self.steps: list[Step] = []
        self.walking = False
        self.swinging: int | None = None    # the foot in the air
        self.t_touchdown: list[float | None] = [None, None]
        self.step_count = 0
        self.capture_steps = 0
        self.t_last: float | None = None
        self.p_ref = self._midpoint()
        self.plan = DCMPlan([ZmpSegment(0.0, 1.0, self.p_ref, self.p_ref)], self.omega)
        self.p_cmd = self.p_ref.copy()
        self.xi = self.p_ref.copy()
        self.xi_ref = self.p_ref.copy()
        self.events: list[tuple[float, str, int]] = []  # (t, "lift" | "touch", foot)
        self.ldot = np.zeros(3)   # filtered angular-momentum rate of the swing leg (last solution)

    # ------------------------------------------------------------------ helpers
    def _pose_of(self, frame) -> np.ndarray:
        T = self.robot.frame_placement(frame)
        return np.array([T.translation[0], T.translation[1], _yaw_of(T.rotation)])

    def _midpoint(self) -> np.ndarray:
        return 0.5 * (foot_point(self.feet_pose[0], self.sole_centre) + foot_point(self.feet_pose[1], self.sole_centre))

    def set_command(self, vx: float, vy: float = 0.0, wz: float = 0.0) -> None:
        """Set the walking command (body frame, m/s and rad/s); checked against the step limits."""
        self.planner.check_command(vx, vy, wz)
        self.command.set(vx, vy, wz)

    def _predicted_command(self, t_ahead: float) -> tuple[float, float, float]:
        c = self.command
        out = []
        for j in range(3):
            d = c.target[j] - c.value[j]
            lim = c.max_acc[j] * max(t_ahead, 0.0)
            out.append(float(c.value[j] + max(-lim, min(lim, d))))
        return tuple(out)

    def _command_zero(self) -> bool:
        return not (np.any(self.command.target != 0.0) or np.any(np.abs(self.command.value) > 1e-9))

    # ------------------------------------------------------------------ planning
    def _replan(self, t: float, t_lift: float, swing: int) -> None:
        """Plan the steps from the lift-off at ``t_lift`` of ``swing`` and rebuild the DCM plan."""
        P = self.planner
        cmds = []
        stop = False
        for k in range(self.horizon):
            c = self._predicted_command(t_lift + (k + 0.5) * P.period - t)
            if all(x == 0.0 for x in c) and self._command_zero():
                stop = True
                break
            cmds.append(c)
        self.steps = P.plan(t_lift, self.feet_pose, self.body, swing, cmds, stop=stop)
        self._rebuild_dcm(t)

    def _rebuild_dcm(self, t: float) -> None:
        stand = bool(self.steps) and self.steps[-1].final
        segs = zmp_segments(t, self.p_ref, self.steps, self.feet_pose, self.sole_centre, stand_after=stand)
        self.plan = DCMPlan(segs, self.omega)

    def _start_walk(self, t: float, swing: int, t_lift: float) -> None:
        self.walking = True
        self._replan(t, t_lift, swing)

    # ------------------------------------------------------------------ capture step (standing)
    def _capture(self, t: float, xi: np.ndarray, poly: np.ndarray) -> bool:
        """Start a capture step when the measured DCM is outside the (shrunk) support polygon."""
        inside = project_to_polygon(xi, poly, self.capture_margin)
        if np.linalg.norm(inside - xi) < 1e-9:
            return False
        # step with the foot on the side the DCM leaves to (for a lateral push), else the right foot
        yaw = float(self.body[2])
        lat = -math.sin(yaw) * (xi[0] - self.body[0]) + math.cos(yaw) * (xi[1] - self.body[1])
        swing = LEFT if lat > 0.5 * self.planner.width else RIGHT
        P = self.planner
        t_lift = t + self.capture_unload
        t_sw = self.capture_t_single
        st = self.feet_pose[1 - swing]
        # the ZMP saturates on the stance sole where it is nearest the DCM; the DCM at touchdown is
        # then xi_td = p + (xi - p) e^{w (t_td - t)}: the new sole's centre goes there
        p = project_to_polygon(xi, support_polygon([st], self.sole), self.zmp_margin)
        xi_td = p + (xi - p) * math.exp(self.omega * (t_lift + t_sw - t))
        tgt = self._clip_target(st, swing, xi_td - foot_point(np.array([0.0, 0.0, st[2]]), self.sole_centre))
        self.steps = [Step(swing, self.feet_pose[swing].copy(), tgt, t_lift, t_lift + t_sw,
                           t_lift + t_sw + P.t_double, t_unload=t)]
        t2 = t_lift + t_sw + P.t_double
        self.steps.append(Step(1 - swing, st.copy(), P.closing_target(tgt, 1 - swing), t2, t2 + P.t_single,
                               t2 + P.t_single + P.t_stop, final=True))
        self.walking = True
        self.capture_steps += 1
        self._rebuild_dcm(t)
        return True

    def _clip_target(self, stance_pose, swing: int, xy, min_width: float | None = None) -> np.ndarray:
        """A touchdown pose at ``xy`` (world) for ``swing``, clipped to the step limits around the
        stance foot (forward +-max_length, lateral ``min_width`` (default the step width) .. width +
        max_lateral), yaw of the stance."""
        P = self.planner
        sigma = 1.0 if swing == LEFT else -1.0
        R = _rz(float(stance_pose[2]))[:2, :2]
        d = R.T @ (np.asarray(xy, float) - stance_pose[:2])
        d[0] = min(max(d[0], -P.limits.max_length), P.limits.max_length)
        lat = sigma * d[1]
        lat = min(max(lat, P.width if min_width is None else min_width), P.width + P.limits.max_lateral)
        d[1] = sigma * lat
        p = stance_pose[:2] + R @ d
        return np.array([p[0], p[1], float(stance_pose[2])])

    # ------------------------------------------------------------------ per tick
    def compute(self, t: float, q, v, contact=None) -> ControlOutput:
        """Torques for the measured state; ``contact`` = [left, right] plant contact flags (or None)."""
        r = self.robot
        t_tick = time.perf_counter()
        try:
            r.update(q, v)
        except InputError:
            return self.controller.compute(t, q, v)
        dt = self.dt if self.t_last is None else max(t - self.t_last, 1e-6)
        self.t_last = t
        self.command.step(dt)
        w = self.omega
        com = r.com
        cv = r.com_velocity
        xi = com[:2] + cv[:2] / w
        self.xi = xi
        step = self._phase(t, xi)
        active = self._feet_tick(t, step, xi, contact)
        self.formulation.set_contacts(active)
        self._com_target(t, xi, com, active)
        # ---- pelvis / torso yaw: the mean of the feet's yaw
        yaw, yd, ydd = self._heading(t, step)
        R = _rz(yaw)
        for task in (self.pelvis, self.torso):
            task.set_target(R, velocity=np.array([0.0, 0.0, yd]), acceleration=np.array([0.0, 0.0, ydd]))
        out = self.controller.compute(t, q, v, updated=True)
        if self.g.ldot_ff:
            self._filter_ldot(out, dt)
        out.step_time_us = (time.perf_counter() - t_tick) * 1e6
        return out

    def _phase(self, t: float, xi: np.ndarray) -> Step | None:
        """The tick's step (None while standing): standing, a non-zero command starts a walk and a DCM
        ``xi`` outside the shrunk support polygon a capture step; at the end of a step's double support
        the next one is planned (or, after the final step, the feet close and the ZMP holds at their
        midpoint); in the double support after a touchdown the lift-off gate may hold the next step."""
        if not self.walking:
            if not self._command_zero():
                c = self.command.target
                self._start_walk(t, FootstepPlanner.first_swing(c[1], c[2]), t + self.planner.t_start)
            else:
                poly = support_polygon(self.feet_pose, self.sole)
                self._capture(t, xi, poly)
        step = self.steps[0] if self.walking and self.steps else None
        if step is not None and t >= step.t_end and self.swinging is None:
            self.steps.pop(0)
            self.step_count += 1
            if step.body is not None:
                self.body = step.body.copy()
            if step.final:
                self.walking = False
                self.steps = []
                self.body = np.array([*(0.5 * (self.feet_pose[0][:2] + self.feet_pose[1][:2])),
                                      self.feet_pose[step.swing][2]])
                mid = self._midpoint()
                self.plan = DCMPlan([ZmpSegment(t, t + 1.0, mid, mid)], self.omega)
                step = None
            else:
                self._replan(t, t, step.stance)
                step = self.steps[0] if self.steps else None
        if (step is not None and step.lifted and self.swinging is None and not step.final
                and len(self.steps) > 1 and self.steps[1].body is not None):
            self._lift_gate(t, step, xi)
        return step

    def _feet_tick(self, t: float, step: Step | None, xi: np.ndarray, contact) -> list[Contact6D]:
        """The feet this tick: the swing foot of ``step`` lifts at its lift-off time, a swinging foot
        touches down (a plant contact past 85 % of the swing, or 0.15 s late) or tracks its swing
        trajectory; returns the soles in contact, each with its normal-force weight set
        (:meth:`_contact_weight`)."""
        active = []
        for i, f in enumerate(self.feet):
            c = self.contacts[i]
            if step is not None and i == step.swing and not step.lifted and t >= step.t_lift:
                self._lift(i, step, t)
            if self.swinging == i:
                tin = t - self._t_lift
                T_sw = self._T_sw
                touched = contact is not None and bool(contact[i])
                if (touched and tin >= 0.85 * T_sw) or tin >= T_sw + 0.15:
                    self._touchdown(i, step, t)
                else:
                    self._swing_tick(i, step, tin, T_sw, xi, t)
                    continue
            c.weight = self._contact_weight(i, step, t)
            active.append(c)
        return active

    def _contact_weight(self, i: int, step: Step | None, t: float) -> float:
        """Foot ``i``'s normal-force bound as a share of its full bound, in [0, 1]: it ramps down
        (1 - smoothstep) from the unloading start to the lift-off of the next step that swings it, and
        up (smoothstep) over the double support after its touchdown (the product where both apply)."""
        wgt = 1.0
        nxt = None
        if step is not None:
            if not step.lifted:
                nxt = step                  # waiting for this step's lift-off
            elif len(self.steps) > 1 and not step.final:
                nxt = self.steps[1]         # double support after a touchdown: the next one
        if nxt is not None and i == nxt.swing:
            t0 = nxt.t_unload if nxt.t_unload is not None else nxt.t_lift - self.planner.t_double
            if t >= t0:
                wgt = 1.0 - smoothstep5((t - t0) / max(nxt.t_lift - t0, 1e-3))
        td = self.t_touchdown[i]
        if td is not None:
            u = (t - td) / self.planner.t_double
            if u >= 1.0:
                self.t_touchdown[i] = None
            else:
                wgt = min(wgt, smoothstep5(u)) if nxt is None or i != nxt.swing else smoothstep5(u) * wgt
        return wgt

    def _com_target(self, t: float, xi: np.ndarray, com: np.ndarray, active: list[Contact6D]) -> None:
        """The CoM task's target from the DCM plan at ``t``: the ZMP command of the DCM feedback, clamped
        to the support (:meth:`_clamp_zmp`), gives the LIPM acceleration ``w^2 (c - p_cmd)`` (m/s^2),
        offset by the angular-momentum rate's ZMP shift; the CoM height is held."""
        w = self.omega
        xi_ref, _, p_ref = self.plan.evaluate(t)
        self.xi_ref, self.p_ref = xi_ref, p_ref
        p_cmd, acc = dcm_control(xi, xi_ref, p_ref, com[:2], w, self.g.dcm_k)
        p_cl = self._clamp_zmp(p_cmd, [c.weight if c in active else 0.0 for c in self.contacts])
        self.p_cmd = p_cl
        acc = w * w * (com[:2] - p_cl)
        if self.g.ldot_ff:
            # ZMP of the whole body: p = c - z c''/g + (-Ldot_y, Ldot_x) / (m g); the CoM acceleration
            # that puts it at p_cl given the angular-momentum rate Ldot
            mz = self.mass_g / (w * w)
            acc = acc + self.g.ldot_ff * np.array([-self.ldot[1], self.ldot[0]]) / mz
        self.com.set_target(np.array([com[0], com[1], self.com_height]), velocity=np.zeros(3),
                            acceleration=np.array([acc[0], acc[1], 0.0]))  # (float64 arrays: the 2 us path)

    def _filter_ldot(self, out: ControlOutput, dt: float) -> None:
        """Low-pass (time constant ``ldot_tau``) the swing leg's joint accelerations' share of the
        angular-momentum rate in the solution ``out`` into ``ldot`` (N m): A_g's leg columns times the
        leg's udot (the base, stance leg and arms react to the CoM and orientation tasks, and after a
        push feeding their Ldot back made Talos fall); zero in double support."""
        ld = np.zeros(3)
        if (self.swinging is not None and out.status != "failed" and out.udot is not None
                and np.all(np.isfinite(out.udot))):
            cols = self._leg_cols[self.swinging]
            ld = self.robot.centroidal_matrix[3:6, cols] @ np.asarray(out.udot)[cols]
        a = dt / (self.g.ldot_tau + dt)
        self.ldot += a * (ld - self.ldot)

    def _lift_gate(self, t: float, step: Step, xi: np.ndarray) -> None:
        """Step timing in the double support after ``step``'s touchdown: hold it (shift the end of
        ``step`` and every later step by one tick) while the next swing could not land laterally
        beyond the DCM. The DCM at the lift-off, ``p + (xi - p) e^{w tau}`` (``p`` the last ZMP
        command, ``tau`` to the lift-off), then runs from the stance sole's CoP at its edge toward the
        swing side over the single support, ``d_td = a + (d - a) e^{w T_ss}`` (lateral, from the
        stance sole's centre toward the swing side; ``a`` the CoP's reach); the lift-off waits while
        ``d_td`` exceeds the farthest landing (width + max_lateral) less ``lift_gate_margin``. In the
        held double support the DCM feedback puts the ZMP command on the far sole's edge and the DCM
        moves back over the stance foot (after a lateral push toward the old stance foot)."""
        nxt = self.steps[1]
        if step.gate_delay >= self.lift_gate_max_delay:
            return
        st = self.feet_pose[nxt.stance]
        sigma = 1.0 if nxt.swing == LEFT else -1.0
        w = self.omega
        tau = max(nxt.t_lift - t, 0.0)
        p = np.asarray(self.p_cmd, float)
        xi_l = p + (xi - p) * math.exp(w * tau)
        c = foot_point(st, self.sole_centre)
        R = _rz(float(st[2]))[:2, :2]
        d = sigma * float((R.T @ (xi_l - c))[1])
        a = self._cop_inner[0 if sigma > 0 else 1]
        d_td = a + (d - a) * math.exp(w * (nxt.t_touch - nxt.t_lift))
        P = self.planner
        if d_td <= P.width + P.limits.max_lateral - self.lift_gate_margin:
            return
        # held: the next swing foot's unloading ramp starts over (its full force bound back) and
        # stays frozen while the gate holds
        dt = max(self.dt, t + self.planner.t_double - nxt.t_lift)
        step.gate_delay += dt
        self.lift_delays += dt
        step.t_end += dt
        for s in self.steps[1:]:
            s.t_lift += dt
            s.t_touch += dt
            s.t_end += dt
            if s.t_unload is not None:
                s.t_unload += dt
        self._rebuild_dcm(t)

    def _clamp_zmp(self, p_cmd, weights) -> np.ndarray:
        """``p_cmd`` kept inside the support polygon less ``zmp_margin``. While one sole's
        normal-force bound is ramped (weight ``w < 1``: unloading before a lift-off, loading after a
        touchdown) the polygon blends from the other sole's alone (the support after the lift-off,
        before the touchdown) to the hull of both, ``p = p_strong + lam (p_hull - p_strong)`` with
        ``lam = min(1, w_weak f_max / (m g))`` (the most of the weight the weak sole may carry): the
        ZMP is not asked to sit near a sole that carries (almost) nothing, so it is already inside
        the stance sole when the other lifts (measured on G1 without it: the ZMP on the stance
        sole's inner edge for the first 20 ms of single support)."""
        feet = [i for i in range(2) if weights[i] > 0.0]
        if len(feet) < 2:
            poses = ([self.feet_pose[i] for i in feet]
                     or [self.feet_pose[i] for i in range(2) if self.swinging != i])
            return project_to_shrunk(p_cmd, self._support(poses))
        p_hull = project_to_shrunk(p_cmd, self._support(self.feet_pose))
        strong = 0 if weights[0] >= weights[1] else 1
        lam = min(1.0, self._blend_gain * weights[1 - strong])
        if lam >= 1.0:
            return p_hull
        p_st = project_to_shrunk(p_cmd, self._support([self.feet_pose[strong]]))
        return p_st + lam * (p_hull - p_st)

    def _support(self, poses) -> ShrunkPolygon:
        """support_polygon(poses, sole) shrunk by ``zmp_margin``, kept for the poses' values (the
        soles move only at a touchdown: two hulls a tick were ~25% of the Talos walk's planning
        time, and the shrinking of them ~15% of what was left)."""
        key = (self.zmp_margin, *(float(c) for p in poses for c in p[:3]))
        P = self._hulls.get(key)
        if P is None:
            if len(self._hulls) >= 8:
                self._hulls.clear()
            P = self._hulls[key] = shrunk(support_polygon(poses, self.sole), self.zmp_margin)
        return P

    def _lift(self, i: int, step: Step, t: float) -> None:
        r, f = self.robot, self.feet[i]
        step.lifted = True
        self.swinging = i
        p0 = r.frame_position(f).copy()
        T = max(step.t_touch - t, 0.5 * self.planner.t_single)
        self.traj.reset(p0, [step.target[0], step.target[1], -self.touchdown_depth], self.swing_height, T)
        yaw0 = _yaw_of(r.frame_placement(f).rotation)
        self._yaw_c = quintic_coefficients(yaw0, 0.0, 0.0, yaw0 + _wrap(step.target[2] - yaw0), 0.0, 0.0, T)
        self._t_lift = t
        self._T_sw = T
        self.stack.add(self.swing[i], self._lv_top)
        self.events.append((t, "lift", i))

    def _touchdown(self, i: int, step: Step, t: float) -> None:
        self.stack.remove(self.swing[i].name)
        self.swinging = None
        self.t_touchdown[i] = t
        self.feet_pose[i] = self._pose_of(self.feet[i])
        if step.body is not None:
            # the virtual body follows the landed foot (moved by a step adjustment after a push, or a
            # touchdown off the plan): the next steps are planned around where the robot is, not
            # back toward the path it was pushed off (measured on G1 in walk_push without it: the
            # swing foot sent 0.5 m across from a stance foot that had caught the push)
            step.body = step.body.copy()
            step.body[:2] += self.feet_pose[i][:2] - step.target[:2]
        step.target = self.feet_pose[i].copy()
        self.events.append((t, "touch", i))
        self._rebuild_dcm(t)

    def _heading(self, t: float, step: Step | None) -> tuple[float, float, float]:
        """Pelvis / torso yaw target: a minimum-jerk move from the feet's mean yaw at lift-off to
        their mean after the step, over the step (lift-off to the end of double support)."""
        if step is not None:
            a = self.feet_pose[step.stance][2]
            y0 = a + 0.5 * _wrap(step.start[2] - a)
            y1 = a + 0.5 * _wrap(step.target[2] - a)
            T = step.t_end - step.t_lift
            tau = min(max(t - step.t_lift, 0.0), T)
            c = quintic_coefficients(y0, 0.0, 0.0, y1, 0.0, 0.0, T)
            return quintic_eval(c, tau)
        a, b = self.feet_pose[0][2], self.feet_pose[1][2]
        return a + 0.5 * _wrap(b - a), 0.0, 0.0

    def _swing_tick(self, i: int, step: Step, tin: float, T_sw: float, xi, t: float) -> None:
        # step adjustment: move the touchdown by the DCM error predicted at touchdown (beyond a deadband)
        t_left = T_sw - tin
        if t_left > 0.1:
            e = (xi - self.xi_ref) * math.exp(self.omega * t_left)
            n = float(np.linalg.norm(e))
            if n > self.step_adjust_deadband:
                shift = e * (1.0 - self.step_adjust_deadband / n)
                st = self.feet_pose[step.stance]
                nominal = step.target[:2]
                tgt = self._clip_target(st, i, nominal + shift, self.min_step_width)
                tgt[2] = step.target[2]
                if int(tin / 0.02) != int((tin - self.dt) / 0.02):
                    self.traj.retarget([tgt[0], tgt[1], -self.touchdown_depth], tin)
        p, vel, acc = self.traj.evaluate(tin)
        yaw, yd, ydd = quintic_eval(self._yaw_c, min(tin, T_sw))
        if tin >= T_sw:
            yd = ydd = 0.0
        self.swing[i].set_target(pin.SE3(_rz(yaw), p.copy()), velocity=np.array([vel[0], vel[1], vel[2], 0.0, 0.0, yd]),
                                 acceleration=np.array([acc[0], acc[1], acc[2], 0.0, 0.0, ydd]))
