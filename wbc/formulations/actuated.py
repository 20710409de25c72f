"""Inverse dynamics with a generic actuation map: generalized forces B(q) u instead of S^T tau.

docs/theory.md §5, §11.1: the floating-base equation of motion ``M(q) udot + h(q, u) = S^T tau + J_c^T F`` has
its joint torques entering through the selection matrix S. Thrusters (rotors) do not fit S^T: a rotor
i at point r_i of body j with unit axis a_i produces the wrench (thrust ``b w_i^2`` along a_i at
r_i, reaction drag torque ``-spin_i d w_i^2`` about a_i) whose generalized force is
``J_j(q)^T [b a_i; r_i x (b a_i) - spin_i d a_i] w_i^2``. With ``u = (w_1^2 .. w_n^2, tau_joints)``
the map is linear in u::

    M(q) udot + h(q, udot) = B(q) u,           u_lo <= u <= u_hi  (0 <= w^2 <= w_max^2)

:class:`ActuatedInverseDynamics` solves over ``x = (udot, u)``:

* level "dynamics" (hard): ``[M, -B] x = -h`` and the input bounds (plus optional joint limits),
* the stack's levels: each task's acceleration rows ``J udot = a*`` (``assemble_level(...,
  "acceleration", nv)``) padded with zero columns for u,
* level "effort" (last, tiny weight): ``u = u_ref`` (regularisation: unique u in the leftover freedom),

with :class:`wbc.solvers.hqp.HierarchicalQP`. Internally u is scaled by ``u_scale`` (``u_hi`` where
finite) so that ``w^2 ~ 1e5 .. 1e6`` and ``b ~ 1e-5`` give a well-conditioned problem; results are
returned unscaled.

Spin convention (used by :func:`thruster_map`, the ``[actuation]`` profile table and the MuJoCo
thrusters): ``spin = +1`` means the rotor's angular velocity points along +axis (for an upward
thrust axis: counter-clockwise seen from above); its drag reaction torque on the body is
``-spin d w^2`` about the axis. (:class:`wbc.systems.multirotor.Multirotor` uses FRD, where its
``spin`` is about +z_B = -axis: ``spin_multirotor = -spin``.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pinocchio as pin

from ..certificate import EOM_BASE, EOM_JOINTS, INPUT_BOUNDS, RTOL, Certificate, check, model_certificate
from ..errors import InputError
from ..model.robot import RobotModel
from ..solution import Solution
from ..solvers.hqp import HierarchicalQP, LevelRows
from ..stack import Stack
from .idk import assemble_level

__all__ = ["Thrusters", "thruster_map", "joint_map", "actuation_map", "ActuatedInverseDynamics",
           "ActuatedResult", "thrusters_from_profile"]


@dataclass
class Thrusters:
    """Rotor layout: per rotor the parent joint, hub position and unit axis in that joint's frame.

    ``b`` thrust coefficient (N s^2), ``d`` drag-torque coefficient (N m s^2), ``w_max`` (rad/s);
    inputs are ``w^2`` in ``[0, w_max^2]``.
    """

    joints: np.ndarray  # (n,) pinocchio joint ids
    positions: np.ndarray  # (n, 3)
    axes: np.ndarray  # (n, 3) unit
    spin: np.ndarray  # (n,) +-1
    b: float
    d: float
    w_max: float

    @property
    def n(self) -> int:
        return int(self.positions.shape[0])

    @property
    def u_max(self) -> np.ndarray:
        return np.full(self.n, self.w_max**2)

    def local_wrenches(self) -> np.ndarray:
        """(6, n): wrench [force; torque] per unit w^2 in each rotor's joint frame."""
        W = np.zeros((6, self.n))
        for i in range(self.n):
            a = self.axes[i]
            f = self.b * a
            W[:3, i] = f
            W[3:, i] = np.cross(self.positions[i], f) - self.spin[i] * self.d * a
        return W


def _frame_to_joint(robot: RobotModel, frame) -> tuple[int, pin.SE3]:
    fid = robot.frame_id(frame)
    fr = robot.model.frames[fid]
    if fr.parentJoint == 0:
        raise InputError(f"rotor frame {frame!r} is attached to the universe, not to a body of the robot")
    return int(fr.parentJoint), fr.placement


def make_thrusters(robot: RobotModel, *, frames=None, positions=None, parent=None, axes=None, spin,
                   b: float, d: float, w_max: float) -> Thrusters:
    """Build a :class:`Thrusters` from rotor ``frames`` (names in the model; their origin is the hub,
    positions then are taken from the model) or from ``positions`` (n x 3) in the frame ``parent``
    (a frame name; default the root joint's frame). ``axes``: (n x 3) or one 3-vector in that frame
    (default +z of the parent); ``spin``: n values of +-1."""
    for val, nm in ((b, "b"), (d, "d"), (w_max, "w_max")):
        if not (np.isfinite(val) and val >= 0):
            raise InputError(f"thrusters: {nm} must be finite and >= 0, got {val}")
    if not (b > 0 and w_max > 0):
        raise InputError(f"thrusters: b and w_max must be positive, got b={b}, w_max={w_max}")
    if (frames is None) == (positions is None):
        raise InputError("thrusters: give exactly one of frames (rotor frame names) or positions (n x 3)")
    if frames is not None:
        jp = [_frame_to_joint(robot, f) for f in frames]
        joints = np.array([j for j, _ in jp])
        pos = np.array([P.translation for _, P in jp], dtype=float)
        rots = [P.rotation for _, P in jp]
        n = len(frames)
    else:
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] == 0:
            raise InputError(f"thrusters: positions must be (n, 3), got shape {pos.shape}")
        n = pos.shape[0]
        if parent is None:
            if robot.model.njoints < 2:
                raise InputError("thrusters: the model has no moving body to carry rotors")
            jid, P = 1, pin.SE3.Identity()
        else:
            jid, P = _frame_to_joint(robot, parent)
        joints = np.full(n, jid)
        pos = (P.rotation @ pos.T).T + P.translation
        rots = [P.rotation] * n
    if not np.all(np.isfinite(pos)):
        raise InputError("thrusters: non-finite rotor positions")
    ax = np.array([0.0, 0.0, 1.0]) if axes is None else np.asarray(axes, dtype=float)
    if ax.shape == (3,):
        ax = np.tile(ax, (n, 1))
    if ax.shape != (n, 3):
        raise InputError(f"thrusters: axes must be a 3-vector or ({n}, 3), got shape {ax.shape}")
    nrm = np.linalg.norm(ax, axis=1)
    if np.any(~np.isfinite(nrm)) or np.any(nrm < 1e-9):
        raise InputError("thrusters: rotor axes must be finite, non-zero vectors")
    ax = np.array([R @ (a / k) for R, a, k in zip(rots, ax, nrm)])
    s = np.asarray(spin, dtype=float).reshape(-1)
    if s.shape != (n,) or not np.all(np.isin(s, (-1.0, 1.0))):
        raise InputError(f"thrusters: spin must be {n} values of +1 or -1, got {list(np.atleast_1d(spin))}")
    return Thrusters(joints, pos, ax, s, float(b), float(d), float(w_max))


def thrusters_from_profile(robot: RobotModel, actuation: dict | None = None) -> Thrusters:
    """Thrusters from a profile's ``[actuation]`` table (see ``robots/hector.toml``)::

        type = "multirotor"; b, d, w_max; spin = [...]
        rotor_frames = [...]  or  positions = [[x, y, z], ...] (+ optional frame = "base_link")
        axes = [0, 0, 1] (optional; one axis or one per rotor, in the parent frame)
    """
    act = dict(actuation if actuation is not None else (robot.profile.actuation if robot.profile else {}))
    if not act:
        raise InputError(f"robot {robot.name!r}: its profile has no [actuation] table (rotor layout)")
    missing = [k for k in ("b", "d", "w_max", "spin") if k not in act]
    if missing:
        raise InputError(f"robot {robot.name!r}: [actuation] lacks {missing}")
    return make_thrusters(robot, frames=act.get("rotor_frames"), positions=act.get("positions"),
                          parent=act.get("frame"), axes=act.get("axes"), spin=act["spin"],
                          b=float(act["b"]), d=float(act["d"]), w_max=float(act["w_max"]))


def thruster_map(robot: RobotModel, thrusters: Thrusters | None = None, *, frames=None, positions=None,
                 parent=None, axes=None, spin=None, b=None, d=None, w_max=None) -> np.ndarray:
    """B(q) (nv x n_rotors): generalized force per unit ``w_i^2`` at the robot's current state.

    ``robot.update(q, v)`` must have run (the joint Jacobians come from that pass). For a floating
    base with rotors on the base the columns are the base-frame wrenches (joint rows zero); rotors on
    other bodies (an aerial manipulator's arm) map through ``J_j^T`` of their joint.
    """
    th = thrusters or make_thrusters(robot, frames=frames, positions=positions, parent=parent, axes=axes,
                                     spin=spin, b=b, d=d, w_max=w_max)
    robot._require()
    W = th.local_wrenches()
    B = np.zeros((robot.nv, th.n))
    cache: dict[int, np.ndarray] = {}
    for i, j in enumerate(th.joints):
        J = cache.get(int(j))
        if J is None:
            J = cache[int(j)] = pin.getJointJacobian(robot.model, robot.data, int(j), pin.ReferenceFrame.LOCAL)
        B[:, i] = J.T @ W[:, i]
    return B


def joint_map(robot: RobotModel) -> np.ndarray:
    """S^T (nv x na): joint torques as generalized forces."""
    return robot.S.T.copy()


def actuation_map(robot: RobotModel, thrusters: Thrusters, joints: bool = True) -> np.ndarray:
    """``[B_thrusters(q) | S^T]`` for u = (w^2, tau) (``joints=False``: thrusters only)."""
    B = thruster_map(robot, thrusters)
    if joints and robot.na:
        return np.hstack([B, joint_map(robot)])
    return B


class ActuatedInverseDynamics:
    """Whole-body inverse dynamics over ``x = (udot, u)`` with ``M udot + h = B(q) u``.

    Parameters
    ----------
    robot, stack : the model and the task stack (acceleration rows of its tasks are used).
    B_fn : ``B_fn(robot) -> (nv, m)`` (called after ``robot.update``) or a constant (nv, m) array.
    u_lo, u_hi : input bounds (m,) (scalars broadcast); ``u_hi`` may be inf.
    u_ref : the "effort" level target (default: 0); ``u_weight`` its weight (relative to tasks).
    joint_limits : add the joint position/velocity limits as hard acceleration bounds.
    u_scale : internal input scale (default ``u_hi`` where finite and > 0, else 1).
    """

    def __init__(self, robot: RobotModel, stack: Stack, B_fn: Callable[[RobotModel], np.ndarray] | np.ndarray,
                 u_lo, u_hi, *, u_ref=None, u_weight: float = 1e-6, backend: str = "daqp",
                 damping: float = 0.0, joint_limits: bool = False, u_scale=None):
        self.robot = robot
        self.stack = stack
        if callable(B_fn):
            self.B_fn = B_fn
        else:
            B0 = np.asarray(B_fn, dtype=float)
            if B0.ndim != 2 or B0.shape[0] != robot.nv:
                raise InputError(f"B must be (nv={robot.nv}, m), got shape {B0.shape}")
            self.B_fn = lambda _r, _B=B0: _B
        lo = np.atleast_1d(np.asarray(u_lo, dtype=float))
        hi = np.atleast_1d(np.asarray(u_hi, dtype=float))
        m = max(lo.size, hi.size)
        lo, hi = np.broadcast_to(lo, (m,)).copy(), np.broadcast_to(hi, (m,)).copy()
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
            raise InputError("u_lo / u_hi contain NaN")
        if np.any(lo > hi):
            bad = np.flatnonzero(lo > hi)
            raise InputError(f"input bounds: u_lo > u_hi at inputs {bad.tolist()}")
        self.m = m
        self.u_lo, self.u_hi = lo, hi
        if u_scale is None:
            s = np.where(np.isfinite(hi) & (hi > 0), hi, 1.0)
        else:
            s = np.broadcast_to(np.asarray(u_scale, dtype=float), (m,)).copy()
        if np.any(~np.isfinite(s)) or np.any(s <= 0):
            raise InputError(f"u_scale must be positive and finite, got {s}")
        self.u_scale = s
        self.u_ref = np.zeros(m) if u_ref is None else np.broadcast_to(np.asarray(u_ref, float), (m,)).copy()
        if not np.all(np.isfinite(self.u_ref)):
            raise InputError("u_ref must be finite")
        if not (np.isfinite(u_weight) and u_weight >= 0):
            raise InputError(f"u_weight must be finite and >= 0, got {u_weight}")
        self.u_weight = float(u_weight)
        self.hard = []
        if joint_limits and robot.na:
            from ..tasks.limits import JointLimits, JointVelocityLimits

            self.hard = [JointLimits(robot), JointVelocityLimits(robot)]
        self.solver = HierarchicalQP(backend, damping=damping)
        self.last_B: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.robot.nv + self.m

    def _pad(self, L: LevelRows) -> LevelRows:
        z = lambda A: np.hstack([A, np.zeros((A.shape[0], self.m))])  # noqa: E731
        return LevelRows(L.name, z(L.A), L.b, L.w, z(L.C), L.lo, L.hi, L.eq_names, L.in_names, L.hard)

    def levels(self, dt: float) -> list[LevelRows]:
        r, nv, m = self.robot, self.robot.nv, self.m
        B = np.asarray(self.B_fn(r), dtype=float)
        if B.shape != (nv, m):
            raise InputError(f"B(q) must be (nv={nv}, m={m}), got shape {B.shape}")
        if not np.all(np.isfinite(B)):
            raise InputError("B(q) contains NaN or inf")
        self.last_B = B
        Bs = B * self.u_scale
        A = np.hstack([r.M, -Bs])
        C = np.hstack([np.zeros((m, nv)), np.eye(m)])
        lo, hi = self.u_lo / self.u_scale, self.u_hi / self.u_scale
        in_names = [("input_bounds", slice(0, m))]
        if self.hard:
            Lh = self._pad(assemble_level("limits", [], self.hard, r, dt, "acceleration", nv))
            C = np.vstack([C, Lh.C])
            lo, hi = np.concatenate([lo, Lh.lo]), np.concatenate([hi, Lh.hi])
            in_names += [(nm, slice(sl.start + m, sl.stop + m)) for nm, sl in Lh.in_names]
        dyn = LevelRows("dynamics", A, -r.nle.copy(), np.ones(nv), C, lo, hi,
                        [("equation_of_motion", slice(0, nv))], in_names, hard=True)
        out = [dyn]
        for lv in self.stack.levels:
            out.append(self._pad(assemble_level(lv.name, lv.tasks, lv.constraints, r, dt, "acceleration", nv)))
        if self.u_weight > 0:
            Ae = np.hstack([np.zeros((m, nv)), np.eye(m)])
            out.append(LevelRows("effort", Ae, self.u_ref / self.u_scale, np.full(m, self.u_weight),
                                 np.zeros((0, nv + m)), np.zeros(0), np.zeros(0), [("effort", slice(0, m))]))
        return out

    def solve(self, dt: float = 1e-3) -> Solution:
        """One step at the robot's current (updated) state. (Solved by the reference
        :class:`HierarchicalQP`: its rows, B(q) u, are not a compiled-plan row type.)

        Returns:
            The :class:`~wbc.solution.Solution` with blocks "udot" and "u" and the reference's
            status: "failed" when the hard level's QP fails (no input in bounds satisfies the
            dynamics rows; ``message`` names the level, ``info["hierarchy_failed"]`` is True) or
            the answer fails its certificate.

        Raises:
            InputError: dt not positive."""
        if not dt > 0:
            raise InputError(f"dt must be positive, got {dt}")
        res = self.solver.solve(self.levels(dt), self.n)
        if res.status == "failed":  # (the hard level: info["hierarchy_failed"] says so)
            res.message = f"actuated inverse dynamics: {res.culprit()}"
            res.info["hierarchy_failed"] = True
        x = res.x
        u_qp = x[self.robot.nv:] * self.u_scale
        u = np.clip(u_qp, self.u_lo, self.u_hi)
        sol = res
        sol.values = {"udot": x[:self.robot.nv].copy(), "u": u}
        sol.certificate = self.certificate(sol.udot, u_qp)
        if sol.status in ("solved", "degraded") and not sol.certificate.holds:
            sol.status, sol.message = "failed", sol.certificate.message()
        return sol

    def certificate(self, udot: np.ndarray, u: np.ndarray) -> Certificate:
        """The answer against the model (wbc/certificate.py): ``M u-dot + h - B(q) u`` on the base and
        the joint rows (N, N m; within ``1e-5 + 1e-9 (|M u-dot| + |h| + |B u|)``, B the map of this
        tick) and the input-bound margin ``min(u - u_lo, u_hi - u)`` of the QP's inputs before the
        clip (within ``1e-5 max(1, |u|)``: w^2 ~ 1e5..1e6 is solved scaled by u_scale)."""
        r, B = self.robot, self.last_B
        Mu, Bu = r.M @ udot, B @ u
        res = Mu + r.nle - Bu
        s = float(np.abs(Mu).max() + np.abs(r.nle).max() + (np.abs(Bu).max() if Bu.size else 0.0))
        tol = 1e-5 + RTOL * s
        inf = lambda a: float(np.abs(a).max()) if a.size else 0.0  # noqa: E731
        checks = ([(check(EOM_BASE), inf(res[:r.nb]), tol)] if r.nb else []) + \
            ([(check(EOM_JOINTS), inf(res[r.nb:]), tol)] if r.na else [])
        m = np.minimum(u - self.u_lo, self.u_hi - u)
        checks.append((check(INPUT_BOUNDS), float(m.min()) if m.size else np.inf, 1e-5 * max(1.0, inf(u))))
        return model_certificate(checks)
