"""Numeric checks of wbc.control_laws.floating_base (docs/theory.md §5.4 support-consistent dynamics, docs/theory.md §6.7 ID/OSC).

Every identity is checked on solo12 at random (non-standing) states; the forward dynamics used as
reference is solved independently (the KKT system [M J^T; J 0] by numpy, and Pinocchio's
``forwardDynamics`` / ``impulseDynamics``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.control_laws.floating_base import (
    FloatingBaseOSC,
    actuator_constraints,
    constrained_acceleration,
    constraint_forces,
    contact_inertia,
    contact_nullspace,
    controllable_base_dofs,
    impact,
    support_consistent_torque,
)
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Level, Stack
from wbc.tasks import FramePoseTask, FramePositionTask, PostureTask
from wbc.tasks.contact import PointContact


@pytest.fixture(scope="module")
def solo():
    return wbc.load_robot("solo12")


def _state(robot, seed, vscale=1.0):
    rng = np.random.default_rng(seed)
    q = robot.standing_configuration()
    q[7:] += 0.2 * rng.uniform(-1, 1, robot.na)
    quat = pin.Quaternion(pin.rpy.rpyToMatrix(*(0.2 * rng.uniform(-1, 1, 3))))
    q[3:7] = quat.coeffs()
    v = vscale * rng.standard_normal(robot.nv)
    robot.update(q, v)
    return q, v, rng


def _contact_rows(robot, feet):
    Jc = np.vstack([robot.frame_jacobian(f)[:3] for f in feet])
    gamma = np.concatenate([robot.frame_drift(f)[:3] for f in feet])
    return Jc, gamma


def _kkt(M, h, Jc, gamma, S, tau):
    n, m = M.shape[0], Jc.shape[0]
    K = np.block([[M, Jc.T], [Jc, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.concatenate([S.T @ tau - h, -gamma]))
    return sol[:n], sol[n:]


@pytest.mark.parametrize("nfeet", [1, 2, 3, 4])
def test_nullspace_properties(solo, nfeet):
    _state(solo, 10 + nfeet)
    feet = solo.profile.feet[:nfeet]
    Jc, _ = _contact_rows(solo, feet)
    M = solo.M
    Nc = contact_nullspace(M, Jc)
    assert np.abs(Jc @ Nc).max() < 1e-10, f"|J_c N_c| = {np.abs(Jc @ Nc).max():.2e}"
    assert np.abs(Nc @ Nc - Nc).max() < 1e-10, "N_c is not idempotent"
    assert np.abs(Nc.T @ M - M @ Nc).max() < 1e-9, "N_c^T M != M N_c"
    # N_c^T kills any contact force
    F = np.random.default_rng(0).standard_normal(Jc.shape[0])
    assert np.abs(Nc.T @ Jc.T @ F).max() < 1e-9
    assert np.linalg.matrix_rank(Nc, 1e-8) == solo.nv - 3 * nfeet
    # no contact: identity
    assert np.allclose(contact_nullspace(M, np.zeros((0, solo.nv))), np.eye(solo.nv))


@pytest.mark.parametrize("nfeet", [3, 4])
def test_support_consistent_torque_realizes_udot(solo, nfeet):
    q, v, rng = _state(solo, 20 + nfeet)
    feet = solo.profile.feet[:nfeet]
    Jc, gamma = _contact_rows(solo, feet)
    M, h, S = solo.M, solo.nle, solo.S
    Nc = contact_nullspace(M, Jc)
    # an arbitrary desired acceleration, and its contact-consistent version
    ud = rng.standard_normal(solo.nv)
    ud_c = ud - np.linalg.solve(M, Jc.T @ contact_inertia(M, Jc) @ (Jc @ ud + gamma))
    assert np.abs(Jc @ ud_c + gamma).max() < 1e-9
    for target in (ud, ud_c):
        out = support_consistent_torque(solo, Jc, target, gamma, full_output=True)
        tau = out.tau
        # the support-consistent equation of motion holds exactly
        lhs, rhs = Nc.T @ (M @ target + h), Nc.T @ S.T @ tau
        assert np.abs(lhs - rhs).max() < 1e-8, f"N_c^T(M u + h) - N_c^T S^T tau = {np.abs(lhs - rhs).max():.2e}"
        assert out.residual < 1e-8
        # forward simulation (KKT, numpy) with that torque
        ua, lam = _kkt(M, h, Jc, gamma, S, tau)
        assert np.abs(Nc @ ua - Nc @ target).max() < 1e-8, "N_c udot_sim != N_c udot_des"
        assert np.abs(Jc @ ua + gamma).max() < 1e-9
        assert np.abs(out.udot - ua).max() < 1e-8
        # and by Pinocchio's constrained forward dynamics
        pin.computeJointJacobians(solo.model, solo.data, q)
        a_pin = pin.forwardDynamics(solo.model, solo.data, q, v, S.T @ tau, Jc, gamma, 0.0)
        assert np.abs(a_pin - ua).max() < 1e-7, f"|a_pin - a_kkt| = {np.abs(a_pin - ua).max():.2e}"
        solo.update(q, v)
    # the contact-consistent target is met exactly (not just on the subspace)
    ua, _ = _kkt(M, h, Jc, gamma, S, support_consistent_torque(solo, Jc, ud_c))
    assert np.abs(ua - ud_c).max() < 1e-8, f"|udot_sim - udot_des| = {np.abs(ua - ud_c).max():.2e}"


def test_support_consistent_torque_family(solo):
    """tau* + Z tau0: same motion, different contact forces (internal forces)."""
    q, v, rng = _state(solo, 31)
    Jc, gamma = _contact_rows(solo, solo.profile.feet)
    M, h, S = solo.M, solo.nle, solo.S
    ud = rng.standard_normal(solo.nv)
    base = support_consistent_torque(solo, Jc, ud, gamma, full_output=True)
    k = base.nullspace.shape[1]
    assert k == solo.na - (solo.nv - Jc.shape[0]), f"nullspace dimension {k}"  # 12 - 6 = 6 with 4 feet
    t0 = rng.standard_normal(k)
    other = support_consistent_torque(solo, Jc, ud, gamma, tau0=t0, full_output=True)
    assert np.linalg.norm(other.tau - base.tau) > 0.1
    assert np.abs(other.udot - base.udot).max() < 1e-8
    assert np.linalg.norm(other.forces - base.forces) > 1e-3
    # tau0 given in joint space is projected onto the same family
    t0j = rng.standard_normal(solo.na)
    third = support_consistent_torque(solo, Jc, ud, gamma, tau0=t0j, full_output=True)
    assert np.abs(third.udot - base.udot).max() < 1e-8
    # tau* is the minimum-norm member
    assert np.linalg.norm(base.tau) <= min(np.linalg.norm(other.tau), np.linalg.norm(third.tau)) + 1e-12


@pytest.mark.parametrize("nfeet", [1, 2, 3, 4])
def test_constraint_forces_equal_kkt_multiplier(solo, nfeet):
    q, v, rng = _state(solo, 40 + nfeet)
    feet = solo.profile.feet[:nfeet]
    Jc, gamma = _contact_rows(solo, feet)
    M, h, S = solo.M, solo.nle, solo.S
    tau = rng.uniform(-1, 1, solo.na)
    F = constraint_forces(M, h, Jc, gamma, S, tau)
    ua, lam = _kkt(M, h, Jc, gamma, S, tau)
    # F is the force on the robot; the KKT multiplier of [M J^T; J 0] (= the textbook F_c) is -F
    assert np.abs(F + lam).max() < 1e-8, f"|F + lambda| = {np.abs(F + lam).max():.2e}"
    # textbook formula written out: F_c = Lambda_c (J_c M^-1 (S^T tau - b - g) + J-dot_c u)
    Fc_seed = contact_inertia(M, Jc) @ (Jc @ np.linalg.solve(M, S.T @ tau - solo.b - solo.g) + gamma)
    assert np.abs(Fc_seed + F).max() < 1e-8
    pin.computeJointJacobians(solo.model, solo.data, q)
    pin.forwardDynamics(solo.model, solo.data, q, v, S.T @ tau, Jc, gamma, 0.0)
    assert np.abs(solo.data.lambda_c - F).max() < 1e-7, "differs from Pinocchio's lambda_c"
    ud, F2 = constrained_acceleration(M, h, Jc, gamma, S, tau)
    assert np.abs(ud - ua).max() < 1e-8 and np.abs(F2 - F).max() < 1e-12


@pytest.mark.parametrize("nfeet", [1, 2, 4])
def test_impact(solo, nfeet):
    q, v, rng = _state(solo, 50 + nfeet)
    feet = solo.profile.feet[:nfeet]
    Jc, _ = _contact_rows(solo, feet)
    M = solo.M
    up, Eloss = impact(M, Jc, v)
    assert np.abs(Jc @ up).max() < 1e-10, f"|J_c u+| = {np.abs(Jc @ up).max():.2e}"
    du = up - v
    assert Eloss == pytest.approx(-0.5 * du @ M @ du, rel=1e-12, abs=1e-14)
    Lam = contact_inertia(M, Jc)
    rdot = Jc @ v
    assert Eloss == pytest.approx(-0.5 * rdot @ Lam @ rdot, rel=1e-9)
    dE = 0.5 * up @ M @ up - 0.5 * v @ M @ v
    assert Eloss == pytest.approx(dE, rel=1e-9), "E_loss is not the change of kinetic energy"
    assert Eloss < 0
    # Pinocchio's impulse dynamics (perfectly inelastic, r = 0)
    pin.computeJointJacobians(solo.model, solo.data, q)
    vp = pin.impulseDynamics(solo.model, solo.data, q, v, Jc, 0.0, 0.0)
    assert np.abs(vp - up).max() < 1e-8


def test_controllable_base_dofs(solo):
    _state(solo, 60)
    feet = solo.profile.feet
    expected = {1: 3, 2: 5, 3: 6, 4: 6}
    got = {}
    for k in (1, 2, 3, 4):
        Jc, _ = _contact_rows(solo, feet[:k])
        got[k] = controllable_base_dofs(Jc)
        assert actuator_constraints(Jc) == np.linalg.matrix_rank(Jc) - got[k]
    assert got == expected, f"rank(J_c,b) for 1..4 feet: {got}"
    # diagonal pair too (not only the front pair)
    Jc, _ = _contact_rows(solo, [feet[0], feet[3]])
    assert controllable_base_dofs(Jc) == 5
    # with 1-2 feet the torque cannot realise an arbitrary udot (residual > 0), with 3 it can
    rng = np.random.default_rng(3)
    ud = rng.standard_normal(solo.nv)
    for k, reachable in ((1, False), (2, False), (3, True)):
        Jc, gamma = _contact_rows(solo, feet[:k])
        out = support_consistent_torque(solo, Jc, ud, gamma, full_output=True)
        assert (out.residual < 1e-8) == reachable, f"{k} feet: residual {out.residual:.3g}"


# -------------------------------------------------------------------------------------------- OSC
def _shift_base(robot, q, dp, iters=30):
    """Move the base by dp (world) keeping its orientation and all four feet in place (Gauss-Newton)."""
    robot.update(q, np.zeros(robot.nv))
    feet = robot.profile.feet
    base = robot.profile.base_frame
    targets = [robot.frame_position(f).copy() for f in feet]
    Tb = robot.frame_placement(base).copy()
    pb, Rb = Tb.translation + dp, Tb.rotation.copy()
    for _ in range(iters):
        robot.update(q, np.zeros(robot.nv))
        T = robot.frame_placement(base)
        e = [pb - T.translation, pin.log3(Rb @ T.rotation.T)] + [t - robot.frame_position(f) for t, f in zip(targets, feet)]
        J = np.vstack([robot.frame_jacobian(base)] + [robot.frame_jacobian(f)[:3] for f in feet])
        q = robot.integrate(q, np.linalg.lstsq(J, np.concatenate(e), rcond=None)[0])
    assert np.linalg.norm(np.concatenate(e)) < 1e-9
    return q


def _three_stance_problem(robot, seed=70):
    """docs/theory.md §6.6 example: 3 stance feet, FL foot in swing; tasks: swing foot, base pose, posture.

    The base is shifted 3 cm back and 3 cm right (toward HR) so that the CoM lies inside the support
    triangle FR-HL-HR and the contact forces of the solution are well inside the friction cones.
    """
    rng = np.random.default_rng(seed)
    q = _shift_base(robot, robot.standing_configuration(), np.array([-0.03, -0.03, 0.0]))
    v = 0.05 * rng.standard_normal(robot.nv)
    robot.update(q, v)
    feet = robot.profile.feet
    contacts = [PointContact(f, robot, mu=robot.profile.friction, f_max=1e3) for f in feet[1:]]
    swing = FramePositionTask(feet[0], robot, name="swing", kp=400.0)
    p = robot.frame_position(feet[0]).copy()
    swing.set_target(p + [0.01, 0.0, 0.02], velocity=[0.05, 0, 0.2], acceleration=[0, 0, 1.0])
    base = FramePoseTask(robot.profile.base_frame, robot, name="base", kp=100.0)
    T = robot.frame_placement(robot.profile.base_frame).copy()
    T.translation = T.translation + [0.005, -0.005, 0.005]
    T.rotation = T.rotation @ pin.rpy.rpyToMatrix(0.02, -0.02, 0.01)
    base.set_target(T)
    posture = PostureTask(robot, kp=10.0, weight=0.5)
    posture.set_target(robot.joint_positions(q) + 0.1 * rng.uniform(-1, 1, robot.na))
    return q, v, contacts, swing, base, posture


def test_osc_priority_vs_equal(solo):
    q, v, contacts, swing, base, posture = _three_stance_problem(solo)
    pri = FloatingBaseOSC(solo, contacts, [swing, base, posture], mode="priority")
    eq = FloatingBaseOSC(solo, contacts, [swing, base, posture], mode="equal")
    rp, re_ = pri.compute(q, v), eq.compute(q, v)
    msg = f"priority residuals {rp.info['residuals']}, equal residuals {re_.info['residuals']}"
    for r in (rp, re_):
        assert r.info["contact_residual"] < 1e-9, msg
        assert r.info["torque_residual"] < 1e-8, msg
    # priority: the first task (and the second: 9 free DoF = 3 swing + 6 base) exactly
    assert rp.info["residuals"]["swing"] < 1e-8 and rp.info["residuals"]["base"] < 1e-8, msg
    assert rp.info["residuals"]["posture"] > 1e-2, msg
    # equal: the error is split over all the tasks
    assert re_.info["residuals"]["swing"] > 1e-3 and re_.info["residuals"]["base"] > 1e-3, msg
    assert re_.info["residuals"]["posture"] < rp.info["residuals"]["posture"], msg
    total = lambda r: sum(x * x for x in r.info["residuals"].values())  # noqa: E731
    assert total(re_) < total(rp), msg
    # both torques realise their udot in the hard-contact dynamics
    Jc, bc = pri.contact_rows()
    for r in (rp, re_):
        ua, _ = constrained_acceleration(solo.M, solo.nle, Jc, -bc, solo.S, r.tau)
        assert np.abs(ua - r.udot).max() < 1e-7
    # the textbook literal equal-priority form (contacts inside the stack) violates the contacts
    lit = FloatingBaseOSC(solo, contacts, [swing, base, posture], mode="equal", strict_contacts=False).compute()
    assert lit.info["contact_residual"] > 1e-4, f"literal stacked form: contact residual {lit.info['contact_residual']:.3g}"


def test_osc_min_torque_vs_min_force(solo):
    q, v, contacts, swing, base, posture = _three_stance_problem(solo, seed=71)
    a = FloatingBaseOSC(solo, contacts, [swing, base, posture], mode="priority", internal="min_torque").compute(q, v)
    b = FloatingBaseOSC(solo, contacts, [swing, base, posture], mode="priority", internal="min_force").compute(q, v)
    assert np.abs(a.udot - b.udot).max() < 1e-9
    Fa = np.concatenate(list(a.forces.values()))
    Fb = np.concatenate(list(b.forces.values()))
    assert np.linalg.norm(Fb) <= np.linalg.norm(Fa) + 1e-9
    assert np.linalg.norm(a.tau) <= np.linalg.norm(b.tau) + 1e-9


@pytest.mark.parametrize("mode", ["priority", "equal"])
def test_osc_matches_inverse_dynamics(solo, mode):
    """The same problem through InverseDynamics (HQP; no inequality binding): same udot and tau."""
    q, v, contacts, swing, base, posture = _three_stance_problem(solo, seed=72)
    osc = FloatingBaseOSC(solo, contacts, [swing, base, posture], mode=mode)
    r = osc.compute(q, v)
    levels = [[swing], [base], [posture]] if mode == "priority" else [[swing, base, posture]]
    stack = Stack(levels)
    stack.levels.append(Level("force_reg"))  # the force regularisation alone in a last level
    idf = InverseDynamics(solo, stack, contacts, backend="daqp", force_reg_level=len(levels))
    solo.update(q, v)
    res = idf.solve()
    assert res.status == "solved", res.culprit()
    limits = res.levels[1]
    assert limits.active == 0, f"{limits.active} inequalities binding"
    du = np.abs(res.udot - r.udot).max()
    dt = np.abs(res.tau - r.tau).max()
    F_id = np.concatenate([res.forces[c.name] for c in contacts])
    F_osc = np.concatenate([r.forces[c.name] for c in contacts])
    dF = np.abs(F_id - F_osc).max()
    msg = f"{mode}: |udot_ID - udot_OSC| = {du:.2e}, |tau_ID - tau_OSC| = {dt:.2e}, |F| diff {dF:.2e}"
    # (priority: the cascade's proximal term, 1e-10 toward the level above's solution on every level,
    # shifts udot by ~2e-6 and the forces by ~2e-6 N (1.7e-6 measured, of ~25 N) where the closed
    # form is exact)
    # equal: one weighted least-squares level, no cascade: 5.62e-09, 2.44e-10, 2.44e-09 measured
    # priority: 1.81e-06, 3.71e-07, 1.71e-06 measured
    bound = {"priority": (1e-5, 2e-6, 1e-5), "equal": (5e-8, 2.5e-9, 2.5e-8)}[mode]
    assert du < bound[0], msg
    assert dt < bound[1], msg
    assert dF < bound[2], msg


def test_bad_inputs(solo):
    _state(solo, 80)
    Jc, gamma = _contact_rows(solo, solo.profile.feet[:2])
    with pytest.raises(wbc.errors.InputError):
        contact_nullspace(solo.M, Jc[:, :-1])
    bad = Jc.copy()
    bad[0, 0] = np.nan
    with pytest.raises(wbc.errors.InputError):
        contact_nullspace(solo.M, bad)
    with pytest.raises(wbc.errors.InputError):
        support_consistent_torque(solo, Jc, np.zeros(3))
    with pytest.raises(wbc.errors.InputError):
        support_consistent_torque(solo, Jc, np.zeros(solo.nv), tau0=np.zeros(5))
    with pytest.raises(wbc.errors.ConfigError):
        FloatingBaseOSC(solo, [], [], mode="stacked")
