"""Floating-base dynamics in closed form: support-consistent projection, impacts, multi-objective OSC.

Notation (docs/theory.md §5): u = generalized velocity (Pinocchio's v), nv = nb + na, S = [0 I] the
actuation selection, h = b + g (Pinocchio's ``nle``), J_c (m x nv) the stacked contact Jacobians,
J-dot_c u their drift. The equations of motion with hard contacts are::

    M u-dot + h = S^T tau + J_c^T F,        J_c u-dot + J-dot_c u = 0

where, in wbc's convention (the same as :class:`~wbc.formulations.inverse_dynamics.InverseDynamics`
and Pinocchio's ``lambda_c``), **F is the force the ground applies on the robot**. The textbook
F_c (docs/theory.md §5.4) is written with the opposite sign (the force the robot applies
on the ground, i.e. the multiplier of the KKT system [M J_c^T; J_c 0]):

    F_c(textbook) = Lambda_c (J_c M^-1 (S^T tau - b - g) + J-dot_c u) = -F,   Lambda_c = (J_c M^-1 J_c^T)^-1

Dynamically consistent contact nullspace (docs/theory.md §5)::

    N_c = I - M^-1 J_c^T Lambda_c J_c,     J_c N_c = 0,    N_c^T M = M N_c,
    N_c^T (M u-dot + b + g) = N_c^T S^T tau                      (the contact forces drop out)

Floating-base inverse dynamics (docs/theory.md §6)::

    tau* = (N_c^T S^T)^+ N_c^T (M u-dot + b + g) + Null(N_c^T S^T) tau_0

Impact (docs/theory.md §5): u+ = N_c u-, E_loss = Delta E_kin = -1/2 Du^T M Du = -1/2 (J_c u-)^T Lambda_c (J_c u-).

Controllable base DoFs (docs/theory.md §5): rank(J_c,b) for J_c = [J_c,b  J_c,j]; a quadruped with point
feet has 3 (one foot), 5 (two feet), 6 (three or more).

Every Lambda_c = (J_c M^-1 J_c^T)^-1 here is a pseudo-inverse (SVD, relative tolerance ``rtol``), so
redundant contact rows (e.g. two coincident points) are handled; all identities above still hold.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..certificate import DynamicsCertifier
from ..errors import ConfigError, InputError
from ..model.robot import RobotModel
from ..solvers.closed_form import pinv
from ..solution import Solution
from ..stack import Stack
from ..tasks.base import Task

_RTOL = 1e-10


# ---------------------------------------------------------------------------------------- helpers
def _check_mat(A, rows, cols, name) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or (rows is not None and A.shape[0] != rows) or (cols is not None and A.shape[1] != cols):
        raise InputError(f"{name} must be a {rows or 'm'} x {cols or 'n'} matrix, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise InputError(f"{name} contains NaN or inf")
    return A


def _check_vec(x, n, name) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (n,):
        raise InputError(f"{name} must have shape ({n},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise InputError(f"{name} contains NaN or inf")
    return x


def _minv(M: np.ndarray) -> np.ndarray:
    """M^-1 through a Cholesky factor (M is symmetric positive definite)."""
    L = np.linalg.cholesky(M)
    Li = np.linalg.solve(L, np.eye(M.shape[0]))
    return Li.T @ Li


def _pinv_abs(A: np.ndarray, tol: float) -> np.ndarray:
    """Pseudo-inverse keeping the singular values above the absolute threshold ``tol``."""
    if A.size == 0:
        return np.zeros((A.shape[1], A.shape[0]))
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    inv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)
    return (Vt.T * inv) @ U.T


def _nullspace_basis(A: np.ndarray, rtol: float = _RTOL) -> np.ndarray:
    """Orthonormal basis (n x k) of null(A)."""
    n = A.shape[1]
    if A.shape[0] == 0:
        return np.eye(n)
    _, s, Vt = np.linalg.svd(A, full_matrices=True)
    rank = int(np.sum(s > rtol * max(1.0, s[0]))) if s.size else 0
    return Vt[rank:].T


def contact_inertia(M: np.ndarray, Jc: np.ndarray, rtol: float = _RTOL) -> np.ndarray:
    """End-effector (contact) inertia Lambda_c = (J_c M^-1 J_c^T)^+ (docs/theory.md §5)."""
    M = _check_mat(M, None, None, "M")
    Jc = _check_mat(Jc, None, M.shape[0], "Jc")
    Mi = _minv(M)
    return pinv(Jc @ Mi @ Jc.T, rtol)


# ---------------------------------------------------------------------------------------- docs/theory.md §5
def contact_nullspace(M: np.ndarray, Jc: np.ndarray, rtol: float = _RTOL) -> np.ndarray:
    """Dynamically consistent contact nullspace projector (docs/theory.md §5.4)::

        N_c = I - M^-1 J_c^T (J_c M^-1 J_c^T)^-1 J_c

    Properties: J_c N_c = 0, N_c N_c = N_c, N_c^T M = M N_c (so N_c^T kills J_c^T F for any F).
    An empty J_c (no contact) gives the identity.
    """
    M = _check_mat(M, None, None, "M")
    n = M.shape[0]
    if M.shape != (n, n):
        raise InputError(f"M must be square, got {M.shape}")
    Jc = _check_mat(np.reshape(Jc, (-1, n)) if np.size(Jc) == 0 else Jc, None, n, "Jc")
    if Jc.shape[0] == 0:
        return np.eye(n)
    Mi = _minv(M)
    Lam = pinv(Jc @ Mi @ Jc.T, rtol)
    return np.eye(n) - Mi @ Jc.T @ Lam @ Jc


def constraint_forces(M: np.ndarray, h: np.ndarray, Jc: np.ndarray, Jc_dot_u: np.ndarray,
                      S: np.ndarray, tau: np.ndarray, rtol: float = _RTOL) -> np.ndarray:
    """Contact forces of the hard-contact forward dynamics at torque tau (docs/theory.md §5)::

        F = -Lambda_c (J_c M^-1 (S^T tau - h) + J-dot_c u),    h = b + g

    F is the force **on the robot** (M u-dot + h = S^T tau + J_c^T F); the textbook F_c is -F (see the
    module docstring). It equals Pinocchio's ``data.lambda_c`` of ``forwardDynamics`` and minus the
    multiplier lambda of the KKT system [M J_c^T; J_c 0] [u-dot; lambda] = [S^T tau - h; -J-dot_c u].
    """
    M = _check_mat(M, None, None, "M")
    n = M.shape[0]
    Jc = _check_mat(Jc, None, n, "Jc")
    S = _check_mat(S, None, n, "S")
    h = _check_vec(h, n, "h")
    tau = _check_vec(tau, S.shape[0], "tau")
    gamma = _check_vec(Jc_dot_u, Jc.shape[0], "Jc_dot_u")
    Mi = _minv(M)
    Lam = pinv(Jc @ Mi @ Jc.T, rtol)
    return -Lam @ (Jc @ Mi @ (S.T @ tau - h) + gamma)


def constrained_acceleration(M, h, Jc, Jc_dot_u, S, tau, rtol: float = _RTOL) -> tuple[np.ndarray, np.ndarray]:
    """Forward dynamics with hard contacts: (u-dot, F) with M u-dot + h = S^T tau + J_c^T F and
    J_c u-dot + J-dot_c u = 0 (F from :func:`constraint_forces`)."""
    F = constraint_forces(M, h, Jc, Jc_dot_u, S, tau, rtol)
    udot = np.linalg.solve(M, S.T @ tau - h + Jc.T @ F)
    return udot, F


@dataclass
class SupportConsistentTorque:
    """Details of :func:`support_consistent_torque` (``full_output=True``)."""

    tau: np.ndarray
    udot: np.ndarray  # the acceleration the hard-contact dynamics produce with tau
    forces: np.ndarray  # contact forces on the robot (stacked like the rows of J_c)
    residual: float  # || N_c^T (M udot_des + h) - N_c^T S^T tau ||; > 0 if udot_des is not reachable
    nullspace: np.ndarray = field(repr=False)  # basis Z (na x k) of Null(N_c^T S^T): tau* + Z tau_0
    Nc: np.ndarray = field(repr=False)


def support_consistent_torque(robot: RobotModel, Jc: np.ndarray, udot_des, Jc_dot_u=None, *, tau0=None,
                              M: np.ndarray | None = None, h: np.ndarray | None = None,
                              rtol: float = _RTOL, full_output: bool = False):
    """Floating-base inverse dynamics by the support-consistent projection (docs/theory.md §6)::

        tau* = (N_c^T S^T)^+ N_c^T (M u-dot_des + b + g) + Z tau_0,    Z = basis of Null(N_c^T S^T)

    ``robot`` must be updated (M, nle = b + g, S are read from it unless ``M``/``h`` are given).
    ``tau0`` (size Z.shape[1], or ``na`` then projected as (I - (N_c^T S^T)^+ N_c^T S^T) tau0) picks a
    member of the family: all members give the same motion and differ in the internal contact forces.
    With three or more point feet N_c^T S^T spans range(N_c^T) and any u-dot_des is met on the
    contact-consistent subspace: the resulting acceleration u-dot satisfies N_c u-dot = N_c u-dot_des
    (and J_c u-dot = -J-dot_c u); with fewer feet it is the least-squares best (``residual`` > 0).

    ``Jc_dot_u`` (default 0) does not change tau (N_c^T M u-dot depends on N_c u-dot_des only, and
    N_c M^-1 J_c^T = 0); it is used for the resulting ``udot`` and ``forces`` of ``full_output``.
    """
    M = robot.M if M is None else M
    h = robot.nle if h is None else h
    S = robot.S
    n = M.shape[0]
    Jc = _check_mat(Jc, None, n, "Jc")
    udot_des = _check_vec(udot_des, n, "udot_des")
    h = _check_vec(h, n, "h")
    Nc = contact_nullspace(M, Jc, rtol)
    P = Nc.T @ S.T  # nv x na
    Pp = pinv(P, rtol)
    rhs = Nc.T @ (M @ udot_des + h)
    tau = Pp @ rhs
    Z = _nullspace_basis(P, rtol)
    if tau0 is not None:
        t0 = np.asarray(tau0, dtype=float)
        if t0.shape == (Z.shape[1],):
            tau = tau + Z @ t0
        elif t0.shape == (S.shape[0],):
            tau = tau + (np.eye(S.shape[0]) - Pp @ P) @ t0
        else:
            raise InputError(f"tau0 must have {Z.shape[1]} (nullspace dimension) or {S.shape[0]} entries, "
                             f"got shape {t0.shape}")
    if not full_output:
        return tau
    gamma = np.zeros(Jc.shape[0]) if Jc_dot_u is None else _check_vec(Jc_dot_u, Jc.shape[0], "Jc_dot_u")
    if Jc.shape[0]:
        udot, F = constrained_acceleration(M, h, Jc, gamma, S, tau, rtol)
    else:
        udot, F = np.linalg.solve(M, S.T @ tau - h), np.zeros(0)
    res = float(np.linalg.norm(rhs - P @ tau))
    return SupportConsistentTorque(tau, udot, F, res, Z, Nc)


def impact(M: np.ndarray, Jc: np.ndarray, u_minus, rtol: float = _RTOL) -> tuple[np.ndarray, float]:
    """Perfectly inelastic impact of the contacts J_c (docs/theory.md §5)::

        u+ = N_c u-,      E_loss = Delta E_kin = -1/2 Du^T M Du = -1/2 (J_c u-)^T Lambda_c (J_c u-)

    with Du = u+ - u- = -M^-1 J_c^T Lambda_c J_c u-. Returns (u+, E_loss); E_loss <= 0 is the change of
    kinetic energy (1/2 u+^T M u+ - 1/2 u-^T M u-, since u+ is M-orthogonal to Du). J_c u+ = 0.
    """
    M = _check_mat(M, None, None, "M")
    n = M.shape[0]
    Jc = _check_mat(Jc, None, n, "Jc")
    u = _check_vec(u_minus, n, "u_minus")
    up = contact_nullspace(M, Jc, rtol) @ u
    du = up - u
    return up, float(-0.5 * du @ M @ du)


def controllable_base_dofs(Jc: np.ndarray, nb: int = 6, rtol: float = 1e-8) -> int:
    """rank(J_c,b), J_c = [J_c,b  J_c,j] (docs/theory.md §5): the number of constraints on the base, i.e. the
    base DoFs the contact forces can act on (3 / 5 / 6 for 1 / 2 / 3+ point feet of a quadruped).
    rank(J_c) - rank(J_c,b) is the number of constraints on the actuators (:func:`actuator_constraints`).
    """
    Jc = np.asarray(Jc, dtype=float)
    if Jc.ndim != 2 or Jc.shape[1] < nb:
        raise InputError(f"Jc must be a matrix with at least nb = {nb} columns, got shape {Jc.shape}")
    return _rank(Jc[:, :nb], rtol)


def actuator_constraints(Jc: np.ndarray, nb: int = 6, rtol: float = 1e-8) -> int:
    """rank(J_c) - rank(J_c,b) (docs/theory.md §5)."""
    Jc = np.asarray(Jc, dtype=float)
    return _rank(Jc, rtol) - controllable_base_dofs(Jc, nb, rtol)


def _force_ref(c, m: int) -> np.ndarray:
    f = np.asarray(getattr(c, "f_ref", np.zeros(m)), dtype=float).ravel()
    return f if f.shape == (m,) else np.zeros(m)  # a 6D contact's f_ref is in corner-force space


def _rank(A: np.ndarray, rtol: float) -> int:
    if A.size == 0:
        return 0
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > rtol * max(1.0, s[0])))


# ---------------------------------------------------------------------------------------- docs/theory.md §6.3 OSC
class FloatingBaseOSC:
    """Closed-form multi-objective OSC for a floating base (docs/theory.md §6.6).

    Each task i gives rows J_i u-dot = a_i* with a_i* = a_ref + Kp e + Kd (v_ref - J_i u) - J-dot_i u
    (:meth:`Task.acceleration_rows`); each contact gives the hard rows J_c u-dot = -J-dot_c u (its
    ``motion_rows``, with the contact's optional Baumgarte terms). The contact rows always come first:
    u-dot_0 = J_c^+ (-J-dot_c u), N_0 = I - J_c^+ J_c. Then:

    * ``mode="equal"`` (stacked pseudo-inverse, equal priority)::

          u-dot = u-dot_0 + N_0 (W^1/2 A N_0)^+ W^1/2 (a* - A u-dot_0),   A = [J_1; ...; J_nt], a* stacked

      (with ``strict_contacts=False`` the contact rows join the stack, as some texts write it:
      u-dot = [J_1; ...; J_c]^+ ([a_1*; ...; 0] - [J-dot_1; ...; J-dot_c] u); then only N_c u-dot is realised);
    * ``mode="priority"`` (docs/theory.md §3.2 / §6.6 recursion, level by level; a level may hold several
      tasks, weighted)::

          u-dot_i = (J_i N_{i-1})^+ (a_i* - J_i u-dot_{i-1}) ...,   u-dot = sum_i N_{i-1} u-dot_i

      with N_i the projector onto the nullspace of [J_c; J_1; ...; J_i].

    The torque then comes from the support-consistent projection (docs/theory.md §6.7 floating-base ID):
    tau = (N_c^T S^T)^+ N_c^T (M u-dot + b + g) + Z tau_0. ``internal="min_force"`` (default) picks
    tau_0 to minimise sum_c w_c ||F_c - F_ref,c||^2 (w_c = the contact's ``reg_weight``, F_ref its
    ``f_ref``), the choice of :class:`InverseDynamics`' force regularisation; ``internal="min_torque"``
    takes tau_0 = 0 (minimum-norm torque). No inequality (friction, torque limits, force ramps) is
    enforced: use :class:`InverseDynamics` where they may bind.

    ``tasks``: a :class:`Stack`, or a list whose entries are tasks or lists of tasks (one priority
    level each, in order). In ``"equal"`` mode all tasks are flattened into one level.
    """

    def __init__(self, robot: RobotModel, contacts: list, tasks, mode: str = "equal", *,
                 strict_contacts: bool = True, internal: str = "min_force", rtol: float = 1e-9,
                 dt: float = 1e-3):
        if not robot.floating_base:
            raise ConfigError(f"FloatingBaseOSC needs a floating-base robot; {robot.name!r} has a fixed base")
        if mode not in ("equal", "priority"):
            raise ConfigError(f"mode must be 'equal' or 'priority', got {mode!r}")
        if internal not in ("min_force", "min_torque"):
            raise ConfigError(f"internal must be 'min_force' or 'min_torque', got {internal!r}")
        self.robot = robot
        self.mode = mode
        self.strict_contacts = bool(strict_contacts)
        self.internal = internal
        self.rtol = float(rtol)
        self.dt = float(dt)
        self.contacts = list(contacts)
        names = [c.name for c in self.contacts]
        if len(set(names)) != len(names):
            raise InputError(f"duplicate contact names: {names}")
        self.levels = self._levels(tasks)
        self.last: Solution | None = None

    @staticmethod
    def _levels(tasks) -> list[list[Task]]:
        if isinstance(tasks, Stack):
            out = [list(lv.tasks) for lv in tasks.levels]
        else:
            out = []
            for t in tasks:
                lv = [t] if isinstance(t, Task) else list(t)
                for x in lv:
                    if not isinstance(x, Task):
                        raise ConfigError(f"FloatingBaseOSC: {x!r} is not a Task")
                out.append(lv)
        return [lv for lv in out if lv]

    # ------------------------------------------------------------------ contacts
    def add_contact(self, c) -> None:
        if any(x.name == c.name for x in self.contacts):
            raise InputError(f"contact {c.name!r} is already active")
        self.contacts.append(c)

    def remove_contact(self, name: str):
        for c in self.contacts:
            if c.name == name or c.frame == name:
                self.contacts.remove(c)
                return c
        raise InputError(f"no active contact {name!r}; active: {[c.name for c in self.contacts]}")

    def contact_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(J_c, -J-dot_c u) stacked over the contacts (motion rows)."""
        r = self.robot
        if not self.contacts:
            return np.zeros((0, r.nv)), np.zeros(0)
        rows = [c.motion_rows(r) for c in self.contacts]
        return np.vstack([J for J, _ in rows]), np.concatenate([b for _, b in rows])

    def _level_rows(self, lv: list[Task]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        A, b, w = [], [], []
        for t in lv:
            J, a = t.acceleration_rows(self.robot, self.dt)
            A.append(J)
            b.append(a)
            w.append(t.row_weights())
        return np.vstack(A), np.concatenate(b), np.concatenate(w)

    # ------------------------------------------------------------------ accelerations
    def solve_acceleration(self) -> np.ndarray:
        r = self.robot
        n = r.nv
        Jc, bc = self.contact_rows()
        rows = [self._level_rows(lv) for lv in self.levels]
        if self.mode == "equal" and rows:
            A = np.vstack([x[0] for x in rows])
            b = np.concatenate([x[1] for x in rows])
            w = np.concatenate([x[2] for x in rows])
            rows = [(A, b, w)]
        if self.mode == "equal" and not self.strict_contacts and Jc.shape[0]:
            A, b, w = rows[0] if rows else (np.zeros((0, n)), np.zeros(0), np.zeros(0))
            rows = [(np.vstack([A, Jc]), np.concatenate([b, bc]), np.concatenate([w, np.ones(bc.size)]))]
            stack = []
        else:
            stack = [(Jc, bc, np.ones(bc.size))] if Jc.shape[0] else []
        stack += rows
        udot = np.zeros(n)
        N = np.eye(n)
        stacked = []
        for A, b, w in stack:
            sw = np.sqrt(w)
            Aw, bw = A * sw[:, None], b * sw
            AN = Aw @ N
            # absolute rank threshold on the scale of the unprojected rows: a level with no freedom
            # left has AN ~ 1e-15, which a threshold relative to AN's own largest value would invert
            scale = max(1.0, float(np.linalg.norm(Aw, 2))) if Aw.size else 1.0
            udot = udot + N @ (_pinv_abs(AN, self.rtol * scale) @ (bw - Aw @ udot))
            stacked.append(Aw)
            As = np.vstack(stacked)
            N = np.eye(n) - _pinv_abs(As, self.rtol * max(1.0, float(np.linalg.norm(As, 2)))) @ As
        return udot

    # ------------------------------------------------------------------ torque
    def compute(self, q=None, v=None) -> Solution:
        """Solve at the robot's current state (``robot.update(q, v)`` is run when q, v are given).

        The :class:`~wbc.solution.Solution` has blocks "udot", "tau" and one per contact (its force
        on the robot, in its motion-row space) and ``info``: "residuals" (|| W^1/2 (J u-dot - a*) ||
        per task), "contact_residual", "torque_residual" (|| N_c^T (M u-dot + h - S^T tau) ||)."""
        r = self.robot
        if q is not None or v is not None:
            if q is None or v is None:
                raise InputError("pass both q and v (or neither, after robot.update)")
            r.update(q, v)
        udot = self.solve_acceleration()
        Jc, bc = self.contact_rows()
        sc = support_consistent_torque(r, Jc, udot, -bc, rtol=self.rtol, full_output=True)
        if self.internal == "min_force" and Jc.shape[0] and sc.nullspace.shape[1]:
            # F(tau* + Z y) = F* - Lambda_c J_c M^-1 S^T Z y: weighted least squares in y
            Mi = _minv(r.M)
            Lam = pinv(Jc @ Mi @ Jc.T, self.rtol)
            B = Lam @ Jc @ Mi @ r.S.T @ sc.nullspace
            wts = np.concatenate([np.full(c.motion_rows(r)[0].shape[0], max(getattr(c, "reg_weight", 1.0), 0.0))
                                  for c in self.contacts])
            fref = np.concatenate([_force_ref(c, c.motion_rows(r)[0].shape[0]) for c in self.contacts])
            sw = np.sqrt(wts)
            y = pinv(sw[:, None] * B, self.rtol) @ (sw * (sc.forces - fref))
            sc = support_consistent_torque(r, Jc, udot, -bc, rtol=self.rtol, full_output=True,
                                           tau0=y)
        forces, i = {}, 0
        for c in self.contacts:
            m = c.motion_rows(r)[0].shape[0]
            forces[c.name] = sc.forces[i:i + m].copy()
            i += m
        res = {}
        for lv in self.levels:
            for t in lv:
                J, a = t.acceleration_rows(r, self.dt)
                res[t.name] = float(np.linalg.norm(np.sqrt(t.row_weights()) * (J @ udot - a)))
        cres = float(np.linalg.norm(Jc @ udot - bc)) if Jc.shape[0] else 0.0
        values = {"udot": udot, "tau": sc.tau, **forces}
        cert = self.certificate(udot, sc.forces, sc.tau)
        status, msg = ("solved", "") if cert.holds else ("failed", cert.message())
        self.last = Solution(udot, values, status, msg, contact_names=tuple(forces), certificate=cert,
                             info={"residuals": res, "contact_residual": cres, "torque_residual": sc.residual})
        return self.last

    def certificate(self, udot: np.ndarray, forces: np.ndarray, tau: np.ndarray):
        """The answer against the model (wbc/certificate.py): the equations of motion on all nv rows
        and the contact accelerations (required: an unreachable u-dot, ``torque_residual`` > 0, fails
        them), the friction and normal-force margins (reported: nothing here bounds the forces; a
        sole's force is its 6-wrench)."""
        key = tuple(id(c) for c in self.contacts)
        cached = getattr(self, "_cert", None)
        if cached is None or cached[0] != key:
            cached = self._cert = (key, DynamicsCertifier(self.robot, self.contacts, torque_limits=False,
                                                          joint_limits=None, atol=1e-5, forces_bounded=False,
                                                          sole_wrench=True, use_kernel=False))
        return cached[1].certify(np.concatenate([udot, forces]), tau, self.dt)

    def solve(self, dt: float | None = None) -> Solution:
        """The one formulation interface: solve at the robot's current (updated) state."""
        if dt is not None:
            self.dt = float(dt)
        return self.compute()
