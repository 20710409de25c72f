"""Sweep specs (``sweeps/*.toml``): a base scenario and the axes to vary, expanded into runs.

A spec names a locomotion scenario (``wbc stacks``), the simulated duration of each run, a wall-clock
limit per run, fixed parameter values (``[base]``) and the axes (``[axes.NAME]``). Every axis is a
list of values; the runs are the Cartesian product of the axes, in the order the file gives them.

An axis is either a grid or a random sample::

    [axes.push_size]                 # grid: the values themselves
    values = [0.2, 0.4, 0.6]
    [axes.push_direction]            # grid: num evenly spaced values in [lo, hi] (both included)
    range = [0.0, 315.0]
    num = 8
    [axes.payload_mass]              # random: count values drawn uniformly from [lo, hi)
    range = [0.0, 1.0]               # (integer parameters: integers in [lo, hi], both included)
    count = 5

Random draws come from ``numpy.random.default_rng(sample_seed)`` (top-level key, default 0), one
stream over the axes in file order, so a spec always expands to the same runs (``--resume`` relies
on it).

Parameters (axis names and ``[base]`` keys) and units:

================  =====================================================================  ===========
robot             robot profile name (or .toml path) that can run the scenario (4 feet)  --
command           ``[vx, vy, wz]`` body velocity command (m/s, m/s, rad/s)               scenario's
vx, vy, wz        one component of the command (applied after ``command``)               --
gains.NAME        a :class:`wbc.quadruped_control.LocomotionGains` field (``[axes.gains.NAME]``) scenario's
push_size         base velocity change of one push (m/s); 0: no push                     0
push_direction    its direction in the world x-y plane (deg; 0 = +x, the robot's start   0
                  heading; 90 = +y, its left)
push_time         when it is applied (s), in ``[0, duration)``                           1.0
payload_mass      point mass fixed to the base (kg)                                      0
payload_offset    its position in the base frame ``[x, y, z]`` (m)                       [0, 0, 0]
link_mass_scale   factor on every body's mass and inertia (plant only)                   1
ground_friction   floor sliding friction coefficient (default: the profile's)            profile's
motor_strength    factor on the applied torques                                          1
latency_ticks     control ticks between a command's computation and its application       0
encoder_noise     joint position noise std (rad)                                         0
imu_noise         base orientation (rad) and rate (rad/s) noise std                      0
terrain_step      height of a step (+) or depth of a hole (-) ahead of the robot (m)     0
seed              seed of the run's random parts (noise, the scenario's random pushes)   0
duration          simulated seconds of the run                                           spec's
================  =====================================================================  ===========

Every error names the file, the axis (or table) and the key, e.g.
``sweeps/x.toml: axis 'push_size': key 'range': empty range [1, 0.5] (lo > hi)``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._toml import read_toml
from ..errors import ConfigError
from ..scenario import Scenario, is_ik_stack, load_scenario, scenario_path


_TOP_KEYS = {"name", "description", "scenario", "duration", "time_limit", "sample_seed", "base", "axes"}
_AXIS_KEYS = {"values", "range", "num", "count"}
#: parameters holding a number (float) / an integer / three numbers / a name
_FLOAT = ("vx", "vy", "wz", "push_size", "push_direction", "push_time", "payload_mass", "link_mass_scale",
          "ground_friction", "motor_strength", "encoder_noise", "imu_noise", "terrain_step", "duration")
_INT = ("latency_ticks", "seed")
_VEC3 = ("command", "payload_offset")
_NAME = ("robot",)
#: lower bounds of the parameters (value, open?) checked per value
_LOWER = {"push_size": (0.0, False), "push_time": (0.0, False), "payload_mass": (0.0, False),
          "link_mass_scale": (0.0, True), "ground_friction": (0.0, True), "motor_strength": (0.0, True),
          "encoder_noise": (0.0, False), "imu_noise": (0.0, False), "duration": (1e-3, False),
          "latency_ticks": (0, False), "seed": (0, False)}
#: the default time limit per run: this many wall seconds per simulated second, and at least the floor
DEFAULT_LIMIT_PER_SIM_S = 30.0
DEFAULT_LIMIT_FLOOR_S = 120.0


def _gain_names() -> tuple[str, ...]:
    from ..quadruped_control import LocomotionGains

    return tuple(f.name for f in dataclasses.fields(LocomotionGains))


@dataclass(frozen=True)
class Axis:
    """One varied parameter: its name, its values (in run order) and how they were given."""

    name: str
    values: tuple[Any, ...]
    kind: str  # "grid" or "random"


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its index in the expansion and its complete parameter set (flat: the
    command and the payload offset as ``command_vx ...``, ``payload_offset_x ...``; gains as
    ``gains.NAME``)."""

    index: int
    params: dict[str, Any]


@dataclass
class SweepSpec:
    """A parsed, validated spec (see the module docstring)."""

    path: Path
    name: str
    description: str
    scenario: Scenario
    scenario_text: str
    duration: float
    time_limit: float
    sample_seed: int
    base: dict[str, Any]
    axes: list[Axis]
    runs: list[Run] = field(default_factory=list)

    @property
    def axis_names(self) -> list[str]:
        return [a.name for a in self.axes]

    def fingerprint(self) -> str:
        """SHA-1 of the scenario file and every run's parameters: two specs with the same
        fingerprint run the same runs (the time limit and the name may differ)."""
        h = hashlib.sha1(self.scenario_text.encode())
        h.update(json.dumps([r.params for r in self.runs], sort_keys=True).encode())
        return h.hexdigest()


class _Where:
    """Builds the error messages: file, axis (or table) and key."""

    def __init__(self, path: Path):
        self.path = path

    def error(self, msg: str, *, axis: str | None = None, table: str | None = None,
              key: str | None = None) -> ConfigError:
        parts = [str(self.path)]
        if axis is not None:
            parts.append(f"axis {axis!r}")
        if table is not None:
            parts.append(f"[{table}]")
        if key is not None:
            parts.append(f"key {key!r}")
        return ConfigError(": ".join(parts) + ": " + msg)


#: the runs.parquet columns of a vector parameter
VECTOR_COLUMNS = {"command": ("command_vx", "command_vy", "command_wz"),
                  "payload_offset": ("payload_offset_x", "payload_offset_y", "payload_offset_z")}


def axis_value(params: dict[str, Any], name: str) -> Any:
    """The value of axis ``name`` in a run's flat parameters (a tuple for a vector parameter)."""
    if name in VECTOR_COLUMNS:
        return tuple(params[c] for c in VECTOR_COLUMNS[name])
    if name in ("vx", "vy", "wz"):
        return params[f"command_{name}"]
    return params[name]


def _known_parameters() -> list[str]:
    return sorted(_FLOAT + _INT + _VEC3 + _NAME) + [f"gains.{g}" for g in _gain_names()]


def _parameter_kind(name: str) -> str | None:
    if name.startswith("gains."):
        return "float" if name[len("gains."):] in _gain_names() else None
    for kind, names in (("float", _FLOAT), ("int", _INT), ("vec3", _VEC3), ("name", _NAME)):
        if name in names:
            return kind
    return None


def _unknown(where: _Where, name: str, *, axis: bool) -> ConfigError:
    import difflib

    known = _known_parameters()
    close = difflib.get_close_matches(name, known, n=3)
    hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
    msg = f"unknown {'axis' if axis else 'parameter'} {name!r}{hint}; known: {', '.join(known)}"
    return where.error(msg, axis=name if axis else None, table=None if axis else "base",
                       key=None if axis else name)


def _value(where: _Where, name: str, v: Any, kind: str, *, axis: str | None, key: str) -> Any:
    """One parameter value, type-checked and bounded."""
    loc = dict(axis=axis, table=None if axis else "base", key=key)
    if kind == "name":
        if not isinstance(v, str) or not v:
            raise where.error(f"{name} must be a robot name, got {v!r}", **loc)
        return v
    if kind == "vec3":
        if not isinstance(v, (list, tuple)) or len(v) != 3:
            raise where.error(f"{name} must be 3 numbers [x, y, z], got {v!r}", **loc)
        return tuple(_value(where, name, x, "float", axis=axis, key=key) for x in v)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise where.error(f"{name} must be a number, got {v!r}", **loc)
    if kind == "int":
        if isinstance(v, float) and not v.is_integer():
            raise where.error(f"{name} must be an integer, got {v!r}", **loc)
        v = int(v)
    else:
        v = float(v)
        if not math.isfinite(v):
            raise where.error(f"{name} must be finite, got {v!r}", **loc)
    if name in _LOWER:
        lo, open_ = _LOWER[name]
        if v < lo or (open_ and v == lo):
            raise where.error(f"{name} must be {'>' if open_ else '>='} {lo:g}, got {v:g}", **loc)
    hi = _upper().get(name)
    if hi is not None and abs(v) > hi:
        raise where.error(f"{name} must be {'within +-' if name == 'terrain_step' else '<= '}{hi:g}, got {v:g}",
                          **loc)
    return v


def _upper() -> dict[str, float]:
    """Upper bounds of |value| that the runner enforces (wbc.perturb, wbc.run)."""
    from ..perturb import MAX_LATENCY_TICKS, MAX_TERRAIN_STEP
    from ..closed_loop import MAX_DURATION_S

    return {"terrain_step": MAX_TERRAIN_STEP, "latency_ticks": MAX_LATENCY_TICKS, "duration": MAX_DURATION_S}


def perturbations(params: dict[str, Any]):
    """The :class:`wbc.perturb.Perturbations` of a run's flat parameters.

    The push is a change ``dv = s (cos d, sin d, 0)`` of the base's world-frame linear velocity at
    ``push_time`` (``s = push_size`` m/s, ``d = push_direction`` in degrees); ``push_size = 0``
    means no push.
    """
    from ..perturb import Perturbations, Push

    pushes = ()
    s = params["push_size"]
    if s > 0:
        a = math.radians(params["push_direction"])
        pushes = (Push(time=params["push_time"], velocity=(s * math.cos(a), s * math.sin(a), 0.0)),)
    return Perturbations(
        pushes=pushes, payload_mass=params["payload_mass"],
        payload_offset=(params["payload_offset_x"], params["payload_offset_y"], params["payload_offset_z"]),
        link_mass_scale=params["link_mass_scale"], ground_friction=params["ground_friction"],
        motor_strength=params["motor_strength"], latency_ticks=params["latency_ticks"],
        encoder_noise=params["encoder_noise"], imu_noise=params["imu_noise"], terrain_step=params["terrain_step"])


def _axis(where: _Where, name: str, d: Any, rng: np.random.Generator) -> Axis:
    kind = _parameter_kind(name)
    if kind is None:
        raise _unknown(where, name, axis=True)
    if not isinstance(d, dict):
        raise where.error("an axis is a table with 'values', or 'range' and 'num' (grid) or 'count' (random)",
                          axis=name)
    bad = set(d) - _AXIS_KEYS
    if bad:
        raise where.error(f"unknown keys {sorted(bad)}; allowed: {sorted(_AXIS_KEYS)}", axis=name,
                          key=sorted(bad)[0])
    if "values" in d:
        extra = set(d) - {"values"}
        if extra:
            raise where.error(f"'values' excludes {sorted(extra)}", axis=name, key=sorted(extra)[0])
        vals = d["values"]
        if not isinstance(vals, list):
            raise where.error(f"must be a list, got {vals!r}", axis=name, key="values")
        if not vals:
            raise where.error("empty list: an axis needs at least one value", axis=name, key="values")
        return Axis(name, tuple(_value(where, name, v, kind, axis=name, key="values") for v in vals), "grid")
    if "range" not in d:
        raise where.error("needs 'values', or 'range' with 'num' (grid) or 'count' (random)", axis=name)
    if kind not in ("float", "int"):
        raise where.error(f"{name} takes 'values' only (a range needs a number parameter)", axis=name,
                          key="range")
    r = d["range"]
    if not isinstance(r, list) or len(r) != 2:
        raise where.error(f"must be [lo, hi], got {r!r}", axis=name, key="range")
    lo, hi = (_value(where, name, x, kind, axis=name, key="range") for x in r)
    if lo > hi:
        raise where.error(f"empty range [{lo:g}, {hi:g}] (lo > hi)", axis=name, key="range")
    if ("num" in d) == ("count" in d):
        raise where.error("'range' needs exactly one of 'num' (grid) or 'count' (random)", axis=name,
                          key="range")
    key = "num" if "num" in d else "count"
    n = d[key]
    if isinstance(n, bool) or not isinstance(n, int):
        raise where.error(f"must be a positive integer, got {n!r}", axis=name, key=key)
    if n < 1:
        raise where.error(f"empty range: {key} = {n} gives no values", axis=name, key=key)
    if key == "num":
        if n > 1 and lo == hi:
            raise where.error(f"empty range [{lo:g}, {hi:g}] for {n} values (lo == hi)", axis=name, key="range")
        if kind == "int":
            vals = np.linspace(lo, hi, n)
            if not np.all(np.isclose(vals, np.round(vals))) or len(set(np.round(vals))) != n:
                raise where.error(f"{n} evenly spaced integers do not fit [{lo}, {hi}]", axis=name, key="num")
            return Axis(name, tuple(int(round(x)) for x in vals), "grid")
        return Axis(name, tuple(float(x) for x in np.linspace(lo, hi, n)), "grid")
    if kind == "int":
        return Axis(name, tuple(int(x) for x in rng.integers(lo, hi, size=n, endpoint=True)), "random")
    if lo == hi:
        raise where.error(f"empty range [{lo:g}, {hi:g}) for a random sample (lo == hi)", axis=name, key="range")
    return Axis(name, tuple(float(x) for x in rng.uniform(lo, hi, size=n)), "random")


def _flatten_axes(where: _Where, axes: Any) -> list[tuple[str, Any]]:
    """``[axes.NAME]`` and ``[axes.gains.NAME]`` as (name, table) in file order."""
    if not isinstance(axes, dict):
        raise where.error("must be a table of axes", key="axes")
    out = []
    for name, d in axes.items():
        if name == "gains" and isinstance(d, dict):
            for g, gd in d.items():
                out.append((f"gains.{g}", gd))
        else:
            out.append((name, d))
    return out


def _flatten_base(where: _Where, base: Any) -> list[tuple[str, Any]]:
    if not isinstance(base, dict):
        raise where.error("must be a table of parameter values", key="base")
    out = []
    for name, v in base.items():
        if name == "gains" and isinstance(v, dict):
            out.extend((f"gains.{g}", gv) for g, gv in v.items())
        else:
            out.append((name, v))
    return out


def check_robot(robot: str, scenario: Scenario) -> str | None:
    """None if ``robot`` can run the legged ``scenario`` (a quadruped profile), else why not."""
    from ..dispatch import check_robot_for_scenario, is_system_robot

    if is_system_robot(robot):
        return (f"robot {robot!r} is a system (multirotor / mobile manipulator) robot; a sweep runs the "
                f"legged scenario {scenario.name!r} on quadrupeds")
    return check_robot_for_scenario(robot, scenario.name)


def _resolve(base: dict[str, Any], values: dict[str, Any], sc: Scenario, duration: float) -> dict[str, Any]:
    """The complete flat parameter set of one run (defaults, then [base], then the axes' values)."""
    p = {**base, **values}
    robot = p.get("robot", sc.robot)
    cmd = list(p.get("command", sc.command_for(robot)))
    for i, c in enumerate(("vx", "vy", "wz")):
        if c in p:
            cmd[i] = p[c]
    off = p.get("payload_offset", (0.0, 0.0, 0.0))
    out: dict[str, Any] = {
        "robot": robot, "command_vx": float(cmd[0]), "command_vy": float(cmd[1]), "command_wz": float(cmd[2]),
        "push_size": p.get("push_size", 0.0), "push_direction": p.get("push_direction", 0.0),
        "push_time": p.get("push_time", 1.0), "payload_mass": p.get("payload_mass", 0.0),
        "payload_offset_x": off[0], "payload_offset_y": off[1], "payload_offset_z": off[2],
        "link_mass_scale": p.get("link_mass_scale", 1.0), "ground_friction": p.get("ground_friction"),
        "motor_strength": p.get("motor_strength", 1.0), "latency_ticks": p.get("latency_ticks", 0),
        "encoder_noise": p.get("encoder_noise", 0.0), "imu_noise": p.get("imu_noise", 0.0),
        "terrain_step": p.get("terrain_step", 0.0), "seed": p.get("seed", 0),
        "duration": p.get("duration", duration),
    }
    for k in sorted(k for k in p if k.startswith("gains.")):
        out[k] = p[k]
    return out


def load_spec(path: str | Path) -> SweepSpec:
    """Parse and validate a sweep spec and expand its runs (ConfigError naming file, axis and key)."""
    path = Path(path)
    where = _Where(path)
    d = read_toml(path)  # (the one TOML reader: ConfigError naming the file)
    bad = set(d) - _TOP_KEYS
    if bad:
        raise where.error(f"unknown top-level keys {sorted(bad)}; allowed: {sorted(_TOP_KEYS)}", key=sorted(bad)[0])
    if "scenario" not in d or not isinstance(d["scenario"], str):
        raise where.error("the spec needs scenario = \"NAME\" (a locomotion stack: `wbc stacks`)", key="scenario")
    name_or_path = d["scenario"]
    if name_or_path.endswith(".toml") and not Path(name_or_path).is_absolute():
        rel = path.parent / name_or_path
        if rel.is_file():
            name_or_path = str(rel)
    try:
        spath = scenario_path(name_or_path)
        if is_ik_stack(name_or_path):
            raise ConfigError(f"{d['scenario']!r} is an IK task stack; a sweep runs locomotion scenarios")
        sc = load_scenario(name_or_path)
    except ConfigError as exc:
        raise where.error(str(exc), key="scenario") from None

    def number(key: str, default: float, *, positive: bool) -> float:
        v = d.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise where.error(f"must be a number of seconds, got {v!r}", key=key)
        if v < 0 or (positive and v == 0):
            raise where.error(f"must be {'positive' if positive else '>= 0'} (seconds), got {v:g}", key=key)
        return float(v)

    duration = number("duration", sc.duration, positive=True)
    time_limit = number("time_limit", max(DEFAULT_LIMIT_FLOOR_S, DEFAULT_LIMIT_PER_SIM_S * duration),
                        positive=True)
    seed = d.get("sample_seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise where.error(f"must be a non-negative integer, got {seed!r}", key="sample_seed")
    rng = np.random.default_rng(seed)

    base: dict[str, Any] = {}
    for name, v in _flatten_base(where, d.get("base", {})):
        kind = _parameter_kind(name)
        if kind is None:
            raise _unknown(where, name, axis=False)
        base[name] = _value(where, name, v, kind, axis=None, key=name)
    axes = [_axis(where, name, ad, rng) for name, ad in _flatten_axes(where, d.get("axes", {}))]
    seen: set[str] = set()
    for a in axes:
        if a.name in base:
            raise where.error(f"{a.name!r} is both an axis and a [base] value; keep one", axis=a.name)
        if a.name in seen:  # pragma: no cover - TOML forbids duplicate tables
            raise where.error("given twice", axis=a.name)
        seen.add(a.name)

    robots = next((a.values for a in axes if a.name == "robot"), (base.get("robot", sc.robot),))
    for r in robots:
        why = check_robot(r, sc)
        if why:
            if any(a.name == "robot" for a in axes):
                raise where.error(f"robot {r!r} cannot run scenario {sc.name!r}: {why}", axis="robot", key="values")
            raise where.error(f"robot {r!r} cannot run scenario {sc.name!r}: {why}",
                              table="base" if "robot" in base else None, key="robot" if "robot" in base else "scenario")

    runs = []
    for i, combo in enumerate(itertools.product(*(a.values for a in axes))):
        p = _resolve(base, {a.name: v for a, v in zip(axes, combo)}, sc, duration)
        if p["push_size"] > 0 and not p["push_time"] < p["duration"]:
            ax = "push_time" if any(a.name == "push_time" for a in axes) else None
            raise where.error(f"push_time {p['push_time']:g} s is not inside the run (duration {p['duration']:g} s)",
                              axis=ax, table=None if ax else "base", key="values" if ax else "push_time")
        try:  # the runner's own checks, per run (the values were checked one by one above)
            perturbations(p)
        except ConfigError as exc:
            raise where.error(f"run {i} ({', '.join(f'{a.name}={v}' for a, v in zip(axes, combo))}): {exc}") from None
        runs.append(Run(i, p))
    return SweepSpec(path=path, name=str(d.get("name", path.stem)), description=str(d.get("description", "")),
                     scenario=sc, scenario_text=spath.read_text(), duration=duration, time_limit=time_limit,
                     sample_seed=seed, base=base, axes=axes, runs=runs)
