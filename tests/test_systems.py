"""The systems runner (wbc.systems.runner.simulate_system, ``wbc run`` for the non-legged systems):
the run rules it shares with wbc.closed_loop.run_loop, and its input checks.

* a duration is checked against the system's own control step (the mobile manipulator's and the
  fixed wing's 10 ms, the multirotor's 1 ms), by ``check_duration``: a named ConfigError, never an
  empty log;
* the progress counts ticks (``duration / dt``, counted here by hand) as the legged runs' does;
* the summary has the legged runs' timing keys (``TIMING_KEYS``), the real-time factor the
  simulated time over the wall time;
* bad ``[gains]`` (an unknown key, a value that is no number, a radius of 0) are named ConfigErrors.
"""

from __future__ import annotations

import pytest

from wbc._toml import read_toml
from wbc.closed_loop import TIMING_KEYS
from wbc.errors import ConfigError
from wbc.scenario import scenario_path
from wbc.systems.runner import simulate_system


def _stack(name: str, **gains) -> dict:
    sc = read_toml(scenario_path(name))
    sc["gains"] = {**sc.get("gains", {}), **gains}
    return sc


@pytest.mark.parametrize("name, dt, duration", [("mobile_circle", 0.01, 0.005), ("mobile_reach", 0.01, 0.004),
                                                ("hover", 0.001, 0.0005)])
def test_a_duration_under_the_systems_control_step_is_refused(name, dt, duration):
    """(a mobile run of 5 ms had 0 ticks of 10 ms and stopped on an IndexError in its summary)"""
    with pytest.raises(ConfigError, match=rf"duration must be between one control step \({dt:g} s\) and 600 s, "
                                          rf"got {duration:g}"):
        simulate_system(_stack(name), duration=duration, progress=False)


def test_mobile_progress_counts_ticks_and_the_summary_has_the_timing_keys(capsys):
    s = simulate_system(_stack("mobile_circle"), duration=0.5, progress=True)
    err = capsys.readouterr().err
    assert "100% (50/50 ticks)" in err, err  # 0.5 s / 0.01 s
    assert set(TIMING_KEYS) <= set(s)
    assert {"median", "p90", "p99", "max"} <= set(s["step_time_us"]) and s["step_time_us"]["median"] > 0
    assert s["realtime_factor"] == pytest.approx(0.5 / s["wall_time_s"], rel=1e-12)
    assert s["duration_s"] == 0.5 and s["control_dt"] == 0.01


def test_a_multirotor_run_that_ends_before_a_waypoint_lists_only_the_steps_it_reached():
    """step_xyz's waypoints are at 0.5, 4.5 and 8.5 s: 0.7 s reaches the first (x from 0 to 1 m).
    (It stopped on a raw numpy ValueError: the step metrics of a window with no samples.)"""
    s = simulate_system(_stack("step_xyz"), duration=0.7, progress=False)
    assert [(st["axis"], st["t"], st["from"], st["to"]) for st in s["steps"]] == [("x", 0.5, 0.0, 1.0)]
    s = simulate_system(_stack("step_xyz"), duration=0.3, progress=False)
    assert s["steps"] == []


@pytest.mark.parametrize("name, gains, words", [
    ("mobile_circle", {"circle_radus": 2.0}, ["unknown [gains] keys ['circle_radus']", "circle_radius"]),
    ("mobile_circle", {"circle_radius": "big"}, ["circle_radius", "'big'"]),
    ("mobile_circle", {"circle_radius": 0.0}, ["circle_radius", "> 0", "0.0"]),
    ("mobile_circle", {"system": "multirotor"}, ["mobile manipulator", "'multirotor'"]),
    ("mobile_reach", {"target": [1.0, 2.0]}, ["target", "3 values", "got 2"]),
    ("hover", {"pos_kp": "stiff"}, ["pos_kp", "'stiff'"]),
    ("hover", {"waypoints": [[1.0, 0.0, 0.0, 1.0]]}, ["waypoint 0", "5 values", "got 4"]),
    ("hover", {"start": 1.0}, ["start", "size 3"]),
])
def test_bad_system_gains_are_named(name, gains, words):
    with pytest.raises(ConfigError) as exc:
        simulate_system(_stack(name, **gains), duration=0.01, progress=False)
    for w in words:
        assert w in str(exc.value), str(exc.value)
