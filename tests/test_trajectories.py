"""Tests for wbc.trajectories: point-to-point profiles, paths, attitudes, the minimum-jerk polynomial."""

import numpy as np
import pinocchio as pin
import pytest

from wbc.spatial import euler_to_matrix, rotvec_log
from wbc.trajectories import (
    CircularPath,
    CubicPTP,
    EulerAttitude,
    GeodesicAttitude,
    LinearSegment,
    MinimumJerkSegment,
    QuinticPTP,
    TrapezoidalPTP,
    make_timing,
    minimum_jerk,
    minimum_jerk_ramp,
)
from wbc.errors import InputError

RNG_SEED = 42
H = 1e-6


def fd(traj_fn, t, h=H):
    """Central difference of a function returning an array."""
    return (np.asarray(traj_fn(t + h)) - np.asarray(traj_fn(t - h))) / (2 * h)


def check_derivatives(traj, ts, atol_v=1e-6, atol_a=1e-5):
    for t in ts:
        _, v, a = traj.sample(t)
        np.testing.assert_allclose(v, fd(lambda x: traj.sample(x)[0], t), atol=atol_v)
        np.testing.assert_allclose(a, fd(lambda x: traj.sample(x)[1], t), atol=atol_a)


def interior_times(tf, n=37, t0=0.0, g=None):
    g = g or np.random.default_rng(RNG_SEED)
    return t0 + g.uniform(0.01, 0.99, n) * tf


# ------------------------------------------------------------------ cubic
def test_cubic_boundary_conditions_and_derivatives():
    g = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        qi, qf, qdi, qdf = g.normal(size=(4, 3))
        tf, t0 = g.uniform(0.5, 3.0), g.uniform(-1, 1)
        tr = CubicPTP(qi, qf, tf, qdi, qdf, t0=t0)
        q0, v0, _ = tr.sample(t0)
        q1, v1, _ = tr.sample(t0 + tf)
        np.testing.assert_allclose(q0, qi, atol=1e-12)
        np.testing.assert_allclose(q1, qf, atol=1e-12)
        np.testing.assert_allclose(v0, qdi, atol=1e-12)
        np.testing.assert_allclose(v1, qdf, atol=1e-12)
        check_derivatives(tr, interior_times(tf, 10, t0, g))
        # vectorized sampling equals pointwise sampling
        ts = np.linspace(t0 - 0.5, t0 + tf + 0.5, 41)
        Q, V, A = tr.sample(ts)
        assert Q.shape == (41, 3)
        for k in (0, 7, 20, 40):
            np.testing.assert_allclose(Q[k], tr.sample(ts[k])[0], atol=1e-12)
            np.testing.assert_allclose(V[k], tr.sample(ts[k])[1], atol=1e-12)
        # hold outside the interval
        np.testing.assert_allclose(Q[0], qi, atol=1e-12)
        np.testing.assert_allclose(Q[-1], qf, atol=1e-12)
        np.testing.assert_allclose(V[-1], 0.0)


def test_cubic_scalar_returns_scalars():
    tr = CubicPTP(0.0, 2.0, 2.0)
    q, v, a = tr.sample(1.0)
    assert np.ndim(q) == 0 and np.isclose(q, 1.0) and np.isclose(v, 1.5) and np.isclose(a, 0.0)


# ------------------------------------------------------------------ trapezoid
@pytest.mark.parametrize("qi,qf", [(0.0, 1.0), (0.5, -1.2)])
def test_trapezoidal_from_acceleration(qi, qf):
    tf = 2.0
    D = abs(qf - qi)
    for acc in (4 * D / tf**2, 1.5 * 4 * D / tf**2, 10 * D):
        tr = TrapezoidalPTP(qi, qf, tf, qdd_c=acc)
        tc = tf / 2 - 0.5 * np.sqrt((tf**2 * acc - 4 * D) / acc)
        np.testing.assert_allclose(tr.t_c, tc, atol=1e-12)
        np.testing.assert_allclose(tr.sample(0.0)[0], qi, atol=1e-12)
        np.testing.assert_allclose(tr.sample(tf)[0], qf, atol=1e-12)
        np.testing.assert_allclose([tr.sample(0.0)[1], tr.sample(tf)[1]], 0.0, atol=1e-12)
        # midpoint q_m = (qi + qf)/2 at t_m = tf/2 
        np.testing.assert_allclose(tr.sample(tf / 2)[0], 0.5 * (qi + qf), atol=1e-12)
        # acceleration magnitude and sign follow qf - qi
        np.testing.assert_allclose(tr.sample(0.5 * tc)[2], np.sign(qf - qi) * acc, atol=1e-12)
        # continuity of position and velocity at the phase switches
        for ts in (tc, tf - tc):
            for k in (0, 1):
                np.testing.assert_allclose(tr.sample(ts - 1e-9)[k], tr.sample(ts + 1e-9)[k], atol=1e-7)
        ts = [x for x in interior_times(tf) if abs(x - tc) > 1e-4 and abs(x - tf + tc) > 1e-4]
        check_derivatives(tr, ts)


def test_trapezoidal_from_cruise_velocity():
    qi, qf, tf = -0.3, 1.7, 4.0
    D = qf - qi
    for vc in (1.01 * D / tf, 1.5 * D / tf, 2 * D / tf):
        tr = TrapezoidalPTP(qi, qf, tf, qd_c=vc)
        np.testing.assert_allclose(tr.t_c, (qi - qf + vc * tf) / vc, atol=1e-12)
        np.testing.assert_allclose(tr.qdd_c, vc**2 / (qi - qf + vc * tf), atol=1e-12)
        np.testing.assert_allclose(tr.sample(tf / 2)[1], vc, atol=1e-12)  # cruise velocity
        np.testing.assert_allclose(tr.sample(tf)[0], qf, atol=1e-12)
        np.testing.assert_allclose(tr.sample(tf / 2)[0], 0.5 * (qi + qf), atol=1e-12)


def test_trapezoidal_vector_and_constant_component():
    qi = np.array([0.0, 1.0, 2.0])
    qf = np.array([1.0, 1.0, -2.0])
    tr = TrapezoidalPTP(qi, qf, 2.0, qdd_c=[2.0, 1.0, 8.0])
    Q, V, A = tr.sample(np.linspace(0, 2, 51))
    np.testing.assert_allclose(Q[:, 1], 1.0)
    np.testing.assert_allclose(Q[-1], qf, atol=1e-12)
    np.testing.assert_allclose(V[[0, -1]], 0.0, atol=1e-12)


def test_trapezoidal_feasibility_errors():
    with pytest.raises(ValueError, match=r"4\|qf - qi\|/tf\^2"):
        TrapezoidalPTP(0.0, 1.0, 1.0, qdd_c=3.9)
    with pytest.raises(ValueError, match="qd_c"):
        TrapezoidalPTP(0.0, 1.0, 1.0, qd_c=1.0)  # = |D|/tf, strict bound
    with pytest.raises(ValueError, match="qd_c"):
        TrapezoidalPTP(0.0, 1.0, 1.0, qd_c=2.01)
    with pytest.raises(ValueError, match="exactly one"):
        TrapezoidalPTP(0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="exactly one"):
        TrapezoidalPTP(0.0, 1.0, 1.0, qdd_c=5.0, qd_c=1.5)
    with pytest.raises(ValueError):
        TrapezoidalPTP([0.0, 0.0], [1.0, 3.0], 1.0, qdd_c=[5.0, 5.0])  # second infeasible
    with pytest.raises(ValueError, match="tf"):
        CubicPTP(0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="qi"):
        CubicPTP([0.0, np.nan], 1.0, 1.0)


# ------------------------------------------------------------------ quintic
def test_quintic_min_jerk():
    g = np.random.default_rng(RNG_SEED)
    qi, qf = g.normal(size=(2, 4))
    tf = 0.8
    tr = QuinticPTP(qi, qf, tf)
    for t, q in ((0.0, qi), (tf, qf)):
        p, v, a = tr.sample(t)
        np.testing.assert_allclose(p, q, atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(a, 0.0, atol=1e-12)
    np.testing.assert_allclose(tr.sample(tf / 2)[0], 0.5 * (qi + qf), atol=1e-12)
    np.testing.assert_allclose(tr.sample(tf / 2)[1], 1.875 * (qf - qi) / tf, atol=1e-12)
    check_derivatives(tr, interior_times(tf, 15))


def test_minimum_jerk_polynomial_closed_form_and_derivatives():
    # the expanded monomials, term by term (an independent writing of the polynomial and its
    # derivatives), and central differences of the value and of the first derivative
    u = np.random.default_rng(RNG_SEED).uniform(-0.5, 1.5, 41)  # unclamped: also outside [0, 1]
    s, ds, dds = minimum_jerk(u)
    np.testing.assert_allclose(s, 10 * u**3 - 15 * u**4 + 6 * u**5, atol=1e-12)
    np.testing.assert_allclose(ds, 30 * u**2 - 60 * u**3 + 30 * u**4, atol=1e-12)
    np.testing.assert_allclose(dds, 60 * u - 180 * u**2 + 120 * u**3, atol=1e-11)
    h = 1e-6
    np.testing.assert_allclose(ds, (minimum_jerk(u + h)[0] - minimum_jerk(u - h)[0]) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(dds, (minimum_jerk(u + h)[1] - minimum_jerk(u - h)[1]) / (2 * h), atol=1e-6)
    # rest to rest: s(0) = 0, s(1) = 1, s' = s'' = 0 at both ends; symmetric s(1 - u) = 1 - s(u)
    assert minimum_jerk(0.0) == (0.0, 0.0, 0.0)
    assert minimum_jerk(1.0) == (1.0, 0.0, 0.0)
    np.testing.assert_allclose(minimum_jerk(1.0 - u)[0], 1.0 - s, atol=1e-12)
    # floats in, floats out (the scalar hot path)
    assert all(type(x) is float for x in minimum_jerk(0.3))


def test_minimum_jerk_ramp_time_scaling_and_hold():
    t0, T = 0.4, 0.7
    for t in np.random.default_rng(RNG_SEED).uniform(t0 + 1e-3, t0 + T - 1e-3, 25):
        s, ds, dds = minimum_jerk_ramp(t, t0, T)
        u = (t - t0) / T
        assert s == pytest.approx(10 * u**3 - 15 * u**4 + 6 * u**5, abs=1e-12)
        h = 1e-6
        assert ds == pytest.approx((minimum_jerk_ramp(t + h, t0, T)[0] - minimum_jerk_ramp(t - h, t0, T)[0]) / (2 * h),
                                   abs=1e-7)
        assert dds == pytest.approx((minimum_jerk_ramp(t + h, t0, T)[1] - minimum_jerk_ramp(t - h, t0, T)[1]) / (2 * h),
                                    abs=1e-5)
    assert minimum_jerk_ramp(t0 - 1.0, t0, T) == (0.0, 0.0, 0.0)
    assert minimum_jerk_ramp(t0, t0, T) == (0.0, 0.0, 0.0)
    assert minimum_jerk_ramp(t0 + T, t0, T) == (1.0, 0.0, 0.0)
    assert minimum_jerk_ramp(t0 + 5.0, t0, T) == (1.0, 0.0, 0.0)
    # the peak velocity of a rest-to-rest minimum-jerk move is 15/8 of the mean velocity
    assert minimum_jerk_ramp(t0 + T / 2, t0, T)[1] == pytest.approx(1.875 / T, abs=1e-12)


def test_minimum_jerk_segment_against_closed_form():
    g = np.random.default_rng(RNG_SEED)
    p0, p1 = g.normal(size=(2, 3))
    t0, T = 0.25, 0.6
    seg = MinimumJerkSegment(p0, p1, t0, T)
    np.testing.assert_allclose(seg.end, p1, atol=1e-15)
    for t in g.uniform(t0, t0 + T, 20):
        p, v, a = (x.copy() for x in seg.evaluate(t))  # the segment's own arrays: the next call overwrites them
        u = (t - t0) / T
        np.testing.assert_allclose(p, p0 + (10 * u**3 - 15 * u**4 + 6 * u**5) * (p1 - p0), atol=1e-12)
        np.testing.assert_allclose(v, (30 * u**2 - 60 * u**3 + 30 * u**4) / T * (p1 - p0), atol=1e-12)
        np.testing.assert_allclose(a, (60 * u - 180 * u**2 + 120 * u**3) / T**2 * (p1 - p0), atol=1e-10)
        h = 1e-6
        np.testing.assert_allclose(v, (seg.evaluate(t + h)[0].copy() - seg.evaluate(t - h)[0].copy()) / (2 * h),
                                   atol=1e-6)
    # held at rest outside the interval; done() at the end
    for t, q in ((t0 - 0.1, p0), (t0 + T + 0.1, p1)):
        p, v, a = seg.evaluate(t)
        np.testing.assert_allclose(p, q, atol=1e-15)
        assert not v.any() and not a.any()
    assert not seg.done(t0 + 0.5 * T) and seg.done(t0 + T)
    # evaluate writes into the arrays given (a task's target and feed-forward), reset re-plans in place
    out = (np.zeros(3), np.zeros(3), np.zeros(3))
    r = seg.evaluate(t0 + 0.3 * T, out=out)
    assert all(x is y for x, y in zip(r, out))
    own = seg.evaluate(t0 + 0.3 * T)
    np.testing.assert_array_equal(own[0], out[0])
    d_before = seg.d
    assert seg.reset(p1, p0, 1.0, 0.5) is seg and seg.d is d_before
    np.testing.assert_allclose(seg.evaluate(1.5)[0], p0, atol=1e-15)
    np.testing.assert_allclose(seg.evaluate(1.0)[0], p1, atol=1e-15)


@pytest.mark.parametrize("bad", [dict(T=0.0), dict(T=-1.0), dict(T=float("nan")), dict(t0=float("inf")),
                                 dict(p1=[0.0, np.nan, 0.0]), dict(p0=[0.0, 0.0])])
def test_minimum_jerk_segment_bad_input(bad):
    kw = dict(p0=np.zeros(3), p1=np.ones(3), t0=0.0, T=1.0) | bad
    with pytest.raises(InputError):
        MinimumJerkSegment(**kw)


# ------------------------------------------------------------------ segment
@pytest.mark.parametrize("profile,kw", [("cubic", {}), ("quintic", {}), ("trapezoidal", {"qd_c": 1.2})])
def test_linear_segment(profile, kw):
    g = np.random.default_rng(RNG_SEED)
    p_i, p_f = g.normal(size=(2, 3))
    L = np.linalg.norm(p_f - p_i)
    tf = 1.5 * L  # qd_c = 1.2 in (L/tf, 2L/tf]
    seg = LinearSegment.from_profile(p_i, p_f, tf, profile, **kw)
    np.testing.assert_allclose(seg.sample(0.0)[0], p_i, atol=1e-12)
    np.testing.assert_allclose(seg.sample(tf)[0], p_f, atol=1e-12)
    P, V, A = seg.sample(np.linspace(0, tf, 33))
    u = (p_f - p_i) / L
    # on the segment, velocity parallel to it
    for p, v in zip(P, V):
        np.testing.assert_allclose(np.cross(p - p_i, u), 0.0, atol=1e-12)
        np.testing.assert_allclose(np.cross(v, u), 0.0, atol=1e-12)
    tc = getattr(seg.timing, "t_c", -1.0)
    ts = [t for t in interior_times(tf) if abs(t - tc) > 1e-4 and abs(t - tf + tc) > 1e-4]
    check_derivatives(seg, ts)
    with pytest.raises(ValueError, match="timing"):
        LinearSegment(p_i, p_f, make_timing(2 * L, tf))


# ------------------------------------------------------------------ circle
@pytest.mark.parametrize("profile,kw", [("cubic", {}), ("trapezoidal", {"qdd_c": 20.0})])
def test_circle_stays_on_circle(profile, kw):
    g = np.random.default_rng(RNG_SEED)
    c = g.normal(size=3)
    R = pin.exp3(g.normal(size=3))
    rho, tf = 0.4, 1.3
    circ = CircularPath.from_profile(c, rho, R, 2 * np.pi * rho, tf, profile, **kw)
    ts = np.linspace(0, tf, 101)
    P, V, A = circ.sample(ts)
    S, SD, SDD = circ.timing.sample(ts)
    normal = R[:, 2]
    np.testing.assert_allclose(np.linalg.norm(P - c, axis=1), rho, atol=1e-12)
    np.testing.assert_allclose((P - c) @ normal, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), np.abs(SD), atol=1e-12)  # speed = sdot
    np.testing.assert_allclose(np.einsum("ij,ij->i", V, P - c), 0.0, atol=1e-12)  # tangent
    np.testing.assert_allclose(P[0], c + rho * R[:, 0], atol=1e-12)
    np.testing.assert_allclose(P[-1], P[0], atol=1e-12)  # full turn
    # centripetal part of the acceleration: -sdot^2/rho towards the center
    radial = np.einsum("ij,ij->i", A, (P - c) / rho)
    np.testing.assert_allclose(radial, -(SD**2) / rho, atol=1e-10)
    tc = getattr(circ.timing, "t_c", -1.0)
    check_derivatives(circ, [t for t in interior_times(tf) if abs(t - tc) > 1e-4 and abs(t - tf + tc) > 1e-4])


# ------------------------------------------------------------------ attitude
def omega_fd(Cfun, t, h=H):
    W = (Cfun(t + h) - Cfun(t - h)) / (2 * h) @ Cfun(t).T
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def test_geodesic_attitude():
    g = np.random.default_rng(RNG_SEED)
    for _ in range(10):
        C_i, C_f = pin.exp3(g.normal(size=3)), pin.exp3(g.normal(size=3))
        tf = g.uniform(0.5, 2.0)
        att = GeodesicAttitude.from_profile(C_i, C_f, tf, "quintic")
        np.testing.assert_allclose(att.sample(0.0)[0], C_i, atol=1e-12)
        np.testing.assert_allclose(att.sample(tf)[0], C_f, atol=1e-10)
        np.testing.assert_allclose(att.sample(tf)[1], 0.0, atol=1e-12)
        Cfun = lambda t: att.sample(t)[0]  # noqa: E731
        for t in interior_times(tf, 8, g=g):
            C, w, wd = att.sample(t)
            np.testing.assert_allclose(C.T @ C, np.eye(3), atol=1e-12)
            np.testing.assert_allclose(w, omega_fd(Cfun, t), atol=1e-7)
            np.testing.assert_allclose(wd, fd(lambda x: att.sample(x)[1], t), atol=1e-6)
        # geodesic: the relative rotation stays about one fixed axis, angle = s(t)
        phi = rotvec_log(C_i.T @ C_f)
        for t in np.linspace(0, tf, 7)[1:-1]:
            rel = rotvec_log(C_i.T @ att.sample(t)[0])
            np.testing.assert_allclose(np.cross(rel, phi), 0.0, atol=1e-9)
            np.testing.assert_allclose(np.linalg.norm(rel), att.timing.sample(t)[0], atol=1e-9)
        # equals quaternion SLERP
        qi, qf = pin.Quaternion(C_i), pin.Quaternion(C_f)
        tm = tf / 2
        u = att.timing.sample(tm)[0] / att.angle
        np.testing.assert_allclose(att.sample(tm)[0], qi.slerp(u, qf).toRotationMatrix(), atol=1e-9)
    # vectorized
    Cs, W, Wd = att.sample(np.linspace(0, tf, 5))
    assert Cs.shape == (5, 3, 3) and W.shape == (5, 3) and Wd.shape == (5, 3)


def test_geodesic_identity_motion():
    att = GeodesicAttitude.from_profile(np.eye(3), np.eye(3), 1.0)
    C, w, wd = att.sample(0.5)
    np.testing.assert_allclose(C, np.eye(3))
    np.testing.assert_allclose(w, 0.0)


@pytest.mark.parametrize("conv", ["ZYX", "ZYZ", "XYZ", "ZXZ"])
def test_euler_attitude(conv):
    g = np.random.default_rng(RNG_SEED)
    phi_i = np.array([0.2, 0.6, -0.4])
    phi_f = np.array([1.1, 1.2, 0.5])
    tf = 1.7
    att = EulerAttitude.from_profile(phi_i, phi_f, tf, conv, "cubic")
    np.testing.assert_allclose(att.sample(0.0)[0], phi_i, atol=1e-12)
    np.testing.assert_allclose(att.sample(tf)[0], phi_f, atol=1e-12)
    np.testing.assert_allclose(att.rotation(tf), euler_to_matrix(phi_f, conv), atol=1e-12)
    check_derivatives(att, interior_times(tf, 10, g=g))
    for t in interior_times(tf, 10, g=g):
        np.testing.assert_allclose(att.angular_velocity(t), omega_fd(att.rotation, t), atol=1e-7)
        np.testing.assert_allclose(
            att.angular_acceleration(t), fd(att.angular_velocity, t), atol=1e-6
        )
    ts = np.linspace(0, tf, 4)
    assert att.rotation(ts).shape == (4, 3, 3)
    np.testing.assert_allclose(att.angular_velocity(ts)[1], att.angular_velocity(ts[1]), atol=1e-12)
