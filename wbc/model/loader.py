"""Loading robots from every model a user has.

:func:`load_robot` accepts

* a profile name from ``robots/`` ("solo12", "go2", "ur5", ...; also a user's ``robots/NAME.toml``
  under the working directory) or a profile file path (``.toml``): the profile names the model source;
* any example-robot-data name (``example_robot_data.ROBOTS``: "talos", "tiago", "xarm7", ...);
* a URDF path (``.urdf``), meshes found under ``package_dirs`` (default: the file's folder and its
  parent);
* an MJCF path (``.xml`` / ``.mjcf``), parsed by ``pinocchio.buildModelFromMJCF`` and checked
  against MuJoCo's compilation of the same file (:mod:`wbc.model.mjcf`: the pose of a jointless
  root body is restored, the actuators' ``ctrlrange`` / ``forcerange`` become torque limits); the
  base floats where the file gives the root body a ``<freejoint/>``. The :class:`~wbc.plants.MujocoPlant` of
  such a robot is compiled from that same file (``robot.mjcf``);
* a ``pinocchio.Model`` (with optional visual / collision ``GeometryModel``); the base floats where
  its first joint is a free flyer.

A robot without a profile gets :func:`default_profile`: limits from the model (a URDF's placeholders,
an effort or velocity limit of 0 or a position range ``lower = upper``, read as no limit), the model's reference
posture (example-robot-data's SRDF posture, the MJCF ``qpos0``, else the neutral configuration, each
joint clipped into its limits), no feet. Inverse kinematics and inverse dynamics work on it;
locomotion needs feet and :func:`require_feet` says how to write a profile.

``locked_joints=[...]`` keeps those joints fixed at the posture and controls the others
(``pinocchio.buildReducedModel``): the model, its geometry and the profile's per-joint values are
reduced together.

Profiles may give joint friction and rotor inertia (``[dynamics] coulomb, viscous, armature``); the
armature goes into ``model.armature`` here, so ``RobotModel.M`` includes the reflected rotor inertia
(Pinocchio's CRBA adds it to the diagonal), and the MuJoCo plant applies all three.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, ModelError
from ..profiles import RobotProfile, find_profile, list_profiles, load_profile
from .friction import profile_armature
from .mjcf import reconcile_mjcf
from .robot import RobotModel

#: file suffixes read as URDF and as MJCF
URDF_SUFFIXES = (".urdf",)
MJCF_SUFFIXES = (".xml", ".mjcf")

#: ``description`` of the profile a robot without one gets (:func:`default_profile`)
DEFAULT_PROFILE_DESCRIPTION = "default profile: limits from the model, reference posture, no feet"

_FREE_FLYER = "JointModelFreeFlyer"
log = logging.getLogger("wbc.model")


# ---------------------------------------------------------------------------- example-robot-data
def example_robot_data_names() -> list[str]:
    """Every robot name example-robot-data ships (``example_robot_data.ROBOTS``), sorted."""
    import example_robot_data as erd

    return sorted(erd.ROBOTS)


def _load_erd(name: str):
    import example_robot_data as erd

    if name not in erd.ROBOTS:
        raise ModelError(f"unknown example-robot-data robot {name!r}; known: {sorted(erd.ROBOTS)}")
    loader = erd.ROBOTS[name]
    if loader.sdf_filename and not pin.WITH_SDFORMAT:
        raise ModelError(
            f"example-robot-data ships {name!r} as an SDF file ({loader.path}/{loader.sdf_subpath}/"
            f"{loader.sdf_filename}), and this Pinocchio build has no SDF parser (pinocchio.WITH_SDFORMAT "
            "is False; the pip wheel is built without SDFormat). Use a Pinocchio built with SDFormat "
            "(e.g. conda-forge's), or convert the model to URDF or MJCF and load that file"
        )
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            return erd.load(name)
    except Exception as exc:  # missing meshes / files inside the data package
        raise ModelError(f"example-robot-data could not load {name!r}: {exc}") from exc


# ---------------------------------------------------------------------------- files
def _load_urdf(path: str, package_dirs, floating_base: bool):
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"URDF file not found: {path}")
    dirs = [str(d) for d in (package_dirs or [])] or [str(p.parent), str(p.parent.parent)]
    for d in dirs:
        if not Path(d).is_dir():
            raise ModelError(f"package directory not found: {d}")
    try:
        if floating_base:
            model = pin.buildModelFromUrdf(str(p), pin.JointModelFreeFlyer())
        else:
            model = pin.buildModelFromUrdf(str(p))
    except Exception as exc:
        raise ModelError(f"could not parse URDF {path}: {exc}") from exc
    try:
        visual = pin.buildGeomFromUrdf(model, str(p), pin.GeometryType.VISUAL, package_dirs=dirs)
        collision = pin.buildGeomFromUrdf(model, str(p), pin.GeometryType.COLLISION, package_dirs=dirs)
    except Exception as exc:
        raise ModelError(f"URDF {path}: meshes not found under package dirs {dirs}: {exc}") from exc
    return model, visual, collision


def _load_mjcf(path: str):
    """Model, visual and collision geometry, and the ``qpos0`` posture of an MJCF file, reconciled with
    MuJoCo's compilation of it (:func:`wbc.model.mjcf.reconcile_mjcf`: the root body's pose that
    Pinocchio 4.1 drops, the actuators' torque limits; a ModelError where they cannot agree)."""
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"MJCF file not found: {path}")
    try:
        model = pin.buildModelFromMJCF(str(p))
    except Exception as exc:
        raise ModelError(f"could not parse MJCF {path}: {exc}") from exc
    try:
        visual = pin.buildGeomFromMJCF(model, str(p), pin.GeometryType.VISUAL)
        collision = pin.buildGeomFromMJCF(model, str(p), pin.GeometryType.COLLISION)
    except Exception as exc:
        raise ModelError(f"MJCF {path}: could not build its geometry (meshes?): {exc}") from exc
    reconcile_mjcf(model, [visual, collision], p)
    q0 = model.referenceConfigurations["qpos0"].copy() if "qpos0" in model.referenceConfigurations else None
    return model, visual, collision, q0


def _has_free_flyer(model: pin.Model) -> bool:
    return model.njoints > 1 and model.joints[1].shortname() == _FREE_FLYER


# ---------------------------------------------------------------------------- profiles
def default_profile(name: str, floating_base: bool) -> RobotProfile:
    """The profile of a robot that has none: no feet, no end effector, limits and posture from the
    model (the :class:`RobotProfile` defaults), ``floating_base`` as loaded."""
    return RobotProfile(name=name, description=DEFAULT_PROFILE_DESCRIPTION, floating_base=floating_base)


def require_feet(robot: RobotModel, count: int, what: str) -> RobotProfile:
    """The robot's profile if it has ``count`` feet and a floating base; otherwise a :class:`ConfigError`
    that names the robot and says how to write a profile (``what`` names the controller)."""
    prof = robot.profile
    n = len(prof.feet) if prof is not None else 0
    if prof is not None and n == count and robot.floating_base:
        return prof
    has = f"{n} feet" + ("" if robot.floating_base else " and a fixed base")
    origin = "the default profile (no robots/*.toml names it)" if prof is None or prof.path is None \
        else f"profile {prof.path}"
    erd = prof.example_robot_data if prof is not None and prof.example_robot_data else robot.name
    source = f"example_robot_data = \"{erd}\"" if erd in example_robot_data_names() else "urdf = \"path/to/robot.urdf\""
    raise ConfigError(
        f"{what} needs a floating-base robot with {count} feet; robot {robot.name!r} has {has} in {origin}. "
        f"Write a profile, e.g. robots/my_robot.toml with name = \"my_robot\", floating_base = true, "
        f"base_frame = \"...\", [source] {source}, "
        f"[feet] frames = [{count} foot frame names] and radius = ..., [posture] joints = [...] "
        f"(see wbc.load_profile(\"solo12\").path), and load it by name from the folder above robots/: "
        f"load_robot(\"my_robot\"), or by path: load_robot(\"path/to/my_robot.toml\")"
    )


# ---------------------------------------------------------------------------- locking joints
def _joint_ids(model: pin.Model, names) -> list[int]:
    import difflib

    if isinstance(names, str):
        raise ModelError(f"locked_joints must be a list of joint names, got the string {names!r}")
    known = [model.names[j] for j in range(1, model.njoints)]
    ids = []
    for n in names:
        if not isinstance(n, str) or n not in known:
            close = difflib.get_close_matches(str(n), known, n=3)
            hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise ModelError(f"locked_joints: model {model.name!r} has no joint {n!r}{hint} (joints: {known})")
        ids.append(model.getJointId(n))
    if len(set(ids)) != len(ids):
        raise ModelError(f"locked_joints lists a joint more than once: {list(names)}")
    return sorted(ids)


def _lock(model, visual, collision, q_ref, names, floating_base: bool):
    """``pin.buildReducedModel`` with the joints ``names`` fixed at ``q_ref``.

    Returns the reduced model and geometry, the reduced ``q_ref``, and the mask of the kept actuated
    joint velocities (size na).
    """
    ids = _joint_ids(model, names)
    if floating_base and 1 in ids:
        raise ModelError("locked_joints: the floating base cannot be locked (load with floating_base=False)")
    v_keep = np.ones(model.nv, dtype=bool)
    q_keep = np.ones(model.nq, dtype=bool)
    for j in ids:
        jm = model.joints[j]
        v_keep[jm.idx_v:jm.idx_v + jm.nv] = False
        q_keep[jm.idx_q:jm.idx_q + jm.nq] = False
    geoms = [g for g in (visual, collision) if g is not None]
    if geoms:
        red, red_geoms = pin.buildReducedModel(model, geoms, ids, q_ref)
    else:
        red, red_geoms = pin.buildReducedModel(model, ids, q_ref), []
    it = iter(red_geoms)
    vis = next(it) if visual is not None else None
    col = next(it) if collision is not None else None
    return red, vis, col, q_ref[q_keep], v_keep[6 if floating_base else 0:]


def _reduce_profile(prof: RobotProfile, v_keep: np.ndarray) -> RobotProfile:
    """The profile's per-joint arrays restricted to the kept joints (scalars stay); the posture is
    carried by the reduced ``q0`` instead (``nominal_joints`` None)."""
    names = {f.name for f in dataclasses.fields(prof)}
    changes: dict = {"nominal_joints": None}
    for key in ("torque_limit", "velocity_limit", "coulomb", "viscous", "armature"):
        if key not in names:  # the [dynamics] fields of newer profiles
            continue
        x = getattr(prof, key)
        if x is not None and np.ndim(x) == 1:
            a = np.asarray(x, dtype=float)
            if a.shape != v_keep.shape:
                raise ConfigError(f"profile {prof.name!r}: {key} has {a.size} values, the robot has "
                                  f"{v_keep.size} actuated joints")
            changes[key] = a[v_keep]
    return dataclasses.replace(prof, **changes)


def _unset_placeholder_limits(model: pin.Model) -> None:
    """A URDF's placeholder limits become no limit in ``model``: an effort or velocity limit of 0 (no
    joint has zero torque or speed) becomes inf, and a one-coordinate joint whose position range is
    empty or a point (``lower = upper = 0``: a joint that could not move) gets the range (-inf, inf)."""
    effort, velocity = np.array(model.effortLimit), np.array(model.velocityLimit)
    effort[~(effort > 0)] = np.inf
    velocity[~(velocity > 0)] = np.inf
    model.effortLimit, model.velocityLimit = effort, velocity
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 1 and jm.nv == 1 and not lo[jm.idx_q] < hi[jm.idx_q]:
            lo[jm.idx_q], hi[jm.idx_q] = -np.inf, np.inf
    model.lowerPositionLimit, model.upperPositionLimit = lo, hi


def _clip_posture(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """``q`` with every one-coordinate joint clipped into its finite position limits."""
    q = q.copy()
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 1 and jm.nv == 1:
            lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
            if np.isfinite(lo) and np.isfinite(hi) and lo <= hi:
                q[jm.idx_q] = min(max(q[jm.idx_q], lo), hi)
    return q


# ---------------------------------------------------------------------------- the entry point
@dataclasses.dataclass
class _Loaded:
    """What a model source gives :func:`load_robot` before the profile is applied."""

    model: pin.Model
    visual: pin.GeometryModel | None
    collision: pin.GeometryModel | None
    floating_base: bool
    name: str
    profile: RobotProfile | None
    q0: np.ndarray | None = None  #: the source's reference posture (None: none given)
    mjcf: Path | None = None  #: the MJCF file the plant is compiled from


def load_robot(
    source: str | Path | pin.Model,
    *,
    floating_base: bool | None = None,
    package_dirs: list[str] | None = None,
    profile: RobotProfile | str | None = None,
    locked_joints: list[str] | None = None,
    visual_model: pin.GeometryModel | None = None,
    collision_model: pin.GeometryModel | None = None,
    name: str | None = None,
) -> RobotModel:
    """Load a robot from a profile name, an example-robot-data name, a URDF or MJCF path or a
    ``pinocchio.Model`` (see the module docstring).

    Args:
        source: a profile name (``wbc.list_profiles()``), an example-robot-data name, a profile
            TOML, a URDF / MJCF path, or a ``pinocchio.Model``.
        floating_base: a free-flyer root on or off where the source allows it (a URDF, an
            example-robot-data robot whose loader floats); None: the profile's or the model's.
        package_dirs: where a URDF's ``package://`` meshes are looked up.
        profile: a profile to attach (name, TOML path or :class:`RobotProfile`).
        locked_joints: joints fixed at the posture (removed from the model).
        visual_model: the visual geometry of a ``pinocchio.Model`` source.
        collision_model: its collision geometry.
        name: the robot's name for a ``pinocchio.Model`` or a file (default: the model's name or the
            file's stem).

    Returns:
        The :class:`RobotModel` (its profile attached, the default one where none is known).

    Raises:
        ModelError: naming the problem (an unknown name, an unparsable file, an SDF without an SDF
            parser, an unknown locked joint, geometry given with a non-``pinocchio.Model`` source).
    """
    prof = load_profile(profile) if isinstance(profile, (str, Path)) else profile
    if isinstance(source, pin.Model):
        ld = _from_pinocchio_model(source, floating_base, prof, visual_model, collision_model, name)
    else:
        if visual_model is not None or collision_model is not None:
            raise ModelError("visual_model / collision_model go with a pinocchio.Model source only")
        key = str(source)
        suffix = Path(key).suffix.lower()
        if suffix == ".toml":  # a profile file: its [source] names the model
            if prof is not None:
                raise ModelError(f"load_robot({key!r}) is a profile file: give profile= only with a model source")
            prof = load_profile(key)
            key, suffix = prof.name, ""
        is_file = suffix in URDF_SUFFIXES + MJCF_SUFFIXES + (".sdf",) or "/" in key or Path(key).is_file()
        if is_file:
            ld = _from_file(key, suffix, floating_base, package_dirs, prof, name)
        else:
            ld = _from_name(key, floating_base, package_dirs, prof, name)
    if ld.profile is None:
        ld.profile = default_profile(ld.name, ld.floating_base)
        log.info("robot %r has no profile: %s (load_robot(..., profile=...) gives one)", ld.name,
                 DEFAULT_PROFILE_DESCRIPTION)
        _unset_placeholder_limits(ld.model)
        ld.q0 = _clip_posture(ld.model, ld.q0 if ld.q0 is not None else pin.neutral(ld.model))
    if locked_joints:
        _lock_joints(ld, locked_joints)
    prof = ld.profile
    if prof is not None and prof.frames:
        _add_profile_frames(ld.model, prof)
    robot = RobotModel(
        ld.model, name=ld.name, floating_base=ld.floating_base, visual_model=ld.visual,
        collision_model=ld.collision, profile=prof, q0=ld.q0, mjcf=ld.mjcf,
    )
    armature = profile_armature(robot.profile, robot.na)
    if armature is not None:
        robot.model.armature[robot.nb:] = armature
    return robot


def _from_pinocchio_model(source: pin.Model, floating_base, prof, visual_model, collision_model,
                          name) -> _Loaded:
    """A copy of a ``pinocchio.Model`` source and the geometry given with it; the base floats
    where its first joint is a free flyer (a ModelError if ``floating_base`` says otherwise)."""
    if source.njoints < 2:
        raise ModelError("load_robot: the pinocchio.Model has no joints")
    model = pin.Model(source)
    fb = _has_free_flyer(model)
    if floating_base is not None and bool(floating_base) != fb:
        raise ModelError(f"load_robot: floating_base={floating_base} but the model's first joint is "
                         f"{model.joints[1].shortname()}; build the model with the root joint you want")
    rname = name or (prof.name if prof else (model.name or "robot"))
    return _Loaded(model, visual_model, collision_model, fb, rname, prof)


def _from_file(key: str, suffix: str, floating_base, package_dirs, prof, name) -> _Loaded:
    """A URDF (free flyer as ``floating_base`` or the profile says) or MJCF file (the base floats
    where its root body has a ``<freejoint/>``); a ModelError for SDF and unknown file types."""
    rname = name or (prof.name if prof else Path(key).stem)
    if suffix in URDF_SUFFIXES:
        fb = bool(floating_base) if floating_base is not None else bool(prof and prof.floating_base)
        model, visual, collision = _load_urdf(key, package_dirs, fb)
        return _Loaded(model, visual, collision, fb, rname, prof)
    if suffix in MJCF_SUFFIXES:
        model, visual, collision, q0 = _load_mjcf(key)
        fb = _has_free_flyer(model)
        if floating_base is not None and bool(floating_base) != fb:
            raise ModelError(
                f"MJCF {key}: floating_base={floating_base}, but the file's root body "
                f"{'has' if fb else 'has no'} <freejoint/>; edit the file (the MuJoCo plant is "
                "built from it too)")
        return _Loaded(model, visual, collision, fb, rname, prof, q0, Path(key).resolve())
    if suffix == ".sdf":
        raise ModelError(f"{key}: SDF files are not loaded by wbc (pinocchio.WITH_SDFORMAT is "
                         f"{pin.WITH_SDFORMAT}); convert it to URDF or MJCF")
    raise ModelError(f"{key}: unknown model file type {suffix!r}; load_robot reads "
                     f"{', '.join(URDF_SUFFIXES + MJCF_SUFFIXES)} files")


def _from_name(key: str, floating_base, package_dirs, prof, name) -> _Loaded:
    """A profile name (its ``[source]``: a URDF or an example-robot-data robot) or an
    example-robot-data name; a fixed base forced on a floating robot locks its free flyer."""
    if prof is None:
        prof = find_profile(key)
    rname = name or (prof.name if prof else key)
    if prof is not None and prof.urdf:
        fb = floating_base if floating_base is not None else bool(prof.floating_base)
        model, visual, collision = _load_urdf(prof.urdf, package_dirs or list(prof.package_dirs), fb)
        return _Loaded(model, visual, collision, fb, rname, prof)
    erd_name = prof.example_robot_data if prof and prof.example_robot_data else key
    if prof is None and erd_name not in example_robot_data_names():
        raise ModelError(
            f"unknown robot {key!r}: not a profile ({list_profiles()}), not an example-robot-data "
            f"robot ({example_robot_data_names()}), and not a model file "
            f"({', '.join(URDF_SUFFIXES + MJCF_SUFFIXES)})")
    w = _load_erd(erd_name)
    model, visual, collision = w.model, w.visual_model, w.collision_model
    q0 = np.asarray(w.q0, dtype=float).copy()
    loaded_fb = _has_free_flyer(model)
    fb = loaded_fb if floating_base is None else bool(floating_base)
    if fb and not loaded_fb:
        raise ModelError(
            "forcing a floating base on a fixed-base example-robot-data robot needs its URDF: "
            f"load it with load_robot({w.urdf!r}, floating_base=True)")
    if loaded_fb and not fb:
        model, visual, collision, q0 = _lock_base(model, visual, collision, q0)
    return _Loaded(model, visual, collision, fb, rname, prof, q0)


def _lock_joints(ld: _Loaded, locked_joints) -> None:
    """Fix ``locked_joints`` at the posture (the profile's ``posture.joints``, else the source's
    or the neutral one): the model, its geometry, ``q0`` and the profile's per-joint values are
    reduced together; the plant is then built from the reduced model (``mjcf`` None)."""
    fb, model, prof = ld.floating_base, ld.model, ld.profile
    q_ref = pin.neutral(model) if ld.q0 is None else np.asarray(ld.q0, dtype=float).copy()
    if prof.nominal_joints is not None:
        nj = np.asarray(prof.nominal_joints, dtype=float)
        if nj.shape != (model.nq - (7 if fb else 0),):
            raise ConfigError(f"profile {prof.name!r}: posture.joints has {nj.size} values, robot has "
                              f"{model.nq - (7 if fb else 0)} joint coordinates")
        q_ref[(7 if fb else 0):] = nj
    ld.model, ld.visual, ld.collision, ld.q0, v_keep = _lock(model, ld.visual, ld.collision, q_ref,
                                                             locked_joints, fb)
    ld.profile = _reduce_profile(prof, v_keep)
    ld.mjcf = None  # the file still has the locked joints: the plant is built from the reduced model


def _lock_base(model, visual, collision, q0):
    """Remove the free-flyer: the base is fixed at the origin (identity placement)."""
    qref = pin.neutral(model) if q0 is None else np.asarray(q0).copy()
    qref[:7] = [0, 0, 0, 0, 0, 0, 1]
    geoms = [visual, collision]
    red, red_geoms = pin.buildReducedModel(model, geoms, [1], qref)
    q0r = qref[7:]
    return red, red_geoms[0], red_geoms[1], q0r


def _add_profile_frames(model: pin.Model, prof: RobotProfile) -> None:
    """Add the profile's ``[frames]`` (operational frames fixed in a parent frame) to ``model``."""
    for name, parent, xyz in prof.frames:
        if model.existFrame(name):
            raise ModelError(f"profile {prof.name!r}: [frames.{name}]: the model already has a frame {name!r}")
        if not model.existFrame(parent):
            raise ModelError(f"profile {prof.name!r}: [frames.{name}]: no parent frame {parent!r} in the model")
        pf = model.frames[model.getFrameId(parent)]
        placement = pf.placement * pin.SE3(np.eye(3), np.asarray(xyz, dtype=float))
        model.addFrame(pin.Frame(name, pf.parentJoint, model.getFrameId(parent), placement,
                                 pin.FrameType.OP_FRAME))
