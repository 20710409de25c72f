"""RelativeFrameTask and MomentumTask against Pinocchio called here (issue 19, item 8).

For each task: the error against the placements (pin.framesForwardKinematics' oMf) or the momentum
(pin.computeCentroidalMomentum) computed here; the Jacobian against the rate of change of the
error / momentum by central finite differences along random velocities (and against
pin.computeFrameJacobian / pin.computeCentroidalMap); the drift J-dot v against the finite
difference of J(q) v along v (and pin.computeCentroidalMapTimeVariation); the rows a formulation
solves against the momentum rate pin.computeCentroidalMomentumTimeVariation gives for their
solution; and one IDK solve whose achieved momentum Pinocchio computes.

Finite differences: central, step h = 1e-6 (truncation O(h^2) ~ 1e-12, rounding ~1e-16 / h ~ 1e-10
of the quantities' scale); the finite-difference bounds are 5e-9 relative, measured 0.9e-10 to
4e-10: the truncation and rounding of the differences, not of the tasks, limit them (the values are
in the comments next to each bound; comparisons with a Pinocchio call are at rounding, ~1e-16).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.formulations.idk import IKSolver
from wbc.stack import Stack
from wbc.tasks import MomentumTask, PostureTask, RelativeFrameTask

H = 1e-6
FD_TOL = 5e-9  # relative to max(1, scale): measured <= 4e-10 (see each assertion's comment)

# (robot, frame A, frame B): a floating quadruped (two feet), a fixed arm (base -> tool), a humanoid
# (left hand relative to the right: both move with the torso)
PAIRS = [("solo12", "FL_FOOT", "HR_FOOT"), ("ur5", "base_link", "tool0"),
         ("talos", "gripper_right_base_link", "gripper_left_base_link")]


def _state(robot, rng, spread=0.3):
    q = robot.q0.copy() if not robot.floating_base else robot.standing_configuration()
    m = robot.model
    q = pin.integrate(m, q, spread * rng.standard_normal(robot.nv))
    v = rng.standard_normal(robot.nv)
    return q, v


def _oMf(robot, q, fid):
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    return d.oMf[fid].copy()


def _rel(robot, q, ida, idb):
    """(r_B - r_A) world-aligned, R_A^T R_B: the relative pose from Pinocchio's oMf."""
    Ta, Tb = _oMf(robot, q, ida), _oMf(robot, q, idb)
    return Tb.translation - Ta.translation, Ta.rotation.T @ Tb.rotation, Ta, Tb


@pytest.fixture(scope="module")
def robots():
    return {}


def _robot(robots, name):
    if name not in robots:
        robots[name] = wbc.load_robot(name)
    return robots[name]


@pytest.mark.slow
@pytest.mark.parametrize("name, fa, fb", PAIRS)
def test_relative_frame_error_against_pinocchio_placements(robots, name, fa, fb):
    """e = [offset* - (r_B - r_A); log3(R_A R* R_B^T)]: zero at the target taken from the robot, and
    at a target displaced by (dp, exp(dw)) in A's axes equal to what the placements say."""
    robot = _robot(robots, name)
    rng = np.random.default_rng(1)
    task = RelativeFrameTask(fa, fb, robot)
    ida, idb = robot.frame_id(fa), robot.frame_id(fb)
    worst0 = worst = 0.0
    for _ in range(5):
        q, v = _state(robot, rng)
        robot.update(q, v)
        off, Rab, Ta, Tb = _rel(robot, q, ida, idb)
        task.set_target(off, Rab)
        worst0 = max(worst0, float(np.abs(task.compute_error(robot)).max()))
        dp, dw = 0.05 * rng.standard_normal(3), 0.3 * rng.standard_normal(3)
        task.set_target(off + dp, Rab @ pin.exp3(dw))
        e = task.compute_error(robot).copy()
        # B's desired world orientation R_A R* = R_B exp(dw) (R* = R_A^T R_B exp(dw)): the error is
        # the world-axes rotation from R_B to it, R_B dw (a rotation vector in B's axes mapped to world)
        worst = max(worst, float(np.abs(e[:3] - dp).max()), float(np.abs(e[3:] - Tb.rotation @ dw).max()))
    msg = f"{name}: error at the robot's own relative pose {worst0:.1e}, vs the placements {worst:.1e}"
    print(msg)
    assert worst0 < 1e-12 and worst < 1e-12, msg  # seen 1.6e-16 to 4.4e-16 (rounding)


@pytest.mark.parametrize("name, fa, fb", PAIRS)
def test_relative_frame_jacobian_and_drift_by_finite_differences(robots, name, fa, fb):
    """d/dt (r_B - r_A) = J[:3] v and omega_B - omega_A = J[3:] v (the world-axes relative angular
    velocity, from d/dt (R_A^T R_B) by finite differences), and J-dot v = d/dt (J(q) v) along v;
    J also against pin.computeFrameJacobian(LOCAL_WORLD_ALIGNED) of the two frames."""
    robot = _robot(robots, name)
    m = robot.model
    d = m.createData()
    rng = np.random.default_rng(2)
    task = RelativeFrameTask(fa, fb, robot)
    ida, idb = robot.frame_id(fa), robot.frame_id(fb)
    ej = ev = ed = 0.0
    for _ in range(5):
        q, v = _state(robot, rng)
        robot.update(q, v)
        J = task.compute_jacobian(robot).copy()
        drift = task.compute_drift(robot).copy()
        Jp = (pin.computeFrameJacobian(m, d, q, idb, pin.LOCAL_WORLD_ALIGNED)
              - pin.computeFrameJacobian(m, d, q, ida, pin.LOCAL_WORLD_ALIGNED))
        ej = max(ej, float(np.abs(J - Jp).max()) / max(1.0, float(np.abs(Jp).max())))
        qp, qm = pin.integrate(m, q, H * v), pin.integrate(m, q, -H * v)
        (op, Rp, Tap, Tbp), (om, Rm, Tam, Tbm) = _rel(robot, qp, ida, idb), _rel(robot, qm, ida, idb)
        dpos = (op - om) / (2 * H)
        # R_A^T R_B moves as R_A^T [omega_B - omega_A]x R_B: omega_B - omega_A = R_A log3(Rm^T Rp) / 2h
        # mapped through R_B (rates of the relative rotation in B's axes, to world)
        Tb0 = _oMf(robot, q, idb)
        dw = Tb0.rotation @ pin.log3(Rm.T @ Rp) / (2 * H)
        rate = np.r_[dpos, dw]
        ev = max(ev, float(np.abs(J @ v - rate).max()) / max(1.0, float(np.abs(rate).max())))
        Jv = [(pin.computeFrameJacobian(m, d, qq, idb, pin.LOCAL_WORLD_ALIGNED)
               - pin.computeFrameJacobian(m, d, qq, ida, pin.LOCAL_WORLD_ALIGNED)) @ v for qq in (qp, qm)]
        fd = (Jv[0] - Jv[1]) / (2 * H)
        ed = max(ed, float(np.abs(drift - fd).max()) / max(1.0, float(np.abs(fd).max())))
    msg = f"{name}: J vs Pinocchio {ej:.1e}, J v vs d/dt relative pose {ev:.1e}, drift vs d/dt (J v) {ed:.1e}"
    print(msg)
    assert ej < 1e-12, msg  # seen 1.1e-16 to 2.8e-16
    assert ev < FD_TOL, msg  # seen 1.2e-10 to 1.8e-10
    assert ed < FD_TOL, msg  # seen 8.7e-11 to 1.7e-10


def _centroidal(robot, q, v):
    m = robot.model
    d = m.createData()
    pin.computeCentroidalMomentum(m, d, q, v)
    return d.hg.vector.copy()


@pytest.mark.parametrize("name", ["solo12", "talos", "ur5"])
def test_momentum_jacobian_drift_and_rows_against_pinocchio(robots, name):
    """J = A_g (pin.computeCentroidalMap), J v = h_g (pin.computeCentroidalMomentum), drift = A_g-dot v
    (pin.computeCentroidalMapTimeVariation and d/dt (A_g(q) v) by finite differences); the
    acceleration rows A_g udot = h-dot* + Kd (h* - h) - A_g-dot v, solved by least squares, give the
    momentum rate pin.computeCentroidalMomentumTimeVariation computes for that udot."""
    robot = _robot(robots, name)
    m = robot.model
    d = m.createData()
    rng = np.random.default_rng(3)
    task = MomentumTask(robot, kd=7.0)
    ej = eh = ed = efd = er = 0.0
    for _ in range(5):
        q, v = _state(robot, rng)
        robot.update(q, v)
        A = task.compute_jacobian(robot).copy()
        drift = task.compute_drift(robot).copy()
        assert np.all(task.compute_error(robot) == 0.0)  # momentum has no position error
        Ag = pin.computeCentroidalMap(m, m.createData(), q).copy()
        scale = max(1.0, float(np.abs(Ag).max()))
        ej = max(ej, float(np.abs(A - Ag).max()) / scale)
        hg = _centroidal(robot, q, v)
        eh = max(eh, float(np.abs(A @ v - hg).max()) / max(1.0, float(np.abs(hg).max())))
        d = m.createData()  # (a fresh Data for each Pinocchio call: no state carried between them)
        pin.computeCentroidalMapTimeVariation(m, d, q, v)
        dAv = d.dAg @ v
        ed = max(ed, float(np.abs(drift - dAv).max()) / max(1.0, float(np.abs(dAv).max())))
        fd = (pin.computeCentroidalMap(m, d, pin.integrate(m, q, H * v)) @ v
              - pin.computeCentroidalMap(m, d, pin.integrate(m, q, -H * v)) @ v) / (2 * H)
        efd = max(efd, float(np.abs(drift - fd).max()) / max(1.0, float(np.abs(fd).max())))
        target, rate = 5.0 * rng.standard_normal(6), rng.standard_normal(6)
        task.set_target(target, rate)
        Ar, b = task.acceleration_rows(robot, 1e-3)
        udot = np.linalg.lstsq(Ar, b, rcond=None)[0]
        d = m.createData()
        pin.computeCentroidalMomentumTimeVariation(m, d, q, v, udot)
        want = rate + 7.0 * (target - hg)
        got = d.dhg.vector
        if name != "ur5":  # a fixed base cannot make any momentum rate (rank A_g < 6 is fine there)
            er = max(er, float(np.abs(got - want).max()) / max(1.0, float(np.abs(want).max())))
    msg = (f"{name}: A_g {ej:.1e}, h_g {eh:.1e}, drift vs dAg v {ed:.1e}, vs finite differences {efd:.1e}, "
           f"momentum rate of the rows' solution {er:.1e}")
    print(msg)
    assert ej < 1e-12 and eh < 1e-12, msg  # seen 0 and 5.8e-16 to 7.9e-16
    assert ed < 1e-10, msg  # seen 1.4e-15 to 5.7e-15 (rounding)
    assert efd < FD_TOL, msg  # seen 1.3e-10 to 4.0e-10
    assert er < 1e-9, msg  # seen 0 to 2.6e-14 (rounding)


def test_momentum_task_in_idk_reaches_its_momentum():
    """IDK, level 0 = a momentum target h* (all six rows), level 1 = posture: the solved qdot has
    pin.computeCentroidalMomentum(q, qdot) = h* (solo12: 18 velocities, 6 rows)."""
    robot = wbc.load_robot("solo12")
    rng = np.random.default_rng(4)
    q, _ = _state(robot, rng, 0.1)
    robot.update(q, np.zeros(robot.nv))
    task = MomentumTask(robot)
    target = np.array([0.3, -0.2, 0.1, 0.02, -0.01, 0.03])  # kg m/s, kg m^2/s
    task.set_target(target)
    res = IKSolver(robot, Stack([[task], [PostureTask(robot)]]), limits=False).solve(1e-3)
    assert res.status == "solved", res.message
    h = _centroidal(robot, q, res.qdot)
    err = float(np.abs(h - target).max())
    print(f"IDK momentum error {err:.1e}")
    assert err < 3e-8, f"momentum {h} vs target {target}: {err:.1e}"  # seen 3.5e-9 (the solver's tolerance)
