"""Raibert-style foot placement.

The heuristic (M. Raibert, *Legged Robots That Balance*, MIT Press 1986, ch. 2 and 5: place the
foot half a stance-length ahead of the hip, plus a velocity-error correction) in the form used on
the MIT Cheetah 3 (Bledt et al. 2018, Di Carlo et al. 2018)::

    p_hip'  = p_hip + v t_td + (R_z(wz t_td) - I) r                 hip at touchdown (t_td ahead)
    p_foot  = p_hip' + (T_st / 2) v                                 symmetric stance (Raibert)
                     + (R_z(wz T_st / 2) - I) r'                    hip rotation by the yaw rate
                     + k_v (v - v_cmd)                              velocity-error feedback
                     + 1/2 sqrt(h / g) (v x w)                      centrifugal term, w = (0, 0, wz)
    p_foot_z = ground_height                                         projected to the ground

with ``r`` the horizontal offset of the hip from the base (``r'`` the same offset rotated to
touchdown), ``h`` the base height and ``(v x w) = (vy wz, -vx wz, 0)``. The horizontal distance from
the hip's ground projection is clipped to ``max_step`` (reachable radius of the leg, see
:func:`max_step_from_leg_length`). Only horizontal components of the velocities are used.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

_G = 9.81


def max_step_from_leg_length(leg_length: float, hip_height: float, margin: float = 0.8) -> float:
    """Reachable horizontal radius around the hip: ``margin * sqrt(L^2 - h^2)`` (ValueError if h >= L)."""
    if not (leg_length > 0.0 and math.isfinite(leg_length)):
        raise InputError(f"leg_length must be > 0 m, got {leg_length}")
    if not (0.0 < hip_height < leg_length):
        raise InputError(f"hip height {hip_height} m must be in (0, leg_length = {leg_length} m): "
                         "the leg cannot reach the ground / would be straight")
    if not (0.0 < margin <= 1.0):
        raise InputError(f"margin must be in (0, 1], got {margin}")
    return margin * math.sqrt(leg_length * leg_length - hip_height * hip_height)


def raibert_target(hip_position_world, base_velocity_world, command_velocity_world, yaw_rate: float,
                   stance_duration: float, base_height: float, k_v: float | None = None, g: float = _G,
                   ground_height: float = 0.0, max_step: float | None = None,
                   base_position_world=None, time_to_touchdown: float = 0.0, out=None):
    """Foot target (world) and a ``clipped`` flag: ``(p_foot (3,), clipped: bool)``.

    * ``hip_position_world``: hip (or shoulder) position now;
    * ``base_velocity_world`` / ``command_velocity_world``: measured and commanded base linear
      velocity (world; only x, y used);
    * ``yaw_rate``: base yaw rate (commanded, or measured) [rad/s];
    * ``stance_duration`` T_st [s]; ``base_height`` h [m] (above the ground);
    * ``k_v``: velocity-feedback gain [s], default ``0.5 sqrt(h / g)``;
    * ``max_step``: clip the horizontal distance from the hip projection (None: no clipping);
    * ``base_position_world``: if given, the hip offset r = hip - base is rotated by the yaw rate
      (terms with ``R_z``); otherwise those terms are left out;
    * ``time_to_touchdown``: predict the hip at touchdown (for re-planning during the swing);
    * ``out``: optional preallocated (3,) array for the result.
    """
    if stance_duration < 0.0 or base_height <= 0.0 or g <= 0.0:
        raise InputError(f"raibert_target: need stance_duration >= 0, base_height > 0, g > 0; got "
                         f"{stance_duration}, {base_height}, {g}")
    hp = hip_position_world
    vx, vy = float(base_velocity_world[0]), float(base_velocity_world[1])
    cx, cy = float(command_velocity_world[0]), float(command_velocity_world[1])
    wz = float(yaw_rate)
    if k_v is None:
        k_v = 0.5 * math.sqrt(base_height / g)
    hx, hy = float(hp[0]), float(hp[1])
    rx = ry = 0.0
    if base_position_world is not None:
        rx, ry = hx - float(base_position_world[0]), hy - float(base_position_world[1])
    # hip at touchdown
    if time_to_touchdown > 0.0:
        c, s = math.cos(wz * time_to_touchdown), math.sin(wz * time_to_touchdown)
        rx2, ry2 = c * rx - s * ry, s * rx + c * ry
        hx += vx * time_to_touchdown + rx2 - rx
        hy += vy * time_to_touchdown + ry2 - ry
        rx, ry = rx2, ry2
    half = 0.5 * stance_duration
    c, s = math.cos(wz * half), math.sin(wz * half)
    dx = half * vx + (c * rx - s * ry - rx) + k_v * (vx - cx)
    dy = half * vy + (s * rx + c * ry - ry) + k_v * (vy - cy)
    kc = 0.5 * math.sqrt(base_height / g)
    dx += kc * vy * wz
    dy -= kc * vx * wz
    clipped = False
    if max_step is not None:
        n = math.hypot(dx, dy)
        if n > max_step:
            f = max_step / n
            dx *= f
            dy *= f
            clipped = True
    if out is None:
        out = np.empty(3)
    out[0] = hx + dx
    out[1] = hy + dy
    out[2] = ground_height
    return out, clipped
