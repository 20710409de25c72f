"""Operational space control (OSC) in closed form: end-effector dynamics, hybrid motion/force.

Fixed-base robots, joint dynamics ``M q-ddot + b + g = tau`` (``nle = b + g``). Frame quantities are
LOCAL_WORLD_ALIGNED: the twist w = J q-dot = [v; omega] of the frame origin in world axes, and
``J-dot q-dot`` is Pinocchio's classical frame acceleration at zero q-ddot (``robot.frame_drift``).

**End-effector dynamics** (docs/theory.md §6.3)::

    Lambda w-dot + mu + p = F_e,            tau = J^T F_e
    Lambda = (J M^-1 J^T)^-1
    mu     = Lambda J M^-1 b - Lambda J-dot q-dot
    p      = Lambda J M^-1 g

so the OSC law ``tau* = J^T (Lambda w-dot* + mu + p)`` gives the frame the acceleration w-dot*, with

    w-dot* = kp E (chi* (-) chi) + kd (w* - w) + w-dot*(t)

Here chi* (-) chi = [r* - r; log(C* C^T)] (world-frame position error and rotation vector of the
rotation difference, docs/theory.md §3.4), for which E = I with the world-aligned angular velocity.
Near a singularity J M^-1 J^T loses rank; :func:`operational_space_quantities` inverts it with a
damped eigen-inverse ``Lambda = V diag(s / (s^2 + lambda^2)) V^T`` (the damped least squares of
docs/theory.md §3.1 applied to the SPD matrix), which stays SPD and bounded (<= 1 / (2 lambda)).

**Redundancy, dynamically consistent nullspace.** With ``Jbar = M^-1 J^T Lambda`` (the
inertia-weighted generalized inverse) the torque ``N^T tau0`` with ``N^T = I - J^T Jbar^T`` does
not change the task acceleration: ``J M^-1 N^T = J M^-1 - Lambda^-1 Lambda J M^-1 = 0`` (exact for
an undamped Lambda). The controllers use ``tau0 = M (Kp_q (q0 - q) - Kd_q q-dot) + nle``: the
posture PD as an acceleration, plus the nullspace part of b + g, which ``J^T (mu + p)`` alone does
not compensate on a redundant arm (``J^T p + N^T g = g``).

**Hybrid motion/force control** (docs/theory.md §6.5, selection matrices)::

    F_c + Lambda w-dot + mu + p = F_e
    tau* = J^T (Lambda S_M w-dot* + S_F F_c + mu + p)
    S_M = blockdiag(C^T Sigma_p C, C^T Sigma_r C),  S_F = blockdiag(C^T (I - Sigma_p) C, C^T (I - Sigma_r) C)

C is the rotation from the inertial frame to the contact frame (a world vector x has contact
coordinates C x); Sigma = diag(sigma) with sigma_i = 1 for a motion-controlled axis, 0 for a
force-controlled one. :class:`HybridForceMotion` adds PI feedback on the measured contact force.

The stack of acceleration tasks solved as a hierarchy is
:class:`~wbc.formulations.multi_objective.MultiObjectiveOSC` (a formulation: it returns a
:class:`~wbc.solution.Solution`).

**Compliance** (docs/theory.md §6.8): :func:`compliance_equilibrium`.
"""

from __future__ import annotations

import numpy as np

from .._validate import matrix, per_axis, vector
from ..errors import InputError, ModelError
from ..model.robot import RobotModel
from ..tasks.frame import as_se3, pose_error
from .joint_space import clip_torque


# ---------------------------------------------------------------------- helpers
def require_fixed_base(robot: RobotModel, who: str) -> None:
    """A :class:`~wbc.errors.ModelError` naming ``who`` unless ``robot`` has a fixed base."""
    if robot.floating_base:
        raise ModelError(f"{who} is written for fixed-base robots; {robot.name!r} has a floating base")


def damped_spd_inverse(A: np.ndarray, damping: float) -> np.ndarray:
    """V diag(s / (s^2 + damping^2)) V^T for a symmetric positive (semi)definite A = V diag(s) V^T."""
    A = 0.5 * (A + A.T)
    s, V = np.linalg.eigh(A)
    s = np.maximum(s, 0.0)
    if damping > 0:
        inv = s / (s * s + damping * damping)
    else:
        if s.min(initial=1.0) <= 0:
            raise ModelError("J M^-1 J^T is singular; use damping > 0")
        inv = 1.0 / s
    return (V * inv) @ V.T


def operational_space_quantities(robot: RobotModel, frame, damping: float = 1e-6
                                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Lambda, mu, p, J) of ``frame`` at the robot's updated state (docs/theory.md §6).

    Lambda = (J M^-1 J^T)^-1 (damped eigen-inverse, ``damping`` = lambda), mu = Lambda J M^-1 b
    - Lambda J-dot q-dot, p = Lambda J M^-1 g; J is the 6 x nv LOCAL_WORLD_ALIGNED Jacobian.
    """
    require_fixed_base(robot, "operational_space_quantities")
    J = robot.frame_jacobian(frame)
    M = robot.M
    L = np.linalg.cholesky(M)
    # M^-1 [J^T, b, g] with one factorization
    rhs = np.column_stack([J.T, robot.b, robot.g])
    X = np.linalg.solve(L.T, np.linalg.solve(L, rhs))
    MinvJT, Minvb, Minvg = X[:, :6], X[:, 6], X[:, 7]
    Lam = damped_spd_inverse(J @ MinvJT, damping)
    mu = Lam @ (J @ Minvb - robot.frame_drift(frame))
    p = Lam @ (J @ Minvg)
    return Lam, mu, p, J.copy()


def nullspace_transpose(robot: RobotModel, J: np.ndarray, Lambda: np.ndarray) -> np.ndarray:
    """N^T = I - J^T Jbar^T with the dynamically consistent inverse Jbar = M^-1 J^T Lambda."""
    JbarT = Lambda @ np.linalg.solve(robot.M, J.T).T  # Lambda J M^-1 (M symmetric)
    return np.eye(robot.nv) - J.T @ JbarT


def compliance_equilibrium(Kp, K_A, x_d, x_e) -> tuple[np.ndarray, np.ndarray]:
    """Equilibrium of PD + gravity compensation against an elastic environment (docs/theory.md §6.8).

    The controller's spring Kp (x_d - x) balances the environment's h_A = K_A (x - x_e) (the
    force the robot exerts on the environment; x_e its rest position), so::

        x_inf   = (I + Kp^-1 K_A)^-1 (x_d + Kp^-1 K_A x_e)
        h_A_inf = (I + K_A Kp^-1)^-1 K_A (x_d - x_e)          (= K_A (x_inf - x_e))

    Some texts print ``(I - Kp^-1 K_A)^-1`` in x_inf; the plus sign is the one that balances
    Kp (x_d - x) = K_A (x - x_e) and agrees with its h_A_inf. ``Kp`` and ``K_A``: matrices, or
    vectors/scalars for diagonal ones.
    """
    x_d = np.atleast_1d(np.asarray(x_d, dtype=float))
    x_e = np.atleast_1d(np.asarray(x_e, dtype=float))
    n = x_d.size

    def mat(K, name):
        K = np.asarray(K, dtype=float)
        if K.ndim <= 1:
            K = np.diag(np.broadcast_to(K, (n,)).astype(float))
        return matrix(K, (n, n), name)

    Kp, K_A = mat(Kp, "Kp"), mat(K_A, "K_A")
    KpiKA = np.linalg.solve(Kp, K_A)
    I = np.eye(n)
    x_inf = np.linalg.solve(I + KpiKA, x_d + KpiKA @ x_e)
    h_inf = np.linalg.solve(I + K_A @ np.linalg.inv(Kp), K_A @ (x_d - x_e))
    return x_inf, h_inf


# ---------------------------------------------------------------------- single-frame OSC
class OperationalSpaceController:
    """tau = J^T (Lambda S_M w-dot* + mu + p) + N^T tau0 for one frame (docs/theory.md §6).

    ``kp``, ``kd``: task gains per axis [x y z rx ry rz] (1/s^2, 1/s; scalar or 6-vector; kd
    defaults to 2 sqrt(kp)). ``posture_kp``, ``posture_kd``: the nullspace posture PD (1/s^2, 1/s)
    towards ``posture_target`` (default ``robot.q0``). ``damping``: lambda of the damped Lambda.
    ``selection``: None (all six axes), a 6-mask of motion-controlled axes, or a 6 x 6 S_M.
    ``clip``: clip to ``robot.tau_limit`` (``last_clipped``, ``saturated`` record it).

    Call ``robot.update(q, v)`` first, or pass ``q=``, ``v=`` to :meth:`compute`.
    """

    def __init__(self, robot: RobotModel, frame, kp=400.0, kd=None, posture_kp=25.0, posture_kd=None,
                 damping: float = 1e-6, selection=None, *, posture_target=None, clip: bool = True):
        require_fixed_base(robot, type(self).__name__)
        self.robot = robot
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.kp = per_axis(kp, 6, "kp")
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else per_axis(kd, 6, "kd")
        n = robot.nv
        self.posture_kp = per_axis(posture_kp, n, "posture_kp")
        self.posture_kd = 2.0 * np.sqrt(self.posture_kp) if posture_kd is None else per_axis(posture_kd, n, "posture_kd")
        self.posture_target = robot.q0.copy() if posture_target is None else vector(posture_target, robot.nq, "posture_target").copy()
        if not (np.isfinite(damping) and damping >= 0):
            raise InputError(f"damping must be >= 0, got {damping}")
        self.damping = float(damping)
        self.S_M = self._selection(selection)
        self.clip = bool(clip)
        self.tau_limit = np.asarray(robot.tau_limit, dtype=float).copy()
        self.last_clipped = np.zeros(n, dtype=bool)
        self.saturated = False
        # diagnostics of the last compute()
        self.error = np.zeros(6)
        self.acc_des = np.zeros(6)
        self.Lambda = self.mu = self.p = self.J = self.NT = None
        self.tau_task = np.zeros(n)
        self.tau_null = np.zeros(n)

    @staticmethod
    def _selection(selection) -> np.ndarray:
        if selection is None:
            return np.eye(6)
        a = np.asarray(selection)
        if a.shape == (6,):
            return np.diag(a.astype(bool).astype(float))
        return matrix(a, (6, 6), "selection").copy()

    def _prepare(self, q, v):
        if q is not None or v is not None:
            if q is None or v is None:
                raise InputError("pass both q and v (or neither, after robot.update)")
            self.robot.update(q, v)
        r = self.robot
        self.Lambda, self.mu, self.p, self.J = operational_space_quantities(r, self.frame_id, self.damping)
        self.NT = nullspace_transpose(r, self.J, self.Lambda)

    def desired_acceleration(self, pose_ref, twist_ref=None, acc_ref=None) -> np.ndarray:
        """w-dot* = kp (chi* (-) chi) + kd (w* - w) + w-dot*(t) at the updated state."""
        r = self.robot
        T = r.frame_placement(self.frame_id)
        self.error = pose_error(T, as_se3(pose_ref, "OSC pose reference"))
        w_ref = np.zeros(6) if twist_ref is None else vector(twist_ref, 6, "twist_ref")
        a_ref = np.zeros(6) if acc_ref is None else vector(acc_ref, 6, "acc_ref")
        w = self.J @ r.v
        self.acc_des = a_ref + self.kp * self.error + self.kd * (w_ref - w)
        return self.acc_des

    def posture_torque(self) -> np.ndarray:
        """tau0 = M (Kp_q (q0 (-) q) - Kd_q q-dot) + nle (projected by N^T in :meth:`compute`)."""
        r = self.robot
        e = r.difference(r.q, self.posture_target)
        return r.M @ (self.posture_kp * e - self.posture_kd * r.v) + r.nle

    def _finish(self, tau: np.ndarray) -> np.ndarray:
        return clip_torque(self, tau)

    def compute(self, pose_ref, twist_ref=None, acc_ref=None, *, q=None, v=None) -> np.ndarray:
        """Joint torques tracking ``pose_ref`` (SE3 / 4x4) with twist and acceleration feed-forward
        (6-vectors [linear; angular], world axes at the frame origin)."""
        self._prepare(q, v)
        dw = self.desired_acceleration(pose_ref, twist_ref, acc_ref)
        F = self.Lambda @ (self.S_M @ dw) + self.mu + self.p
        self.tau_task = self.J.T @ F
        self.tau_null = self.NT @ self.posture_torque()
        return self._finish(self.tau_task + self.tau_null)


# ---------------------------------------------------------------------- hybrid motion / force
def selection_matrices(C, sigma_p, sigma_r) -> tuple[np.ndarray, np.ndarray]:
    """(S_M, S_F) of docs/theory.md §6 for the contact rotation C (world -> contact coordinates) and the
    motion-axis flags sigma_p, sigma_r (1 = motion-controlled, 0 = force-controlled)."""
    C = matrix(C, (3, 3), "contact rotation C")
    if np.abs(C @ C.T - np.eye(3)).max() > 1e-6 or np.linalg.det(C) < 0:
        raise InputError("contact rotation C is not a rotation matrix")
    Sp = np.diag(np.asarray(sigma_p, dtype=float).reshape(3))
    Sr = np.diag(np.asarray(sigma_r, dtype=float).reshape(3))
    I = np.eye(3)
    S_M = np.zeros((6, 6))
    S_F = np.zeros((6, 6))
    S_M[:3, :3] = C.T @ Sp @ C
    S_M[3:, 3:] = C.T @ Sr @ C
    S_F[:3, :3] = C.T @ (I - Sp) @ C
    S_F[3:, 3:] = C.T @ (I - Sr) @ C
    return S_M, S_F


class HybridForceMotion(OperationalSpaceController):
    """tau = J^T (Lambda S_M w-dot* + S_F F_c + mu + p) + N^T tau0 (docs/theory.md §6).

    ``contact_rotation`` C (world -> contact coordinates; identity for a horizontal table whose
    normal is world z), ``sigma_p`` / ``sigma_r``: motion-controlled contact axes (default: x, y
    translation and all rotations; z force-controlled).

    The commanded contact wrench (world, what the end effector applies to the environment) is::

        F_c = S_F (F* + Kf_p (F* - F_m) + Kf_i int (F* - F_m) dt) - S_F D_f w

    with F* = ``force_ref`` and F_m = ``force_measured`` (3-force or 6-wrench, same convention: the
    wrench the robot applies to the environment, i.e. minus the contact force acting on the
    robot), ``force_kp``, ``force_ki`` dimensionless / 1/s, ``force_damping`` D_f (N s/m, N m s)
    damping the force-controlled axes (they have no motion feedback). The integral is clamped to
    +-``integral_limit`` (N, N m). Call :meth:`reset_integral` when contact is (re)made.
    """

    def __init__(self, robot: RobotModel, frame, kp=400.0, kd=None, posture_kp=25.0, posture_kd=None,
                 damping: float = 1e-6, *, contact_rotation=None, sigma_p=(1, 1, 0), sigma_r=(1, 1, 1),
                 force_kp=0.0, force_ki=0.0, force_damping=0.0, integral_limit=20.0,
                 posture_target=None, clip: bool = True):
        C = np.eye(3) if contact_rotation is None else contact_rotation
        S_M, S_F = selection_matrices(C, sigma_p, sigma_r)
        super().__init__(robot, frame, kp, kd, posture_kp, posture_kd, damping, S_M,
                         posture_target=posture_target, clip=clip)
        self.C = np.asarray(C, dtype=float).copy()
        self.S_F = S_F
        self.force_kp = per_axis(force_kp, 6, "force_kp")
        self.force_ki = per_axis(force_ki, 6, "force_ki")
        self.force_damping = per_axis(force_damping, 6, "force_damping")
        self.integral_limit = per_axis(integral_limit, 6, "integral_limit")
        self.integral = np.zeros(6)
        self.force_cmd = np.zeros(6)

    def reset_integral(self) -> None:
        self.integral[:] = 0.0

    @staticmethod
    def _wrench(x, name) -> np.ndarray:
        a = np.asarray(x, dtype=float).ravel()
        if a.size == 3:
            a = np.concatenate([a, np.zeros(3)])
        return vector(a, 6, name)

    def compute(self, pose_ref, twist_ref=None, acc_ref=None, force_ref=None, force_measured=None,
                dt: float | None = None, *, q=None, v=None) -> np.ndarray:
        self._prepare(q, v)
        r = self.robot
        dw = self.desired_acceleration(pose_ref, twist_ref, acc_ref)
        F_ref = np.zeros(6) if force_ref is None else self._wrench(force_ref, "force_ref")
        Fc = F_ref.copy()
        if force_measured is not None:
            err = F_ref - self._wrench(force_measured, "force_measured")
            Fc += self.force_kp * err
            if dt is not None and np.any(self.force_ki > 0):
                if not dt > 0:
                    raise InputError(f"dt must be positive, got {dt}")
                self.integral = np.clip(self.integral + err * dt, -self.integral_limit, self.integral_limit)
                Fc += self.force_ki * self.integral
        w = self.J @ r.v
        self.force_cmd = self.S_F @ Fc - self.S_F @ (self.force_damping * w)
        F = self.Lambda @ (self.S_M @ dw) + self.force_cmd + self.mu + self.p
        self.tau_task = self.J.T @ F
        self.tau_null = self.NT @ self.posture_torque()
        return self._finish(self.tau_task + self.tau_null)
