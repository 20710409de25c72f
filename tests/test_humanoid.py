"""Talos balance on two 6D (flat) feet with the inverse dynamics QP (issues 4 and 6).

Talos at example-robot-data's half_sitting (``robot.q0``; its soles are at z = 0), two Contact6D
soles (corners at +0.1 / -0.11 m along x, +-0.069 m along y, mu = 0.3), CoM and torso orientation
on level 0, posture on level 1. One QP solve must give a static equilibrium: finite torques inside
the limits, total normal force m g, each foot's centre of pressure inside its sole, every corner
force inside its friction pyramid and the equations of motion met.
"""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, PostureTask
from wbc.tasks.contact import Contact6D, friction_pyramid

FEET = ("left_sole_link", "right_sole_link")
SOLE = dict(lxp=0.1, lxn=0.11, lyp=0.069, lyn=0.069)
MU = 0.3


@pytest.fixture(scope="module")
def talos():
    return wbc.load_robot("talos")


def build(robot, q, *, posture_weight=1.0, com_offset=(0.0, 0.0, 0.0)):
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [Contact6D(f, robot, mu=MU, **SOLE) for f in FEET]
    for c in contacts:
        c.set_anchor_from_robot(robot)
    com = ComTask(robot, kp=20.0)
    com.set_target(robot.com + np.asarray(com_offset))
    torso = FrameOrientationTask("torso_2_link", robot, kp=10.0)
    torso.set_target_from_robot(robot)
    posture = PostureTask(robot, kp=10.0, weight=posture_weight)
    posture.set_target_from_robot(robot)
    stack = Stack([[com, torso], [posture]])
    return InverseDynamics(robot, stack, contacts), contacts, com, torso


def centre_of_pressure(contact, F, robot):
    """CoP (x, y) in the sole frame and the normal force, from the 4 corner forces."""
    T = robot.frame_placement(contact.frame_id)
    w = contact.wrench(F, robot)
    f, tau = T.rotation.T @ w[:3], T.rotation.T @ w[3:]
    return np.array([-tau[1] / f[2], tau[0] / f[2]]), f[2]


def check_contacts(robot, contacts, res, tol=1e-6):
    for c in contacts:
        F = res.forces[c.name]
        cop, fn = centre_of_pressure(c, F, robot)
        assert fn > 0, (c.name, fn)
        assert -SOLE["lxn"] - tol <= cop[0] <= SOLE["lxp"] + tol, (c.name, cop)
        assert -SOLE["lyn"] - tol <= cop[1] <= SOLE["lyp"] + tol, (c.name, cop)
        n = robot.frame_placement(c.frame_id).rotation[:, 2]
        G = friction_pyramid(MU, 4, n)
        for k, f in enumerate(F.reshape(4, 3)):
            assert n @ f >= -tol, (c.name, k, f)
            assert np.all(G @ f <= tol * max(1.0, n @ f)), (c.name, k, f, G @ f)
            # the 4-face pyramid is inscribed in the cone: also inside the Coulomb cone
            ft = f - (n @ f) * n
            assert np.linalg.norm(ft) <= MU * (n @ f) + tol


def dynamics_residual(robot, contacts, res):
    Jf = np.vstack([c.force_jacobian(robot) for c in contacts])
    F = np.concatenate([res.forces[c.name] for c in contacts])
    return robot.M @ res.udot + robot.nle - robot.S.T @ res.tau - Jf.T @ F


def total_vertical_force(contacts, res):
    return sum(res.forces[c.name].reshape(4, 3)[:, 2].sum() for c in contacts)


def total_normal_force(robot, contacts, res):
    return sum(robot.frame_placement(c.frame_id).rotation[:, 2] @ res.forces[c.name].reshape(4, 3).sum(0)
               for c in contacts)


def test_q0_is_half_sitting_on_the_floor(talos):
    import example_robot_data as erd

    np.testing.assert_allclose(talos.q0, erd.load("talos").q0)
    # the soles are on z = 0 (to 2 micrometres), so the standing configuration is q0 itself
    np.testing.assert_allclose(talos.standing_configuration(), talos.q0, atol=1e-5)
    talos.update(talos.q0, np.zeros(talos.nv))
    for f in FEET:
        T = talos.frame_placement(f)
        assert abs(T.translation[2]) < 1e-5
        assert T.rotation[2, 2] > 0.9999


def test_standing_balance_one_solve(talos):
    q = talos.q0.copy()
    ctrl, contacts, com, torso = build(talos, q)
    res = ctrl.solve()
    assert res.ok, res.hqp.culprit()
    r = talos
    assert res.tau.shape == (r.na,) and np.all(np.isfinite(res.tau))
    assert np.all(np.abs(res.tau) <= r.tau_limit + 1e-6)
    mg = r.mass * np.linalg.norm(r.gravity)
    # world-vertical total force = m g; the soles are tilted 2 mrad in half_sitting, so the sum of
    # the normal (sole z) components is m g cos(tilt), 1.5e-6 below m g
    assert total_vertical_force(contacts, res) == pytest.approx(mg, rel=1e-8)
    assert total_normal_force(r, contacts, res) == pytest.approx(mg, rel=1e-5)
    check_contacts(r, contacts, res)
    assert np.abs(dynamics_residual(r, contacts, res)).max() < 1e-8
    # a static equilibrium: CoM and torso do not accelerate, the joints barely do
    assert np.abs(r.com_jacobian @ res.udot).max() < 1e-8
    assert np.abs(torso.compute_jacobian(r) @ res.udot).max() < 1e-8
    assert np.abs(res.udot).max() < 1e-2
    # the load is shared between the feet (the CoM is about midway)
    fl = [centre_of_pressure(c, res.forces[c.name], r)[1] for c in contacts]
    assert 0.4 * mg < fl[0] < 0.6 * mg and 0.4 * mg < fl[1] < 0.6 * mg


def test_low_posture_weight_trades_joint_accelerations_for_force_regularisation(talos):
    """With the quadruped README's posture weight 1e-3 the force regularisation (1e-5 per corner
    component, same level) wins: the joints accelerate (~0.6 rad/s^2) at a static equilibrium.
    Physics still holds; this pins the known tuning trap."""
    ctrl, contacts, _, _ = build(talos, talos.q0.copy(), posture_weight=1e-3)
    res = ctrl.solve()
    assert res.ok
    check_contacts(talos, contacts, res)
    assert np.abs(dynamics_residual(talos, contacts, res)).max() < 1e-8
    assert np.abs(res.udot).max() > 0.1  # documents the trap; weight 1.0 gives < 1e-2 above


def test_com_acceleration_to_the_left_loads_the_right_foot(talos):
    """A CoM target 4 cm to the left: the CoM must accelerate left, which needs the net CoP to the
    right of the CoM (c-ddot_y ~ g (c_y - p_y) / c_z): the right foot takes the load at this instant."""
    ctrl, contacts, com, _ = build(talos, talos.q0.copy(), com_offset=(0.0, 0.04, 0.0))
    res = ctrl.solve()
    assert res.ok, res.hqp.culprit()
    r = talos
    check_contacts(r, contacts, res)
    assert np.abs(dynamics_residual(r, contacts, res)).max() < 1e-8
    # the CoM accelerates as asked (kp e = 0.8 m/s^2 to the left). Here the HQP takes its QP path (a
    # corner force reaches 0): its Tikhonov term qp_reg = 1e-8 is not negligible against the CoM
    # rows' curvature in force space (~1/m^2), so the level-0 residual is ~3e-4 m/s^2, not ~1e-14
    # as on the closed-form path. Hence the 1e-3 tolerance.
    np.testing.assert_allclose(r.com_jacobian @ res.udot, [0.0, 20.0 * 0.04, 0.0], atol=1e-3)
    fn = [centre_of_pressure(c, res.forces[c.name], r)[1] for c in contacts]
    assert fn[1] > 1.5 * fn[0]  # the right foot carries the load
    # net CoP (world y) against the linear inverted pendulum estimate
    p_y = sum(fn[k] * (r.frame_position(c.frame_id)[1] + centre_of_pressure(c, res.forces[c.name], r)[0][1])
              for k, c in enumerate(contacts)) / sum(fn)
    lip = r.com[1] - 0.8 * r.com[2] / 9.81
    print(f"net CoP y {p_y:.4f} m, LIP estimate {lip:.4f} m")
    assert abs(p_y - lip) < 0.02
    mg = r.mass * np.linalg.norm(r.gravity)
    assert total_vertical_force(contacts, res) == pytest.approx(mg * (1 + (r.com_jacobian @ res.udot)[2] / 9.81),
                                                                rel=1e-8)


def test_com_acceleration_beyond_the_soles_is_limited_by_the_cop(talos):
    """Ask for a forward CoM acceleration (20 m/s^2) that needs the CoP behind the heels
    (c-ddot_x = g (c_x - p_x) / c_z): the hard contact constraints win, the CoP sits on the heel
    edge of both soles and the CoM accelerates less."""
    ctrl, contacts, com, _ = build(talos, talos.q0.copy(), com_offset=(1.0, 0.0, 0.0))  # 20 m/s^2 asked
    res = ctrl.solve()
    assert res.ok, res.hqp.culprit()
    r = talos
    check_contacts(r, contacts, res, tol=1e-5)
    assert np.abs(dynamics_residual(r, contacts, res)).max() < 1e-7
    ax = (r.com_jacobian @ res.udot)[0]
    assert 0.0 < ax < 20.0
    cops = [centre_of_pressure(c, res.forces[c.name], r)[0][0] for c in contacts]
    for x in cops:
        assert x == pytest.approx(-SOLE["lxn"], abs=1e-4)  # on the heel edge


@pytest.mark.xfail(strict=False, reason=(
    "MujocoPlant builds one sphere per foot frame (talos profile: radius 0, which MuJoCo rejects); "
    "flat 6D feet (a box or corner spheres per sole) are not supported, so a Talos balance loop "
    "cannot be closed in MuJoCo yet"))
def test_talos_balance_closed_loop_mujoco(talos):
    from wbc.plants import MujocoPlant

    plant = MujocoPlant(talos)  # currently: ValueError "size 0 must be positive in geom"
    q, v = plant.state()
    ctrl, contacts, com, _ = build(talos, q)
    c0 = talos.com.copy()
    for _ in range(1000):
        q, v = plant.state()
        talos.update(q, v)
        res = ctrl.solve()
        assert res.ok, res.hqp.culprit()
        plant.step(res.tau)
    assert np.linalg.norm(talos.com - c0) < 0.01
