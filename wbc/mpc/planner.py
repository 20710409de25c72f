"""The MPC planner of a quadruped: convex MPC at its rate, its prediction and forces for the 1 kHz WBC.

:class:`MPCPlanner` is the planner the :class:`~wbc.quadruped_control.LocomotionController` consults when
built with ``planner="mpc"`` (beside the default Raibert one). Every ``period = 1 / rate`` s it
solves the convex MPC (:mod:`wbc.mpc.convex_mpc`) from the measured state over the gait's contact
schedule; between solves, at every control tick, it gives the whole-body controller:

* the body target: the predicted state at ``t`` (linear interpolation between the prediction
  steps) turned into a base pose (the CoM minus the base-to-CoM offset measured at the solve), its
  velocity, and the acceleration of the step's forces, ``a = sum f / m + g`` and
  ``omega-dot = I_w^-1 sum r x f``: in a flight phase this is the ballistic motion;
* the contact force references ``f_i`` of the step (the QP's ``f_ref``, force_reference="contact"),
  planned under normal-force bounds that follow the QP's contact force ramp (:meth:`MPCPlanner.force_scale`);
* footholds from the predicted velocity at touchdown ``v_td`` (Raibert, with the capture-point
  term of the linear inverted pendulum)::

      p = hip(t_td) + v_td T_st / 2 + sqrt(h / g) (v_td - v_cmd) + 1/2 sqrt(h / g) (v_td x w)

  (:func:`wbc.gaits.raibert.raibert_target` with ``k_v = sqrt(h / g)``, the capture-point offset of
  the velocity error; Raibert 1986, Pratt et al. 2006).

The MPC's reference: from the measured CoM and yaw, the commanded body velocity held over the
horizon (world velocity turning with the commanded yaw rate), the standing CoM height, zero roll and
pitch. The contact schedule: step 0 the scheduler's effective stance (early and late touchdown),
then the gait's scheduled stance at each step's midpoint. Levers: a foot standing since step 0 at
its measured position, a swinging foot at its planned touchdown, later steps at the Raibert point of
the hip there; all about the CoM of the commanded path from the measured state (the reference
without the lead, where the prediction starts): about the led reference every lever was off by the
lead, and at its 0.1 m clip the go2 combined turn pitched -0.055 rad and drifted +22 % in vy.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..gaits.raibert import raibert_target
from ..model.robot import RobotModel
from ..profiles import MPC_KEYS
from . import srb
from .convex_mpc import ConvexMPC, MPCProblem, MPCSolution, MPCWeights
from .record import PredictionLog



@dataclass(frozen=True)
class MPCConfig:
    """``horizon`` steps of ``dt`` s, solved at ``rate`` Hz, with ``weights``. Defaults chosen by
    measurement (benchmarks/RESULTS.md, "Agile quadrupeds (MPC)")."""

    horizon: int = 12
    dt: float = 0.025
    rate: float = 50.0
    weights: MPCWeights = field(default_factory=MPCWeights)

    def __post_init__(self):
        h = self.horizon
        if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1:
            raise ConfigError(f"MPC horizon must be an integer >= 1 step, got {h!r}")
        for k, lo, hi in (("dt", 1e-3, 0.2), ("rate", 1.0, 1000.0)):
            x = getattr(self, k)
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not (lo <= x <= hi):
                raise ConfigError(f"MPC {k} must be a number in [{lo:g}, {hi:g}], got {x!r}")

    @staticmethod
    def from_profile(mpc: dict | None, **overrides) -> "MPCConfig":
        """The profile's ``[mpc]`` table (keys :data:`MPC_KEYS`) with ``overrides`` (None: keep)."""
        d = dict(mpc or {})
        bad = set(d) - MPC_KEYS
        if bad:
            raise ConfigError(f"[mpc] has unknown keys {sorted(bad)}; allowed: {sorted(MPC_KEYS)}")
        d.update({k: v for k, v in overrides.items() if v is not None})
        w = MPCWeights()
        try:
            w = MPCWeights(tuple(d.pop("state_weights", w.q)), float(d.pop("force_weight", w.r)))
        except ValueError as exc:
            raise ConfigError(f"[mpc] {exc}") from None
        return MPCConfig(weights=w, **d)


@dataclass
class _Target:
    """The body target at one tick: base position, rotation, velocity (6, world) and acceleration (6)."""

    pos: np.ndarray
    rot: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


class MPCPlanner:
    """Convex MPC over a locomotion controller's gait (module docstring).

    ``MPCPlanner(robot, scheduler, command, feet, hip_offsets, base_frame, config, mu, n_faces)``:
    the controller's robot, :class:`~wbc.gaits.scheduler.GaitScheduler`, :class:`VelocityCommand`,
    foot frames, hip offsets (base frame, xy) and base frame; ``mu`` the friction coefficient and
    ``n_faces`` the faces of the whole-body QP's pyramids (:func:`wbc.tasks.contact.friction_pyramid`,
    inscribed in the cone: with 4 faces ``|f_x|, |f_y| <= mu cos(pi/4) f_z``). The MPC's pyramid
    ``|f_x|, |f_y| <= mu_mpc f_z`` lies inside the QP's with a 10 % margin for its feedback:
    ``mu_mpc = 0.9 mu cos(pi/4)`` with 4 faces (the same faces), ``0.9 mu cos(pi/n) / sqrt(2)`` else
    (the box's corners inside the n-gon's inscribed circle).
    """

    def __init__(self, robot: RobotModel, scheduler, command, feet, hip_offsets, base_frame: str,
                 config: MPCConfig | None = None, mu: float = 0.6, n_faces: int = 4, ramp: float = 0.0):
        self.robot, self.scheduler, self.command = robot, scheduler, command
        self.feet, self.base_frame = list(feet), base_frame
        self.hip_offsets = [np.asarray(h, dtype=float)[:2].copy() for h in hip_offsets]
        self.config = config or MPCConfig()
        self.body = srb.RigidBody.from_robot(robot)
        q0 = robot.standing_configuration()
        d = robot.model.createData()
        self.com_height = float(pin.centerOfMass(robot.model, d, q0)[2])
        # inside the WBC's own (inscribed) pyramid, with room for its feedback (class docstring); with
        # 0.9 mu (outside the QP's 0.707 mu) a bound's first stance asked the front pair for
        # |f_x| / f_z = 0.63 where the QP could give 0.49: it planned 95 N of the MPC's 213 N
        self.mu = 0.9 * mu * math.cos(math.pi / n_faces) * (1.0 if n_faces == 4 else math.sqrt(0.5))
        self.mpc = ConvexMPC(self.body, self.config.horizon, self.config.dt, self.config.weights, mu=self.mu)
        self.period = 1.0 / self.config.rate
        #: the whole-body QP's contact force ramp [s] (GaitScheduler.ramp_weight): the MPC's normal-force
        #: bounds follow it (:meth:`force_scale`); 0: none
        self.ramp = float(ramp)
        self.solution: MPCSolution | None = None
        self.t_solve = -math.inf
        self.solve_times: list[float] = []
        self.solve_cpu: list[float] = []
        self.failures = 0
        #: every solve's forces and predicted states (wbc.mpc.record), for the run's recording
        self.predictions = PredictionLog()
        self._com_in_base = np.zeros(3)
        self._x0 = np.zeros(srb.NX)
        self._target = _Target(np.zeros(3), np.eye(3), np.zeros(6), np.zeros(6))
        self._foot_out = np.zeros(3)
        #: the controller's integrated base reference (BaseReference; None: the path starts at the
        #: measured CoM) and the largest lead of it over the measured base the MPC follows [m]
        self.base_reference = None
        self.max_lead = 0.1
        self.max_lead_yaw = 0.2

    # ------------------------------------------------------------------ the solve
    def due(self, t: float) -> bool:
        return self.solution is None or t - self.t_solve >= self.period - 1e-9

    def update(self, t: float, stance, landing) -> None:
        """Solve if due (``rate``): ``stance`` the effective stance flags now, ``landing[i]`` the
        planned touchdown point of a swinging foot i (None for a foot in stance)."""
        if not self.due(t):
            return
        r = self.robot
        x0 = srb.state_from_robot(r, self._x0)
        Tb = r.frame_placement(self.base_frame)
        self._com_in_base[:] = Tb.rotation.T @ (r.com - Tb.translation)
        contact = self.contact_schedule(t, stance)
        x_ref = self.reference(x0, self._lead(Tb, float(x0[2])))
        # the levers from the commanded path out of the measured state, not from the led reference:
        # the prediction starts at x0 (module docstring, "Levers")
        levers = self.levers(t, x0, self.reference(x0), contact, landing)
        steps = max(1, int(round((t - self.t_solve) / self.config.dt))) if self.solution is not None else 1
        sol = self.mpc.solve(MPCProblem(x0.copy(), x_ref, contact, levers, float(x0[2]), self.config.dt,
                                        self.force_scale(t, contact)), shift=steps)
        if not sol.ok:
            self.failures += 1
        self.solution, self.t_solve = sol, t
        self.solve_times.append(sol.solve_time_s)
        self.predictions.append(t, sol.forces, sol.states, sol.ok)
        self.solve_cpu.append(sol.solve_cpu_s)

    def contact_schedule(self, t: float, stance) -> np.ndarray:
        """(N x 4) contact flags: step 0 the effective ``stance``, step k the gait's at t + (k + 1/2) dt
        (a pending gait switch honoured: :meth:`GaitScheduler.stance_ahead`)."""
        out = np.empty((self.config.horizon, 4), dtype=bool)
        out[0] = stance
        return self.scheduler.stance_ahead(t, self.config.dt, out)

    def force_scale(self, t: float, contact: np.ndarray) -> np.ndarray | None:
        """(N x 4) the whole-body QP's contact force ramp at each step's midpoint, ``S(since / ramp)
        S(left / ramp)`` (:meth:`GaitScheduler.ramp_weight`: the fraction of f_max a contact may carry),
        so that the MPC plans forces the QP can realise: step 0 from the scheduler's state (actual
        touchdown, scheduled lift-off), step k from the gait's phase at t + (k + 1/2) dt; None without
        a ramp or with all feet always down. Measured (go2 bound 1.0 m/s, ramp 20 ms of a 106 ms
        stance): without it the MPC's f_z summed over the feet averaged 187 N where the QP planned
        155 N (10 s); with it 169 N against 153 N (6 s), and the bound held 10 s (it fell at 3.5 s)."""
        sch = self.scheduler
        pend = sch.pending_switch
        if self.ramp <= 0.0 or (sch.schedule.duty >= 1.0 and (pend is None or pend[1].duty >= 1.0)):
            return None
        dt, r = self.config.dt, self.ramp
        st = sch.state
        w = sch.ramp_weight
        out = contact.astype(float)
        for i in range(4):
            if contact[0, i]:
                out[0, i] = w(float(st.time_in_phase[i]) + 0.5 * dt, float(st.time_left[i]) - 0.5 * dt, r)
        sch.ramp_ahead(t, dt, contact, r, out)  # steps 1..N-1, a pending gait switch honoured
        # the quintic ramp rounds up to 2e-15 above 1 near its end (a go2 trot of period 0.475 s
        # stopped at 0.04 s on ConvexMPC's [0, 1] check)
        return np.minimum(out, 1.0, out=out)

    def _lead(self, Tb, yaw: float) -> tuple[float, float, float]:
        """The integrated reference's lead over the measured base (world xy, and yaw), clipped to
        :attr:`max_lead` m (:attr:`max_lead_yaw` rad): the MPC's reference path starts there, an
        integral action on the velocity error. Past the clip the reference is re-anchored (no wind-up)."""
        ref = self.base_reference
        if ref is None:
            return 0.0, 0.0, 0.0
        ey_aw = math.remainder(ref.yaw - yaw, 2.0 * math.pi)
        if abs(ey_aw) > self.max_lead_yaw:
            ref.yaw -= ey_aw - math.copysign(self.max_lead_yaw, ey_aw)
            ey_aw = math.copysign(self.max_lead_yaw, ey_aw)
        ex, ey = (ref.position[:2] - Tb.translation[:2]).tolist()
        n = math.hypot(ex, ey)
        s = 1.0 if n <= self.max_lead else self.max_lead / n
        if n > self.max_lead:  # the reference is re-anchored to the clip: no wind-up
            self.base_reference.position[0] -= (1.0 - s) * ex
            self.base_reference.position[1] -= (1.0 - s) * ey
        return s * ex, s * ey, ey_aw

    def reference(self, x0: np.ndarray, lead=(0.0, 0.0, 0.0)) -> np.ndarray:
        """(N x 13) reference states at steps 1..N (module docstring), the path shifted by ``lead``
        (x, y, yaw: :meth:`_lead`)."""
        N, dt = self.config.horizon, self.config.dt
        vx, vy, wz = self.command.value.tolist()
        k = np.arange(1, N + 1) * dt
        y0 = float(x0[2]) + lead[2]
        yaw = y0 + wz * k
        X = np.zeros((N, srb.NX))
        X[:, 2] = yaw
        # the world position of a constant body-frame velocity turning at wz (exact planar flow)
        if abs(wz) > 1e-9:
            s0, c0 = math.sin(y0), math.cos(y0)
            sk, ck = np.sin(yaw), np.cos(yaw)
            X[:, 3] = x0[3] + (vx * (sk - s0) + vy * (ck - c0)) / wz
            X[:, 4] = x0[4] + (-vx * (ck - c0) + vy * (sk - s0)) / wz
        else:
            c0, s0 = math.cos(y0), math.sin(y0)
            X[:, 3] = x0[3] + (c0 * vx - s0 * vy) * k
            X[:, 4] = x0[4] + (s0 * vx + c0 * vy) * k
        X[:, 3] += lead[0]
        X[:, 4] += lead[1]
        X[:, 5] = self.com_height
        X[:, 8] = wz
        X[:, 9] = np.cos(yaw) * vx - np.sin(yaw) * vy
        X[:, 10] = np.sin(yaw) * vx + np.cos(yaw) * vy
        X[:, 12] = -srb.G
        return X

    def levers(self, t: float, x0, x_ref, contact, landing) -> np.ndarray:
        """(N x 4 x 3) foot - CoM at each step (module docstring); the CoM is ``x_ref``'s at the
        step's midpoint (at its start, the held lever of a 25 ms step at 0.5 m/s put the prediction
        0.6 rad/s off the nonlinear rigid body's after 0.25 s; tests/test_mpc.py). ``x_ref`` is the
        commanded path from the measured state (:meth:`reference` without a lead): the prediction
        starts at x0, so the led path put every lever off by the lead (0.1 m at the clip)."""
        N = self.config.horizon
        r = self.robot
        com = 0.5 * (np.vstack([x0[3:6], x_ref[:-1, 3:6]]) + x_ref[:, 3:6])  # the step's midpoint
        L = np.zeros((N, 4, 3))
        sc = self.scheduler.schedule
        t_st = sc.stance_duration
        for i in range(4):
            swinging = not contact[0, i]
            pos = landing[i] if swinging else r.frame_position(self.feet[i]).copy()
            for k in range(N):
                if k > 0 and contact[k, i] and not contact[k - 1, i]:  # a touchdown inside the horizon
                    if swinging and pos is not None:
                        swinging = False     # the current swing's planned touchdown point
                    else:
                        pos = self._raibert(x_ref[k - 1], i, t_st)
                if contact[k, i]:
                    if pos is None:
                        pos = self._raibert(x_ref[max(k - 1, 0)], i, t_st)
                    L[k, i] = pos - com[k]
        return L

    def _raibert(self, x: np.ndarray, i: int, t_st: float) -> np.ndarray:
        """The foothold of foot i when the body is at reference state ``x``: hip + v T_st / 2, on the ground."""
        c, s = math.cos(x[2]), math.sin(x[2])
        ox, oy = self.hip_offsets[i]
        p = np.empty(3)
        p[0] = x[3] + c * ox - s * oy + 0.5 * t_st * x[9]
        p[1] = x[4] + s * ox + c * oy + 0.5 * t_st * x[10]
        p[2] = self.robot.profile.foot_radius
        return p

    # ------------------------------------------------------------------ per tick
    def _state_at(self, t: float) -> tuple[np.ndarray, int]:
        """The predicted state at ``t`` (interpolated) and the step index that holds ``t``."""
        sol = self.solution
        s = (t - self.t_solve) / self.config.dt
        k = min(max(int(math.floor(s)), 0), self.config.horizon - 1)
        a = min(max(s - k, 0.0), 1.0)
        return (1.0 - a) * sol.states[k] + a * sol.states[k + 1], k

    def force(self, t: float, i: int) -> np.ndarray:
        """The MPC force of foot ``i`` (world, N) in the step that holds ``t``."""
        _, k = self._state_at(t)
        return self.solution.forces[k, i]

    def body_target(self, t: float) -> _Target:
        """The base target at ``t`` from the prediction (module docstring); arrays reused per call."""
        x, k = self._state_at(t)
        sol, tg = self.solution, self._target
        R = pin.rpy.rpyToMatrix(x[0], x[1], x[2])
        tg.rot[:] = R
        tg.pos[:] = x[3:6] - R @ self._com_in_base
        tg.vel[:3], tg.vel[3:] = x[9:12], x[6:9]
        f = sol.forces[k]
        levers = self._lever_now(k)
        Rz = srb.rot_z(float(sol.states[0, 2]))
        Iw_inv = Rz @ self.mpc._I_inv @ Rz.T
        tg.acc[:3] = f.sum(axis=0) / self.body.mass
        tg.acc[2] -= srb.G
        tg.acc[3:] = Iw_inv @ np.cross(levers, f).sum(axis=0)
        return tg

    def _lever_now(self, k: int) -> np.ndarray:
        """Lever arms of step k of the last solve (foot - predicted CoM), for the angular feed-forward."""
        r = self.robot
        com = self.solution.states[k, 3:6]
        return np.array([r.frame_position(f) - com for f in self.feet])

    def foothold(self, t: float, i: int, time_to_td: float, command_world, yaw_rate: float,
                 stance_duration: float, height: float, max_step: float, ground_z: float) -> np.ndarray:
        """Touchdown point of foot i (world) at ``t``, ``time_to_td`` s before its touchdown, from the
        predicted body velocity at touchdown (module docstring; the horizon's last state beyond it)."""
        x, _ = self._state_at(t + max(time_to_td, 0.0))
        q = self.robot.q
        qx, qy, qz, qw = q[3:7].tolist()
        yaw = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy = self.hip_offsets[i]
        hip = (q[0] + c * ox - s * oy, q[1] + s * ox + c * oy, 0.0)
        p, _ = raibert_target(hip, (x[9], x[10]), command_world, yaw_rate, stance_duration, height,
                              k_v=math.sqrt(height / srb.G), base_position_world=(q[0], q[1]),
                              time_to_touchdown=time_to_td, max_step=max_step, out=self._foot_out)
        p[2] = ground_z
        return p

    def stats(self) -> dict:
        """Solves, failures, solve time (wall and this thread's CPU; median, p99, max; ms), horizon, dt,
        rate (for summary.json)."""
        if not self.solve_times:
            return {"solves": 0, "failures": self.failures}
        out = {"solves": len(self.solve_times), "failures": self.failures}
        for key, xs in (("solve_ms", self.solve_times), ("solve_cpu_ms", self.solve_cpu)):
            ts = sorted(xs)
            p99 = ts[min(len(ts) - 1, int(math.ceil(0.99 * len(ts))) - 1)]
            out.update({f"{key}_median": 1e3 * statistics.median(ts), f"{key}_p99": 1e3 * p99,
                        f"{key}_max": 1e3 * ts[-1]})
        out.update(horizon=self.config.horizon, dt=self.config.dt, rate_hz=self.config.rate)
        return out
