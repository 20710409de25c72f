"""Scenarios (``tasks/*.toml``): the named stacks users run with ``wbc run NAME``.

A scenario file names the default robot, the duration, the gait, the velocity command (optionally
per robot), the controller mode and optional pushes and base motions. Unknown keys are errors.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .profiles import data_dir

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_KEYS = {"name", "description", "robot", "duration", "mode", "gait", "command", "push", "motion", "gains"}
_GAIT_KEYS = {"name", "period", "duty", "swing_height"}
_MOTION_KEYS = {"kind", "axis", "amplitude", "frequency"}
_PUSH_KEYS = {"start", "every", "velocity"}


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
    command: tuple[float, float, float] = (0.0, 0.0, 0.0)
    command_per_robot: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    pushes: list[dict[str, Any]] = field(default_factory=list)
    motion: dict[str, Any] | None = None
    gains: dict[str, float] = field(default_factory=dict)

    def command_for(self, robot: str) -> tuple[float, float, float]:
        return self.command_per_robot.get(robot, self.command)


def list_scenarios() -> list[str]:
    return sorted(p.stem for p in data_dir("tasks").glob("*.toml"))


def load_scenario(name_or_path: str) -> Scenario:
    p = Path(name_or_path)
    if not (p.suffix == ".toml" and p.is_file()):
        p = data_dir("tasks") / f"{name_or_path}.toml"
        if not p.is_file():
            raise ConfigError(f"unknown stack {name_or_path!r}; known stacks: {', '.join(list_scenarios())}")
    try:
        d = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from exc
    bad = set(d) - _KEYS
    if bad:
        raise ConfigError(f"{p.name}: unknown keys {sorted(bad)}; allowed: {sorted(_KEYS)}")
    g = d.get("gait", {})
    bad = set(g) - _GAIT_KEYS
    if bad:
        raise ConfigError(f"{p.name}: [gait] has unknown keys {sorted(bad)}; allowed: {sorted(_GAIT_KEYS)}")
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
        bad = set(motion) - _MOTION_KEYS
        if bad:
            raise ConfigError(f"{p.name}: [motion] has unknown keys {sorted(bad)}; allowed: {sorted(_MOTION_KEYS)}")
        if motion.get("kind") not in ("sway", "attitude"):
            raise ConfigError(f"{p.name}: motion.kind must be 'sway' or 'attitude', got {motion.get('kind')!r}")
    pushes = d.get("push", [])
    for pu in pushes:
        bad = set(pu) - _PUSH_KEYS
        if bad:
            raise ConfigError(f"{p.name}: [[push]] has unknown keys {sorted(bad)}; allowed: {sorted(_PUSH_KEYS)}")
    mode = d.get("mode", "priority")
    if mode not in ("priority", "equal"):
        raise ConfigError(f"{p.name}: mode must be 'priority' or 'equal', got {mode!r}")
    return Scenario(
        name=d.get("name", p.stem), description=d.get("description", ""), robot=d.get("robot", "solo12"),
        duration=float(d.get("duration", 10.0)), mode=mode, gait=g.get("name", "trot"),
        period=g.get("period"), duty=g.get("duty"), swing_height=g.get("swing_height"),
        command=(float(cmd.get("vx", 0.0)), float(cmd.get("vy", 0.0)), float(cmd.get("wz", 0.0))),
        command_per_robot=per, pushes=list(pushes), motion=motion, gains=dict(d.get("gains", {})),
    )
