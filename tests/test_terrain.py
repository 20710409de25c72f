"""Scenario terrain (wbc.terrain) in the MuJoCo plant, and walking it blind (wbc.gaits.touchdown).

The geoms are checked against MuJoCo's own ray cast (mj_ray) and against profiles written out by
hand here; bad ``[[terrain]]`` input is a named ConfigError; the swing's early and late touchdown
are checked on a hand-built contact sequence; a short closed loop climbs the 8 cm step.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import ConfigError, InputError
from wbc.gaits.touchdown import BlindTerrain, GroundEstimate
from wbc.quadruped_control import LocomotionController
from wbc.plants import MujocoPlant
from wbc.run import simulate
from wbc.scenario import load_scenario
from wbc.terrain import Slope, Stairs, Step, Terrain, parse_terrain

T15 = math.tan(math.radians(15.0))


def _mixed(x: float) -> float:
    """By hand: up 8 cm on [1, 2.5), 15 deg up on [3, 4), level, three 8 cm stairs down from 4.5
    (run 0.3)."""
    if x < 1.0:
        return 0.0
    if x < 2.5:
        return 0.08
    if x < 3.0:
        return 0.0
    if x < 4.0:
        return T15 * (x - 3.0)
    k = 0 if x < 4.5 else 1 if x < 4.8 else 2 if x < 5.1 else 3
    return T15 - 0.08 * k


def _trench(x: float) -> float:
    """By hand: 6 cm down on [1, 1.5) (the floor plane drops to -0.06)."""
    return -0.06 if 1.0 <= x < 1.5 else 0.0


CASES = {
    "mixed": (Terrain((Step(0.08, 1.0, 1.5), Slope(15.0, 3.0, 1.0), Stairs(-0.08, 0.3, 3, 4.5))), _mixed),
    "trench": (Terrain((Step(-0.06, 1.0, 0.5),)), _trench),
}


@pytest.fixture(scope="module")
def go2():
    return wbc.load_robot("go2")


@pytest.mark.parametrize("case", sorted(CASES))
def test_geoms_against_mj_ray_and_hand_profile(go2, case):
    """MuJoCo's ray cast down onto the plant's geoms finds the hand-written profile and
    Terrain.height at points 2 mm or more from every edge, in the band and outside it (floor)."""
    terrain, by_hand = CASES[case]
    plant = MujocoPlant(go2, terrain=terrain)
    m, d = plant.model, plant.data
    edges = np.array([e for f in terrain.features for e in f.edges()])
    xs = [x for x in np.arange(-0.5, 6.0, 0.0371) if np.min(np.abs(edges - x)) > 2e-3]
    gid = np.zeros(1, dtype=np.int32)
    for x in xs:
        for y in (1.0, -2.5, 4.9):  # clear of the robot (|y| < 0.3 at the origin)
            dist = mujoco.mj_ray(m, d, np.array([x, y, 3.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, gid)
            z_ray = 3.0 - dist
            # measured 6.7e-9 m on the slope (MuJoCo keeps mesh vertices in float32), 6e-17 on boxes
            assert z_ray == pytest.approx(by_hand(x), abs=5e-8), (x, y, m.geom(int(gid[0])).name)
            assert terrain.height(x, y) == pytest.approx(by_hand(x), abs=1e-12), (x, y)
    # outside the band (|y| > half_width) only the floor plane, at the lowest height
    floor = min(by_hand(x) for x in xs)
    dist = mujoco.mj_ray(m, d, np.array([1.2, 6.0, 3.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, gid)
    assert 3.0 - dist == pytest.approx(floor, abs=1e-9)
    assert terrain.height(1.2, 6.0) == pytest.approx(floor, abs=1e-12)


def test_height_function_vectorised():
    terrain, by_hand = CASES["mixed"]
    x = np.array([0.3, 1.7, 3.5, 4.6, 5.3])
    np.testing.assert_allclose(terrain.height(x, np.zeros(5)), [by_hand(v) for v in x], atol=1e-12)


@pytest.mark.parametrize("table, words", [
    ({"kind": "stairs", "rise": 0.08, "run": -0.3, "count": 4, "start": 1.0}, ["run", "> 0", "-0.3"]),
    ({"kind": "step", "height": float("nan"), "x": 1.0}, ["height", "finite", "nan"]),
    ({"kind": "ramp", "angle": 10, "start": 1, "length": 1}, ["kind", "'step'", "'ramp'"]),
    ({"kind": "slope", "angle": 15, "start": 1.0}, ["needs", "length"]),
    ({"kind": "slope", "angle": 60, "start": 1.0, "length": 1.0}, ["angle", "45", "60"]),
    ({"kind": "stairs", "rise": 0.08, "run": 0.3, "count": 2.5, "start": 1.0}, ["count", "whole", "2.5"]),
    ({"kind": "step", "height": 0.08, "x": 1.0, "width": 2.0}, ["unknown", "width"]),
    ({"kind": "step", "height": "high", "x": 1.0}, ["height", "number", "'high'"]),
])
def test_bad_terrain_is_named(table, words):
    with pytest.raises(ConfigError) as exc:
        parse_terrain([table], "t.toml")
    msg = str(exc.value)
    assert "t.toml" in msg and "[[terrain]] 0" in msg
    for w in words:
        assert w in msg, msg


def test_bad_terrain_in_a_scenario_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('name = "bad"\n[[terrain]]\nkind = "stairs"\nrise = 0.08\nrun = 0.0\ncount = 3\nstart = 1.0\n')
    with pytest.raises(ConfigError, match=r"bad.toml: \[\[terrain\]\] 0: .*run must be > 0, got 0"):
        load_scenario(str(p))
    with pytest.raises(InputError, match="terrain must be a wbc.terrain.Terrain"):
        MujocoPlant(wbc.load_robot("go2"), terrain=[{"kind": "step"}])


def test_terrain_under_the_start_feet_is_refused():
    with pytest.raises(ConfigError, match="starts on ground of height 0"):
        Terrain((Step(0.05, 0.0),)).check_start([(0.19, 0.1)])


def _flags(ctl, t: float) -> list[bool]:
    """The scheduled stance of every foot at t (the plant's flags on flat ground)."""
    sch = ctl.scheduler.schedule
    return list(sch.stance_at(((t - ctl.scheduler.t0) / sch.period) % 1.0))


def test_early_and_late_touchdown_on_a_hand_built_contact_sequence(go2):
    """FL swings from t_lo = 0.6 T (trot, T = 0.528 s); with contact at 0.45 s (progress 0.63,
    past the scheduler's 0.5 scuff window) it is a stance foot from that tick (no swing task, in
    the contact set) and its ground height is where its frame was then, less the radius, from
    Pinocchio's own kinematics of the measured configuration (here the base 5 cm higher, as on a
    step). The next swing aims at that ground; without contact at its end it keeps descending at
    the descent speed (hand-integrated below) and is forced into stance after the extension."""
    ctl = LocomotionController(go2, gait="trot", terrain=BlindTerrain(descent_speed=0.5, extrapolate=False))
    T = ctl.scheduler.schedule.period
    sw = ctl.scheduler.schedule.swing_duration
    ext = ctl.scheduler.max_extension
    assert ext == pytest.approx(0.5 * 0.6 * T)  # default: half the stance
    q0 = go2.standing_configuration()
    v0 = np.zeros(go2.nv)
    t_td = 0.45
    q_td = q0.copy()
    q_td[2] += 0.05
    dt = 1e-3
    k = 0
    while k * dt <= t_td + 1e-9:
        t = k * dt
        flags = _flags(ctl, t)
        flags[0] = t >= t_td - 1e-9 or t < 0.6 * T  # FL: down until lift-off, then touches at t_td
        q = q_td if t >= t_td - 1e-9 else q0
        go2.update(q, v0)
        ctl.plan(t, flags)
        if 0.6 * T + dt < t < t_td - 1e-9:
            assert ctl.in_swing[0]
        k += 1
    assert not ctl.in_swing[0] and ctl._active_mask & 1
    assert all(tk.name != "swing:" + ctl.feet[0] for lvl in ctl.stack.levels for tk in lvl.tasks)
    d = go2.model.createData()
    pin.framesForwardKinematics(go2.model, d, q_td)
    z_foot = d.oMf[go2.model.getFrameId(ctl.feet[0])].translation[2]
    r = go2.profile.foot_radius
    assert ctl.ground.foot_z[0] == pytest.approx(z_foot - r, abs=1e-12)
    assert ctl.ground.foot_z[0] == pytest.approx(0.05, abs=2e-3)  # standing feet touch z = 0
    # the next swing of FL (lift-off at T + 0.6 T) aims at the ground it found, touchdown_depth below
    t_lo = T + 0.6 * T
    t_end = t_lo + sw
    z_end = None
    while k * dt < t_end + ext + 0.01:
        t = k * dt
        flags = _flags(ctl, t)
        flags[0] = t < t_lo  # never touches again
        go2.update(q_td, v0)
        ctl.plan(t, flags)
        if ctl.in_swing[0] and z_end is None:
            z_end = ctl.trajs[0].p_end[2]
            assert z_end == pytest.approx(z_foot - ctl.touchdown_depth, abs=1e-12)
        tau = t - t_end
        if 0.03 < tau < ext - 0.002:  # late: still a swing, the target below z_end at the descent speed
            assert ctl.in_swing[0]
            vd, tr = 0.5, ctl.trajs[0].descent_ramp
            z_hand = z_end - vd * (0.5 * tr + (tau - tr))
            assert ctl.swing[0].target[2] == pytest.approx(z_hand, abs=2e-3 * vd)
        if tau > ext + 0.002:  # the bounded extension is over: a stance foot
            assert not ctl.in_swing[0]
        k += 1
    assert z_end is not None


def test_ground_estimate_by_hand():
    """Front feet touch down 10 cm higher and 10 cm ahead: the touchdown plane's slope along the
    heading is cov(d, z) / var(d) = 0.2 (d = x: 0.3, 0.3, -0.2, -0.2; z: 0.1, 0.1, 0, 0); a
    foothold far from every touchdown is planned on that slope from the foot's own touchdown,
    one within memory_radius at the remembered height; the base filters settle on the mean
    height 0.05 and the pitch -atan(0.2)."""
    r = 0.02
    g = GroundEstimate(BlindTerrain(), r, [(0.2, 0.1), (0.2, -0.1), (-0.2, 0.1), (-0.2, -0.1)])
    g.touchdown(0, (0.3, 0.1, 0.1 + r))
    g.touchdown(1, (0.3, -0.1, 0.1 + r))
    for k in range(2001):
        off = g.base_offset(k * 1e-3, 0.0)
    assert off.dz == pytest.approx(0.05, abs=1e-7)  # critically damped, tau 0.1 s: e^-20 21 = 4e-8
    assert off.pitch == pytest.approx(-math.atan(0.2), abs=1e-7)
    assert g.ground_at(0.5, 0.1, 0) == pytest.approx(0.1 + 0.2 * 0.2, abs=1e-12)
    assert g.ground_at(0.32, 0.11, 2) == pytest.approx(0.1, abs=1e-12)  # where FL found it
    R = g.rotation(0.0)
    np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(0.0, off.pitch, 0.0), atol=1e-12)


def test_closed_loop_climbs_the_step_without_falling():
    """3 s of terrain_step on go2 (0.5 m/s): the front feet reach the 8 cm platform (x >= 1.0 m)
    and the base rises with them; it does not fall and every QP solves."""
    s = simulate(load_scenario("terrain_step"), robot_name="go2", duration=3.0, progress=False,
                 write_files=False)
    assert not s["fell"]
    assert s["solver_failures"] == 0
    assert s["distance_m"] > 1.2  # measured 1.37: the front feet (0.19 m ahead) are on the platform
    assert s["base_height"]["max"] > 0.334 + 0.03  # measured 0.37 (standing 0.334)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["terrain_step", "terrain_slope", "terrain_stairs"])
def test_terrain_scenarios_10s(name):
    s = simulate(load_scenario(name), robot_name="go2", duration=10.0, progress=False, write_files=False)
    assert not s["fell"]
    assert s["solver_failures"] == 0
    assert s["mean_speed"]["vx"] == pytest.approx(0.5, rel=0.1)


def test_describe_round_trips():
    terrain, _ = CASES["mixed"]
    again = parse_terrain(terrain.describe(), "x")
    assert again == terrain


def test_contact_normals_of_tread_and_riser(go2):
    """The front feet (spheres at x = 0.173 m, r = 0.022) overlap the riser of a step at x = 0.19:
    each has a contact whose normal into the foot is -x (the riser's face), and every foot one whose
    normal is +z (the floor), as the geometry says."""
    plant = MujocoPlant(go2, terrain=Terrain((Step(0.08, 0.19),)))
    hits = plant.contact_normals()
    feet = go2.profile.feet
    for f in feet[:2]:
        ns = [n for foot, n, _ in hits if foot == f]
        assert any(np.allclose(n, [-1.0, 0.0, 0.0], atol=1e-9) for n in ns), (f, ns)
    for f in feet:
        ns = [n for foot, n, _ in hits if foot == f]
        assert any(np.allclose(n, [0.0, 0.0, 1.0], atol=1e-9) for n in ns), (f, ns)
