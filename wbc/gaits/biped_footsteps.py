"""Biped footsteps from a velocity command, and the ZMP plan they imply.

Footstep poses are ``(x, y, yaw)`` of a sole frame on the floor (world, m and rad). Feet are indexed
``LEFT = 0``, ``RIGHT = 1``. One *step* is a single-support phase of ``t_single`` s (the swing foot
in the air) followed by a double-support phase of ``t_double`` s; the step period is
``T = t_single + t_double``.

Placement (:meth:`FootstepPlanner.plan`). A virtual body ``b = (x, y, yaw)`` advances by one period
of the command each step, on the exact planar flow of :class:`wbc.gaits.command.BaseReference`
(constant ``(vx, vy, wz)`` traces a circle of radius vx / wz). The swing foot ``s`` (sign
``sigma = +1`` left, ``-1`` right) lands at::

    p = b_{k+1} + R(yaw_{k+1}) [0, sigma (w / 2 + |vy| T / 2)],       yaw_foot = yaw_{k+1}

so the feet are ``w`` apart after the trailing foot's step and ``w + 2 |vy| T`` after the leading
one (the closing step never narrows the stance below ``w``), and the body moves ``(vx, vy) T`` per
step. Limits (:meth:`FootstepPlanner.check_command`): ``|vx| T <= max_length``,
``2 |vy| T <= max_lateral``, ``|wz| T <= max_yaw``; a command beyond them is an
:class:`~wbc.gaits.command.InfeasibleCommandError` (the caller's input, with the limit named).

Start and stop. From standing, the first step lifts after an initial double support of
``t_start`` s (the ZMP moves from between the feet onto the first stance sole); the first swing foot
is the one on the side of the motion (left for vy > 0 or wz > 0, else right). A stop (command
zero) adds one closing step that puts the swing foot ``w`` beside the stance foot with its yaw, then
a final double support of ``t_stop`` s moving the ZMP to the feet's midpoint.

ZMP plan (:func:`zmp_segments`): constant at the stance sole's centre in single support, linear
from one sole centre to the next in double support, to the midpoint of the feet after a stop. It
is the input of :class:`wbc.gaits.dcm.DCMPlan`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .command import BaseReference, InfeasibleCommandError, VelocityCommand
from .dcm import ZmpSegment

LEFT, RIGHT = 0, 1
SIDE_NAMES = ("left", "right")


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def foot_point(pose, offset) -> np.ndarray:
    """World xy of the point ``offset`` (xy in the foot frame) of a foot at ``pose`` = (x, y, yaw)."""
    return np.asarray(pose[:2], float) + _rot2(float(pose[2])) @ np.asarray(offset, float)


@dataclass
class Step:
    """One step: the ``swing`` foot goes from ``start`` to ``target`` (poses (x, y, yaw)) in single
    support over [t_lift, t_touch], then double support until ``t_end``. ``final``: the closing step
    of a stop (the feet end side by side)."""

    swing: int
    start: np.ndarray
    target: np.ndarray
    t_lift: float
    t_touch: float
    t_end: float
    final: bool = False
    #: the virtual body pose (x, y, yaw) after this step (None: not from the planner)
    body: np.ndarray | None = None
    #: start of the swing foot's unloading ramp (None: t_lift - the double support)
    t_unload: float | None = None
    lifted: bool = False
    #: seconds the walking controller's lift-off gate held the next step after this one's touchdown
    gate_delay: float = 0.0

    @property
    def stance(self) -> int:
        return 1 - self.swing


@dataclass(frozen=True)
class StepLimits:
    """Per-step limits (m, m, rad): forward advance ``|vx| T``, extra width of the leading lateral
    step ``2 |vy| T``, and the yaw change ``|wz| T``."""

    max_length: float
    max_lateral: float
    max_yaw: float

    def __post_init__(self):
        for k in ("max_length", "max_lateral", "max_yaw"):
            x = getattr(self, k)
            if not (math.isfinite(x) and x > 0):
                raise ConfigError(f"step limit {k} must be > 0, got {x}")


class FootstepPlanner:
    """Footsteps and timing from a (vx, vy, wz) command (module docstring).

    ``FootstepPlanner(width, t_single, t_double, limits, t_start=None, t_stop=None)``; ``t_start``
    and ``t_stop`` default to ``T``.
    """

    def __init__(self, width: float, t_single: float, t_double: float, limits: StepLimits,
                 t_start: float | None = None, t_stop: float | None = None):
        for k, x in (("width", width), ("t_single", t_single), ("t_double", t_double)):
            if not (math.isfinite(x) and x > 0):
                raise ConfigError(f"footstep planner: {k} must be > 0, got {x}")
        self.width = float(width)
        self.t_single = float(t_single)
        self.t_double = float(t_double)
        self.period = self.t_single + self.t_double
        self.limits = limits
        self.t_start = self.period if t_start is None else float(t_start)
        self.t_stop = self.period if t_stop is None else float(t_stop)
        if not (self.t_start > 0 and self.t_stop > 0):
            raise ConfigError(f"footstep planner: t_start and t_stop must be > 0, got {t_start}, {t_stop}")
        # a private reference integrator (the exact planar flow), re-anchored per step
        self._ref = BaseReference(command=VelocityCommand(max_acc=(1e9, 1e9), max_yaw_acc=1e9))

    # ------------------------------------------------------------------ limits
    def check_command(self, vx: float, vy: float = 0.0, wz: float = 0.0) -> None:
        """Raise :class:`InfeasibleCommandError` if the command needs steps beyond the limits."""
        for name, x in (("vx", vx), ("vy", vy), ("wz", wz)):
            if not math.isfinite(x):
                raise InfeasibleCommandError(f"command {name} = {x} is not finite")
        T, L = self.period, self.limits
        for what, need, lim, unit, v in (("step length |vx| T", abs(vx) * T, L.max_length, "m", "vx"),
                                         ("lateral step 2 |vy| T", 2 * abs(vy) * T, L.max_lateral, "m", "vy"),
                                         ("yaw step |wz| T", abs(wz) * T, L.max_yaw, "rad", "wz")):
            if need > lim * (1 + 1e-12):
                raise InfeasibleCommandError(
                    f"command (vx, vy, wz) = ({vx}, {vy}, {wz}) needs a {what} of {need:.3f} {unit} with a "
                    f"step period of {T:.3f} s, beyond the robot's {lim:.3f} {unit}: at most "
                    f"|{v}| <= {lim / T / (2 if v == 'vy' else 1):.3f}")

    @staticmethod
    def first_swing(vy: float, wz: float) -> int:
        """The foot that starts a walk: the one on the side of the motion (left for vy > 0 or, with
        no lateral command, wz > 0), else the right."""
        if vy > 0 or (vy == 0 and wz > 0):
            return LEFT
        return RIGHT

    # ------------------------------------------------------------------ placement
    def advance_body(self, body, command, T: float | None = None) -> np.ndarray:
        """The virtual body ``(x, y, yaw)`` after ``T`` (default one period) of a constant command."""
        T = self.period if T is None else T
        r = self._ref
        r.reset(float(body[0]), float(body[1]), float(body[2]))
        r.command.reset(*[float(c) for c in command])
        r.step(T)
        return np.array([r.position[0], r.position[1], r.yaw])

    def place(self, body_next, side: int, command) -> np.ndarray:
        """Touchdown pose of foot ``side`` for the body pose ``body_next`` (module docstring)."""
        sigma = 1.0 if side == LEFT else -1.0
        off = np.array([0.0, sigma * (0.5 * self.width + 0.5 * abs(float(command[1])) * self.period)])
        return np.array([*foot_point(body_next, off), float(body_next[2])])

    def closing_target(self, stance_pose, side: int) -> np.ndarray:
        """Foot ``side`` placed ``width`` beside the stance foot, with its yaw (a stop)."""
        sigma = 1.0 if side == LEFT else -1.0
        return np.array([*foot_point(stance_pose, [0.0, sigma * self.width]), float(stance_pose[2])])

    def plan(self, t_lift: float, feet, body, swing: int, commands, stop: bool = False) -> list[Step]:
        """Steps from the next lift-off at ``t_lift``.

        ``feet``: the current poses [left, right]; ``body``: the virtual body pose now; ``swing``: the
        first swing foot; ``commands``: one (vx, vy, wz) per step to plan (each within the limits);
        ``stop``: end with a closing step. Returns the steps in order.
        """
        feet = [np.asarray(f, float).copy() for f in feet]
        b = np.asarray(body, float).copy()
        steps: list[Step] = []
        t = float(t_lift)
        for cmd in commands:
            self.check_command(*cmd)
            b = self.advance_body(b, cmd)
            tgt = self.place(b, swing, cmd)
            steps.append(Step(swing, feet[swing].copy(), tgt, t, t + self.t_single, t + self.period, body=b.copy()))
            feet[swing] = tgt
            t += self.period
            swing = 1 - swing
        if stop:
            tgt = self.closing_target(feet[1 - swing], swing)
            steps.append(Step(swing, feet[swing].copy(), tgt, t, t + self.t_single, t + self.t_single + self.t_stop,
                              final=True, body=b.copy()))
        return steps


def zmp_segments(t_now: float, p_now, steps: list[Step], feet, sole_centre, *, stand_after: bool) -> list[ZmpSegment]:
    """The ZMP plan of ``steps`` from ``t_now`` (module docstring).

    ``p_now``: the ZMP reference now; ``feet``: the current foot poses [left, right];
    ``sole_centre``: the sole centre (xy) in the foot frame; ``stand_after``: after the last step the
    ZMP moves to the feet's midpoint over the last step's double support (a stop), else it stays on
    the last landed sole (the horizon's end). Without steps: the ZMP stays at ``p_now``.
    """
    feet = [np.asarray(f, float).copy() for f in feet]
    segs: list[ZmpSegment] = []
    p = np.asarray(p_now, float).copy()
    t = float(t_now)

    def seg(t1, p1):
        nonlocal t, p
        if t1 > t + 1e-9:
            segs.append(ZmpSegment(t, t1, p.copy(), np.asarray(p1, float).copy()))
            t, p = t1, np.asarray(p1, float).copy()

    for k, s in enumerate(steps):
        stance = foot_point(feet[s.stance], sole_centre)
        if t < s.t_lift:
            seg(s.t_lift, stance)         # double support before lift-off: onto the stance sole
        elif t < s.t_touch:
            p = stance.copy()             # in single support: the stance sole's centre
        seg(s.t_touch, stance)            # single support
        feet[s.swing] = s.target
        landed = foot_point(s.target, sole_centre)
        last = k == len(steps) - 1
        if last and stand_after:
            mid = 0.5 * (foot_point(feet[0], sole_centre) + foot_point(feet[1], sole_centre))
            seg(s.t_end, mid)
        else:
            seg(s.t_end, landed)
    if not segs:
        segs.append(ZmpSegment(t, t + 1.0, p.copy(), p.copy()))
    return segs
