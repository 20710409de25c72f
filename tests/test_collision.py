"""Collision avoidance rows (wbc.tasks.collision): distance Jacobian and drift against finite
differences, the damper in closed loop (IDK, inverse dynamics, MuJoCo), priorities, bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import InputError, ModelError
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import CollisionAvoidance, FramePositionTask, PostureTask, Shape


@pytest.fixture(scope="module")
def ur5():
    return wbc.load_robot("ur5")


def _ur5_balls():
    """Primitive shapes around the UR5 wrist and tool (what a user attaches for a tool)."""
    return [Shape.sphere("tool_ball", 0.05, frame="tool0"), Shape.sphere("w3_ball", 0.06, frame="wrist_3_link"),
            Shape.sphere("w2_ball", 0.06, frame="wrist_2_link"), Shape.sphere("w1_ball", 0.06, frame="wrist_1_link")]


def _distances(ca, robot, q):
    robot.update(q, np.zeros(robot.nv))
    ca.velocity_bounds(robot, 0.01)
    return ca.distances.copy()


def test_distance_rate_and_drift_match_finite_differences(ur5):
    """J_d v = d-dot on every primitive; J_d a + a_d = d-ddot where the normal is the plane's (the
    dropped normal-rate term is zero there)."""
    obs = [Shape.sphere("ball", 0.1, (0.45, 0.25, 0.35)), Shape.box("box", (0.1, 0.1, 0.1), (0.3, -0.4, 0.3)),
           Shape.capsule("cap", 0.05, 0.2, (-0.3, 0.3, 0.3)), Shape.plane("floor", (0, 0, 1), (0, 0, 0.02))]
    ca = CollisionAvoidance(ur5, obstacles=obs, d_safe=0.0, d_influence=2.0)
    assert len(ca.pairs) == 7 * 4  # 7 moving link geometries x 4 obstacles (base_link is on the universe)
    rng = np.random.default_rng(0)
    q, v, a = ur5.q0.copy(), rng.standard_normal(ur5.nv), rng.standard_normal(ur5.nv)
    d0 = _distances(ca, ur5, q)
    assert np.all(np.isfinite(d0))
    ur5.update(q, v)
    C, lo, hi = ca.velocity_bounds(ur5, 0.01)
    h = 1e-6
    fd = (_distances(ca, ur5, pin.integrate(ur5.model, q, v * h)) - _distances(ca, ur5, pin.integrate(ur5.model, q, -v * h))) / (2 * h)
    np.testing.assert_allclose(C @ v, fd, atol=1e-6)
    assert np.all(np.isinf(hi))

    def dist(t):
        qt = pin.integrate(ur5.model, q, v * t + 0.5 * a * t * t)
        return _distances(ca, ur5, qt)

    h = 1e-4
    dd = (dist(h) - 2 * dist(0.0) + dist(-h)) / h**2
    ur5.update(q, v)
    C, lo, _ = ca.acceleration_bounds(ur5, 1e-3)
    drift = -(lo + ca.kd * (C @ v) + ca.kp * (ca.distances - ca.d_safe))
    pred = C @ a + drift
    plane = np.array([n.endswith("|floor") for n in ca.pair_names()])
    np.testing.assert_allclose(pred[plane], dd[plane], atol=1e-3)


@pytest.mark.slow
def test_panda_hand_through_its_base_stops_at_the_margin():
    """Self-collision from the SRDF on the top level, reach into the base below: the hand stops at
    d_safe. Flat faces sliding on flat faces (finger boxes on the base's hull) lose at most one
    step's second-order term, well under 1 mm at dt = 10 ms."""
    from example_robot_data.robots_loader import ROBOTS

    r = wbc.load_robot("panda")
    srdf = ROBOTS["panda"]().srdf_path
    ca = CollisionAvoidance(r, self_collision=True, srdf=srdf, d_safe=0.02, d_influence=0.1, xi=0.3)
    names = ca.pair_names()
    assert "panda_link0_0|panda_hand_0" in names
    assert "panda_link0_0|panda_link1_0" not in names  # adjacent
    assert "panda_link0_0|panda_link2_0" not in names  # SRDF: never in collision
    assert "panda_link5_0|panda_link7_0" not in names  # SRDF: default
    r.update(r.q0, np.zeros(r.nv))
    target = r.frame_position("panda_link0") + np.array([0.0, 0.0, 0.05])
    reach = FramePositionTask("panda_hand", r, gain=3.0, target=target)
    ik = IKSolver(r, Stack([[ca], [reach], [PostureTask(r, gain=0.5)]]))
    q, dt, dmin, degraded = r.q0.copy(), 0.01, np.inf, 0
    for _ in range(300):
        r.update(q, np.zeros(r.nv))
        res = ik.solve(dt)
        # "degraded" is accepted on the lowest level only, and only because it is true: at the
        # contact vertex (tick 72 of 300, 4 collision rows and 4 joint-limit rows active) both DAQP
        # and ProxSuite fail the posture level's QP (measured with backend="daqp" and "proxsuite":
        # the same tick, the same message), and the answer then keeps the levels above. What that
        # answer must still do is checked independently of the solver's report: the next state is
        # inside the model's joint ranges, and its coal distance (dmin, read at the next tick) keeps
        # d_safe.
        assert res.status == "solved" or (res.status == "degraded" and "'level2'" in res.message), res.message
        degraded += res.status == "degraded"
        dmin = min(dmin, ca.min_distance)
        q = r.integrate(q, res.qdot * dt)
        if res.status == "degraded":
            assert np.all(q >= r.q_lower - 1e-9) and np.all(q <= r.q_upper + 1e-9)
    r.update(q, np.zeros(r.nv))
    ca.velocity_bounds(r, dt)
    assert degraded <= 3  # measured 1
    assert dmin >= ca.d_safe - 1e-3
    assert abs(ca.min_distance - ca.d_safe) < 1e-3  # it stopped at the margin, not before it
    assert np.linalg.norm(r.frame_position("panda_hand") - target) > 0.1  # and did not get through


def _sweep_targets(p0, n, dt):
    for k in range(n):
        yield p0 + np.array([0.0, 0.5 * min(k * dt / 2.0, 1.0), 0.0])


@pytest.mark.slow
def test_ur5_sweeping_past_a_sphere_keeps_d_safe_idk(ur5):
    """IDK: the tool's target sweeps 0.5 m through a sphere; every step keeps d >= d_safe (coal on the
    links' convex hulls and the wrist balls), and the tool ball's distance computed by hand agrees."""
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    p0 = ur5.frame_position("tool0").copy()
    c, R = p0 + np.array([0.0, 0.25, 0.0]), 0.08
    ca = CollisionAvoidance(ur5, obstacles=[Shape.sphere("ball", R, c)], attached=_ur5_balls(),
                            d_safe=0.03, d_influence=0.12, xi=0.3)
    reach = FramePositionTask("tool0", ur5, gain=5.0)
    ik = IKSolver(ur5, Stack([[ca], [reach], [PostureTask(ur5, gain=1.0)]]))
    q, dt, dmin, active = ur5.q0.copy(), 0.01, np.inf, 0
    tool = ca.pair_names().index("tool_ball|ball")
    for target in _sweep_targets(p0, 300, dt):
        reach.set_target(target)
        ur5.update(q, np.zeros(ur5.nv))
        res = ik.solve(dt)
        assert res.status == "solved"
        dmin = min(dmin, ca.min_distance)
        active = max(active, ca.active)
        if np.isfinite(ca.distances[tool]):  # independent: two spheres
            assert ca.distances[tool] == pytest.approx(np.linalg.norm(ur5.frame_position("tool0") - c) - R - 0.05, abs=1e-9)
        q = ur5.integrate(q, res.qdot * dt)
    assert active >= 2
    assert dmin >= ca.d_safe - 1e-6
    assert dmin < ca.d_safe + 2e-3  # the sweep did press the arm against the margin


@pytest.mark.slow
def test_reach_error_is_the_lowest_the_distance_allows(ur5):
    """Rows on the top level, reach below: the converged tool position is the closest point of the
    sphere's safety shell |p - c| = R + r + d_s to the target inside the sphere."""
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    p0 = ur5.frame_position("tool0").copy()
    c, R, r_tool, d_s = p0 + np.array([0.05, 0.2, 0.05]), 0.06, 0.05, 0.03
    target = c + np.array([0.0, -0.03, 0.02])  # inside the sphere
    ca = CollisionAvoidance(ur5, obstacles=[Shape.sphere("ball", R, c)],
                            attached=[Shape.sphere("tool_ball", r_tool, frame="tool0")],
                            pairs=[("tool_ball", "ball")], d_safe=d_s, d_influence=0.12, xi=0.3)
    reach = FramePositionTask("tool0", ur5, gain=5.0, target=target)
    ik = IKSolver(ur5, Stack([[ca], [reach]]))
    q, dt = ur5.q0.copy(), 0.01
    for _ in range(600):
        ur5.update(q, np.zeros(ur5.nv))
        q = ur5.integrate(q, ik.solve(dt).qdot * dt)
    ur5.update(q, np.zeros(ur5.nv))
    shell = R + r_tool + d_s
    optimum = c + shell * (target - c) / np.linalg.norm(target - c)  # closest shell point
    best = shell - np.linalg.norm(target - c)
    p = ur5.frame_position("tool0")
    assert np.linalg.norm(p - target) == pytest.approx(best, abs=2e-4)
    np.testing.assert_allclose(p, optimum, atol=5e-4)


def _id_sweep(robot, ca, reach, n, dt, step):
    """Inverse dynamics on the ur5 with the rows on top; ``step(tau)`` advances the plant and
    returns the new (q, v). Yields the smallest distance of every state visited (coal, read by the
    rows at that step)."""
    idyn = InverseDynamics(robot, Stack([[ca], [reach], [PostureTask(robot, kp=10.0)]]), [], dt=dt)
    robot.update(robot.q0, np.zeros(robot.nv))
    p0 = robot.frame_position("tool0").copy()
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    for target in _sweep_targets(p0, n, dt):
        reach.set_target(target)
        robot.update(q, v)
        res = idyn.solve()
        assert res.status == "solved"
        yield ca.min_distance
        q, v = step(q, v, res.tau)


@pytest.mark.slow
def test_ur5_sweep_inverse_dynamics_keeps_d_safe(ur5):
    """Acceleration level: the second-order damper, Pinocchio forward dynamics as the plant (1 kHz)."""
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    c = ur5.frame_position("tool0") + np.array([0.0, 0.25, 0.0])
    ca = CollisionAvoidance(ur5, obstacles=[Shape.sphere("ball", 0.08, c)], attached=_ur5_balls(),
                            d_safe=0.03, d_influence=0.12, xi=0.3)
    reach = FramePositionTask("tool0", ur5, kp=100.0)
    dt = 1e-3
    data = ur5.model.createData()

    def step(q, v, tau):
        a = pin.aba(ur5.model, data, q, v, tau)
        v = v + a * dt
        return pin.integrate(ur5.model, q, v * dt), v

    dmin = min(_id_sweep(ur5, ca, reach, 2000, dt, step))
    assert dmin >= ca.d_safe - 1e-4
    assert dmin < ca.d_safe + 5e-3


@pytest.mark.slow
def test_ur5_sweep_mujoco_keeps_d_safe(ur5):
    """The same sweep in the MuJoCo plant against a box; the distance is MuJoCo's own
    (mj_geomDistance between the plant's tool sphere and box), not coal's."""
    import mujoco

    from wbc.plants.mujoco_plant import MujocoPlant

    ur5.update(ur5.q0, np.zeros(ur5.nv))
    c = ur5.frame_position("tool0") + np.array([0.0, 0.25, 0.0])
    half = np.array([0.06, 0.06, 0.06])
    plant = MujocoPlant(ur5, obstacles=[{"name": "block", "size": half, "pos": c}], ee_spheres={"tool0": 0.05})
    ca = CollisionAvoidance(ur5, obstacles=[Shape.box("block", half, c)], attached=_ur5_balls(),
                            d_safe=0.03, d_influence=0.12, xi=0.3)
    reach = FramePositionTask("tool0", ur5, kp=100.0)
    plant.reset(ur5.q0, np.zeros(ur5.nv))
    g_tool, g_box = plant.model.geom("ee_tool0").id, plant.model.geom("block").id
    fromto = np.zeros(6)

    def step(q, v, tau):
        plant.step(tau)
        return plant.state()

    dmin, dcoal = np.inf, np.inf
    for d in _id_sweep(ur5, ca, reach, 2000, plant.dt, step):
        dmin = min(dmin, mujoco.mj_geomDistance(plant.model, plant.data, g_tool, g_box, 1.0, fromto))
        dcoal = min(dcoal, d)
    assert dcoal >= ca.d_safe - 1e-4  # every pair (links' hulls, wrist balls)
    assert dmin >= ca.d_safe - 1e-4  # the tool sphere, measured by MuJoCo
    assert dmin < ca.d_safe + 0.01


def test_rows_vanish_beyond_the_influence_distance(ur5):
    ca = CollisionAvoidance(ur5, obstacles=[Shape.sphere("far", 0.1, (3.0, 3.0, 3.0))])
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    C, lo, hi = ca.velocity_bounds(ur5, 0.01)
    assert C.shape == (0, ur5.nv) and lo.shape == hi.shape == (0,)
    C, lo, hi = ca.acceleration_bounds(ur5, 0.001)
    assert C.shape == (0, ur5.nv)
    assert np.all(np.isinf(ca.distances))  # every pair skipped by the bounding spheres


def test_inside_the_margin_pushes_apart(ur5):
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    p = ur5.frame_position("tool0")
    ca = CollisionAvoidance(ur5, obstacles=[Shape.sphere("ball", 0.05, p + [0.0, 0.0, 0.11])],
                            attached=[Shape.sphere("tb", 0.05, frame="tool0")], pairs=[("tb", "ball")],
                            d_safe=0.03, d_influence=0.1, xi=0.2)
    C, lo, _ = ca.velocity_bounds(ur5, 0.01)
    assert ca.distances[0] == pytest.approx(0.01)
    assert lo[0] == pytest.approx(min(0.02 / 0.01, 0.2))


def test_bad_input_names_the_problem(ur5):
    with pytest.raises(ModelError, match="tool_bal"):
        CollisionAvoidance(ur5, attached=[Shape.sphere("tool_ball", 0.05, frame="tool0")],
                           obstacles=[Shape.sphere("b", 0.1, (1, 0, 0))], pairs=[("tool_bal", "b")])
    with pytest.raises(ModelError, match="no collision geometry 'nope'"):
        CollisionAvoidance(ur5, obstacles=[Shape.sphere("b", 0.1, (1, 0, 0))], links=["nope"])
    with pytest.raises(ModelError, match="SRDF file not found"):
        CollisionAvoidance(ur5, self_collision=True, srdf="/no/such.srdf")
    with pytest.raises(wbc.UnknownFrameError):
        CollisionAvoidance(ur5, attached=[Shape.sphere("x", 0.05, frame="tool00")])
    with pytest.raises(InputError, match="d_influence"):
        CollisionAvoidance(ur5, d_safe=0.1, d_influence=0.05)
    with pytest.raises(InputError, match="kp must be positive"):  # (a bare math domain error before)
        CollisionAvoidance(ur5, obstacles=[Shape.sphere("b", 0.1, (1, 0, 0))], kp=-1.0)
    with pytest.raises(InputError, match="size"):
        Shape.sphere("s", -0.1)
    with pytest.raises(InputError, match="kind"):
        Shape("s", "cone", (0.1,))
    with pytest.raises(InputError, match="normal"):
        Shape.plane("p", (0, 0, 0))
    with pytest.raises(InputError, match="used twice"):
        CollisionAvoidance(ur5, obstacles=[Shape.sphere("b", 0.1, (1, 0, 0)), Shape.sphere("b", 0.1, (2, 0, 0))])
    with pytest.raises(InputError, match="attached="):
        CollisionAvoidance(ur5, obstacles=[Shape.sphere("b", 0.1, frame="tool0")])


def test_moving_an_obstacle(ur5):
    ca = CollisionAvoidance(ur5, obstacles=[Shape.sphere("ball", 0.05, (3.0, 0.0, 0.0))],
                            attached=[Shape.sphere("tb", 0.05, frame="tool0")], pairs=[("tb", "ball")])
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    p = ur5.frame_position("tool0").copy()
    ca.move_obstacle("ball", p + [0.15, 0.0, 0.0])
    ca.velocity_bounds(ur5, 0.01)
    assert ca.distances[0] == pytest.approx(0.05)
    with pytest.raises(ModelError, match="no obstacle"):
        ca.move_obstacle("bal", p)


def test_floating_base_rows_match_finite_differences():
    """solo12 (free-flyer base, velocity in the base frame): self pairs and a floor plane."""
    solo = wbc.load_robot("solo12")
    ca = CollisionAvoidance(solo, self_collision=True, obstacles=[Shape.plane("floor", (0, 0, 1), (0, 0, -0.3))],
                            d_safe=0.0, d_influence=5.0)
    rng = np.random.default_rng(3)
    q = solo.random_configuration(rng, 0.5)  # not the symmetric stance: unique witness points
    q[:3] = (0.0, 0.0, 0.3)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.2, -0.1, 0.4)).coeffs()
    v = rng.standard_normal(solo.nv)
    solo.update(q, v)
    C, _, _ = ca.velocity_bounds(solo, 0.01)
    act = np.isfinite(ca.distances)
    assert act.sum() == C.shape[0] > 10
    assert np.any(np.abs(C[:, :6]) > 1e-3)  # the base moves every pair relative to the floor
    h = 1e-5
    fd = (_distances(ca, solo, pin.integrate(solo.model, q, v * h))
          - _distances(ca, solo, pin.integrate(solo.model, q, -v * h))) / (2 * h)
    apart = ca.distances[act] > 1e-4  # separated pairs (an overlapping hull pair uses EPA's normal)
    assert apart.sum() > 100
    np.testing.assert_allclose((C @ v)[apart], fd[act][apart], atol=1e-6)


def test_rows_below_the_reach_task_yield_to_it(ur5):
    """The same rows one level below the reach task: the reach wins (the target inside the sphere is
    reached) and the rows only act in what the reach leaves free."""
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    p0 = ur5.frame_position("tool0").copy()
    c = p0 + np.array([0.05, 0.2, 0.05])
    target = c + np.array([0.0, -0.03, 0.02])
    ca = CollisionAvoidance(ur5, obstacles=[Shape.sphere("ball", 0.06, c)],
                            attached=[Shape.sphere("tool_ball", 0.05, frame="tool0")],
                            pairs=[("tool_ball", "ball")], d_safe=0.03, d_influence=0.12, xi=0.3)
    reach = FramePositionTask("tool0", ur5, gain=5.0, target=target)
    ik = IKSolver(ur5, Stack([[reach], [ca]]))
    q, dt = ur5.q0.copy(), 0.01
    for _ in range(400):
        ur5.update(q, np.zeros(ur5.nv))
        q = ur5.integrate(q, ik.solve(dt).qdot * dt)
    ur5.update(q, np.zeros(ur5.nv))
    ca.velocity_bounds(ur5, dt)
    assert np.linalg.norm(ur5.frame_position("tool0") - target) < 1e-4
    assert ca.distances[0] < 0.0  # the tool ball is inside the obstacle: the lower level yielded


def _mesh_distance_probe(robot, obstacle: Shape):
    """An independent measure: coal's distance from the robot's own collision meshes (as loaded, not
    the convex hulls the rows use) to ``obstacle``, at a configuration q."""
    import coal

    gm = robot.collision_model.copy()
    gm.removeAllCollisionPairs()
    oid = gm.addGeometryObject(pin.GeometryObject(obstacle.name, 0, 0, obstacle.placement(), obstacle.geometry()))
    for g in range(oid):
        if gm.geometryObjects[g].parentJoint != 0:
            gm.addCollisionPair(pin.CollisionPair(g, oid))
    gd, data = pin.GeometryData(gm), robot.model.createData()
    assert isinstance(obstacle.geometry(), coal.CollisionGeometry)

    def distance(q):
        pin.updateGeometryPlacements(robot.model, data, gm, gd, q)
        pin.computeDistances(gm, gd)
        return min(r.min_distance for r in gd.distanceResults)

    return distance


def _id_mujoco_sweep(robot, frame, offset, sweep, n, **id_kw):
    """Inverse dynamics with collision rows on top, a reach below, in the MuJoCo plant (1 kHz): the
    frame's target sweeps ``sweep`` (m, along y) in 1 s past a 5 cm sphere at ``offset`` from the
    frame's start. Returns the smallest mesh distance over the states MuJoCo visited and the
    statuses."""
    from wbc.plants.mujoco_plant import MujocoPlant

    robot.update(robot.q0, np.zeros(robot.nv))
    p0 = robot.frame_position(frame).copy()
    ball = Shape.sphere("ball", 0.05, p0 + np.asarray(offset))
    ca = CollisionAvoidance(robot, obstacles=[ball], d_safe=0.03, d_influence=0.12, xi=0.3)
    reach = FramePositionTask(frame, robot, kp=100.0)
    idyn = InverseDynamics(robot, Stack([[ca], [reach], [PostureTask(robot, kp=10.0)]]), [], dt=1e-3, **id_kw)
    plant = MujocoPlant(robot, obstacles=[ball])  # one scene for both (the plant's sphere: MuJoCo geom "ball")
    plant.reset(robot.q0)
    distance = _mesh_distance_probe(robot, ball)
    q, v = plant.state()
    dmin, statuses = np.inf, set()
    for k in range(n):
        reach.set_target(p0 + np.array([0.0, sweep * min(k / 1000, 1.0), 0.0]))
        robot.update(q, v)
        res = idyn.solve()
        statuses.add(res.status)
        plant.step(res.tau)
        q, v = plant.state()
        dmin = min(dmin, distance(q))
    return dmin, statuses


@pytest.mark.slow
@pytest.mark.parametrize("name, frame", [
    ("panda", "panda_hand"),
    ("ur5", "tool0"),
])
def test_inverse_dynamics_in_mujoco_keeps_the_robot_out_of_a_sphere(name, frame):
    """issue 19 item 4: by default (joint limits on for a fixed-base arm with finite ranges, torque
    limits filled without contacts) the robot's own collision meshes stay >= d_safe - 2 mm from a
    5 cm sphere in the hand's path, in MuJoCo (1.5 s; the target sweeps 0.4 m in 1 s through a
    sphere 0.2 m away). Measured: panda 41.03 mm, ur5 29.25 mm. With joint_limits=False (main's
    default) the panda's QP met the rows by driving the fingers past their 4 cm range, MuJoCo
    stopped them there, and the hand ended 17.8 mm inside the sphere while every tick said "solved".
    Not met yet: with the sphere 0.15 m away (the hand starts inside the rows' influence distance)
    the panda reaches -2.8 mm and the ur5 26.9 mm (the rows act on accelerations; braking under the
    torque limits needs a viability term the rows do not have)."""
    robot = wbc.load_robot(name)
    dmin, statuses = _id_mujoco_sweep(robot, frame, (0.0, 0.2, 0.0), 0.4, 1500)
    assert dmin >= 0.03 - 2e-3, f"{name}: min distance {dmin * 1e3:.2f} mm"
    assert dmin < 0.03 + 0.015  # the sweep pressed the robot against the margin (panda: 11 mm above it)


@pytest.mark.slow
def test_ur5_rows_hold_in_mujoco_when_the_plant_applies_the_torques():
    """The ur5 scene above with torque limits lifted in the model and the plant (the plant applies what
    the QP asks): the rows and the joint-limit default keep 29.39 mm >= d_safe - 2 mm."""
    robot = wbc.load_robot("ur5")
    robot.tau_limit[:] = 1e6
    dmin, _ = _id_mujoco_sweep(robot, "tool0", (0.0, 0.3, 0.0), 0.5, 1500)
    assert dmin >= 0.03 - 2e-3, f"min distance {dmin * 1e3:.2f} mm"
