"""Task reference setters (wbc/tasks/*.py, issue 21 item 3): the cheap path of ``set_target``, the
reference derivatives and the gains still refuses every bad input with a named InputError, leaves a
refused task unchanged, and every new value reaches the compiled plan's next solve.

"Reaches the solve" is checked against Pinocchio in the test: with one task on the only level of a
velocity-level IK (no limits), the solution satisfies J qdot = v_ref + K e exactly (ur5: 6 rows for
6 joints; solo12's CoM: 3 rows of 18 columns, the minimum-norm solution); at the acceleration level
(inverse dynamics, ur5 without contacts) J udot = a_ref + Kp e + Kd (v_ref - J v) - Jdot v, with J,
e and Jdot v from Pinocchio calls made here (docs/theory.md §3.1, §6).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import InputError
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import (ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, MomentumTask,
                       PostureTask)

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def robots():
    return {n: wbc.load_robot(n) for n in ("ur5", "solo12")}


def _q(robot, seed=3):
    """A configuration off q0 (joints moved by up to 0.3 rad), the robot updated there at rest."""
    q = robot.q0.copy()
    q[robot.nq - robot.na:] += np.random.default_rng(seed).uniform(-0.3, 0.3, robot.na)
    robot.update(q, np.zeros(robot.nv))
    return q


def _frame(robot, q, frame):
    """(placement, LOCAL_WORLD_ALIGNED 6 x nv Jacobian) of ``frame`` at q, from Pinocchio."""
    m, d = robot.model, robot.model.createData()
    fid = robot.frame_id(frame)
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    return d.oMf[fid].copy(), pin.getFrameJacobian(m, d, fid, LWA)


def _rot(rpy):
    return pin.rpy.rpyToMatrix(np.asarray(rpy, float))


# ------------------------------------------------------------------------------ bad input, fast path
def _vector_tasks(robots):
    ur5, solo = robots["ur5"], robots["solo12"]
    return [
        (ComTask(solo, name="com_t"), 3, "set_target"),
        (FramePositionTask("tool0", ur5, name="pos_t"), 3, "set_target"),
        (PostureTask(ur5, name="post_t"), 6, "set_target"),
        (MomentumTask(solo, name="mom_t"), 6, "set_target"),
    ]


def test_vector_targets_refuse_bad_input_after_a_good_call(robots):
    for task, n, method in _vector_tasks(robots):
        good = np.linspace(0.1, 0.2, n)
        task.set_target(good)  # a good call first: the next calls take the cheap path's checks
        task.set_target(good + 0.01)
        before = task.target.copy()
        bad_nan = good.copy()
        bad_nan[1] = np.nan
        bad_inf = good.copy()
        bad_inf[-1] = -np.inf
        for bad, words in [(bad_nan, "non-finite"), (bad_inf, "non-finite"), (np.zeros(n + 1), f"{n} values"),
                           (np.zeros((n, 1)), "1-D"), (good.astype(np.float32)[None], "1-D"),
                           (good.tolist()[:-1], f"{n} values"), ([0.0] * (n - 1) + [float("nan")], "non-finite"),
                           (["a"] * n, "strings"), (good + 1j, "complex"), (None, "non-numeric")]:
            with pytest.raises(InputError, match=f"{task.name}.*{method}.*") as ex:
                task.set_target(bad)
            assert words in str(ex.value), (task.name, bad, str(ex.value))
            np.testing.assert_array_equal(task.target, before)  # a refused value changes nothing


def test_a_list_or_another_dtype_takes_the_full_check_and_is_accepted(robots):
    for task, n, _ in _vector_tasks(robots):
        task.set_target(np.zeros(n))
        task.set_target(np.linspace(0.0, 1.0, n).tolist())
        np.testing.assert_array_equal(task.target, np.linspace(0.0, 1.0, n))
        task.set_target(np.arange(n, dtype=np.int64))
        np.testing.assert_array_equal(task.target, np.arange(n, dtype=float))
        task.set_target(np.arange(2 * n, dtype=float)[::2])  # a strided view: copied, not kept
        np.testing.assert_array_equal(task.target, np.arange(0, 2 * n, 2, dtype=float))


def test_a_bad_derivative_leaves_target_and_references_unchanged(robots):
    com = ComTask(robots["solo12"], name="com_d")
    com.set_target(np.array([0.1, 0.0, 0.3]), np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]))
    r = com.reference_version
    for v, a in [(np.array([0.0, np.nan, 0.0]), None), (None, np.zeros(4)), (np.zeros(3), [1.0, "x", 2.0])]:
        with pytest.raises(InputError, match="com_d.*set_target"):
            com.set_target(np.array([0.5, 0.5, 0.5]), v, a)
    np.testing.assert_array_equal(com.target, [0.1, 0.0, 0.3])
    np.testing.assert_array_equal(com.v_ref, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(com.a_ref, [1.0, 2.0, 3.0])
    assert com.reference_version == r
    with pytest.raises(InputError, match="com_d.*set_reference_derivatives.*velocity.*3 values, got 2"):
        com.set_reference_derivatives(velocity=np.zeros(2))
    with pytest.raises(InputError, match="com_d.*set_reference_derivatives.*acceleration.*non-finite"):
        com.set_reference_derivatives(acceleration=np.array([0.0, 0.0, np.inf]))
    mom = MomentumTask(robots["solo12"], name="mom_d")
    mom.set_target(np.ones(6), np.ones(6))
    with pytest.raises(InputError, match="mom_d.*set_target.*rate.*non-finite"):
        mom.set_target(np.zeros(6), np.full(6, np.nan))
    np.testing.assert_array_equal(mom.target, np.ones(6))
    np.testing.assert_array_equal(mom.target_rate, np.ones(6))


def _bad_rotations():
    R = _rot([0.3, -0.2, 0.5])
    refl = R.copy()
    refl[:, 2] *= -1.0  # det -1: orthonormal, not a rotation
    shear = R.copy()
    shear[0, 1] += 1e-3  # R^T R off by ~1e-3
    nan = R.copy()
    nan[2, 2] = np.nan
    return [(2.0 * R, "not a rotation"), (refl, "not a rotation"), (shear, "not a rotation"),
            (nan, "non-finite"), (np.eye(4)[:3], "shape"), (R.tolist()[:2], "shape"), (R.astype(complex), "complex")]


def test_rotation_targets_refuse_non_rotations_after_a_good_call(robots):
    ur5 = robots["ur5"]
    ori = FrameOrientationTask("tool0", ur5, name="ori_t")
    pose = FramePoseTask("tool0", ur5, name="pose_t")
    R = _rot([0.1, 0.2, 0.3])
    ori.set_target(R)
    pose.set_target(pin.SE3(R, np.array([0.3, 0.1, 0.4])))
    T_before = pose.target
    for bad, words in _bad_rotations():
        with pytest.raises(InputError, match="ori_t.*set_target.*rotation") as ex:
            ori.set_target(bad)
        assert words in str(ex.value), str(ex.value)
        np.testing.assert_array_equal(ori.target, R)
        if isinstance(bad, np.ndarray) and bad.shape == (3, 3) and bad.dtype == float:
            for T in (pin.SE3(bad, np.zeros(3)), np.block([[bad, np.zeros((3, 1))], [np.zeros((1, 3)), 1.0]])):
                with pytest.raises(InputError, match="pose_t.*set_target") as ex:
                    pose.set_target(T)
                assert words in str(ex.value), str(ex.value)
                assert pose.target is T_before
    for bad in (pin.SE3(R, np.array([0.0, np.inf, 0.0])), np.full((4, 4), np.nan), np.eye(3), "x", None):
        with pytest.raises(InputError, match="pose_t.*set_target"):
            pose.set_target(bad)
    assert pose.target is T_before


def test_rotations_off_by_less_than_1e6_still_accepted(robots):
    """The cheap rotation check is tighter (1e-8) than the full one (1e-6): between the two, the
    full check decides, and accepts as it did before."""
    ori = FrameOrientationTask("tool0", robots["ur5"], name="ori_a")
    R = _rot([0.4, 0.1, -0.7])
    Rn = R.copy()
    Rn[0, 0] += 3e-7
    ori.set_target(Rn)
    np.testing.assert_array_equal(ori.target, Rn)
    ori.set_target(R.T.copy(order="C").T)  # Fortran order (a transposed view): accepted, copied
    np.testing.assert_array_equal(ori.target, R)


def test_pose_target_is_a_copy_and_a_new_object(robots):
    pose = FramePoseTask("tool0", robots["ur5"], name="pose_c")
    T = pin.SE3(_rot([0.1, 0.0, 0.2]), np.array([0.4, 0.1, 0.3]))
    pose.set_target(T)
    held = pose.target
    T.translation = np.zeros(3)  # the caller's object changes after the call: the task keeps its copy
    np.testing.assert_array_equal(held.translation, [0.4, 0.1, 0.3])
    pose.set_target(T)
    assert pose.target is not held  # an SE3 held from before keeps its value
    np.testing.assert_array_equal(held.translation, [0.4, 0.1, 0.3])


def test_gains_refuse_bad_values_on_the_cheap_path(robots):
    com = ComTask(robots["solo12"], name="com_g", kp=50.0)
    for attr in ("kp", "kd", "gain", "weight"):
        setattr(com, attr, 2.0)
        setattr(com, attr, np.array([1.0, 2.0, 3.0]))
        old = getattr(com, attr)
        for bad, words in [(float("nan"), "non-finite"), (-1.0, ">= 0"), (float("inf"), "non-finite"),
                           (np.array([1.0, -2.0, 3.0]), ">= 0"), (np.array([1.0, np.nan, 3.0]), "non-finite"),
                           (np.ones(4), "size 3"), (True, "boolean"), ("1", "string"), (np.float64(-0.5), ">= 0")]:
            with pytest.raises(InputError, match=f"com_g.*{attr}") as ex:
                setattr(com, attr, bad)
            assert words in str(ex.value), (attr, bad, str(ex.value))
            assert getattr(com, attr) is old
        setattr(com, attr, 7)  # an int: the cheap path
        assert getattr(com, attr).dtype == np.float64
        np.testing.assert_array_equal(getattr(com, attr), [7.0, 7.0, 7.0])
        np.testing.assert_array_equal(old, [1.0, 2.0, 3.0])  # the array read before keeps its values


# ------------------------------------------------------------------------------ the plan sees them
def _ik(robot, task, **kw):
    return IKSolver(robot, Stack([[task]]), limits=False, **kw)


def test_each_new_pose_target_reaches_the_solve(robots):
    """ur5, one 6D pose task: J qdot = K [r* - r; log3(R* R^T)] (6 x 6, exact)."""
    robot = robots["ur5"]
    q = _q(robot)
    T0, J = _frame(robot, q, "tool0")
    pose = FramePoseTask("tool0", robot, name="pose_s", gain=2.0)
    ik = _ik(robot, pose)
    targets = [pin.SE3(_rot([0.05, -0.1, 0.2]) @ T0.rotation, T0.translation + [0.02, -0.01, 0.03]),
               pin.SE3(_rot([-0.1, 0.05, 0.0]) @ T0.rotation, T0.translation + [-0.03, 0.02, 0.0])]
    for k, T in enumerate(targets + [targets[0].homogeneous, targets[1]]):
        pose.set_target(T)
        if k == 3:
            pose.gain = 5.0
        res = ik.solve(1e-3)
        assert res.ok, res.message
        Tt = T if isinstance(T, pin.SE3) else pin.SE3(T)
        e = np.r_[Tt.translation - T0.translation, pin.log3(Tt.rotation @ T0.rotation.T)]
        K = 5.0 if k == 3 else 2.0
        err = np.abs(J @ res.qdot - K * e).max()
        assert err < 2e-11, (k, err)  # measured 6e-13 - 1.5e-12
    # the in-place writer: edit_references, then the solve sees it
    with pose.edit_references() as (tgt, v_ref, _):
        tgt.translation = T0.translation + [0.01, 0.0, 0.0]
        tgt.rotation = T0.rotation
        v_ref[:] = [0.0, 0.1, 0.0, 0.0, 0.0, 0.2]
    res = ik.solve(1e-3)
    want = np.array([0.05, 0.1, 0.0, 0.0, 0.0, 0.2])  # K e + v_ref with K = 5
    assert np.abs(J @ res.qdot - want).max() < 1e-11  # measured 6.5e-13


def test_position_orientation_and_posture_targets_reach_the_solve(robots):
    robot = robots["ur5"]
    q = _q(robot, seed=5)
    T0, J = _frame(robot, q, "tool0")
    pos = FramePositionTask("tool0", robot, name="pos_s", gain=3.0)
    ori = FrameOrientationTask("tool0", robot, name="ori_s", gain=4.0)
    post = PostureTask(robot, name="post_s", gain=1.5)
    ik_pos, ik_ori, ik_post = _ik(robot, pos), _ik(robot, ori), _ik(robot, post)
    for k in range(3):
        p = T0.translation + 0.01 * np.array([k + 1.0, -k, 2.0])
        v = np.array([0.0, 0.01 * k, 0.0])
        pos.set_target(p, v)
        res = ik_pos.solve(1e-3)
        assert np.abs(J[:3] @ res.qdot - (3.0 * (p - T0.translation) + v)).max() < 1e-11  # measured 7e-14 - 4.5e-13
        R = _rot([0.02 * k, 0.05, -0.03 * k]) @ T0.rotation
        ori.set_target(R)
        res = ik_ori.solve(1e-3)
        want = 4.0 * pin.log3(R @ T0.rotation.T)
        assert np.abs(J[3:] @ res.qdot - want).max() < 1e-11  # measured 1e-13 - 7e-13
        qt = q + 0.05 * (k + 1)
        post.set_target(qt)
        res = ik_post.solve(1e-3)
        assert np.abs(res.qdot - 1.5 * (qt - q)).max() < 1e-11  # measured 7e-14 - 2.3e-13
    with pos.edit_references() as (tgt, v_ref, _):  # the in-place writer still works
        tgt[:] = T0.translation
        v_ref[:] = [0.1, 0.0, 0.0]
    res = ik_pos.solve(1e-3)
    assert np.abs(J[:3] @ res.qdot - [0.1, 0.0, 0.0]).max() < 1e-11  # measured 1e-12


def test_com_target_weights_and_gains_reach_the_solve(robots):
    """solo12's CoM alone (minimum-norm qdot): J_com qdot = K (c* - c); then two CoM tasks on one
    level with weights w1, w2: J_com qdot = (w1 K1 e1 + w2 K2 e2) / (w1 + w2) (the weighted
    least-squares optimum of two rows sets with the same J)."""
    robot = robots["solo12"]
    q = _q(robot, seed=7)
    m, d = robot.model, robot.model.createData()
    c0 = pin.centerOfMass(m, d, q)
    Jc = pin.jacobianCenterOfMass(m, d, q)
    com = ComTask(robot, name="com_s", gain=2.0)
    ik = _ik(robot, com)
    for k in range(3):
        c = c0 + np.array([0.01 * k, -0.02, 0.005 * (k + 1)])
        com.set_target(c)
        res = ik.solve(1e-3)
        assert np.abs(Jc @ res.qdot - 2.0 * (c - c0)).max() < 5e-13  # measured 4e-14
    a, b = ComTask(robot, name="com_a"), ComTask(robot, name="com_b")
    ik2 = IKSolver(robot, Stack([[a, b]]), limits=False)
    ea, eb = np.array([0.02, 0.0, 0.0]), np.array([0.0, 0.0, -0.03])
    a.set_target(c0 + ea)
    b.set_target(c0 + eb)
    for wa, wb, ka, kb in [(1.0, 1.0, 1.0, 1.0), (3.0, 1.0, 1.0, 1.0), (3.0, 1.0, 2.0, 0.5),
                           (np.array([1.0, 2.0, 4.0]), 1.0, 2.0, np.array([0.5, 1.0, 2.0]))]:
        a.weight, b.weight, a.gain, b.gain = wa, wb, ka, kb
        res = ik2.solve(1e-3)
        want = (wa * ka * ea + wb * kb * eb) / (wa + wb)
        assert np.abs(Jc @ res.qdot - want).max() < 2e-13, (wa, wb)  # measured 4e-15 - 1e-14


def test_momentum_target_reaches_the_solve(robots):
    """solo12: A_g qdot = h* (the velocity-level momentum rows), A_g from Pinocchio."""
    robot = robots["solo12"]
    q = _q(robot, seed=11)
    m, d = robot.model, robot.model.createData()
    A = pin.computeCentroidalMap(m, d, q)
    mom = MomentumTask(robot, name="mom_s")
    ik = _ik(robot, mom)
    for h in (np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.01]), np.array([0.0, -0.2, 0.05, 0.01, 0.0, 0.0])):
        mom.set_target(h)
        res = ik.solve(1e-3)
        assert np.abs(A @ res.qdot - h).max() < 1e-10  # measured 2e-12, 1e-11


def _moving_tool0(robot, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``robot`` (ur5) updated at a moving state off q0 (joints by up to 0.3 rad, velocities up to
    0.2 rad/s, from ``seed``), and from Pinocchio calls made here: ``(v, J, r0, Jdot v)``, tool0's
    LOCAL_WORLD_ALIGNED translation Jacobian, position and classical acceleration at udot = 0."""
    q = _q(robot, seed=seed)
    v = np.random.default_rng(seed).uniform(-0.2, 0.2, robot.nv)
    robot.update(q, v)
    m, d = robot.model, robot.model.createData()
    fid = robot.frame_id("tool0")
    pin.forwardKinematics(m, d, q, v, np.zeros(robot.nv))
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    J = pin.getFrameJacobian(m, d, fid, LWA)[:3]
    return v, J, d.oMf[fid].translation.copy(), pin.getFrameClassicalAcceleration(m, d, fid, LWA).linear.copy()


def test_acceleration_references_and_kp_kd_reach_the_solve(robots):
    """ur5, inverse dynamics without contacts, one position task at a moving state:
    J udot = a_ref + Kp (r* - r) + Kd (v_ref - J v) - Jdot v (Jdot v: Pinocchio's classical
    acceleration of the frame at udot = 0)."""
    robot = robots["ur5"]
    v, J, r0, jdv = _moving_tool0(robot, seed=13)
    pos = FramePositionTask("tool0", robot, name="pos_a", kp=10.0, kd=2.0)
    idyn = InverseDynamics(robot, Stack([[pos]]), [], torque_limits=False)
    for k, (kp, kd) in enumerate([(10.0, 2.0), (20.0, 5.0), (np.array([5.0, 10.0, 15.0]), 1.0)]):
        p = r0 + 0.01 * np.array([1.0, -1.0, k])
        vr, ar = np.array([0.0, 0.05, 0.0]), np.array([0.1 * k, 0.0, -0.1])
        pos.kp, pos.kd = kp, kd
        pos.set_target(p, vr, ar)
        res = idyn.solve(1e-3)
        assert res.ok, res.message
        want = ar + kp * (p - r0) + kd * (vr - J @ v) - jdv
        assert np.abs(J @ res.udot - want).max() < 5e-15, k  # measured 6e-17 - 3.3e-16
        pos.set_reference_derivatives(acceleration=np.zeros(3))
        res = idyn.solve(1e-3)
        want = kp * (p - r0) + kd * (vr - J @ v) - jdv
        assert np.abs(J @ res.udot - want).max() < 5e-15, k  # measured 6e-17 - 3.3e-16


def test_a_target_or_a_gain_alone_keeps_the_reference_derivatives(robots):
    """ur5, inverse dynamics without contacts, a position task (all axes, then x and z only): a new
    target set alone, then a new Kd alone, keep the a_ref and v_ref set before:
    J udot = a_ref + Kp (r* - r) + Kd (v_ref - J v) - Jdot v on the selected axes (the plan copies
    the target alone, and recomputes its rows' sqrt(w) (a_ref + Kd v_ref) on a gain change)."""
    robot = robots["ur5"]
    v, J, r0, jdv = _moving_tool0(robot, seed=17)
    vr, ar = np.array([0.03, 0.05, -0.02]), np.array([0.1, -0.2, 0.3])
    for mask in (None, [True, False, True]):
        sel = np.ones(3, bool) if mask is None else np.array(mask)
        pos = FramePositionTask("tool0", robot, name="pos_t", kp=10.0, kd=2.0, mask=mask)
        idyn = InverseDynamics(robot, Stack([[pos]]), [], torque_limits=False)
        pos.set_target(r0, vr, ar)
        assert idyn.solve(1e-3).ok
        for k, kd in enumerate((2.0, 4.0)):
            p = r0 + 0.01 * np.array([1.0, -1.0, 2.0 + k])
            pos.set_target(p)  # the target alone
            if k == 1:
                pos.kd = kd  # a gain alone
            res = idyn.solve(1e-3)
            assert res.ok, res.message
            want = ar + 10.0 * (p - r0) + kd * (vr - J @ v) - jdv
            assert np.abs((J @ res.udot - want)[sel]).max() < 2e-15, (mask, k)  # measured 5.6e-17 - 2.2e-16
