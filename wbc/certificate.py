"""A certificate from the model: what a returned solution claims, checked against the robot itself.

A formulation's rows (wbc/plan.py) are one encoding of its physics; the hard-row check after the
solve (wbc/solvers/qp.py) verifies the solution against those rows. A row the plan forgot to fill
(zero) passes that check. The certificate recomputes, after every solve, the model equations the
answer must satisfy from the robot's own cache of this tick (``robot.M``, ``robot.nle``, Pinocchio's
``data`` of ``robot.update``: frame Jacobians and drifts through ``getFrameJacobian`` /
``getFrameClassicalAcceleration``), the contacts' own parameters and the model's limits, never from
the plan's buffers ``G``, ``lo``, ``hi``, ``Jf``:

inverse dynamics (x = (u-dot, F[, tau]), docs/theory.md §5):

* ``equations_of_motion_base`` / ``_joints``: ``r = M u-dot + h - S^T tau - J_f^T F`` on the base
  rows (floating base: N, N m) and the joint rows (N m | N): max |r_i|;
* ``contact_acceleration``: ``J_c u-dot + J-dot_c v + Kd J_c v + Kp (p_c - p_c0)`` (m/s^2, rad/s^2),
  each contact's motion rows with its own Baumgarte gains (0 by default): max |.|;
* ``friction_cone``: min over force points (a point contact; a sole's 4 corners) of
  ``mu n.f - |f - (n.f) n|`` (N): the Coulomb cone, which contains the inscribed pyramid of the rows;
* ``normal_force``: min of ``n.f - f_lo`` and ``f_hi - n.f`` (N), ``f_hi = w f_max``,
  ``f_lo = min(f_min, f_hi)`` (a sole's corners: a quarter of each), w the contact's ramp weight;
* ``torque_limit`` (with torque limits): ``min(tau_max - |tau|)`` (N m);
* ``joint_limit`` (with joint limits): the one-step position ``p = q + v dt + 1/2 u-dot dt^2`` within
  ``[min(lo, q + v dt), max(hi, q + v dt)]`` (rad | m; a joint the state's own velocity carries past
  a limit may not be stopped within one step); ``joint_velocity_limit``: ``max(v_max, |v|) - |v + u-dot dt|``;

differential inverse kinematics (x = q-dot):

* ``joint_limit``: ``p = q + q-dot dt`` within ``[min(lo, q), max(hi, q)]`` (rad | m; a joint already
  past a limit may only come back); ``joint_velocity_limit``: ``v_max - |q-dot|`` (rad/s | m/s).

Tolerances (stated per check, ``atol`` the solver's ``hard_tol``, default 1e-5 in each row's own
unit, ``rtol`` = :data:`RTOL` = 1e-9, ``s`` the check's scale, infinity norms):

======================  ==================================  =============================================
check                   holds when                          s
======================  ==================================  =============================================
equations of motion     ``max |r_i| <= atol + rtol s``      ``|M u-dot| + |h| + |S^T tau| + |J_f^T F|``
contact acceleration    ``max |.| <= atol + rtol s``        ``|J_c u-dot| + |J-dot_c v + Kd J_c v + Kp e|``
friction cone           ``margin >= -(2 atol + rtol s)``    ``max |f|`` (2 atol: a pyramid face met to atol)
normal force            ``margin >= -(atol + rtol s)``      ``max |n.f|``
torque limit            ``margin >= -(atol + rtol s)``      ``max tau_max`` (finite entries)
joint limit (ID)        ``margin >= -(atol dt^2/2 + rtol s)`` ``1 + max |p|``
joint velocity (ID)     ``margin >= -(atol dt + rtol s)``   ``1 + max |v + u-dot dt|``
joint limit (IDK)       ``margin >= -(atol dt + rtol s)``   ``1 + max |p|``
joint velocity (IDK)    ``margin >= -(atol + rtol s)``      ``1 + max |q-dot|``
======================  ==================================  =============================================

(The absolute parts are what the hard-row check grants a row: a solution the plan's rows accept
holds the certificate unless those rows are not the model's.) A formulation whose answer fails a
certificate it requires is not "solved": its status becomes "failed" and its message names the
check, e.g. ``certificate: equations of motion on the base rows off by 37 (N | N m; tolerance 1e-05)``.

The Python computation here is the reference; with the kernel built (``WBC_KERNEL`` not 0) the same
checks run in C++ (wbc/csrc/certificate.cpp: one call into preallocated buffers, returning a bytes
copy of the 2 x (number of checks) values), tested to agree to 1e-9. Measured per tick (median of
20000 calls, a machine at load ~10 on 2 cores): solo12 balance 2.9 us for the kernel call, 3.8 us
with the record; talos standing 5.5 / 6.3 us; the Python reference 290 / 520 us.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import InputError
from .kernel import enabled as kernel_enabled
from .model.robot import RobotModel
from .tasks.contact import SOLE_CORNERS, Contact
from .tasks.limits import JointLimits, JointVelocityLimits

try:
    from . import _kernel
except ImportError:  # an unbuilt checkout: the Python certificate only (kernel_enabled() is False then)
    _kernel = None

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
RTOL = 1e-9  #: relative part of every tolerance (see the module docstring)

# check codes (the order of a certificate's entries; shared with wbc/csrc/certificate.cpp)
EOM_BASE, EOM_JOINTS, CONTACT_ACC, FRICTION, NORMAL, TORQUE, JOINT_POS, JOINT_VEL, JOINT_POS_V, \
    JOINT_VEL_V, ROLLING, INPUT_BOUNDS = range(12)  # (the last two: Python only)
RESIDUAL, MARGIN = "residual", "margin"


@dataclass(frozen=True)
class Check:
    """One named check: a residual (holds when ``value <= tol``) or a margin (``value >= -tol``)."""

    code: int
    name: str
    label: str  #: how the message names it
    kind: str  #: RESIDUAL | MARGIN
    unit: str
    required: bool = True  #: False: reported, not asked of a "solved" answer


_CHECKS = {
    EOM_BASE: ("equations_of_motion_base", "equations of motion on the base rows", RESIDUAL, "N | N m"),
    EOM_JOINTS: ("equations_of_motion_joints", "equations of motion on the joint rows", RESIDUAL, "N m | N"),
    CONTACT_ACC: ("contact_acceleration", "contact accelerations", RESIDUAL, "m/s^2 | rad/s^2"),
    FRICTION: ("friction_cone", "friction cone", MARGIN, "N"),
    NORMAL: ("normal_force", "normal-force bounds", MARGIN, "N"),
    TORQUE: ("torque_limit", "torque limits", MARGIN, "N m"),
    JOINT_POS: ("joint_limit", "joint position limits (one step ahead)", MARGIN, "rad"),
    JOINT_VEL: ("joint_velocity_limit", "joint velocity limits (one step ahead)", MARGIN, "rad/s"),
    JOINT_POS_V: ("joint_limit", "joint position limits of q + qdot dt", MARGIN, "rad"),
    JOINT_VEL_V: ("joint_velocity_limit", "joint velocity limits", MARGIN, "rad/s"),
    ROLLING: ("rolling_constraint", "rolling (no-slip) constraint of the base", RESIDUAL, "m/s"),
    INPUT_BOUNDS: ("input_bounds", "input bounds", MARGIN, "input units"),
}


def check(code: int, required: bool = True) -> Check:
    """The :class:`Check` of a code (see the module's table)."""
    name, label, kind, unit = _CHECKS[code]
    return Check(code, name, label, kind, unit, required)


class Certificate:
    """The named residuals and margins of one solution (see the module docstring).

    ``checks``: the :class:`Check` entries; ``values`` / ``tols``: each one's measured value and its
    tolerance this tick (units of the check). ``holds``: every required check within tolerance.
    ``cert["equations_of_motion_base"]`` reads a value by name.
    """

    __slots__ = ("checks", "_raw", "_data", "_first")

    def __init__(self, checks: tuple[Check, ...], data, first: int = -2):
        # data: the values, then the tolerances (an array, or the kernel's bytes, read on first use)
        self.checks, self._raw, self._data = checks, data, None
        self._first = first  # index of the first failing required check (-1: none; -2: not computed)

    @property
    def data(self) -> np.ndarray:
        """The values, then the tolerances (float64, 2 per check)."""
        if self._data is None:
            raw = self._raw
            self._data = np.frombuffer(raw, dtype=np.float64) if isinstance(raw, bytes) else raw
        return self._data

    @classmethod
    def of(cls, checks: tuple[Check, ...], values, tols) -> "Certificate":
        return cls(checks, np.concatenate([np.asarray(values, float), np.asarray(tols, float)]))

    @property
    def values(self) -> np.ndarray:
        return self.data[:len(self.checks)]

    @property
    def tols(self) -> np.ndarray:
        return self.data[len(self.checks):]

    def _fails(self, i: int) -> bool:
        d = self.data
        c, v, t = self.checks[i], float(d[i]), float(d[len(self.checks) + i])
        return not (v <= t if c.kind == RESIDUAL else v >= -t)  # (NaN fails)

    @property
    def first_failure(self) -> int:
        if self._first == -2:
            self._first = next((i for i, c in enumerate(self.checks) if c.required and self._fails(i)), -1)
        return self._first

    @property
    def holds(self) -> bool:
        return self.first_failure < 0

    def failed(self) -> list[str]:
        """Names of the required checks that do not hold."""
        return [c.name for i, c in enumerate(self.checks) if c.required and self._fails(i)]

    def __getitem__(self, name: str) -> float:
        for c, v in zip(self.checks, self.values):
            if c.name == name:
                return float(v)
        raise KeyError(f"no check {name!r} in this certificate; it has {[c.name for c in self.checks]}")

    def __contains__(self, name: str) -> bool:
        return any(c.name == name for c in self.checks)

    def as_dict(self) -> dict[str, float]:
        return {c.name: float(v) for c, v in zip(self.checks, self.values)}

    def message(self) -> str:
        """What broke, by name ("" when the certificate holds)."""
        parts = []
        for i, c in enumerate(self.checks):
            if c.required and self._fails(i):
                v, t = float(self.values[i]), float(self.tols[i])
                what = f"off by {v:.3g}" if c.kind == RESIDUAL else f"violated by {-v:.3g}"
                parts.append(f"{c.label} {what} ({c.unit}; tolerance {t:.3g})")
        return "certificate: " + "; ".join(parts) if parts else ""

    def __repr__(self) -> str:
        body = ", ".join(f"{c.name}={float(v):.3g}" for c, v in zip(self.checks, self.values))
        return f"Certificate({'holds' if self.holds else 'FAILS'}: {body})"


def _inf(a: np.ndarray) -> float:
    return float(np.abs(a).max()) if a.size else 0.0


def _margin(a: np.ndarray) -> float:
    return float(a.min()) if a.size else math.inf


# ---------------------------------------------------------------------------------- inverse dynamics
class DynamicsCertifier:
    """The certificate of an inverse-dynamics answer (x = (u-dot, F[, tau])) for one contact set.

    Built once per compiled structure (its contacts, options); :meth:`certify` runs each tick after
    the solve: in C++ when the kernel is enabled, else in Python (the reference, :meth:`certify_py`).
    ``joint_limits``: the formulation's :class:`~wbc.tasks.limits.JointLimits` or None.
    """

    def __init__(self, robot: RobotModel, contacts: list[Contact], *, torque_limits: bool,
                 joint_limits: JointLimits | None, atol: float, rtol: float = RTOL,
                 use_kernel: bool | None = None, forces_bounded: bool = True, sole_wrench: bool = False):
        """``forces_bounded``: the formulation bounds its contact forces (friction, normal force);
        False reports those margins without requiring them (a closed-form OSC enforces no
        inequality). ``sole_wrench``: a 6D contact's force is its 6-wrench at the frame (J_f = its
        frame Jacobian; the floating-base OSC), not 4 corner forces (Python only)."""
        self.robot, self.contacts = robot, list(contacts)
        self.sole_wrench = bool(sole_wrench)
        self.torque_limits, self.joint_limits = bool(torque_limits), joint_limits
        self.atol, self.rtol = float(atol), float(rtol)
        nv, nb = robot.nv, robot.nb
        codes = ([EOM_BASE] if nb else []) + ([EOM_JOINTS] if robot.na else [])
        if self.contacts:
            codes += [CONTACT_ACC, FRICTION, NORMAL]
        if self.torque_limits and robot.na:
            codes.append(TORQUE)
        if joint_limits is not None and joint_limits.idx.size:
            codes += [JOINT_POS, JOINT_VEL]
        self.checks = tuple(check(c, required=forces_bounded or c not in (FRICTION, NORMAL)) for c in codes)
        # (what each contact is, from its declaration: a sole's 6 motion rows and 4 corner forces, or
        # a point's 3 rows and one force; the plan reads the same declaration, the checks below the model)
        sole = [c.declaration.force is SOLE_CORNERS for c in self.contacts]
        self.rows = [c.declaration.motion_dim for c in self.contacts]
        # constants of the compiled structure (a change of kd / kp recompiles the plan and this certifier)
        self._gains = [(float(c.kd), float(c.kp)) for c in self.contacts]
        self._geometry = [c.corners.copy() if s else c.normal.copy() for c, s in zip(self.contacts, sole)]
        # a point contact's friction and force bounds are constants of its plan rows (its pyramid is
        # built with the contact); a sole's are read every tick, as its plan rows are
        self._bounds = [None if s else (float(c.mu), float(c.f_min), float(c.f_max)) for c, s in zip(self.contacts, sole)]
        self._sole = sole
        self.nF = sum(6 if (self.sole_wrench and d == 6) else c.nf for c, d in zip(self.contacts, self.rows))
        # contact motion Jacobians, 6 rows per contact (a point contact uses its first 3; the kernel's
        # getFrameJacobian writes all 6 in place, the Python reference leaves the others 0), and the
        # drift terms J-dot_c v + Kd J_c v + Kp e
        self.Jc = np.zeros((6 * len(self.contacts), nv))
        self.Jf = np.zeros((self.nF, nv))  # force Jacobians (a sole: its 4 corners)
        self.ac = np.zeros(6 * len(self.contacts))
        self.out = np.zeros(2 * len(codes))  # values, then tolerances (the kernel's output)
        self._all_required = all(c.required for c in self.checks)
        use = (kernel_enabled() if use_kernel is None else use_kernel) and not self.sole_wrench
        self._handle = self._bind() if use and _kernel is not None else None

    def _bind(self):
        r, jl = self.robot, self.joint_limits
        spec = dict(
            kind=0, nb=r.nb, codes=np.array([c.code for c in self.checks], dtype=np.int64),
            contacts=self.contacts, frame_ids=np.array([c.frame_id for c in self.contacts], dtype=np.int64),
            sixd=np.array(self._sole, dtype=np.int64),
            M=r._M, nle=r._nle, q=r.q, v=r.v, Jc=self.Jc, Jf=self.Jf, ac=self.ac, out=self.out,
            atol=self.atol, rtol=self.rtol, qoff=7 if r.floating_base else 0,
            jl_q=np.asarray(jl.idx if jl is not None else [], dtype=np.int64),
            jl_v=np.asarray(jl.vidx if jl is not None else [], dtype=np.int64),
            jl_lo=np.asarray(jl.lo if jl is not None else [], dtype=float),
            jl_hi=np.asarray(jl.hi if jl is not None else [], dtype=float),
            jl_vmax=np.asarray(jl.vmax if jl is not None else [], dtype=float),
        )
        try:
            return _kernel.bind_certificate(spec, r.model, r.data)
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"certificate kernel: cannot bind: {e}") from None

    def certify(self, x: np.ndarray, tau: np.ndarray, dt: float) -> Certificate:
        """The certificate of the solution ``x`` with joint torques ``tau`` (na) at this tick."""
        if self._handle is None:
            return self.certify_py(x, tau, dt)
        try:
            first, raw = _kernel.certify(self._handle, x, tau, self.robot.tau_limit, dt)
        except (TypeError, ValueError) as e:
            raise InputError(f"certificate kernel: {e}") from None
        return Certificate(self.checks, raw, first if self._all_required else -2)

    # -------------------------------------------------------------- the Python reference
    def _contact_terms(self) -> None:
        """J_c, J_f and the contact motion terms from Pinocchio's data of this tick."""
        r = self.robot
        model, data, v = r.model, r.data, r.v
        i = f = 0
        for c, d, (kd, kp), geo in zip(self.contacts, self.rows, self._gains, self._geometry):
            J = pin.getFrameJacobian(model, data, c.frame_id, LWA)  # (also sets data.oMf[frame])
            a = pin.getFrameClassicalAcceleration(model, data, c.frame_id, LWA).vector
            self.Jc[i:i + d] = J[:d]
            ac = self.ac[i:i + d]
            ac[:] = a[:d]
            if kd:
                ac += kd * (J[:d] @ v)
            if kp:
                ac[:3] += kp * (data.oMf[c.frame_id].translation - c.anchor)
            if d == 6 and self.sole_wrench:
                self.Jf[f:f + 6] = J
                f += 6
                i += 6
                continue
            if d == 6:
                R = data.oMf[c.frame_id].rotation
                for k, corner in enumerate(geo):
                    p = R @ corner  # v_corner = v_lin + w x p
                    self.Jf[f + 3 * k:f + 3 * k + 3] = J[:3] - _skew(p) @ J[3:]
            else:
                self.Jf[f:f + 3] = J[:3]
            i += 6
            f += c.nf

    def certify_py(self, x: np.ndarray, tau: np.ndarray, dt: float) -> Certificate:
        """:meth:`certify` in Python (the reference of the kernel)."""
        r = self.robot
        nv, nb = r.nv, r.nb
        udot, F = x[:nv], x[nv:nv + self.nF]
        self._contact_terms()
        Mu = r.M @ udot
        JfF = self.Jf.T @ F
        res = Mu + r.nle - JfF
        res[nb:] -= tau
        s_eom = _inf(Mu) + _inf(r.nle) + _inf(tau) + _inf(JfF)
        vals, tols = [], []
        for c in self.checks:
            v, t = self._value(c.code, res, s_eom, udot, F, tau, dt)
            vals.append(v)
            tols.append(t)
        return Certificate.of(self.checks, vals, tols)

    def _value(self, code, res, s_eom, udot, F, tau, dt) -> tuple[float, float]:
        r, atol, rtol = self.robot, self.atol, self.rtol
        nb = r.nb
        if code == EOM_BASE:
            return _inf(res[:nb]), atol + rtol * s_eom
        if code == EOM_JOINTS:
            return _inf(res[nb:]), atol + rtol * s_eom
        if code == CONTACT_ACC:
            Ju = self.Jc @ udot
            return _inf(Ju + self.ac), atol + rtol * (_inf(Ju) + _inf(self.ac))
        if code in (FRICTION, NORMAL):
            fr, nm, fn = self._force_margins(F)
            return (fr, 2 * atol + rtol * _inf(F)) if code == FRICTION else (nm, atol + rtol * fn)
        if code == TORQUE:
            lim = r.tau_limit
            fin = lim[np.isfinite(lim)]
            return _margin(lim - np.abs(tau)), atol + rtol * _inf(fin)
        jl = self.joint_limits
        q = r.q[(7 if r.floating_base else 0) + jl.idx]
        v = r.v[nb + jl.vidx]
        a = udot[nb + jl.vidx]
        if code == JOINT_POS:
            q1 = q + v * dt
            p = q1 + 0.5 * a * dt * dt
            m = np.minimum(p - np.minimum(jl.lo, q1), np.maximum(jl.hi, q1) - p)
            return _margin(m), atol * 0.5 * dt * dt + rtol * (1.0 + _inf(p))
        v1 = v + a * dt  # JOINT_VEL
        return _margin(np.maximum(jl.vmax, np.abs(v)) - np.abs(v1)), atol * dt + rtol * (1.0 + _inf(v1))

    def _force_margins(self, F: np.ndarray) -> tuple[float, float, float]:
        """(friction-cone margin, normal-force margin, max |n.f|) over the force points (N)."""
        data = self.robot.data
        fr = nm = math.inf
        fmax_n = 0.0
        f0 = 0
        for c, geo, bounds in zip(self.contacts, self._geometry, self._bounds):
            six = bounds is None
            if six and self.sole_wrench:  # (its linear part as one force)
                f = F[f0:f0 + 3]
                n = data.oMf[c.frame_id].rotation[:, 2]
                fn = float(n @ f)
                ft = f - fn * n
                fr = min(fr, c.mu * fn - math.sqrt(float(ft @ ft)))
                nm = min(nm, fn - min(c.f_min, c.weight * c.f_max), c.weight * c.f_max - fn)
                fmax_n = max(fmax_n, abs(fn))
                f0 += 6
                continue
            n = data.oMf[c.frame_id].rotation[:, 2] if six else geo
            mu, f_min, f_max = (c.mu, c.f_min, c.f_max) if six else bounds
            share = 0.25 if six else 1.0
            hi = c.weight * f_max * share
            lo = min(f_min * share, hi)
            for k in range(4 if six else 1):
                f = F[f0 + 3 * k:f0 + 3 * k + 3]
                fn = float(n @ f)
                ft = f - fn * n
                fr = min(fr, mu * fn - math.sqrt(float(ft @ ft)))
                nm = min(nm, fn - lo, hi - fn)
                fmax_n = max(fmax_n, abs(fn))
            f0 += c.nf
        return fr, nm, fmax_n


def _skew(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


# ---------------------------------------------------------------------------------- kinematics (IDK)
class KinematicsCertifier:
    """The certificate of an IDK answer x = q-dot: its joint-limit and velocity-limit margins one
    step ahead (``q + q-dot dt``), from the hard constraints' model limits. ``extra``: further
    checks computed in Python, ``[(Check, fn(x, dt) -> (value, tol))]`` (the mobile manipulator's
    rolling constraint)."""

    def __init__(self, robot: RobotModel, hard: list, *, atol: float, rtol: float = RTOL, extra=(),
                 use_kernel: bool | None = None):
        self.robot, self.atol, self.rtol = robot, float(atol), float(rtol)
        self.pos = next((h for h in hard if type(h) is JointLimits and h.idx.size), None)
        self.vel = next((h for h in hard if type(h) is JointVelocityLimits and h.idx.size), None)
        codes = ([JOINT_POS_V] if self.pos is not None else []) + ([JOINT_VEL_V] if self.vel is not None else [])
        self.extra = list(extra)
        self.checks = tuple(check(c) for c in codes) + tuple(c for c, _ in self.extra)
        self.out = np.zeros(2 * len(codes))
        self._k = len(codes)
        use = kernel_enabled() if use_kernel is None else use_kernel
        self._handle = self._bind() if use and _kernel is not None and codes else None

    def _bind(self):
        r, jl, vl = self.robot, self.pos, self.vel
        e = np.zeros(0)
        spec = dict(
            kind=1, nb=r.nb, codes=np.array([c.code for c in self.checks[:self._k]], dtype=np.int64),
            q=r.q, v=r.v, out=self.out, atol=self.atol, rtol=self.rtol, qoff=7 if r.floating_base else 0,
            jl_q=np.asarray(jl.idx if jl is not None else [], dtype=np.int64),
            jl_v=np.asarray(jl.vidx if jl is not None else [], dtype=np.int64),
            jl_lo=jl.lo.astype(float) if jl is not None else e, jl_hi=jl.hi.astype(float) if jl is not None else e,
            vl_v=np.asarray(vl.idx if vl is not None else [], dtype=np.int64),
            vl_vmax=vl.vmax.astype(float) if vl is not None else e,
        )
        try:
            return _kernel.bind_certificate(spec, r.model, r.data)
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"certificate kernel: cannot bind: {e}") from None

    def certify(self, x: np.ndarray, dt: float) -> Certificate:
        """The certificate of q-dot = ``x`` at this tick."""
        if self._handle is None:
            return self.certify_py(x, dt)
        try:
            first, raw = _kernel.certify(self._handle, x, x, x, dt)
        except (TypeError, ValueError) as e:
            raise InputError(f"certificate kernel: {e}") from None
        k = self._k
        if self.extra:
            ev = [fn(x, dt) for _, fn in self.extra]
            return Certificate.of(self.checks, np.r_[self.out[:k], [a for a, _ in ev]],
                                  np.r_[self.out[k:], [b for _, b in ev]])
        return Certificate(self.checks, raw, first)

    def certify_py(self, x: np.ndarray, dt: float) -> Certificate:
        """:meth:`certify` in Python (the reference of the kernel)."""
        r, atol, rtol = self.robot, self.atol, self.rtol
        vals, tols = [], []
        if self.pos is not None:
            jl = self.pos
            q = r.q[(7 if r.floating_base else 0) + jl.idx]
            p = q + x[r.nb + jl.vidx] * dt
            m = np.minimum(p - np.minimum(jl.lo, q), np.maximum(jl.hi, q) - p)
            vals.append(_margin(m))
            tols.append(atol * dt + rtol * (1.0 + _inf(p)))
        if self.vel is not None:
            qd = x[r.nb + self.vel.idx]
            vals.append(_margin(self.vel.vmax - np.abs(qd)))
            tols.append(atol + rtol * (1.0 + _inf(qd)))
        for _, fn in self.extra:
            a, b = fn(x, dt)
            vals.append(a)
            tols.append(b)
        return Certificate.of(self.checks, vals, tols)


def model_certificate(checks: list[tuple[Check, float, float]]) -> Certificate:
    """A certificate of checks computed by the caller (the closed-form and reference-hierarchy
    formulations: OSC, actuated, floating-base OSC): ``[(Check, value, tol)]``."""
    return Certificate.of(tuple(c for c, _, _ in checks), [v for _, v, _ in checks], [t for _, _, t in checks])
