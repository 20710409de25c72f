"""Meshcat playback of a trajectory: self-contained HTML files and a live viewer.

``write_playback`` never starts a meshcat server: the meshcat commands
(meshes, floor grid, camera, animation) are recorded by an in-process
:class:`_RecordingWindow` and written, together with meshcat's own viewer
JavaScript, into ONE html file that renders offline (``file://``).

``LiveViewer`` is the interactive counterpart (``--live`` mode of the CLI): it
starts meshcat's zmq/websocket server on localhost and prints its URL.

Conventions: ``q`` follows pinocchio (free-flyer ``q[:7] = xyz + quaternion
xyzw``).

Camera following: meshcat 0.3.2's orbit controls always aim at the WORLD
origin (moving ``/Cameras/default`` translates the camera but it keeps looking
at (0, 0, 0)). So instead of moving the camera we move the scene: everything
we draw lives under ``/meshcat`` (robot, floor grid, world axes) and that node
is animated by ``-p(t)``, where ``p(t)`` is the followed point (base xy at its
initial height). Visually this is a camera that tracks the base with a fixed
orientation, and the user can still orbit/zoom around the robot.
"""

from __future__ import annotations

import base64
import html as _html
import io
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import InputError
from .overlays import add_overlay, overlay_transforms

__all__ = ["write_playback", "LiveViewer", "ROBOT_NODE"]

#: meshcat node under which the robot geometry is loaded (``/meshcat/<ROBOT_NODE>``)
ROBOT_NODE = "robot"
_CAMERA_OBJECT = "/Cameras/default/rotated/<object>"
_DEFAULT_GRID = "/Grid"
_DEFAULT_AXES = "/Axes"
_FLOOR_NODE = "floor_grid"
_WORLD_AXES_NODE = "world_axes"
_BLOB_PREFIX = "__wbc_blob__:"


# --------------------------------------------------------------------------- #
# offline meshcat "window"
# --------------------------------------------------------------------------- #
class _RecordingWindow:
    """Stand-in for ``meshcat.visualizer.ViewerWindow`` that keeps the scene tree
    in memory (same semantics as meshcat's zmq server) instead of talking to a
    server, and renders it to a static html page."""

    web_url = "(static html, no server)"
    zmq_url = None
    server_proc = None

    def __init__(self):
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        # binary mesh files, stored once per content (solo12: 4 identical feet...)
        self.blobs: dict[str, bytes] = {}

    def _dedup_meshes(self, data):
        import hashlib

        import umsgpack

        obj = data.get("object")
        if not isinstance(obj, dict):
            return
        for g in obj.get("geometries", []):
            blob = g.get("data")
            if isinstance(blob, umsgpack.Ext) and g.get("type", "").startswith("_meshfile"):
                key = hashlib.sha1(blob.data).hexdigest()[:20]
                self.blobs.setdefault(key, bytes(blob.data))
                g["data"] = _BLOB_PREFIX + key

    # same bookkeeping as meshcat.servers.zmqserver.ZMQWebSocketBridge.handle_zmq
    def send(self, command):
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        cmd = data["type"]
        if cmd == "set_object":
            self._dedup_meshes(data)
        path = [p for p in data.get("path", "").split("/") if p]
        packed = umsgpack.packb(data)
        if cmd == "set_animation":
            # meshcat's server stores the animation on the node of the command's
            # path, which is "" (root) for set_animation
            self.tree.animation = packed
            return
        node = find_node(self.tree, path)
        if cmd == "set_transform":
            node.transform = packed
        elif cmd == "set_object":
            node.object = packed
            node.properties = []
        elif cmd == "set_property":
            node.properties.append(packed)
        elif cmd == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                from meshcat.servers.tree import SceneTree

                self.tree = SceneTree()
        else:  # capture_image & co. need a browser
            raise NotImplementedError(f"meshcat command {cmd!r} needs a live viewer")

    def commands(self):
        """Packed commands in the order meshcat's server replays them."""
        from meshcat.servers.tree import walk

        out = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.tree.animation is not None:  # last: all nodes exist by then
            out.append(self.tree.animation)
        return out

    def get_scene(self, title="wbc playback"):
        return _static_html(self.commands(), self.blobs, title=title)

    def request_web_url(self):
        return self.web_url

    def get_image(self):  # pragma: no cover - no browser attached
        raise NotImplementedError("get_image needs a live meshcat viewer")


def _viewer_js() -> str:
    import meshcat

    js = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    text = js.read_text(encoding="utf-8")
    # never let the inlined bundle terminate our <script> element early
    return text.replace("</script", "<\\/script")


def _b64(b: bytes) -> str:
    return base64.b64encode(b).decode("ascii")


def _static_html(commands, blobs, title) -> str:
    cmds = ",\n".join('"%s"' % _b64(c) for c in commands)
    blob_js = ",\n".join('"%s": "%s"' % (k, _b64(v)) for k, v in blobs.items())
    # Commands are decoded and applied synchronously, in order (meshcat's own
    # static_html uses one async fetch() of a data: URL per command).
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{_html.escape(title)}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #wbc-title {{ position: absolute; left: 8px; top: 6px; color: #fff;
               font: 14px sans-serif; text-shadow: 0 0 3px #000; pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="wbc-title">{_html.escape(title)}</div>
<script>
{_viewer_js()}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var blobs = {{
{blob_js}
  }};
  var cmds = [
{cmds}
  ];
  function b64(s) {{
    var b = atob(s), u = new Uint8Array(b.length);
    for (var i = 0; i < b.length; i++) u[i] = b.charCodeAt(i);
    return u;
  }}
  // mesh files are stored once (see blobs) and referenced by set_object
  var decoded = {{}}, PREFIX = "{_BLOB_PREFIX}";
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {{
    if (cmd.type === "set_object" && cmd.object && cmd.object.geometries) {{
      cmd.object.geometries.forEach(function (g) {{
        if (typeof g.data === "string" && g.data.indexOf(PREFIX) === 0) {{
          var k = g.data.slice(PREFIX.length);
          if (!(k in decoded)) decoded[k] = b64(blobs[k]);
          g.data = decoded[k];
        }}
      }});
    }}
    return handle(cmd);
  }};
  for (var i = 0; i < cmds.length; i++) {{
    try {{ viewer.handle_command_bytearray(b64(cmds[i])); }}
    catch (e) {{ console.error("wbc playback: command " + i + " failed", e); }}
  }}
  document.body.setAttribute("data-wbc-commands", String(cmds.length));
}})();
</script>
</body>
</html>
"""


# --------------------------------------------------------------------------- #
# helpers shared by the static and the live viewer
# --------------------------------------------------------------------------- #
def _load_robot(vis, model, visual_model):
    """Load the visual model under ``/meshcat/<ROBOT_NODE>`` with pinocchio's
    MeshcatVisualizer; returns it (its ``data``/``visual_data`` are used for FK)."""
    import warnings

    from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(model, None, visual_model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        viz.initViewer(viewer=vis)
        viz.loadViewerModel(rootNodeName=ROBOT_NODE)
    return viz


def _geometry_transforms(viz, q):
    """Homogeneous transforms (meshcat node name -> 4x4) of all visual geometries."""
    from pinocchio.visualize.meshcat_visualizer import applyScalingOnHomegeneousTransform

    model, data = viz.model, viz.data
    gmodel, gdata = viz.visual_model, viz.visual_data
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, gmodel, gdata)
    out = {}
    for gid, go in enumerate(gmodel.geometryObjects):
        T = applyScalingOnHomegeneousTransform(gdata.oMg[gid].homogeneous, go.meshScale)
        out[viz.getViewerNodeName(go, pin.GeometryType.VISUAL)] = T
    return out


def _resolve_follow(model, follow_frame):
    """Frame id whose xy the camera follows, or None (static camera).

    ``None``: the root joint's frame if the model has a floating base (the
    robot base), else no following. ``False``: no following. ``int``: a
    pinocchio frame id. ``str``: a frame name."""
    if follow_frame is False:
        return None
    if follow_frame is None:
        if model.njoints > 1 and model.joints[1].nq == 7:
            name = model.names[1]
            if model.existFrame(name):
                return model.getFrameId(name)
            return None
        return None
    if isinstance(follow_frame, str):
        if not model.existFrame(follow_frame):
            raise InputError(f"unknown frame {follow_frame!r}")
        return model.getFrameId(follow_frame)
    fid = int(follow_frame)
    if not 0 <= fid < model.nframes:
        raise InputError(f"frame id {fid} out of range (model has {model.nframes} frames)")
    return fid


def _robot_extent(model, data, q):
    pin.framesForwardKinematics(model, data, q)
    pts = np.array([data.oMf[i].translation for i in range(model.nframes)])
    return float(np.max(np.ptp(pts, axis=0))) if len(pts) else 1.0


def _default_camera_offset(extent):
    """World-frame offset camera-from-target: front-right, above, looking at it."""
    d = float(np.clip(2.2 * extent, 0.8, 6.0))
    return np.array([0.75, -0.95, 0.55]) * d


def _set_camera_offset(vis, offset_world):
    """Camera position relative to its orbit target (the world origin, where
    the followed point is shifted to). The camera lives in meshcat's Y-up
    ``rotated`` frame: world (x, y, z) -> rotated (x, z, -y)."""
    x, y, z = (float(v) for v in offset_world)
    vis[_CAMERA_OBJECT].set_property("position", [x, z, -y])


def _translation(p):
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _floor_grid(xmin, xmax, ymin, ymax, spacing):
    """Line segments of a square grid covering [xmin,xmax]x[ymin,ymax] at z=0."""
    import meshcat.geometry as mg

    xs = np.arange(np.floor(xmin / spacing), np.ceil(xmax / spacing) + 1) * spacing
    ys = np.arange(np.floor(ymin / spacing), np.ceil(ymax / spacing) + 1) * spacing
    segs = []
    for x in xs:
        segs += [[x, ys[0], 0.0], [x, ys[-1], 0.0]]
    for y in ys:
        segs += [[xs[0], y, 0.0], [xs[-1], y, 0.0]]
    pos = np.asarray(segs, dtype=np.float32).T
    return mg.LineSegments(
        mg.PointsGeometry(position=pos),
        mg.LineBasicMaterial(color=0xB0B0B0, transparent=True, opacity=0.8),
    )


def _check_qs(model, qs):
    qs = np.asarray(qs, dtype=float)
    if qs.ndim == 1:
        qs = qs[None, :]
    if qs.ndim != 2 or qs.shape[1] != model.nq:
        raise InputError(f"qs must be (T, nq={model.nq}), got {qs.shape}")
    if len(qs) == 0:
        raise InputError("qs is empty")
    if not np.all(np.isfinite(qs)):
        raise InputError("qs contains non-finite values")
    return qs


# --------------------------------------------------------------------------- #
# static html playback
# --------------------------------------------------------------------------- #
def _camera_targets(model, data, qs, idx, fid) -> np.ndarray:
    """The point the camera looks at in each animation frame (``idx``: the samples shown): frame
    ``fid``'s position (None: the centre of the first pose's frames, fixed), at the first frame's
    height throughout."""
    targets = []
    for i in idx:
        if fid is None:
            targets.append(np.zeros(3))
        else:
            pin.framesForwardKinematics(model, data, qs[i])
            targets.append(data.oMf[fid].translation.copy())
    targets = np.asarray(targets)
    if fid is None:
        pin.framesForwardKinematics(model, data, qs[0])
        pts = np.array([data.oMf[k].translation for k in range(model.nframes)])
        center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        target_z = float(center[2])
        targets[:, :2] = center[:2]
    else:
        target_z = float(targets[0, 2])
    targets[:, 2] = target_z
    return targets


def _add_floor(vis, model, data, qs, idx, targets, grid_spacing: float) -> None:
    """The world axes and a floor grid covering everything the robot visits (meshcat's own grid
    and axes hidden)."""
    import meshcat.geometry as mg

    pad = max(1.5, 2.0 * _robot_extent(model, data, qs[0]))
    bases = [targets]
    if model.njoints > 1:
        for i in np.unique(idx):
            pin.forwardKinematics(model, data, qs[i])
            bases.append(data.oMi[1].translation[None, :].copy())
    bases = np.concatenate(bases, axis=0)
    vis[_DEFAULT_GRID].set_property("visible", False)
    vis[_DEFAULT_AXES].set_property("visible", False)
    vis[_WORLD_AXES_NODE].set_object(mg.triad(0.3))
    vis[_FLOOR_NODE].set_object(
        _floor_grid(
            bases[:, 0].min() - pad,
            bases[:, 0].max() + pad,
            bases[:, 1].min() - pad,
            bases[:, 1].max() + pad,
            grid_spacing,
        )
    )


def _animate(vis, viz, qs, idx, targets, fps: float, play: bool, repetitions, overlay=None) -> None:
    """The animation: frame ``k`` shows sample ``idx[k]`` (poses rounded to 1e-5), the scene moved
    so that ``targets[k]`` stays in view (None: a static camera); the ``overlay``'s objects at that
    sample (wbc.viewer.overlays)."""
    from meshcat.animation import Animation

    anim = Animation(default_framerate=fps)
    data = viz.model.createData() if overlay is not None else None
    for k, i in enumerate(idx):
        with anim.at_frame(vis, k) as frame:
            for name, T in _geometry_transforms(viz, qs[i]).items():
                frame[name].set_transform(np.round(T, 5))
            if overlay is not None:
                for name, T in overlay_transforms(overlay, viz.model, data, qs[i], i).items():
                    frame[name].set_transform(np.round(T, 5))
            if targets is not None:
                frame.set_transform(_translation(-np.round(targets[k], 5)))
    vis.set_animation(anim, play=play, repetitions=repetitions)


def write_playback(
    path,
    model,
    visual_model,
    qs,
    dt,
    *,
    follow_frame=None,
    fps=30,
    title="wbc playback",
    camera_offset=None,
    grid_spacing=0.25,
    repetitions=1,
    play=True,
    overlay=None,
) -> Path:
    """Write ONE self-contained html file that replays ``qs`` in meshcat.

    Args:
        path: output ``.html`` file (parent directories are created).
        model, visual_model: pinocchio ``Model`` and visual ``GeometryModel``.
        qs: (T, nq) configurations sampled every ``dt`` seconds.
        dt: sample period of ``qs`` [s].
        follow_frame: what the camera follows (in xy, at a fixed height):
            ``None`` = the floating base if there is one, else a static camera;
            ``False`` = static camera; ``int`` = pinocchio frame id;
            ``str`` = frame name.
        fps: animation frame rate; ``qs`` is subsampled (nearest sample) to it.
        title: html title and overlay text.
        camera_offset: world-frame camera position relative to the followed
            point (default: front-right/above, scaled with the robot size).
        grid_spacing: floor grid cell size [m]; the grid covers the whole
            trajectory plus a margin.
        repetitions: how many times the animation plays (``float('inf')`` loops).
        play: start playing on load (the meshcat "Animation" panel can replay).
        overlay: None or a :class:`wbc.viewer.overlays.Overlay`, one sample per configuration.

    Returns the ``Path`` written. Nothing is fetched at view time: the meshcat
    viewer bundle, the meshes and the animation are inlined.
    """
    import meshcat

    qs = _check_qs(model, qs)
    dt = float(dt)
    if not dt > 0:
        raise InputError("dt must be > 0")
    fps = float(fps)
    if not fps > 0:
        raise InputError("fps must be > 0")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    window = _RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    viz = _load_robot(vis, model, visual_model)
    add_overlay(vis, overlay, len(qs), model)

    # frames: nearest sample at each animation time
    duration = (len(qs) - 1) * dt
    nframes = int(np.floor(duration * fps + 1e-9)) + 1
    idx = np.clip(np.rint(np.arange(nframes) / fps / dt).astype(int), 0, len(qs) - 1)

    fid = _resolve_follow(model, follow_frame)
    data = model.createData()
    targets = _camera_targets(model, data, qs, idx, fid)
    _add_floor(vis, model, data, qs, idx, targets, float(grid_spacing))

    # initial pose (shown before / without the animation)
    for name, T in _geometry_transforms(viz, qs[idx[0]]).items():
        vis[name].set_transform(T)
    offset = (_default_camera_offset(_robot_extent(model, data, qs[0])) if camera_offset is None
              else np.asarray(camera_offset, dtype=float))
    _set_camera_offset(vis, offset)
    vis.set_transform(_translation(-targets[0]))  # node /meshcat: the scene

    _animate(vis, viz, qs, idx, targets if fid is not None else None, fps, play, repetitions, overlay)

    path.write_text(window.get_scene(title=title), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- #
# live viewer
# --------------------------------------------------------------------------- #
class LiveViewer:
    """Interactive meshcat viewer (starts meshcat's server on localhost).

    >>> v = LiveViewer(model, visual_model)   # prints the URL to open
    >>> for q in qs: v.display(q)
    """

    def __init__(
        self,
        model,
        visual_model,
        *,
        zmq_url=None,
        open_browser=False,
        follow_frame=None,
        camera_offset=None,
        stream=None,
    ):
        import contextlib

        import meshcat

        stream = sys.stdout if stream is None else stream
        # meshcat prints its own banner; keep ours as the single clear line
        with contextlib.redirect_stdout(io.StringIO()):
            self.vis = meshcat.Visualizer(zmq_url=zmq_url)
        self.model = model
        self.viz = _load_robot(self.vis, model, visual_model)
        import meshcat.geometry as mg

        # meshcat's own grid/axes are fixed in the world frame while our scene
        # shifts (see module doc): replace them by ones that live in /meshcat
        self.vis[_DEFAULT_GRID].set_property("visible", False)
        self.vis[_DEFAULT_AXES].set_property("visible", False)
        self.vis[_FLOOR_NODE].set_object(_floor_grid(-15.0, 15.0, -15.0, 15.0, 0.5))
        self.vis[_WORLD_AXES_NODE].set_object(mg.triad(0.3))
        self._fid = _resolve_follow(model, follow_frame)
        self._data = model.createData()
        self._target_z = None
        self._camera_offset = camera_offset
        self._closed = False
        print(f"[wbc] meshcat viewer: {self.url}", file=stream, flush=True)
        if open_browser:
            self.vis.open()

    @property
    def url(self) -> str:
        return self.vis.url()

    def display(self, q):
        """Show configuration ``q`` (nq,); moves the camera target with the base."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape[0] != self.model.nq:
            raise InputError(f"q must have nq={self.model.nq} entries, got {q.shape[0]}")
        self.viz.display(q)
        if self._fid is not None:
            pin.framesForwardKinematics(self.model, self._data, q)
            p = self._data.oMf[self._fid].translation.copy()
            if self._target_z is None:
                self._target_z = float(p[2])
                offset = (
                    _default_camera_offset(_robot_extent(self.model, self._data, q))
                    if self._camera_offset is None
                    else self._camera_offset
                )
                _set_camera_offset(self.vis, offset)
            p[2] = self._target_z
            self.vis.set_transform(_translation(-p))  # shift the scene, see module doc

    def play(self, qs, dt, *, speed=1.0):
        """Replay a trajectory in (scaled) real time."""
        qs = _check_qs(self.model, qs)
        t0 = time.perf_counter()
        for k, q in enumerate(qs):
            self.display(q)
            wait = t0 + k * dt / speed - time.perf_counter()
            if wait > 0:
                time.sleep(wait)

    def close(self):
        """Stop the meshcat server subprocess (if this viewer started it)."""
        if self._closed:
            return
        self._closed = True
        proc = getattr(self.vis.window, "server_proc", None)
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except Exception:  # pragma: no cover
                proc.kill()
        try:
            self.vis.window.zmq_socket.close(linger=0)
        except Exception:  # pragma: no cover
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
