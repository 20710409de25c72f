"""Wheeled mobile robots: unicycle, differential drive, bicycle.

Theory: docs/theory.md §12 (mobile robotics).  Pfaffian constraints
``A^T(q) q_dot = 0`` and input maps ``q_dot = G(q) u`` whose columns span
``null(A^T(q))``.

Conventions: planar world frame, x/y in metres, heading ``theta`` from the
world x axis, counter-clockwise positive; body frame x forward, y left.
Lateral (sideways) body velocity ``v_lat = -sin(theta) x_dot + cos(theta) y_dot
= -A^T q_dot`` for the unicycle.

Bicycle (docs/theory.md §12.3): ``q = (x, y, theta, phi)`` with ``(x, y)`` the *rear*
wheel contact point, ``phi`` the steering angle, wheelbase ``L``.  The textbook
``G(q)`` is the front-wheel-drive map (input ``v_f`` = front wheel speed,
``phi_dot``); the rear-wheel-drive map (input ``v`` = rear speed) is
``[cos th, sin th, tan(phi)/L, 0]``.  Both satisfy ``A^T G = 0``.

IDK stacking (for the whole-body solver)
----------------------------------------
:func:`nonholonomic_rows` returns ``(A, b)`` with ``A`` of shape ``(k, nv)``
and ``b = 0`` such that the no-slip constraint is ``A v = b`` for the
model's generalized velocity ``v``.  Append these rows to the *equality*
constraints of the velocity-level IDK QP (hard rows, not a weighted task);
for acceleration-level QPs use ``A v_dot = -A_dot v`` (:func:`nonholonomic_rows_dot`).
Two base layouts are supported:

* ``frame="world"``: three 1-dof joints (prismatic x, prismatic y, revolute z)
  whose velocities are world-frame ``(x_dot, y_dot, theta_dot)``: row
  ``[sin th, -cos th, 0]`` (docs/theory.md §12.1).
* ``frame="local"``: a Pinocchio ``JointModelPlanar`` whose velocity is the
  *body-frame* ``(v_x, v_y, omega)``: row ``[0, -1, 0]`` (no ``q`` dependence).

:func:`planar_base_layout` finds either layout in a Pinocchio model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = [
    "wrap_angle",
    "Unicycle",
    "DifferentialDrive",
    "Bicycle",
    "KanayamaController",
    "circle_reference",
    "lateral_velocity",
    "nonholonomic_rows",
    "nonholonomic_rows_dot",
    "planar_base_layout",
]


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def lateral_velocity(theta: float, xdot: float, ydot: float) -> float:
    """Body-frame sideways velocity ``-sin(th) x_dot + cos(th) y_dot``."""
    return float(-np.sin(theta) * xdot + np.cos(theta) * ydot)


class Unicycle:
    """``q = (x, y, theta)``, inputs ``u = (v, omega)`` (docs/theory.md §12.1)."""

    nq = 3

    @staticmethod
    def constraint(q) -> np.ndarray:
        """``A^T(q) = [[sin th, -cos th, 0]]`` (1 x 3)."""
        th = q[2]
        return np.array([[np.sin(th), -np.cos(th), 0.0]])

    @staticmethod
    def input_map(q) -> np.ndarray:
        """``G(q) = [[cos th, 0], [sin th, 0], [0, 1]]`` (3 x 2)."""
        th = q[2]
        return np.array([[np.cos(th), 0.0], [np.sin(th), 0.0], [0.0, 1.0]])

    @staticmethod
    def qdot(q, u) -> np.ndarray:
        return Unicycle.input_map(q) @ np.asarray(u, float)

    @staticmethod
    def step(q, v: float, omega: float, dt: float) -> np.ndarray:
        """Exact integration for constant ``(v, omega)`` over ``dt`` (arc of circle)."""
        x, y, th = np.asarray(q, float)
        dth = omega * dt
        if abs(dth) > 1e-9:
            x += v / omega * (np.sin(th + dth) - np.sin(th))
            y -= v / omega * (np.cos(th + dth) - np.cos(th))
        else:  # second-order Taylor of the arc
            x += v * dt * (np.cos(th) - 0.5 * dth * np.sin(th))
            y += v * dt * (np.sin(th) + 0.5 * dth * np.cos(th))
        return np.array([x, y, th + dth])


@dataclass
class DifferentialDrive(Unicycle):
    """Differential drive (docs/theory.md §12.2): wheel radius ``r``, track ``d``
    (distance between the wheels).  ``v = r (wR + wL)/2``, ``omega = r (wR - wL)/d``."""

    r: float = 0.1
    d: float = 0.5

    def wheels_to_twist(self, wR: float, wL: float) -> tuple[float, float]:
        return self.r * (wR + wL) / 2.0, self.r * (wR - wL) / self.d

    def twist_to_wheels(self, v: float, omega: float) -> tuple[float, float]:
        return (v + omega * self.d / 2.0) / self.r, (v - omega * self.d / 2.0) / self.r

    def step_wheels(self, q, wR: float, wL: float, dt: float) -> np.ndarray:
        v, w = self.wheels_to_twist(wR, wL)
        return self.step(q, v, w, dt)


@dataclass
class Bicycle:
    """Kinematic bicycle (docs/theory.md §12.3), ``q = (x, y, theta, phi)``, wheelbase ``L``."""

    L: float = 1.0
    drive: str = "front"  # "front" (the textbook G) or "rear"
    nq = 4

    def constraint(self, q) -> np.ndarray:
        """``A^T(q)`` (2 x 4): rear and front wheel no-slip rows."""
        _, _, th, ph = q
        return np.array([[np.sin(th), -np.cos(th), 0.0, 0.0],
                         [np.sin(th + ph), -np.cos(th + ph), -self.L * np.cos(ph), 0.0]])

    def input_map(self, q) -> np.ndarray:
        """``G(q)`` (4 x 2), inputs ``(v_drive, phi_dot)``."""
        _, _, th, ph = q
        if self.drive == "front":
            c1 = [np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), np.sin(ph) / self.L, 0.0]
        elif self.drive == "rear":
            c1 = [np.cos(th), np.sin(th), np.tan(ph) / self.L, 0.0]
        else:
            raise InputError("drive must be 'front' or 'rear'")
        return np.column_stack([c1, [0.0, 0.0, 0.0, 1.0]])

    def qdot(self, q, u) -> np.ndarray:
        return self.input_map(q) @ np.asarray(u, float)

    def step(self, q, v: float, phi_dot: float, dt: float, substeps: int = 4) -> np.ndarray:
        """RK4 integration of ``q_dot = G(q) u`` (ZOH inputs)."""
        q = np.asarray(q, float)
        u = (v, phi_dot)
        h = dt / substeps
        for _ in range(substeps):
            k1 = self.qdot(q, u)
            k2 = self.qdot(q + 0.5 * h * k1, u)
            k3 = self.qdot(q + 0.5 * h * k2, u)
            k4 = self.qdot(q + h * k3, u)
            q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return q


# --------------------------------------------------------------------------
# trajectory tracking
# --------------------------------------------------------------------------
@dataclass
class KanayamaController:
    """Unicycle tracking law of Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi,
    "A stable tracking control method for an autonomous mobile robot",
    IEEE ICRA 1990::

        [e_x, e_y] = R(theta)^T (p_ref - p),   e_th = wrap(th_ref - th)
        v     = v_ref cos(e_th) + k_x e_x
        omega = omega_ref + v_ref (k_y e_y + k_th sin(e_th))

    Asymptotically stable (Lyapunov) for ``v_ref > 0`` and ``k_x, k_y, k_th > 0``.
    """

    k_x: float = 1.0
    k_y: float = 4.0
    k_th: float = 2.0

    def errors(self, q, q_ref) -> np.ndarray:
        th = q[2]
        dx, dy = q_ref[0] - q[0], q_ref[1] - q[1]
        return np.array([np.cos(th) * dx + np.sin(th) * dy,
                         -np.sin(th) * dx + np.cos(th) * dy,
                         float(wrap_angle(q_ref[2] - th))])

    def __call__(self, q, q_ref, v_ref: float, omega_ref: float) -> tuple[float, float]:
        ex, ey, eth = self.errors(q, q_ref)
        v = v_ref * np.cos(eth) + self.k_x * ex
        w = omega_ref + v_ref * (self.k_y * ey + self.k_th * np.sin(eth))
        return float(v), float(w)


def circle_reference(t, radius: float = 1.0, speed: float = 0.5, center=(0.0, 0.0)):
    """Counter-clockwise circle: returns ``(q_ref, v_ref, omega_ref)``."""
    w = speed / radius
    a = w * t
    q = np.array([center[0] + radius * np.sin(a), center[1] - radius * np.cos(a) + radius, a])
    return q, speed, w


# --------------------------------------------------------------------------
# IDK rows
# --------------------------------------------------------------------------
def nonholonomic_rows(q_base, v_indices, nv: int, frame: str = "world", steer_index: int | None = None,
                      steer: float = 0.0, wheelbase: float | None = None):
    """No-slip equality rows ``A v = 0`` for a planar base inside a model's ``v``.

    Parameters
    ----------
    q_base : ``(x, y, theta)`` (only ``theta`` is used) or a scalar ``theta``.
    v_indices : indices ``(i_x, i_y, i_theta)`` of the base velocities in ``v``.
    nv : model velocity dimension.
    frame : ``"world"`` (x/y/theta velocities in the world frame; row
        ``[sin th, -cos th, 0]``) or ``"local"`` (Pinocchio planar joint,
        body-frame ``(v_x, v_y, omega)``; row ``[0, -1, 0]``).
    steer_index, steer, wheelbase : optional bicycle front-wheel row
        (``frame="world"`` only): ``[sin(th+phi), -cos(th+phi), -L cos(phi)]``
        on the base columns (the steering velocity column stays 0).

    Returns
    -------
    ``(A, b)``: ``A`` (k x nv), ``b = zeros(k)``; stack as hard equality rows.
    """
    th = float(np.atleast_1d(q_base)[-1] if np.ndim(q_base) == 0 else np.asarray(q_base)[2])
    ix, iy, ith = (int(i) for i in v_indices)
    if max(ix, iy, ith) >= nv:
        raise IndexError("v_indices out of range for nv")
    rows = []
    if frame == "world":
        r = np.zeros(nv)
        r[ix], r[iy] = np.sin(th), -np.cos(th)
        rows.append(r)
        if steer_index is not None:
            if wheelbase is None:
                raise InputError("wheelbase is required for the front-wheel row")
            r2 = np.zeros(nv)
            r2[ix], r2[iy] = np.sin(th + steer), -np.cos(th + steer)
            r2[ith] = -wheelbase * np.cos(steer)
            rows.append(r2)
    elif frame == "local":
        if steer_index is not None:
            raise NotImplementedError("front-wheel row only for frame='world'")
        r = np.zeros(nv)
        r[iy] = -1.0
        rows.append(r)
    else:
        raise InputError("frame must be 'world' or 'local'")
    A = np.vstack(rows)
    return A, np.zeros(A.shape[0])


def nonholonomic_rows_dot(q_base, v, v_indices, nv: int, frame: str = "world"):
    """Acceleration-level rows: ``A a = -A_dot v`` (returns ``(A, rhs)``)."""
    A, _ = nonholonomic_rows(q_base, v_indices, nv, frame)
    if frame == "local":
        return A, np.zeros(1)
    th = float(np.asarray(q_base)[2]) if np.ndim(q_base) else float(q_base)
    ix, iy, ith = v_indices
    thd = v[ith]
    Adot_v = (np.cos(th) * v[ix] + np.sin(th) * v[iy]) * thd
    return A, np.array([-Adot_v])


def planar_base_layout(model, q=None):
    """Find a planar base in a Pinocchio model.

    Returns ``(v_indices, frame, theta)``: either the ``JointModelPlanar``
    (``frame="local"``) or the first PX, PY, RZ joints (``frame="world"``,
    assumed chained at the root with identity placements).  ``theta`` is read
    from ``q`` if given.
    """
    names = [j.shortname() for j in model.joints]
    for jid, n in enumerate(names):
        if n == "JointModelPlanar":
            j = model.joints[jid]
            iv, iq = j.idx_v, j.idx_q
            th = None if q is None else float(np.arctan2(q[iq + 3], q[iq + 2]))
            return (iv, iv + 1, iv + 2), "local", th
    idx = {}
    for jid, n in enumerate(names):
        for key in ("PX", "PY", "RZ"):
            if n.endswith(key) and key not in idx:
                idx[key] = jid
    if len(idx) == 3:
        js = [model.joints[idx[k]] for k in ("PX", "PY", "RZ")]
        th = None if q is None else float(q[js[2].idx_q])
        return tuple(j.idx_v for j in js), "world", th
    raise InputError("no planar base (JointModelPlanar or PX/PY/RZ chain) in the model")
