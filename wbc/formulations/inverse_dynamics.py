"""Task-space inverse dynamics with contacts: the QP in x = (u-dot, F_c[, tau]) (seed 000 §4-§5).

Equations of motion (seed 000 §4)::

    M u-dot + b + g = S^T tau + J_f^T F_c

Levels 0 and 1 ("physics", "limits", both hard) hold the physics (seed 000 §5 "OSC as quadratic program"):

* full form, x = (u-dot, F_c, tau): the nv rows  [M  -J_f^T  -S^T] x = -(b + g);
* reduced form (default), x = (u-dot, F_c): the nb unactuated rows
  [M_u  -J_f,u^T] x = -(b + g)_u, tau recovered from the actuated rows
  tau = M_a u-dot + (b + g)_a - J_f,a^T F_c  (so torque limits become rows on x);
* contact motion rows  J_c u-dot = -J-dot_c u  (seed 000 §4 contact kinematics);
* friction pyramids and normal-force bounds on F_c, torque limits, optional joint limits.

The user's levels follow in order with the tasks' acceleration rows [J 0 (0)] x = a*; force
regularisation ||F_c - F_ref||^2 (weight per contact) joins the last level. With one user level this
is the weighted inverse dynamics of TSID; with several, strict priorities.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..model.robot import RobotModel
from ..solvers.hqp import HierarchicalQP, HQPResult, LevelRows
from ..stack import Stack
from ..tasks.contact import Contact6D, PointContact
from ..tasks.limits import JointLimits
from .idk import assemble_level

Contact = PointContact | Contact6D


@dataclass
class IDResult:
    udot: np.ndarray
    tau: np.ndarray
    forces: dict[str, np.ndarray]
    hqp: HQPResult
    x: np.ndarray = field(repr=False, default=None)

    @property
    def ok(self) -> bool:
        return self.hqp.ok


class InverseDynamics:
    """Inverse dynamics QP with contacts for fixed- or floating-base robots."""

    def __init__(self, robot: RobotModel, stack: Stack, contacts: list[Contact] | None = None, *,
                 eliminate_tau: bool = True, torque_limits: bool = True, joint_limits: bool = False,
                 backend: str = "daqp", damping: float = 0.0, dt: float = 1e-3,
                 force_reg_level: int | None = None, qp_reg: float = 1e-8):
        self.robot = robot
        self.stack = stack
        self.contacts: list[Contact] = []
        for c in contacts or []:
            self.add_contact(c)
        self.eliminate_tau = eliminate_tau
        self.torque_limits = torque_limits
        self.joint_limits = JointLimits(robot) if joint_limits else None
        self.dt = dt
        self.force_reg_level = force_reg_level
        self.solver = HierarchicalQP(backend, damping=damping, qp_reg=qp_reg)

    # ------------------------------------------------------------------ contacts
    def add_contact(self, c: Contact) -> None:
        if any(x.name == c.name for x in self.contacts):
            raise InputError(f"contact {c.name!r} is already active")
        self.contacts.append(c)

    def remove_contact(self, name: str) -> Contact:
        for c in self.contacts:
            if c.name == name or c.frame == name:
                self.contacts.remove(c)
                return c
        raise InputError(f"no active contact {name!r}; active: {[c.name for c in self.contacts]}")

    def set_contacts(self, contacts: list[Contact]) -> None:
        self.contacts = list(contacts)

    @property
    def nF(self) -> int:
        return sum(c.nf for c in self.contacts)

    def n_variables(self) -> int:
        return self.robot.nv + self.nF + (0 if self.eliminate_tau else self.robot.na)

    # ------------------------------------------------------------------ assembly
    def levels(self) -> list[LevelRows]:
        r = self.robot
        nv, nb, na = r.nv, r.nb, r.na
        nF = self.nF
        n = self.n_variables()
        M, h = r.M, r.nle
        Jf = np.zeros((nF, nv))
        eq_A, eq_b, eq_names = [], [], []
        in_C, in_lo, in_hi, in_names = [], [], [], []
        i = 0
        for c in self.contacts:
            Jf[i:i + c.nf] = c.force_jacobian(r)
            i += c.nf
        row = 0
        # dynamics
        if self.eliminate_tau:
            if nb:
                A = np.zeros((nb, n))
                A[:, :nv] = M[:nb]
                A[:, nv:nv + nF] = -Jf[:, :nb].T
                eq_A.append(A)
                eq_b.append(-h[:nb])
                eq_names.append(("dynamics", slice(row, row + nb)))
                row += nb
        else:
            A = np.zeros((nv, n))
            A[:, :nv] = M
            A[:, nv:nv + nF] = -Jf.T
            A[:, nv + nF:] = -r.S.T
            eq_A.append(A)
            eq_b.append(-h)
            eq_names.append(("dynamics", slice(row, row + nv)))
            row += nv
        # contact motion and force constraints
        j = 0
        i = 0
        for c in self.contacts:
            Jc, bc = c.motion_rows(r)
            A = np.zeros((Jc.shape[0], n))
            A[:, :nv] = Jc
            eq_A.append(A)
            eq_b.append(bc)
            eq_names.append((c.name, slice(row, row + bc.size)))
            row += bc.size
            C, lo, hi = c.force_inequalities()
            Cx = np.zeros((C.shape[0], n))
            Cx[:, nv + i:nv + i + c.nf] = C
            in_C.append(Cx)
            in_lo.append(lo)
            in_hi.append(hi)
            in_names.append((f"friction:{c.name}", slice(j, j + lo.size)))
            j += lo.size
            i += c.nf
        # torque limits
        if self.torque_limits:
            tmax = r.tau_limit
            if self.eliminate_tau:
                C = np.zeros((na, n))
                C[:, :nv] = M[nb:]
                C[:, nv:nv + nF] = -Jf[:, nb:].T
                in_C.append(C)
                in_lo.append(-tmax - h[nb:])
                in_hi.append(tmax - h[nb:])
            else:
                C = np.zeros((na, n))
                C[:, nv + nF:] = np.eye(na)
                in_C.append(C)
                in_lo.append(-tmax)
                in_hi.append(tmax.copy())
            in_names.append(("torque_limits", slice(j, j + na)))
            j += na
        if self.joint_limits is not None:
            C, lo, hi = self.joint_limits.acceleration_bounds(r, self.dt)
            Cx = np.zeros((C.shape[0], n))
            Cx[:, :nv] = C
            in_C.append(Cx)
            in_lo.append(lo)
            in_hi.append(hi)
            in_names.append(("joint_limits", slice(j, j + lo.size)))
            j += lo.size
        z = np.zeros((0, n))
        e = np.zeros(0)
        A0 = np.vstack(eq_A) if eq_A else z
        b0 = np.concatenate(eq_b) if eq_b else e
        # The hard rows are split in two hard levels: the physics equalities first (consistent by
        # construction, solved exactly in closed form), then the inequalities (friction, torque and
        # joint limits) with slacks in the equalities' nullspace. Mixing both in one least-squares
        # objective is badly scaled (M ~ m, J ~ 1) and made both QP back ends stall on go2.
        physics = LevelRows("physics", A0, b0, np.ones(b0.size), z.copy(), e.copy(), e.copy(),
                            eq_names, [], hard=True)
        limits = LevelRows("limits", z.copy(), e.copy(), e.copy(), np.vstack(in_C) if in_C else z.copy(),
                           np.concatenate(in_lo) if in_lo else e.copy(),
                           np.concatenate(in_hi) if in_hi else e.copy(), [], in_names, hard=True)
        out = [physics, limits]
        user = self.stack.levels
        reg_level = len(user) - 1 if self.force_reg_level is None else self.force_reg_level
        for k, lv in enumerate(user):
            L = assemble_level(lv.name, lv.tasks, lv.constraints, r, self.dt, "acceleration", nv)
            L = _pad(L, n)
            if k == reg_level and nF:
                L = _append_force_reg(L, self.contacts, nv, n)
            out.append(L)
        if not user and nF:
            out.append(_append_force_reg(LevelRows.empty("force_reg", n), self.contacts, nv, n))
        return out

    def solve(self) -> IDResult:
        r = self.robot
        levels = self.levels()
        res = self.solver.solve(levels, self.n_variables())
        x = res.x
        nv, nb, nF = r.nv, r.nb, self.nF
        udot = x[:nv]
        F = x[nv:nv + nF]
        if self.eliminate_tau:
            Jf = np.vstack([c.force_jacobian(r) for c in self.contacts]) if self.contacts else np.zeros((0, nv))
            tau = r.M[nb:] @ udot + r.nle[nb:] - Jf[:, nb:].T @ F
        else:
            tau = x[nv + nF:]
        forces = {}
        i = 0
        for c in self.contacts:
            forces[c.name] = F[i:i + c.nf].copy()
            i += c.nf
        return IDResult(udot.copy(), tau, forces, res, x)


def _pad(L: LevelRows, n: int) -> LevelRows:
    """Motion rows over u-dot (nv columns) -> rows over the full x (n columns)."""
    nv = L.A.shape[1]
    if nv == n:
        return L
    A = np.zeros((L.A.shape[0], n))
    A[:, :nv] = L.A
    C = np.zeros((L.C.shape[0], n))
    C[:, :nv] = L.C
    return LevelRows(L.name, A, L.b, L.w, C, L.lo, L.hi, L.eq_names, L.in_names, L.hard)


def _append_force_reg(L: LevelRows, contacts, nv: int, n: int) -> LevelRows:
    nF = sum(c.nf for c in contacts)
    A = np.zeros((nF, n))
    A[:, nv:nv + nF] = np.eye(nF)
    b = np.concatenate([c.f_ref for c in contacts])
    w = np.concatenate([np.full(c.nf, c.reg_weight) for c in contacts])
    m0 = L.A.shape[0]
    names = list(L.eq_names) + [("force_regularization", slice(m0, m0 + nF))]
    return LevelRows(L.name, np.vstack([L.A, A]), np.concatenate([L.b, b]), np.concatenate([L.w, w]),
                     L.C, L.lo, L.hi, names, L.in_names, L.hard)
