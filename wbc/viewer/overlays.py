"""Overlays of a meshcat playback: force arrows at model frames and point series (a predicted path).

An :class:`Overlay` holds, per sample of the played trajectory (one every ``dt`` like its
configurations):

* :class:`ArrowSeries`: a vector ``f`` [N] drawn at a model frame's origin ``o`` as a cylinder from
  ``o`` to ``o + s f`` (``s`` = :attr:`Overlay.force_scale`, m/N); a vector shorter than 1e-6 m
  is hidden (scaled to nothing);
* :class:`PointSeries`: ``P`` points [m, world] drawn as spheres (an MPC's predicted CoM at its
  steps).

The geometry is set once (:func:`add_overlay`); each animation frame moves it
(:func:`overlay_transforms`: node name -> 4x4). A cylinder of meshcat lies along its own y axis,
centred, of height 1 here: the transform is ``T = [R(e_y -> f / |f|) diag(1, |s f|, 1), o + s f / 2]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import InputError

#: meshcat node under which the overlays live (``/meshcat/<OVERLAY_NODE>``)
OVERLAY_NODE = "overlay"
_HIDDEN = np.diag([1e-9, 1e-9, 1e-9, 1.0])


@dataclass
class ArrowSeries:
    """A vector per sample (``vectors`` T x 3, world, N) drawn at model frame ``frame``."""

    name: str
    frame: str
    vectors: np.ndarray
    color: int = 0xD62728
    radius: float = 0.008


@dataclass
class PointSeries:
    """``points`` (T x P x 3, world, m) drawn as spheres of ``radius`` m."""

    name: str
    points: np.ndarray
    color: int = 0x1F77B4
    radius: float = 0.012


@dataclass
class Overlay:
    """What a playback draws over the robot (module docstring); ``force_scale`` m of arrow per N."""

    arrows: list = field(default_factory=list)
    points: list = field(default_factory=list)
    force_scale: float = 1e-3

    def check(self, n: int, model) -> None:
        """Every series has ``n`` samples and names a frame of ``model`` (InputError otherwise)."""
        if not (np.isfinite(self.force_scale) and self.force_scale > 0):
            raise InputError(f"overlay force_scale must be > 0 m/N, got {self.force_scale}")
        for a in self.arrows:
            if np.shape(a.vectors) != (n, 3):
                raise InputError(f"overlay arrow {a.name!r}: expected vectors of shape {(n, 3)}, "
                                 f"got {np.shape(a.vectors)}")
            if not model.existFrame(a.frame):
                raise InputError(f"overlay arrow {a.name!r}: unknown frame {a.frame!r}")
        for p in self.points:
            if np.ndim(p.points) != 3 or np.shape(p.points)[0] != n or np.shape(p.points)[2] != 3:
                raise InputError(f"overlay points {p.name!r}: expected shape ({n}, P, 3), got {np.shape(p.points)}")


def add_overlay(vis, overlay: Overlay | None, n: int, model) -> None:
    """Check ``overlay`` against ``n`` samples of ``model`` (:meth:`Overlay.check`) and set its
    geometry under ``/meshcat/overlay`` (hidden until the first frame); None: nothing."""
    import meshcat.geometry as mg

    if overlay is None:
        return
    overlay.check(n, model)

    for a in overlay.arrows:
        node = vis[f"{OVERLAY_NODE}/{a.name}"]
        node.set_object(mg.Cylinder(1.0, a.radius), mg.MeshLambertMaterial(color=a.color, opacity=0.9))
        node.set_transform(_HIDDEN)
    for p in overlay.points:
        for j in range(np.shape(p.points)[1]):
            node = vis[f"{OVERLAY_NODE}/{p.name}/{j}"]
            node.set_object(mg.Sphere(p.radius), mg.MeshLambertMaterial(color=p.color, opacity=0.8))
            node.set_transform(_HIDDEN)


def arrow_transform(origin: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """The 4x4 of the unit cylinder (along y, centred) drawn from ``origin`` to ``origin + vector``."""
    n = float(np.linalg.norm(vector))
    if n < 1e-6:
        return _HIDDEN.copy()
    u = np.asarray(vector, dtype=float) / n
    R = pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), u).toRotationMatrix()
    T = np.eye(4)
    T[:3, :3] = R @ np.diag([1.0, n, 1.0])
    T[:3, 3] = origin + 0.5 * n * u
    return T


def overlay_transforms(overlay: Overlay, model, data, q: np.ndarray, i: int) -> dict[str, np.ndarray]:
    """Node name -> 4x4 of every overlay object at sample ``i`` (configuration ``q``)."""
    out = {}
    if overlay.arrows:
        pin.framesForwardKinematics(model, data, q)
    for a in overlay.arrows:
        o = data.oMf[model.getFrameId(a.frame)].translation
        out[f"{OVERLAY_NODE}/{a.name}"] = arrow_transform(o, overlay.force_scale * np.asarray(a.vectors[i]))
    for p in overlay.points:
        for j, x in enumerate(np.asarray(p.points[i])):
            T = np.eye(4)
            T[:3, 3] = x
            out[f"{OVERLAY_NODE}/{p.name}/{j}"] = T if np.all(np.isfinite(x)) else _HIDDEN.copy()
    return out


def mpc_overlay(t: np.ndarray, feet, f_ref: np.ndarray, f_real: np.ndarray, mpc_t: np.ndarray,
                mpc_states: np.ndarray, weight: float) -> Overlay:
    """The playback overlay of an MPC run: per foot the MPC's force (red, the whole-body controller's
    force reference ``f_ref``, T x nf x 3) and the realised contact force (green, ``f_real``), and
    the predicted CoM path of the solve followed at each tick (blue spheres at its N+1 states;
    ``mpc_t`` (S,), ``mpc_states`` (S, N+1, 13)). Arrows: 0.4 m for the robot's weight ``weight``
    [N] (a trot's stance foot carries half of it: 0.2 m)."""
    idx = np.maximum(np.searchsorted(np.asarray(mpc_t), np.asarray(t) + 1e-12, side="right") - 1, 0)
    arrows = []
    for i, name in enumerate(feet):
        arrows.append(ArrowSeries(f"mpc_force/{name}", name, np.asarray(f_ref[:, i], dtype=float)))
        arrows.append(ArrowSeries(f"contact_force/{name}", name, np.asarray(f_real[:, i], dtype=float),
                                  color=0x2CA02C, radius=0.005))
    path = PointSeries("mpc_path", np.asarray(mpc_states)[idx, :, 3:6])
    return Overlay(arrows, [path], force_scale=0.4 / weight)
