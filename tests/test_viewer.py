"""Viewer: self-contained meshcat playback html (rendered in headless Chromium)
and matplotlib run plots.

The screenshot test needs Debian's ``chromium`` package
(``apt-get install -y chromium``); without it the test FAILS on purpose.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from wbc.viewer import LiveViewer, plot_run, plot_tracking, write_playback
from wbc.viewer.playback import ROBOT_NODE

W, H = 1280, 720
# meshcat's default background gradient (lightskyblue -> midnightblue)
SKY_TOP = np.array([135, 206, 250])
SKY_BOTTOM = np.array([25, 25, 112])
DURATION = 2.0
# must stay below DURATION: headless Chromium's virtual clock stalls once the
# meshcat animation has finished (the page stops producing frames)
VIRTUAL_TIME_MS = 1000


# --------------------------------------------------------------------------- #
# fixtures / helpers
# --------------------------------------------------------------------------- #
@pytest.fixture(scope="module")
def solo():
    import example_robot_data as erd

    return erd.load("solo12")


def _motion(robot, duration=DURATION, dt=0.01):
    """Trot-like sinusoidal motion from q0: base moves forward, bobs and yaws."""
    t = np.arange(0.0, duration + 1e-9, dt)
    qs = np.tile(robot.q0, (len(t), 1))
    qs[:, 0] = 0.5 * t
    qs[:, 1] = 0.05 * np.sin(np.pi * t)
    qs[:, 2] += 0.02 * np.sin(2 * np.pi * 2 * t)
    yaw = 0.2 * np.sin(np.pi * t)
    qs[:, 3:7] = np.c_[0 * t, 0 * t, np.sin(yaw / 2), np.cos(yaw / 2)]
    phase = np.r_[0, np.pi, np.pi, 0]  # diagonal pairs
    for leg in range(4):
        s = np.sin(2 * np.pi * 2 * t + phase[leg])
        qs[:, 7 + 3 * leg + 1] += 0.3 * s
        qs[:, 7 + 3 * leg + 2] += -0.4 * np.maximum(s, 0) * np.sign(robot.q0[7 + 3 * leg + 2])
    return qs, dt


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.fail(
            "headless Chromium is required for the playback screenshot test but was "
            "not found on PATH (looked for 'chromium' and 'chromium-browser'). "
            "Install Debian's chromium: `apt-get update && apt-get install -y chromium`."
        )
    return exe


def _screenshot(html: Path, png: Path, workdir: Path) -> np.ndarray:
    from PIL import Image

    profile = workdir / f"chromium-profile-{png.stem}"
    cmd = [
        _chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--disable-background-networking",
        "--disable-component-update",
        "--no-first-run",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        f"--window-size={W},{H}",
        f"--virtual-time-budget={VIRTUAL_TIME_MS}",
        f"--screenshot={png}",
        html.resolve().as_uri(),
    ]
    # Headless Chromium's virtual clock occasionally stalls (seen once in a loaded CI run): give
    # each attempt 90 s and retry with a fresh profile; fail only if every attempt hangs.
    res = None
    for attempt in range(3):
        cmd[10] = f"--user-data-dir={profile}-{attempt}"
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
            break
        except subprocess.TimeoutExpired:  # pragma: no cover - environment problem
            continue
    if res is None:
        pytest.fail(f"chromium timed out 3 times (90 s each): {' '.join(cmd)}")
    if res.returncode != 0 or not png.exists():
        tail = "\n".join((res.stderr or "").splitlines()[-20:])
        pytest.fail(f"chromium failed (rc={res.returncode}):\n{tail}")
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape == (H, W, 3), img.shape
    return img


def _blob_pixels(img: np.ndarray, k: int = 7, thresh: int = 60) -> np.ndarray:
    """Mask of solid (>= k x k) regions that differ from the background.

    The background of each row is its median colour (meshcat's gradient is
    vertical, the robot covers a minority of any row). Thin structures (floor
    grid lines, axes) are removed by a k x k erosion, so what remains are the
    solid shapes, i.e. the robot's bodies."""
    bg = np.median(img, axis=1, keepdims=True)
    mask = (np.abs(img - bg).sum(axis=2) > thresh).astype(np.int32)
    # erosion: a pixel survives if its whole k x k window is in the mask
    c = np.pad(mask, ((1, 0), (1, 0))).cumsum(0).cumsum(1)
    win = c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]
    out = np.zeros_like(mask, dtype=bool)
    out[k // 2 : k // 2 + win.shape[0], k // 2 : k // 2 + win.shape[1]] = win == k * k
    return out


def _center(a: np.ndarray) -> np.ndarray:
    return a[H // 5 : 4 * H // 5, W // 4 : 3 * W // 4]


def _decode_page(html: str):
    """(commands, blobs) inlined in a playback page."""
    import umsgpack

    blobs_js = re.search(r"var blobs = (\{.*?\});", html, flags=re.S).group(1)
    blobs = {k: base64.b64decode(v) for k, v in json.loads(blobs_js).items()}
    cmds_js = re.search(r"var cmds = (\[.*?\]);", html, flags=re.S).group(1)
    cmds = [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(cmds_js)]
    return cmds, blobs


# --------------------------------------------------------------------------- #
# (a) the html file is self-contained
# --------------------------------------------------------------------------- #
def test_playback_is_self_contained(solo, tmp_path):
    qs, dt = _motion(solo)
    out = write_playback(tmp_path / "sub" / "solo.html", solo.model, solo.visual_model, qs, dt,
                         fps=30, title="solo12 test")
    assert out == tmp_path / "sub" / "solo.html" and out.is_file()
    html = out.read_text(encoding="utf-8")

    # nothing to fetch at view time
    external = [
        r"""<script[^>]*\bsrc\s*=""",
        r"""<link\b""",
        r"""(?:src|href)\s*=\s*["']?(?:https?:)?//""",
        r"""fetch\(\s*["'](?:https?:)?//""",
        r"""url\(\s*["']?(?:https?:)?//""",
        r"""@import""",
        r"""new\s+WebSocket""" r"""\(\s*["']""",
    ]
    for pat in external:
        hits = [html[max(0, m.start() - 40) : m.end() + 40] for m in re.finditer(pat, html, re.I)]
        assert not hits, f"external reference {pat!r}: {hits[:2]}"
    assert "new MeshCat.Viewer" in html and "<title>solo12 test</title>" in html
    assert len(html) > 800_000  # the viewer bundle itself is inlined

    cmds, blobs = _decode_page(html)
    objects = {c["path"]: c for c in cmds if c["type"] == "set_object"}
    # every visual geometry is inlined, its mesh file bytes included
    for go in solo.visual_model.geometryObjects:
        path = f"/meshcat/{ROBOT_NODE}/visuals/{go.name}"
        assert path in objects, f"mesh of {go.name} missing"
        geoms = objects[path]["object"]["geometries"]
        assert len(geoms) == 1 and geoms[0]["type"].startswith("_meshfile")
        ref = geoms[0]["data"]
        assert isinstance(ref, str) and ref.split(":", 1)[1] in blobs, ref
        assert blobs[ref.split(":", 1)[1]] == Path(go.meshPath).read_bytes()
    # solo12's 4 identical feet etc. are stored once
    assert len(blobs) < len(solo.visual_model.geometryObjects)
    assert "/meshcat/floor_grid" in objects

    # one animation: every visual node + the scene shift following the base
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    assert anim["options"]["play"] is True
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    assert "/meshcat" in clips  # camera follow
    nframes = int(round(DURATION * 30)) + 1
    for go in solo.visual_model.geometryObjects:
        clip = clips[f"/meshcat/{ROBOT_NODE}/visuals/{go.name}"]
        assert clip["fps"] == 30
        (pos,) = [tr for tr in clip["tracks"] if tr["name"] == ".position"]
        assert len(pos["keys"]) == nframes
    # the scene shift is minus the base xy: the last frame is at x = -0.5*DURATION
    shift = [tr for tr in clips["/meshcat"]["tracks"] if tr["name"] == ".position"][0]
    assert shift["keys"][-1]["value"][0] == pytest.approx(-qs[-1, 0], abs=1e-3)
    assert shift["keys"][-1]["value"][1] == pytest.approx(-qs[-1, 1], abs=1e-3)
    assert shift["keys"][-1]["value"][2] == pytest.approx(-qs[0, 2], abs=1e-3)


def test_playback_size_and_validation(solo, tmp_path):
    qs, dt = _motion(solo, duration=10.0, dt=0.002)
    out = write_playback(tmp_path / "long.html", solo.model, solo.visual_model, qs, dt)
    size = out.stat().st_size
    assert size < 5_000_000, f"10 s solo12 playback is {size / 1e6:.1f} MB"
    with pytest.raises(ValueError):
        write_playback(tmp_path / "x.html", solo.model, solo.visual_model, qs[:, :7], dt)
    with pytest.raises(ValueError):
        write_playback(tmp_path / "x.html", solo.model, solo.visual_model, qs, 0.0)


# --------------------------------------------------------------------------- #
# (b) it renders, and the robot is visible
# --------------------------------------------------------------------------- #
@pytest.mark.slow
def test_playback_renders_robot_in_chromium(solo, tmp_path):
    qs, dt = _motion(solo)
    with_robot = write_playback(tmp_path / "robot.html", solo.model, solo.visual_model, qs, dt)
    # same scene (floor grid, camera, animation of the base) without geometry
    without = write_playback(tmp_path / "empty.html", solo.model, pin.GeometryModel(), qs, dt)

    img = _screenshot(with_robot, tmp_path / "robot.png", tmp_path)
    ref = _screenshot(without, tmp_path / "empty.png", tmp_path)

    # not blank: WebGL drew meshcat's sky gradient and the page has structure
    assert img.std() > 20, "screenshot is (nearly) uniform: blank page"
    top = np.median(img[H // 20 : H // 10, W // 3 : 2 * W // 3].reshape(-1, 3), axis=0)
    bottom = np.median(img[-H // 20 :, : W // 8].reshape(-1, 3), axis=0)
    assert np.abs(top - SKY_TOP).max() < 40, f"no meshcat background at the top: {top}"
    assert np.abs(bottom - SKY_BOTTOM).max() < 40, f"no meshcat background at the bottom: {bottom}"

    # the robot: solid shapes near the image centre (the camera follows the
    # base); the robot-less scene is the negative control
    robot_px = int(_center(_blob_pixels(img)).sum())
    empty_px = int(_center(_blob_pixels(ref)).sum())
    center_area = _center(img[..., 0]).size
    assert empty_px < 0.002 * center_area, f"robot-less scene has {empty_px} solid pixels"
    assert robot_px > 0.01 * center_area, (
        f"robot not visible: {robot_px} solid non-background pixels near the centre "
        f"(robot-less scene: {empty_px})"
    )
    # the robot is light grey: those pixels really are not sky
    blob = _blob_pixels(img)
    assert np.median(img[blob].min(axis=1)) > 90


def test_live_viewer_starts_and_displays(solo, capsys):
    viewer = LiveViewer(solo.model, solo.visual_model)
    try:
        assert viewer.url.startswith("http://127.0.0.1:")
        assert viewer.url in capsys.readouterr().out
        qs, _ = _motion(solo, duration=0.1)
        for q in qs:
            viewer.display(q)
        with pytest.raises(ValueError):
            viewer.display(qs[0][:7])
    finally:
        viewer.close()


# --------------------------------------------------------------------------- #
# (c) plots
# --------------------------------------------------------------------------- #
def _synthetic_run(T=800, dt=0.005, nf=4, na=12, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(T) * dt
    cmd = np.c_[0.4 * (t > 1.0), 0.1 * (t > 2.0), 0.3 * (t > 3.0)]
    vel = cmd + 0.03 * rng.standard_normal((T, 3))
    phase = (t * 2.0) % 1.0
    sched = np.zeros((T, nf), bool)
    for i in range(nf):  # diagonal pairs FL/HR and FR/HL
        sched[:, i] = (phase < 0.5) if i in (0, 3) else (phase >= 0.5)
    forces = np.zeros((T, nf, 3))
    forces[..., 2] = sched * 50.0 + rng.standard_normal((T, nf))
    forces[..., 0] = sched * 4.0
    tau = 2.0 * np.sin(3 * t[:, None] + np.arange(na))
    return dict(
        t=t,
        base_vel=vel,
        base_vel_cmd=cmd,
        base_height=0.24 + 0.01 * np.sin(8 * t),
        base_rpy=0.02 * rng.standard_normal((T, 3)),
        contact_forces=forces,
        contact_schedule=sched,
        foot_names=["FL", "FR", "HL", "HR"][:nf],
        tau=tau,
        tau_limit=np.full(na, 2.7),
        solve_time_us=250 + 50 * rng.random(T),
    )


@pytest.mark.slow
def test_plot_run_png(tmp_path):
    from PIL import Image

    out = plot_run(tmp_path / "plots" / "run.png", **_synthetic_run())
    assert out == tmp_path / "plots" / "run.png" and out.is_file()
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    # 2 rows (velocity, height/attitude/solve time) + 2 rows of feet + torque row
    assert img.shape == (5 * 260, 1600, 3)
    white = (img > 245).all(axis=2).mean()
    assert 0.3 < white < 0.97, f"white fraction {white:.2f}"
    colours = np.unique(img.reshape(-1, 3) // 16, axis=0)
    assert len(colours) > 30  # lines of several colours, shading, text
    # every panel row has ink
    for r in range(5):
        band = img[r * 260 + 30 : (r + 1) * 260 - 30]
        assert (band.sum(axis=2) < 600).mean() > 0.01, f"row {r} is empty"

    # 3 feet -> 2 foot rows still; bad shapes are rejected
    out3 = plot_run(tmp_path / "run3.png", **_synthetic_run(nf=3, na=8))
    assert Image.open(out3).size == (1600, 5 * 260)
    bad = _synthetic_run()
    bad["contact_schedule"] = bad["contact_schedule"][:, :3]
    with pytest.raises(ValueError):
        plot_run(tmp_path / "bad.png", **bad)


def test_plot_tracking_png(tmp_path):
    from PIL import Image

    t = np.linspace(0, 4, 400)
    ref = np.c_[np.sin(t), np.cos(t), 0.1 * t]
    meas = ref + 0.01 * np.random.default_rng(1).standard_normal(ref.shape)
    out = plot_tracking(tmp_path / "trk.png", t, ref, meas, ["x", "y", "z"])
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert img.shape == (2 * 260, 1600, 3)
    assert (img < 200).any(axis=2).mean() > 0.01
    with pytest.raises(ValueError):
        plot_tracking(tmp_path / "bad.png", t, ref, meas[:, :2], ["x", "y", "z"])
