"""Gaits as data: the table of quadruped gaits in ``wbc/gaits/gaits.toml`` (or a file of the same form).

Each ``[NAME]`` table has ``offsets`` (4 touchdown phases in [0, 1), leg order FL, FR, HL, HR),
``duty`` in (0, 1], ``period`` > 0 s and optionally ``swing_height`` (a fraction of the base height,
in (0, 1)) and ``description``; :class:`~wbc.gaits.scheduler.GaitSchedule` checks the numbers and
the footfall pattern of the names it knows (``walk`` keeps three feet down, ``trot`` moves the
diagonals in alternation, ...). Every error is a :class:`~wbc.errors.ConfigError` naming the file,
the gait and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .._toml import read_toml
from ..errors import ConfigError
from .scheduler import GaitSchedule

#: the shipped table
GAITS_FILE = Path(__file__).resolve().parent / "gaits.toml"
_KEYS = {"offsets", "duty", "period", "swing_height", "description"}


@dataclass(frozen=True)
class GaitSpec:
    """One gait of the table: its ``schedule``, ``swing_height`` (fraction of the base height, or None:
    the controller's default) and ``description``."""

    schedule: GaitSchedule
    swing_height: float | None = None
    description: str = ""

    @property
    def name(self) -> str:
        return self.schedule.name


def _spec(name: str, d, where: str) -> GaitSpec:
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: [{name}] must be a table, got {type(d).__name__}")
    bad = set(d) - _KEYS
    if bad:
        raise ConfigError(f"{where}: [{name}] has unknown keys {sorted(bad)}; allowed: {sorted(_KEYS)}")
    for k in ("offsets", "duty", "period"):
        if k not in d:
            raise ConfigError(f"{where}: [{name}] needs {k!r}")
    off = d["offsets"]
    if not isinstance(off, list) or len(off) != 4 or not all(
            isinstance(o, (int, float)) and not isinstance(o, bool) for o in off):
        raise ConfigError(f"{where}: [{name}] offsets must be 4 numbers [FL, FR, HL, HR], got {off!r}")
    for k in ("duty", "period"):
        if isinstance(d[k], bool) or not isinstance(d[k], (int, float)):
            raise ConfigError(f"{where}: [{name}] {k} must be a number, got {d[k]!r}")
    sh = d.get("swing_height")
    if sh is not None and (isinstance(sh, bool) or not isinstance(sh, (int, float))
                           or not (math.isfinite(sh) and 0.0 < sh < 1.0)):
        raise ConfigError(f"{where}: [{name}] swing_height must be a fraction of the base height in (0, 1), "
                          f"got {sh!r}")
    try:
        sched = GaitSchedule(name, float(d["period"]), float(d["duty"]), tuple(off))
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return GaitSpec(sched, None if sh is None else float(sh), str(d.get("description", "")))


def load_gaits(path: str | Path | None = None) -> dict[str, GaitSpec]:
    """The gait table of ``path`` (default :data:`GAITS_FILE`), by name.

    Raises:
        ConfigError: an unreadable file, an empty table, a gait with unknown or missing keys or
            inconsistent numbers (the file, the gait and the key named).
    """
    p = GAITS_FILE if path is None else Path(path)
    data = read_toml(p)
    if not data:
        raise ConfigError(f"{p}: the gait table is empty")
    return {name: _spec(name, d, p.name) for name, d in data.items()}


def gait_spec(name: str, table: dict[str, GaitSpec] | None = None) -> GaitSpec:
    """The gait ``name`` of ``table`` (default: the shipped one).

    Raises:
        ConfigError: no such gait (the known names listed).
    """
    table = load_gaits() if table is None else table
    if not isinstance(name, str) or name not in table:
        raise ConfigError(f"unknown gait {name!r}; known gaits: {', '.join(sorted(table))}")
    return table[name]


def gait_schedule(name: str, period: float | None = None, duty: float | None = None,
                  table: dict[str, GaitSpec] | None = None) -> GaitSchedule:
    """The schedule of gait ``name`` with an optional other ``period`` [s] / ``duty`` (validated:
    ConfigError on an unknown gait or inconsistent numbers)."""
    return gait_spec(name, table).schedule.with_(period, duty)


def scaled_period(period: float, base_height: float) -> float:
    """The preset ``period`` [s] scaled to a robot of standing base height ``base_height`` [m]:
    ``T sqrt(max(h, 0.1) / 0.3)`` (equal Froude number to the go2-sized preset, h = 0.3 m), capped at
    1.1 T (on heavy, torque-limited robots, anymal_c, a longer two-leg stance saturated the knees)."""
    return period * min(math.sqrt(max(base_height, 0.1) / 0.3), 1.1)


def robot_gait_schedule(gait, base_height: float, period: float | None = None, duty: float | None = None,
                        table: dict[str, GaitSpec] | None = None) -> GaitSchedule:
    """The schedule a robot of base height ``base_height`` [m] runs for ``gait`` (a name of ``table``,
    default the shipped one, or a GaitSchedule): its period, unless given, :func:`scaled_period` of
    the preset's (``stand`` unscaled), and ``duty`` if given. The schedule the locomotion controller
    builds at its start and at a gait switch.

    Raises:
        ConfigError: an unknown gait or inconsistent numbers."""
    sched = gait_spec(gait, table).schedule if isinstance(gait, str) else gait
    if not isinstance(sched, GaitSchedule):
        raise ConfigError(f"gait must be a gait name or a GaitSchedule, got {type(gait).__name__}")
    if period is None and sched.name != "stand":
        period = scaled_period(sched.period, base_height)
    return sched.with_(period, duty)
