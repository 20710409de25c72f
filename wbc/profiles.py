"""Robot profiles: robots described as data (``robots/*.toml``).

A profile names where the model comes from (an example-robot-data name or a URDF path), the base
and feet frames, the foot radius used for contact, the nominal posture, the limits that the URDF
does not carry (or carries wrongly: solo12's URDF says 1000 N m), the friction coefficient and the
default gains. Profiles ship inside the wheel (``wbc/_data/robots``) and are also read from the
source tree (``robots/``) so an editable checkout and a plain ``pip install .`` behave the same.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_PKG = Path(__file__).resolve().parent


def data_dir(kind: str) -> Path:
    """Folder holding the shipped ``kind`` files ("robots" or "tasks")."""
    for candidate in (_PKG / "_data" / kind, _PKG.parent / kind):
        if candidate.is_dir():
            return candidate
    raise ConfigError(f"no {kind}/ data folder found next to the wbc package ({_PKG})")


_PROFILE_KEYS = {
    "name", "description", "source", "floating_base", "base_frame", "end_effector", "feet",
    "posture", "limits", "contact", "gains", "actuation", "frames", "walk",
}


@dataclass(frozen=True)
class RobotProfile:
    """A robot described as data. See ``robots/solo12.toml`` for a commented example."""

    name: str
    description: str = ""
    example_robot_data: str | None = None
    urdf: str | None = None
    package_dirs: tuple[str, ...] = ()
    floating_base: bool | None = None
    base_frame: str | None = None
    end_effector: str | None = None
    feet: tuple[str, ...] = ()
    foot_radius: float = 0.02
    #: flat rectangular soles ``(lxp, lxn, lyp, lyn)`` (m, in each foot frame: x forward, z the sole
    #: normal) for 6D-contact feet; None for point (sphere) feet. ``[feet] sole = [...]`` in the TOML.
    sole: tuple[float, float, float, float] | None = None
    nominal_joints: np.ndarray | None = None
    torque_limit: np.ndarray | float | None = None
    velocity_limit: np.ndarray | float | None = None
    friction: float = 0.8
    gains: dict[str, float] = field(default_factory=dict)
    actuation: dict[str, Any] = field(default_factory=dict)
    #: extra operational frames added to the model at load, ``(name, parent frame, xyz in the parent
    #: frame (m))``: e.g. a sole frame on the sole surface of a URDF without one (``[frames.NAME]
    #: parent = "...", xyz = [x, y, z]`` in the TOML)
    frames: tuple[tuple[str, str, tuple[float, float, float]], ...] = ()
    #: biped walking parameters (``[walk]``: step_width, t_single, t_double, swing_height (m, s),
    #: max_step_length, max_step_lateral (m), max_step_yaw (rad)); see wbc.walking
    walk: dict[str, float] = field(default_factory=dict)
    path: Path | None = None

    def gain(self, key: str, default: float) -> float:
        return float(self.gains.get(key, default))


def _parse(data: dict[str, Any], path: Path) -> RobotProfile:
    unknown = set(data) - _PROFILE_KEYS
    if unknown:
        raise ConfigError(f"{path.name}: unknown keys {sorted(unknown)}; allowed {sorted(_PROFILE_KEYS)}")
    src = data.get("source", {})
    if not isinstance(src, dict) or not ({"example_robot_data", "urdf"} & set(src)):
        raise ConfigError(f"{path.name}: [source] needs example_robot_data = NAME or urdf = PATH")
    urdf = src.get("urdf")
    if urdf is not None and not Path(urdf).is_absolute():
        urdf = str((path.parent / urdf).resolve())
    feet = data.get("feet", {})
    posture = data.get("posture", {})
    limits = data.get("limits", {})
    contact = data.get("contact", {})

    sole = feet.get("sole")
    if sole is not None:
        try:
            sole = tuple(float(x) for x in sole)
        except (TypeError, ValueError):
            raise ConfigError(f"{path.name}: [feet] sole must be [lxp, lxn, lyp, lyn] (m), got {sole!r}") from None
        if len(sole) != 4 or not all(np.isfinite(x) and x > 0 for x in sole):
            raise ConfigError(f"{path.name}: [feet] sole must be 4 positive numbers [lxp, lxn, lyp, lyn] (m), "
                              f"got {list(sole)}")

    frames = []
    for fname, spec in data.get("frames", {}).items():
        if not isinstance(spec, dict) or set(spec) != {"parent", "xyz"}:
            raise ConfigError(f"{path.name}: [frames.{fname}] needs exactly parent = FRAME and xyz = [x, y, z]")
        try:
            xyz = tuple(float(x) for x in spec["xyz"])
        except (TypeError, ValueError):
            xyz = ()
        if len(xyz) != 3 or not all(np.isfinite(xyz)):
            raise ConfigError(f"{path.name}: [frames.{fname}] xyz must be 3 finite numbers (m), got {spec['xyz']!r}")
        frames.append((str(fname), str(spec["parent"]), xyz))

    def arr(x):
        if x is None:
            return None
        return float(x) if np.isscalar(x) else np.asarray(x, dtype=float)

    return RobotProfile(
        name=str(data.get("name", path.stem)),
        description=str(data.get("description", "")),
        example_robot_data=src.get("example_robot_data"),
        urdf=urdf,
        package_dirs=tuple(str((path.parent / p).resolve()) for p in src.get("package_dirs", [])),
        floating_base=data.get("floating_base"),
        base_frame=data.get("base_frame"),
        end_effector=data.get("end_effector"),
        feet=tuple(feet.get("frames", [])),
        foot_radius=float(feet.get("radius", 0.02)),
        sole=sole,
        nominal_joints=arr(posture.get("joints")),
        torque_limit=arr(limits.get("torque")),
        velocity_limit=arr(limits.get("velocity")),
        friction=float(contact.get("friction", 0.8)),
        gains={k: float(v) for k, v in data.get("gains", {}).items()},
        actuation=dict(data.get("actuation", {})),
        frames=tuple(frames),
        walk=_walk_table(data.get("walk", {}), path),
        path=path,
    )


_WALK_KEYS = {"step_width", "t_single", "t_double", "swing_height", "max_step_length", "max_step_lateral",
              "max_step_yaw"}


def _walk_table(w: Any, path: Path) -> dict[str, float]:
    if not isinstance(w, dict) or set(w) - _WALK_KEYS:
        bad = sorted(set(w) - _WALK_KEYS) if isinstance(w, dict) else w
        raise ConfigError(f"{path.name}: [walk] has unknown keys {bad}; allowed {sorted(_WALK_KEYS)}")
    out = {}
    for k, v in w.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v > 0):
            raise ConfigError(f"{path.name}: walk.{k} must be a positive number, got {v!r}")
        out[k] = float(v)
    return out


def load_profile(name_or_path: str | Path) -> RobotProfile:
    """Load a profile by name (``"solo12"``) or by path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.is_file():
        path = p
    else:
        path = data_dir("robots") / f"{name_or_path}.toml"
        if not path.is_file():
            raise ConfigError(f"unknown robot profile {str(name_or_path)!r}; known: {list_profiles()}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from exc
    return _parse(data, path)


def list_profiles() -> list[str]:
    return sorted(p.stem for p in data_dir("robots").glob("*.toml"))


def find_profile(name: str) -> RobotProfile | None:
    """The shipped profile whose file or example-robot-data name is ``name``, if any."""
    if name in list_profiles():
        return load_profile(name)
    return None
