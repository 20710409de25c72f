"""The robot model: one Pinocchio pass per control step, everything else reads its cache.

``RobotModel.update(q, v)`` runs ``pinocchio.computeAllTerms`` once. That single pass gives the mass
matrix M (docs/theory.md §4, upper triangle, symmetrised here), the nonlinear effects nle = b + g, the joint
Jacobians, the centre of mass and its Jacobian, the centroidal momentum matrix A_g and momentum h_g,
and the spatial accelerations of every joint at zero generalized acceleration (the "drift" that
frame accelerations J-dot*v read). Three further quantities are derived without another pass:

* gravity: g(q) = -sum_i J_{S_i}^T m_i g_0 = -m J_com^T g_0 (docs/theory.md §4.2 projected Newton-Euler,
  docs/theory.md §4.2 g_i = dU/dq_i), so b = nle - g;
* centroidal momentum drift (floating base): rows 0..5 of b are the wrench transmitted to the root
  by a zero-acceleration, gravity-free RNEA, i.e. the rate of change of the system's spatial momentum
  expressed in the base frame; shifting it to the CoM (world-aligned) gives A_g-dot*v;
* CoM drift: c-ddot drift = (A_g-dot*v)_linear / m.

Conventions (Pinocchio's): q = [p_base (3), quat_base xyzw (4), q_joints] for a floating base,
v = [v_base in the BASE frame (3), omega_base in the base frame (3), qdot_joints]. The textbook
u = [I v_B, B omega, qdot_j] (docs/theory.md §5) differs in that its base linear velocity is world-frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .. import kernel
from .._validate import vector
from ..errors import InputError, ModelError, UnknownFrameError
from ..profiles import RobotProfile

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL
WORLD = pin.ReferenceFrame.WORLD
_F64 = np.dtype(np.float64)


@dataclass
class _FrameCache:
    stamp: int = -1
    placement: pin.SE3 | None = None
    jac_lwa: np.ndarray | None = None
    jac_local: np.ndarray | None = None
    stamp_jl: int = -1
    drift_lwa: np.ndarray | None = None
    stamp_dl: int = -1
    drift_local: np.ndarray | None = None
    stamp_dlo: int = -1
    vel_lwa: np.ndarray | None = None
    stamp_v: int = -1


class RobotModel:
    """A Pinocchio model with its data, limits from the profile, and a per-step cache.

    Build one with :func:`wbc.load_robot`. Call :meth:`update` once per control step; the
    properties (``M``, ``nle``, ``g``, ``b``, ``com``, ...) and the frame queries then read the
    cache without another Pinocchio pass.

    Limit attributes (shapes; nq, nv, na = nv - nb as on the instance):

    * ``q_lower``, ``q_upper``: ``(nq - 7,)`` on a floating base, ``(nq,)`` on a fixed one: the
      position limits of the joint configuration coordinates, ``q[7:]`` or ``q`` (rad | m). An
      unbounded revolute joint has two coordinates (cos, sin; kinova, tiago), so there they are
      longer than the na joint velocities; index them with ``model.joints[j].idx_q`` (minus 7 on a
      floating base), not with a velocity index.
    * ``v_limit`` (rad/s | m/s), ``tau_limit`` (N m | N): ``(na,)``, one per joint velocity.

    Args:
        model: the Pinocchio model (kept, not copied).
        name: the robot's name.
        floating_base: whether the root joint is a free flyer (its first 7 q, 6 v are the base).
        visual_model: its visual geometry (None: none).
        collision_model: its collision geometry (None: none; collision rows need it).
        profile: the :class:`~wbc.profiles.RobotProfile` (limits, feet, frames, postures).
        q0: the reference posture (default: the neutral configuration); the profile's nominal joints
            replace its joint part where the profile has them.
        mjcf: the MJCF file the model was parsed from, if any (the MuJoCo plant compiles it).
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str,
        floating_base: bool,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        profile: RobotProfile | None = None,
        q0: np.ndarray | None = None,
        mjcf: Path | None = None,
    ):
        self.model = model
        #: the MJCF file the model was parsed from (the MuJoCo plant compiles that same file), or None
        self.mjcf = mjcf
        self.data = model.createData()
        self.name = name
        self.floating_base = floating_base
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.profile = profile
        self.nq, self.nv = model.nq, model.nv
        self.nb = 6 if floating_base else 0  # unactuated base velocity coordinates
        self.na = self.nv - self.nb
        first = 2 if floating_base else 1
        self.joint_names: list[str] = [model.names[j] for j in range(first, model.njoints)]
        self.frame_names: list[str] = [f.name for f in model.frames]
        self._frame_ids = {}
        for i, f in enumerate(model.frames):
            self._frame_ids.setdefault(f.name, i)
        # the universe body (joint 0) is fixed: it carries no generalized coordinate and is not in Jcom
        self.mass = float(sum(model.inertias[j].mass for j in range(1, model.njoints)))
        self.gravity = model.gravity.linear.copy()

        # Limits: URDF first, the profile overrides (solo12's URDF says 1000 N m).
        # shapes: see the class docstring (q_lower / q_upper follow q's joint coordinates, not v)
        nb_q = 7 if floating_base else 0
        self.q_lower = model.lowerPositionLimit[nb_q:].copy()
        self.q_upper = model.upperPositionLimit[nb_q:].copy()
        self.v_limit = model.velocityLimit[self.nb:].copy()
        self.tau_limit = model.effortLimit[self.nb:].copy()
        if profile is not None:
            # the profile checked against this model (frames exist, per-joint sizes), per-joint values (na,)
            profile = self.profile = profile.for_model(self)
            if profile.torque_limit is not None:
                self.tau_limit = profile.torque_limit.copy()
            if profile.velocity_limit is not None:
                self.v_limit = profile.velocity_limit.copy()

        # Actuation selection S (na x nv): S v = joint velocities.
        self.S = np.zeros((self.na, self.nv))
        self.S[:, self.nb:] = np.eye(self.na)

        self.q0 = self._neutral_posture(q0)

        # Per-step buffers (preallocated; the properties return views of these).
        self._M = np.zeros((self.nv, self.nv))
        self._iu = np.triu_indices(self.nv, 1)
        self._lower = np.tril(np.ones((self.nv, self.nv), dtype=bool), -1)
        self._g = np.zeros(self.nv)
        self._b = np.zeros(self.nv)
        self._nle = np.zeros(self.nv)
        self._com = np.zeros(3)
        self._com_drift = np.zeros(3)
        self._hg_drift = np.zeros(6)
        self._q = np.zeros(self.nq)
        self._v = np.zeros(self.nv)
        self._qabs = np.zeros(self.nq)  # check_state's scratch buffers
        self._vabs = np.zeros(self.nv)
        self._ones, self._ones2 = np.ones(self.nv), np.ones(self.nv * self.nv)  # sum(nle) + sum(M) as two dots
        # update()'s compiled pass (wbc/kernel.py; None with WBC_KERNEL=0): the checks, the Pinocchio pass
        # and the copies below in one call (solo12: 7 us instead of 18 us)
        self._kernel_update = kernel.model_update(self.model, self.data, self._q, self._v, self._M, self._nle, self._g,
                                                  self._b, self._com, self.mass, self.gravity)
        self._stamp = 0
        self._drift_stamp = -1
        self._frames: dict[int, _FrameCache] = {}
        self._updated = False

    # ------------------------------------------------------------------ set-up helpers
    def _neutral_posture(self, q0: np.ndarray | None) -> np.ndarray:
        q = pin.neutral(self.model) if q0 is None else np.asarray(q0, dtype=float).copy()
        if self.profile is not None and self.profile.nominal_joints is not None:  # size checked by for_model
            q[(7 if self.floating_base else 0):] = self.profile.nominal_joints
        return q

    def frame_id(self, name: str | int) -> int:
        """Index of frame ``name``; raises :class:`UnknownFrameError` naming the frame."""
        if isinstance(name, (int, np.integer)):
            if not 0 <= int(name) < len(self.frame_names):
                raise ModelError(f"frame index {name} out of range for robot {self.name!r}")
            return int(name)
        try:
            return self._frame_ids[name]
        except KeyError:
            raise UnknownFrameError(name, self.name, self.frame_names) from None

    def joint_index(self, name: str) -> int:
        """Index of actuated joint ``name`` in the joint vector (0..na-1)."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ModelError(f"robot {self.name!r} has no joint {name!r}; joints: {self.joint_names}") from None

    # ------------------------------------------------------------------ the one pass
    #: the largest accepted |q_i| (m, rad): a base 1000 km from the origin is a bug, not a state
    Q_ABS_MAX = 1e6
    #: the largest accepted |v_i| (m/s, rad/s): no robot joint or base moves at 1e4 rad/s; beyond this
    #: the dynamics terms (~ v^2) lose their significant digits and soon overflow
    V_ABS_MAX = 1e4

    def check_state(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """Validate a state (q, v) and return it as float64 arrays; raise :class:`InputError` naming the
        problem: a complex, string or other non-real entry (no silent cast), a wrong size, a NaN/inf, an
        entry above :attr:`Q_ABS_MAX` / :attr:`V_ABS_MAX` in magnitude, or a base quaternion q[3:7] whose
        norm is not 1 (to 1e-6).

        Hot path (float64 vectors of the right size): max |q_i| and max |v_i| (one reduction each, into
        preallocated buffers) compared with the bounds; a NaN fails the comparison too. Anything else
        takes the detailed checks.
        """
        if not (q.__class__ is np.ndarray and v.__class__ is np.ndarray and q.dtype is _F64 and v.dtype is _F64
                and q.shape == self._q.shape and v.shape == self._v.shape
                and np.abs(q, out=self._qabs).max() <= self.Q_ABS_MAX
                and np.abs(v, out=self._vabs).max() <= self.V_ABS_MAX):
            q, v = self._check_state_slow(q, v)
        if self.floating_base:
            quat = q[3:7]
            n2 = float(quat @ quat)
            if not abs(n2 - 1.0) <= 2e-6:  # |n - 1| <= 1e-6 to first order (n^2 - 1 = (n - 1)(n + 1))
                raise InputError(f"base quaternion q[3:7] = {q[3:7]} has norm {math.sqrt(n2):.6g}, expected 1 (xyzw)")
        return q, v

    def _check_state_slow(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """The detailed checks of :meth:`check_state` (each raises naming the vector and the entry)."""
        q = vector(q, self.nq, f"robot {self.name!r} q")
        v = vector(v, self.nv, f"robot {self.name!r} v")
        for x, bound, what, unit in ((q, self.Q_ABS_MAX, "q", "m, rad"), (v, self.V_ABS_MAX, "v", "m/s, rad/s")):
            i = int(np.argmax(np.abs(x)))
            if not abs(x[i]) <= bound:
                raise InputError(f"robot {self.name!r} {what}[{i}] = {x[i]:.3g} is above the bound |{what}_i| <= "
                                 f"{bound:.0e} ({unit}): not a physical state")
        return q, v

    def update(self, q, v, *, check: bool = True) -> None:
        """Run the one Pinocchio pass of this control step at state (q, v).

        ``check``: validate (q, v) first (:meth:`check_state`) and, after the pass, that M and nle are
        finite (sum(nle) + sum(M), as two dot products); a NaN/inf there raises :class:`InputError`.
        """
        fast = self._kernel_update
        if fast is not None:  # the same pass in C++; 1: a state check failed, the Python path names it
            code = fast(q, v, self.Q_ABS_MAX if check else math.inf, self.V_ABS_MAX if check else math.inf,
                        self.floating_base and check)
            if code != 1:
                if code == 2 and check:
                    self._check_terms()
                self._stamp += 1
                self._updated = True
                return
        if check:
            q, v = self.check_state(q, v)
        self._q[:] = q
        self._v[:] = v
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, self._q, self._v)
        M = self._M
        M[:] = d.M
        np.copyto(M, M.T, where=self._lower)  # symmetrise from the upper triangle
        self._nle[:] = d.nle
        if check and not math.isfinite(self._ones @ self._nle + self._ones2 @ M.ravel()):
            self._check_terms()
        # g = -m Jcom^T g0  (docs/theory.md §4.2: g = -sum J_S^T F_g), b = nle - g
        np.dot(d.Jcom.T, -self.mass * self.gravity, out=self._g)
        np.subtract(self._nle, self._g, out=self._b)
        self._com[:] = d.com[0]
        self._stamp += 1
        self._updated = True

    @property
    def updated(self) -> bool:
        """True once ``update(q, v)`` has run (the model has a state)."""
        return self._updated

    def _check_terms(self) -> None:
        """After a pass whose quick finiteness test failed: raise if M or nle really has a NaN/inf
        (a sum of huge but finite entries may overflow on its own), leaving the model not updated."""
        for x, what in ((self._nle, "nle (the nonlinear effects b + g)"), (self._M, "the mass matrix M")):
            if not np.all(np.isfinite(x)):
                self._updated = False
                raise InputError(f"robot {self.name!r}: {what} is not finite at this state (|q| = "
                                 f"{np.linalg.norm(self._q):.3g}, |v| = {np.linalg.norm(self._v):.3g}): the state "
                                 "overflows the dynamics")

    def _require(self) -> None:
        if not self._updated:
            raise ModelError(f"robot {self.name!r}: call update(q, v) before reading model quantities")

    # ------------------------------------------------------------------ cached quantities
    @property
    def q(self) -> np.ndarray:
        return self._q

    @property
    def v(self) -> np.ndarray:
        return self._v

    @property
    def M(self) -> np.ndarray:
        """Joint-space inertia matrix (full, symmetric), docs/theory.md §4."""
        self._require()
        return self._M

    @property
    def nle(self) -> np.ndarray:
        """Nonlinear effects b + g."""
        self._require()
        return self._nle

    @property
    def g(self) -> np.ndarray:
        """Generalized gravity g(q)."""
        self._require()
        return self._g

    @property
    def b(self) -> np.ndarray:
        """Coriolis and centrifugal terms b(q, v)."""
        self._require()
        return self._b

    @property
    def com(self) -> np.ndarray:
        self._require()
        return self._com

    @property
    def com_jacobian(self) -> np.ndarray:
        """J_com (3 x nv): c-dot = J_com v."""
        self._require()
        return self.data.Jcom

    @property
    def com_velocity(self) -> np.ndarray:
        self._require()
        return self.data.vcom[0]

    @property
    def centroidal_matrix(self) -> np.ndarray:
        """Centroidal momentum matrix A_g (6 x nv): h_g = A_g v, [linear; angular] at the CoM."""
        self._require()
        return self.data.Ag

    @property
    def centroidal_momentum(self) -> np.ndarray:
        self._require()
        return self.data.hg.vector

    def _update_drifts(self) -> None:
        if self._drift_stamp == self._stamp:
            return
        if self.floating_base:
            # Rate of change of spatial momentum at zero acceleration, in base frame, = b[:6]
            oMb = self.data.oMi[1]
            R = oMb.rotation
            f_lin = R @ self._b[:3]
            n_b = R @ self._b[3:6]
            r = oMb.translation - self._com
            self._hg_drift[:3] = f_lin
            # n_b + r x f_lin (np.cross costs ~10 us on 3-vectors)
            r0, r1, r2 = r.tolist()
            f0, f1, f2 = f_lin.tolist()
            n_b[0] += r1 * f2 - r2 * f1
            n_b[1] += r2 * f0 - r0 * f2
            n_b[2] += r0 * f1 - r1 * f0
            self._hg_drift[3:] = n_b
        else:
            pin.computeCentroidalMomentumTimeVariation(
                self.model, self.data, self._q, self._v, np.zeros(self.nv)
            )
            self._hg_drift[:] = self.data.dhg.vector
        self._com_drift[:] = self._hg_drift[:3] / self.mass
        self._drift_stamp = self._stamp

    @property
    def com_drift(self) -> np.ndarray:
        """J_com-dot v: CoM acceleration at zero generalized acceleration."""
        self._require()
        self._update_drifts()
        return self._com_drift

    @property
    def centroidal_drift(self) -> np.ndarray:
        """A_g-dot v: rate of change of h_g at zero generalized acceleration."""
        self._require()
        self._update_drifts()
        return self._hg_drift

    # ------------------------------------------------------------------ frames
    def _frame(self, fid: int) -> _FrameCache:
        c = self._frames.get(fid)
        if c is None:
            c = self._frames[fid] = _FrameCache()
        if c.stamp != self._stamp:
            c.placement = pin.updateFramePlacement(self.model, self.data, fid)
            c.jac_lwa = pin.getFrameJacobian(self.model, self.data, fid, LWA)
            c.stamp = self._stamp
        return c

    def _cached(self, frame) -> _FrameCache:
        """This step's cache of ``frame``; the dict lookup by index skips the name resolution."""
        c = self._frames.get(frame) if frame.__class__ is int else None
        if c is not None and c.stamp == self._stamp and self._updated:
            return c
        self._require()
        return self._frame(self.frame_id(frame))

    def frame_placement(self, frame: str | int) -> pin.SE3:
        """World placement oMf of a frame."""
        return self._cached(frame).placement

    def frame_position(self, frame: str | int) -> np.ndarray:
        return self._cached(frame).placement.translation

    def frame_jacobian(self, frame: str | int, reference: pin.ReferenceFrame = LWA) -> np.ndarray:
        """6 x nv frame Jacobian [linear; angular], LOCAL_WORLD_ALIGNED by default (or LOCAL)."""
        c = self._cached(frame)
        if reference is LWA or reference == LWA:
            return c.jac_lwa
        if reference == LOCAL:
            if c.stamp_jl != self._stamp:
                c.jac_local = pin.getFrameJacobian(self.model, self.data, self.frame_id(frame), LOCAL)
                c.stamp_jl = self._stamp
            return c.jac_local
        raise ModelError("frame_jacobian supports LOCAL_WORLD_ALIGNED and LOCAL")

    def frame_velocity(self, frame: str | int) -> np.ndarray:
        """Spatial velocity [v; w] of the frame origin, LOCAL_WORLD_ALIGNED."""
        c = self._cached(frame)
        if c.stamp_v != self._stamp:
            c.vel_lwa = c.jac_lwa @ self._v
            c.stamp_v = self._stamp
        return c.vel_lwa

    def frame_drift(self, frame: str | int, reference: pin.ReferenceFrame = LWA) -> np.ndarray:
        """J-dot v of the frame (classical acceleration at zero generalized acceleration).

        For point contacts the linear part is the classical acceleration of the contact point
        (docs/theory.md §5: J_c u-dot + J-dot_c u = 0), not the spatial one.
        """
        c = self._cached(frame)
        if reference is LWA or reference == LWA:
            if c.stamp_dl != self._stamp:
                fid = self.frame_id(frame)
                c.drift_lwa = pin.getFrameClassicalAcceleration(self.model, self.data, fid, LWA).vector
                c.stamp_dl = self._stamp
            return c.drift_lwa
        if reference == LOCAL:
            if c.stamp_dlo != self._stamp:
                fid = self.frame_id(frame)
                c.drift_local = pin.getFrameClassicalAcceleration(self.model, self.data, fid, LOCAL).vector
                c.stamp_dlo = self._stamp
            return c.drift_local
        raise ModelError("frame_drift supports LOCAL_WORLD_ALIGNED and LOCAL")

    # ------------------------------------------------------------------ configuration helpers
    def integrate(self, q: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """q (+) dv on the configuration manifold."""
        return pin.integrate(self.model, q, dv)

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """q1 (-) q0 as a tangent vector of size nv."""
        return pin.difference(self.model, q0, q1)

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(q)[(7 if self.floating_base else 0):]

    def standing_configuration(self) -> np.ndarray:
        """Nominal posture with the base raised so the lowest foot sphere touches z = 0."""
        q = self.q0.copy()
        if not self.floating_base or self.profile is None or not self.profile.feet:
            return q
        d = self.model.createData()
        pin.framesForwardKinematics(self.model, d, q)
        zmin = min(d.oMf[self.frame_id(f)].translation[2] for f in self.profile.feet)
        q[2] += self.profile.foot_radius - zmin
        return q

    def random_configuration(self, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
        """A random configuration q (size nq) around the middle of the joint ranges.

        With u_i uniform in [-1, 1], one per joint velocity (na draws, then the base's):

        * a one-coordinate joint (revolute, prismatic) with limits [lo, hi] (each clipped to
          [-pi, pi]; an infinite bound reads as -pi / pi): q = mid + scale * u * (hi - lo) / 2;
        * an unbounded revolute joint (two coordinates, q = (cos theta, sin theta), nq != nv):
          theta = scale * pi * u;
        * any other joint kind (spherical, planar, ...): ``pinocchio.randomConfiguration`` of that
          joint inside its limits (the bounds of ``[-1, 1]`` where the model's are infinite);
        * a floating base: position uniform in [-1, 1]^3 m, orientation a normalised Gaussian
          quaternion (uniform on SO(3)).

        Args:
            rng: the random generator (the draws are reproducible from its seed).
            scale: the fraction of each range sampled (1: all of it).
        Returns:
            q, shape (nq,), Pinocchio's convention (base quaternion xyzw).
        """
        q = self.q0.copy()
        pm, nb = self.model, self.nb
        u = rng.uniform(-1, 1, self.na)
        first = 2 if self.floating_base else 1
        other = []
        for jm in pm.joints[first:]:
            iq, iv = jm.idx_q, jm.idx_v - nb
            if jm.nq == 1 and jm.nv == 1:
                lo = max(pm.lowerPositionLimit[iq], -np.pi) if np.isfinite(pm.lowerPositionLimit[iq]) else -np.pi
                hi = min(pm.upperPositionLimit[iq], np.pi) if np.isfinite(pm.upperPositionLimit[iq]) else np.pi
                q[iq] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * scale * u[iv]
            elif jm.nq == 2 and jm.nv == 1:  # unbounded revolute: (cos, sin)
                theta = scale * np.pi * u[iv]
                q[iq], q[iq + 1] = np.cos(theta), np.sin(theta)
            else:
                other.append(jm)
        if other:
            lo = np.where(np.isfinite(pm.lowerPositionLimit), pm.lowerPositionLimit, -1.0)
            hi = np.where(np.isfinite(pm.upperPositionLimit), pm.upperPositionLimit, 1.0)
            qr = pin.randomConfiguration(pm, lo, hi)
            for jm in other:
                q[jm.idx_q:jm.idx_q + jm.nq] = qr[jm.idx_q:jm.idx_q + jm.nq]
        if self.floating_base:
            q[:3] = rng.uniform(-1, 1, 3)
            quat = rng.standard_normal(4)
            q[3:7] = quat / np.linalg.norm(quat)
        return q

    def summary(self) -> str:
        lines = [
            f"robot {self.name}: {'floating' if self.floating_base else 'fixed'} base, "
            f"nq={self.nq} nv={self.nv} na={self.na}, mass {self.mass:.3f} kg",
            f"  joints: {', '.join(self.joint_names)}",
            f"  torque limits [N m]: {np.array2string(self.tau_limit, precision=2)}",
        ]
        if self.profile is not None and self.profile.feet:
            lines.append(f"  feet: {', '.join(self.profile.feet)} (radius {self.profile.foot_radius} m)")
        if self.profile is not None and self.profile.end_effector:
            lines.append(f"  end effector: {self.profile.end_effector}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, nv={self.nv}, floating_base={self.floating_base})"
