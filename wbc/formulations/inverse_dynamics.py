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
regularisation ||F_c - F_ref||^2 (weight per contact) joins the last level. Its reference F_ref is
the weight share (``force_reference="weight_share"``, the default): m g along each contact's normal,
split over the contacts in proportion to their ramp weights, so a static robot under equal weights
carries m g exactly; ``"contact"`` uses each contact's own ``f_ref``. With one user level this is
the weighted inverse dynamics of TSID, solved as one QP; with several, strict priorities in one
hierarchical call (wbc/solvers/qp.py). The problem is compiled once per structure (wbc/plan.py).
"""

from __future__ import annotations

import numpy as np

from ..certificate import Certificate, DynamicsCertifier
from ..errors import InputError
from ..model.robot import RobotModel
from ..plan import LevelSpec, Plan
from ..stack import Stack
from ..tasks.contact import Contact
from ..tasks.limits import JointLimits
from .base import Formulation


class InverseDynamics(Formulation):
    """Inverse dynamics QP with contacts for fixed- or floating-base robots.

    ``backend``: "daqp" (default) or "proxsuite"; ``eliminate_tau``: the reduced form (tau recovered
    from the actuated rows); ``force_reg_level``: the user level that holds the force
    regularisation (default: the last); ``force_reference``: "weight_share" or "contact";
    ``joint_limits``: :class:`~wbc.tasks.limits.JointLimits` rows on the "limits" level (True / False;
    default None: on for a fixed-base robot whose model has finite joint ranges, off on a floating base).
    """

    level_kind = "acceleration"

    def __init__(self, robot: RobotModel, stack: Stack, contacts: list[Contact] | None = None, *,
                 eliminate_tau: bool = True, torque_limits: bool = True, joint_limits: bool | None = None,
                 backend: str = "daqp", dt: float = 1e-3, force_reg_level: int | None = None,
                 force_reference: str = "weight_share", **solver_kw):
        super().__init__(robot, stack, backend=backend, dt=dt, **solver_kw)
        if force_reference not in ("weight_share", "contact"):
            raise InputError(f"force_reference must be 'weight_share' or 'contact', got {force_reference!r}")
        self.contacts: list[Contact] = []
        for c in contacts or []:
            self.add_contact(c)
        self.eliminate_tau = bool(eliminate_tau)
        self.torque_limits = bool(torque_limits)
        # joint_limits None: on for a fixed-base robot whose model has finite ranges, off on a floating
        # base (keeps legged runs as they were). Measured (panda, 5 cm sphere in the hand's path,
        # d_safe 30 mm, MuJoCo): off, the QP meets the collision rows by driving the fingers past their
        # 4 cm range and the hand ends 45 mm inside the sphere; on, the distance stays >= 33 mm
        if joint_limits is None:
            jl = JointLimits(robot) if not robot.floating_base else None
            self.joint_limits = jl if jl is not None and jl.idx.size else None
        else:
            self.joint_limits = JointLimits(robot) if joint_limits else None
        self.force_reg_level = force_reg_level
        self.force_reference = force_reference
        self._views: tuple | None = None  # per compiled plan: see _value_views

    # ------------------------------------------------------------------ contacts
    def add_contact(self, c: Contact) -> None:
        if not isinstance(c, Contact):
            raise InputError(f"{c!r} is not a contact (wbc.tasks.contact.Contact)")
        self._check_item(c)
        if any(x.name == c.name for x in self.contacts):
            raise InputError(f"contact {c.name!r} is already active")
        self.contacts.append(c)
        self._version += 1

    def remove_contact(self, name: str) -> Contact:
        for c in self.contacts:
            if c.name == name or c.frame == name:
                self.contacts.remove(c)
                self._version += 1
                return c
        raise InputError(f"no active contact {name!r}; active: {[c.name for c in self.contacts]}")

    def set_contacts(self, contacts: list[Contact]) -> None:
        new = list(contacts)
        for c in new:
            if not isinstance(c, Contact):
                raise InputError(f"{c!r} is not a contact (wbc.tasks.contact.Contact)")
            self._check_item(c)
        if [id(c) for c in new] != [id(c) for c in self.contacts]:
            self.contacts = new
            self._version += 1

    @property
    def nF(self) -> int:
        return sum(c.nf for c in self.contacts)

    # ------------------------------------------------------------------ the problem
    def contacts_for_plan(self) -> list[Contact]:
        return self.contacts

    def compile_options(self) -> dict:
        return dict(eliminate_tau=self.eliminate_tau, torque_limits=self.torque_limits,
                    force_reference=self.force_reference)

    def _versioned(self) -> list:
        return super()._versioned() + list(self.contacts)

    def level_specs(self) -> list[LevelSpec]:
        user = self.stack.levels
        limits = LevelSpec("limits", hard=True, physics=["friction", "torque_limits"],
                           constraints=[self.joint_limits] if self.joint_limits is not None else [])
        out = [LevelSpec("physics", hard=True, physics=["dynamics", "contact_motion"]), limits]
        reg = len(user) - 1 if self.force_reg_level is None else self.force_reg_level
        if self.force_reg_level is not None and not 0 <= reg < max(len(user), 1):
            raise InputError(f"force_reg_level {reg} is not a level of the stack ({len(user)} levels)")
        for k, lv in enumerate(user):
            out.append(LevelSpec(lv.name, tasks=list(lv.tasks), constraints=list(lv.constraints),
                                 physics=["force_reg"] if k == reg else []))
        if not user:
            out.append(LevelSpec("force_reg", physics=["force_reg"]))
        return out

    def make_certifier(self, plan: Plan) -> DynamicsCertifier:
        """The equations of motion, contact accelerations, friction, normal-force, torque- and
        joint-limit checks of wbc/certificate.py for this plan's contacts and options."""
        return DynamicsCertifier(self.robot, plan.contacts, torque_limits=self.torque_limits,
                                 joint_limits=self.joint_limits, atol=self.solver.hard_tol)

    def certify(self, plan: Plan, x: np.ndarray, values: dict[str, np.ndarray], dt: float) -> Certificate:
        return self._certifier(plan).certify(x, values["tau"], dt)

    def values(self, x: np.ndarray) -> dict[str, np.ndarray]:
        nv, nF, Ma, ha, JfaT, named = self._value_views()
        udot = x[:nv]  # (x is this tick's own array: the blocks are views of it)
        F = x[nv:nv + nF]
        if self.eliminate_tau:  # the actuated rows: tau = M_a udot + h_a - J_f,a^T F
            tau = Ma @ udot
            tau += ha
            if nF:
                tau -= JfaT @ F
        else:
            tau = x[nv + nF:]
        out = {"udot": udot, "tau": tau}
        for name, sl in named:
            out[name] = x[sl]
        return out

    def _value_views(self) -> tuple:
        """What :meth:`values` reads, per compiled plan: nv, nF, the actuated rows of M and h (views
        of the robot's buffers, which every update overwrites in place), J_f,a^T (a view of the
        plan's buffer) and (contact name, block slice) pairs. Built once per plan: slicing and the
        robot's checked properties cost ~4 us a tick (a third of the values)."""
        plan = self.plan
        vw = self._views
        if vw is None or vw[0] is not plan:
            r = self.robot
            nb = r.nb
            vw = self._views = (plan, r.nv, plan.nF, r._M[nb:], r._nle[nb:], plan.Jf[:, nb:].T,
                                tuple(zip(plan.contact_names, plan.contact_slices)))
        return vw[1:]
