"""Multirotors (and aerial manipulators) in MuJoCo with two controllers (docs/theory.md §11.1).

* :class:`CascadedFlightController`: the textbook loops: position PD -> desired thrust vector ->
  roll/pitch set-points (yaw commanded) -> attitude PD (U2..U4) and U1 -> allocation (mixing,
  saturated) -- :class:`wbc.systems.multirotor.PositionController` on the NED/FRD state converted
  from the Pinocchio state.
* :class:`WholeBodyFlightController`: the same outer position loop gives a desired base pose
  (position target, attitude whose z axis is the desired thrust direction, commanded yaw); a
  :class:`wbc.tasks.FramePoseTask` on the base tracks it through
  :class:`wbc.formulations.actuated.ActuatedInverseDynamics` (``M udot + h = B(q) u`` with
  ``0 <= w^2 <= w_max^2`` hard, joints too for an aerial manipulator). No mixing matrix: the QP
  allocates.

Frames: the Pinocchio / MuJoCo world is z-up and the URDF base frame FLU; the cascaded controller
works in NED / FRD (``diag(1, -1, -1)`` both ways). Set-points here are z-up world positions and a
yaw angle about +z (counter-clockwise).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..closed_loop import LoopOptions, build_plant, check_perturbations, run_loop, seeded_pushes
from ..errors import InfeasibleError, InputError
from ..formulations.actuated import ActuatedInverseDynamics, Thrusters, actuation_map, thrusters_from_profile
from ..model.robot import RobotModel
from ..perturb import Perturbations
from ..stack import Stack
from ..tasks.frame import FramePoseTask
from ..tasks.posture import PostureTask
from .multirotor import AttitudePD, Multirotor, PositionController, rot_to_quat

F = np.diag([1.0, -1.0, -1.0])  # z-up/FLU <-> NED/FRD

__all__ = ["multirotor_from_robot", "ned_state", "CascadedFlightController", "WholeBodyFlightController",
           "FlightGains", "desired_attitude", "fly", "step_metrics"]


@dataclass
class FlightGains:
    pos_kp: float = 4.0
    pos_kd: float = 4.0
    alt_kp: float = 6.25
    alt_kd: float = 5.0
    att_wn: float = 12.0
    yaw_wn: float = 6.0
    att_zeta: float = 0.9
    max_tilt_deg: float = 35.0
    posture_kp: float = 100.0

    @classmethod
    def from_profile(cls, robot: RobotModel, **over) -> "FlightGains":
        g = dict(robot.profile.gains) if robot.profile else {}
        g.update(over)
        bad = [k for k in over if not hasattr(cls, k)]
        if bad:
            raise InputError(f"unknown flight gains {bad}; known: {list(cls.__dataclass_fields__)}")
        return cls(**{k: float(v) for k, v in g.items() if k in cls.__dataclass_fields__})

    @property
    def kp(self) -> np.ndarray:
        return np.array([self.pos_kp, self.pos_kp, self.alt_kp])

    @property
    def kd(self) -> np.ndarray:
        return np.array([self.pos_kd, self.pos_kd, self.alt_kd])


def _require_base_rotors(robot: RobotModel, th: Thrusters) -> None:
    if not robot.floating_base:
        raise InputError(f"robot {robot.name!r} has no floating base: not a multirotor")
    if np.any(th.joints != 1):
        raise InputError("the cascaded controller needs all rotors on the base body")
    if np.any(np.abs(th.axes[:, 2] - 1.0) > 1e-9):
        raise InputError("the cascaded controller (docs/theory.md §11.1 mixing) needs all rotor axes along +z of the base")


def multirotor_from_robot(robot: RobotModel, th: Thrusters | None = None) -> Multirotor:
    """The docs/theory.md §11.1 model of a Pinocchio multirotor: total mass, inertia of the whole model about the
    CoM at the neutral configuration (FRD), rotor positions relative to the CoM (FRD),
    ``spin_FRD = -spin``."""
    th = th or thrusters_from_profile(robot)
    _require_base_rotors(robot, th)
    d = robot.model.createData()
    q = robot.q0.copy()
    q[:7] = [0, 0, 0, 0, 0, 0, 1]
    pin.ccrba(robot.model, d, q, np.zeros(robot.nv))
    Ig = d.Ig  # centroidal inertia, world-aligned at the CoM (base at identity)
    com = d.com[0].copy()
    inertia = F @ np.asarray(Ig.inertia) @ F
    pos = np.array([F @ (p - com) for p in th.positions])
    pos[:, 2] = 0.0
    return Multirotor(float(pin.computeTotalMass(robot.model)), inertia, pos, -th.spin, th.b, th.d, th.w_max,
                      g=float(-robot.gravity[2]), name=robot.name)


def ned_state(robot: RobotModel, q, v, com_offset=np.zeros(3)) -> np.ndarray:
    """Pinocchio (q, v) of the base -> Multirotor state [p_NED, quat C_EB (wxyz), v_FRD, omega_FRD]
    of the point ``com_offset`` (base frame)."""
    R = pin.Quaternion(np.asarray(q[3:7])).normalized().toRotationMatrix()
    p = np.asarray(q[:3]) + R @ com_offset
    vb = np.asarray(v[:3]) + np.cross(v[3:6], com_offset)
    Rn = F @ R @ F
    return np.concatenate([F @ p, rot_to_quat(Rn), F @ vb, F @ np.asarray(v[3:6])])


def desired_attitude(a_des_world, yaw: float, g: float, max_tilt: float) -> tuple[np.ndarray, np.ndarray]:
    """z-up world: thrust direction of ``a_des + g e_z`` (tilt-limited, thrust kept upward) and the
    attitude with that z axis and heading ``yaw`` (x axis in the vertical plane of the heading).
    Returns (R_des, f / m)."""
    f = np.asarray(a_des_world, float) + np.array([0.0, 0.0, g])
    fz = max(f[2], 0.1 * g)
    fh = f[:2]
    mh = fz * np.tan(max_tilt)
    nh = np.linalg.norm(fh)
    if nh > mh:
        fh = fh * (mh / nh)
    f = np.array([fh[0], fh[1], fz])
    z = f / np.linalg.norm(f)
    xc = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    y = np.cross(z, xc)
    y /= np.linalg.norm(y)  # |z x xc| >= cos(max_tilt) > 0
    x = np.cross(y, z)
    return np.column_stack([x, y, z]), f


class CascadedFlightController:
    """docs/theory.md §11.1 cascaded control on the MuJoCo/Pinocchio state: returns rotor w^2 (saturated)."""

    name = "cascaded"

    def __init__(self, robot: RobotModel, thrusters: Thrusters | None = None, gains: FlightGains | None = None):
        self.robot = robot
        self.th = thrusters or thrusters_from_profile(robot)
        self.mr = multirotor_from_robot(robot, self.th)
        self.gains = gains or FlightGains.from_profile(robot)
        g = self.gains
        att = AttitudePD.from_bandwidth(self.mr.inertia, wn=(g.att_wn, g.att_wn, g.yaw_wn),
                                        zeta=(g.att_zeta,) * 3)
        self.pc = PositionController(self.mr, kp=g.kp, kd=g.kd, attitude=att, max_tilt=np.radians(g.max_tilt_deg))
        d = robot.model.createData()
        q = robot.q0.copy()
        q[:7] = [0, 0, 0, 0, 0, 0, 1]
        self.com_offset = pin.centerOfMass(robot.model, d, q).copy()
        self.last_U = np.zeros(4)

    def __call__(self, q, v, p_des, yaw_des: float, v_des=(0, 0, 0)) -> tuple[np.ndarray, np.ndarray]:
        x = ned_state(self.robot, q, v, self.com_offset)
        p_ned = F @ (np.asarray(p_des, float) + self.com_offset)  # target of the CoM (level attitude)
        U = self.pc.virtual_inputs(x, p_ned, -float(yaw_des), v_des=F @ np.asarray(v_des, float))
        self.last_U = U
        return self.mr.allocate(U, mode="clip"), np.zeros(self.robot.na)


class WholeBodyFlightController:
    """Base pose task + actuated inverse dynamics (thrusters and joints in one QP)."""

    name = "qp"

    def __init__(self, robot: RobotModel, thrusters: Thrusters | None = None, gains: FlightGains | None = None,
                 *, backend: str = "daqp", posture: bool = True):
        self.robot = robot
        self.th = thrusters or thrusters_from_profile(robot)
        if not robot.floating_base:
            raise InputError(f"robot {robot.name!r} has no floating base")
        self.gains = g = gains or FlightGains.from_profile(robot)
        base = robot.profile.base_frame if robot.profile and robot.profile.base_frame else robot.frame_names[2]
        wn = np.array([g.att_wn, g.att_wn, g.yaw_wn])
        # pose task: [linear (world); angular (world)]; yaw bandwidth is applied about world z
        kp = np.concatenate([g.kp, wn**2])
        kd = np.concatenate([g.kd, 2 * g.att_zeta * wn])
        # The horizontal position is regulated through the attitude target (a multirotor cannot
        # accelerate sideways without tilting): the QP's base rows are height + attitude (4 rows,
        # matching 4 rotors), plus the arm posture on the same level for an aerial manipulator
        # (otherwise the arm's reaction torques would be spent on the base's horizontal rows).
        # Yaw has the least control authority (drag torques): like the textbook saturated mixing
        # ("yaw is given up first") it is a strictly lower level than height and tilt.
        self.task = FramePoseTask(base, robot, name="base_pose", kp=kp, kd=kd,
                                  mask=[False, False, True, True, True, False])
        self.yaw_task = FramePoseTask(base, robot, name="base_yaw", kp=kp, kd=kd,
                                      mask=[False, False, False, False, False, True])
        self.stack = Stack()
        self.stack.add(self.task, 0)
        self.posture = None
        if posture and robot.na:
            self.posture = PostureTask(robot, kp=g.posture_kp, weight=1.0)
            self.stack.add(self.posture, 0)
        self.stack.add(self.yaw_task, 1)
        na, n = robot.na, self.th.n
        tl = np.asarray(robot.tau_limit, float)
        lo = np.concatenate([np.zeros(n), -tl])
        hi = np.concatenate([self.th.u_max, tl])
        w2h = robot.mass * -robot.gravity[2] / (n * self.th.b)
        u_ref = np.concatenate([np.full(n, w2h), np.zeros(na)])
        self.id = ActuatedInverseDynamics(robot, self.stack, lambda r: actuation_map(r, self.th), lo, hi,
                                          u_ref=u_ref, u_weight=1e-6, backend=backend,
                                          u_scale=np.concatenate([self.th.u_max, np.maximum(tl, 1.0)]))
        self.max_tilt = np.radians(g.max_tilt_deg)
        self.last = None

    def __call__(self, q, v, p_des, yaw_des: float, v_des=(0, 0, 0), dt: float = 1e-3):
        r = self.robot
        r.update(q, v)
        T = r.frame_placement(self.task.frame_id)
        vel = r.frame_velocity(self.task.frame_id)
        g = self.gains
        a_des = g.kp * (np.asarray(p_des, float) - T.translation) + g.kd * (np.asarray(v_des, float) - vel[:3])
        R_des, _ = desired_attitude(a_des, float(yaw_des), float(-r.gravity[2]), self.max_tilt)
        target = pin.SE3(R_des, np.asarray(p_des, float))
        vel_ref = np.concatenate([np.asarray(v_des, float), np.zeros(3)])
        self.task.set_target(target, velocity=vel_ref)
        self.yaw_task.set_target(target, velocity=vel_ref)
        res = self.id.solve(dt)
        self.last = res
        if res.info.get("hierarchy_failed"):  # (no input in bounds meets the dynamics rows)
            raise InfeasibleError(res.message)
        n = self.th.n
        u = res.values["u"]
        return u[:n], u[n:]


def step_metrics(t, y, y0: float, y1: float, t0: float, band: float = 0.05) -> dict:
    """Overshoot (fraction of the step), settling time (last exit of the ``band`` x |step| band,
    from t0) and the final error for a step from y0 to y1 at t0."""
    t, y = np.asarray(t), np.asarray(y)
    sel = t >= t0
    step = y1 - y0
    if abs(step) < 1e-12:
        raise InputError("step_metrics: zero step")
    s = (y[sel] - y0) / step
    over = max(0.0, float(s.max() - 1.0))
    out = np.flatnonzero(np.abs(s - 1.0) > band)
    ts = t[sel]
    settle = float(ts[out[-1] + 1] - t0) if out.size and out[-1] + 1 < ts.size else (
        float("inf") if out.size else 0.0)
    return {"overshoot": over, "settling_time_s": settle, "final_error": float(abs(y[-1] - y1)),
            "rise_10_90_s": _rise(ts, s) }


def _rise(t, s):
    try:
        i10 = np.flatnonzero(s >= 0.1)[0]
        i90 = np.flatnonzero(s >= 0.9)[0]
        return float(t[i90] - t[i10])
    except IndexError:
        return float("inf")


@dataclass
class FlightCommand:
    """One tick's command of a flight controller: joint torques ``tau`` (N m) and rotor squared
    speeds ``thrust`` (rad^2/s^2), with the fields :func:`wbc.closed_loop.run_loop` reads."""

    tau: np.ndarray
    thrust: np.ndarray
    step_time_us: float
    status: str = "solved"
    message: str = ""


class _Flight:
    """The multirotor family of :func:`wbc.closed_loop.run_loop`: ``controller(q, v, p_des, yaw_des)``
    toward ``setpoint(t)`` every ``control_every`` ticks (the command held between), the set-point
    and the rotor speeds per tick; a multirotor does not fall (the run goes to its end)."""

    def __init__(self, robot, controller, setpoint, control_every: int):
        self.robot, self.controller, self.setpoint, self.every = robot, controller, setpoint, control_every
        self.k = 0
        self.out = FlightCommand(np.zeros(robot.na), np.zeros(controller.th.n), 0.0)

    def start(self, rec) -> None:
        self.p_des, self.yaw_des = rec.add("p_des", (3,)), rec.add("yaw_des")
        self.w2 = rec.add("w2", (self.controller.th.n,))

    def control(self, t, q, v, contact) -> FlightCommand:
        self.p_now, self.yaw_now = self.setpoint(t)
        if self.k % self.every == 0:
            t0 = time.perf_counter()
            w2, tau = self.controller(q, v, self.p_now, self.yaw_now)
            self.out = FlightCommand(tau, w2, (time.perf_counter() - t0) * 1e6)
        self.k += 1
        return self.out

    def record(self, k, q, v, out, plant) -> None:
        self.p_des[k], self.yaw_des[k] = self.p_now, self.yaw_now
        self.w2[k] = out.thrust

    def fell(self, q) -> bool:
        return False


def fly(robot: RobotModel, controller, setpoint, duration: float, *, dt: float = 1e-3, q0=None,
        control_every: int = 1, plant=None, log_every: int = 1, perturb: Perturbations | None = None,
        seed: int = 0, progress: bool = False) -> dict:
    """Closed loop in MuJoCo through :func:`wbc.closed_loop.run_loop`.

    Args:
        setpoint: ``setpoint(t) -> (p_des (3, z-up world), yaw_des)``.
        q0: the start configuration (default ``robot.q0`` at ``setpoint(0)``'s position).
        control_every: ticks between controller calls (the command held between).
        plant: a plant with the controller's thrusters (default a new one with ``perturb``).
        log_every: keep every this many ticks in the logs.
        perturb, seed: pushes, sensor noise, latency and plant perturbations (:mod:`wbc.perturb`),
            the seed of the noise.

    Returns:
        Logs: t, q, p (base position), rpy (yaw unwrapped), w2 (rotor squared speeds), p_des,
        yaw_des, step_us; thrust_clips and dt (of the logs).

    Raises:
        InputError: a duration that is not positive."""
    if not duration > 0:
        raise InputError(f"duration must be positive, got {duration}")
    perturb = check_perturbations(perturb, robot)
    if q0 is None:
        p0, _ = setpoint(0.0)
        q0 = robot.q0.copy()
        q0[:3] = p0
    if plant is None:
        plant, q0 = build_plant(robot, perturb, q0, dt, thrusters=controller.th)
    else:
        plant.reset(q0)
    pushes, noise_rng = seeded_pushes([], perturb, duration, seed)
    fam = _Flight(robot, controller, setpoint, control_every)
    res = run_loop(fam, plant, LoopOptions(duration, dt, pushes, perturb, noise_rng, progress=progress))
    a = {k: v[::log_every] for k, v in res.arrays.items()}
    R = [pin.Quaternion(qk[3:7]).normalized().toRotationMatrix() for qk in a["q"]]
    out = {"t": a["t"], "q": a["q"], "p": a["q"][:, :3].copy(), "rpy": np.array([pin.rpy.matrixToRpy(r) for r in R]),
           "w2": a["w2"], "p_des": a["p_des"], "yaw_des": a["yaw_des"], "step_us": a["step_us"]}
    out["rpy"][:, 2] = np.unwrap(out["rpy"][:, 2])
    out["thrust_clips"] = plant.thrust_clips
    out["dt"] = dt * log_every
    return out
