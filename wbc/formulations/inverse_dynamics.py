"""Task-space inverse dynamics with contacts: the QP in x = (u-dot, F_c[, tau]) (docs/theory.md §5-§6).

Equations of motion (docs/theory.md §5)::

    M u-dot + b + g = S^T tau + J_f^T F_c

Levels 0 and 1 ("physics", "limits", both hard) hold the physics (docs/theory.md §7.3):

* full form, x = (u-dot, F_c, tau): the nv rows  [M  -J_f^T  -S^T] x = -(b + g);
* reduced form (default), x = (u-dot, F_c): the nb unactuated rows
  [M_u  -J_f,u^T] x = -(b + g)_u, tau recovered from the actuated rows
  tau = M_a u-dot + (b + g)_a - J_f,a^T F_c  (so torque limits become rows on x);
* contact motion rows  J_c u-dot = -J-dot_c u  (docs/theory.md §5.2 contact kinematics);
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
        self._lay = None  # (structure key, constant layout) of levels()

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
    def _layout(self, contacts, mot_dims, in_dims, n_jl):
        """The constant part of the physics / limits / force-regularisation rows for this
        structure (contact set, their row counts, options): names, zero templates with the
        constant blocks written, unit weights. Rebuilt when the structure key changes."""
        key = (self.eliminate_tau, self.torque_limits, n_jl, mot_dims, in_dims,
               tuple([(id(c), c.nf, c.name) for c in contacts]))
        lay = self._lay
        if lay is not None and lay[0] == key:
            return lay[1]
        r = self.robot
        nv, nb, na = r.nv, r.nb, r.na
        nF = sum(c.nf for c in contacts)
        n = nv + nF + (0 if self.eliminate_tau else na)
        nd = nb if self.eliminate_tau else nv
        m0 = nd + sum(mot_dims)
        A0 = np.zeros((m0, n))
        if nd and not self.eliminate_tau:
            np.negative(r.S.T, out=A0[:nv, nv + nF:])
        eq_names = [("dynamics", slice(0, nd))] if nd else []
        row = nd
        for c, d in zip(contacts, mot_dims):
            eq_names.append((c.name, slice(row, row + d)))
            row += d
        p = sum(in_dims) + (na if self.torque_limits else 0) + n_jl
        C1 = np.zeros((p, n))
        in_names = []
        j = 0
        for c, d in zip(contacts, in_dims):
            in_names.append((f"friction:{c.name}", slice(j, j + d)))
            j += d
        if self.torque_limits:
            if not self.eliminate_tau:
                C1[j:j + na, nv + nF:] = np.eye(na)
            in_names.append(("torque_limits", slice(j, j + na)))
            j += na
        if n_jl:
            in_names.append(("joint_limits", slice(j, j + n_jl)))
        Areg = np.zeros((nF, n))
        Areg[:, nv:nv + nF] = np.eye(nF)
        lay = dict(n=n, nF=nF, nd=nd, A0=A0, C1=C1, eq_names=eq_names, in_names=in_names,
                   w0=np.ones(m0), Areg=Areg)
        self._lay = (key, lay)
        return lay

    def levels(self) -> list[LevelRows]:
        r = self.robot
        nv, nb, na = r.nv, r.nb, r.na
        contacts = self.contacts
        M, h = r.M, r.nle
        jac = []
        mot = []
        ineq = []
        for c in contacts:
            jac.append(c.force_jacobian(r))
            mot.append(c.motion_rows(r))
            ineq.append(c.force_inequalities())
        jl = None
        if self.joint_limits is not None:
            jl = self.joint_limits.acceleration_bounds(r, self.dt)
        lay = self._layout(contacts, tuple([bc.shape[0] for _, bc in mot]),
                           tuple([lo.shape[0] for _, lo, _ in ineq]), 0 if jl is None else jl[1].shape[0])
        n, nF, nd = lay["n"], lay["nF"], lay["nd"]
        Jf = np.empty((nF, nv))
        i = 0
        for c, J in zip(contacts, jac):
            Jf[i:i + c.nf] = J
            i += c.nf
        self._Jf = Jf  # this step's force Jacobian (solve() recovers tau with it)
        # physics: dynamics then contact motion rows
        A0 = lay["A0"].copy()
        b0 = np.empty(A0.shape[0])
        if nd:
            if self.eliminate_tau:
                A0[:nb, :nv] = M[:nb]
                np.negative(Jf[:, :nb].T, out=A0[:nb, nv:nv + nF])
                np.negative(h[:nb], out=b0[:nb])
            else:
                A0[:, :nv] = M
                np.negative(Jf.T, out=A0[:nv, nv:nv + nF])
                np.negative(h, out=b0[:nv])
        row = nd
        for Jc, bc in mot:
            d = bc.shape[0]
            A0[row:row + d, :nv] = Jc
            b0[row:row + d] = bc
            row += d
        # inequalities: friction / normal force, torque limits, joint limits
        C1 = lay["C1"].copy()
        p = C1.shape[0]
        lo1 = np.empty(p)
        hi1 = np.empty(p)
        j = 0
        i = nv
        for c, (C, lo, hi) in zip(contacts, ineq):
            d = lo.shape[0]
            C1[j:j + d, i:i + c.nf] = C
            lo1[j:j + d] = lo
            hi1[j:j + d] = hi
            j += d
            i += c.nf
        if self.torque_limits:
            tmax = r.tau_limit
            if self.eliminate_tau:
                C1[j:j + na, :nv] = M[nb:]
                np.negative(Jf[:, nb:].T, out=C1[j:j + na, nv:nv + nF])
                hnb = h[nb:]
                np.subtract(-tmax, hnb, out=lo1[j:j + na])
                np.subtract(tmax, hnb, out=hi1[j:j + na])
            else:
                np.negative(tmax, out=lo1[j:j + na])
                hi1[j:j + na] = tmax
            j += na
        if jl is not None:
            C, lo, hi = jl
            d = lo.shape[0]
            C1[j:j + d, :nv] = C
            lo1[j:j + d] = lo
            hi1[j:j + d] = hi
            j += d
        z = np.zeros((0, n))
        e = np.zeros(0)
        # The hard rows are split in two hard levels: the physics equalities first (consistent by
        # construction, solved exactly in closed form), then the inequalities (friction, torque and
        # joint limits) with slacks in the equalities' nullspace. Mixing both in one least-squares
        # objective is badly scaled (M ~ m, J ~ 1) and made both QP back ends stall on go2.
        physics = LevelRows("physics", A0, b0, lay["w0"].copy(), z, e, e, list(lay["eq_names"]), [], hard=True)
        limits = LevelRows("limits", z, e, e, C1, lo1, hi1, [], list(lay["in_names"]), hard=True)
        out = [physics, limits]
        user = self.stack.levels
        reg_level = len(user) - 1 if self.force_reg_level is None else self.force_reg_level
        for k, lv in enumerate(user):
            extra = _force_reg_rows(contacts, nv, n, lay["Areg"]) if (k == reg_level and nF) else None
            out.append(assemble_level(lv.name, lv.tasks, lv.constraints, r, self.dt, "acceleration", n,
                                      extra=extra))
        if not user and nF:
            out.append(assemble_level("force_reg", [], [], r, self.dt, "acceleration", n,
                                      extra=_force_reg_rows(contacts, nv, n, lay["Areg"])))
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
            Jf = self._Jf
            tau = r.M[nb:] @ udot + r.nle[nb:] - Jf[:, nb:].T @ F
        else:
            tau = x[nv + nF:]
        forces = {}
        i = 0
        for c in self.contacts:
            forces[c.name] = F[i:i + c.nf].copy()
            i += c.nf
        return IDResult(udot.copy(), tau, forces, res, x)


def _force_reg_rows(contacts, nv: int, n: int, A=None):
    """("force_regularization", A, b, w): ||F_c - F_ref||^2 with each contact's weight.

    ``A``: the (constant) rows [0 I (0)], built here when not given (assemble_level copies them)."""
    nF = 0
    for c in contacts:
        nF += c.nf
    if A is None:
        A = np.zeros((nF, n))
        A[:, nv:nv + nF] = np.eye(nF)
    b = np.empty(nF)
    w = np.empty(nF)
    i = 0
    for c in contacts:
        b[i:i + c.nf] = c.f_ref
        w[i:i + c.nf] = c.reg_weight
        i += c.nf
    return "force_regularization", A, b, w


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
