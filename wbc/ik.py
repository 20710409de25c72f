"""Single-frame inverse kinematics, trajectory tracking, nullspace objectives and ellipsoids.

* :func:`iterative_ik` - docs/theory.md §3.4: q <- q + k J^+ (chi* (-) chi(q)), the orientation error the
  rotation vector of the "rotation difference" C* C^T (``pin.log3``), world-aligned Jacobian, damped
  pseudo-inverse steps (docs/theory.md §3.1), joint limits respected by clamping.
* :class:`TrajectoryTracker` - docs/theory.md §3.5: qdot* = J^+ (w*(t) + Kp (chi*(t) (-) chi(q))) for the
  position and the orientation, with a callable reference ``t -> (pose, twist)``.
* Secondary objectives projected in the nullspace (docs/theory.md §3.3): distance from the joint limits
  H(q) = -1/(2n) sum ((q_i - qbar_i) / (q_iM - q_im))^2, manipulability sqrt(det(J J^T)), distance from
  an obstacle, and :func:`nullspace_gradient_step` qdot = J^+ v + (I - J^+ J) k grad H.
* Velocity and force ellipsoids and the manipulability measure (docs/theory.md §2.7).

Everything here works on its own ``pinocchio.Data`` when given a configuration, so it never touches
the per-step cache of :class:`~wbc.model.robot.RobotModel`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pinocchio as pin

from ._validate import vector
from .errors import InputError
from .model.robot import LWA, RobotModel
from .tasks.frame import as_se3, pose_error
from .solvers.closed_form import damped_pinv, pinv

__all__ = [
    "iterative_ik", "TrajectoryTracker", "frame_error",
    "joint_limit_distance", "joint_limit_distance_gradient",
    "manipulability", "manipulability_gradient",
    "obstacle_distance", "obstacle_distance_gradient",
    "nullspace_gradient_step",
    "velocity_ellipsoid", "force_ellipsoid", "manipulability_measure",
]


# ---------------------------------------------------------------------------- helpers




def _fk(robot: RobotModel, data: pin.Data, fid: int, q: np.ndarray, jacobian: bool = True):
    if jacobian:
        pin.computeJointJacobians(robot.model, data, q)  # also runs forward kinematics
    else:
        pin.forwardKinematics(robot.model, data, q)
    T = pin.updateFramePlacement(robot.model, data, fid)
    J = pin.getFrameJacobian(robot.model, data, fid, LWA) if jacobian else None
    return T, J


frame_error = pose_error  # (the one pose error lives with the pose task)


def _clamp(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    off = 7 if robot.floating_base else 0
    lo, hi = robot.q_lower, robot.q_upper
    q[off:] = np.minimum(np.maximum(q[off:], np.where(np.isfinite(lo), lo, -np.inf)),
                         np.where(np.isfinite(hi), hi, np.inf))
    return q


# ---------------------------------------------------------------------------- docs/theory.md §3.4 iterative IK
def iterative_ik(robot: RobotModel, frame: str | int, target, q0, *, tol: float = 1e-6,
                 max_iter: int = 200, step: float = 1.0, damping: float = 1e-6,
                 position_only: bool = False, limits: bool = True,
                 max_step: float | None = 1.0) -> tuple[np.ndarray, bool, int, float]:
    """Iterative inverse kinematics of one frame (docs/theory.md §3.4).

    Repeats ``q <- q (+) step * J^+_lambda (chi* (-) chi(q))`` until ``||chi* (-) chi(q)|| <= tol``,
    with chi* (-) chi = [r* - r; log3(C* C^T)] and J the LOCAL_WORLD_ALIGNED frame Jacobian (the
    rotational rows map qdot to the world angular velocity, whose integral is the rotation vector
    of the rotation difference to first order). ``damping`` is lambda of the damped
    pseudo-inverse J^T (J J^T + lambda^2 I)^-1 (docs/theory.md §3.1); ``max_step`` caps the norm of one
    update (None: no cap), which keeps the first steps of a far target from overshooting;
    ``limits`` clamps the joints into [q_lower, q_upper] after each update.
    ``position_only`` solves for the frame origin only (3 rows).

    Returns ``(q, converged, iterations, error_norm)``.
    """
    fid = robot.frame_id(frame)
    T_star = as_se3(target, "IK target")
    q = vector(q0, robot.nq, "q0").copy()
    if not (tol > 0 and step > 0 and damping >= 0 and max_iter >= 0):
        raise InputError(f"iterative_ik: need tol > 0, step > 0, damping >= 0, max_iter >= 0 "
                         f"(got tol={tol}, step={step}, damping={damping}, max_iter={max_iter})")
    data = robot.model.createData()
    rows = slice(0, 3) if position_only else slice(0, 6)
    if limits:
        q = _clamp(robot, q)
    off, nb = (7 if robot.floating_base else 0), robot.nb
    lo, hi = robot.q_lower, robot.q_upper
    it = 0
    while True:
        T, J = _fk(robot, data, fid, q)
        e = frame_error(T, T_star)[rows]
        err = float(np.linalg.norm(e))
        if err <= tol:
            return q, True, it, err
        if it >= max_iter:
            return q, False, it, err
        Jr = J[rows].copy()
        dq = step * (damped_pinv(Jr, damping) @ e)
        if limits:
            # Joints sitting at a limit that the step would push further out are frozen (their
            # column removed) and the step recomputed, so the others make up for them.
            for _ in range(robot.na):
                qj = q[off:]
                out = ((qj <= lo + 1e-12) & (dq[nb:] < 0)) | ((qj >= hi - 1e-12) & (dq[nb:] > 0))
                if not out.any():
                    break
                Jr[:, nb + np.flatnonzero(out)] = 0.0
                dq = step * (damped_pinv(Jr, damping) @ e)
        if max_step is not None:
            nrm = float(np.linalg.norm(dq))
            if nrm > max_step:
                dq *= max_step / nrm
        q = pin.integrate(robot.model, q, dq)
        if limits:
            q = _clamp(robot, q)
        it += 1


# ---------------------------------------------------------------------------- docs/theory.md §3.5 tracking
class TrajectoryTracker:
    """Kinematic trajectory control of one frame (docs/theory.md §3.5).

    ``reference(t) -> (pose, twist)``: the desired pose (``pin.SE3`` or 4x4) and its world-aligned
    twist [v*; omega*] (6). Each :meth:`velocity` call returns

        qdot* = J^+ ([v*; omega*] + [Kp_P (r* - r); Kp_R log3(C* C^T)])

    (only the 3 position rows when ``position_only``). ``damping`` > 0 uses the damped
    pseudo-inverse. :meth:`run` integrates it (explicit Euler on the manifold) and returns the
    trajectory and the tracking errors.
    """

    def __init__(self, robot: RobotModel, frame: str | int, reference: Callable, *, kp: float = 10.0,
                 kp_rot: float | None = None, damping: float = 0.0, position_only: bool = False):
        if not callable(reference):
            raise InputError("TrajectoryTracker: reference must be a callable t -> (pose, twist)")
        self.robot = robot
        self.fid = robot.frame_id(frame)
        self.reference = reference
        self.kp = float(kp)
        self.kp_rot = float(kp if kp_rot is None else kp_rot)
        if self.kp < 0 or self.kp_rot < 0 or damping < 0:
            raise InputError("TrajectoryTracker: gains and damping must be non-negative")
        self.damping = float(damping)
        self.position_only = position_only
        self._data = robot.model.createData()

    def _reference(self, t: float) -> tuple[pin.SE3, np.ndarray]:
        pose, twist = self.reference(t)
        T = as_se3(pose, "tracking reference pose")
        w = vector(twist, 6, f"reference twist at t={t}")
        return T, w

    def error(self, q, t: float) -> np.ndarray:
        """chi*(t) (-) chi(q): [r* - r; log3(C* C^T)] (6)."""
        T_star, _ = self._reference(t)
        T, _ = _fk(self.robot, self._data, self.fid, vector(q, self.robot.nq, "q"), jacobian=False)
        return frame_error(T, T_star)

    def velocity(self, q, t: float) -> np.ndarray:
        q = vector(q, self.robot.nq, "q")
        T_star, w = self._reference(t)
        T, J = _fk(self.robot, self._data, self.fid, q)
        e = frame_error(T, T_star)
        cmd = w + np.concatenate([self.kp * e[:3], self.kp_rot * e[3:]])
        rows = slice(0, 3) if self.position_only else slice(0, 6)
        Jr = J[rows]
        Jp = damped_pinv(Jr, self.damping) if self.damping > 0 else pinv(Jr)
        return Jp @ cmd[rows]

    def run(self, q0, t0: float, duration: float, dt: float):
        """Integrate qdot* for ``duration`` s; returns (times, qs, errors) with errors (N, 6)."""
        if not (dt > 0 and duration >= 0):
            raise InputError(f"TrajectoryTracker.run: need dt > 0 and duration >= 0 (dt={dt})")
        n = int(round(duration / dt))
        q = vector(q0, self.robot.nq, "q0").copy()
        ts = t0 + dt * np.arange(n + 1)
        qs = np.empty((n + 1, self.robot.nq))
        errs = np.empty((n + 1, 6))
        for i, t in enumerate(ts):
            qs[i] = q
            errs[i] = self.error(q, t)
            if i < n:
                q = pin.integrate(self.robot.model, q, dt * self.velocity(q, t))
        return ts, qs, errs


# ---------------------------------------------------------------------------- docs/theory.md §3.3
def _limited_joints(robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The one-coordinate joints (revolute, prismatic) with a finite range: their index into q past
    the base, their index into v, and the range. An unbounded revolute joint (cos, sin: two
    coordinates, one velocity) has no range and shifts every later q index by one against v."""
    qoff = 7 if robot.floating_base else 0
    first = 2 if robot.floating_base else 1
    pairs = np.array([(jm.idx_q - qoff, jm.idx_v) for jm in robot.model.joints[first:]
                      if jm.nq == 1 and jm.nv == 1], dtype=int).reshape(-1, 2)
    lo, hi = robot.q_lower[pairs[:, 0]], robot.q_upper[pairs[:, 0]]
    keep = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    return pairs[keep, 0], pairs[keep, 1], lo[keep], hi[keep]


def joint_limit_distance(robot: RobotModel, q) -> float:
    """H(q) = -1/(2n) sum_i ((q_i - qbar_i) / (q_iM - q_im))^2 over the joints with finite limits
    (qbar = mid-range). H <= 0, and H = 0 at the middle of every range (docs/theory.md §3.3)."""
    q = vector(q, robot.nq, "q")
    iq, _, lo, hi = _limited_joints(robot)
    if not iq.size:
        return 0.0
    qj = robot.joint_positions(q)[iq]
    u = (qj - 0.5 * (lo + hi)) / (hi - lo)
    return float(-np.sum(u * u) / (2 * iq.size))


def joint_limit_distance_gradient(robot: RobotModel, q) -> np.ndarray:
    """dH/dq as a tangent vector (size nv; zero on the base): -(q_i - qbar_i) / (n (q_iM - q_im)^2)."""
    q = vector(q, robot.nq, "q")
    iq, iv, lo, hi = _limited_joints(robot)
    g = np.zeros(robot.nv)
    if not iq.size:
        return g
    qj = robot.joint_positions(q)[iq]
    g[iv] = -(qj - 0.5 * (lo + hi)) / (iq.size * (hi - lo) ** 2)
    return g


def manipulability(J) -> float:
    """w = sqrt(det(J J^T)) (docs/theory.md §3.3, §2.7), computed as the product of the singular values
    (0 when J has more rows than columns or is rank deficient)."""
    J = np.asarray(J, dtype=float)
    if J.ndim != 2 or not np.all(np.isfinite(J)):
        raise InputError(f"manipulability: J must be a finite matrix, got shape {J.shape}")
    if J.shape[0] > J.shape[1]:
        return 0.0
    return float(np.prod(np.linalg.svd(J, compute_uv=False)))


def manipulability_gradient(robot: RobotModel, frame: str | int, q, *, position_only: bool = False,
                            eps: float = 1e-6) -> np.ndarray:
    """Numerical gradient (central differences on the tangent space, size nv) of the
    manipulability of the frame's world-aligned Jacobian (position rows only if ``position_only``)."""
    q = vector(q, robot.nq, "q")
    fid = robot.frame_id(frame)
    data = robot.model.createData()
    rows = slice(0, 3) if position_only else slice(0, 6)
    g = np.zeros(robot.nv)
    for i in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[i] = eps
        _, Jp = _fk(robot, data, fid, pin.integrate(robot.model, q, dq))
        wp = manipulability(Jp[rows])
        _, Jm = _fk(robot, data, fid, pin.integrate(robot.model, q, -dq))
        wm = manipulability(Jm[rows])
        g[i] = (wp - wm) / (2 * eps)
    return g


def _frame_point_and_jacobian(robot: RobotModel, fid: int, q):
    if q is None:
        return robot.frame_position(fid), robot.frame_jacobian(fid)[:3]
    data = robot.model.createData()
    T, J = _fk(robot, data, fid, vector(q, robot.nq, "q"))
    return T.translation, J[:3]


def obstacle_distance(robot: RobotModel, frame: str | int, point, q=None) -> float:
    """H = ||p(q) - o||, the distance of the frame origin from an obstacle point o (docs/theory.md §3.3).
    With ``q`` None the robot's current (updated) state is used."""
    o = vector(point, 3, "obstacle point")
    p, _ = _frame_point_and_jacobian(robot, robot.frame_id(frame), q)
    return float(np.linalg.norm(p - o))


def obstacle_distance_gradient(robot: RobotModel, frame: str | int, point, q=None) -> np.ndarray:
    """dH/dq = (p - o)^T J_P / ||p - o|| (size nv)."""
    o = vector(point, 3, "obstacle point")
    p, Jp = _frame_point_and_jacobian(robot, robot.frame_id(frame), q)
    d = p - o
    n = float(np.linalg.norm(d))
    if n == 0.0:
        raise InputError("obstacle_distance_gradient: the frame is at the obstacle point (gradient undefined)")
    return (d / n) @ Jp


def nullspace_gradient_step(J, grad, k: float, v=None, *, rtol: float = 1e-10) -> np.ndarray:
    """qdot = J^+ v + (I - J^+ J) k grad (docs/theory.md §3.3, qdot_d = k (dH/dq)^T, k > 0 ascends H).

    The secondary motion lies in the nullspace of J: J qdot = J J^+ v (= v when v is in the range
    of J), whatever the gradient, and dH/dt gains k grad^T (I - J^+ J) grad >= 0.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 2 or not np.all(np.isfinite(J)):
        raise InputError(f"nullspace_gradient_step: J must be a finite matrix, got shape {J.shape}")
    n = J.shape[1]
    grad = vector(grad, n, "gradient")
    v = np.zeros(J.shape[0]) if v is None else vector(v, J.shape[0], "task velocity v")
    Jp = pinv(J, rtol)
    return Jp @ v + float(k) * (grad - Jp @ (J @ grad))


# ---------------------------------------------------------------------------- docs/theory.md §2.7
def velocity_ellipsoid(J) -> tuple[np.ndarray, np.ndarray]:
    """E_v = {v : v^T (J J^T)^-1 v = 1}, the image of the unit ball ||qdot|| = 1 (docs/theory.md §2.7).

    Returns (directions, lengths): the columns of ``directions`` (m x m, the left singular vectors
    U of J) are the principal axes, ``lengths`` (m) the semi-axis lengths sigma_i (0 for the
    directions J cannot produce)."""
    J = np.asarray(J, dtype=float)
    if J.ndim != 2 or not np.all(np.isfinite(J)):
        raise InputError(f"velocity_ellipsoid: J must be a finite matrix, got shape {J.shape}")
    U, s, _ = np.linalg.svd(J, full_matrices=True)
    lengths = np.zeros(J.shape[0])
    lengths[: s.size] = s
    return U, lengths


def force_ellipsoid(J) -> tuple[np.ndarray, np.ndarray]:
    """E_F = {F : F^T (J J^T) F = 1}, the forces balanced by unit joint torques ||tau|| = 1 with
    tau = J^T F (docs/theory.md §2.7). Same axes as the velocity ellipsoid, semi-axis lengths 1 / sigma_i
    (inf along directions J cannot produce: forces there cost no torque)."""
    U, s = velocity_ellipsoid(J)
    with np.errstate(divide="ignore"):
        lengths = np.where(s > 0, 1.0 / np.where(s > 0, s, 1.0), np.inf)
    return U, lengths


def manipulability_measure(J) -> float:
    """w(q) = sqrt(det(J J^T)) = prod sigma_i, proportional to the volume of the velocity
    ellipsoid (docs/theory.md §2.7); |det J| for a square J."""
    return manipulability(J)
