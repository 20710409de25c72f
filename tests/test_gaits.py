"""Gait scheduler, swing trajectories, Raibert foot placement and base reference (pure, fast)."""

import math

import numpy as np
import pytest

from wbc.gaits import (FL, FR, GAITS, HL, HR, BaseReference, GaitSchedule, GaitScheduler,
                       InfeasibleCommandError, SwingTrajectory, VelocityCommand, check_feasible,
                       make_gait, max_step_from_leg_length, quintic_coefficients, quintic_eval,
                       raibert_target, smoothstep5)

DT = 1e-3


def stance_trace(sched, t_end, dt=DT, t_start=0.0):
    ts = np.arange(t_start, t_end, dt)
    out = np.empty((len(ts), sched.n_feet), dtype=bool)
    for k, t in enumerate(ts):
        out[k] = sched.update(t).stance
    return ts, out


# ---------------------------------------------------------------------------- schedules
@pytest.mark.parametrize("name", ["walk", "trot", "pace", "bound", "pronk"])
def test_measured_duty_matches(name):
    g = GAITS[name]
    _, st = stance_trace(GaitScheduler(g), 4 * g.period)
    np.testing.assert_allclose(st.mean(axis=0), g.duty, atol=2e-3)


@pytest.mark.parametrize("name,duty", [("trot", 0.5), ("walk", 0.75), ("bound", 0.7)])
def test_custom_duty_measured(name, duty):
    g = make_gait(name, period=0.4, duty=duty)
    _, st = stance_trace(GaitScheduler(g), 4 * g.period)
    np.testing.assert_allclose(st.mean(axis=0), duty, atol=2e-3)


def _pairs_move_together(st, a, b):
    return np.array_equal(st[:, a], st[:, b])


def test_trot_diagonal_pairs_alternate():
    _, st = stance_trace(GaitScheduler("trot"), 2.0)
    assert _pairs_move_together(st, FL, HR) and _pairs_move_together(st, FR, HL)
    # never both diagonals in swing; each diagonal swings while the other stands
    assert not np.any(~st[:, FL] & ~st[:, FR])
    assert np.any(~st[:, FL] & st[:, FR]) and np.any(st[:, FL] & ~st[:, FR])


def test_pace_lateral_pairs():
    _, st = stance_trace(GaitScheduler("pace"), 2.0)
    assert _pairs_move_together(st, FL, HL) and _pairs_move_together(st, FR, HR)
    assert not np.any(~st[:, FL] & ~st[:, FR])


def test_bound_front_then_hind():
    ts, st = stance_trace(GaitScheduler("bound"), 2.0)
    assert _pairs_move_together(st, FL, FR) and _pairs_move_together(st, HL, HR)
    assert not np.any(~st[:, FL] & ~st[:, HL])
    # lift-offs alternate front, hind, front, ...
    lift_front = ts[1:][st[:-1, FL] & ~st[1:, FL]]
    lift_hind = ts[1:][st[:-1, HL] & ~st[1:, HL]]
    seq = sorted([(t, "F") for t in lift_front] + [(t, "H") for t in lift_hind])
    labels = [s for _, s in seq]
    assert all(a != b for a, b in zip(labels[:-1], labels[1:]))


def test_walk_three_feet_down_and_lateral_sequence():
    ts, st = stance_trace(GaitScheduler("walk"), 3 * GAITS["walk"].period)
    assert st.sum(axis=1).min() >= 3
    lifts = []
    for i in range(4):
        lifts += [(t, i) for t in ts[1:][st[:-1, i] & ~st[1:, i]]]
    order = [i for _, i in sorted(lifts)][:8]
    # cyclic order FL, HR, FR, HL
    k = order.index(FL)
    cyc = (order + order)[k:k + 4]
    assert cyc == [FL, HR, FR, HL]


def test_stand_always_down():
    _, st = stance_trace(GaitScheduler("stand"), 1.0)
    assert st.all()


@pytest.mark.parametrize("kwargs,match", [
    (dict(name="trot", period=0.5, duty=0.0, offsets=(0, .5, .5, 0)), "duty"),
    (dict(name="trot", period=0.5, duty=1.2, offsets=(0, .5, .5, 0)), "duty"),
    (dict(name="trot", period=0.0, duty=0.6, offsets=(0, .5, .5, 0)), "period"),
    (dict(name="trot", period=-1.0, duty=0.6, offsets=(0, .5, .5, 0)), "period"),
    (dict(name="walk", period=1.0, duty=0.7, offsets=(0, .5, .75, .25)), "0.75"),
    (dict(name="walk", period=1.0, duty=0.8, offsets=(0, .5, .5, 0)), "three|feet"),
    (dict(name="trot", period=0.5, duty=0.6, offsets=(0, .5, 0, .5)), "diagonal"),
    (dict(name="pace", period=0.5, duty=0.6, offsets=(0, .5, .5, 0)), "lateral"),
    (dict(name="bound", period=0.5, duty=0.6, offsets=(0, .5, .5, 0)), "front"),
    (dict(name="stand", period=1.0, duty=0.9, offsets=(0, 0, 0, 0)), "stand"),
    (dict(name="custom", period=1.0, duty=0.5, offsets=(0, 1.5, 0, 0)), "offset"),
    (dict(name="trot", period=0.5, duty=0.6, offsets=(0, .5, .5)), "4 offsets"),
])
def test_validation_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GaitSchedule(**kwargs)


def test_make_gait_errors():
    with pytest.raises(ValueError, match="unknown gait"):
        make_gait("gallop_fast")
    with pytest.raises(ValueError, match="0.75"):
        make_gait("walk", duty=0.6)
    assert make_gait("trot", period=0.4).period == 0.4


# ---------------------------------------------------------------------------- scheduler outputs
def test_phase_times_and_progress():
    g = GAITS["trot"]
    s = GaitScheduler(g)
    T, d = g.period, g.duty
    t = 0.4 * T  # FL: phi = 0.4, stance
    st = s.update(t)
    assert st.stance[FL] and st.phase[FL] == pytest.approx(0.4)
    assert st.time_left[FL] == pytest.approx((d - 0.4) * T)
    t = (d + 0.25 * (1 - d)) * T  # FL quarter into swing
    st = s.update(t)
    assert not st.stance[FL]
    assert st.swing_progress[FL] == pytest.approx(0.25)
    assert st.time_in_phase[FL] == pytest.approx(0.25 * g.swing_duration)
    assert st.time_left[FL] == pytest.approx(0.75 * g.swing_duration)
    assert np.all((st.phase >= 0) & (st.phase < 1))


def test_liftoff_touchdown_events():
    s = GaitScheduler("trot")
    n_lift = np.zeros(4, int)
    n_td = np.zeros(4, int)
    for t in np.arange(0, 2.0, DT):
        st = s.update(t)
        n_lift += st.lifted_off
        n_td += st.touched_down
    assert np.all(n_lift == 4) and np.all(np.abs(n_td - 4) <= 1)


def test_contact_weight_continuity_and_values():
    g = GAITS["trot"]
    s = GaitScheduler(g)
    ramp = 0.04
    ts = np.arange(0.0, 2 * g.period, 1e-4)
    w = np.array([s.contact_weight(t, FL, ramp) for t in ts])
    assert w.min() >= 0.0 and w.max() <= 1.0
    assert np.max(np.abs(np.diff(w))) < 0.01  # continuous (dt 0.1 ms)
    t_lo = g.stance_duration + g.period  # FL lift-off of cycle 1
    assert s.contact_weight(t_lo, FL, ramp) == 0.0
    assert s.contact_weight(t_lo - 1e-9, FL, ramp) == pytest.approx(0.0, abs=1e-9)
    assert s.contact_weight(g.period, FL, ramp) == 0.0  # touchdown instant
    assert s.contact_weight(g.period + 0.5 * g.stance_duration, FL, ramp) == 1.0  # mid-stance
    assert s.contact_weight(g.period + 0.5 * g.stance_duration, FL, 0.0) == 1.0
    # in swing
    assert s.contact_weight(g.period + g.stance_duration + 0.05, FL, ramp) == 0.0
    # stand / initial stance: full weight
    assert GaitScheduler("stand").contact_weight(0.3, FL, ramp) == 1.0


def test_early_touchdown():
    g = GAITS["trot"]
    s = GaitScheduler(g)
    t_lo = g.stance_duration
    t = 0.0
    while t < t_lo + 0.6 * g.swing_duration:
        s.update(t)
        t += DT
    assert not s.state.stance[FL]
    t_td = t
    assert s.touchdown(FL, t_td)
    st = s.update(t_td)
    assert st.stance[FL] and st.early[FL] and not st.scheduled[FL]
    assert st.time_in_phase[FL] == pytest.approx(0.0)
    # weight ramps up from the actual touchdown
    assert s.contact_weight(t_td, FL, 0.02) == 0.0
    assert 0.0 < s.contact_weight(t_td + 0.01, FL, 0.02) < 1.0
    # stays in stance through the rest of the swing window and next stance, lifts on schedule
    t_next_lo = g.period + g.stance_duration
    for t in np.arange(t_td, t_next_lo - 1e-6, DT):
        assert s.update(t).stance[FL]
    assert not s.update(t_next_lo + 1e-4).stance[FL]
    assert not s.state.early[FL]
    # a second report while in stance changes nothing
    assert s.state.stance[FR] and not s.touchdown(FR, t_next_lo + 1e-4)


def test_contacts_via_update_ignore_scuffs():
    g = GAITS["trot"]
    s = GaitScheduler(g, early_min_progress=0.5)
    contact = np.array([True, True, True, True])
    t = g.stance_duration + 0.2 * g.swing_duration  # s = 0.2: scuff, ignored
    assert not s.update(t, contact=contact).stance[FL]
    t = g.stance_duration + 0.7 * g.swing_duration
    assert s.update(t, contact=contact).stance[FL]


def test_late_touchdown_extension():
    g = GAITS["trot"]
    ext = 0.05
    s = GaitScheduler(g, max_extension=ext)
    no_contact = np.zeros(4, bool)
    t_td = g.period  # FL scheduled touchdown
    for t in np.arange(0.0, t_td + 0.02, DT):
        st = s.update(t, contact=no_contact)
    assert st.scheduled[FL] and not st.stance[FL] and st.late[FL]
    assert st.swing_progress[FL] == 1.0
    assert st.time_in_phase[FL] == pytest.approx(g.swing_duration + 0.02, abs=2 * DT)
    # contact detected -> stance, weight ramps from 0
    tc = t_td + 0.025
    contact = np.array([True, False, False, True])
    st = s.update(tc, contact=contact)
    assert st.stance[FL] and st.touched_down[FL] and not st.late[FL]
    assert st.time_in_phase[FL] == pytest.approx(0.0)
    assert s.contact_weight(tc, FL, 0.02) == 0.0
    # stance still ends at the scheduled lift-off
    assert not s.update(g.period + g.stance_duration + 1e-4).stance[FL]
    # without contact the extension ends after max_extension
    s2 = GaitScheduler(g, max_extension=ext)
    for t in np.arange(0.0, t_td + ext + 0.01, DT):
        st = s2.update(t, contact=no_contact)
    assert st.stance[FL] and not st.late[FL]
    with pytest.raises(ValueError, match="max_extension"):
        GaitScheduler(g, max_extension=0.5)


def test_ramp_weight_from_the_state_is_the_contact_weight():
    # the planner's per-tick weight (from the state of one update) against contact_weight (which
    # re-evaluates the foot's phase), through early touchdowns, late touchdowns and scuffs
    g = GAITS["trot"]
    s = GaitScheduler(g, max_extension=0.05)
    rng = np.random.default_rng(7)
    checked = early = late = 0
    for t in np.arange(0.0, 4 * g.period, DT):
        # FR, HL touch down early (late in their swing), FL, HR late (only once extended)
        r = rng.random(4) < 0.3
        contact = np.where([False, True, True, False], r & (s.state.swing_progress > 0.6), r & s.state.late)
        st = s.update(t, contact=contact)
        for i in range(4):
            if st.stance[i]:
                w = s.ramp_weight(st.time_in_phase[i], st.time_left[i], 0.03)
                assert w == s.contact_weight(t, i, 0.03)
                checked += 1
        early += int(st.early.sum())
        late += int(st.late.sum())
    assert checked > 1000 and early > 0 and late > 0


def test_smoothstep5_is_the_clamped_minimum_jerk_polynomial():
    for x in np.linspace(-0.5, 1.5, 41):
        u = min(max(x, 0.0), 1.0)
        assert smoothstep5(x) == pytest.approx(10 * u**3 - 15 * u**4 + 6 * u**5, abs=1e-12)
    assert smoothstep5(0.0) == 0.0 and smoothstep5(1.0) == 1.0 and smoothstep5(0.5) == 0.5


def test_no_late_extension_by_default():
    g = GAITS["trot"]
    s = GaitScheduler(g)
    for t in np.arange(0.0, g.period + 0.01, DT):
        st = s.update(t)
    assert st.stance[FL] and not st.late.any()


@pytest.mark.parametrize("a,b", [("trot", "walk"), ("walk", "trot"), ("stand", "trot"),
                                 ("trot", "stand"), ("trot", "bound"), ("pace", "trot"),
                                 ("bound", "pronk")])
def test_set_gait_switches_without_cutting_swings(a, b):
    s = GaitScheduler(a)
    t, prev_stance, prev_s = 0.0, None, None
    ts_switch = None
    while t < 3.0:
        if ts_switch is None and t >= 0.37:
            ts_switch = s.set_gait(b, t)
            assert ts_switch >= t - 1e-12
            assert ts_switch <= t + 2 * GAITS[a].period + 1e-9
        st = s.update(t)
        if prev_stance is not None:
            for i in range(4):
                # a foot in the air only lands when its swing is (nearly) complete
                if not prev_stance[i] and st.stance[i]:
                    assert prev_s[i] > 0.97, (i, t, prev_s[i])
        prev_stance, prev_s = st.stance.copy(), st.swing_progress.copy()
        t += DT
    assert s.schedule.name == b and s.pending_switch is None
    # after the switch the new gait's duty is measured
    _, stt = stance_trace(s, 3.0 + 4 * GAITS[b].period, t_start=3.0)
    np.testing.assert_allclose(stt.mean(axis=0), GAITS[b].duty, atol=3e-3)


def test_set_gait_phase_continuous_trot_to_walk():
    s = GaitScheduler("trot")
    ts = s.set_gait("walk", 0.37)
    assert ts == pytest.approx(0.5)  # next trot period boundary
    s.update(ts)
    assert s.t0 == pytest.approx(ts)  # global phase 0 continues as phase 0


# ---------------------------------------------------------------------------- swing
def test_quintic_boundary_conditions():
    c = quintic_coefficients(0.3, -0.2, 1.5, 1.1, 0.4, -2.0, 0.7)
    np.testing.assert_allclose(quintic_eval(c, 0.0), (0.3, -0.2, 1.5), atol=1e-12)
    np.testing.assert_allclose(quintic_eval(c, 0.7), (1.1, 0.4, -2.0), atol=1e-10)


def _sample(sw, ts):
    P, V, A = [], [], []
    for t in ts:
        p, v, a = sw.evaluate(t)
        P.append(p.copy()); V.append(v.copy()); A.append(a.copy())
    return np.array(P), np.array(V), np.array(A)


def test_swing_boundaries_apex_and_derivatives():
    p0, p1 = np.array([0.1, 0.05, 0.0]), np.array([0.25, -0.02, 0.03])
    sw = SwingTrajectory(p0, p1, height=0.08, duration=0.25)
    for t, pe in ((0.0, p0), (0.25, p1)):
        p, v, a = sw.evaluate(t)
        np.testing.assert_allclose(p, pe, atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-10)
        np.testing.assert_allclose(a, 0.0, atol=1e-8)
    p, v, a = sw.evaluate_s(0.5)
    assert p[2] == pytest.approx(0.03 + 0.08)
    assert v[2] == pytest.approx(0.0, abs=1e-12)
    ts = np.linspace(0.0, 0.25, 2501)
    P, V, A = _sample(sw, ts)
    assert P[:, 2].max() == pytest.approx(0.11, abs=1e-12)
    h = ts[1] - ts[0]
    np.testing.assert_allclose((P[2:] - P[:-2]) / (2 * h), V[1:-1], atol=1e-5)
    # a is continuous; the jerk jumps at the apex (two quintics), so skip the sample straddling it
    far = np.abs(ts[1:-1] - 0.125) > 1.5 * h
    np.testing.assert_allclose(((V[2:] - V[:-2]) / (2 * h))[far], A[1:-1][far], atol=1e-3)
    # horizontal is monotone (minimum jerk), no overshoot
    assert np.all(np.diff(P[:, 0]) >= -1e-12)


def test_swing_retarget_continuous():
    sw = SwingTrajectory([0, 0, 0], [0.2, 0, 0], height=0.06, duration=0.3)
    for tr, new in ((0.1, [0.25, 0.04, 0.0]), (0.2, [0.22, -0.03, 0.02])):
        p_b, v_b, a_b = (x.copy() for x in sw.evaluate(tr))
        assert sw.retarget(new, tr)
        p_a, v_a, a_a = sw.evaluate(tr)
        np.testing.assert_allclose(p_a, p_b, atol=1e-12)
        np.testing.assert_allclose(v_a, v_b, atol=1e-9)
        np.testing.assert_allclose(a_a, a_b, atol=1e-6)
        p, v, a = sw.evaluate(0.3)
        np.testing.assert_allclose(p, new, atol=1e-10)
        np.testing.assert_allclose(v, 0.0, atol=1e-8)
        np.testing.assert_allclose(a, 0.0, atol=1e-6)
    assert not sw.retarget([0.3, 0, 0], 0.295)  # too late to re-plan


def test_swing_late_descent():
    sw = SwingTrajectory([0, 0, 0], [0.1, 0, 0.0], height=0.05, duration=0.2, descent_speed=0.05,
                         descent_ramp=0.02)
    ts = np.linspace(0.2, 0.3, 1001)
    P, V, A = _sample(sw, ts)
    assert V[0, 2] == 0.0 and A[0, 2] == 0.0  # continuous with the touchdown
    assert np.all(np.diff(P[:, 2]) <= 0) and P[-1, 2] < 0
    assert V[-1, 2] == pytest.approx(-0.05)
    h = ts[1] - ts[0]
    np.testing.assert_allclose((P[2:] - P[:-2]) / (2 * h), V[1:-1], atol=1e-5)
    np.testing.assert_allclose((V[2:] - V[:-2]) / (2 * h), A[1:-1], atol=1e-3)
    np.testing.assert_allclose(P[:, :2], [[0.1, 0.0]] * len(ts))


# ---------------------------------------------------------------------------- Raibert
HIP = np.array([0.2, 0.15, 0.3])


def test_raibert_zero_velocity_gives_hip():
    p, clipped = raibert_target(HIP, np.zeros(3), np.zeros(3), 0.0, 0.3, 0.3)
    np.testing.assert_allclose(p, [0.2, 0.15, 0.0])
    assert not clipped
    p, _ = raibert_target(HIP, np.zeros(3), np.zeros(3), 0.0, 0.3, 0.3, ground_height=0.02)
    assert p[2] == 0.02


def test_raibert_step_grows_with_velocity():
    steps = []
    for vx in (0.1, 0.3, 0.6):
        v = np.array([vx, 0, 0])
        p, _ = raibert_target(HIP, v, v, 0.0, 0.3, 0.3)
        steps.append(p[0] - HIP[0])
        assert p[0] - HIP[0] == pytest.approx(0.5 * 0.3 * vx)  # v = v_cmd: T_st v / 2
    assert steps[0] < steps[1] < steps[2]
    # faster than commanded: step further (feedback), slower: shorter
    p_fast, _ = raibert_target(HIP, [0.4, 0, 0], [0.3, 0, 0], 0.0, 0.3, 0.3, k_v=0.1)
    assert p_fast[0] - HIP[0] == pytest.approx(0.5 * 0.3 * 0.4 + 0.1 * 0.1)


def test_raibert_turning_terms():
    base = np.array([0.0, 0.0, 0.3])
    v = np.array([0.3, 0.0, 0.0])
    p, _ = raibert_target(HIP, v, v, 1.0, 0.3, 0.3, base_position_world=base)
    # centrifugal: v x w = (0, -vx wz) -> foot outside (-y); hip rotation: +15 deg of r -> (-y r) x
    rot = np.array([math.cos(0.15) * 0.2 - math.sin(0.15) * 0.15, math.sin(0.15) * 0.2 + math.cos(0.15) * 0.15])
    kc = 0.5 * math.sqrt(0.3 / 9.81)
    np.testing.assert_allclose(p[:2], rot + [0.5 * 0.3 * 0.3, -kc * 0.3 * 1.0])
    # time to touchdown predicts the hip
    p2, _ = raibert_target(HIP, v, v, 0.0, 0.3, 0.3, time_to_touchdown=0.1)
    assert p2[0] == pytest.approx(HIP[0] + 0.03 + 0.045)


def test_raibert_clipping():
    v = np.array([3.0, 1.0, 0.0])
    p, clipped = raibert_target(HIP, v, np.zeros(3), 0.0, 0.3, 0.3, max_step=0.1)
    assert clipped
    assert math.hypot(p[0] - HIP[0], p[1] - HIP[1]) == pytest.approx(0.1)
    d = p[:2] - HIP[:2]
    assert d[0] > 0 and d[1] > 0  # direction kept
    _, clipped = raibert_target(HIP, [0.1, 0, 0], [0.1, 0, 0], 0.0, 0.3, 0.3, max_step=0.1)
    assert not clipped
    assert max_step_from_leg_length(0.5, 0.4, 1.0) == pytest.approx(0.3)
    with pytest.raises(ValueError):
        max_step_from_leg_length(0.3, 0.35)


# ---------------------------------------------------------------------------- command / base reference
def test_velocity_ramp_respects_limits():
    cmd = VelocityCommand(max_acc=(0.5, 0.25), max_yaw_acc=1.0)
    cmd.set(1.0, -0.5, 2.0)
    prev = cmd.value.copy()
    for k in range(3000):
        cmd.step(DT)
        d = (cmd.value - prev) / DT
        assert abs(d[0]) <= 0.5 + 1e-9 and abs(d[1]) <= 0.25 + 1e-9 and abs(d[2]) <= 1.0 + 1e-9
        prev = cmd.value.copy()
        if k == 999:
            np.testing.assert_allclose(cmd.value, [0.5, -0.25, 1.0], atol=1e-9)
    np.testing.assert_allclose(cmd.value, [1.0, -0.5, 2.0])
    np.testing.assert_allclose(cmd.rate, 0.0)


def test_base_follows_circle():
    vx, wz = 0.4, 0.8
    ref = BaseReference(height=0.3, command=VelocityCommand(max_acc=100.0, max_yaw_acc=100.0))
    ref.command.reset(vx, 0.0, wz)  # start at the command (no ramp)
    R = vx / wz
    centre = np.array([0.0, R])
    n = int(2 * math.pi / wz / DT)
    for _ in range(n):
        ref.step(DT)
        r = np.hypot(*(ref.position[:2] - centre))
        assert r == pytest.approx(R, abs=1e-9)
    np.testing.assert_allclose(ref.position[:2], [0, 0], atol=1e-3)  # full turn
    assert ref.yaw == pytest.approx(n * DT * wz)
    assert np.hypot(*ref.velocity[:2]) == pytest.approx(vx)
    # centripetal acceleration v^2 / R toward the centre
    a = ref.acceleration[:2]
    assert np.hypot(*a) == pytest.approx(vx * wz)
    assert np.dot(a, centre - ref.position[:2]) > 0


def test_base_height_and_ramped_circle():
    ref = BaseReference(height=0.3, max_height_rate=0.1)
    ref.set_height(0.35)
    ref.set_command(0.3, 0.0, 0.5)
    for _ in range(3000):
        ref.step(DT)
    assert ref.position[2] == pytest.approx(0.35)
    np.testing.assert_allclose(ref.body_velocity, [0.3, 0.0, 0.5])
    # world velocity is the body velocity rotated by yaw
    c, s = math.cos(ref.yaw), math.sin(ref.yaw)
    np.testing.assert_allclose(ref.velocity[:2], [0.3 * c, 0.3 * s])


def test_check_feasible():
    L = 0.43
    ms = max_step_from_leg_length(L, 0.8 * L, 0.8)
    assert check_feasible(0.5, 0.0, 0.0, "trot", leg_length=L) < 1.0
    vmax = 2 * ms / GAITS["trot"].stance_duration
    with pytest.raises(InfeasibleCommandError, match="step"):
        check_feasible(1.05 * vmax, 0.0, 0.0, "trot", leg_length=L)
    with pytest.raises(ValueError, match="at most"):
        check_feasible(0.8 * vmax, 0.8 * vmax, 0.0, "trot", leg_length=L)
    with pytest.raises(ValueError, match="never lifts"):
        check_feasible(0.1, 0.0, 0.0, "stand", leg_length=L)
    assert check_feasible(0.0, 0.0, 0.0, "stand", leg_length=L) == 0.0
    with pytest.raises(ValueError, match="swing-foot speed"):
        check_feasible(0.3, 0.0, 0.0, "walk", leg_length=L, max_swing_speed=1.0)
    # turning in place with the hips 0.3 m from the centre
    with pytest.raises(ValueError):
        check_feasible(0.0, 0.0, 6.0, "trot", leg_length=L, hip_offset=0.3)


@pytest.mark.slow
def test_project_to_polygon_is_the_nearest_point_of_the_shrunk_polygon():
    """Against brute force: the shrunk polygon is {p : margin(p) >= m} (polygon_margin, the signed
    distance to the edges), sampled on a 1 mm grid; the projection must lie in it and be no farther
    from the point than the nearest grid point of it."""
    from wbc.gaits.support import polygon_margin, project_to_polygon, support_polygon

    rng = np.random.default_rng(5)
    g = np.linspace(-0.4, 0.4, 801)
    X, Y = np.meshgrid(g, g)
    grid = np.c_[X.ravel(), Y.ravel()]
    for _ in range(6):
        sole = tuple(rng.uniform(0.04, 0.12, 4))
        poses = [np.array([*rng.uniform(-0.1, 0.1, 2), rng.uniform(-1.0, 1.0)])
                 for _ in range(int(rng.integers(1, 3)))]
        poly = support_polygon(poses, sole)
        E = np.roll(poly, -1, axis=0) - poly  # signed distances of the grid to every edge line
        D = ((E[:, 0][None] * (grid[:, 1][:, None] - poly[:, 1][None])
              - E[:, 1][None] * (grid[:, 0][:, None] - poly[:, 0][None])) / np.hypot(E[:, 0], E[:, 1])[None])
        inside = D.min(axis=1)
        for m in (0.0, 0.01, 0.03):
            S = grid[inside >= m]
            for _ in range(5):
                x = rng.uniform(-0.35, 0.35, 2)
                q = project_to_polygon(x, poly, m)
                assert polygon_margin(q, poly) >= m - 1e-9
                brute = np.hypot(*(S - x).T).min()
                assert np.hypot(*(q - x)) <= brute + 1e-12
                assert np.hypot(*(q - x)) >= brute - 1.5e-3  # within the grid's resolution
