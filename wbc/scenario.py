"""Scenarios (``tasks/*.toml``): the named stacks users run with ``wbc run NAME``.

A scenario file names the default robot, the duration, the gait, the velocity command (optionally
per robot), the controller mode and optional pushes and base motions. Unknown keys are errors.

``[[push]]``: ``start`` (s, default 2), ``every`` (s; 0 or absent: once), ``velocity`` (m/s, the
world-frame jump of the base's linear velocity) and ``random`` (default false): with
``random = true`` the run's ``--seed`` draws each push's time (jitter ``U(-every/4, every/4)``),
direction (a uniform azimuth for the horizontal part) and size (``U(0.75, 1.25)`` times the
nominal), see :func:`wbc.perturb.scenario_pushes`.

``[[gait_switch]]``: gait changes during the run, in order of ``time`` (s, inside the run, strictly
increasing): ``gait`` (a name of the gait table, wbc/gaits/gaits.toml), optional ``period`` (s;
default the preset's scaled to the robot, as for the first gait) and ``duty``, and optional
``command = [vx, vy, wz]`` from that time (:class:`GaitSwitch`). The runner asks for the switch at
the first tick at or after ``time``; it takes effect at the first phase-consistent instant
(:meth:`wbc.gaits.scheduler.GaitScheduler.set_gait`).

``[[terrain]]``: steps, slopes and stairs across the path (``kind = "step" | "slope" | "stairs"``
and the kind's keys, :mod:`wbc.terrain`); the plant builds them, the controller walks them blind.

Frames in a stack file may be named by their role in the robot's profile, so one file serves every
robot whose profile gives that role (:func:`profile_frame`): ``frame = "@end_effector"``,
``"@base_frame"``, ``"@torso_frame"``, ``"@feet[i]"`` (the i-th of ``[feet] frames``). A robot
whose profile does not give the role is refused with a :class:`~wbc.errors.ConfigError` naming
the role, the robot and its profile.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._toml import STACK_KIND, data_dir, find_data_file, read_toml, tomllib  # noqa: F401 (wbc.cli imports tomllib here)
from ._toml import is_stack_file as _is_ik_stack
from .errors import ConfigError
from .gaits.table import gait_schedule
from .perturb import scenario_pushes
from .terrain import Terrain, parse_terrain

if TYPE_CHECKING:  # pragma: no cover
    from .model.robot import RobotModel

_KEYS = {"name", "description", "robot", "duration", "mode", "gait", "command", "push", "motion", "gains",
         "terrain", "gait_switch"}
_SWITCH_KEYS = {"time", "gait", "period", "duty", "command"}
_GAIT_KEYS = {"name", "period", "duty", "swing_height", "planner"}
_PLANNERS = ("mpc", "raibert")
_MOTION_KINDS = ("sway", "attitude", "three_legs")
#: sway / attitude: axis, amplitude, frequency; three_legs: foot, height, start, shift_time, hold,
#: ramp, fraction (of the way to the support triangle's centroid)
_MOTION_KEYS = {"kind", "axis", "amplitude", "frequency", "foot", "height", "start", "shift_time", "hold",
                "ramp", "fraction"}
_MOTION_KEYS_BY_KIND = {
    "sway": {"kind", "axis", "amplitude", "frequency"},
    "attitude": {"kind", "axis", "amplitude", "frequency"},
    "three_legs": {"kind", "foot", "height", "start", "shift_time", "hold", "ramp", "fraction"},
}
_PUSH_KEYS = {"start", "every", "velocity", "random"}


@dataclass(frozen=True)
class GaitSwitch:
    """A scheduled gait change: at ``time`` [s] switch to ``gait`` (a gait table name) with ``period``
    [s] and ``duty`` (None: the preset's, the period scaled to the robot), and from then on follow
    ``command`` ``(vx, vy, wz)`` (m/s, m/s, rad/s; None: keep the command)."""

    time: float
    gait: str
    period: float | None = None
    duty: float | None = None
    command: tuple[float, float, float] | None = None


def _number(x, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not np.isfinite(x):
        raise ConfigError(f"{what} must be a finite number, got {x!r}")
    return float(x)


def parse_gait_switches(items, duration: float, where: str) -> list[GaitSwitch]:
    """The ``[[gait_switch]]`` tables of a scenario file (module docstring), checked.

    Args:
        items: the list of tables (None: no switch).
        duration: the run's duration [s]; every switch time must lie in (0, duration).
        where: the file name, for the messages.

    Raises:
        ConfigError: an unknown key, a missing or unknown gait, a period or duty the gait refuses, a
            time outside (0, duration) or not after the previous switch's, a command that is not
            three finite numbers (the switch and the key named, expected vs received)."""
    if items is None:
        return []
    if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
        raise ConfigError(f"{where}: gait_switch must be [[gait_switch]] tables, got {items!r}")
    out: list[GaitSwitch] = []
    for j, d in enumerate(items):
        at = f"{where}: [[gait_switch]] {j + 1}"
        bad = set(d) - _SWITCH_KEYS
        if bad:
            raise ConfigError(f"{at} has unknown keys {sorted(bad)}; allowed: {sorted(_SWITCH_KEYS)}")
        for k in ("time", "gait"):
            if k not in d:
                raise ConfigError(f"{at} needs {k!r}")
        t = _number(d["time"], f"{at} time")
        if not 0.0 < t < duration:
            raise ConfigError(f"{at}: time must be inside the run (0, {duration:g}) s, got {t:g}")
        if out and t <= out[-1].time:
            raise ConfigError(f"{at}: time must be after the previous switch's {out[-1].time:g} s, got {t:g}")
        period = None if d.get("period") is None else _number(d["period"], f"{at} period")
        duty = None if d.get("duty") is None else _number(d["duty"], f"{at} duty")
        try:  # the gait's name and the numbers (the period as given: the robot's scaling comes later)
            gait_schedule(d["gait"], period, duty)
        except ConfigError as exc:
            raise ConfigError(f"{at}: {exc}") from None
        cmd = d.get("command")
        if cmd is not None:
            if not isinstance(cmd, list) or len(cmd) != 3:
                raise ConfigError(f"{at}: command must be [vx, vy, wz], got {cmd!r}")
            cmd = tuple(_number(c, f"{at} command") for c in cmd)
        out.append(GaitSwitch(t, d["gait"], period, duty, cmd))
    return out


@dataclass
class Scenario:
    name: str
    description: str = ""
    robot: str = "solo12"
    duration: float = 10.0
    mode: str = "priority"
    gait: str = "trot"
    period: float | None = None
    duty: float | None = None
    swing_height: float | None = None
    #: ``[gait] planner``: "mpc" or "raibert" (None: the gait's default, wbc.run.gait_options)
    planner: str | None = None
    command: tuple[float, float, float] = (0.0, 0.0, 0.0)
    command_per_robot: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    pushes: list[dict[str, Any]] = field(default_factory=list)
    motion: dict[str, Any] | None = None
    gains: dict[str, float] = field(default_factory=dict)
    #: the ``[[terrain]]`` steps, slopes and stairs (None: flat ground), :mod:`wbc.terrain`
    terrain: Terrain | None = None
    #: the ``[[gait_switch]]`` gait changes in time order (:class:`GaitSwitch`; empty: one gait)
    gait_switches: list[GaitSwitch] = field(default_factory=list)

    def command_for(self, robot: str) -> tuple[float, float, float]:
        return self.command_per_robot.get(robot, self.command)


#: the profile roles a stack file's frame may name as ``"@ROLE"`` (``feet[i]``: the i-th foot)
PROFILE_ROLES = ("end_effector", "base_frame", "torso_frame", "feet[i]")
_FOOT = re.compile(r"feet\[(\d+)\]")


def profile_frame(robot: "RobotModel", name: str, where: str) -> str:
    """The frame that a stack file's ``name`` stands for on ``robot``.

    Args:
        robot: the loaded robot (its ``profile`` gives the roles).
        name: a frame name, returned as it is, or ``"@ROLE"`` with ROLE one of
            :data:`PROFILE_ROLES`.
        where: the file, level and key, for the message.

    Returns:
        The frame name.

    Raises:
        ConfigError: an unknown role, or a profile that does not give the role (naming the robot,
            its profile and what to write there).
    """
    if not name.startswith("@"):
        return name
    role = name[1:]
    prof = robot.profile
    src = "the default profile (no robots/*.toml names it)" if prof is None or prof.path is None else str(prof.path)
    m = _FOOT.fullmatch(role)
    if m:
        feet = prof.feet if prof is not None else ()
        i = int(m.group(1))
        if i < len(feet):
            return feet[i]
        raise ConfigError(f"{where}: frame {name!r}: robot {robot.name!r} has {len(feet)} feet in {src} "
                          f"([feet] frames = {list(feet)}); this stack needs at least {i + 1}")
    if role not in PROFILE_ROLES:
        raise ConfigError(f"{where}: frame {name!r}: unknown profile role {role!r}; use one of "
                          f"{', '.join('@' + r for r in PROFILE_ROLES)} or a frame name")
    frame = getattr(prof, role, None) if prof is not None else None
    if frame is None:
        raise ConfigError(f"{where}: frame {name!r}: robot {robot.name!r} has no {role} in {src}; give "
                          f"{role} = \"FRAME\" in its profile (load_robot(..., profile=...)) or use a robot whose "
                          f"profile has one")
    return frame


def list_scenarios() -> list[str]:
    """The shipped locomotion and system scenarios (``tasks/*.toml`` without ``kind = "ik"``)."""
    return sorted(p.stem for p in data_dir("tasks").glob("*.toml") if not _is_ik_stack(p))


def list_ik_stacks() -> list[str]:
    """The shipped IK task stacks (``tasks/*.toml`` with ``kind = "ik"``, run by ``wbc run`` too)."""
    return sorted(p.stem for p in data_dir("tasks").glob("*.toml") if _is_ik_stack(p))


def scenario_path(name_or_path: str) -> Path:
    """The file of a scenario or task stack given by name or path (ConfigError if none)."""
    q = find_data_file(name_or_path, "tasks")
    if q is not None:
        return q
    p = Path(name_or_path)
    known = list_scenarios() + list_ik_stacks()
    hint = f"; {p} does not exist" if p.suffix == ".toml" else ""
    raise ConfigError(f"unknown stack {name_or_path!r}{hint}; known stacks: {', '.join(sorted(known))} "
                      "(`wbc stacks` describes them)")


def is_ik_stack(name_or_path: str) -> bool:
    return _is_ik_stack(scenario_path(name_or_path))


def load_scenario(name_or_path: str) -> Scenario:
    p = scenario_path(name_or_path)
    d = read_toml(p)
    if d.get("kind") == STACK_KIND:
        raise ConfigError(f"{p.name} is an IK task stack (kind = \"ik\"), not a locomotion scenario: "
                          "load it with wbc.config.load_stack / run_ik_stack")
    bad = set(d) - _KEYS
    if bad:
        raise ConfigError(f"{p.name}: unknown keys {sorted(bad)}; allowed: {sorted(_KEYS)}")
    g = d.get("gait", {})
    bad = set(g) - _GAIT_KEYS
    if bad:
        raise ConfigError(f"{p.name}: [gait] has unknown keys {sorted(bad)}; allowed: {sorted(_GAIT_KEYS)}")
    if g.get("planner") is not None and g["planner"] not in _PLANNERS:
        raise ConfigError(f"{p.name}: [gait] planner must be one of {', '.join(_PLANNERS)}, got {g['planner']!r}")
    cmd = d.get("command", {})
    per = {}
    for k, v in cmd.get("robots", {}).items():
        if len(v) != 3:
            raise ConfigError(f"{p.name}: command.robots.{k} must be [vx, vy, wz]")
        per[k] = tuple(float(x) for x in v)
    bad = set(cmd) - {"vx", "vy", "wz", "robots"}
    if bad:
        raise ConfigError(f"{p.name}: [command] has unknown keys {sorted(bad)}; allowed: vx, vy, wz, robots")
    motion = d.get("motion")
    if motion is not None:
        kind = motion.get("kind")
        if kind not in _MOTION_KINDS:
            raise ConfigError(f"{p.name}: motion.kind must be one of {', '.join(map(repr, _MOTION_KINDS))}, "
                              f"got {kind!r}")
        allowed = _MOTION_KEYS_BY_KIND[kind]
        bad = set(motion) - allowed
        if bad:
            raise ConfigError(f"{p.name}: [motion] kind {kind!r} has unknown keys {sorted(bad)}; "
                              f"allowed: {sorted(allowed)}")
        for k, val in motion.items():
            if k not in ("kind", "axis", "foot") and not isinstance(val, (int, float)):
                raise ConfigError(f"{p.name}: motion.{k} must be a number, got {val!r}")
        if kind == "three_legs" and g.get("name", "trot") != "stand":
            raise ConfigError(f"{p.name}: motion.kind 'three_legs' needs [gait] name = 'stand'")
    pushes = d.get("push", [])
    for pu in pushes:
        bad = set(pu) - _PUSH_KEYS
        if bad:
            raise ConfigError(f"{p.name}: [[push]] has unknown keys {sorted(bad)}; allowed: {sorted(_PUSH_KEYS)}")
        try:  # the values' checks (the pushes themselves are drawn by the run, from its seed)
            scenario_pushes(pu, 0.0, np.random.default_rng(0))
        except ConfigError as exc:
            raise ConfigError(f"{p.name}: {exc}") from None
    mode = d.get("mode", "priority")
    if mode not in ("priority", "equal"):
        raise ConfigError(f"{p.name}: mode must be 'priority' or 'equal', got {mode!r}")
    duration = float(d.get("duration", 10.0))
    return Scenario(
        name=d.get("name", p.stem), description=d.get("description", ""), robot=d.get("robot", "solo12"),
        duration=duration, mode=mode, gait=g.get("name", "trot"),
        period=g.get("period"), duty=g.get("duty"), swing_height=g.get("swing_height"),
        planner=g.get("planner"),
        command=(float(cmd.get("vx", 0.0)), float(cmd.get("vy", 0.0)), float(cmd.get("wz", 0.0))),
        command_per_robot=per, pushes=list(pushes), motion=motion, gains=dict(d.get("gains", {})),
        terrain=parse_terrain(d.get("terrain"), p.name),
        gait_switches=parse_gait_switches(d.get("gait_switch"), duration, p.name),
    )
