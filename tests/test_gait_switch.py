"""Gait switches: the schedule ahead across a pending switch (wbc/gaits/scheduler.py), the MPC's contact
schedule and force bounds over it (wbc/mpc/planner.py), the robot-scaled preset of a switch
(LocomotionController.set_gait), the scenarios' ``[[gait_switch]]`` tables (wbc/scenario.py, wbc/run.py)
and the transitions in closed loop (MuJoCo's contact forces against the schedule derived here)."""

import math

import numpy as np
import pytest

from wbc.errors import ConfigError
from wbc.gaits.command import InfeasibleCommandError
from wbc.gaits.scheduler import GaitSchedule, GaitScheduler
from wbc.quadruped_control import LocomotionController
from wbc.run import simulate
from wbc.scenario import GaitSwitch, Scenario, load_scenario

TROT = (0.0, 0.5, 0.5, 0.0)
BOUND = (0.0, 0.0, 0.5, 0.5)
WALK = (0.0, 0.5, 0.75, 0.25)


def _stance(t, t0, T, d, offsets):
    """Stance flags of the gait (t0, T, d, offsets) at t, written out: ((t - t0) / T - o_i) mod 1 < d."""
    return tuple(((t - t0) / T - o) % 1.0 < d for o in offsets)


def _smooth(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * x * (10.0 + x * (6.0 * x - 15.0))


def _scale(robot) -> float:
    """The gait table's period scaling for ``robot`` (gaits.toml: sqrt(h_base / 0.3), at most 1.1), h_base
    the base frame's height at the standing configuration (Pinocchio, here)."""
    import pinocchio as pin

    q = robot.standing_configuration()
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    base = robot.profile.base_frame or robot.model.frames[2].name
    h = float(d.oMf[robot.model.getFrameId(base)].translation[2])
    return min(math.sqrt(max(h, 0.1) / 0.3), 1.1)


def test_scheduled_stance_follows_a_pending_switch():
    """Trot (T 0.5 s, d 0.6) -> walk (T 1.2 s, d 0.8) asked at 0.37 s: at 0.37 FL is in swing (phase
    0.74); the first instant with all four feet down is FL's touchdown at 0.5 s (trot phase 0), where
    the walk's phase 0 has every foot down too (phases 0, 0.5, 0.25, 0.75 < 0.8): the walk runs from
    0.5 s with t0 = 0.5. The schedule ahead, before the scheduler gets there, is that one."""
    s = GaitScheduler(GaitSchedule("trot", 0.5, 0.6, TROT))
    s.update(0.37)
    ts = s.set_gait(GaitSchedule("walk", 1.2, 0.8, WALK), 0.37)
    assert ts == pytest.approx(0.5, abs=1e-12)
    ts_grid = 0.3705 + 0.01 * np.arange(160)  # off the events (no flag on a rounding edge)
    for t in ts_grid:
        want = _stance(t, 0.0, 0.5, 0.6, TROT) if t < 0.5 else _stance(t, 0.5, 1.2, 0.8, WALK)
        assert s.scheduled_stance(float(t)) == want, t
    for t in ts_grid:  # and the scheduler, when it gets there, runs that schedule
        st = s.update(float(t))
        want = _stance(t, 0.0, 0.5, 0.6, TROT) if t < 0.5 else _stance(t, 0.5, 1.2, 0.8, WALK)
        assert tuple(st.scheduled.tolist()) == want, t


def test_switch_uses_the_robot_scaled_preset(go2):
    """``set_gait("bound")`` on go2 runs the bound the CLI gives go2 (``--gait bound``): the table's
    0.25 s, duty 0.4, scaled by sqrt(h_base / 0.3); on main it ran the scheduler's own bound preset
    (0.5 s, duty 0.6), and ``set_gait("gallop")`` was an unknown gait."""
    k = _scale(go2)
    for gait, T, d in (("bound", 0.25, 0.4), ("gallop", 0.25, 0.4), ("pronk", 0.3, 0.5)):
        ctl = LocomotionController(go2, gait="trot")
        ts = ctl.set_gait(gait, 0.2)
        ctl.scheduler.update(ts + 1e-6)
        sc = ctl.scheduler.schedule
        assert sc.name == gait and sc.duty == d and sc.period == pytest.approx(T * k, rel=1e-12)
        assert sc == LocomotionController(go2, gait=gait).scheduler.schedule
        # the new gait's late-touchdown extension: a third of its swing, at most half its stance
        assert ctl.scheduler.max_extension == pytest.approx(min(0.33 * (1 - d) * T * k, 0.5 * d * T * k))


def test_mpc_contact_schedule_and_force_bounds_across_a_switch(go2):
    """go2 trot -> bound asked at t = 1.0 s under the MPC (horizon 12 x 25 ms). The bound never has four
    feet down (front stance [0, 0.4], hind [0.5, 0.9] of its phase), so the switch falls to the next
    trot period boundary ts = 2 T_trot (1.056 s, inside the horizon) with the bound's phase 0 there.
    Step k's contact flags (midpoint t_m = t + (k + 1/2) dt) are the trot's before ts and the bound's
    after; its normal-force bound is the QP's ramp S(since / r) S(left / r) with since = ph T_b and
    left = (d - ph) T_b, except that a stance the foot was already in at ts (FR: a trot stance since
    ts - T_trot / 2) keeps its touchdown."""
    k = _scale(go2)
    Tt, Tb, db = 0.5 * k, 0.25 * k, 0.4
    ctl = LocomotionController(go2, gait="trot", planner="mpc")
    mpc, r = ctl.mpc, ctl.ramp
    t = 1.0
    st = ctl.scheduler.update(t)
    ts = ctl.set_gait("bound", t)
    assert ts == pytest.approx(2.0 * Tt, abs=1e-12)
    contact = mpc.contact_schedule(t, st.stance)
    scale = mpc.force_scale(t, contact)
    td_before = {0: ts, 1: ts - 0.5 * Tt}  # the front feet: FL touches down at ts, FR is down since
    n_after = 0
    for j in range(1, mpc.config.horizon):
        tm = t + (j + 0.5) * mpc.config.dt
        if tm < ts:
            assert tuple(contact[j]) == _stance(tm, 0.0, Tt, 0.6, TROT), j
            continue
        n_after += 1
        assert tuple(contact[j]) == _stance(tm, ts, Tb, db, BOUND), j
        for i in range(4):
            if not contact[j, i]:
                assert scale[j, i] == 0.0
                continue
            ph = ((tm - ts) / Tb - BOUND[i]) % 1.0
            since = ph * Tb if tm - ph * Tb > ts + 1e-9 else tm - td_before[i]
            want = _smooth(since / r) * _smooth((db - ph) * Tb / r)
            assert scale[j, i] == pytest.approx(want, abs=1e-9), (j, i)
    assert n_after == 10  # steps 2..11: t + 2.5 dt = 1.0625 s is the first midpoint past ts = 1.0557 s
    # blind to the pending switch (main), steps past ts kept the trot's diagonal pairs
    assert any(tuple(contact[j]) != _stance(t + (j + 0.5) * mpc.config.dt, 0.0, Tt, 0.6, TROT)
               for j in range(1, mpc.config.horizon))


# ---------------------------------------------------------------------------- scenario files
_HEAD = 'name = "x"\nrobot = "go2"\nduration = 10.0\n[gait]\nname = "trot"\nplanner = "mpc"\n'


def _scenario(tmp_path, body: str):
    p = tmp_path / "sw.toml"
    p.write_text(_HEAD + body)
    return load_scenario(str(p))


def test_gait_switch_tables_are_parsed(tmp_path):
    sc = _scenario(tmp_path, '[[gait_switch]]\ntime = 4.0\ngait = "bound"\ncommand = [1.0, 0.0, 0.2]\n'
                             '[[gait_switch]]\ntime = 7\ngait = "trot"\nperiod = 0.4\nduty = 0.5\n')
    assert sc.gait_switches == [GaitSwitch(4.0, "bound", None, None, (1.0, 0.0, 0.2)),
                                GaitSwitch(7.0, "trot", 0.4, 0.5, None)]
    assert load_scenario("trot").gait_switches == []


@pytest.mark.parametrize("body,match", [
    ('[[gait_switch]]\ntime = 4.0\ngait = "canter"\n', r"unknown gait 'canter'; known gaits: .*bound"),
    ('[[gait_switch]]\ntime = 12.0\ngait = "bound"\n', r"time must be inside the run \(0, 10\) s, got 12"),
    ('[[gait_switch]]\ntime = 0.0\ngait = "bound"\n', r"inside the run \(0, 10\) s, got 0"),
    ('[[gait_switch]]\ntime = 5.0\ngait = "bound"\n[[gait_switch]]\ntime = 4.0\ngait = "trot"\n',
     r"\[\[gait_switch\]\] 2: time must be after the previous switch's 5 s, got 4"),
    ('[[gait_switch]]\ntime = 4.0\n', r"needs 'gait'"),
    ('[[gait_switch]]\ntime = 4.0\ngait = "bound"\nspeed = 1.0\n', r"unknown keys \['speed'\]"),
    ('[[gait_switch]]\ntime = 4.0\ngait = "bound"\ncommand = [1.0, 0.0]\n', r"command must be \[vx, vy, wz\]"),
    ('[[gait_switch]]\ntime = 4.0\ngait = "bound"\nperiod = -0.2\n', r"period must be a finite number > 0"),
    ('[[gait_switch]]\ntime = 4.0\ngait = "walk"\nduty = 0.5\n', r"'walk' .* duty >= 0.75"),
    ('[[gait_switch]]\ntime = "4"\ngait = "bound"\n', r"time must be a finite number, got '4'"),
])
def test_bad_gait_switch_is_named(tmp_path, body, match):
    with pytest.raises(ConfigError, match=match):
        _scenario(tmp_path, body)


def test_bad_planner_is_named(tmp_path):
    p = tmp_path / "sw.toml"
    p.write_text(_HEAD.replace('"mpc"', '"pid"'))
    with pytest.raises(ConfigError, match=r"\[gait\] planner must be one of mpc, raibert, got 'pid'"):
        load_scenario(str(p))


def test_switch_beyond_the_run_is_refused():
    """``--duration`` shorter than a switch: refused before the run (not a switch silently dropped)."""
    with pytest.raises(ConfigError, match=r"\[\[gait_switch\]\] at 4 s \(bound\) is outside the run \(0, 3\) s"):
        simulate(load_scenario("trot_bound_trot"), duration=3.0, progress=False, write_files=False)


def test_switch_command_beyond_the_gait_is_refused():
    """A switch's command (its own, or the one in force) is checked against its gait like the first
    gait's, before the run: a switch to ``stand`` while the 0.5 m/s command holds, and a walk at 1 m/s
    (go2, MPC: a stance of 1.0 s needs a step beyond the leg's reach)."""
    sc = Scenario("x", robot="go2", gait="trot", planner="mpc", command=(0.5, 0.0, 0.0),
                  gait_switches=[GaitSwitch(1.0, "stand")])
    with pytest.raises(InfeasibleCommandError, match=r"\[\[gait_switch\]\] at 1 s \(stand\): gait 'stand' never"):
        simulate(sc, duration=2.0, progress=False, write_files=False)
    sc = Scenario("x", robot="go2", gait="trot", planner="mpc", command=(0.5, 0.0, 0.0),
                  gait_switches=[GaitSwitch(1.0, "walk", command=(1.0, 0.0, 0.0))])
    with pytest.raises(InfeasibleCommandError, match=r"\[\[gait_switch\]\] at 1 s \(walk\): .*at most [0-9.]+ m/s"):
        simulate(sc, duration=2.0, progress=False, write_files=False)


# ---------------------------------------------------------------------------- closed loop
def test_trot_to_pronk_in_closed_loop(go2):
    """go2 trots in place under the MPC and switches to a pronk asked at 1.0 s, 2.5 s in MuJoCo. At 1.0 s
    FL is in swing (trot phase 0.894); the next instant with four feet down is the trot's period
    boundary 2 T_trot, where the pronk's phase 0 has them all down: it runs from ts = 2 T_trot with
    t0 = ts. Its contact pattern, all four feet together with a flight of (1 - d) T, is realised by
    the plant: MuJoCo's contact flags against the pronk's flags derived here. Measured: 0.931 of the
    foot-ticks agree from ts + 0.3 s; 37 % of those ticks have all four feet in the air (the schedule's
    flight is 50 %: the feet touch down early), none in the trot before."""
    k = _scale(go2)
    Tt, Tp = 0.5 * k, 0.3 * k
    sc = Scenario("x", robot="go2", gait="trot", planner="mpc", duration=2.5,
                  gait_switches=[GaitSwitch(1.0, "pronk")])
    s = simulate(sc, progress=False, write_files=False, record=True)
    assert not s["fell"] and s["solver_failures"] == 0 and s["mpc"]["failures"] == 0
    (sw,) = s["gait_switches"]
    assert sw["gait"] == "pronk" and sw["effective_s"] == pytest.approx(2.0 * Tt, abs=1e-9)
    assert sw["period_s"] == pytest.approx(Tp, rel=1e-12)
    log = s["log"]
    T = log["t"]
    down = np.asarray(log["contact"], dtype=bool)  # the plant's contact flags per foot
    after = T >= sw["effective_s"] + 0.3
    want = np.array([_stance(t, sw["effective_s"], Tp, 0.5, (0.0, 0.0, 0.0, 0.0)) for t in T[after]])
    match = float(np.mean(down[after] == want))
    assert match > 0.85, match
    flight = ~down.any(axis=1)
    assert flight[after].mean() > 0.15, flight[after].mean()
    assert not flight[(T > 0.5) & (T < sw["effective_s"])].any()  # the trot has no flight phase


def test_a_switch_not_reached_is_superseded(go2):
    """Trot -> bound asked at 1.0 s waits for the trot's period boundary 2 T_trot = 1.056 s (the bound
    never has four feet down); a pronk asked at 1.02 s, before it, replaces it and takes effect there
    (FL is in swing at 1.02 s, trot phase 0.93; at 1.056 s all four are down, the pronk's phase 0 too)."""
    Tt = 0.5 * _scale(go2)
    sc = Scenario("x", robot="go2", gait="trot", planner="mpc", duration=1.3,
                  gait_switches=[GaitSwitch(1.0, "bound"), GaitSwitch(1.02, "pronk")])
    s = simulate(sc, progress=False, write_files=False)
    first, second = s["gait_switches"]
    assert first["superseded"] and first["effective_s"] == pytest.approx(2.0 * Tt, abs=1e-9)
    assert not second.get("superseded") and second["effective_s"] == pytest.approx(2.0 * Tt, abs=1e-9)
    assert [g["gait"] for g in s["segments"]] == ["trot", "pronk"]
    assert not s["fell"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["trot_bound_trot", "trot_stop"])
# not run here (the suite's 20 minutes; measured in benchmarks/RESULTS.md, "Gait transitions"):
# stand_trot_stand (at rest within 0.005 m/s), trot_pronk (in place; the 2.5 s trot -> pronk test
# above runs in the suite), trot_pace (a1: 0.730 / 0.753 m/s of 0.8)
def test_transition_scenarios_10s(name):
    """The shipped transition scenarios, 10 s each (benchmarks/RESULTS.md, "Gait transitions"): no fall,
    0 solver failures, each gait's mean speed within 15 % of its mean command (measured: at most 9.8 %
    off, go2's bound at 1.098 m/s; at rest within 0.005 m/s), and its contact pattern realised
    (measured: at least 0.856 of the foot-ticks agree, a1's trot)."""
    s = simulate(load_scenario(name), progress=False, write_files=False)
    assert not s["fell"] and s["solver_failures"] == 0
    assert all(not e.get("superseded") and e["effective_s"] < 10.0 for e in s["gait_switches"])
    for seg in s["segments"]:
        v, c = seg["mean_speed"]["vx"], seg["mean_command"]["vx"]
        assert abs(v - c) <= max(0.15 * abs(c), 0.02), seg
        assert abs(seg["mean_speed"]["vy"]) < 0.1, seg
        assert seg["contact_match"] > 0.8, seg
