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
from wbc.quadruped_control import LocomotionController
from wbc.plants import MujocoPlant

from _reference import tape, torque_limits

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
    with tape() as tp:
        s = simulate(sc, robot_name=robot, progress=False, write_files=False)
    # the QP's torques before the controller's clip, against the profile file's limits (tests/_reference.py)
    limit = torque_limits(wbc.load_robot(s["robot"]))
    s["qp_tau_over_limit"] = tp.tau_qp_ratio(limit)
    s["qp_ticks_over_limit"] = tp.over_limit(limit)
    s["clipped_ticks"] = tp.clipped_ticks
    return s


@pytest.mark.slow
@pytest.mark.parametrize("robot, foot", [("solo12", "HR"), ("go2", "FL")])
def test_three_legs_lift_hold_and_place(robot, foot):
    s = _scenario("three_legs", robot, foot=foot)
    m = s["motion"]
    msg = (f"{robot}: {m}, base height {s['base_height']}, failures {s['solver_failures']}, statuses "
           f"{s['status_counts']}, QP's |tau|/limit {s['qp_tau_over_limit']:.3f} ({s['qp_ticks_over_limit']} ticks "
           f"over), {s['clipped_ticks']} clipped ticks")
    assert not s["fell"] and s["solver_failures"] == 0, msg
    assert m["completed"] and m["held_s"] >= 2.9, msg
    # held ~5 cm up the whole hold, carrying no force in the plant
    assert 0.045 <= m["clearance_min_m"] and m["clearance_max_m"] <= 0.055, msg
    assert m["lifted_force_max_N"] < 1e-6, msg
    assert s["contact_switches"] == 2, msg  # one lift-off, one touchdown
    assert s["base_height"]["max"] - s["base_height"]["min"] < 0.01, msg
    assert s["distance_m"] < 0.02, msg
    assert s["qp_ticks_over_limit"] == 0 and s["clipped_ticks"] == 0, msg
    assert s["status_counts"].get("degraded", 0) == 0, msg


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


# ------------------------------------------------------------------ the planning side of the tick (issue 10)
def _trot_planner(vx=0.3):
    """solo12 trot planner driven kinematically: the base slides at ``vx`` at its standing height,
    the measured contacts are the scheduled stance flags of the tick before (no plant, no QP)."""
    robot = wbc.load_robot("solo12")
    ctl = LocomotionController(robot, gait="trot", dt=DT)
    ctl.set_command(vx)
    q = robot.standing_configuration()
    v = np.zeros(robot.nv)
    v[0] = vx
    x0 = float(q[0])
    state = {"contact": [True] * 4}

    def tick(k):
        t = k * DT
        q[0] = x0 + vx * t
        robot.update(q, v)
        for f in robot.profile.feet:  # the frames' cache of this update (the QP reads every foot)
            robot.frame_position(f)
        return t, state["contact"]

    def after():
        state["contact"] = ctl.scheduler.state.scheduled.tolist()

    return robot, ctl, tick, after


@pytest.mark.slow
def test_planning_tick_allocates_nothing_in_steady_state():
    import gc
    import tracemalloc

    robot, ctl, tick, after = _trot_planner()
    for k in range(1000):  # two gait periods: every foot has lifted off and touched down
        t, c = tick(k)
        ctl.plan(t, c)
        after()
    peaks, net, switch = [], 0, []
    gc.collect()
    gc.disable()
    tracemalloc.start()
    try:
        # two passes over the same two gait periods (ticks k and k + 1000 are in the same phase):
        # a tick's count is the smaller of its two, so that an allocation of another thread (the
        # test runner's), which tracemalloc also counts, does not show as the planner's
        for k in range(1000, 3000):
            t, c = tick(k)  # the model update (and the frame cache the QP reads) is not the planning tick
            n0 = ctl.contact_switches
            tracemalloc.reset_peak()
            c0 = tracemalloc.get_traced_memory()[0]
            ctl.plan(t, c)
            c1, pk = tracemalloc.get_traced_memory()
            peaks.append(pk - c0)
            net += c1 - c0
            switch.append(ctl.contact_switches != n0)
            after()
    finally:
        tracemalloc.stop()
        gc.enable()
    peaks, switch = np.array(peaks).reshape(2, -1).min(axis=0), np.array(switch).reshape(2, -1).any(axis=0)
    net //= 2
    msg = (f"transient bytes per planning tick: median {np.median(peaks):.0f}, max {peaks[~switch].max()} "
           f"(no switch), {peaks[switch].max()} (switch ticks); net {net} B per 1000 ticks")
    assert switch.sum() >= 8, msg  # the window has lift-offs and touchdowns
    # a tick builds a few short-lived Python lists and tuples of floats and no arrays (a numpy (3,)
    # vector alone is 136 B; the tick before this change made about 7.7 kB of temporaries); every
    # 20 ms a swing foot's re-plan builds its new quintic coefficients, and a lift-off or touchdown
    # the new contact list and swing trajectory
    assert np.median(peaks) <= 512, msg
    assert peaks[~switch].max() <= 2048, msg
    assert peaks[switch].max() <= 4096, msg
    # nothing kept from tick to tick: the floats of replaced coefficients go to CPython's float free
    # list (at most 100 floats, 2.4 kB, seen as allocated); a leak of 8 B a tick would be 8 kB
    assert abs(net) <= 4096, msg


@pytest.mark.slow
def test_planning_writes_targets_in_place_and_contacts_only_at_switches():
    robot, ctl, tick, after = _trot_planner()
    base_target, swing_targets = ctl.base.target, [s.target for s in ctl.swing]
    calls = []
    set_contacts = ctl.formulation.set_contacts
    ctl.formulation.set_contacts = lambda cs: (calls.append([c.name for c in cs]), set_contacts(cs))
    prev = None
    n_changes = 0
    for k in range(1200):
        t, c = tick(k)
        ctl.plan(t, c)
        after()
        st = ctl.scheduler.state
        stance = tuple(bool(x) for x in st.stance)
        n_changes += prev is not None and stance != prev
        prev = stance
        # the contact set: the stance feet, in leg order
        assert ctl.formulation.contacts == [c for c, s in zip(ctl.contacts, stance) if s]
        # base target = integrated reference (no shift, no offset), yaw rotation, feed-forward
        ref = ctl.reference
        assert ctl.base.target is base_target
        np.testing.assert_array_equal(ctl.base.target.translation, ref.position)
        np.testing.assert_allclose(ctl.base.target.rotation, pin.rpy.rpyToMatrix(0.0, 0.0, ref.yaw), atol=1e-15)
        np.testing.assert_array_equal(ctl.base.v_ref, [*ref.velocity, 0.0, 0.0, ref.yaw_rate])
        np.testing.assert_array_equal(ctl.base.a_ref, [*ref.acceleration, 0.0, 0.0, ref.yaw_acc])
        for i in range(4):
            assert (ctl.swing[i].name in ctl.stack.names()) == (not stance[i])
            if not stance[i]:  # the swing task tracks the swing trajectory at the time since lift-off
                p, pv, pa = (x.copy() for x in ctl.trajs[i].evaluate(st.time_in_phase[i]))
                assert ctl.swing[i].target is swing_targets[i]
                np.testing.assert_array_equal(ctl.swing[i].target, p)
                np.testing.assert_array_equal(ctl.swing[i].v_ref, pv)
                np.testing.assert_array_equal(ctl.swing[i].a_ref, pa)
            else:
                assert ctl.contacts[i].weight == ctl.scheduler.contact_weight(t, i, ctl.ramp)
    # one set_contacts per change of the stance set (the first tick's set is the constructor's)
    assert n_changes >= 8 and len(calls) == n_changes


@pytest.mark.slow
def test_foothold_reads_the_cached_state():
    # the scalar quaternion path against pinocchio's rotation of the base, at a tilted, turned base
    from wbc.gaits import raibert_target

    robot, ctl, tick, _ = _trot_planner()
    ctl.plan(*tick(0))
    g = np.random.default_rng(3)
    for _ in range(5):
        q = robot.standing_configuration()
        q[:3] += g.normal(scale=0.05, size=3)
        R = pin.rpy.rpyToMatrix(*g.uniform(-0.3, 0.3, 2), g.uniform(-math.pi, math.pi))
        q[3:7] = pin.Quaternion(R).coeffs()
        v = g.normal(size=robot.nv)
        robot.update(q, v)
        yaw = math.atan2(R[1, 0], R[0, 0])
        for i in range(4):
            o = ctl.hip_offsets[i]
            hip = [q[0] + math.cos(yaw) * o[0] - math.sin(yaw) * o[1],
                   q[1] + math.sin(yaw) * o[0] + math.cos(yaw) * o[1], 0.0]
            ref, _ = raibert_target(hip, R @ v[:3], ctl.reference.velocity, ctl.reference.yaw_rate,
                                    ctl.scheduler.state.stance_duration, ctl.base_height, time_to_touchdown=0.1,
                                    base_position_world=q[:3], max_step=0.5 * ctl.leg_length)
            p = ctl._foothold(i, 0.1)
            np.testing.assert_allclose(p[:2], ref[:2], atol=1e-12)
            assert p[2] == robot.profile.foot_radius - ctl.touchdown_depth
