"""Convex MPC (wbc/mpc): the QP against an independent solve, the prediction against forward
simulations of the single-rigid-body model, the gait table, bad input, short closed-loop runs."""

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import expm

from wbc.errors import ConfigError, InputError
from wbc.gaits.command import InfeasibleCommandError
from wbc.gaits.scheduler import GaitScheduler
from wbc.gaits.table import GAITS_FILE, gait_schedule, gait_spec, load_gaits
from wbc.model.loader import load_robot
from wbc.mpc import srb
from wbc.mpc.convex_mpc import ConvexMPC, MPCProblem, MPCWeights
from wbc.mpc.feasibility import leg_reach
from wbc.mpc.planner import MPCConfig
from wbc.solvers.backends import QPSettings, make_backend

N, DT = 10, 0.025


def _problem(robot, vx=1.0, wz=0.3, yaw=0.4, roll=0.05, v0=0.2):
    """A trot's problem: diagonal FL+HR for 5 steps, then FR+HL, from v0 to vx, turning at wz."""
    x0 = srb.state_from_robot(robot)
    x0[0], x0[2] = roll, yaw
    x0[9:11] = v0 * np.array([math.cos(yaw), math.sin(yaw)])
    feet = np.array([robot.frame_position(f) for f in robot.profile.feet])
    contact = np.zeros((N, 4), bool)
    contact[:5, [0, 3]] = True
    contact[5:, [1, 2]] = True
    xr = np.tile(x0, (N, 1))
    xr[:, :2] = 0.0
    k = np.arange(1, N + 1) * DT
    xr[:, 2] = yaw + wz * k
    xr[:, 3] += vx * math.cos(yaw) * k
    xr[:, 4] += vx * math.sin(yaw) * k
    xr[:, 8] = wz
    xr[:, 9], xr[:, 10] = vx * math.cos(yaw), vx * math.sin(yaw)
    # levers from the reference CoM at each step's midpoint (as wbc.mpc.planner builds them)
    com = 0.5 * (np.vstack([x0[3:6], xr[:-1, 3:6]]) + xr[:, 3:6])
    levers = feet[None] - com[:, None]
    return MPCProblem(x0, xr, contact, levers, yaw, DT)


def _continuous(body, yaw, levers):
    """A_c, B_c of Di Carlo 2018 eq. 16-17 written out here (not wbc's): Theta-dot = Rz^T w."""
    c, s = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    A = np.zeros((13, 13))
    A[0:3, 6:9] = Rz.T
    A[3:6, 9:12] = np.eye(3)
    A[11, 12] = 1.0
    Iw_inv = np.linalg.inv(Rz @ body.inertia @ Rz.T)
    B = np.zeros((13, 3 * len(levers)))
    for i, r in enumerate(levers):
        B[6:9, 3 * i:3 * i + 3] = Iw_inv @ pin.skew(r)
        B[9:12, 3 * i:3 * i + 3] = np.eye(3) / body.mass
    return A, B


def _zoh(A, B, dt):
    """Zero-order hold by the matrix exponential of [[A, B], [0, 0]] (Van Loan)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def test_discretisation_is_the_exact_zoh(go2):
    body = srb.RigidBody.from_robot(go2)
    levers = np.array([[0.2, 0.15, -0.3], [-0.2, -0.15, -0.3]])
    A, B = _continuous(body, 0.7, levers)
    Ad, Bd = _zoh(A, B, DT)
    d = srb.discretise(0.7, DT)
    # measured 2.2e-16 / 4.4e-17: A_c^3 = 0, the series stops
    np.testing.assert_allclose(d.Ad, Ad, atol=1e-13)
    np.testing.assert_allclose(d.Bpre @ srb.continuous_b(body, 0.7, levers), Bd, atol=1e-13)


def test_body_inertia_is_the_sum_of_the_links(go2):
    """The composite body = the links' inertias moved to the world and summed here (pin.Inertia's
    sum keeps the rotational inertia about the total CoM), base turned to the identity."""
    m = go2.model
    d = m.createData()
    q = go2.standing_configuration()
    q[3:7] = (0, 0, 0, 1)
    pin.forwardKinematics(m, d, q)
    total = pin.Inertia.Zero()
    for j in range(1, m.njoints):
        total += d.oMi[j].act(m.inertias[j])
    body = srb.RigidBody.from_robot(go2)
    assert body.mass == pytest.approx(total.mass, rel=1e-12)
    np.testing.assert_allclose(body.inertia, total.inertia, atol=1e-9)


def test_qp_matches_independent_sparse_solve(go2):
    """The condensed QP's forces = the sparse (states and forces as variables, dynamics as
    equalities, expm discretisation) QP solved by quadprog."""
    qpsolvers = pytest.importorskip("qpsolvers")
    body = srb.RigidBody.from_robot(go2)
    w = MPCWeights()
    mu, fmax = 0.6, 300.0
    mpc = ConvexMPC(body, N, DT, w, mu=mu, f_max=fmax)
    p = _problem(go2)
    sol = mpc.solve(p)
    assert sol.ok and sol.method == "daqp"
    idx = np.argwhere(p.contact)
    nc = len(idx)
    nx, nu = 13 * N, 3 * nc
    qd = np.r_[w.q, 1.0]  # the g entry: fixed by the equalities, any weight gives the same optimum
    P = np.zeros((nx + nu, nx + nu))
    q = np.zeros(nx + nu)
    for k in range(N):
        P[13 * k:13 * k + 13, 13 * k:13 * k + 13] = np.diag(qd)
        q[13 * k:13 * k + 13] = -qd * p.x_ref[k]
    P[nx:, nx:] = w.r * np.eye(nu)
    Aeq = np.zeros((nx, nx + nu))
    beq = np.zeros(nx)
    col = 0
    for k in range(N):
        feet = np.flatnonzero(p.contact[k])
        Ad, Bd = _zoh(*_continuous(body, p.yaw, p.levers[k, feet]), DT)
        Aeq[13 * k:13 * k + 13, 13 * k:13 * k + 13] = np.eye(13)
        if k:
            Aeq[13 * k:13 * k + 13, 13 * (k - 1):13 * k] = -Ad
        else:
            beq[:13] = Ad @ p.x0
        Aeq[13 * k:13 * k + 13, nx + col:nx + col + Bd.shape[1]] = -Bd
        col += Bd.shape[1]
    G = np.zeros((6 * nc, nx + nu))
    h = np.zeros(6 * nc)
    for j in range(nc):
        c = nx + 3 * j
        for r, (a, b) in enumerate(((1, 0), (-1, 0), (0, 1), (0, -1))):
            G[6 * j + r, c:c + 3] = (a, b, -mu)
        G[6 * j + 4, c + 2], h[6 * j + 4] = 1.0, fmax
        G[6 * j + 5, c + 2] = -1.0
    z = qpsolvers.solve_qp(P, q, G, h, Aeq, beq, solver="quadprog")
    # measured: 6e-9 N on forces of ~80 N (the solvers' tolerances)
    np.testing.assert_allclose(sol.U, z[nx:], atol=1e-6 * fmax)
    np.testing.assert_allclose(sol.states[1:].ravel(), z[:nx], atol=1e-8)
    # and the constraints the QP claims: the pyramid, the bounds, no force on a foot in the air
    F = sol.forces
    assert np.all(np.abs(F[..., :2]) <= mu * F[..., 2:3] + 1e-9)
    assert np.all(F[~p.contact] == 0.0) and F[..., 2].max() <= fmax + 1e-9


def _rk4(f, x, dt, n):
    h = dt / n
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_prediction_matches_linear_forward_simulation(go2):
    """The prediction = the continuous linear model integrated by RK4 (200 substeps a step) with the
    MPC's forces held over each step."""
    body = srb.RigidBody.from_robot(go2)
    p = _problem(go2)
    sol = ConvexMPC(body, N, DT).solve(p)
    x = p.x0.copy()
    for k in range(N):
        feet = np.flatnonzero(p.contact[k])
        A, B = _continuous(body, p.yaw, p.levers[k, feet])
        u = sol.forces[k, feet].ravel()
        x = _rk4(lambda s: A @ s + B @ u, x, DT, 200)
        np.testing.assert_allclose(sol.states[k + 1], x, atol=1e-9)  # measured 4e-15


def test_prediction_matches_nonlinear_rigid_body(go2):
    """The prediction against the nonlinear rigid body (full rotation matrix and inertia, Euler-angle
    rates, the gyroscopic term) under the MPC's forces and levers, RK4 at 1.25 ms. (The levers are
    the model's: taken from the reference CoM; with the levers of the simulated CoM the roll after
    0.25 s differs by 0.075 rad, the predicted CoM being 9 mm beside the reference: the cost of the
    convex model, made up by re-solving at the MPC's rate.)"""
    body = srb.RigidBody.from_robot(go2)
    p = _problem(go2, vx=0.5, wz=0.5, roll=0.1, v0=0.5)
    sol = ConvexMPC(body, N, DT).solve(p)
    Ib = body.inertia

    def f(s, u, levers):
        R = pin.rpy.rpyToMatrix(*s[0:3])
        w = s[6:9]
        Iw = R @ Ib @ R.T
        F = u.reshape(-1, 3)
        tau = sum(np.cross(r, F[j]) for j, r in enumerate(levers))
        ds = np.zeros(13)
        ds[0:3] = np.linalg.solve(pin.rpy.computeRpyJacobian(s[0:3], pin.WORLD), w)
        ds[3:6] = s[9:12]
        ds[6:9] = np.linalg.solve(Iw, tau - np.cross(w, Iw @ w))
        ds[9:12] = F.sum(axis=0) / body.mass + (0, 0, -srb.G)
        return ds

    x = p.x0.copy()
    for k in range(N):
        active = np.flatnonzero(p.contact[k])
        u = sol.forces[k, active].ravel()
        x = _rk4(lambda s: f(s, u, p.levers[k, active]), x, DT, 20)
    err = np.abs(sol.states[-1] - x)
    # measured after 0.25 s: 3.4e-3 rad (angles; roll 0.1 rad, the linearisation), 1e-16 m (CoM:
    # the same linear dynamics), 1.6e-2 rad/s
    assert err[0:3].max() < 3e-2 and err[6:9].max() < 0.15
    np.testing.assert_allclose(sol.states[-1, 3:6], x[3:6], atol=1e-9)
    np.testing.assert_allclose(sol.states[-1, 9:12], x[9:12], atol=1e-9)
    # a model error shows: with the lever's sign flipped (r x f -> f x r) the prediction is far off
    x_bad = p.x0.copy()
    for k in range(N):
        active = np.flatnonzero(p.contact[k])
        u = sol.forces[k, active].ravel()
        x_bad = _rk4(lambda s: f(s, u, -p.levers[k, active]), x_bad, DT, 20)
    assert np.abs(sol.states[-1, 6:9] - x_bad[6:9]).max() > 10 * err[6:9].max()


def test_mpc_forces_inside_the_wbc_pyramid(go2):
    """The MPC of a locomotion controller plans inside the whole-body QP's friction pyramid: 4 faces
    inscribed in the cone of go2's mu 0.7 give |f_x|, |f_y| <= 0.7 cos(pi/4) f_z = 0.495 f_z (hand
    derivation: the faces' normals along +-x, +-y at distance mu cos(pi/n) from the axis). An
    acceleration from 0 to 1 m/s in 0.25 s pushes the tangential forces to their bound (measured
    0.445 = 0.9 x 0.495 here; 0.63 on main, whose MPC used 0.9 mu: outside the QP's pyramid)."""
    from wbc.quadruped_control import LocomotionController

    ctl = LocomotionController(go2, planner="mpc")
    p = _problem(go2, vx=1.0, wz=0.0, yaw=0.0, roll=0.0, v0=0.0)
    mpc = ConvexMPC(ctl.mpc.body, N, DT, MPCWeights(), mu=ctl.mpc.mpc.mu)
    sol = mpc.solve(p)
    f = sol.forces[p.contact]
    assert sol.ok and np.all(f[:, 2] > 1.0)
    ratio = np.abs(f[:, :2]).max(axis=1) / f[:, 2]
    assert ratio.max() <= 0.7 * math.cos(math.pi / 4) + 1e-9
    assert ratio.max() > 0.4    # the bound is reached: the check is not vacuous


def test_warm_start_gives_the_same_optimum(go2):
    body = srb.RigidBody.from_robot(go2)
    p = _problem(go2)
    cold = ConvexMPC(body, N, DT).solve(p)
    mpc = ConvexMPC(body, N, DT)
    mpc.solve(p)
    warm = mpc.solve(p, shift=0)  # started at the optimum itself
    np.testing.assert_allclose(warm.U, cold.U, atol=1e-8)
    assert warm.iterations <= cold.iterations


def _arc_by_hand(p0, yaw0, vx, vy, wz, times, h=1e-5):
    """The CoM of a body moving at (vx, vy) in its own heading frame while it turns at wz, from p0 and
    yaw0: dp/dt = R_z(yaw) (vx, vy), dyaw/dt = wz, integrated here by explicit Euler in h-s steps."""
    out, p, yaw, t = [], np.array(p0[:2], dtype=float), float(yaw0), 0.0
    for t_end in times:
        while t < t_end - 1e-12:
            d = min(h, t_end - t)
            c, s = math.cos(yaw), math.sin(yaw)
            p += d * np.array([c * vx - s * vy, s * vx + c * vy])
            yaw += d * wz
            t += d
        out.append(p.copy())
    return np.array(out)


def test_levers_are_about_the_commanded_arc_not_the_led_reference(go2):
    """The MPC's lever arms of the feet standing since step 0 are foot - CoM of the path the prediction
    starts on: the measured CoM (Pinocchio here) carried along the commanded (1.0, 0.3) m/s turning at
    0.5 rad/s from the measured yaw (integrated by hand, :func:`_arc_by_hand`), at each step's midpoint
    (the mean of its two ends, as the planner takes it), whatever the lead of the integrated
    reference (here 0.078 m and 0.1 rad, under the clips). Before the fix the levers were taken about
    the led reference, off by 0.030-0.059 m here (the go2 combined turn, 10 s, pitched -0.055 rad with
    the lead at its 0.1 m clip and overshot vy by 22 %). Measured now: at most 7e-7 m (the Euler
    steps' error) over 28 foot-steps."""
    from wbc.quadruped_control import LocomotionController

    ctl = LocomotionController(go2, gait="trot", planner="mpc")  # go2 updated standing, at rest
    mpc = ctl.mpc
    ctl.command.reset(1.0, 0.3, 0.5)
    ctl.reference.position[:2] += (0.06, -0.05)
    ctl.reference.yaw += 0.1
    seen = []
    solve = mpc.mpc.solve
    mpc.mpc.solve = lambda prob, shift=1: (seen.append(prob), solve(prob, shift))[1]
    st = ctl.scheduler.update(0.0)
    mpc.update(0.0, st.stance, [None] * 4)
    (prob,) = seen
    q = go2.q
    com0 = pin.centerOfMass(go2.model, go2.model.createData(), q)
    yaw0 = pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix())[2]
    n, dt = mpc.config.horizon, mpc.config.dt
    ends = _arc_by_hand(com0, yaw0, 1.0, 0.3, 0.5, np.arange(n + 1) * dt)
    mid = 0.5 * (ends[:-1] + ends[1:])
    data = go2.model.createData()
    pin.framesForwardKinematics(go2.model, data, q)
    checked = 0
    for i, foot in enumerate(go2.profile.feet):
        pf = data.oMf[go2.model.getFrameId(foot)].translation
        for k in range(n):
            if not prob.contact[: k + 1, i].all():
                break
            np.testing.assert_allclose(prob.levers[k, i, :2], pf[:2] - mid[k], atol=5e-6, err_msg=f"{foot} step {k}")
            assert prob.levers[k, i, 2] == pytest.approx(pf[2] - com0[2], abs=1e-9)
            checked += 1
    assert checked >= 20  # all four feet stand at t = 0, FL and HR on to step 11 (measured 28 foot-steps)
    # and the reference the MPC tracks does lead: its first position is 0.078 m from the arc's
    assert np.linalg.norm(prob.x_ref[0, 3:5] - ends[1]) > 0.05


def test_flight_steps_have_no_force_and_follow_gravity(go2):
    body = srb.RigidBody.from_robot(go2)
    p = _problem(go2)
    p.contact[:] = False
    p.contact[:3] = True
    sol = ConvexMPC(body, N, DT).solve(p)
    v = sol.states[3:, 11]
    np.testing.assert_allclose(np.diff(v), -srb.G * DT, atol=1e-12)  # ballistic after step 3
    assert np.all(sol.forces[3:] == 0.0)


# ---------------------------------------------------------------------------- bad input
def test_bad_mpc_input_is_named(go2):
    body = srb.RigidBody.from_robot(go2)
    with pytest.raises(InputError, match="horizon must be an integer >= 1"):
        ConvexMPC(body, 0, DT)
    with pytest.raises(InputError, match="step dt"):
        ConvexMPC(body, 10, 0.0)
    with pytest.raises(ConfigError, match="MPC horizon must be an integer >= 1 step, got 0"):
        MPCConfig(horizon=0)
    with pytest.raises(ConfigError, match=r"\[mpc\] has unknown keys \['horizn'\]"):
        MPCConfig.from_profile({"horizn": 10})
    with pytest.raises(ConfigError, match="state weights must be 12"):
        MPCConfig.from_profile({"state_weights": [1.0] * 11})
    mpc = ConvexMPC(body, N, DT)
    p = _problem(go2)
    p.x0[4] = np.nan
    with pytest.raises(InputError, match="x0 has a NaN"):
        mpc.solve(p)
    p = _problem(go2)
    with pytest.raises(InputError, match="x_ref: expected shape"):
        mpc.solve(MPCProblem(p.x0, p.x_ref[:-1], p.contact, p.levers, p.yaw, DT))


# ---------------------------------------------------------------------------- gaits
def _trace(sched, periods=3, dt=1e-3):
    s = GaitScheduler(sched)
    return np.array([s.update(t).stance.copy() for t in np.arange(0, periods * sched.period, dt)])


def test_gait_table_footfalls():
    g = load_gaits()
    assert {"trot", "flying_trot", "pace", "bound", "pronk", "gallop", "walk", "stand"} <= set(g)
    for name, spec in g.items():
        st = _trace(spec.schedule, periods=10, dt=spec.schedule.period / 1000)
        # 1000 samples a period, 10 periods: measured within 6e-4 of the duty (1 ms sampling put the
        # pace's 0.2 s period 4e-3 off: one sample at each transition is 1/200 of it)
        np.testing.assert_allclose(st.mean(axis=0), spec.schedule.duty, atol=2e-3)
    FL, FR, HL, HR = range(4)
    tr = _trace(g["trot"].schedule)
    assert np.array_equal(tr[:, FL], tr[:, HR]) and np.array_equal(tr[:, FR], tr[:, HL])
    pa = _trace(g["pace"].schedule)
    assert np.array_equal(pa[:, FL], pa[:, HL]) and not np.array_equal(pa[:, FL], pa[:, FR])
    bo = _trace(g["bound"].schedule)
    assert np.array_equal(bo[:, FL], bo[:, FR]) and not np.any(bo[:, FL] & bo[:, HL])
    pr = _trace(g["pronk"].schedule)
    assert all(np.array_equal(pr[:, 0], pr[:, i]) for i in range(4)) and not pr.all(axis=1).all()
    # flight phases: no foot down some of the time in the flying trot, the bound, the pronk
    for name in ("flying_trot", "bound", "pronk"):
        assert (~_trace(g[name].schedule).any(axis=1)).mean() > 0.05, name
    ga = _trace(g["gallop"].schedule)
    td = [int(np.argmax(ga[1:, i] & ~ga[:-1, i])) for i in range(4)]
    assert len(set(td)) == 4  # four distinct footfalls
    assert _trace(g["walk"].schedule).sum(axis=1).min() >= 3


def test_gait_table_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown gait 'canter'; known gaits: .*bound.*trot"):
        gait_spec("canter")
    with pytest.raises(ConfigError, match="duty factor must be in"):
        gait_schedule("trot", duty=1.5)
    bad = tmp_path / "g.toml"
    for text, msg in (('[x]\noffsets = [0, 0, 0]\nduty = 0.5\nperiod = 0.4\n', "offsets must be 4 numbers"),
                      ('[x]\noffsets = [0, 0, 0, 0]\nduty = 0.5\n', "needs 'period'"),
                      ('[x]\noffsets = [0, 0, 0, 0]\nduty = 0.5\nperiod = 0.4\nspeed = 1\n', "unknown keys"),
                      ('[trot]\noffsets = [0, 0.5, 0, 0.5]\nduty = 0.5\nperiod = 0.4\n', "diagonal pairs")):
        bad.write_text(text)
        with pytest.raises(ConfigError, match=msg):
            load_gaits(bad)
    assert GAITS_FILE.is_file()


def test_leg_reach_is_thigh_plus_calf(go2):
    L, h = leg_reach(go2, "FL_foot")
    assert L == pytest.approx(0.213 + 0.213, abs=2e-3)  # go2 URDF: thigh 0.213 m, calf 0.213 m
    assert 0.25 < h < L


def test_profile_mpc_table_reaches_the_config(tmp_path):
    from wbc.profiles import load_profile

    src = (GAITS_FILE.parents[2] / "robots" / "a1.toml").read_text()   # a profile without an [mpc] table
    p = tmp_path / "a1x.toml"
    p.write_text(src + "\n[mpc]\nhorizon = 16\nrate = 100.0\nforce_weight = 1e-5\n")
    cfg = MPCConfig.from_profile(load_profile(p).mpc)
    assert (cfg.horizon, cfg.rate, cfg.weights.r, cfg.dt) == (16, 100.0, 1e-5, 0.025)
    p.write_text(src + "\n[mpc]\nhorizon_steps = 16\n")
    with pytest.raises(ConfigError, match="horizon_steps"):
        load_profile(p)
    p.write_text(src + "\n[mpc]\nhorizon = 0\n")
    with pytest.raises(ConfigError, match="MPC horizon must be an integer >= 1 step, got 0"):
        MPCConfig.from_profile(load_profile(p).mpc)


def test_default_planner_by_gait():
    from wbc.run import gait_options
    from wbc.scenario import load_scenario

    sc = load_scenario("trot")
    assert gait_options(sc, None)["planner"] == "raibert"
    assert gait_options(sc, {"name": "pronk"}) == {"name": "pronk", "period": None, "duty": None, "planner": "mpc"}
    assert gait_options(load_scenario("pronk"), None)["planner"] == "mpc"
    with pytest.raises(ConfigError, match="unknown gait options"):
        gait_options(sc, {"gait": "trot"})


# ---------------------------------------------------------------------------- closed loop
def _sim(robot, planner, gait, cmd, duration, period=None, duty=None, **kw):
    from wbc.run import simulate
    from wbc.scenario import load_scenario

    kw.setdefault("write_files", False)
    return simulate(load_scenario("trot"), robot_name=robot, duration=duration, command=cmd, progress=False,
                    gait={"planner": planner, "name": gait, "period": period, "duty": duty}, **kw)


@pytest.mark.slow
def test_command_beyond_the_gait_is_refused_with_flags():
    with pytest.raises(InfeasibleCommandError, match=r"at most 1\.\d+ m/s.*--period, --duty, --gait"):
        _sim("go2", "mpc", "trot", (3.0, 0.0, 0.0), 0.1)
    with pytest.raises(ConfigError, match="planner must be one of raibert, mpc"):
        _sim("go2", "qp", "trot", (0.0, 0.0, 0.0), 0.1)
    with pytest.raises(ConfigError, match="unknown gait 'canter'"):
        _sim("go2", "mpc", "canter", (0.0, 0.0, 0.0), 0.1)


def test_cli_refuses_in_one_line(capsys, tmp_path):
    from wbc.cli import main

    rc = main(["run", "trot", "--robot", "go2", "--planner", "mpc", "--command", "3,0,0", "--out",
               str(tmp_path / "o"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("wbc: error:") and "--period" in err[0]
    rc = main(["run", "trot", "--robot", "go2", "--gait", "trot", "--duty", "0", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "duty" in err[0]


@pytest.mark.slow
def test_go2_mpc_trot_short():
    s = _sim("go2", "mpc", "trot", (1.0, 0.0, 0.0), 2.0)
    assert not s["fell"] and s["solver_failures"] == 0
    assert s["planner"] == "mpc" and s["gait"] == "trot"
    assert s["mpc"]["solves"] == 100 and s["mpc"]["failures"] == 0 and s["mpc"]["solve_ms_median"] > 0
    # mean after 1 s: the command ramps at 1 m/s^2 (measured 0.894 over [1, 2] s; 0.80 before the lever fix)
    assert s["mean_speed"]["vx"] > 0.6


@pytest.mark.slow
def test_go2_mpc_pronk_flight_phases():
    s = _sim("go2", "mpc", "pronk", (0.3, 0.0, 0.0), 1.5)
    assert not s["fell"] and s["solver_failures"] == 0 and s["gait"] == "pronk"
    # half of each 0.317 s period in the air: the base rises and falls (measured 0.29..0.35 m over 10 s)
    assert s["base_height"]["settled_max"] - s["base_height"]["settled_min"] > 0.03


@pytest.mark.slow
@pytest.mark.parametrize("robot,gait,cmd,period,duty", [
    ("go2", "trot", (1.5, 0.0, 0.0), 0.3, 0.5),
    ("go2", "trot", (0.0, 0.5, 0.0), None, None),
    # the combined turn: measured 1.002 / 0.299 / 0.500 (vy 0.366, +22 %, while the MPC's levers were
    # taken about the led reference; test_levers_are_about_the_commanded_arc_not_the_led_reference)
    ("go2", "trot", (1.0, 0.3, 0.5), 0.4, 0.55),
    ("go2", "flying_trot", (1.5, 0.0, 0.0), None, None),
    ("solo12", "trot", (0.8, 0.0, 0.0), None, None),
    # not run here (the suite's 20 minutes), measured in benchmarks/RESULTS.md: go2 trot 1.0 (vx
    # 1.004; 10 s at 1.0 m/s run by test_mpc_gaits' lateral pushes), go2 flying trot 1.0 (1.007),
    # go2 pronk 0.3 (0.302; its flight phases: test_go2_mpc_pronk_flight_phases), go2 yaw 1.5 rad/s
    # (wz 1.500), a1 pronk 0.5 (0.504; the combined turn above turns at 0.5 rad/s)
])
def test_mpc_runs_10s(robot, gait, cmd, period, duty):
    s = _sim(robot, "mpc", gait, cmd, 10.0, period, duty)
    assert not s["fell"] and s["solver_failures"] == 0
    ms = s["mean_speed"]
    for k, c in zip(("vx", "vy", "wz"), cmd):
        if c:
            assert abs(ms[k] - c) <= 0.1 * abs(c), (k, ms[k], c)


def test_proxsuite_fallback_solves_the_same_qp(go2):
    """When DAQP reports no optimum (here capped at one iteration) the MPC's ProxSuite fall-back,
    through the one back-end layer (wbc.solvers.backends), solves the same condensed QP: its forces
    agree with the DAQP optimum of an uncapped solve (another solver) within 5e-3 N (measured
    5.6e-4 N on forces up to 250 N: DAQP's primal tolerance is 1e-6, ProxSuite's 1e-9)."""
    body = srb.RigidBody.from_robot(go2)
    p = _problem(go2)
    ref = ConvexMPC(body, N, DT).solve(p)
    capped = ConvexMPC(body, N, DT)
    capped._daqp = make_backend("daqp", QPSettings(max_iter=1, eps_abs=1e-6))
    sol = capped.solve(p)
    assert ref.ok and ref.method == "daqp"
    assert sol.ok and sol.method == "proxsuite", sol.method
    assert np.abs(sol.forces - ref.forces).max() < 5e-3, np.abs(sol.forces - ref.forces).max()


# ---------------------------------------------------------------------------- recorded predictions
def test_recorded_predictions_are_what_the_wbc_was_given(tmp_path):
    """The run's recording holds every solve (wbc.mpc.record): its shapes; x_0 of each solve is the
    measured state of that tick (CoM, its velocity and the base rpy by Pinocchio calls made here);
    the contact force reference the whole-body QP had at every tick is the force of the step that
    holds it in the last solve (with the default 25 ms steps solved at 50 Hz: step 0). The files
    of the run (plots with the MPC rows, playback with the overlay) are written."""
    s = _sim("go2", "mpc", "trot", (0.8, 0.0, 0.0), 0.6, record=True, write_files=True, out_dir=tmp_path)
    log = s["log"]
    T, ts, F, X = log["t"], log["mpc_t"], log["mpc_forces"], log["mpc_states"]
    n, S = len(T), len(ts)
    assert S == s["mpc"]["solves"] == 30 and log["mpc_ok"].all()
    assert F.shape == (S, 12, 4, 3) and X.shape == (S, 13, 13)
    assert log["f_ref"].shape == log["f_wbc"].shape == log["forces"].shape == (n, 4, 3)
    model = load_robot("go2").model
    data = model.createData()
    k_solve = np.searchsorted(T, ts - 1e-9)
    assert np.allclose(T[k_solve], ts, atol=1e-12, rtol=0)
    for s_, k in enumerate(k_solve):
        q, v = log["q"][k], log["v"][k]
        com = pin.centerOfMass(model, data, q, v)
        rpy = pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix())
        # measured max 4e-16 m, 1e-15 m/s
        assert np.max(np.abs(X[s_, 0, 3:6] - com)) < 1e-12
        assert np.max(np.abs(X[s_, 0, 9:12] - data.vcom[0])) < 1e-12
        assert np.max(np.abs(X[s_, 0, 0:3] - rpy)) < 1e-12
    held = np.searchsorted(ts, T + 1e-12, side="right") - 1
    step = np.floor((T - ts[held]) / 0.025 + 1e-9).astype(int)
    assert step.max() == 0
    np.testing.assert_array_equal(log["f_ref"], F[held, step])
    assert (tmp_path / "plots.png").stat().st_size > 0
    # the playback's scene: 8 force arrows and the 13 points of the predicted path, each animated
    paths, animated = _playback_nodes(tmp_path / "playback.html")
    ov = {p for p in paths if "/overlay/" in p}
    assert len(ov) == 8 + 13 and "/meshcat/overlay/mpc_force/FL_foot" in ov and "/meshcat/overlay/mpc_path/12" in ov
    assert ov <= animated


def _playback_nodes(path):
    """The set_object paths and the animated paths of a playback.html (its commands decoded here)."""
    import base64
    import re

    import umsgpack

    m = re.search(r"var cmds = \[\n(.*?)\n  \];", path.read_text(), re.S)
    cmds = [umsgpack.unpackb(base64.b64decode(x.strip().strip('"'))) for x in m.group(1).split(",\n")]
    objs = {c["path"] for c in cmds if c["type"] == "set_object"}
    anim = next(c for c in cmds if c["type"] == "set_animation")
    return objs, {a["path"] for a in anim["animations"]}


def test_force_arrow_spans_origin_to_tip():
    """The playback's force arrow (a unit cylinder along its y axis, centred): its end points
    (0, -1/2, 0) and (0, 1/2, 0) land on the origin and on origin + vector, its radius stays (hand
    derivation of T = [R diag(1, |v|, 1), o + v / 2])."""
    from wbc.viewer.overlays import arrow_transform

    o = np.array([0.3, -0.2, 0.05])
    for vec in (np.array([0.0, 0.0, 0.25]), np.array([0.1, -0.05, 0.2]), np.array([0.0, 0.0, -0.1])):
        T = arrow_transform(o, vec)
        lo = T @ np.array([0.0, -0.5, 0.0, 1.0])
        hi = T @ np.array([0.0, 0.5, 0.0, 1.0])
        np.testing.assert_allclose(lo[:3], o, atol=1e-12)
        np.testing.assert_allclose(hi[:3], o + vec, atol=1e-12)
        side = T[:3, :3] @ np.array([1.0, 0.0, 0.0])   # a radial direction keeps its length
        assert abs(np.linalg.norm(side) - 1.0) < 1e-12 and abs(side @ vec) < 1e-12
    assert np.all(np.abs(arrow_transform(o, np.zeros(3))[:3, :3]) < 1e-8)   # no force: hidden


def test_overlay_bad_shapes_are_named():
    from wbc.viewer.overlays import ArrowSeries, Overlay, PointSeries

    model = load_robot("go2").model
    with pytest.raises(InputError, match="overlay arrow 'f'.*shape"):
        Overlay([ArrowSeries("f", "FL_foot", np.zeros((5, 3)))]).check(4, model)
    with pytest.raises(InputError, match="unknown frame 'paw'"):
        Overlay([ArrowSeries("f", "paw", np.zeros((4, 3)))]).check(4, model)
    with pytest.raises(InputError, match="overlay points 'p'"):
        Overlay(points=[PointSeries("p", np.zeros((4, 3)))]).check(4, model)
