"""Inverse differential kinematics (wbc/formulations/idk.py) and wbc/ik.py: joint limits over long
runs, singular configurations, iterative IK convergence (docs/theory.md §3.4), quadruped base motion with
feet fixed, bad references, trajectory tracking (docs/theory.md §3.5), nullspace objectives and ellipsoids (docs/theory.md §3.3, §2.7)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import InputError
from wbc.formulations.idk import IKSolver
from wbc.ik import (
    TrajectoryTracker, force_ellipsoid, iterative_ik, joint_limit_distance, joint_limit_distance_gradient,
    manipulability, manipulability_gradient, manipulability_measure, nullspace_gradient_step,
    obstacle_distance, obstacle_distance_gradient, velocity_ellipsoid,
)
from wbc.solvers.closed_form import pinv
from wbc.stack import Stack
from wbc.tasks import FramePoseTask, FramePositionTask, PostureTask


@pytest.fixture(scope="module")
def robots():
    return {n: wbc.load_robot(n) for n in ("ur5", "panda", "solo12")}


def _fk(robot, q, frame):
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    return d.oMf[robot.frame_id(frame)].copy()


# ------------------------------------------------------------------------------ joint limits
@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_joint_limits_never_crossed_over_2s(name):
    robot = wbc.load_robot(name)  # own instance: the test narrows its limits
    ee = robot.profile.end_effector
    q = robot.q0.copy()
    # narrow the limits around q0 so the target below lies beyond them
    robot.q_lower = np.maximum(robot.q_lower, q - 0.4)
    robot.q_upper = np.minimum(robot.q_upper, q + 0.4)
    q_target = q.copy()
    q_target[:6] += np.array([0.9, -0.8, 0.9, 0.7, -0.9, 0.8])
    target = _fk(robot, q_target, ee)
    task = FramePoseTask(ee, robot, gain=20.0, target=target)
    s = IKSolver(robot, Stack([[task], [PostureTask(robot, gain=0.1)]]), damping=1e-3)
    dt, steps = 1e-3, 2000
    lo, hi = robot.q_lower, robot.q_upper
    worst = np.inf
    at_limit = np.zeros(robot.na, bool)
    for _ in range(steps):
        robot.update(q, np.zeros(robot.nv))
        res = s.solve(dt)
        assert res.ok, res.culprit()
        q = q + dt * res.qdot
        worst = min(worst, float(np.min(q - lo)), float(np.min(hi - q)))
        assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
        at_limit |= (q - lo < 1e-2) | (hi - q < 1e-2)
    print(f"{name}: closest approach to a joint limit over 2 s: {worst:.3e} rad; "
          f"joints at a limit: {np.flatnonzero(at_limit).tolist()}")
    assert at_limit.any(), "the target should drive some joint to its limit"


# ------------------------------------------------------------------------------ singularities
@pytest.mark.parametrize("config", ["elbow_straight", "wrist_aligned", "both", "near"])
def test_singular_configurations_stay_bounded(robots, config):
    robot = robots["ur5"]
    q = robot.q0.copy()
    if config in ("elbow_straight", "both"):
        q[2] = 0.0
    if config in ("wrist_aligned", "both"):
        q[4] = 0.0
    if config == "near":
        q[2], q[4] = 1e-7, -1e-7
    robot.update(q, np.zeros(robot.nv))
    J = robot.frame_jacobian("tool0")
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1e-6  # genuinely (near) singular
    T = robot.frame_placement("tool0")
    for damping in (1e-3, 1e-2):
        for limits in (False, True):
            # push outward along the stretched arm and rotate about the aligned axes
            task = FramePoseTask("tool0", robot, gain=1.0)
            direction = T.translation / np.linalg.norm(T.translation)
            task.set_target(pin.SE3(T.rotation, T.translation + 0.5 * direction),
                            velocity=np.concatenate([0.3 * direction, [0.2, -0.1, 0.3]]))
            s = IKSolver(robot, Stack([[task]]), damping=damping, limits=limits)
            res = s.solve(1e-2)
            _, b = task.velocity_rows(robot, 1e-2)
            assert res.ok and np.all(np.isfinite(res.qdot))
            # damped least squares: ||J^T (J J^T + l^2)^-1|| <= 1 / (2 l)
            bound = np.linalg.norm(b) / (2 * damping) * (1 + 1e-6)
            assert np.linalg.norm(res.qdot) <= bound, (config, damping, limits, np.linalg.norm(res.qdot), bound)
            if limits:
                assert np.all(np.abs(res.qdot) <= robot.v_limit + 1e-8)


# ------------------------------------------------------------------------------ iterative IK
@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_iterative_ik_converges_for_random_targets(robots, name):
    robot = robots[name]
    ee = robot.profile.end_effector
    rng = np.random.default_rng(123 if name == "ur5" else 321)
    converged, restarts, iters = 0, 0, []
    for _ in range(100):
        q_true = robot.random_configuration(rng)
        target = _fk(robot, q_true, ee)
        q_start = robot.q0
        for attempt in range(6):
            q, ok, it, err = iterative_ik(robot, ee, target, q_start, tol=1e-4, max_iter=100, damping=1e-3)
            iters.append(it)
            if ok:
                break
            restarts += 1
            q_start = robot.random_configuration(rng)
        if ok:
            converged += 1
            T = _fk(robot, q, ee)
            assert np.linalg.norm(T.translation - target.translation) <= 1e-4
            assert np.linalg.norm(pin.log3(target.rotation @ T.rotation.T)) <= 1e-4
            assert np.all(q >= robot.q_lower) and np.all(q <= robot.q_upper)
    print(f"{name}: iterative IK converged for {converged}/100 targets (tol 1e-4), {restarts} restarts, "
          f"mean {np.mean(iters):.1f} iterations per attempt")
    assert converged >= 95


def test_iterative_ik_options(robots):
    robot = robots["ur5"]
    q_true = robot.q0 + 0.3
    target = _fk(robot, q_true, "tool0")
    q, ok, it, err = iterative_ik(robot, "tool0", target, robot.q0, tol=1e-10)
    assert ok and err <= 1e-10 and it < 50
    # position only: the origin converges, the orientation is free
    target2 = pin.SE3(pin.exp3(np.array([1.0, 0.5, 0.0])) @ target.rotation, target.translation)
    q, ok, _, err = iterative_ik(robot, "tool0", target2, robot.q0, tol=1e-9, position_only=True)
    assert ok and np.linalg.norm(_fk(robot, q, "tool0").translation - target.translation) < 1e-9
    # a too-far target: not converged, finite, inside limits
    far = pin.SE3(np.eye(3), np.array([3.0, 0.0, 0.5]))
    q, ok, it, err = iterative_ik(robot, "tool0", far, robot.q0, max_iter=30)
    assert not ok and it == 30 and np.isfinite(err) and err > 1.0 and np.all(np.isfinite(q))
    with pytest.raises(InputError):
        iterative_ik(robot, "tool0", pin.SE3(np.eye(3), np.array([np.nan, 0, 0])), robot.q0)
    with pytest.raises(InputError):
        iterative_ik(robot, "tool0", target, robot.q0[:3])


# ------------------------------------------------------------------------------ quadruped
@pytest.mark.slow
def test_quadruped_moves_base_with_feet_fixed(robots):
    robot = robots["solo12"]
    feet = list(robot.profile.feet)
    q = robot.standing_configuration()
    robot.update(q, np.zeros(robot.nv))
    p0 = {f: robot.frame_position(f).copy() for f in feet}
    foot_tasks = [FramePositionTask(f, robot, gain=10.0, target=p0[f]) for f in feet]
    T0 = robot.frame_placement("base_link").copy()
    target = pin.SE3(pin.rpy.rpyToMatrix(0.05, -0.08, 0.1) @ T0.rotation,
                     T0.translation + np.array([0.03, -0.02, -0.03]))
    base = FramePoseTask("base_link", robot, gain=5.0, target=target)
    posture = PostureTask(robot, gain=1.0)
    s = IKSolver(robot, Stack([foot_tasks, [base], [posture]]), damping=1e-6)
    dt = 1e-3
    worst_step, prev = 0.0, p0
    for _ in range(1500):
        robot.update(q, np.zeros(robot.nv))
        res = s.solve(dt)
        assert res.ok, res.culprit()
        q = robot.integrate(q, dt * res.qdot)
        robot.update(q, np.zeros(robot.nv))
        cur = {f: robot.frame_position(f).copy() for f in feet}
        worst_step = max(worst_step, max(np.linalg.norm(cur[f] - prev[f]) for f in feet))
        prev = cur
    T = robot.frame_placement("base_link")
    total = max(np.linalg.norm(prev[f] - p0[f]) for f in feet)
    e = np.linalg.norm(np.concatenate([T.translation - target.translation,
                                       pin.log3(target.rotation @ T.rotation.T)]))
    print(f"solo12: worst foot drift per step {worst_step:.2e} m, total {total:.2e} m, base error {e:.2e}")
    assert worst_step < 1e-6
    assert total < 1e-5
    assert e < 1e-3


# ------------------------------------------------------------------------------ bad references
def test_bad_references_raise_with_task_named(robots):
    robot = robots["ur5"]
    robot.update(robot.q0, np.zeros(robot.nv))
    pos = FramePositionTask("tool0", robot, name="reach")
    with pytest.raises(InputError, match="reach"):
        pos.set_target([np.nan, 0.0, 0.0])
    with pytest.raises(InputError, match="reach"):
        pos.set_target([0.1, 0.2])
    with pytest.raises(InputError, match="reach"):
        pos.set_reference_derivatives(velocity=[0.0, np.inf, 0.0])
    post = PostureTask(robot, name="arm_posture")
    with pytest.raises(InputError, match="arm_posture"):
        post.set_target(np.zeros(robot.na + 1))
    pose = FramePoseTask("tool0", robot, name="tool_pose")
    with pytest.raises(InputError, match="tool_pose"):
        pose.set_reference_derivatives(velocity=np.zeros(5))
    # a NaN written into the target in place: the solve fails and names the task
    s = IKSolver(robot, Stack([[pos]]))
    with pos.edit_references() as (target, _, _):
        target[0] = np.nan
    res = s.solve(1e-2)
    assert res.status == "failed" and "reach" in res.message


def test_bad_pose_target_names_task(robots):
    robot = robots["ur5"]
    pose = FramePoseTask("tool0", robot, name="tool_pose")
    with pytest.raises(InputError, match="tool_pose"):
        pose.set_target(pin.SE3(np.eye(3), np.array([np.nan, 0.0, 0.0])))
    with pytest.raises(InputError, match="tool_pose"):
        pose.set_target(np.eye(3))


# ------------------------------------------------------------------------------ tracking
@pytest.mark.slow
def test_trajectory_tracking_follows_a_circle(robots):
    robot = robots["ur5"]
    T0 = _fk(robot, robot.q0, "tool0")
    c, rad, w = T0.translation - np.array([0.0, 0.1, 0.0]), 0.1, np.pi  # one turn in 2 s

    def reference(t):
        p = c + rad * np.array([np.sin(w * t), np.cos(w * t), 0.0])
        v = rad * w * np.array([np.cos(w * t), -np.sin(w * t), 0.0])
        return pin.SE3(T0.rotation, p), np.concatenate([v, np.zeros(3)])

    def measured(ts, qs):
        """Max position / orientation error of the tool by forward kinematics here (not the
        tracker's own error)."""
        pe = re = 0.0
        for t, q in zip(ts, qs):
            T, Tr = _fk(robot, q, "tool0"), reference(t)[0]
            pe = max(pe, float(np.linalg.norm(T.translation - Tr.translation)))
            re = max(re, float(np.linalg.norm(pin.log3(Tr.rotation.T @ T.rotation))))
        return pe, re

    tr = TrajectoryTracker(robot, "tool0", reference, kp=20.0)
    ts, qs, _ = tr.run(robot.q0, 0.0, 2.0, 1e-3)
    pos_err, rot_err = measured(ts, qs)
    # without feed-forward the lag is much larger: the v*(t) term matters
    tr0 = TrajectoryTracker(robot, "tool0", lambda t: (reference(t)[0], np.zeros(6)), kp=20.0)
    ts0, qs0, _ = tr0.run(robot.q0, 0.0, 2.0, 1e-3)
    pos0, _ = measured(ts0, qs0)
    msg = (f"circle tracking: max position error {pos_err:.3e} m, orientation {rot_err:.3e} rad; without the "
           f"feed-forward {pos0:.3e} m")
    print(msg)
    assert pos_err < 3e-4 and rot_err < 5e-6, msg  # seen 3.04e-05 m, 6.73e-07 rad
    assert pos0 > 50 * pos_err, msg  # seen 1.55e-02 m, 510x
    with pytest.raises(InputError):
        TrajectoryTracker(robot, "tool0", "not callable")


# ------------------------------------------------------------------------------ nullspace objectives
def test_nullspace_objectives_keep_primary_velocity(robots):
    robot = robots["panda"]
    ee = robot.profile.end_effector
    arm = np.r_[np.ones(7, bool), np.zeros(2, bool)]  # fingers do not move the hand
    q = robot.q0.copy()
    q[[0, 1, 3]] = [0.4, 0.2, -1.0]
    v = np.array([0.05, -0.02, 0.03, 0.1, 0.0, -0.1])
    d = robot.model.createData()

    def jac(q):
        pin.computeJointJacobians(robot.model, d, q)
        pin.updateFramePlacements(robot.model, d)
        return pin.getFrameJacobian(robot.model, d, robot.frame_id(ee), wbc.LWA)

    for objective in ("manipulability", "joint_limits"):
        qa, qb = q.copy(), q.copy()
        H = (lambda q: manipulability(jac(q)[:, arm])) if objective == "manipulability" \
            else (lambda q: joint_limit_distance(robot, q))
        dt = 1e-2
        for _ in range(50):
            J = jac(qa)
            grad = manipulability_gradient(robot, ee, qa) if objective == "manipulability" \
                else joint_limit_distance_gradient(robot, qa)
            qd = nullspace_gradient_step(J, grad, 500.0 if objective == "joint_limits" else 2000.0, v)
            np.testing.assert_allclose(J @ qd, v, atol=1e-10)  # primary velocity unchanged
            qa = qa + dt * qd
            qb = qb + dt * (pinv(jac(qb)) @ v)
        print(f"{objective}: H with nullspace gradient {H(qa):.5f}, without {H(qb):.5f}, start {H(q):.5f}")
        assert H(qa) > H(qb) + 1e-6


def test_objective_gradients_match_finite_differences(robots):
    robot = robots["ur5"]
    rng = np.random.default_rng(9)
    q = robot.random_configuration(rng, 0.5)
    o = np.array([0.3, 0.2, 0.4])
    eps = 1e-6
    for f, g in ((lambda q: joint_limit_distance(robot, q), joint_limit_distance_gradient(robot, q)),
                 (lambda q: obstacle_distance(robot, "tool0", o, q), obstacle_distance_gradient(robot, "tool0", o, q))):
        fd = np.array([(f(q + eps * e) - f(q - eps * e)) / (2 * eps) for e in np.eye(robot.nv)])
        np.testing.assert_allclose(g, fd, atol=1e-7)
    # with q=None the robot's cache is used
    robot.update(q, np.zeros(robot.nv))
    assert obstacle_distance(robot, "tool0", o) == pytest.approx(obstacle_distance(robot, "tool0", o, q), abs=1e-12)
    # H(q) = 0 at mid-range, negative elsewhere
    mid = 0.5 * (robot.q_lower + robot.q_upper)
    assert joint_limit_distance(robot, mid) == 0.0 and joint_limit_distance(robot, q) < 0
    # the manipulability gradient: FD of w(q) of the full 6x6 Jacobian
    gm = manipulability_gradient(robot, "tool0", q)
    d = robot.model.createData()

    def w(q):
        pin.computeJointJacobians(robot.model, d, q)
        pin.updateFramePlacements(robot.model, d)
        return manipulability(pin.getFrameJacobian(robot.model, d, robot.frame_id("tool0"), wbc.LWA))

    fd = np.array([(w(q + 1e-5 * e) - w(q - 1e-5 * e)) / 2e-5 for e in np.eye(robot.nv)])
    np.testing.assert_allclose(gm, fd, atol=1e-6)


# ------------------------------------------------------------------------------ ellipsoids
def test_ellipsoids_match_svd(robots):
    robot = robots["panda"]
    rng = np.random.default_rng(2)
    robot.update(robot.random_configuration(rng, 0.8), np.zeros(robot.nv))
    J = robot.frame_jacobian(robot.profile.end_effector)[:, :7]
    U, s, Vt = np.linalg.svd(J)
    D, L = velocity_ellipsoid(J)
    np.testing.assert_allclose(L, s, rtol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(D * U, axis=0)), 1.0, atol=1e-10)  # same axes up to sign
    Df, Lf = force_ellipsoid(J)
    np.testing.assert_allclose(Lf, 1.0 / s, rtol=1e-12)
    # boundary points: v = sigma_i u_i satisfy v^T (J J^T)^-1 v = 1, F = u_i / sigma_i satisfy F^T J J^T F = 1
    JJt = J @ J.T
    for i in range(6):
        vv = L[i] * D[:, i]
        assert vv @ np.linalg.solve(JJt, vv) == pytest.approx(1.0, abs=1e-9)
        F = Lf[i] * Df[:, i]
        assert F @ JJt @ F == pytest.approx(1.0, abs=1e-9)
    # unit joint velocities in the row space map onto the ellipsoid
    for _ in range(5):
        qd = Vt[:6].T @ rng.standard_normal(6)
        qd /= np.linalg.norm(qd)
        vv = J @ qd
        assert vv @ np.linalg.solve(JJt, vv) == pytest.approx(1.0, abs=1e-9)
    assert manipulability_measure(J) == pytest.approx(np.sqrt(np.linalg.det(JJt)), rel=1e-9)
    assert manipulability_measure(J) == pytest.approx(np.prod(s), rel=1e-12)
    # square: |det J|; rank deficient: a zero axis, an infinite force axis, zero measure
    Ju = robots["ur5"]
    Ju.update(Ju.q0, np.zeros(Ju.nv))
    Jsq = Ju.frame_jacobian("tool0")
    assert manipulability_measure(Jsq) == pytest.approx(abs(np.linalg.det(Jsq)), rel=1e-9)
    Jd = J[:, :2]  # 6 x 2
    _, Ld = velocity_ellipsoid(Jd)
    _, Lfd = force_ellipsoid(Jd)
    assert np.all(Ld[2:] == 0) and np.all(np.isinf(Lfd[2:])) and manipulability_measure(Jd) == 0.0


def test_joint_limit_gradient_with_an_unbounded_joint():
    """An unbounded revolute joint (q: cos, sin; v: one coordinate) ahead of two limited ones: the
    gradient is indexed by v, the distance by q (finite differences on the tangent space through
    pin.integrate, independent of wbc's indexing). Before the fix the gradient landed one index early."""
    model = pin.Model()
    j0 = model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")
    j1 = model.addJoint(j0, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3])), "pitch",
                        np.array([10.0]), np.array([5.0]), np.array([-1.0]), np.array([2.0]))
    j2 = model.addJoint(j1, pin.JointModelRX(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.3])), "roll",
                        np.array([10.0]), np.array([5.0]), np.array([-0.5]), np.array([0.5]))
    for j in (j0, j1, j2):
        model.appendBodyToJoint(j, pin.Inertia.FromSphere(1.0, 0.05), pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", j2, 0, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.2])), pin.FrameType.OP_FRAME))
    robot = wbc.load_robot(model)
    assert (robot.nq, robot.nv) == (4, 3)
    q = pin.integrate(model, pin.neutral(model), np.array([0.7, 1.2, -0.3]))
    g = joint_limit_distance_gradient(robot, q)
    eps = 1e-6
    fd = np.array([(joint_limit_distance(robot, pin.integrate(model, q, eps * e))
                    - joint_limit_distance(robot, pin.integrate(model, q, -eps * e))) / (2 * eps)
                   for e in np.eye(3)])
    # hand derivation: H = -1/4 [((1.2 - 0.5) / 3)^2 + ((-0.3) / 1)^2]; dH/dq_i = -u_i / (2 (hi - lo))
    np.testing.assert_allclose(fd, [0.0, -(0.7 / 3) / 6, 0.3 / 2], atol=1e-8)
    np.testing.assert_allclose(g, fd, atol=1e-8)
