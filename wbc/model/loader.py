"""Loading robots: by example-robot-data name, by profile name, or from a URDF path."""

from __future__ import annotations

import io
import contextlib
from pathlib import Path

import pinocchio as pin

from ..errors import ModelError
from ..profiles import RobotProfile, find_profile, load_profile
from .robot import RobotModel


def _load_erd(name: str):
    try:
        import example_robot_data as erd
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise ModelError("example_robot_data is missing: pip install example-robot-data-loaders") from exc
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            return erd.load(name)
    except ValueError as exc:
        raise ModelError(f"unknown example-robot-data robot {name!r}: {exc}") from None
    except Exception as exc:  # missing meshes / files inside the data package
        raise ModelError(f"example-robot-data could not load {name!r}: {exc}") from exc


def _load_urdf(path: str, package_dirs, floating_base: bool):
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"URDF file not found: {path}")
    dirs = [str(d) for d in (package_dirs or [])] or [str(p.parent), str(p.parent.parent)]
    for d in dirs:
        if not Path(d).is_dir():
            raise ModelError(f"package directory not found: {d}")
    root = pin.JointModelFreeFlyer() if floating_base else None
    try:
        if root is None:
            model = pin.buildModelFromUrdf(str(p))
        else:
            model = pin.buildModelFromUrdf(str(p), root)
    except Exception as exc:
        raise ModelError(f"could not parse URDF {path}: {exc}") from exc
    try:
        visual = pin.buildGeomFromUrdf(model, str(p), pin.GeometryType.VISUAL, package_dirs=dirs)
        collision = pin.buildGeomFromUrdf(model, str(p), pin.GeometryType.COLLISION, package_dirs=dirs)
    except Exception as exc:
        raise ModelError(f"URDF {path}: meshes not found under package dirs {dirs}: {exc}") from exc
    return model, visual, collision


def load_robot(
    name_or_urdf: str | Path,
    *,
    floating_base: bool | None = None,
    package_dirs: list[str] | None = None,
    profile: RobotProfile | str | None = None,
) -> RobotModel:
    """Load a robot.

    ``name_or_urdf`` is a profile name from ``robots/`` ("solo12", "go2", "ur5", ...), any
    example-robot-data name ("talos", "a1", "hector", ...) or a path to a URDF file.
    ``floating_base`` forces a free-flyer root on or off; by default it is taken from the profile
    or from the loader. ``profile`` attaches a profile (name or object) to a URDF robot.
    """
    key = str(name_or_urdf)
    prof: RobotProfile | None
    if isinstance(profile, str):
        prof = load_profile(profile)
    else:
        prof = profile
    is_path = key.endswith(".urdf") or Path(key).suffix == ".urdf" or "/" in key
    if prof is None and not is_path:
        prof = find_profile(key)

    q0 = None
    if is_path:
        fb = bool(floating_base) if floating_base is not None else bool(prof and prof.floating_base)
        model, visual, collision = _load_urdf(key, package_dirs, fb)
        name = prof.name if prof else Path(key).stem
    elif prof is not None and prof.urdf:
        fb = floating_base if floating_base is not None else bool(prof.floating_base)
        model, visual, collision = _load_urdf(prof.urdf, package_dirs or list(prof.package_dirs), fb)
        name = prof.name
    else:
        erd_name = prof.example_robot_data if prof and prof.example_robot_data else key
        w = _load_erd(erd_name)
        model, visual, collision = w.model, w.visual_model, w.collision_model
        q0 = getattr(w, "q0", None)
        loaded_fb = model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"
        fb = loaded_fb if floating_base is None else floating_base
        if fb and not loaded_fb:
            model, visual, collision = _add_free_flyer(w)
            q0 = None
        elif loaded_fb and not fb:
            model, visual, collision, q0 = _lock_base(model, visual, collision, q0)
        name = prof.name if prof else erd_name
    if prof is not None and prof.frames:
        _add_profile_frames(model, prof)
    return RobotModel(
        model, name=name, floating_base=fb, visual_model=visual, collision_model=collision,
        profile=prof, q0=q0,
    )


def _add_profile_frames(model: pin.Model, prof: RobotProfile) -> None:
    """Add the profile's ``[frames]`` (operational frames fixed in a parent frame) to ``model``."""
    import numpy as np

    for name, parent, xyz in prof.frames:
        if model.existFrame(name):
            raise ModelError(f"profile {prof.name!r}: [frames.{name}]: the model already has a frame {name!r}")
        if not model.existFrame(parent):
            raise ModelError(f"profile {prof.name!r}: [frames.{name}]: no parent frame {parent!r} in the model")
        pf = model.frames[model.getFrameId(parent)]
        placement = pf.placement * pin.SE3(np.eye(3), np.asarray(xyz, dtype=float))
        model.addFrame(pin.Frame(name, pf.parentJoint, model.getFrameId(parent), placement,
                                 pin.FrameType.OP_FRAME))


def _add_free_flyer(w):
    """Rebuild an example-robot-data fixed-base model with a free-flyer root."""
    urdf = getattr(w, "urdf", None)
    raise ModelError(
        "forcing a floating base on a fixed-base example-robot-data robot needs its URDF: "
        "load it with load_robot(path_to_urdf, floating_base=True)"
        + (f" (path {urdf})" if urdf else "")
    )


def _lock_base(model, visual, collision, q0):
    """Remove the free-flyer: the base is fixed at the origin (identity placement)."""
    import numpy as np

    qref = pin.neutral(model) if q0 is None else np.asarray(q0).copy()
    qref[:7] = [0, 0, 0, 0, 0, 0, 1]
    geoms = [visual, collision]
    red, red_geoms = pin.buildReducedModel(model, geoms, [1], qref)
    q0r = qref[7:]
    return red, red_geoms[0], red_geoms[1], q0r
