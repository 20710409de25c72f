"""The ``wbc`` command line: bad input gives one clear error line and exit status 2 (no traceback),
and a short real ``wbc run trot`` writes playback.html (the robot renders in headless Chromium),
plots.png and a complete summary.json.

The screenshot check needs Debian's ``chromium`` (``apt-get install -y chromium``); without it the
test FAILS on purpose, as tests/test_viewer.py does.
"""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from wbc.cli import main

W, H = 1280, 720
RUN_S = 1.0
# below the 1 s animation: headless Chromium's virtual clock stalls once the animation is over
VIRTUAL_TIME_MS = 500

SUMMARY_KEYS = {
    "robot", "stack", "duration_s", "control_dt", "sim_dt", "fell", "distance_m", "mean_speed",
    "commanded_speed", "base_height", "max_friction_cone_violation_N", "max_tau_over_limit",
    "solver_failures", "contact_switches", "step_time_us",
}


def _run_cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("argv, needle", [
    (["run", "trot", "--robot", "nosuch"], "unknown robot 'nosuch'"),
    (["run", "nosuch_stack"], "unknown stack 'nosuch_stack'"),
    (["run", "trot", "--command", "5,0,0"], "at most"),                  # the gait cannot follow it
    (["run", "trot", "--command", "0.3,0"], "3 numbers"),
    (["run", "trot", "--command", "fast"], "vx,vy,wz"),
    (["run", "trot", "--command", "nan,0,0"], "finite"),
    (["run", "trot", "--out", "{tmp}/missing/parent/x"], "does not exist"),
    (["run", "trot", "--out", "{tmp}/a_file"], "not a folder"),
    (["run", "trot", "--robot", "ur5"], "quadruped"),
    (["run", "trot", "--duration", "-1"], "positive"),
    (["run", "trot", "--duration", "0"], "positive"),
    (["run", "trot", "--duration", "1e-5"], "shorter than one control step"),
    (["run", "stand", "--command", "0.2,0,0"], "never lifts a foot"),
    (["run"], "stack"),
    (["fly"], "invalid choice"),
])
def test_bad_input_is_a_clear_error(capsys, tmp_path, argv, needle):
    (tmp_path / "a_file").write_text("x")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, out, err = _run_cli(capsys, *argv, "--quiet") if argv[0] == "run" and len(argv) > 1 else \
        _run_cli(capsys, *argv)
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in err + out, err
    assert "error:" in err and needle in err, err
    assert not (tmp_path / "missing").exists()


def test_listing_and_help(capsys):
    rc, out, _ = _run_cli(capsys, "stacks")
    assert rc == 0
    for name in ("trot", "three_legs", "attitude", "sway", "stand"):
        assert name in out
    rc, out, _ = _run_cli(capsys, "robots")
    assert rc == 0 and "solo12" in out
    rc, out, _ = _run_cli(capsys, "run", "--help")
    assert rc == 0 and "--live" in out and "URL" in out and "does not wait" in out


# --------------------------------------------------------------------------- a real short run
@pytest.fixture(scope="module")
def trot_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "x"
    rc = main(["run", "trot", "--duration", str(RUN_S), "--out", str(out), "--quiet"])
    return rc, out


def test_short_trot_run_writes_outputs(trot_run):
    rc, out = trot_run
    assert rc == 0
    for f in ("playback.html", "plots.png", "summary.json"):
        assert (out / f).is_file() and (out / f).stat().st_size > 200, f
    s = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(s), SUMMARY_KEYS - set(s)
    assert set(s["mean_speed"]) == {"vx", "vy", "wz"} and set(s["commanded_speed"]) == {"vx", "vy", "wz"}
    assert {"min", "max"} <= set(s["base_height"]) and {"median", "p90", "max"} <= set(s["step_time_us"])
    assert s["robot"] == "solo12" and s["stack"] == "trot" and s["control_dt"] == s["sim_dt"] == 0.001
    assert s["duration_s"] == pytest.approx(RUN_S) and not s["fell"] and s["solver_failures"] == 0
    assert s["commanded_speed"]["vx"] == 0.3 and s["distance_m"] > 0.15, s["distance_m"]
    assert s["max_tau_over_limit"] <= 1.0 + 1e-9 and s["max_friction_cone_violation_N"] < 1e-3
    assert s["contact_switches"] > 4


def _screenshot(html, png, workdir):
    from PIL import Image

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.fail("headless Chromium is required for the playback screenshot check (not on PATH): "
                    "`apt-get update && apt-get install -y chromium`")
    res = None
    for attempt in range(3):  # the virtual clock can stall on a loaded machine: retry
        cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
               "--enable-unsafe-swiftshader", "--disable-background-networking", "--disable-component-update",
               "--no-first-run", "--hide-scrollbars", f"--user-data-dir={workdir}/chromium-{attempt}",
               f"--window-size={W},{H}", f"--virtual-time-budget={VIRTUAL_TIME_MS}", f"--screenshot={png}",
               html.resolve().as_uri()]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
            break
        except subprocess.TimeoutExpired:  # pragma: no cover - environment problem
            continue
    assert res is not None, "chromium timed out 3 times"
    assert res.returncode == 0 and png.exists(), res.stderr[-2000:]
    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def _solid_pixels(img, k=7, thresh=60):
    """Solid (k x k) regions that differ from each row's median colour (the background)."""
    bg = np.median(img, axis=1, keepdims=True)
    mask = (np.abs(img - bg).sum(axis=2) > thresh).astype(np.int32)
    c = np.pad(mask, ((1, 0), (1, 0))).cumsum(0).cumsum(1)
    win = c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]
    out = np.zeros_like(mask, dtype=bool)
    out[k // 2:k // 2 + win.shape[0], k // 2:k // 2 + win.shape[1]] = win == k * k
    return out


def test_short_trot_run_playback_shows_the_robot(trot_run, tmp_path):
    _, out = trot_run
    img = _screenshot(out / "playback.html", tmp_path / "shot.png", tmp_path)
    assert img.shape == (H, W, 3)
    assert img.std() > 20, "blank page"
    top = np.median(img[H // 20:H // 10, W // 3:2 * W // 3].reshape(-1, 3), axis=0)
    assert np.abs(top - np.array([135, 206, 250])).max() < 40, f"no meshcat sky at the top: {top}"
    blob = _solid_pixels(img)
    centre = blob[H // 5:4 * H // 5, W // 4:3 * W // 4]
    assert centre.sum() > 0.01 * centre.size, f"robot not visible: {int(centre.sum())} solid pixels near the centre"
    assert np.median(img[blob].min(axis=1)) > 90  # light grey bodies, not sky


def test_system_stack_dispatches_to_the_multirotor_runner(tmp_path, capsys):
    """`wbc run hover` runs the multirotor whole-body QP and writes the same three files."""
    from wbc.cli import main

    out = tmp_path / "hover"
    rc = main(["run", "hover", "--duration", "1.5", "--quiet", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    for f in ("playback.html", "plots.png", "summary.json"):
        assert (out / f).is_file(), f
    s = json.loads((out / "summary.json").read_text())
    assert s["robot"] == "hector" and not s.get("fell", False), s
    assert s["final_position_error_m"] < 0.02, s["final_position_error_m"]


def test_mobile_manipulator_stack_reaches_without_slip(tmp_path, capsys):
    from wbc.cli import main

    out = tmp_path / "mobile"
    rc = main(["run", "mobile_reach", "--quiet", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    s = json.loads((out / "summary.json").read_text())
    assert s["final_ee_error_m"] < 1e-4, s
    assert s["max_lateral_velocity_m_s"] < 1e-9, s
    assert (out / "playback.html").is_file() and (out / "plots.png").is_file()


# --------------------------------------------------------------------------- one error line, exit 2
def _wbc(*argv, timeout=120):
    """``python -m wbc.cli ARGV`` in a subprocess (the watchdog catches a hang; it is no speed test)."""
    import sys

    return subprocess.run([sys.executable, "-m", "wbc.cli", *argv], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("argv, needle", [
    (["run", "reach", "--duration", "1e9"], "at most 600 s"),     # an IK stack
    (["run", "hover", "--duration", "1e9"], "at most 600 s"),     # a multirotor
    (["run", "trot", "--duration", "1e9"], "at most 600 s"),      # a quadruped
    (["run", "trot", "--duration", "inf"], "positive number"),
    (["run", "trot", "--bogus"], "unrecognized arguments: --bogus"),
    (["run"], "required: stack"),
    (["run", "trot", "--seed", "-1"], "--seed"),
    (["run", "trot", "--seed", "x"], "--seed"),
    (["run", "reach", "--command", "0.1,0,0"], "--command applies to legged"),
    (["fly"], "invalid choice: 'fly'"),
    (["info", "nosuch_robot_xyz"], "nosuch_robot_xyz"),
])
def test_every_error_is_one_wbc_error_line_with_status_2(argv, needle):
    res = _wbc(*argv)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert len(lines) == 1 and lines[0].startswith("wbc: error: "), res.stderr
    assert needle in lines[0], lines[0]
    assert res.stdout == "", res.stdout  # nothing ran


def test_robot_profile_path(tmp_path, capsys):
    """--robot PATH.toml reads that profile (here a renamed solo12 with another foot radius)."""
    from wbc.profiles import data_dir

    text = (data_dir("robots") / "solo12.toml").read_text()
    assert 'name = "solo12"' in text and "radius = 0.0175" in text
    prof = tmp_path / "my_solo.toml"
    prof.write_text(text.replace('name = "solo12"', 'name = "my_solo"').replace("radius = 0.0175", "radius = 0.02"))
    out = tmp_path / "run"
    rc, stdout, err = _run_cli(capsys, "run", "trot", "--robot", str(prof), "--duration", "0.05", "--out", str(out),
                               "--quiet", "--json")
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["robot"] == "my_solo" and json.loads(stdout.strip().splitlines()[-1])["robot"] == "my_solo"
    # the profile's foot radius sets the standing height: 2.5 mm higher than solo12's
    ref = tmp_path / "ref"
    assert main(["run", "trot", "--duration", "0.05", "--out", str(ref), "-q"]) == 0
    r = json.loads((ref / "summary.json").read_text())
    assert s["base_height"]["max"] - r["base_height"]["max"] == pytest.approx(0.0025, abs=5e-4)
    missing = tmp_path / "nope.toml"
    rc, _, err = _run_cli(capsys, "run", "trot", "--robot", str(missing), "-q")
    assert rc == 2 and "nope.toml" in err and err.count("\n") == 1


def test_humanoid_profile_path_and_a_run_without_single_support(tmp_path, capsys):
    """--robot PATH.toml works for a humanoid too (renamed talos); a run too short for a step has no
    single-support ZMP margin: summary null, the printout says so. A copy without soles: exit 2."""
    from wbc.profiles import data_dir

    text = (data_dir("robots") / "talos.toml").read_text()
    assert 'name = "talos"' in text and "sole = " in text
    prof = tmp_path / "my_talos.toml"
    prof.write_text(text.replace('name = "talos"', 'name = "my_talos"'))
    out = tmp_path / "run"
    rc, stdout, err = _run_cli(capsys, "run", "walk", "--robot", str(prof), "--duration", "0.05", "--out", str(out),
                               "--quiet")
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["robot"] == "my_talos" and s["steps"] == 0 and s["zmp_margin_single_support_min_m"] is None
    assert "no single support yet" in stdout
    nosole = tmp_path / "flat.toml"
    nosole.write_text("\n".join(line for line in text.replace('name = "talos"', 'name = "flat"').splitlines()
                                if not line.startswith("sole")))
    rc, _, err = _run_cli(capsys, "run", "walk", "--robot", str(nosole), "--duration", "0.05", "-q")
    assert rc == 2 and "has no soles" in err and err.count("\n") == 1, err


def test_quiet_and_verbose(tmp_path):
    """Default: the progress on stderr (a pipe here: four whole lines at 25/50/75/100 %, no ``\\r``
    redraws); -q: none, only results on stdout."""
    loud = _wbc("run", "trot", "--duration", "0.2", "--out", str(tmp_path / "a"))
    quiet = _wbc("run", "trot", "--duration", "0.2", "--out", str(tmp_path / "b"), "-q")
    assert loud.returncode == 0 and quiet.returncode == 0, loud.stderr + quiet.stderr
    assert "simulating" in loud.stderr and "200/200" in loud.stderr.replace(" ", ""), loud.stderr
    # (text mode reads a "\r" as a line end: on main tqdm's redraws came back as several lines)
    marks = [ln for ln in loud.stderr.splitlines() if "simulating" in ln]
    assert [ln.split(",")[0] for ln in marks] == [f"  simulating: {p:3d}% ({2 * p}/200 ticks)"
                                                  for p in (25, 50, 75, 100)], loud.stderr
    assert quiet.stderr == "", quiet.stderr
    assert "wbc run trot" in loud.stdout and "wbc run trot" not in quiet.stdout
    assert "wrote" in quiet.stdout
