"""The certificate from the model (wbc/certificate.py, issue 19 items 1 and 9).

Every reference here is computed in the test from Pinocchio (``pin.rnea``, ``pin.crba``,
``pin.getFrameJacobian`` on a Data of the test's own), the model's limits, or a hand-built conflict:

* an airborne solo12 (no contact, a CoM task) and a ur5 without contacts (torque limits): whenever the
  status is "solved", the equations of motion hold against ``pin.rnea`` and the torques are within
  the limits; when they do not (the no-contact physics rows that a plan leaves empty), the status is
  not "solved" and the message names the broken equation;
* a solution corrupted after the solve (one row of the plan zeroed, the answer nudged) is refused;
* the kernel's certificate equals the Python reference (``WBC_KERNEL=0``) to 1e-9;
* a soft level in conflict with the level above is reported "optimal, not met" with its violation.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc import certificate as _certificate_mod
from wbc.certificate import DynamicsCertifier, KinematicsCertifier
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, FramePoseTask, PostureTask
from wbc.tasks.base import Constraint, Task
from wbc.tasks.contact import Contact6D, PointContact

_ROBOTS: dict = {}


def robot(name: str) -> wbc.RobotModel:
    if name not in _ROBOTS:
        _ROBOTS[name] = wbc.load_robot(name)
    return _ROBOTS[name]


def _rnea_residual(r, q, v, res, contacts=()) -> np.ndarray:
    """M u-dot + h - S^T tau - J_f^T F from Pinocchio calls on a Data of the test's own."""
    d = r.model.createData()
    tau_full = pin.rnea(r.model, d, q, v, res.udot)  # = M u-dot + h
    rhs = np.concatenate([np.zeros(r.nb), res.tau])
    pin.computeJointJacobians(r.model, d, q)
    pin.updateFramePlacements(r.model, d)
    for c in contacts:
        name = c.name
        J = pin.getFrameJacobian(r.model, d, c.frame_id, pin.LOCAL_WORLD_ALIGNED)
        F = res.forces[name]
        if isinstance(c, Contact6D):
            R = d.oMf[c.frame_id].rotation
            for k, corner in enumerate(c.corners):
                p = R @ corner
                Jc = J[:3] - pin.skew(p) @ J[3:]
                rhs = rhs + Jc.T @ F[3 * k:3 * k + 3]
        else:
            rhs = rhs + J[:3].T @ F
    return tau_full - rhs


def _airborne_solo12(eliminate_tau: bool):
    r = robot("solo12")
    q, v = r.standing_configuration(), np.zeros(r.nv)
    q[2] += 0.3
    r.update(q, v)
    com = ComTask(r, kp=50.0)
    com.set_target(r.com + np.array([0.05, 0.0, 0.02]))
    idf = InverseDynamics(r, Stack([[com, PostureTask(r, kp=10.0, weight=1e-3)]]), [], eliminate_tau=eliminate_tau)
    return r, q, v, idf.solve()


@pytest.mark.parametrize("eliminate_tau", [True, False])
def test_airborne_solo12_is_certified_against_rnea(eliminate_tau):
    """No contact, a CoM task: the base rows of the equations of motion must hold (on main a6e6e06 the
    physics rows are left empty without contacts: "solved" with |M[:6] u-dot + h[:6]| = 27 N here)."""
    r, q, v, res = _airborne_solo12(eliminate_tau)
    resid = _rnea_residual(r, q, v, res)
    cert = res.certificate
    assert cert is not None and "equations_of_motion_base" in cert
    # the certificate's residual is the model's: it equals the one from pin.rnea (rounding, measured 4e-15)
    assert abs(cert["equations_of_motion_base"] - float(np.abs(resid[:6]).max())) <= 1e-9
    if res.status == "solved":  # (the certificate's own tolerance: hard_tol + 1e-9 scale)
        assert float(np.abs(resid).max()) <= 1e-5 * (1.0 + float(np.abs(r.nle).max()))
    else:  # the plan's rows are not the model's: refused, naming the broken equation
        assert not cert.holds
        assert "equations of motion on the base rows" in res.message, res.message
        assert float(np.abs(resid[:6]).max()) > 1.0  # (measured 27 N on a6e6e06)


@pytest.mark.parametrize("eliminate_tau", [True, False])
def test_ur5_without_contacts_respects_torque_limits_or_says_so(eliminate_tau):
    """A pose task 0.3 m away at kp 1e4: the torque limits bind. On main a6e6e06 the no-contact limit
    rows are 0 <= 0 <= 0 and the answer was "solved" at 65x the limits (eliminated tau) or with the
    equations of motion off by 9.7e3 N m (tau held at 0)."""
    r = robot("ur5")
    q, v = r.q0.copy(), np.zeros(r.nv)
    r.update(q, v)
    t = FramePoseTask("tool0", r, kp=1e4)
    T = r.frame_placement("tool0").copy()
    T.translation += np.array([0.3, 0.0, 0.0])
    t.set_target(T)
    res = InverseDynamics(r, Stack([[t]]), [], eliminate_tau=eliminate_tau).solve()
    resid = _rnea_residual(r, q, v, res)
    over = float((np.abs(res.tau) - r.tau_limit).max())
    if res.status == "solved":
        assert float(np.abs(resid).max()) <= 1e-5 * (1.0 + float(np.abs(r.nle).max()))
        assert over <= 1e-5
    else:
        assert not res.certificate.holds
        assert ("torque limits" in res.message) or ("equations of motion" in res.message), res.message
        assert over > 1.0 or float(np.abs(resid).max()) > 1.0


def _solo12_stance():
    r = robot("solo12")
    q, v = r.standing_configuration(), np.zeros(r.nv)
    rng = np.random.default_rng(3)
    v = 0.3 * rng.standard_normal(r.nv)
    r.update(q, v)
    com = ComTask(r, kp=50.0)
    com.set_target(r.com + np.array([0.01, 0.0, 0.0]))
    cs = [PointContact(f, r, mu=0.7, kd=2.0) for f in r.profile.feet]
    idf = InverseDynamics(r, Stack([[com, PostureTask(r, kp=10.0, weight=1e-3)]]), cs)
    return r, q, v, cs, idf


def test_stance_solution_holds_its_certificate_against_rnea():
    r, q, v, cs, idf = _solo12_stance()
    res = idf.solve()
    assert res.status == "solved", res.message
    resid = _rnea_residual(r, q, v, res, cs)
    # rounding (the cascade holds the physics rows to DAQP's 1e-9): measured 2.5e-14 N
    assert float(np.abs(resid).max()) <= 1e-12 * (1.0 + float(np.abs(r.nle).max()))
    cert = res.certificate
    # a foot at zero force sits on the cone's apex: margin 0 to rounding (measured -8.9e-15 N)
    assert cert.holds and cert["friction_cone"] >= -1e-12 and cert["torque_limit"] > 0
    assert abs(cert["equations_of_motion_base"] - float(np.abs(resid[:6]).max())) <= 1e-9


def test_a_corrupted_row_is_caught():
    """Zero the plan's dynamics rows after the fill (the class of bug of issue 19 item 1): the QP meets
    its (empty) rows, the certificate refuses the answer and names the equations of motion."""
    r, q, v, cs, idf = _solo12_stance()
    idf.solve()  # compiles
    plan = idf.plan
    from wbc import plan as plan_mod

    orig = plan_mod.fill

    def broken_fill(p, robot_, dt):
        orig(p, robot_, dt)
        p.G[p.dyn.dynamics] = 0.0
        p.lo[p.dyn.dynamics] = 0.0
        p.hi[p.dyn.dynamics] = 0.0

    import wbc.formulations.base as base_mod

    base_mod.fill = broken_fill
    try:
        r.update(q, v)
        res = idf.solve()
    finally:
        base_mod.fill = orig
    assert plan.dyn.dynamics.stop > plan.dyn.dynamics.start
    assert res.status == "failed"
    assert "equations of motion on the base rows" in res.message, res.message


def test_a_nudged_answer_is_caught_by_name():
    """Each check fails by name on an answer moved off the model's equations (in the units stated)."""
    r, q, v, cs, idf = _solo12_stance()
    res = idf.solve()
    c = idf._certifier(idf.plan)
    x, tau = res.x.copy(), res.tau.copy()
    for use_kernel in (False, True):
        cert = DynamicsCertifier(r, cs, torque_limits=True, joint_limits=None, atol=1e-5, use_kernel=use_kernel)
        assert cert.certify(x, tau, 1e-3).holds
        bad = x.copy()
        bad[0] += 1.0  # 1 m/s^2 of base acceleration: m * 1 = 2.5 N off on the base rows
        got = cert.certify(bad, tau, 1e-3)
        assert "equations_of_motion_base" in got.failed() and "contact_acceleration" in got.failed()
        bad = x.copy()
        bad[r.nv + 2] = -5.0  # a foot pulling the ground
        assert "normal_force" in cert.certify(bad, tau, 1e-3).failed()
        t2 = tau.copy()
        t2[0] = 10 * r.tau_limit[0]
        assert "torque_limit" in cert.certify(x, t2, 1e-3).failed()
    del c


@pytest.mark.skipif(_certificate_mod._kernel is None, reason="wbc._kernel is not built")
@pytest.mark.parametrize("name", ["solo12", "talos"])
def test_kernel_certificate_equals_python_reference(name):
    r = robot(name)
    rng = np.random.default_rng(7)
    q = r.standing_configuration()
    if name == "talos":
        cs = [Contact6D(f, r, kd=1.0) for f in ("left_sole_link", "right_sole_link")]
    else:
        cs = [PointContact(f, r, mu=0.7, kd=2.0, kp=30.0) for f in r.profile.feet]
    from wbc.tasks.limits import JointLimits

    jl = JointLimits(r)
    worst = 0.0
    for _ in range(5):
        qq = q.copy()
        qq[7:] += 0.1 * rng.standard_normal(r.na)
        v = 0.5 * rng.standard_normal(r.nv)
        r.update(qq, v)
        for c in cs:
            c.weight = float(rng.uniform(0.2, 1.0))
            if isinstance(c, PointContact):
                c.anchor[:] = r.frame_position(c.frame_id) + 0.01 * rng.standard_normal(3)
        nF = sum(c.nf for c in cs)
        x = rng.standard_normal(r.nv + nF) * 3.0
        tau = rng.standard_normal(r.na) * 20.0
        a = DynamicsCertifier(r, cs, torque_limits=True, joint_limits=jl, atol=1e-5, use_kernel=True)
        b = DynamicsCertifier(r, cs, torque_limits=True, joint_limits=jl, atol=1e-5, use_kernel=False)
        ca, cb = a.certify(x, tau, 1e-3), b.certify(x, tau, 1e-3)
        assert [c.name for c in ca.checks] == [c.name for c in cb.checks]
        d = np.abs(ca.data - cb.data) / (1.0 + np.abs(cb.data))
        worst = max(worst, float(d.max()))
        assert ca.failed() == cb.failed()
    assert worst <= 1e-9, worst  # (measured 1e-15)


@pytest.mark.skipif(_certificate_mod._kernel is None, reason="wbc._kernel is not built")
def test_kernel_kinematic_certificate_equals_python_reference():
    r = robot("ur5")
    rng = np.random.default_rng(2)
    s = IKSolver(r, Stack([[PostureTask(r)]]))
    for _ in range(5):
        q = np.clip(r.q0 + rng.standard_normal(r.nq), r.q_lower, r.q_upper)
        r.update(q, np.zeros(r.nv))
        x = 4.0 * rng.standard_normal(r.nv)
        a = KinematicsCertifier(r, s.hard, atol=1e-5, use_kernel=True).certify(x, 1e-2)
        b = KinematicsCertifier(r, s.hard, atol=1e-5, use_kernel=False).certify(x, 1e-2)
        assert np.abs(a.data - b.data).max() <= 1e-9
        # against the model's limits directly
        p = q + x * 1e-2
        m = np.minimum(p - np.minimum(r.q_lower, q), np.maximum(r.q_upper, q) - p)
        assert abs(a["joint_limit"] - m.min()) <= 1e-12
        assert abs(a["joint_velocity_limit"] - (r.v_limit - np.abs(x)).min()) <= 1e-12


def test_idk_answers_hold_their_joint_limits():
    r = robot("ur5")
    q = r.q0.copy()
    q[1] = r.q_upper[1] - 1e-3  # near a limit, pushed towards it
    r.update(q, np.zeros(r.nv))
    post = PostureTask(r, gain=50.0)
    tgt = r.joint_positions(q).copy()
    tgt[1] = r.q_upper[1] + 1.0
    post.set_target(tgt)
    res = IKSolver(r, Stack([[post]])).solve(1e-2)
    assert res.status == "solved", res.message
    assert res.certificate.holds
    assert q[1] + res.qdot[1] * 1e-2 <= r.q_upper[1] + 1e-9


# ------------------------------------------------------------------------------ met or merely optimal
class _JointVelocity(Task):
    """qdot_j = value (a velocity task on one joint, gain 0)."""

    def __init__(self, r, j, value):
        super().__init__(f"qdot{j}", 1, gain=0.0)
        self.j, self.value = j, value
        self.v_ref = np.array([value])

    def compute_error(self, robot):
        return np.zeros(1)

    def compute_jacobian(self, robot):
        J = np.zeros((1, robot.nv))
        J[0, self.j] = 1.0
        return J

    def compute_drift(self, robot):
        return np.zeros(1)


class _Below(Constraint):
    """qdot_j <= bound."""

    def __init__(self, j, bound):
        super().__init__(f"qdot{j}_below")
        self.j, self.bound = j, bound

    def velocity_bounds(self, robot, dt):
        C = np.zeros((1, robot.nv))
        C[0, self.j] = 1.0
        return C, np.array([-1e3]), np.array([self.bound])

    def acceleration_bounds(self, robot, dt):
        return self.velocity_bounds(robot, dt)


def test_soft_level_in_conflict_is_optimal_not_met():
    """Level 0 asks qdot_0 = 1 rad/s, level 1 bounds qdot_0 <= 0: the optimum keeps level 0 and
    violates level 1 by 1 rad/s. The status stays "solved"; level 1 is "optimal, not met" (on main
    a6e6e06 it was "ok" and culprit() empty)."""
    r = robot("ur5")
    r.update(r.q0, np.zeros(r.nv))
    hold = PostureTask(r, weight=1e-6)
    stack = Stack([[_JointVelocity(r, 0, 1.0)], [hold]])
    stack.levels[1].constraints.append(_Below(0, 0.0))
    res = IKSolver(r, stack, limits=False).solve(1e-2)
    assert res.status == "solved"
    assert abs(res.qdot[0] - 1.0) <= 1e-6
    reps = {rep.name: rep for rep in res.levels}
    top, low = res.levels[0], res.levels[1]
    assert top.met and top.state == "met"
    assert not low.met and low.state == "optimal, not met"
    assert abs(low.violation - 1.0) <= 1e-6  # (measured 1.0: qdot_0 - 0)
    assert low.name in res.unmet_levels and top.name not in res.unmet_levels
    msg = res.culprit()
    assert "optimal, not met" in msg and repr(low.name) in msg, msg
    del reps


def test_levels_that_hold_are_met():
    r = robot("ur5")
    r.update(r.q0, np.zeros(r.nv))
    stack = Stack([[_JointVelocity(r, 0, 0.5)], [_JointVelocity(r, 1, -0.2)]])
    res = IKSolver(r, stack).solve(1e-2)
    assert res.status == "solved"
    assert res.unmet_levels == [] and res.culprit() == ""
    assert all(rep.met for rep in res.levels)


# ------------------------------------------------------------------------------ the other formulations
@pytest.mark.parametrize("nfeet", [4, 2])
def test_floating_base_osc_certified_against_rnea(nfeet):
    """FloatingBaseOSC enforces no inequality; its (u-dot, tau, F) must still meet the equations of
    motion. With 2 point feet a CoM acceleration is not reachable (torque_residual 1.97): on main
    a6e6e06 that answer was "solved" with the base rows off by ~1.9 N; now it is "failed", named."""
    from wbc.control_laws.floating_base import FloatingBaseOSC

    r = robot("solo12")
    q, v = r.standing_configuration(), 0.2 * np.ones(r.nv)
    r.update(q, v)
    cs = [PointContact(f, r) for f in r.profile.feet[:nfeet]]
    com = ComTask(r, kp=50.0)
    com.set_target(r.com + np.array([0.02, 0.0, 0.0]))
    res = FloatingBaseOSC(r, cs, [[com], [PostureTask(r, kp=10.0)]], mode="priority").compute()
    resid = _rnea_residual(r, q, v, res, cs)
    assert abs(res.certificate["equations_of_motion_base"] - float(np.abs(resid[:6]).max())) <= 1e-9
    if nfeet == 4:
        # rounding: measured 1.2e-14 N
        assert res.status == "solved" and float(np.abs(resid).max()) <= 1e-12 * (1.0 + float(np.abs(r.nle).max()))
    else:
        assert float(np.abs(resid[:6]).max()) > 0.5  # (measured 1.75 N)
        assert res.status == "failed" and "equations of motion on the base rows" in res.message


def test_multi_objective_osc_certificate_is_rnea():
    from wbc.formulations.multi_objective import MultiObjectiveOSC

    r = robot("ur5")
    q, v = r.q0.copy(), 0.3 * np.ones(r.nv)
    r.update(q, v)
    t = FramePoseTask("tool0", r, kp=100.0)
    t.set_target(r.frame_placement("tool0"))
    for mode in ("priority", "equal"):
        res = MultiObjectiveOSC(r, Stack([[t], [PostureTask(r, kp=5.0)]]), mode).solve()
        resid = pin.rnea(r.model, r.model.createData(), q, v, res.udot) - res.tau
        assert res.status == "solved" and res.certificate.holds
        bound = 1e-12 * (1.0 + float(np.abs(r.nle).max()))  # rounding (tau = M u-dot + nle)
        assert float(np.abs(resid).max()) <= bound and res.certificate["equations_of_motion_joints"] <= bound
        assert "torque_limit" in res.certificate  # reported (the controller clips), not required


def test_mobile_manipulator_certifies_its_rolling_constraint():
    from wbc.systems.mobile_manipulator import MobileManipulatorIK, build_mobile_manipulator

    r = build_mobile_manipulator("3link")
    r.update(r.q0, np.zeros(r.nv))
    from wbc.tasks import FramePositionTask

    ee = FramePositionTask(r.ee_frame, r, gain=2.0, target=r.frame_position(r.ee_frame) + np.array([0.0, 1.5, 0.0]))
    ik = MobileManipulatorIK(r, Stack([[ee]]))
    res = ik.solve(0.01)
    th = float(r.q[2])
    lateral = -np.sin(th) * res.qdot[0] + np.cos(th) * res.qdot[1]  # by hand: the wheels' sideways speed
    assert res.status == "solved" and res.certificate.holds
    assert abs(res.certificate["rolling_constraint"] - abs(lateral)) <= 1e-15
    assert abs(lateral) <= 2e-9  # (measured 0: the sideways target is reached by the arm and a turn)
    # a slipping answer fails by name
    bad = res.qdot.copy()
    bad[1] += 0.1
    cert = ik._certifier(ik.plan).certify(bad, 0.01)
    assert cert.failed() == ["rolling_constraint"]


def test_actuated_inverse_dynamics_certificate_is_rnea():
    """ActuatedInverseDynamics with B = S^T on ur5: its (u-dot, u) meet M u-dot + h = B u against
    ``pin.rnea`` and the input bounds; a u pushed past its bound fails by name."""
    from wbc.formulations.actuated import ActuatedInverseDynamics, joint_map

    r = robot("ur5")
    q, v = r.q0.copy(), 0.2 * np.ones(r.nv)
    r.update(q, v)
    t = FramePoseTask("tool0", r, kp=50.0)
    t.set_target(r.frame_placement("tool0"))
    aid = ActuatedInverseDynamics(r, Stack([[t]]), joint_map(r), -r.tau_limit, r.tau_limit)
    res = aid.solve(1e-3)
    resid = pin.rnea(r.model, r.model.createData(), q, v, res.udot) - res.values["u"]
    assert res.status == "solved" and res.certificate.holds, res.message
    assert float(np.abs(resid).max()) <= 1e-11  # (measured 1.7e-13)
    assert abs(res.certificate["equations_of_motion_joints"] - float(np.abs(resid).max())) <= 1e-9
    u = res.values["u"].copy()
    u[0] = 2 * r.tau_limit[0]
    assert "input_bounds" in aid.certificate(res.udot, u).failed()
