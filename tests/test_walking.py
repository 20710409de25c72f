"""Humanoid walking (issue 12): DCM planner, biped footsteps, support polygons, closed loops in MuJoCo.

The planner tests check the DCM plan against the LIPM's closed form (x(t) = x0 cosh(t/Tc) +
Tc x0' sinh(t/Tc) about the ZMP) and the DCM's exponential dynamics xi' = w (xi - p), integrated
independently (RK4 on the pendulum) rather than through the planner's own formulas.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import wbc
from wbc.errors import ConfigError, ModelError
from wbc.gaits.command import InfeasibleCommandError
from wbc.gaits.dcm import DCMPlan, ZmpSegment, dcm_control, lipm_flow, lipm_omega
from wbc.gaits.biped_footsteps import LEFT, RIGHT, FootstepPlanner, StepLimits, foot_point, zmp_segments
from wbc.gaits.support import convex_hull, polygon_margin, project_to_polygon, support_polygon

from _reference import tape, torque_limits

G = 9.81


def _rk4_lipm(x, xd, p_of_t, t0, t1, omega, n=4000):
    """RK4 on x'' = w^2 (x - p(t)) (2D), an integration independent of the closed forms."""
    h = (t1 - t0) / n
    y = np.concatenate([x, xd]).astype(float)
    t = t0

    def f(t, y):
        return np.concatenate([y[2:], omega ** 2 * (y[:2] - p_of_t(t))])

    for _ in range(n):
        k1 = f(t, y)
        k2 = f(t + h / 2, y + h / 2 * k1)
        k3 = f(t + h / 2, y + h / 2 * k2)
        k4 = f(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return y[:2], y[2:]


# ------------------------------------------------------------------------------------ LIPM / DCM
def test_lipm_flow_is_the_cosh_sinh_closed_form():
    z0 = 0.87
    w = lipm_omega(z0, G)
    Tc = 1 / w
    assert w == pytest.approx(math.sqrt(G / z0))
    x0, xd0 = np.array([0.03, -0.02]), np.array([0.1, 0.25])
    for t in (0.0, 0.1, 0.37, 1.0):
        x, xd = lipm_flow(x0, xd0, np.zeros(2), np.zeros(2), t, w)
        np.testing.assert_allclose(x, x0 * math.cosh(t / Tc) + Tc * xd0 * math.sinh(t / Tc), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(xd, x0 / Tc * math.sinh(t / Tc) + xd0 * math.cosh(t / Tc), rtol=1e-14, atol=1e-15)
    # a moving ZMP: against RK4 on the pendulum
    p0, pd = np.array([0.01, 0.0]), np.array([0.2, -0.4])
    x, xd = lipm_flow(x0, xd0, p0, pd, 0.6, w)
    xr, xdr = _rk4_lipm(x0, xd0, lambda s: p0 + pd * s, 0.0, 0.6, w)
    np.testing.assert_allclose(x, xr, atol=1e-10)
    np.testing.assert_allclose(xd, xdr, atol=1e-10)


def _plan():
    w = lipm_omega(0.8, G)
    a, b, c, d = np.array([0.0, 0.0]), np.array([0.0, 0.09]), np.array([0.2, -0.09]), np.array([0.2, 0.0])
    segs = [ZmpSegment(0.0, 0.5, a, b), ZmpSegment(0.5, 1.3, b, b), ZmpSegment(1.3, 1.5, b, c),
            ZmpSegment(1.5, 2.3, c, c), ZmpSegment(2.3, 3.0, c, d)]
    return DCMPlan(segs, w), segs, w


def test_dcm_plan_obeys_the_exponential_dynamics_and_ends_at_rest():
    plan, segs, w = _plan()
    # terminal: at rest over the last ZMP
    xi, xid, p = plan.evaluate(3.0)
    np.testing.assert_allclose(xi, segs[-1].p1)
    np.testing.assert_allclose(xid, 0.0)
    # xi' = w (xi - p): finite differences of xi against the returned rate and the ZMP
    for t in np.linspace(0.01, 2.99, 37):
        h = 1e-6
        if any(abs(t - s.t0) < 2 * h for s in segs):
            continue
        xi, xid, p = plan.evaluate(t)
        fd = (plan.evaluate(t + h)[0] - plan.evaluate(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(fd, w * (xi - p), atol=1e-6)
        np.testing.assert_allclose(xid, w * (xi - p), atol=1e-12)
    # continuity at the segment boundaries
    for s in segs[1:]:
        np.testing.assert_allclose(plan.evaluate(s.t0 - 1e-9)[0], plan.evaluate(s.t0 + 1e-9)[0], atol=1e-8)
    # over a constant-ZMP segment the DCM is p + (xi0 - p) e^{w t} exactly
    s = segs[1]
    xi0 = plan.evaluate(s.t0)[0]
    for t in (0.6, 1.0, 1.29):
        np.testing.assert_allclose(plan.evaluate(t)[0], s.p0 + (xi0 - s.p0) * math.exp(w * (t - s.t0)), atol=1e-12)


@pytest.mark.slow
def test_dcm_plan_com_is_bounded_lipm_motion():
    """A CoM started on the plan's DCM (x' = w (xi - x)) follows the LIPM of the planned ZMP (RK4)
    and ends at rest over the last ZMP: the DCM plan is the bounded solution."""
    plan, segs, w = _plan()
    x0 = np.array([0.0, 0.0])
    xd0 = w * (plan.evaluate(0.0)[0] - x0)
    times = np.array([0.4, 1.0, 2.0, 3.0])
    X = plan.com_trajectory(x0, 0.0, times)

    def p_of_t(t):
        return plan.evaluate(t)[2]

    for t, x in zip(times, X):
        xr, _ = _rk4_lipm(x0, xd0, p_of_t, 0.0, t, w, n=int(6000 * t))
        np.testing.assert_allclose(x, xr, atol=2e-6)
    # on a constant segment the CoM is the cosh/sinh closed form about that ZMP
    s = segs[3]
    xa = plan.com_trajectory(x0, 0.0, [s.t0])[0]
    xda = w * (plan.evaluate(s.t0)[0] - xa)
    t = 0.5
    xb = plan.com_trajectory(x0, 0.0, [s.t0 + t])[0]
    Tc = 1 / w
    np.testing.assert_allclose(xb, s.p0 + (xa - s.p0) * math.cosh(t / Tc) + Tc * xda * math.sinh(t / Tc), atol=1e-10)
    # after the plan the CoM keeps converging to the final ZMP (at rest there)
    xe = plan.com_trajectory(x0, 0.0, [8.0])[0]
    assert np.linalg.norm(xe - segs[-1].p1) < 1e-3


def test_dcm_feedback_makes_the_error_decay_at_rate_k():
    """Under the ZMP command p = p_ref + (1 + k/w)(xi - xi_ref), the DCM error of the LIPM decays
    as exp(-k t): simulate the pendulum (RK4) from a perturbed state."""
    plan, segs, w = _plan()
    k = 3.0
    x = np.array([0.02, -0.03])
    xd = w * (plan.evaluate(0.5)[0] - x) + np.array([0.05, 0.0])
    xi = x + xd / w
    e0 = xi - plan.evaluate(0.5)[0]
    t, h = 0.5, 1e-4
    for _ in range(int(0.8 / h)):
        # the command of this instant held over h (zero-order hold; h small)
        xi = x + xd / w
        xr, _, pr = plan.evaluate(t)
        p, acc = dcm_control(xi, xr, pr, x, w, k)
        np.testing.assert_allclose(acc, w * w * (x - p))
        x, xd = lipm_flow(x, xd, p, np.zeros(2), h, w)
        t += h
    e1 = x + xd / w - plan.evaluate(t)[0]
    np.testing.assert_allclose(e1, e0 * math.exp(-k * 0.8), atol=2e-4 * np.abs(e0).max() + 1e-9)


def test_dcm_plan_rejects_bad_segments():
    with pytest.raises(wbc.errors.InputError):
        DCMPlan([], 3.0)
    a = np.zeros(2)
    with pytest.raises(wbc.errors.InputError, match="contiguous"):
        DCMPlan([ZmpSegment(0, 1, a, a), ZmpSegment(1.5, 2, a, a)], 3.0)
    with pytest.raises(wbc.errors.InputError):
        lipm_omega(-1.0)


# ------------------------------------------------------------------------------------ footsteps
def _planner():
    return FootstepPlanner(0.2, 0.8, 0.2, StepLimits(0.3, 0.2, 0.35))


def test_footsteps_forward_alternate_and_advance_v_T():
    P = _planner()
    feet = [np.array([0.0, 0.1, 0.0]), np.array([0.0, -0.1, 0.0])]
    steps = P.plan(1.0, feet, np.zeros(3), RIGHT, [(0.2, 0.0, 0.0)] * 4, stop=True)
    assert [s.swing for s in steps] == [RIGHT, LEFT, RIGHT, LEFT, RIGHT]
    assert steps[-1].final and not any(s.final for s in steps[:-1])
    for k, s in enumerate(steps[:4]):
        assert s.t_lift == pytest.approx(1.0 + k * P.period)
        assert s.t_touch - s.t_lift == pytest.approx(0.8) and s.t_end - s.t_touch == pytest.approx(0.2)
        # the body advanced (k + 1) v T; the foot sits w/2 beside it
        assert s.target[0] == pytest.approx((k + 1) * 0.2 * P.period)
        assert s.target[1] == pytest.approx(0.1 if s.swing == LEFT else -0.1)
    # consecutive landings 0.2 m apart in x; the closing step puts the feet side by side, w apart
    fin = steps[-1]
    stance = steps[-2].target
    np.testing.assert_allclose(fin.target[:2], stance[:2] + [0.0, -0.2])


def test_footsteps_lateral_keep_the_width_and_move_vy_per_step():
    P = _planner()
    vy = 0.1
    assert P.first_swing(vy, 0.0) == LEFT and P.first_swing(-vy, 0.0) == RIGHT
    assert P.first_swing(0.0, 0.3) == LEFT and P.first_swing(0.0, 0.0) == RIGHT
    feet = [np.array([0.0, 0.1, 0.0]), np.array([0.0, -0.1, 0.0])]
    steps = P.plan(0.0, feet, np.zeros(3), LEFT, [(0.0, vy, 0.0)] * 6)
    y = {LEFT: 0.1, RIGHT: -0.1}
    mids = []
    for k, s in enumerate(steps):
        y[s.swing] = s.target[1]
        sep = y[LEFT] - y[RIGHT]
        mids.append(0.5 * (y[LEFT] + y[RIGHT]))
        # leading (left) step opens to w + 2 vy T, the trailing one closes to w (the first step
        # starts from the standing width: w + 1.5 vy T)
        want = 0.2 + (1.5 if k == 0 else 2.0) * vy * P.period if s.swing == LEFT else 0.2
        assert sep == pytest.approx(want)
    # after the first step the feet' midpoint moves vy T per step on average
    assert (mids[5] - mids[1]) / 4 == pytest.approx(vy * P.period)


def test_footsteps_turning_follows_the_circle():
    P = _planner()
    vx, wz = 0.2, 0.3
    feet = [np.array([0.0, 0.1, 0.0]), np.array([0.0, -0.1, 0.0])]
    steps = P.plan(0.0, feet, np.zeros(3), LEFT, [(vx, 0.0, wz)] * 8)
    R = vx / wz
    for k, s in enumerate(steps):
        yaw = (k + 1) * wz * P.period
        assert s.target[2] == pytest.approx(yaw)
        # the foot is w/2 beside the body on the circle of radius vx / wz about (0, R)
        body = np.array([R * math.sin(yaw), R * (1 - math.cos(yaw))])
        side = 1.0 if s.swing == LEFT else -1.0
        np.testing.assert_allclose(s.target[:2], body + side * 0.1 * np.array([-math.sin(yaw), math.cos(yaw)]),
                                   atol=1e-9)


def test_footsteps_command_beyond_the_limits_is_an_error():
    P = _planner()
    P.check_command(0.3, 0.1, 0.35)  # on the limits
    for cmd, what in (((0.31, 0, 0), "step length"), ((0, 0.11, 0), "lateral"), ((0, 0, -0.4), "yaw"),
                      ((math.nan, 0, 0), "finite")):
        with pytest.raises(InfeasibleCommandError, match=what):
            P.check_command(*cmd)
    with pytest.raises(ConfigError):
        FootstepPlanner(0.2, 0.0, 0.2, StepLimits(0.3, 0.2, 0.35))
    with pytest.raises(ConfigError):
        StepLimits(0.3, -1.0, 0.35)


def test_zmp_segments_single_support_on_the_stance_sole():
    P = _planner()
    feet = [np.array([0.0, 0.1, 0.0]), np.array([0.0, -0.1, 0.0])]
    steps = P.plan(1.0, feet, np.zeros(3), RIGHT, [(0.2, 0.0, 0.0)] * 2, stop=True)
    c = np.array([-0.005, 0.0])
    segs = zmp_segments(0.0, [-0.005, 0.0], steps, feet, c, stand_after=True)
    plan = DCMPlan(segs, lipm_omega(0.87))
    for s in steps:
        st = foot_point(feet[s.stance], c)
        for t in np.linspace(s.t_lift + 1e-6, s.t_touch - 1e-6, 5):
            np.testing.assert_allclose(plan.evaluate(t)[2], st, atol=1e-12)
        feet[s.swing] = s.target
    # after the stop the ZMP and the DCM rest at the midpoint of the feet
    mid = 0.5 * (foot_point(feet[0], c) + foot_point(feet[1], c))
    np.testing.assert_allclose(plan.evaluate(steps[-1].t_end + 1.0)[0], mid, atol=1e-12)


# ------------------------------------------------------------------------------------ support polygon
def test_support_polygon_margin_and_projection():
    sole = (0.1, 0.11, 0.069, 0.069)
    poly = support_polygon([np.array([0.0, 0.0, 0.0])], sole)
    assert len(poly) == 4
    assert polygon_margin([0.0, 0.0], poly) == pytest.approx(0.069)
    assert polygon_margin([0.09, 0.0], poly) == pytest.approx(0.01)
    assert polygon_margin([0.2, 0.0], poly) == pytest.approx(-0.1)
    assert polygon_margin([0.2, 0.169], poly) == pytest.approx(-math.hypot(0.1, 0.1))
    np.testing.assert_allclose(project_to_polygon([0.3, 0.0], poly), [0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(project_to_polygon([0.3, 0.0], poly, 0.01), [0.09, 0.0], atol=1e-12)
    np.testing.assert_allclose(project_to_polygon([0.0, 0.01], poly, 0.01), [0.0, 0.01], atol=1e-12)
    # two feet: the hull of 8 corners has 4 outer corners (a rectangle)
    two = support_polygon([np.array([0.0, 0.1, 0.0]), np.array([0.0, -0.1, 0.0])], sole)
    assert len(two) == 4
    assert polygon_margin([0.0, 0.0], two) == pytest.approx(0.1)
    # a rotated foot: margin is invariant
    rot = support_polygon([np.array([1.0, 2.0, 0.7])], sole)
    p = foot_point([1.0, 2.0, 0.7], [0.05, 0.0])
    assert polygon_margin(p, rot) == pytest.approx(0.05)
    assert len(convex_hull([[0, 0], [1, 0], [0.5, 0], [1, 1], [0, 1], [0.5, 0.5]])) == 4


# ------------------------------------------------------------------------------------ profiles
@pytest.mark.slow
def test_g1_profile_soles_and_urdf_torque_limits():
    import example_robot_data as erd
    import pinocchio as pin
    from wbc.plants import MujocoPlant

    g1 = wbc.load_robot("g1")
    ref = erd.load("g1").model
    # the real torque limits of the URDF (no override in the profile)
    np.testing.assert_array_equal(g1.tau_limit, ref.effortLimit[6:])
    assert g1.tau_limit.max() == 139.0 and g1.tau_limit.min() == 5.0
    # the sole frames lie on the plane through the bottom of the URDF's foot collision spheres
    g1.update(g1.standing_configuration(), np.zeros(g1.nv))
    d = ref.createData()
    col = erd.load("g1").collision_model
    pin.framesForwardKinematics(ref, d, g1.standing_configuration())
    gd = pin.GeometryData(col)
    pin.updateGeometryPlacements(ref, d, col, gd)
    for f, link in zip(g1.profile.feet, ("left_ankle_roll_link", "right_ankle_roll_link")):
        lid = ref.getFrameId(link)
        bottoms = [gd.oMg[k].translation[2] - o.geometry.radius for k, o in enumerate(col.geometryObjects)
                   if o.parentFrame == lid and o.geometry.__class__.__name__ == "Sphere"]
        assert len(bottoms) == 4
        assert g1.frame_position(f)[2] == pytest.approx(min(bottoms), abs=1e-9)
        assert abs(g1.frame_position(f)[2]) < 1e-9  # standing: the soles on z = 0
    # bent knees in the nominal posture (not the URDF's singular straight legs)
    assert g1.q0[7 + 3] == pytest.approx(0.6)
    plant = MujocoPlant(g1)
    assert plant.sole == g1.profile.sole
    assert all(abs(z) < 1e-12 for z in plant.foot_lowest_z(plant.state()[0]).values())


@pytest.mark.slow
def test_profile_frames_and_walk_table_errors(tmp_path):
    from wbc.profiles import load_profile

    base = 'name = "x"\n[source]\nexample_robot_data = "g1"\n'
    for body, what in (('[frames.a]\nparent = "pelvis"\n', "parent"),
                       ('[frames.a]\nparent = "pelvis"\nxyz = [0, 0]\n', "xyz"),
                       ('[walk]\nstep_width = -0.1\n', "step_width"),
                       ('[walk]\nstride = 0.1\n', "unknown")):
        f = tmp_path / "x.toml"
        f.write_text(base + body)
        with pytest.raises(ConfigError, match=what):
            load_profile(f)
    f = tmp_path / "y.toml"
    f.write_text(base + '[frames.a]\nparent = "no_such_link"\nxyz = [0, 0, 0]\n')
    with pytest.raises(ModelError, match="no_such_link"):
        wbc.load_robot("g1", profile=load_profile(f))


# ------------------------------------------------------------------------------------ bad input
@pytest.mark.slow
def test_walking_rejects_non_humanoids_and_robots_without_soles(tmp_path):
    from wbc.profiles import load_profile
    from wbc.run_humanoid import simulate_humanoid
    from wbc.scenario import Scenario
    from wbc.biped_walking import WalkingController

    with pytest.raises(ConfigError, match="biped"):
        WalkingController(wbc.load_robot("solo12"))
    # Talos without its [feet] sole: a clear error, not a traceback deep in the plant
    text = (wbc.profiles.data_dir("robots") / "talos.toml").read_text()
    f = tmp_path / "talos_nosole.toml"
    f.write_text("\n".join(line for line in text.splitlines() if not line.startswith("sole")))
    bare = wbc.load_robot("talos", profile=load_profile(f))
    with pytest.raises(ConfigError, match="no soles"):
        WalkingController(bare)
    sc = Scenario(name="walk", robot="talos", duration=1.0, gait="trot", command=(0.2, 0.0, 0.0))
    with pytest.raises(ConfigError, match="quadruped gait"):
        simulate_humanoid(sc, write_files=False, progress=False)
    sc = Scenario(name="walk", robot="solo12", duration=1.0, gait="walk", command=(0.1, 0.0, 0.0))
    with pytest.raises(ConfigError, match="humanoid"):
        simulate_humanoid(sc, write_files=False, progress=False)


@pytest.mark.slow
def test_walking_command_beyond_the_step_limits_is_an_error():
    from wbc.run_humanoid import simulate_humanoid
    from wbc.scenario import Scenario
    from wbc.biped_walking import WalkingController

    talos = wbc.load_robot("talos")
    ctl = WalkingController(talos)
    # Talos: T = 1 s, max step 0.3 m -> at most 0.3 m/s; lateral 0.2 m -> |vy| <= 0.1; yaw 0.35 rad/s
    ctl.set_command(0.3, 0.0, 0.0)
    for cmd in ((0.5, 0.0, 0.0), (0.0, 0.15, 0.0), (0.0, 0.0, 0.5)):
        with pytest.raises(InfeasibleCommandError, match="beyond the robot"):
            ctl.set_command(*cmd)
    sc = Scenario(name="walk", robot="talos", duration=1.0, gait="walk", command=(0.8, 0.0, 0.0))
    with pytest.raises(InfeasibleCommandError, match="step length"):
        simulate_humanoid(sc, write_files=False, progress=False)


# ------------------------------------------------------------------------------------ closed loops
_RUNS: dict = {}


def _run(robot, name, duration, cmd=None, pushes=(), gait="walk", out_dir=None):
    from wbc.run_humanoid import simulate_humanoid
    from wbc.scenario import Scenario

    key = (robot, name, duration, cmd, tuple(map(str, pushes)), gait, out_dir is not None)
    if key not in _RUNS:
        sc = Scenario(name=name, robot=robot, duration=duration, gait=gait, command=cmd or (0.0, 0.0, 0.0),
                      pushes=list(pushes))
        with tape() as tp:
            s = simulate_humanoid(sc, progress=False, write_files=out_dir is not None, out_dir=out_dir)
        # the QP's torques before the controller's clip, against the limits of the Pinocchio model /
        # profile file (tests/_reference.py): ticks beyond them (by more than the solvers' 1e-5 N m)
        limit = torque_limits(wbc.load_robot(robot))
        s["qp_tau_over_limit"] = tp.tau_qp_ratio(limit)
        s["qp_ticks_over_limit"] = tp.over_limit(limit)
        s["clipped_ticks"] = tp.clipped_ticks
        s["not_solved"] = [(k, st, m) for k, (st, m) in enumerate(zip(tp.status, tp.message)) if st != "solved"][:3]
        _RUNS[key] = s
    return _RUNS[key]


def _check_walk(s, v_cmd, *, min_steps, rel=0.2, zmp_tol=0.0, max_degraded=0):
    """The walk's claims: no fall, no failed tick, at most ``max_degraded`` degraded ones (0 unless a
    run measured some: the count is in the caller's comment), no torque beyond the limits before
    the clip, the speed, the torso band, the ZMP in the sole, the slip."""
    msg = {k: s[k] for k in ("fell_at_s", "mean_speed", "steps", "zmp_margin_single_support_min_m",
                             "foot_slip_max_m", "torso_roll", "torso_pitch", "status", "torque_clips",
                             "qp_tau_over_limit", "qp_ticks_over_limit", "clipped_ticks", "not_solved")}
    print(msg)
    assert not s["fell"], msg
    assert s["status"]["failed"] == 0 and s["status"]["degraded"] <= max_degraded, msg
    # the QP's own torques (before the clip) within the limits, so nothing clipped, in the plant either
    assert s["qp_ticks_over_limit"] == 0 and s["clipped_ticks"] == 0 and s["torque_clips"] == 0, msg
    assert s["steps"] >= min_steps, msg
    for k, v in zip(("vx", "vy", "wz"), v_cmd):
        if v != 0.0:
            assert abs(s["mean_speed"][k] - v) <= rel * abs(v), msg
    assert max(abs(x) for x in s["torso_roll"] + s["torso_pitch"]) < 0.1, msg
    # the measured ZMP (plant contact forces) stays inside the stance sole on every single-support tick
    assert s["zmp_margin_single_support_min_m"] > -zmp_tol, msg
    if zmp_tol == 0.0:
        assert s["zmp_outside_ticks_single_support"] == 0, msg
    assert s["foot_slip_max_m"] < 0.01, msg


@pytest.mark.slow
def test_talos_starts_walking_and_stops_short():
    """3.5 s: the start (1 s of double support moving the ZMP onto the left sole, the right foot
    steps first), two steps toward 0.2 m/s (the command ramps at 0.5 m/s^2); the acceptance checks
    of the 10 s walk except the mean speed, on a short run."""
    s = _run("talos", "walk", 3.5, (0.2, 0.0, 0.0))
    _check_walk(s, (0.0, 0.0, 0.0), min_steps=2)
    assert s["distance_m"] > 0.2
    assert s["foot_slip_max_m"] < 0.002


@pytest.mark.slow
def test_talos_walks_10s_forward():
    s = _run("talos", "walk", 10.0, (0.2, 0.0, 0.0))
    _check_walk(s, (0.2, 0.0, 0.0), min_steps=8)


@pytest.mark.slow
def test_humanoid_run_writes_files_and_playback_shows_the_robot(tmp_path):
    """A short Talos run writes playback.html, plots.png and summary.json; headless Chromium draws
    the humanoid in playback.html (solid non-sky shapes near the centre, where the camera follows
    the base), compared with the same scene without geometry (test_viewer's screenshot helpers)."""
    import json as _json

    import pinocchio as pin
    from test_viewer import _blob_pixels, _center, _screenshot

    from wbc.viewer.playback import write_playback

    s = _run("talos", "walk", 0.3, (0.2, 0.0, 0.0), out_dir=tmp_path)
    for name in ("playback.html", "plots.png", "summary.json"):
        assert (tmp_path / name).is_file(), name
    summ = _json.loads((tmp_path / "summary.json").read_text())
    assert summ["robot"] == "talos" and summ["steps"] == s["steps"]
    for k in ("zmp_margin_min_m", "foot_slip_max_m", "torso_roll", "torso_pitch", "step_time_us"):
        assert k in summ
    from PIL import Image

    assert Image.open(tmp_path / "plots.png").size[0] == 1600
    talos = wbc.load_robot("talos")
    qs = np.tile(talos.q0, (10, 1))
    empty = write_playback(tmp_path / "empty.html", talos.model, pin.GeometryModel(), qs, 0.03)
    img = _screenshot(tmp_path / "playback.html", tmp_path / "robot.png", tmp_path)
    ref = _screenshot(empty, tmp_path / "empty.png", tmp_path)
    assert img.std() > 20
    robot_px = int(_center(_blob_pixels(img)).sum())
    empty_px = int(_center(_blob_pixels(ref)).sum())
    area = _center(img[..., 0]).size
    assert empty_px < 0.002 * area, empty_px
    assert robot_px > 0.01 * area, (robot_px, empty_px)


def test_g1_walks_at_0p3_short():
    """G1 at 0.3 m/s, 4 s (about 6 steps of 0.15 m, step period 0.5 s). Without the
    angular-momentum feedforward (WalkingGains.ldot_ff) the swing leg's angular-momentum rate put
    the measured ZMP on the sole's toe / heel edge (ankle pitch at its 35 N m limit) and G1 fell at
    1.4-2.2 s after 1-3 steps; with the 0.6 s step (0.45 + 0.15 s) it fell after 6 steps (4.5 s).
    Measured with both fixes: no fall, vx 0.296, ZMP margin in single support +4.6 mm."""
    s = _run("g1", "walk", 4.0, (0.3, 0.0, 0.0))
    # seen 1 degraded tick of 4000 (t = 2.861 s: "no back end solved level(s) 'level1': kept the
    # optimum of the levels above there (hard rows hold)"; since DAQP's failed levels are no longer
    # retried with ProxSuite, d8753d8)
    _check_walk(s, (0.3, 0.0, 0.0), min_steps=5, zmp_tol=5e-4, max_degraded=3)


@pytest.mark.slow
def test_walking_angular_momentum_feedforward_moves_the_com_command():
    """The CoM acceleration command is the LIPM one plus the ZMP shift of the angular-momentum
    rate: c'' = w^2 (c - p) + (-Ldot_y, Ldot_x) / (m z)."""
    from wbc.biped_walking import WalkingController

    robot = wbc.load_robot("g1")
    ctl = WalkingController(robot)
    q, v = robot.standing_configuration(), np.zeros(robot.nv)
    ctl.ldot[:] = 0.0
    ctl.compute(0.0, q, v)
    a0 = ctl.com._a_ref.copy()
    ctl.ldot[:] = [2.0, -3.0, 0.0]
    ctl.compute(0.001, q, v)
    a1 = ctl.com._a_ref
    mz = ctl.mass_g / ctl.omega ** 2
    np.testing.assert_allclose(a1[:2] - a0[:2], np.array([3.0, 2.0]) / mz, rtol=1e-6, atol=1e-9)


@pytest.mark.slow
def test_walking_zmp_clamp_blends_toward_the_loaded_sole():
    """A ZMP command between the feet: on the hull of both soles when both carry weight, on the
    loaded sole alone when the other's force bound is zero, and in between, by the share of the
    weight the ramped sole may carry (w f_max / (m g), f_max = 2 m g), while it ramps."""
    from wbc.gaits.support import project_to_polygon, support_polygon
    from wbc.biped_walking import WalkingController

    ctl = WalkingController(wbc.load_robot("g1"))
    mid = ctl._midpoint()
    assert np.allclose(ctl._clamp_zmp(mid, [1.0, 1.0]), mid)
    left = project_to_polygon(mid, support_polygon([ctl.feet_pose[0]], ctl.sole), ctl.zmp_margin)
    assert np.allclose(ctl._clamp_zmp(mid, [1.0, 0.0]), left)
    assert np.allclose(ctl._clamp_zmp(mid, [1.0, 0.25]), left + 0.5 * (mid - left))
    assert np.allclose(ctl._clamp_zmp(mid, [0.6, 1.0]), mid)


@pytest.mark.slow
def test_walking_lift_gate_holds_the_double_support_while_the_dcm_is_beyond_reach():
    """Step timing: in the double support after a touchdown the next lift-off waits (this step's
    end and the later steps shift by a tick) while the DCM predicted at the next touchdown, run
    from the stance sole's inner CoP edge, lies laterally beyond the farthest landing (width +
    max_lateral) less the gate margin; a DCM between the feet does not hold it."""
    from wbc.biped_walking import WalkingController

    ctl = WalkingController(wbc.load_robot("g1"))
    # the right foot just landed (stance of the next step, a left swing)
    ctl.steps = ctl.planner.plan(0.5, ctl.feet_pose, ctl.body, RIGHT, [(0.2, 0.0, 0.0)] * 3)
    step, nxt = ctl.steps[0], ctl.steps[1]
    step.lifted = True
    t = step.t_touch + 0.01
    ends = (step.t_end, nxt.t_lift, nxt.t_touch, ctl.steps[2].t_lift)
    right = foot_point(ctl.feet_pose[RIGHT], ctl.sole_centre)
    # (the ZMP command at the DCM: it stays where it is until the lift-off)
    ctl.p_cmd = right + [0.0, 0.03]
    # between the feet, near the right sole: lifts on time
    ctl._lift_gate(t, step, right + [0.0, 0.03])
    assert (step.t_end, nxt.t_lift, nxt.t_touch, ctl.steps[2].t_lift) == ends and ctl.lift_delays == 0.0
    # 10 cm toward the left foot (a push toward the old stance foot): e^{w 0.4} ~ 4.6 times that
    # at the left touchdown, beyond the 0.387 m reach less 0.1 m: held, the left foot's unloading
    # ramp starting over (the lift-off a full double support ahead, 0.01 s later), then a tick more
    # per tick
    ctl.p_cmd = right + [0.0, 0.10]
    ctl._lift_gate(t, step, right + [0.0, 0.10])
    d0 = t + ctl.planner.t_double - ends[1]
    assert d0 == pytest.approx(0.01)
    assert np.allclose((step.t_end, nxt.t_lift, nxt.t_touch, ctl.steps[2].t_lift), np.array(ends) + d0)
    dt = ctl.dt
    ctl._lift_gate(t + dt, step, right + [0.0, 0.10])
    assert np.allclose((step.t_end, nxt.t_lift, nxt.t_touch, ctl.steps[2].t_lift), np.array(ends) + d0 + dt)
    assert ctl.lift_delays == pytest.approx(d0 + dt)
    # the hold is bounded per step
    for _ in range(int(ctl.lift_gate_max_delay / dt) + 10):
        ctl._lift_gate(t, step, right + [0.0, 0.10])
    assert ctl.lift_delays == pytest.approx(ctl.lift_gate_max_delay, abs=2 * dt)


@pytest.mark.slow
@pytest.mark.parametrize("start, torso_band", [(2.5, 0.1), (2.8, 0.15)])
def test_g1_survives_lateral_pushes_while_walking(start, torso_band):
    """G1 at 0.2 m/s, pushed +y by 0.2 m/s every 3 s (walk_push: the first one at 2.5 s, at the
    start of a left stance: the DCM goes 5.2 cm toward the stance foot's outer edge of a 6 cm wide
    sole; the right foot lands inside, and the lift-off gate holds the double support until the left
    step can land beyond the DCM; 2.8 s: late in the left stance). Measured: held 10 s, 3 pushes,
    0.126 s (2.5) / 0.458 s (2.8) of delay in all, slip 4.9 / 5.2 mm, torso roll / pitch within
    0.006 / 0.133 rad (2.8: a roll of -0.133 rad, the pitch within 0.04); without the gate it fell at 3.9-4.7 s / 3.75 s.
    (2.8, since a level DAQP fails is no longer retried with ProxSuite, d8753d8: 4 ticks of 10000
    "degraded" instead, a roll of -0.151 rad, slip 8.1 mm, vx 0.193, and the band was widened to 0.2;
    at a6e6e06: 4 degraded ticks ("no back end solved level(s) 'level1'", t = 1.861, 5.176, 6.176,
    6.433 s), a roll of -0.118 rad, the pitch within 0.026, slip 5.1 mm, vx 0.189: the band is back
    at 0.15 rad, the push's, not the walk's 0.1.) No torque beyond the limits before the clip, no
    tick clipped."""
    s = _run("g1", "walk_push", 10.0, (0.2, 0.0, 0.0),
             pushes=({"start": start, "every": 3.0, "velocity": [0.0, 0.2, 0.0]},))
    assert len(s["pushes"]) == 3
    assert not s["fell"] and s["status"]["failed"] == 0, s
    assert s["status"]["degraded"] <= 12, s  # seen 4 of 10000 (start 2.8)
    assert s["qp_ticks_over_limit"] == 0 and s["clipped_ticks"] == 0, s
    assert max(abs(x) for x in s["torso_roll"] + s["torso_pitch"]) < torso_band, s
    assert abs(s["mean_speed"]["vx"] - 0.2) <= 0.04, s
    assert s["foot_slip_max_m"] < 0.01, s


@pytest.mark.slow
def test_g1_walks_10s_forward():
    """G1 at 0.2 m/s (step period 0.5 s, 0.1 m steps). Its soles are 6 cm wide and its ankles
    give 35 N m; 0.5 mm of tolerance for MuJoCo's contact points (penetration midpoints).
    Measured: margin in single support +9.4 mm, 18 steps, slip 2.3 mm."""
    s = _run("g1", "walk", 10.0, (0.2, 0.0, 0.0))
    # seen 3 degraded ticks of 10000 (t = 1.861, 7.361, 7.861 s: "no back end solved level(s)
    # 'level1'", hard rows held)
    _check_walk(s, (0.2, 0.0, 0.0), min_steps=12, zmp_tol=5e-4, max_degraded=12)


@pytest.mark.slow
def test_g1_walks_10s_forward_at_0p3():
    """G1 at 0.3 m/s for 10 s (measured: vx 0.299, 18 steps, ZMP margin in single support
    +8.3 mm, none outside; slip 2.2 mm; torso roll / pitch within 0.006 rad)."""
    s = _run("g1", "walk", 10.0, (0.3, 0.0, 0.0))
    # seen 4 degraded ticks of 10000 (DAQP solved no level 'level1' there, hard rows held)
    _check_walk(s, (0.3, 0.0, 0.0), min_steps=15, zmp_tol=5e-4, max_degraded=12)


@pytest.mark.slow
def test_g1_turns_and_walks_sideways():
    s = _run("g1", "walk_turn", 6.0, (0.1, 0.0, 0.3))
    # seen 1 degraded tick of 6000 (t = 1.861 s, "no back end solved level(s) 'level1'", hard rows
    # held), as in the 10 s walks below
    _check_walk(s, (0.0, 0.0, 0.3), min_steps=7, zmp_tol=5e-4, max_degraded=12)
    s = _run("g1", "walk_side", 6.0, (0.0, 0.1, 0.0))
    # seen 4 degraded ticks of 6000 (t = 1.361, 1.861, 4.861 s ..., the same message, hard rows held)
    _check_walk(s, (0.0, 0.1, 0.0), min_steps=7, zmp_tol=5e-4, max_degraded=12)


@pytest.mark.slow
def test_talos_turns_and_walks_sideways():
    s = _run("talos", "walk_turn", 6.0, (0.1, 0.0, 0.3))
    _check_walk(s, (0.0, 0.0, 0.3), min_steps=4)
    s = _run("talos", "walk_side", 6.0, (0.0, 0.1, 0.0))
    _check_walk(s, (0.0, 0.1, 0.0), min_steps=4)


@pytest.mark.slow
def test_talos_survives_lateral_pushes_while_walking():
    s = _run("talos", "walk_push", 7.0, (0.2, 0.0, 0.0),
             pushes=({"start": 2.5, "every": 3.0, "velocity": [0.0, 0.2, 0.0]},))
    assert len(s["pushes"]) == 2
    assert not s["fell"] and s["status"]["failed"] == 0, s
    assert max(abs(x) for x in s["torso_roll"] + s["torso_pitch"]) < 0.1, s


@pytest.mark.slow
def test_talos_standing_push_is_caught_by_a_capture_step():
    """A forward push of 0.4 m/s puts the DCM 0.4 / w = 0.12 m ahead, beyond the toes (0.09 m
    ahead of the CoM): ankle torque alone cannot bring it back; the capture step does."""
    s = _run("talos", "stand_push", 3.5, gait="stand",
             pushes=({"start": 1.0, "velocity": [0.4, 0.0, 0.0]},))
    assert s["capture_steps"] >= 1, s
    assert not s["fell"] and s["status"]["failed"] == 0, s
    assert s["steps"] >= 2, s  # the capture step and the closing step
