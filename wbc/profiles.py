"""Robot profiles: robots described as data (``robots/*.toml``).

A profile names where the model comes from (an example-robot-data name or a URDF path), the base
and feet frames, the foot radius used for contact, the nominal posture, the limits that the URDF
does not carry (or carries wrongly: solo12's URDF says 1000 N m), the friction coefficient, the
joint friction and rotor inertia, and the default gains. Profiles ship inside the wheel
(``wbc/_data/robots``) and are also read from the source tree (``robots/``) so an editable checkout
and a plain ``pip install .`` behave the same. A user's own profile is loaded by path
(``load_robot("path/to/my_robot.toml")``) or, from ``robots/`` under the working directory, by
name (``load_robot("my_robot")``).

One schema (:data:`SCHEMA`) checks every key at every depth: an unknown key raises
:class:`~wbc.errors.ConfigError` naming the file, the section and the key with the closest known
keys; a value of the wrong type or out of range names the file, the section and the key too.
The keys (units SI, per-joint lists in the model's actuated-joint order)::

    name, description         strings
    floating_base             true | false (optional: the loader decides)
    base_frame, end_effector, torso_frame  frame names (checked against the model when it is loaded;
                              torso_frame: the frame a walking biped holds upright, wbc.biped_walking)
    [source]                  example_robot_data = NAME | urdf = PATH; package_dirs = [PATH, ...]
    [feet]                    frames = [distinct frame names]; radius >= 0 (m);
                              sole = [lxp, lxn, lyp, lyn] (m, each > 0) for flat feet
    [posture]                 joints = [one value per joint coordinate] (rad | m)
    [limits]                  torque, velocity: > 0 and finite, one value or one per actuated joint
                              (N m | N, rad/s | m/s)
    [contact]                 friction: Coulomb coefficient mu > 0, finite
    [dynamics]                coulomb (N m), viscous (N m s/rad), armature (kg m^2): >= 0, one value
                              or one per actuated joint: joint friction tau_f = -coulomb sign(qdot)
                              - viscous qdot and the reflected rotor inertia added to M's diagonal
    [gains]                   the names in GAIN_KEYS, each >= 0 and finite
    [actuation]               type = "multirotor"; b, d, w_max > 0; spin = [+1 | -1, ...];
                              rotor_frames = [...] | positions = [[x, y, z], ...] (+ frame);
                              axes = [x, y, z] | one per rotor

A profile read from a file keeps what the file says (a scalar limit stays a float); the profile a
:class:`~wbc.model.RobotModel` holds is :meth:`RobotProfile.for_model`'s copy, whose per-joint values
are arrays of size ``na`` and whose frames are known to exist.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

from ._toml import data_dir, find_data_file, list_data_files, read_toml
from ._validate import boolean, check_keys, did_you_mean, per_axis, real, scalar, string
from .errors import ConfigError


class ModelSizes(Protocol):
    """What :meth:`RobotProfile.for_model` reads of a :class:`~wbc.model.RobotModel` (typed by what it
    reads, not imported: wbc.model.robot imports this module)."""

    name: str
    nq: int
    na: int
    floating_base: bool
    frame_names: list[str]


__all__ = ["RobotProfile", "load_profile", "list_profiles", "find_profile", "data_dir", "GAIN_KEYS", "LOCAL_DIR"]

#: gains a profile may set, and who reads them: joint_kp/joint_kd (joint PD, wbc.controller),
#: com_kp, base_kp, posture_kp, swing_kp, task_kp (task gains: locomotion and arm examples),
#: pos_*/alt_*/att_*/yaw_wn/max_tilt_deg (multirotor flight controller, wbc.systems.aerial)
GAIN_KEYS = frozenset({
    "joint_kp", "joint_kd", "com_kp", "base_kp", "posture_kp", "swing_kp", "task_kp",
    "pos_kp", "pos_kd", "alt_kp", "alt_kd", "att_wn", "yaw_wn", "att_zeta", "max_tilt_deg",
})

_TOP = {"name", "description", "source", "floating_base", "base_frame", "end_effector", "torso_frame", "feet",
        "posture", "limits", "contact", "dynamics", "gains", "actuation", "frames", "walk", "mpc"}
#: [walk] (bipeds, wbc.biped_walking): step width, single / double support durations, swing height (m, s),
#: step limits (m, m, rad); every value > 0
WALK_KEYS = frozenset({"step_width", "t_single", "t_double", "swing_height", "max_step_length",
                       "max_step_lateral", "max_step_yaw"})
#: [mpc] (quadrupeds, wbc.mpc.planner.MPCConfig checks the values): horizon (steps), dt (s), rate (Hz),
#: state_weights (12: roll, pitch, yaw, x, y, z, wx, wy, wz, vx, vy, vz), force_weight (1/N^2)
MPC_KEYS = frozenset({"horizon", "dt", "rate", "state_weights", "force_weight"})
_SECTIONS: dict[str, frozenset[str]] = {
    "source": frozenset({"example_robot_data", "urdf", "package_dirs"}),
    "feet": frozenset({"frames", "radius", "sole"}),
    "posture": frozenset({"joints"}),
    "limits": frozenset({"torque", "velocity"}),
    "contact": frozenset({"friction"}),
    "dynamics": frozenset({"coulomb", "viscous", "armature"}),
    "gains": GAIN_KEYS,
    "actuation": frozenset({"type", "frame", "rotor_frames", "positions", "axes", "spin", "b", "d", "w_max"}),
    "walk": WALK_KEYS,
    "mpc": MPC_KEYS,
}
#: every key of every table, for the schema's documentation and tests
SCHEMA: dict[str, frozenset[str]] = {"": frozenset(_TOP), **_SECTIONS}
_ACTUATION_TYPES = ("multirotor",)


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
    #: the torso frame a walking biped keeps upright (wbc.biped_walking; its base frame is the pelvis)
    torso_frame: str | None = None
    feet: tuple[str, ...] = ()
    foot_radius: float = 0.02
    #: flat rectangular soles ``(lxp, lxn, lyp, lyn)`` (m, in each foot frame: x forward, z the sole
    #: normal) for 6D-contact feet; None for point (sphere) feet. ``[feet] sole = [...]`` in the TOML.
    sole: tuple[float, float, float, float] | None = None
    nominal_joints: np.ndarray | None = None
    #: actuated-joint torque / velocity limits (> 0): a float or an array as written in the file;
    #: arrays of size na in the profile a RobotModel holds (:meth:`for_model`)
    torque_limit: np.ndarray | float | None = None
    velocity_limit: np.ndarray | float | None = None
    friction: float = 0.8
    #: joint friction and rotor inertia (``[dynamics]``, >= 0): Coulomb torque (N m), viscous
    #: coefficient (N m s/rad), armature (kg m^2); None when absent. In ``robot.profile`` (resolved by
    #: :meth:`for_model`) each is a float array of size na; read from a file, a float or an array.
    coulomb: np.ndarray | float | None = None
    viscous: np.ndarray | float | None = None
    armature: np.ndarray | float | None = None
    gains: dict[str, float] = field(default_factory=dict)
    actuation: dict[str, Any] = field(default_factory=dict)
    #: extra operational frames added to the model at load, ``(name, parent frame, xyz in the parent
    #: frame (m))``: e.g. a sole frame on the sole surface of a URDF without one (``[frames.NAME]
    #: parent = "...", xyz = [x, y, z]`` in the TOML)
    frames: tuple[tuple[str, str, tuple[float, float, float]], ...] = ()
    #: biped walking parameters (``[walk]``, see WALK_KEYS and wbc.biped_walking)
    walk: dict[str, float] = field(default_factory=dict)
    #: convex-MPC settings (``[mpc]``, see MPC_KEYS and wbc.mpc.planner.MPCConfig)
    mpc: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    def gain(self, key: str, default: float) -> float:
        if key not in GAIN_KEYS:
            raise ConfigError(f"unknown profile gain {key!r}{did_you_mean(key, GAIN_KEYS)}")
        return float(self.gains.get(key, default))

    @property
    def where(self) -> str:
        """The file this profile came from (for messages), or its name."""
        return str(self.path) if self.path is not None else f"profile {self.name!r}"

    def for_model(self, robot: ModelSizes) -> "RobotProfile":
        """This profile checked against a loaded model: every named frame exists, feet are distinct,
        per-joint values have one entry per actuated joint. Returns a copy whose per-joint values are
        float arrays of size ``robot.na``; raises :class:`ConfigError` naming the file and the key."""
        w = self.where
        names = set(robot.frame_names)

        def frame(key: str, name: str) -> None:
            if name not in names:
                raise ConfigError(f"{w}: {key} = {name!r}: robot {robot.name!r} has no such frame"
                                  f"{did_you_mean(name, robot.frame_names)}")

        for i, f in enumerate(self.feet):
            frame(f"[feet] frames[{i}]", f)
        if self.base_frame is not None:
            frame("base_frame", self.base_frame)
        if self.end_effector is not None:
            frame("end_effector", self.end_effector)
        if self.torso_frame is not None:
            frame("torso_frame", self.torso_frame)
        for i, f in enumerate(self.actuation.get("rotor_frames", [])):
            frame(f"[actuation] rotor_frames[{i}]", f)
        if "frame" in self.actuation:
            frame("[actuation] frame", self.actuation["frame"])

        nj = robot.nq - (7 if robot.floating_base else 0)
        nominal = self.nominal_joints
        if nominal is not None and nominal.shape != (nj,):
            raise ConfigError(f"{w}: [posture] joints has {nominal.size} values, robot {robot.name!r} has "
                              f"{nj} joint coordinates")

        def per_joint(key: str, x, positive: bool) -> np.ndarray | None:
            if x is None:
                return None
            return per_axis(x, robot.na, f"{w}: {key} (one value or one per actuated joint)", positive=positive,
                            error=ConfigError)

        return dataclasses.replace(
            self,
            torque_limit=per_joint("[limits] torque", self.torque_limit, True),
            velocity_limit=per_joint("[limits] velocity", self.velocity_limit, True),
            coulomb=per_joint("[dynamics] coulomb", self.coulomb, False),
            viscous=per_joint("[dynamics] viscous", self.viscous, False),
            armature=per_joint("[dynamics] armature", self.armature, False),
        )


# ------------------------------------------------------------------------------------ parsing
def _number_or_list(x: Any, name: str, *, positive: bool) -> float | np.ndarray:
    """A number or a non-empty list of numbers, each finite and > 0 (``positive``) or >= 0."""
    if isinstance(x, list):
        if not x:
            raise ConfigError(f"{name} must be a number or a non-empty list of numbers, got []")
        for i, v in enumerate(x):
            scalar(v, f"{name}[{i}]", positive=positive, nonnegative=not positive, error=ConfigError)
        return np.asarray(x, dtype=float)
    return scalar(x, name, positive=positive, nonnegative=not positive, error=ConfigError)


def _text(x: Any, name: str) -> str:
    """A string (possibly empty)."""
    if not isinstance(x, str):
        raise ConfigError(f"{name} must be a string, got {x!r}")
    return x


def _names(x: Any, name: str) -> tuple[str, ...]:
    """A list of distinct, non-empty strings."""
    if not isinstance(x, list):
        raise ConfigError(f"{name} must be a list of names, got {x!r}")
    for i, v in enumerate(x):
        string(v, f"{name}[{i}]")
    dup = sorted({v for v in x if x.count(v) > 1})
    if dup:
        raise ConfigError(f"{name} lists {dup} more than once; each must be distinct")
    return tuple(x)


def _points(x: Any, name: str, *, allow_single: bool) -> np.ndarray:
    """``[[x, y, z], ...]`` (or one ``[x, y, z]`` if ``allow_single``) of finite numbers, shape (n, 3)."""
    a = real(x, name, error=ConfigError)
    if allow_single and a.shape == (3,):
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] == 0:
        raise ConfigError(f"{name} must be {'[x, y, z] or ' if allow_single else ''}a list of [x, y, z], "
                          f"got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} contains NaN or inf")
    return a


def _actuation(act: dict[str, Any], w: str) -> dict[str, Any]:
    s = f"{w}: [actuation]"
    kind = act.get("type")
    if kind not in _ACTUATION_TYPES:
        raise ConfigError(f"{s} type must be one of {list(_ACTUATION_TYPES)}, got {kind!r}")
    out: dict[str, Any] = {"type": kind}
    for k in ("b", "d", "w_max"):
        if k not in act:
            raise ConfigError(f"{s} lacks {k} (a multirotor needs b, d, w_max and spin)")
        out[k] = scalar(act[k], f"{s} {k}", positive=True, error=ConfigError)
    if ("rotor_frames" in act) == ("positions" in act):
        raise ConfigError(f"{s} needs exactly one of rotor_frames = [...] or positions = [[x, y, z], ...]")
    if "rotor_frames" in act:
        out["rotor_frames"] = list(_names(act["rotor_frames"], f"{s} rotor_frames"))
        n = len(out["rotor_frames"])
        if "frame" in act:
            raise ConfigError(f"{s} frame goes with positions, not with rotor_frames")
    else:
        pos = _points(act["positions"], f"{s} positions", allow_single=False)
        out["positions"] = pos.tolist()
        n = pos.shape[0]
        if "frame" in act:
            out["frame"] = string(act["frame"], f"{s} frame")
    if "spin" not in act:
        raise ConfigError(f"{s} lacks spin (one +1 or -1 per rotor)")
    spin = act["spin"]
    if not isinstance(spin, list) or len(spin) != n or not all(
            not isinstance(v, bool) and v in (1, -1) for v in spin):
        raise ConfigError(f"{s} spin must be {n} values of +1 or -1 (one per rotor), got {spin!r}")
    out["spin"] = [int(v) for v in spin]
    if "axes" in act:
        ax = _points(act["axes"], f"{s} axes", allow_single=True)
        if ax.shape[0] not in (1, n):
            raise ConfigError(f"{s} axes must be one [x, y, z] or {n} (one per rotor), got {ax.shape[0]}")
        if np.any(np.linalg.norm(ax, axis=1) < 1e-9):
            raise ConfigError(f"{s} axes must be non-zero vectors")
        out["axes"] = act["axes"]
    return out


def _sections(data: dict[str, Any], w: str) -> dict[str, dict[str, Any]]:
    """The top level's keys checked and each known section of ``data`` (empty where absent), its keys
    checked; ``w`` the file's name for the messages."""
    check_keys(data, _TOP, f"{w}: top level")
    sec: dict[str, dict[str, Any]] = {}
    for k, allowed in _SECTIONS.items():
        if k in data:
            sec[k] = dict(check_keys(data[k], allowed, f"{w}: [{k}]"))
        else:
            sec[k] = {}
    return sec


def _opt(d: dict[str, Any], key: str, check: Callable[[Any, str], Any], w: str, label: str) -> Any:
    """``check(d[key], "<w>: <label>")`` where ``d`` has ``key``, else None."""
    return check(d[key], f"{w}: {label}") if key in d else None


@dataclass(frozen=True)
class _Source:
    """A profile's ``[source]``: an example-robot-data name or an absolute URDF path, and the package
    folders as written (relative to the profile's folder)."""

    example_robot_data: str | None
    urdf: str | None
    package_dirs: tuple[str, ...]


def _source(data: dict[str, Any], src: dict[str, Any], path: Path, w: str) -> _Source:
    """The ``[source]`` section ``src``: exactly one of example_robot_data and urdf (a relative urdf is
    resolved against the profile's folder)."""
    if "source" not in data or not ({"example_robot_data", "urdf"} & set(src)):
        raise ConfigError(f"{w}: [source] needs example_robot_data = NAME or urdf = PATH")
    if {"example_robot_data", "urdf"} <= set(src):
        raise ConfigError(f"{w}: [source] gives both example_robot_data and urdf; give one")
    erd = _opt(src, "example_robot_data", string, w, "[source] example_robot_data")
    urdf = _opt(src, "urdf", string, w, "[source] urdf")
    if urdf is not None and not Path(urdf).is_absolute():
        urdf = str((path.parent / urdf).resolve())
    pkg = _opt(src, "package_dirs", _names, w, "[source] package_dirs") or ()
    return _Source(erd, urdf, pkg)


@dataclass(frozen=True)
class _Feet:
    """A profile's ``[feet]``: the frame names, the contact sphere radius (m) and the sole rectangle
    (lxp, lxn, lyp, lyn; m) of flat feet, or None."""

    frames: tuple[str, ...]
    radius: float
    sole: tuple[float, float, float, float] | None


def _feet(feet: dict[str, Any], w: str) -> _Feet:
    """The ``[feet]`` section: frames (distinct names), radius >= 0 (default 0.02 m), sole = 4 positive
    numbers (m)."""
    frames = _opt(feet, "frames", _names, w, "[feet] frames") or ()
    radius = scalar(feet.get("radius", 0.02), f"{w}: [feet] radius", nonnegative=True, error=ConfigError)
    sole = None
    if "sole" in feet:
        raw = feet["sole"]
        name = f"{w}: [feet] sole [lxp, lxn, lyp, lyn] (m)"
        if not isinstance(raw, list) or len(raw) != 4:
            raise ConfigError(f"{name} must be 4 positive numbers, got {raw!r}")
        sole = tuple(scalar(v, f"{name}[{i}]", positive=True, error=ConfigError) for i, v in enumerate(raw))
    return _Feet(frames, radius, sole)


def _nominal(posture: dict[str, Any], w: str) -> np.ndarray | None:
    """The ``[posture] joints`` list as an array (one value per joint coordinate), or None."""
    joints = posture.get("joints")
    nominal = None
    if joints is not None:
        if not isinstance(joints, list) or not joints:
            raise ConfigError(f"{w}: [posture] joints must be a non-empty list of numbers, got {joints!r}")
        nominal = np.array([scalar(v, f"{w}: [posture] joints[{i}]", error=ConfigError)
                            for i, v in enumerate(joints)])
    return nominal


@dataclass(frozen=True)
class _Physics:
    """A profile's ``[limits]``, ``[contact]`` and ``[dynamics]``: torque (N m | N) and velocity
    (rad/s | m/s) limits, the Coulomb friction coefficient of the contacts, joint friction (coulomb
    N m, viscous N m s/rad) and armature (kg m^2); each limit or dynamics value a number, one per
    actuated joint, or None."""

    torque: float | np.ndarray | None
    velocity: float | np.ndarray | None
    friction: float
    coulomb: float | np.ndarray | None
    viscous: float | np.ndarray | None
    armature: float | np.ndarray | None


def _physics(sec: dict[str, dict[str, Any]], w: str) -> _Physics:
    """The limits (> 0), the contact friction (> 0, default 0.8) and the joint dynamics (>= 0)."""
    lim = sec["limits"]
    torque = _opt(lim, "torque", lambda x, n: _number_or_list(x, n, positive=True), w, "[limits] torque")
    velocity = _opt(lim, "velocity", lambda x, n: _number_or_list(x, n, positive=True), w, "[limits] velocity")
    friction = scalar(sec["contact"].get("friction", 0.8), f"{w}: [contact] friction", positive=True,
                      error=ConfigError)
    dyn = {k: _opt(sec["dynamics"], k, lambda x, n: _number_or_list(x, n, positive=False), w, f"[dynamics] {k}")
           for k in ("coulomb", "viscous", "armature")}
    return _Physics(torque, velocity, friction, dyn["coulomb"], dyn["viscous"], dyn["armature"])


def _gains(gains_sec: dict[str, Any], w: str) -> dict[str, float]:
    """The ``[gains]`` values, each >= 0 and finite; ``max_tilt_deg`` below 90."""
    gains = {k: scalar(v, f"{w}: [gains] {k}", nonnegative=True, error=ConfigError)
             for k, v in gains_sec.items()}
    if gains.get("max_tilt_deg", 0.0) >= 90.0:
        raise ConfigError(f"{w}: [gains] max_tilt_deg must be below 90, got {gains['max_tilt_deg']}")
    return gains


def _extra_frames(data: dict[str, Any], w: str) -> list[tuple[str, str, tuple[float, float, float]]]:
    """``[frames.NAME] parent = FRAME, xyz = [x, y, z]`` (m): operational frames added at load, as
    (name, parent, xyz)."""
    extra = []
    ftab = data.get("frames", {})
    if not isinstance(ftab, dict):
        raise ConfigError(f"{w}: [frames] must be a table of [frames.NAME] tables")
    for fname, spec in ftab.items():
        if not isinstance(spec, dict):
            raise ConfigError(f"{w}: [frames.{fname}] must be a table with parent = FRAME and xyz = [x, y, z]")
        check_keys(spec, {"parent", "xyz"}, f"{w}: [frames.{fname}]")
        if set(spec) != {"parent", "xyz"}:
            raise ConfigError(f"{w}: [frames.{fname}] needs parent = FRAME and xyz = [x, y, z]")
        xyz = spec["xyz"]
        if not isinstance(xyz, list) or len(xyz) != 3:
            raise ConfigError(f"{w}: [frames.{fname}] xyz must be 3 finite numbers (m), got {xyz!r}")
        xyz = tuple(scalar(v, f"{w}: [frames.{fname}] xyz[{i}]", error=ConfigError) for i, v in enumerate(xyz))
        extra.append((str(fname), string(spec["parent"], f"{w}: [frames.{fname}] parent"), xyz))
    return extra


def _parse(data: dict[str, Any], path: Path) -> RobotProfile:
    """A :class:`RobotProfile` from the parsed TOML ``data`` of ``path``; every key is checked."""
    w = str(path)
    sec = _sections(data, w)
    src = _source(data, sec["source"], path, w)
    feet = _feet(sec["feet"], w)
    nominal = _nominal(sec["posture"], w)
    phys = _physics(sec, w)
    gains = _gains(sec["gains"], w)
    actuation = _actuation(sec["actuation"], w) if "actuation" in data else {}
    walk = {k: scalar(v, f"{w}: [walk] {k}", positive=True, error=ConfigError) for k, v in sec["walk"].items()}
    extra = _extra_frames(data, w)
    return RobotProfile(
        name=string(data["name"], f"{w}: name") if "name" in data else path.stem,
        description=_opt(data, "description", _text, w, "description") or "",
        example_robot_data=src.example_robot_data,
        urdf=src.urdf,
        package_dirs=tuple(str((path.parent / p).resolve()) for p in src.package_dirs),
        floating_base=_opt(data, "floating_base", boolean, w, "floating_base"),
        base_frame=_opt(data, "base_frame", string, w, "base_frame"),
        end_effector=_opt(data, "end_effector", string, w, "end_effector"),
        torso_frame=_opt(data, "torso_frame", string, w, "torso_frame"),
        feet=feet.frames,
        foot_radius=feet.radius,
        sole=feet.sole,
        nominal_joints=nominal,
        torque_limit=phys.torque,
        velocity_limit=phys.velocity,
        friction=phys.friction,
        coulomb=phys.coulomb,
        viscous=phys.viscous,
        armature=phys.armature,
        gains=gains,
        actuation=actuation,
        frames=tuple(extra),
        walk=walk,
        mpc=dict(sec["mpc"]),
        path=path,
    )


#: the folder, relative to the working directory, where a user's own profiles are found by name
#: (``robots/my_robot.toml`` -> ``load_robot("my_robot")``), after the shipped ones
LOCAL_DIR = "robots"


def _local_profile(name: str | Path) -> Path | None:
    """``./robots/<name>.toml`` (the working directory's), if ``name`` is a plain name and it exists."""
    n = str(name)
    if not n or Path(n).suffix == ".toml" or "/" in n or "\\" in n:
        return None
    p = Path.cwd() / LOCAL_DIR / f"{n}.toml"
    return p if p.is_file() else None


def load_profile(name_or_path: str | Path) -> RobotProfile:
    """Load a profile.

    Args:
        name_or_path: a shipped profile's name (``"solo12"``), the name of a user's profile in
            ``robots/`` under the working directory (``"my_robot"`` for ``robots/my_robot.toml``;
            a shipped name wins), or the path of a TOML file.

    Returns:
        The profile as the file says it (see :meth:`RobotProfile.for_model` for the checked copy).

    Raises:
        ConfigError: no such profile (naming the known ones) or a bad key or value in the file.
    """
    path = find_data_file(name_or_path, "robots") or _local_profile(name_or_path)
    if path is None:
        hint = f"; {name_or_path} does not exist" if Path(name_or_path).suffix == ".toml" else ""
        raise ConfigError(f"unknown robot profile {str(name_or_path)!r}{hint}"
                          f"{did_you_mean(str(name_or_path), list_profiles())}; known: {list_profiles()} "
                          f"(and the .toml files in ./{LOCAL_DIR}/)")
    return _parse(read_toml(path), path)


def list_profiles() -> list[str]:
    """The profiles :func:`wbc.load_robot` finds by name.

    Returns:
        The names of the shipped profiles and of the user's in ``./robots/`` (under the working
        directory), sorted. Nothing is raised: an unreadable file shows up when it is loaded."""
    local = Path.cwd() / LOCAL_DIR
    mine = [p.stem for p in local.glob("*.toml")] if local.is_dir() else []
    return sorted({p.stem for p in list_data_files("robots")} | set(mine))


def find_profile(name: str) -> RobotProfile | None:
    """The profile named ``name`` (shipped, or ``robots/<name>.toml`` under the working directory),
    if any."""
    if name in list_profiles():
        return load_profile(name)
    return None
