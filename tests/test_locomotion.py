"""LocomotionController closed loop in MuJoCo: trot, walk (crawl), turn and pushes on solo12 / go2 / anymal_c.

Acceptance: no fall, mean forward speed (after the first second) within 20 % of the command, base
height inside a 3 cm band (after the first 0.5 s), yaw rate within 20 % for the turns. The measured
numbers are in the assertion messages.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import ConfigError
from wbc.locomotion import LocomotionController
from wbc.plants import MujocoPlant

DT = 1e-3


def _run(name, gait="trot", vx=0.0, wz=0.0, duration=10.0, push=None, push_every=2.0, **kw):
    robot = wbc.load_robot(name)
    plant = MujocoPlant(robot)
    ctl = LocomotionController(robot, gait=gait, dt=DT, **kw)
    q = robot.standing_configuration()
    plant.reset(q)
    ctl.set_command(vx, 0.0, wz)
    n = int(round(duration / DT))
    k_push = int(round(push_every / DT))
    xy = np.zeros((n, 2))
    yaw = np.zeros(n)
    h = np.zeros(n)
    statuses = {"solved": 0, "degraded": 0, "failed": 0}
    fell = None
    k = 0
    for k in range(n):
        q, v = plant.state()
        cf = plant.foot_in_contact()
        out = ctl.compute(k * DT, q, v, [cf[f] for f in robot.profile.feet])
        statuses[out.status] += 1
        if push is not None and k > 0 and k % k_push == 0:
            plant.apply_base_impulse(push)
        plant.step(out.tau)
        R = pin.Quaternion(np.asarray(q[3:7])).toRotationMatrix()
        rpy = pin.rpy.matrixToRpy(R)
        xy[k], yaw[k], h[k] = q[:2], rpy[2], q[2]
        if q[2] < 0.6 * ctl.base_height or abs(rpy[0]) > 0.8 or abs(rpy[1]) > 0.8:
            fell = k * DT
            break
    m = k + 1
    i0 = min(int(1.0 / DT), m - 2)
    d = np.diff(xy[i0:m], axis=0)
    yw = yaw[i0 + 1:m]
    span = (m - 1 - i0) * DT
    speed = float((d[:, 0] * np.cos(yw) + d[:, 1] * np.sin(yw)).sum() / span)
    yaw_u = np.unwrap(yaw[:m])
    yaw_rate = float((yaw_u[-1] - yaw_u[i0]) / span)
    hh = h[int(0.5 / DT):m]
    band = float(hh.max() - hh.min()) if hh.size else float("nan")
    return dict(fell=fell, speed=speed, yaw_rate=yaw_rate, band=band, hmin=float(hh.min()) if hh.size else 0.0,
                hmax=float(hh.max()) if hh.size else 0.0, statuses=statuses, y=float(xy[m - 1, 1]))


def _check(res, vx=0.0, wz=0.0, band=0.03):
    msg = (f"fell at {res['fell']}, speed {res['speed']:.3f} m/s (cmd {vx}), yaw rate {res['yaw_rate']:.3f} "
           f"rad/s (cmd {wz}), height band {res['band'] * 100:.2f} cm [{res['hmin']:.3f}, {res['hmax']:.3f}], "
           f"status {res['statuses']}")
    assert res["fell"] is None, msg
    assert res["statuses"]["failed"] == 0, msg
    if vx:
        assert abs(res["speed"] - vx) <= 0.2 * abs(vx), msg
    else:
        assert abs(res["speed"]) < 0.05, msg
    if wz:
        assert abs(res["yaw_rate"] - wz) <= 0.2 * abs(wz), msg
    assert res["band"] <= band, msg
    return msg


def test_config_errors():
    robot = wbc.load_robot("solo12")
    with pytest.raises(ConfigError):
        LocomotionController(robot, mode="weighted")
    with pytest.raises(ConfigError):
        LocomotionController(robot, priority_levels=4)
    ctl = LocomotionController(robot)
    assert ctl.mode == "priority" and ctl.priority_levels == 2
    assert ctl.swing_height <= 0.08 + 1e-12


@pytest.mark.slow
@pytest.mark.parametrize("name, vx", [("solo12", 0.3), ("go2", 0.5), ("anymal_c", 0.5)])
def test_trot_forward_10s(name, vx):
    _check(_run(name, "trot", vx=vx, duration=10.0), vx=vx)


@pytest.mark.slow
@pytest.mark.parametrize("name, vx", [("solo12", 0.3), ("go2", 0.5)])
def test_walk_forward(name, vx):
    _check(_run(name, "walk", vx=vx, duration=8.0), vx=vx)


@pytest.mark.slow
@pytest.mark.parametrize("name, vx", [("solo12", 0.0), ("go2", 0.3)])
def test_trot_turn(name, vx):
    _check(_run(name, "trot", vx=vx, wz=0.5, duration=8.0), vx=vx, wz=0.5)


@pytest.mark.slow
@pytest.mark.parametrize("name, vx", [("solo12", 0.3), ("go2", 0.5)])
def test_trot_lateral_pushes(name, vx):
    res = _run(name, "trot", vx=vx, duration=10.0, push=[0.0, 0.3, 0.0], push_every=2.0)
    msg = _check(res, vx=vx)
    assert abs(res["y"]) < 0.1, f"lateral drift {res['y']:.3f} m; {msg}"


@pytest.mark.slow
def test_trot_equal_mode():
    _check(_run("solo12", "trot", vx=0.3, duration=6.0, mode="equal"), vx=0.3)


@pytest.mark.slow
def test_trot_three_level_priority_in_place():
    # the 3-level hierarchy (base, then swing feet, then posture) trots in place
    _check(_run("solo12", "trot", vx=0.0, duration=3.0, priority_levels=3))


# ------------------------------------------------------------------ standing manoeuvres (issue 5)
def _scenario(name, robot=None, **motion):
    from wbc.run import simulate
    from wbc.scenario import load_scenario

    sc = load_scenario(name)
    sc.motion = {**sc.motion, **motion}
    return simulate(sc, robot_name=robot, progress=False, write_files=False)


@pytest.mark.slow
@pytest.mark.parametrize("robot, foot", [("solo12", "HR"), ("go2", "FL")])
def test_three_legs_lift_hold_and_place(robot, foot):
    s = _scenario("three_legs", robot, foot=foot)
    m = s["motion"]
    msg = f"{robot}: {m}, base height {s['base_height']}, failures {s['solver_failures']}"
    assert not s["fell"] and s["solver_failures"] == 0, msg
    assert m["completed"] and m["held_s"] >= 2.9, msg
    # held ~5 cm up the whole hold, carrying no force in the plant
    assert 0.045 <= m["clearance_min_m"] and m["clearance_max_m"] <= 0.055, msg
    assert m["lifted_force_max_N"] < 1e-6, msg
    assert s["contact_switches"] == 2, msg  # one lift-off, one touchdown
    assert s["base_height"]["max"] - s["base_height"]["min"] < 0.01, msg
    assert s["distance_m"] < 0.02 and s["max_tau_over_limit"] <= 1.0 + 1e-9, msg


def test_three_legs_api_errors():
    robot = wbc.load_robot("solo12")
    ctl = LocomotionController(robot, gait="trot")
    with pytest.raises(ConfigError):
        ctl.lift_foot("FL", 0.0)  # only while standing
    ctl = LocomotionController(robot, gait="stand")
    with pytest.raises(ConfigError):
        ctl.foot_index("XX")
    with pytest.raises(ConfigError):
        ctl.place_foot("FL", 0.0)  # not lifted
    ctl.lift_foot("FL", 0.0)
    with pytest.raises(ConfigError):
        ctl.lift_foot("HR", 0.0)  # one foot at a time
    assert ctl.foot_index("FL_FOOT") == 0 and ctl.foot_index(3) == 3
    sh = ctl.com_shift_for_support("FL", q=robot.standing_configuration())
    assert sh[0] < 0 and sh[1] < 0  # away from the lifted front-left foot


@pytest.mark.slow
def test_attitude_and_sway_track_with_feed_forward():
    s = _scenario("attitude")
    m = s["motion"]
    assert not s["fell"] and s["solver_failures"] == 0, m
    assert m["max_roll"] == pytest.approx(0.2, abs=0.01) and m["max_pitch"] == pytest.approx(0.2, abs=0.01), m
    assert m["rms_error_rad"] < 0.005, m
    s = _scenario("sway")
    m = s["motion"]
    assert not s["fell"] and m["max_offset_m"] == pytest.approx(0.03, abs=0.003) and m["rms_error_m"] < 0.002, m
