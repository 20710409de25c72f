"""wbc sweep: spec expansion and validation, the results table, the report, and sweeps on Ray
(local, a loopback cluster, a killed worker, a run past its time limit, Ctrl-C and --resume).

The Ray tests are ``slow`` (each starts Ray, ~5 s, and simulates a few seconds on 2 workers).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from wbc.errors import ConfigError
from wbc.sweep.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]
pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")


def _spec(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _env() -> dict[str, str]:
    """The environment of a subprocess sweep / ray start: this checkout first on the path (Ray
    workers inherit it, so they import this wbc)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _sweep_cli(*args: str) -> int:
    from wbc.sweep.__main__ import main

    return main([str(a) for a in args])


def _rows(out: Path) -> list[dict]:
    return pq.read_table(out / "runs.parquet").to_pylist()


# ---------------------------------------------------------------------------------------------
# specs (no Ray)


def test_grid_and_random_axes_expand_to_the_product_in_file_order(tmp_path):
    p = _spec(tmp_path, """
scenario = "trot"
duration = 2.0
sample_seed = 3
[base]
push_time = 0.5
[axes.push_size]
values = [0.2, 0.5]
[axes.push_direction]
range = [0.0, 240.0]
num = 3
[axes.payload_mass]
range = [0.1, 0.4]
count = 2
[axes.latency_ticks]
range = [0, 3]
count = 2
[axes.gains.base_kp]
values = [80.0]
""")
    s = load_spec(p)
    assert [a.name for a in s.axes] == ["push_size", "push_direction", "payload_mass", "latency_ticks", "gains.base_kp"]
    assert s.axes[1].values == (0.0, 120.0, 240.0)
    # the random draws: numpy's generator seeded with sample_seed, one stream in file order
    rng = np.random.default_rng(3)
    masses = rng.uniform(0.1, 0.4, size=2)
    ticks = rng.integers(0, 3, size=2, endpoint=True)
    assert s.axes[2].values == tuple(masses) and s.axes[2].kind == "random"
    assert s.axes[3].values == tuple(int(t) for t in ticks)
    assert len(s.runs) == 2 * 3 * 2 * 2 * 1
    # product order: the last axis varies fastest
    r = s.runs[5]  # indices (0, 1, 0, 1, 0)
    assert (r.params["push_size"], r.params["push_direction"], r.params["payload_mass"], r.params["latency_ticks"]) \
        == (0.2, 120.0, masses[0], int(ticks[1]))
    # defaults and [base]: the scenario's command (trot: 0.3 m/s), the push time, gains named
    assert r.params["command_vx"] == 0.3 and r.params["push_time"] == 0.5 and r.params["gains.base_kp"] == 80.0
    assert r.params["duration"] == 2.0 and r.params["robot"] == "solo12" and r.params["ground_friction"] is None
    assert load_spec(p).fingerprint() == s.fingerprint()  # same file: same runs (resume relies on it)


def test_push_of_a_run_is_size_times_the_direction_in_the_world_plane(tmp_path):
    from wbc.sweep.spec import perturbations

    s = load_spec(_spec(tmp_path, """
scenario = "trot"
duration = 1.0
[base]
push_time = 0.4
[axes.push_size]
values = [0.0, 0.5]
[axes.push_direction]
values = [135.0]
"""))
    assert perturbations(s.runs[0].params).pushes == ()
    (push,) = perturbations(s.runs[1].params).pushes
    assert push.time == 0.4
    np.testing.assert_allclose(push.velocity, (-0.5 / math.sqrt(2), 0.5 / math.sqrt(2), 0.0), atol=1e-15)


@pytest.mark.parametrize("body, axis, key, words", [
    ("[axes.push_sise]\nvalues = [1.0]", "push_sise", None, "unknown axis 'push_sise'; did you mean 'push_size'"),
    ("[axes.payload_mass]\nrange = [1.0, 0.5]\ncount = 3", "payload_mass", "range", "empty range [1, 0.5]"),
    ("[axes.push_size]\nvalues = []", "push_size", "values", "empty list"),
    ("[axes.motor_strength]\nrange = [0.5, 1.0]\nnum = 0", "motor_strength", "num", "empty range"),
    ("[axes.ground_friction]\nrange = [0.5, 0.5]\ncount = 4", "ground_friction", "range", "empty range"),
    ("[axes.robot]\nvalues = [\"solo12\", \"panda\"]", "robot", "values", "robot 'panda' cannot run scenario 'trot'"),
    ("[axes.robot]\nvalues = [\"nosuchbot\"]", "robot", "values", "unknown robot 'nosuchbot'"),
    ("[axes.gains.base_kpp]\nvalues = [1.0]", "gains.base_kpp", None, "unknown axis"),
    ("[axes.link_mass_scale]\nvalues = [1.0, -0.5]", "link_mass_scale", "values", "must be > 0"),
    ("[axes.seed]\nrange = [0, 2]\ncount = 2\nnum = 2", "seed", "range", "exactly one of 'num'"),
    ("[axes.push_size]\nvalue = [0.1]", "push_size", "value", "unknown keys"),
    ("[axes.terrain_step]\nvalues = [0.1, -0.9]", "terrain_step", "values", "within +-0.5"),
    ("[axes.duration]\nvalues = [0.0005]", "duration", "values", "must be >= 0.001"),
])
def test_bad_axes_name_the_file_the_axis_and_the_key(tmp_path, body, axis, key, words):
    p = _spec(tmp_path, f'scenario = "trot"\nduration = 1.0\n{body}\n')
    with pytest.raises(ConfigError) as e:
        load_spec(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: axis {axis!r}"), msg
    if key is not None:
        assert f"key {key!r}" in msg, msg
    assert words in msg, msg


@pytest.mark.parametrize("body, key, words", [
    ("time_limit = -5.0", "time_limit", "must be positive"),
    ("time_limit = 0", "time_limit", "must be positive"),
    ("duration = -1.0", "duration", "must be positive"),
    ("axis = 1", "axis", "unknown top-level keys"),
    ("[base]\nrobot = \"ur5\"", "robot", "robot 'ur5' cannot run scenario 'trot'"),
    ("[base]\npush_size = 0.5\npush_time = 3.0", "push_time", "not inside the run"),
    ("[base]\nmotor = 1.0", "motor", "unknown parameter 'motor'"),
])
def test_bad_top_level_and_base_values_name_the_file_and_the_key(tmp_path, body, key, words):
    dur = "" if body.startswith("duration") else "duration = 1.0\n"
    p = _spec(tmp_path, f'scenario = "trot"\n{dur}{body}\n')
    with pytest.raises(ConfigError) as e:
        load_spec(p)
    msg = str(e.value)
    assert msg.startswith(str(p)) and f"key {key!r}" in msg and words in msg, msg


def test_bad_scenario_is_named(tmp_path):
    for body, words in (('scenario = "trott"', "unknown stack 'trott'"), ('scenario = "reach"', "IK task stack"),
                        ("duration = 1.0", "needs scenario")):
        with pytest.raises(ConfigError, match=words) as e:
            load_spec(_spec(tmp_path, body + "\n"))
        assert "key 'scenario'" in str(e.value)


def test_shipped_specs_expand():
    pr = load_spec(ROOT / "sweeps" / "push_recovery.toml")
    assert len(pr.runs) == 5 * 8 * 3 and pr.duration == 3.0
    assert {r.params["robot"] for r in pr.runs} == {"solo12"}
    assert sorted({r.params["push_direction"] for r in pr.runs}) == [45.0 * k for k in range(8)]
    mv = load_spec(ROOT / "sweeps" / "model_variation.toml")
    assert len(mv.runs) == 3 * 3 * 4 * 2
    assert all(0.8 <= r.params["link_mass_scale"] < 1.2 and 0.3 <= r.params["ground_friction"] < 1.0 for r in mv.runs)


def test_push_map_is_the_size_up_to_which_every_run_survived():
    from wbc.sweep.report import push_map

    # direction 0: 0.2 ok, 0.4 one seed of two fell, 0.6 ok -> 0.2; direction 90: all ok -> 0.6;
    # direction 180: 0.2 fell -> 0; an errored run is not a survival
    runs = [(0, 0.2, "ok", False), (0, 0.2, "ok", False), (0, 0.4, "ok", True), (0, 0.4, "ok", False),
            (0, 0.6, "ok", False), (90, 0.2, "ok", False), (90, 0.4, "ok", False), (90, 0.6, "ok", False),
            (180, 0.2, "ok", True), (180, 0.4, "ok", False), (270, 0.2, "ok", False), (270, 0.4, "timeout", None)]
    cols = {"push_direction": [r[0] for r in runs], "push_size": [r[1] for r in runs],
            "status": [r[2] for r in runs], "fell": [r[3] for r in runs]}
    pm = push_map(cols)
    assert {d: v["largest"] for d, v in pm.items()} == {0.0: 0.2, 90.0: 0.6, 180.0: 0.0, 270.0: 0.2}
    assert pm[0.0]["rate"] == {0.2: 1.0, 0.4: 0.5, 0.6: 1.0}


def test_without_ray_the_command_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    assert _sweep_cli(ROOT / "sweeps" / "push_recovery.toml", "--out", tmp_path / "o") == 2
    err = capsys.readouterr().err
    assert 'pip install ".[sweep]"' in err and "ray" in err
    assert not (tmp_path / "o").exists()


def test_sweep_subcommand_plugs_into_a_parent_parser():
    import argparse

    from wbc.sweep.cli import add_parser

    ap = argparse.ArgumentParser(prog="wbc")
    add_parser(ap.add_subparsers(dest="cmd"))
    a = ap.parse_args(["sweep", "s.toml", "--workers", "2", "--resume", "--record"])
    assert (a.cmd, a.spec, a.workers, a.address, a.resume, a.record) == ("sweep", Path("s.toml"), 2, None, True, True)
    assert ap.parse_args(["sweep", "s.toml", "--address", "10.0.0.1:6379"]).address == "10.0.0.1:6379"
    for bad in (["--workers", "2", "--address", "auto"], ["--workers", "0"], ["--address", "nohost"]):
        with pytest.raises(SystemExit):
            ap.parse_args(["sweep", "s.toml", *bad])


def test_two_sweeps_into_one_folder_are_refused(tmp_path):
    from wbc.sweep.results import ResultStore

    s = load_spec(ROOT / "sweeps" / "push_recovery.toml")
    a = ResultStore(tmp_path / "o", s, resume=False)
    try:
        with pytest.raises(ConfigError, match=r"in use by another sweep \(pid \d+ on"):
            ResultStore(tmp_path / "o", s, resume=True)
    finally:
        a.close()
    ResultStore(tmp_path / "o", s, resume=False).close()  # the lock went with the first store


def test_an_unreachable_cluster_address_is_a_clear_error(tmp_path, capsys):
    pytest.importorskip("ray")
    port = _free_port()  # bound, then closed: nothing listens there
    spec = _spec(tmp_path, 'scenario = "trot"\nduration = 0.2\n')
    assert _sweep_cli(spec, "--address", f"127.0.0.1:{port}", "--out", tmp_path / "o") == 2
    assert f"cannot reach the Ray cluster at 127.0.0.1:{port}" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# sweeps on Ray

PUSH6 = """
name = "push6"
scenario = "trot"
duration = 2.0
time_limit = 300.0
[base]
robot = "solo12"
push_time = 0.8
[axes.push_size]
values = [0.2, 1.6]
[axes.push_direction]
values = [0.0, 120.0, 240.0]
"""


@pytest.mark.slow
def test_six_run_push_sweep_on_local_ray_writes_the_table_and_the_plot(tmp_path):
    from PIL import Image

    from wbc.sweep.report import push_map

    out = tmp_path / "out"
    assert _sweep_cli(_spec(tmp_path, PUSH6), "--workers", "2", "--out", out, "--quiet") == 0
    rows = _rows(out)
    assert [r["run"] for r in rows] == list(range(6))
    assert {(r["push_size"], r["push_direction"]) for r in rows} == {(s, d) for s in (0.2, 1.6) for d in (0.0, 120.0, 240.0)}
    for r in rows:
        assert r["status"] == "ok" and r["error"] == "" and r["session"] == 1 and r["wall_time_s"] > 0
        assert r["robot"] == "solo12" and r["command_vx"] == 0.3 and r["duration"] == 2.0
        # the summary columns are consistent with each other
        assert r["speed_error"] == pytest.approx(math.hypot(r["mean_vx"] - r["command_vx"], r["mean_vy"] - r["command_vy"]))
        assert r["base_height_min"] <= r["base_height_settled_min"] <= r["base_height_settled_max"] <= r["base_height_max"]
        if r["fell"]:
            assert r["sim_duration_s"] < 2.0
        else:
            assert r["sim_duration_s"] == pytest.approx(2.0)
    # a 0.2 m/s push is well inside what the trot absorbs (trot_push survives 0.3 m/s every 2 s)
    assert not any(r["fell"] for r in rows if r["push_size"] == 0.2)
    # the polar map, from the rows directly: 0.2 always survived, so 1.6 if that survived too
    cols = pq.read_table(out / "runs.parquet").to_pydict()
    pm = push_map(cols)
    for d in (0.0, 120.0, 240.0):
        big = [r for r in rows if r["push_direction"] == d and r["push_size"] == 1.6]
        assert pm[d]["largest"] == (0.2 if big[0]["fell"] else 1.6)
        assert pm[d]["rate"] == {0.2: 1.0, 1.6: 0.0 if big[0]["fell"] else 1.0}
    img = np.asarray(Image.open(out / "plots.png").convert("L"))
    assert img.shape[0] >= 400 and img.shape[1] >= 1000 and img.std() > 10  # drawn, not blank
    assert not (out / ".sweep.lock.tmp").exists() and not (out / "runs.parquet.tmp").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop_group(proc: subprocess.Popen, grace: float = 20.0) -> None:
    """SIGTERM the process group we started (ray start --block and the Ray processes it spawned),
    then SIGKILL what is left after ``grace`` seconds."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    try:
        proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


@pytest.mark.slow
def test_sweep_joins_a_ray_cluster_on_loopback(tmp_path):
    port = _free_port()
    log = open(tmp_path / "ray.log", "w")
    head = subprocess.Popen(["ray" if not (Path(sys.executable).parent / "ray").exists()
                             else str(Path(sys.executable).parent / "ray"), "start", "--head",
                             "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=2",
                             "--include-dashboard=false", "--disable-usage-stats", "--block"],
                            stdout=log, stderr=subprocess.STDOUT, env=_env(), start_new_session=True)
    try:
        t0 = time.monotonic()
        while "Ray runtime started" not in (tmp_path / "ray.log").read_text():
            assert head.poll() is None, (tmp_path / "ray.log").read_text()
            assert time.monotonic() - t0 < 180, "ray start --head did not come up"
            time.sleep(0.5)
        spec = _spec(tmp_path, """
scenario = "trot"
duration = 0.3
[axes.seed]
values = [0, 1]
""")
        out = tmp_path / "out"
        assert _sweep_cli(spec, "--address", f"127.0.0.1:{port}", "--out", out, "--record", "--quiet") == 0
        rows = _rows(out)
        assert [r["status"] for r in rows] == ["ok", "ok"] and [r["seed"] for r in rows] == [0, 1]
        # the per-tick records: one row per 1 ms tick, unit base quaternions, one contact flag per foot
        rec = pq.read_table(out / rows[1]["record_file"]).to_pydict()
        n = len(rec["t"])
        assert n == 300
        np.testing.assert_allclose(rec["t"], np.arange(n) * 1e-3, atol=1e-12)
        quat = np.array([rec[f"q{i}"] for i in range(3, 7)])
        np.testing.assert_allclose(np.linalg.norm(quat, axis=0), 1.0, atol=1e-9)
        assert {k for k in rec if k.startswith("contact_")} == {f"contact_{f}" for f in ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT")}
        assert sum(1 for k in rec if k.startswith("tau")) == 12 and sum(1 for k in rec if k.startswith("q")) == 19
        assert all(isinstance(x, bool) for x in rec["contact_FL_FOOT"]) and rec["command_vx"][-1] == pytest.approx(0.3)
    finally:
        _stop_group(head)
        log.close()


def _sweep_process(spec: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "wbc.sweep", str(spec), "--workers", "2", "--out", str(out),
                             "--quiet", *extra], env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _wait_rows(out: Path, n: int, proc: subprocess.Popen, timeout: float = 240.0) -> list[dict]:
    t0 = time.monotonic()
    while True:
        if (out / "runs.parquet").exists():
            rows = _rows(out)
            if len(rows) >= n:
                return rows
        if proc.poll() is not None:
            raise AssertionError(f"the sweep ended early ({proc.returncode}): {proc.communicate()}")
        assert time.monotonic() - t0 < timeout, "watchdog: the sweep made no progress"
        time.sleep(0.2)


def _task_workers(pid: int) -> list:
    """The Ray worker processes of the sweep ``pid`` (its descendants) running a run."""
    import psutil

    out = []
    for c in psutil.Process(pid).children(recursive=True):
        try:
            if c.cmdline() and c.cmdline()[0].startswith("ray::execute_run"):
                out.append(c)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.mark.slow
def test_killed_worker_and_run_past_its_limit_are_recorded_and_the_rest_finish(tmp_path):
    # runs 1 and 2 simulate 600 s (the longest a run may be: at 0.1-0.3 ms of wall time per 1 ms tick
    # that is 60-180 s, far more than the 30 s wall limit however fast the controller gets; 60 s runs
    # once finished inside the limit); runs 0 and 3 0.2 s. One of the long runs' workers is killed; the
    # other long run is stopped at its limit.
    spec = _spec(tmp_path, """
scenario = "trot"
time_limit = 30.0
[axes.duration]
values = [0.2, 600.0, 600.0, 0.2]
""")
    out = tmp_path / "out"
    proc = _sweep_process(spec, out)
    try:
        _wait_rows(out, 1, proc)
        t0 = time.monotonic()
        while len(_task_workers(proc.pid)) < 2:  # both long runs in flight
            assert time.monotonic() - t0 < 60 and proc.poll() is None, "watchdog: the long runs did not start"
            time.sleep(0.2)
        _task_workers(proc.pid)[0].kill()
        _, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err  # some runs failed
    rows = _rows(out)
    by = {r["run"]: r for r in rows}
    assert sorted(by) == [0, 1, 2, 3]
    assert by[0]["status"] == by[3]["status"] == "ok" and by[3]["sim_duration_s"] == pytest.approx(0.2)
    assert sorted([by[1]["status"], by[2]["status"]]) == ["timeout", "worker_died"]
    dead = by[1] if by[1]["status"] == "worker_died" else by[2]
    late = by[2] if dead is by[1] else by[1]
    assert "WorkerCrashedError" in dead["error"] and dead["fell"] is None
    assert "time limit of 30 s" in late["error"] and late["wall_time_s"] >= 30.0
    assert "worker_died" in err and "timeout" in err


@pytest.mark.slow
def test_ctrl_c_keeps_finished_runs_and_resume_runs_only_the_rest(tmp_path):
    spec = _spec(tmp_path, """
name = "resumable"
scenario = "trot"
time_limit = 300.0
[axes.duration]
values = [0.2, 0.2, 20.0, 20.0]
""")
    out = tmp_path / "out"
    proc = _sweep_process(spec, out)
    try:
        # the 20 s runs take many seconds of wall time (1.5 s runs could finish before the signal once
        # the controller got faster, and 10 s ones once the plant's calls did: the CI clone's run of
        # 2026-12-18 ended with 0, not 130), so the interrupt comes while they are in flight
        first = _wait_rows(out, 2, proc)
        # a second sweep into the same folder while the first runs: refused, nothing touched
        second = subprocess.run([sys.executable, "-m", "wbc.sweep", str(spec), "--out", str(out), "--resume"],
                                env=_env(), capture_output=True, text=True, timeout=120)
        assert second.returncode == 2 and "in use by another sweep" in second.stderr, second.stderr
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "rerun with --resume" in err
    kept = {r["run"]: r for r in _rows(out)}
    assert len(kept) in (2, 3) and {r["run"] for r in first} <= set(kept)
    assert all(r["status"] == "ok" and r["session"] == 1 for r in kept.values())
    # without --resume: refused; with it: only the missing runs, in a second session
    assert _sweep_cli(spec, "--out", out, "--quiet") == 2
    assert _sweep_cli(spec, "--out", out, "--resume", "--workers", "2", "--quiet") == 0
    rows = _rows(out)
    assert [r["run"] for r in rows] == [0, 1, 2, 3]
    for r in rows:
        if r["run"] in kept:
            assert r == kept[r["run"]]  # untouched, session 1
        else:
            assert r["session"] == 2 and r["status"] == "ok"
    # another spec into the folder: refused even with --resume
    other = _spec(tmp_path, spec.read_text().replace("20.0, 20.0", "20.0, 1.0"), "other.toml")
    assert _sweep_cli(other, "--out", out, "--resume", "--quiet") == 2
