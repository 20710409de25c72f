"""Velocity commands and the integrated base reference.

:class:`VelocityCommand` rate-limits a body-frame command ``(vx, vy, wz)`` (per-axis acceleration
limits: ``|du/dt| <= a_max``, the reference reaches the command along a ramp).

:class:`BaseReference` integrates the planar base pose ``(x, y, yaw)`` plus a height from that
reference every step. For body velocity ``u = (vx, vy)`` and yaw rate ``wz`` held over a step dt
(mid-step values of the ramp), the exact planar flow is used::

    yaw+ = yaw + wz dt
    [x, y]+ = [x, y] + R(yaw) M(wz dt) u dt,   M(th) = [[sin th / th, -(1 - cos th) / th],
                                                        [(1 - cos th) / th,  sin th / th]]

so constant ``(vx, wz)`` traces a circle of radius ``vx / wz`` exactly. World velocity and
acceleration: ``v_w = R(yaw) u``, ``a_w = R(yaw) du/dt + wz * (-v_w,y, v_w,x)``.

:func:`check_feasible` rejects commands a gait cannot follow with the leg's reach.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from .raibert import max_step_from_leg_length
from .scheduler import GaitSchedule, make_gait


class InfeasibleCommandError(InputError):
    """A velocity command that the gait cannot follow (a ``ValueError``)."""


def _ramp(cur: float, target: float, step: float) -> float:
    d = target - cur
    if d > step:
        return cur + step
    if d < -step:
        return cur - step
    return target


class VelocityCommand:
    """Acceleration-limited body-frame velocity reference.

    ``VelocityCommand(max_acc=(1.0, 1.0), max_yaw_acc=2.0, max_speed=None, max_yaw_rate=None)``:
    ``set(vx, vy, wz)`` sets the target; ``step(dt)`` moves ``.value = [vx, vy, wz]`` toward it by at
    most ``max_acc * dt`` per axis and stores the applied rate in ``.rate``.
    """

    def __init__(self, max_acc=(1.0, 1.0), max_yaw_acc: float = 2.0, max_speed: float | None = None,
                 max_yaw_rate: float | None = None):
        ax, ay = (float(max_acc), float(max_acc)) if np.isscalar(max_acc) else (float(max_acc[0]), float(max_acc[1]))
        if not (ax > 0 and ay > 0 and max_yaw_acc > 0):
            raise InputError(f"acceleration limits must be > 0, got {max_acc}, {max_yaw_acc}")
        self.max_acc = (ax, ay, float(max_yaw_acc))
        self.max_speed = max_speed
        self.max_yaw_rate = max_yaw_rate
        self.target = np.zeros(3)
        self.value = np.zeros(3)
        self.rate = np.zeros(3)

    def set(self, vx: float, vy: float = 0.0, wz: float = 0.0) -> None:
        """Set the commanded body velocity (clipped to max_speed / max_yaw_rate if given)."""
        if not all(math.isfinite(x) for x in (vx, vy, wz)):
            raise InputError(f"velocity command must be finite, got {(vx, vy, wz)}")
        if self.max_speed is not None:
            n = math.hypot(vx, vy)
            if n > self.max_speed:
                vx, vy = vx * self.max_speed / n, vy * self.max_speed / n
        if self.max_yaw_rate is not None:
            wz = max(-self.max_yaw_rate, min(self.max_yaw_rate, wz))
        self.target[0], self.target[1], self.target[2] = vx, vy, wz

    def step(self, dt: float) -> np.ndarray:
        """Advance by dt; returns ``.value`` (updated in place)."""
        if dt <= 0.0:
            self.rate[:] = 0.0
            return self.value
        # in Python floats: the arrays read once (tolist) and written element-wise (a 3-vector
        # 0.39 us, where a[:] = tuple converts the tuple, 0.86 us; loaded machine)
        val, rate = self.value, self.rate
        (u0, u1, u2), (c0, c1, c2), (a0, a1, a2) = val.tolist(), self.target.tolist(), self.max_acc
        n0, n1, n2 = _ramp(u0, c0, a0 * dt), _ramp(u1, c1, a1 * dt), _ramp(u2, c2, a2 * dt)
        val[0], val[1], val[2] = n0, n1, n2
        rate[0], rate[1], rate[2] = (n0 - u0) / dt, (n1 - u1) / dt, (n2 - u2) / dt
        return val

    def reset(self, vx: float = 0.0, vy: float = 0.0, wz: float = 0.0) -> None:
        self.value[:] = (vx, vy, wz)
        self.target[:] = (vx, vy, wz)
        self.rate[:] = 0.0


class BaseReference:
    """Planar base reference integrated from a :class:`VelocityCommand`.

    ``BaseReference(x=0, y=0, yaw=0, height=0.3, command=None, max_height_rate=0.1)``.
    After ``step(dt)``: ``position`` (3,) = (x, y, z), ``velocity`` (3,), ``acceleration`` (3,)
    in world; ``yaw``, ``yaw_rate``, ``yaw_acc``; ``body_velocity`` = command value (vx, vy, wz).
    The height moves toward ``set_height(h)`` at ``max_height_rate``.
    """

    def __init__(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, height: float = 0.3,
                 command: VelocityCommand | None = None, max_height_rate: float = 0.1):
        self.command = command if command is not None else VelocityCommand()
        self.position = np.array([x, y, height], dtype=float)
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)
        self.yaw = float(yaw)
        self.yaw_rate = 0.0
        self.yaw_acc = 0.0
        self.height_target = float(height)
        self.max_height_rate = float(max_height_rate)
        self.t = 0.0

    @property
    def body_velocity(self) -> np.ndarray:
        return self.command.value

    def set_command(self, vx: float, vy: float = 0.0, wz: float = 0.0) -> None:
        self.command.set(vx, vy, wz)

    def set_height(self, height: float) -> None:
        if not (math.isfinite(height) and height > 0.0):
            raise InputError(f"base height must be > 0, got {height}")
        self.height_target = float(height)

    def reset(self, x: float, y: float, yaw: float, height: float | None = None) -> None:
        """Re-anchor the pose (e.g. to the measured base) keeping the current velocity reference."""
        self.position[0], self.position[1], self.yaw = x, y, yaw
        if height is not None:
            self.position[2] = self.height_target = height

    def step(self, dt: float) -> "BaseReference":
        """Advance by ``dt`` (ramp the command, integrate the pose); returns self."""
        # in Python floats, each array read once and written element-wise (element-wise numpy reads
        # and writes: 4.5 us a step with the command's, whole-array ones 3.4 us; medians, interleaved)
        cmd = self.command
        u0x, u0y, w0 = cmd.value.tolist()
        cmd.step(dt)
        ux, uy, wz = cmd.value.tolist()
        ar0, ar1, ar2 = cmd.rate.tolist()
        px, py, pz = self.position.tolist()
        mx, my, mw = 0.5 * (u0x + ux), 0.5 * (u0y + uy), 0.5 * (w0 + wz)
        th = mw * dt
        if abs(th) < 1e-6:
            sa, ca = 1.0 - th * th / 6.0, 0.5 * th
        else:
            sa, ca = math.sin(th) / th, (1.0 - math.cos(th)) / th
        bx = (sa * mx - ca * my) * dt
        by = (ca * mx + sa * my) * dt
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        px += c * bx - s * by
        py += s * bx + c * by
        self.yaw += th
        self.yaw_rate = wz
        self.yaw_acc = ar2
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        vwx, vwy = c * ux - s * uy, s * ux + c * uy
        # height: rate-limited
        dz = self.height_target - pz
        lim = self.max_height_rate * dt
        dz = max(-lim, min(lim, dz))
        p, v, a = self.position, self.velocity, self.acceleration  # (element-wise writes, as in the command)
        p[0], p[1], p[2] = px, py, pz + dz
        v[0], v[1], v[2] = vwx, vwy, dz / dt if dt > 0 else 0.0
        a[0], a[1], a[2] = c * ar0 - s * ar1 - wz * vwy, s * ar0 + c * ar1 + wz * vwx, 0.0
        self.t += dt
        return self


def check_feasible(vx: float, vy: float, wz: float, gait, leg_length: float | None = None,
                   hip_height: float | None = None, hip_offset: float = 0.0, margin: float = 0.8,
                   max_step: float | None = None, max_swing_speed: float | None = None) -> float:
    """Raise :class:`InfeasibleCommandError` (a ValueError) if ``gait`` cannot follow ``(vx, vy, wz)``.

    During a stance of ``T_st = d T`` the hip moves ``|v_hip| T_st`` over the planted foot, with
    ``|v_hip| <= |(vx, vy)| + |wz| hip_offset`` (``hip_offset``: horizontal hip distance from the
    base centre). With the Raibert placement (foot half a stance-length ahead of the hip) the foot
    stays within ``|v_hip| T_st / 2`` of the hip, so the command is feasible iff::

        |v_hip| T_st <= 2 max_step,     max_step = margin sqrt(L^2 - h^2)   (or given)

    Optionally the swing foot speed ``|v_hip| T / T_sw`` (stride over swing time) must not exceed
    ``max_swing_speed``. ``stand`` (no swing) only accepts a zero command. ``hip_height`` defaults
    to 0.8 L. Returns the utilisation ``|v_hip| T_st / (2 max_step)`` (<= 1).
    """
    for name, x in (("vx", vx), ("vy", vy), ("wz", wz)):
        if not math.isfinite(x):
            raise InfeasibleCommandError(f"command {name} = {x} is not finite")
    sched = gait if isinstance(gait, GaitSchedule) else make_gait(gait)
    speed = math.hypot(vx, vy) + abs(wz) * hip_offset
    if sched.duty >= 1.0:
        if speed > 0.0 or wz != 0.0:
            raise InfeasibleCommandError(
                f"gait {sched.name!r} never lifts a foot: it cannot follow (vx, vy, wz) = ({vx}, {vy}, {wz}); "
                "switch to a stepping gait first")
        return 0.0
    if max_step is None:
        if leg_length is None:
            raise InputError("check_feasible needs leg_length (or max_step)")
        max_step = max_step_from_leg_length(leg_length, 0.8 * leg_length if hip_height is None else hip_height,
                                            margin)
    t_st = sched.stance_duration
    stride = speed * t_st
    if stride > 2.0 * max_step:
        vmax = 2.0 * max_step / t_st
        raise InfeasibleCommandError(
            f"command (vx, vy, wz) = ({vx}, {vy}, {wz}) needs a step of {stride:.3f} m per stance "
            f"({speed:.3f} m/s x T_st {t_st:.3f} s) with gait {sched.name!r}, beyond the leg's "
            f"{2.0 * max_step:.3f} m (2 x max_step {max_step:.3f} m); at most {vmax:.3f} m/s with this "
            "gait: lower the speed, shorten the period or lower the duty factor")
    if max_swing_speed is not None:
        sw = speed * sched.period / sched.swing_duration
        if sw > max_swing_speed:
            raise InfeasibleCommandError(
                f"command ({vx}, {vy}, {wz}) with gait {sched.name!r} needs a swing-foot speed of "
                f"{sw:.3f} m/s > max_swing_speed {max_swing_speed:.3f} m/s")
    return stride / (2.0 * max_step)
