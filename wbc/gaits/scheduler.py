"""Periodic gait schedules and a per-foot phase / contact scheduler.

Conventions
-----------
Feet are in leg order ``[FL, FR, HL, HR]`` (front-left, front-right, hind-left,
hind-right), the order of ``[feet] frames`` in ``robots/*.toml``.

A :class:`GaitSchedule` is ``(period T, duty d, offsets o_i)``. With the global
gait phase ``psi(t) = ((t - t0) / T) mod 1`` the phase of foot ``i`` is::

    phi_i(t) = (psi(t) - o_i) mod 1          in [0, 1)
    stance   <=>  phi_i < d                  (stance first, then swing)

so ``o_i`` is the global phase at which foot ``i`` touches down, it lifts off at
``o_i + d`` and the swing lasts ``T_sw = (1 - d) T``; stance lasts
``T_st = d T``. The fraction of time a foot is on the ground is the duty
factor ``d`` (``d = 1``: never lifts).

Events from the plant
---------------------
* early touchdown (:meth:`GaitScheduler.touchdown` while the foot is still in its
  scheduled swing): the foot switches to stance at once and stays in stance for
  the rest of that swing window and the following scheduled stance;
* late touchdown (``max_extension > 0``): when a swing reaches its scheduled
  touchdown without a detected contact, the foot stays in swing (``late``) until
  contact is reported or ``max_extension`` seconds have passed; the following
  stance is shortened, lift-off stays on schedule. Enable this only when contacts
  are fed back (``update(t, contact=...)`` or ``touchdown``), otherwise every
  swing is extended by ``max_extension``.

Everything per step is scalar arithmetic on preallocated arrays (a few
microseconds for four feet).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..trajectories import minimum_jerk

FL, FR, HL, HR = 0, 1, 2, 3
LEG_NAMES = ("FL", "FR", "HL", "HR")

_EPS = 1e-9


def smoothstep5(x: float) -> float:
    """C2 ramp ``S(x) = 6x^5 - 15x^4 + 10x^3`` on [0, 1] (0 below, 1 above): S'(0)=S'(1)=S''(0)=S''(1)=0.

    The minimum-jerk polynomial of :func:`wbc.trajectories.minimum_jerk`, clamped.
    """
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return minimum_jerk(x)[0]


@dataclass(frozen=True)
class GaitSchedule:
    """A periodic gait: ``name``, ``period`` T [s], ``duty`` d in (0, 1], touchdown ``offsets`` o_i in [0, 1).

    Raises ``ValueError`` (:class:`wbc.errors.ConfigError`) for inconsistent parameters; the
    preset names (``stand, walk, trot, pace, bound, pronk``) also have their footfall pattern
    checked (e.g. ``walk`` needs d >= 0.75 and at least three feet down at every instant).
    """

    name: str
    period: float
    duty: float
    offsets: tuple

    def __post_init__(self):
        object.__setattr__(self, "offsets", tuple(float(o) for o in self.offsets))
        object.__setattr__(self, "period", float(self.period))
        object.__setattr__(self, "duty", float(self.duty))
        _validate(self)

    @property
    def n_feet(self) -> int:
        return len(self.offsets)

    @property
    def stance_duration(self) -> float:
        """``T_st = d T`` [s]."""
        return self.duty * self.period

    @property
    def swing_duration(self) -> float:
        """``T_sw = (1 - d) T`` [s] (0 for ``d = 1``)."""
        return (1.0 - self.duty) * self.period

    def foot_phase(self, psi: float, foot: int) -> float:
        """Phase of ``foot`` at global phase ``psi``: ``(psi - o_i) mod 1``."""
        return (psi - self.offsets[foot]) % 1.0

    def stance_at(self, psi: float) -> tuple:
        """Scheduled stance flags at global phase ``psi``."""
        return tuple(self.foot_phase(psi, i) < self.duty for i in range(self.n_feet))

    def support_counts(self) -> tuple[int, int]:
        """(min, max) number of feet in scheduled stance over one period (evaluated between events)."""
        if self.duty >= 1.0:
            return self.n_feet, self.n_feet
        ev = sorted({o % 1.0 for o in self.offsets} | {(o + self.duty) % 1.0 for o in self.offsets})
        ev.append(ev[0] + 1.0)
        counts = [sum(self.stance_at(0.5 * (a + b))) for a, b in zip(ev[:-1], ev[1:]) if b - a > _EPS]
        return min(counts), max(counts)

    def with_(self, period: float | None = None, duty: float | None = None) -> "GaitSchedule":
        """A copy with another period and/or duty (validated)."""
        return replace(self, period=self.period if period is None else period,
                       duty=self.duty if duty is None else duty)


def _err(msg: str):
    from ..errors import ConfigError

    return ConfigError(msg)


def _validate(s: GaitSchedule) -> None:
    T, d, off = s.period, s.duty, s.offsets
    if not (math.isfinite(T) and T > 0.0):
        raise _err(f"gait {s.name!r}: period must be a finite number > 0 s, got {T}")
    if not (math.isfinite(d) and 0.0 < d <= 1.0):
        raise _err(f"gait {s.name!r}: duty factor must be in (0, 1], got {d}")
    if len(off) == 0:
        raise _err(f"gait {s.name!r}: needs one offset per foot, got none")
    for i, o in enumerate(off):
        if not (math.isfinite(o) and 0.0 <= o < 1.0):
            raise _err(f"gait {s.name!r}: offset of foot {i} must be in [0, 1), got {o}")
    n = len(off)
    if s.name in _PATTERNS and n != 4:
        raise _err(f"gait {s.name!r} is a quadruped gait: needs 4 offsets [FL, FR, HL, HR], got {n}")

    def same(a, b):
        return abs((off[a] - off[b] + 0.5) % 1.0 - 0.5) < 1e-9

    name = s.name
    if name == "stand" and d < 1.0:
        raise _err(f"gait 'stand' keeps every foot down: duty must be 1, got {d}")
    if name == "walk":
        if d < 0.75:
            raise _err(f"gait 'walk' (crawl) needs duty >= 0.75 to keep three feet down, got {d}")
        lo, _ = s.support_counts()
        if lo < 3:
            raise _err(f"gait 'walk' offsets {off} leave only {lo} feet down at some instant; "
                       "space the four swings a quarter period apart (e.g. FL, HR, FR, HL)")
    pairs = {"trot": ((FL, HR), (FR, HL), "diagonal pairs FL+HR and FR+HL"),
             "pace": ((FL, HL), (FR, HR), "lateral pairs FL+HL and FR+HR"),
             "bound": ((FL, FR), (HL, HR), "front pair FL+FR and hind pair HL+HR")}
    if name in pairs:
        (a, b), (c, e), what = pairs[name]
        if not (same(a, b) and same(c, e)) or same(a, c):
            raise _err(f"gait {name!r} moves {what} in alternation: offsets {off} do not")
    if name == "pronk" and not all(same(0, i) for i in range(n)):
        raise _err(f"gait 'pronk' moves all feet together: offsets must be equal, got {off}")


_PATTERNS = ("stand", "walk", "trot", "pace", "bound", "pronk")

#: Presets, leg order [FL, FR, HL, HR]. Periods suit go2-sized robots (leg ~0.43 m); for
#: dynamic similarity scale the period with sqrt(leg_length / 0.43) (equal Froude number).
GAITS: dict[str, GaitSchedule] = {
    "stand": GaitSchedule("stand", 1.0, 1.0, (0.0, 0.0, 0.0, 0.0)),
    # lateral-sequence crawl: lift-off order FL, HR, FR, HL, a quarter period apart;
    # d = 0.8 gives 0.05 T of four-foot support between consecutive swings.
    "walk": GaitSchedule("walk", 1.2, 0.8, (0.0, 0.5, 0.75, 0.25)),
    "trot": GaitSchedule("trot", 0.5, 0.6, (0.0, 0.5, 0.5, 0.0)),
    "pace": GaitSchedule("pace", 0.5, 0.6, (0.0, 0.5, 0.0, 0.5)),
    "bound": GaitSchedule("bound", 0.5, 0.6, (0.0, 0.0, 0.5, 0.5)),
    # all four feet together; d < 1 means a flight phase of (1 - d) T.
    "pronk": GaitSchedule("pronk", 0.5, 0.6, (0.0, 0.0, 0.0, 0.0)),
}


def make_gait(name: str, period: float | None = None, duty: float | None = None) -> GaitSchedule:
    """Preset ``name`` with an optional other ``period`` [s] / ``duty`` (validated, ValueError if inconsistent)."""
    if isinstance(name, GaitSchedule):
        return name.with_(period, duty)
    if name not in GAITS:
        raise _err(f"unknown gait {name!r}; known gaits: {', '.join(sorted(GAITS))}")
    return GAITS[name].with_(period, duty)


class GaitState:
    """Per-foot scheduler output (arrays are overwritten in place by every ``update``).

    * ``phase``           phi_i in [0, 1) (scheduled)
    * ``scheduled``       scheduled stance flag (phi_i < d)
    * ``stance``          effective stance flag (after early / late touchdown events): use this
                          to decide contact vs swing task
    * ``time_in_phase``   seconds since the start of the current effective stance (actual touchdown)
                          or swing (lift-off)
    * ``time_left``       seconds to the scheduled lift-off (stance) or scheduled touchdown (swing;
                          in a late extension: seconds until the extension is forced to end)
    * ``swing_progress``  s = time_in_swing / T_sw in [0, 1] (0 in stance, 1 in a late extension)
    * ``late``            in a late-touchdown extension (swing continues, descending)
    * ``early``           in stance after an early touchdown (scheduled swing)
    * ``lifted_off``      went stance -> swing since the previous update (plan a swing trajectory)
    * ``touched_down``    went swing -> stance since the previous update
    """

    def __init__(self, n: int):
        self.t = float("nan")
        self.phase = np.zeros(n)
        self.scheduled = np.ones(n, dtype=bool)
        self.stance = np.ones(n, dtype=bool)
        self.time_in_phase = np.zeros(n)
        self.time_left = np.zeros(n)
        self.swing_progress = np.zeros(n)
        self.late = np.zeros(n, dtype=bool)
        self.early = np.zeros(n, dtype=bool)
        self.lifted_off = np.zeros(n, dtype=bool)
        self.touched_down = np.zeros(n, dtype=bool)
        self.stance_duration = 0.0
        self.swing_duration = 0.0

    def __repr__(self) -> str:
        return (f"GaitState(t={self.t:.4f}, stance={self.stance.astype(int).tolist()}, "
                f"phase={np.round(self.phase, 3).tolist()}, s={np.round(self.swing_progress, 3).tolist()})")


class GaitScheduler:
    """Per-foot phase, contact and swing-progress bookkeeping for a :class:`GaitSchedule`.

    ``GaitScheduler(schedule, n_feet=4, t0=0.0, max_extension=0.0, early_min_progress=0.5)``

    * ``schedule``: a :class:`GaitSchedule` or a preset name;
    * ``t0``: time at which the global phase is 0;
    * ``max_extension`` [s]: longest late-touchdown swing extension (0 disables late touchdown;
      must be shorter than the stance duration);
    * ``early_min_progress``: contacts passed to ``update(t, contact=...)`` are taken as
      touchdowns only once the swing progress s >= this (earlier ones are lift-off scuffs).
      An explicit :meth:`touchdown` call is always honoured.
    """

    def __init__(self, schedule, n_feet: int = 4, t0: float = 0.0, max_extension: float = 0.0,
                 early_min_progress: float = 0.5):
        sched = make_gait(schedule) if isinstance(schedule, str) else schedule
        if not isinstance(sched, GaitSchedule):
            raise _err(f"schedule must be a GaitSchedule or a gait name, got {type(schedule).__name__}")
        if sched.n_feet != n_feet:
            raise _err(f"gait {sched.name!r} has {sched.n_feet} offsets but n_feet = {n_feet}")
        if not (0.0 <= early_min_progress <= 1.0):
            raise _err(f"early_min_progress must be in [0, 1], got {early_min_progress}")
        self.n_feet = n_feet
        self.early_min_progress = float(early_min_progress)
        self._sched = sched
        self._t0 = float(t0)
        self.max_extension = 0.0
        self._set_extension(max_extension, sched)
        self.state = GaitState(n_feet)
        self._td_swing = [None] * n_feet      # cycle index of the swing whose touchdown was detected
        self._td_time = [0.0] * n_feet        # time of that touchdown
        self._last_swing = [None] * n_feet    # cycle index of the last swing observed by update()
        self._prev_stance = [True] * n_feet
        self._switch_time = -math.inf         # last gait switch
        self._td_before_switch = [-math.inf] * n_feet
        self._pending = None                  # (t_switch, schedule, t0_new)
        self._out = [None] * 8

    # ------------------------------------------------------------------ properties
    @property
    def schedule(self) -> GaitSchedule:
        return self._sched

    @property
    def t0(self) -> float:
        return self._t0

    @property
    def pending_switch(self):
        """``(t_switch, schedule)`` of a gait switch requested by :meth:`set_gait`, or None."""
        return None if self._pending is None else self._pending[:2]

    def _set_extension(self, ext: float, sched: GaitSchedule) -> None:
        ext = float(ext)
        if not (math.isfinite(ext) and ext >= 0.0):
            raise _err(f"max_extension must be >= 0 s, got {ext}")
        if ext > 0.0 and sched.duty < 1.0 and ext >= sched.stance_duration:
            raise _err(f"max_extension {ext} s must be shorter than the stance duration "
                       f"{sched.stance_duration:.3f} s of gait {sched.name!r}")
        self.max_extension = ext

    # ------------------------------------------------------------------ core
    def _eval(self, t: float, i: int):
        """(stance, scheduled, phase, t_in, t_left, s, late, early, k, t_since_td) at t, no side effects."""
        sc = self._sched
        T, d = sc.period, sc.duty
        x = (t - self._t0) / T - sc.offsets[i]
        k = math.floor(x)
        phi = x - k
        if phi >= 1.0:
            phi, k = 0.0, k + 1
        t_st = d * T
        t_sw = T - t_st
        if d >= 1.0:
            tdb = self._td_before_switch[i]
            return True, True, phi, t - tdb, math.inf, 0.0, False, False, k, t - tdb
        if phi < d:  # scheduled stance of cycle k (after the swing of cycle k - 1)
            t_in = phi * T
            sched_td = t - t_in
            if self._td_swing[i] == k - 1:
                td = self._td_time[i]
            elif self.max_extension > 0.0 and self._last_swing[i] == k - 1:
                if t_in < self.max_extension:  # late: still swinging, descending
                    return (False, True, phi, t_sw + t_in, self.max_extension - t_in, 1.0,
                            True, False, k, math.nan)
                td = sched_td + self.max_extension
            else:
                td = sched_td
            if td < self._switch_time + _EPS:  # a stance that a switch carried over (or began at it)
                td = self._td_before_switch[i]
            since = t - td
            return True, True, phi, since, t_st - t_in, 0.0, False, False, k, since
        # scheduled swing of cycle k
        t_in = (phi - d) * T
        left = (1.0 - phi) * T
        if self._td_swing[i] == k:  # early touchdown
            since = t - self._td_time[i]
            return True, False, phi, since, left + t_st, 0.0, False, True, k, since
        s = t_in / t_sw
        return False, False, phi, t_in, left, (1.0 if s > 1.0 else s), False, False, k, math.nan

    def update(self, t: float, contact=None) -> GaitState:
        """Advance to time ``t``; ``contact`` (optional, bool per foot) are measured contacts.

        Returns :attr:`state` (a :class:`GaitState`, updated in place).
        """
        if self._pending is not None and t >= self._pending[0]:
            self._apply_switch()
        st = self.state
        st.t = t
        st.stance_duration = self._sched.stance_duration
        st.swing_duration = self._sched.swing_duration
        emp = self.early_min_progress
        for i in range(self.n_feet):
            r = self._eval(t, i)
            # a measured contact of a swinging foot (past the scuff window, or late) is a touchdown;
            # it changes only this foot's state, so the foot is evaluated again (one _eval a foot
            # otherwise: with every foot in contact evaluated twice an update cost 5.1 us, now 4.0 us)
            if contact is not None and contact[i] and not r[0] and (r[6] or r[5] >= emp):
                self._record_touchdown(i, t, r[6], r[8])
                r = self._eval(t, i)
            stance, sched, phi, t_in, left, s, late, early, k, _ = r
            if not stance and not late:
                self._last_swing[i] = k
            st.phase[i] = phi
            st.scheduled[i] = sched
            st.stance[i] = stance
            st.time_in_phase[i] = t_in
            st.time_left[i] = left
            st.swing_progress[i] = s
            st.late[i] = late
            st.early[i] = early
            prev = self._prev_stance[i]
            st.lifted_off[i] = prev and not stance
            st.touched_down[i] = stance and not prev
            self._prev_stance[i] = stance
        return st

    def touchdown(self, foot: int, t: float) -> bool:
        """Report a touchdown of ``foot`` at ``t`` detected from the plant.

        In the scheduled swing (early touchdown) the foot is in stance from ``t`` to its next
        scheduled lift-off; in a late extension the extension ends. Returns True if the event
        changed the foot's state (False if the foot was already in stance).
        """
        stance, _, _, _, _, _, late, _, k, _ = self._eval(t, foot)
        if stance:
            return False
        self._record_touchdown(foot, t, late, k)
        return True

    def _record_touchdown(self, foot: int, t: float, late: bool, k: int) -> None:
        """A touchdown of a swinging ``foot`` at ``t`` (cycle ``k`` of its phase; ``late``: in the
        extension, which belongs to the swing of cycle k - 1)."""
        self._td_swing[foot] = k - 1 if late else k
        self._td_time[foot] = float(t)

    def contact_weight(self, t: float, foot: int, ramp: float) -> float:
        """Smooth contact factor in [0, 1] for force ramps (bound f_n <= w f_max).

        ``w = S(t_since_touchdown / ramp) * S(t_to_liftoff / ramp)`` in effective stance, 0 in
        swing, with the C2 ramp ``S`` of :func:`smoothstep5`: exactly 0 at touchdown and at the
        scheduled lift-off, 1 once more than ``ramp`` seconds from both (mid-stance, if
        ``ramp <= T_st / 2``). ``ramp = 0`` gives the 0/1 contact flag. Feet in stance since
        before the scheduler started, or in ``stand``, have weight 1.
        """
        stance, _, _, _, left, _, _, _, _, since = self._eval(t, foot)
        if not stance:
            return 0.0
        return self.ramp_weight(since, left, ramp)

    @staticmethod
    def ramp_weight(since: float, left: float, ramp: float) -> float:
        """The stance foot's contact factor ``S(since / ramp) * S(left / ramp)`` from its seconds since
        touchdown and to the scheduled lift-off (``state.time_in_phase``, ``state.time_left`` of a
        stance foot after :meth:`update`); 1 for ``ramp <= 0``. :meth:`contact_weight` without the
        re-evaluation of the foot's phase."""
        if ramp <= 0.0:
            return 1.0
        return smoothstep5(since / ramp) * smoothstep5(left / ramp)

    def contact_weights(self, t: float, ramp: float, out=None) -> np.ndarray:
        """:meth:`contact_weight` for every foot (into ``out`` if given)."""
        if out is None:
            out = np.empty(self.n_feet)
        for i in range(self.n_feet):
            out[i] = self.contact_weight(t, i, ramp)
        return out

    # ------------------------------------------------------------------ gait switching
    def set_gait(self, gait, t: float, period: float | None = None, duty: float | None = None,
                 max_extension: float | None = None) -> float:
        """Switch to ``gait`` (name or :class:`GaitSchedule`) at the first phase-consistent time >= t.

        The switch time ``t_s`` is the earliest instant (now, or an event of the current gait in
        the next two periods) at which every foot is on the ground in the current gait
        (``phi_i in [0, d]``) and, in the new gait, at global phase ``psi_new`` too. ``psi_new``
        is, by preference, the current global phase (phase-continuous: trot <-> walk at psi = 0),
        otherwise a touchdown / lift-off phase of the new gait. No swing is cut short and no foot
        in the air is declared in stance. If no such instant exists (custom gaits with flight
        phases), the switch happens at the next period boundary of the current gait with
        ``psi_new = 0``. ``max_extension`` [s]: the late-touchdown extension from the switch on
        (None: keep the current one). Returns ``t_s``; it takes effect in the first ``update`` with
        time >= t_s (:meth:`schedule_at` and :meth:`scheduled_stance` honour it before).
        """
        new = make_gait(gait, period, duty) if isinstance(gait, str) else gait.with_(period, duty)
        if new.n_feet != self.n_feet:
            raise _err(f"gait {new.name!r} has {new.n_feet} offsets but the scheduler has {self.n_feet} feet")
        ext = self.max_extension if max_extension is None else float(max_extension)
        if not (math.isfinite(ext) and ext >= 0.0):
            raise _err(f"max_extension must be >= 0 s, got {max_extension}")
        if ext > 0.0 and new.duty < 1.0 and ext >= new.stance_duration:
            raise _err(f"max_extension {ext} s must be shorter than the stance duration "
                       f"{new.stance_duration:.3f} s of gait {new.name!r}")
        if self._pending is not None:
            self._apply_pending_if_past(t)
        old, t0 = self._sched, self._t0
        To = old.period
        cands = [t]
        if old.duty < 1.0:
            x0 = (t - t0) / To
            for o in old.offsets:
                for e in (o, o + old.duty):
                    k = math.floor(x0 - e)
                    for j in range(k, k + 4):
                        ts = t0 + (j + e) * To
                        if t - 1e-12 <= ts <= t + 2.0 * To:
                            cands.append(max(ts, t))
        cands.sort()
        new_phases = sorted({o % 1.0 for o in new.offsets} | {(o + new.duty) % 1.0 for o in new.offsets})

        def down(s: GaitSchedule, psi: float) -> bool:
            for o in s.offsets:
                phi = (psi - o) % 1.0
                if phi > 1.0 - 1e-9:
                    phi = 0.0
                if phi > s.duty + 1e-9:
                    return False
            return True

        choice = None
        for ts in cands:
            psi_old = ((ts - t0) / To) % 1.0
            if not down(old, psi_old):
                continue
            for psi in [psi_old] + new_phases:
                if down(new, psi):
                    choice = (ts, psi)
                    break
            if choice:
                break
        if choice is None:
            ts = t0 + math.ceil((t - t0) / To - 1e-12) * To
            choice = (ts, 0.0)
        ts, psi = choice
        self._pending = (ts, new, ts - psi * new.period, ext)
        if ts <= t:
            self._apply_switch()
        return ts

    def _apply_pending_if_past(self, t):
        if self._pending is not None and t >= self._pending[0]:
            self._apply_switch()

    def _apply_switch(self) -> None:
        ts, new, t0, ext = self._pending
        self._pending = None
        tdb = [self._touchdown_before(ts, i) for i in range(self.n_feet)]
        self._sched, self._t0 = new, t0
        self.max_extension = ext
        self._switch_time = ts
        self._td_before_switch = tdb
        self._td_swing = [None] * self.n_feet
        self._last_swing = [None] * self.n_feet

    def _touchdown_before(self, ts: float, i: int) -> float:
        """The touchdown time of foot i that a switch at ``ts`` carries over: its last touchdown if
        in stance at ts (-inf: in stance since before the start), ``ts`` if in the air."""
        r = self._eval(ts, i)
        return ts - r[9] if r[0] and math.isfinite(r[9]) else (ts if not r[0] else -math.inf)

    # ------------------------------------------------------------------ the schedule ahead
    def schedule_at(self, t: float) -> tuple[GaitSchedule, float]:
        """The schedule in force at time ``t`` and its phase origin ``t0``: the pending switch's
        (:meth:`set_gait`) from its switch time on, else the current one."""
        p = self._pending
        if p is not None and t >= p[0]:
            return p[1], p[2]
        return self._sched, self._t0

    def scheduled_stance(self, t: float) -> tuple:
        """Scheduled stance flags at a time ``t`` ahead (no side effects), a pending switch honoured:
        ``phi_i = ((t - t0) / T - o_i) mod 1 < d`` of the schedule :meth:`schedule_at` gives."""
        sc, t0 = self.schedule_at(t)
        return sc.stance_at(((t - t0) / sc.period) % 1.0)

    def scheduled_stance_times(self, t: float, foot: int) -> tuple[float, float]:
        """(seconds since touchdown, seconds to lift-off) of ``foot`` at a time ``t`` ahead in its
        scheduled stance (no side effects), a pending switch honoured: ``phi T`` and ``(d - phi) T``
        of the schedule in force at t, except that a stance which began before a switch counts from
        the touchdown it carries over (as :meth:`update` will: the switch does not restart a stance);
        ``inf`` to lift-off in a gait with d = 1. The arguments of :meth:`ramp_weight` ahead."""
        p = self._pending
        ahead = p is not None and t >= p[0]
        if ahead:
            sc, t0, t_sw = p[1], p[2], p[0]
        else:
            sc, t0, t_sw = self._sched, self._t0, self._switch_time
        T, d = sc.period, sc.duty
        if d >= 1.0:
            since, left = math.inf, math.inf
        else:
            psi = ((t - t0) / T) % 1.0
            ph = sc.foot_phase(psi, foot)
            since, left = ph * T, (d - ph) * T
        # a stance that spans the switch (or begins at it: a foot down before keeps its touchdown, one
        # in the air touches down at t_sw) counts from the touchdown the switch carries over
        if t - since < t_sw + _EPS:
            since = t - (self._touchdown_before(t_sw, foot) if ahead else self._td_before_switch[foot])
        return since, left

    def stance_ahead(self, t: float, dt: float, out: np.ndarray) -> np.ndarray:
        """Rows k >= 1 of ``out`` (N x n_feet, bool) set to :meth:`scheduled_stance` at the step
        midpoints ``t + (k + 1/2) dt`` (a horizon's contact flags in one call); returns ``out``."""
        p = self._pending
        sc, t0 = self._sched, self._t0
        for k in range(1, out.shape[0]):
            tk = t + (k + 0.5) * dt
            if p is not None and tk >= p[0]:
                sc, t0 = p[1], p[2]
            out[k] = sc.stance_at(((tk - t0) / sc.period) % 1.0)
        return out

    def ramp_ahead(self, t: float, dt: float, contact: np.ndarray, ramp: float, out: np.ndarray) -> np.ndarray:
        """Rows k >= 1 of ``out`` (N x n_feet): for each foot in ``contact[k]`` its contact factor
        :meth:`ramp_weight` at the step midpoint ``t + (k + 1/2) dt`` from
        :meth:`scheduled_stance_times` (a pending switch honoured); returns ``out``."""
        p = self._pending
        w = self.ramp_weight
        sc, t0, T, d = self._sched, self._t0, self._sched.period, self._sched.duty
        plain = self._switch_time == -math.inf and d < 1.0  # no switch behind: since = ph T
        for k in range(1, out.shape[0]):
            tk = t + (k + 0.5) * dt
            if p is not None and tk >= p[0]:
                plain = False
            if plain:
                psi = ((tk - t0) / T) % 1.0
                for i in range(self.n_feet):
                    if contact[k, i]:
                        ph = sc.foot_phase(psi, i)
                        out[k, i] = w(ph * T, (d - ph) * T, ramp)
            else:
                for i in range(self.n_feet):
                    if contact[k, i]:
                        since, left = self.scheduled_stance_times(tk, i)
                        out[k, i] = w(since, left, ramp)
        return out
