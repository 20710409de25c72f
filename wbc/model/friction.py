"""Joint friction: smoothed Coulomb plus viscous, the feed-forward that cancels it.

The friction torque acting on joint i (N m, or N for a prismatic joint) at joint velocity v_i
(rad/s or m/s) is modelled as (Olsson et al., "Friction models and friction compensation", European
Journal of Control 4(3), 1998, the static "Coulomb + viscous" model)::

    tau_friction,i = -( F_c,i * tanh(v_i / v_eps) + F_v,i * v_i )

* ``F_c`` (coulomb, N m): the magnitude of the dry (Coulomb) friction; ``tanh(v / v_eps)`` replaces
  ``sign(v)`` so the torque is continuous (within 1 % of ``F_c`` for ``|v| > 2.65 v_eps``);
* ``F_v`` (viscous, N m s/rad): the viscous coefficient;
* ``v_eps`` (rad/s): the smoothing velocity.

:meth:`JointFriction.torque` returns the compensation ``F_c tanh(v / v_eps) + F_v v``, the torque a
controller adds to its command to cancel the friction (``-tau_friction``). The MuJoCo plant applies
the same two terms as joint ``frictionloss`` (F_c, MuJoCo's dry-friction constraint, which sticks at
v = 0 instead of smoothing) and ``damping`` (F_v).

Armature (rotor inertia reflected through the gear, kg m^2) is no friction but lives with it in the
profile's ``[dynamics]`` table: it adds to the diagonal of the joint-space inertia matrix,
M + diag(armature) (``pinocchio.Model.armature``, which the CRBA includes).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

#: default smoothing velocity of the Coulomb term (rad/s)
DEFAULT_V_EPS = 0.01


def _nonnegative(x, n: int, name: str) -> np.ndarray:
    """A scalar broadcast to, or a vector of, size ``n``, finite and >= 0 (:class:`InputError`)."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise InputError(f"joint friction {name} must be a scalar or a vector of size {n}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"joint friction {name} must be finite, got {a}")
    if np.any(a < 0):
        raise InputError(f"joint friction {name} must be >= 0 (friction dissipates), got {a}: "
                         f"negative at joints {np.flatnonzero(a < 0).tolist()}")
    return a.copy()


class JointFriction:
    """Smoothed Coulomb plus viscous friction of ``n`` joints (see the module docstring).

    ``coulomb`` (N m) and ``viscous`` (N m s/rad): scalars or vectors of size ``n``, >= 0 (a negative
    value raises :class:`InputError`). ``v_eps`` (rad/s, > 0) smooths the Coulomb term.
    """

    def __init__(self, n: int, coulomb=0.0, viscous=0.0, *, v_eps: float = DEFAULT_V_EPS):
        if int(n) != n or n < 0:
            raise InputError(f"joint friction: the number of joints must be a non-negative integer, got {n}")
        self.n = int(n)
        self.coulomb = _nonnegative(coulomb, self.n, "coulomb")
        self.viscous = _nonnegative(viscous, self.n, "viscous")
        if not (np.isfinite(v_eps) and v_eps > 0):
            raise InputError(f"joint friction v_eps must be positive (rad/s), got {v_eps}")
        self.v_eps = float(v_eps)

    def torque(self, v) -> np.ndarray:
        """Compensation torque F_c tanh(v / v_eps) + F_v v (N m) at joint velocities ``v`` (n, rad/s):
        the negative of the friction torque acting on the joints."""
        v = np.asarray(v, dtype=float)
        if v.shape != (self.n,):
            raise InputError(f"joint friction: v must be a vector of size {self.n}, got shape {v.shape}")
        return self.coulomb * np.tanh(v / self.v_eps) + self.viscous * v

    @property
    def is_zero(self) -> bool:
        return not (self.coulomb.any() or self.viscous.any())

    def __repr__(self) -> str:
        return f"JointFriction(coulomb={self.coulomb.tolist()}, viscous={self.viscous.tolist()}, v_eps={self.v_eps})"


# The profile's ``[dynamics]`` fields (``RobotProfile.coulomb / viscous / armature``): these two
# readers are the one place that reads them.
def profile_friction(profile, na: int, *, v_eps: float = DEFAULT_V_EPS) -> JointFriction | None:
    """The :class:`JointFriction` of a profile's ``[dynamics] coulomb, viscous`` (None if it gives
    neither), for ``na`` actuated joints."""
    c, v = (None, None) if profile is None else (profile.coulomb, profile.viscous)
    if c is None and v is None:
        return None
    return JointFriction(na, 0.0 if c is None else c, 0.0 if v is None else v, v_eps=v_eps)


def profile_armature(profile, na: int) -> np.ndarray | None:
    """The profile's ``[dynamics] armature`` (kg m^2) as a vector of size ``na`` (None if absent)."""
    a = None if profile is None else profile.armature
    return None if a is None else _nonnegative(a, na, "armature")
