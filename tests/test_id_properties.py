"""Every "solved" answer holds against the model, whatever the contact set (issue 19, item 2).

Hypothesis draws formulation (IDK, inverse dynamics) x robot (ur5 arm, solo12 quadruped, talos
humanoid) x contact set (a random subset of the feet, none included) x options (``eliminate_tau``,
``torque_limits``, ``joint_limits``) x random states and targets, and checks each answer whose status
is "solved" against Pinocchio called here on a fresh ``pin.Data`` (never against wbc's own rows):

* inverse dynamics (docs/theory.md §5): the equations of motion on all nv rows,
  ``rnea(q, v, u-dot) = S^T tau + sum_c J_c^T F_c`` (J_c from ``computeFrameJacobian``; a sole's
  corner Jacobians ``J_lin - [R c_j]x J_ang``); the contact accelerations, the classical acceleration
  of each contact frame at (q, v, u-dot), zero (``getFrameClassicalAcceleration``: J_c u-dot +
  J-dot_c v); each force inside its friction cone ``|f_t| <= mu f_n`` (the solver's pyramid is
  inscribed in it) with ``f_n`` within its bounds; ``|tau| <= tau_max`` where torque limits are on;
  the next position ``q + v dt + 1/2 u-dot dt^2`` within the model's joint range where joint limits
  are on;
* IDK (docs/theory.md §3): ``q + q-dot dt`` within the joint range and ``|q-dot| <= v_max`` where the
  limits are on; without limits, the top task (one frame position, 3 rows on a 6-dof arm) is met:
  ``J q-dot = K (p* - p)``.

Without torque and joint limits the hard rows of these problems are always feasible, so such an
example must be "solved"; with limits a non-"solved" status is allowed (a state whose limits
conflict) and its answer is not checked. Runs with the project's fixed seed
(``--hypothesis-seed=0``): 300 examples in all (IDK 100, inverse dynamics 200), 12-38 s on the
shared 2-core machine (its load varies), both fill paths (``WBC_KERNEL=0`` too).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import wbc
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, FramePositionTask, PostureTask
from wbc.tasks.contact import Contact6D, PointContact

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
DT_ID, DT_IK = 1e-3, 1e-2
ROBOTS = ("ur5", "solo12", "talos")
EE = {"ur5": "tool0", "solo12": "FL_FOOT", "talos": "gripper_left_joint"}
SOLES = ("left_sole_link", "right_sole_link")
_LOADED: dict[str, wbc.RobotModel] = {}


def _robot(name: str) -> wbc.RobotModel:
    """Each robot loaded once per module."""
    if name not in _LOADED:
        _LOADED[name] = wbc.load_robot(name)
    return _LOADED[name]


def _examples(n: int):
    """``n`` examples, drawn from the project's fixed seed (``--hypothesis-seed=0`` in pyproject's
    addopts) and no example database (a run replays nothing of an earlier one)."""
    return settings(max_examples=n, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


def _joint_range(robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q index, lower, upper) of the joint coordinates with a finite range (Pinocchio's model)."""
    qoff = 7 if robot.floating_base else 0
    lo, hi = robot.model.lowerPositionLimit[qoff:], robot.model.upperPositionLimit[qoff:]
    keep = np.flatnonzero(np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 1e3))
    return qoff + keep, lo[keep], hi[keep]


def _state(robot, rng) -> tuple[np.ndarray, np.ndarray]:
    """A state inside the joint range (5% margins) with a moderate velocity; a floating base stands
    at its nominal posture, perturbed, with its base tilted by up to ~0.1 rad."""
    q = robot.standing_configuration() if robot.floating_base else robot.q0.copy()
    idx, lo, hi = _joint_range(robot)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    q[idx] = np.clip(q[idx] + 0.3 * rng.standard_normal(idx.size), mid - 0.95 * half, mid + 0.95 * half)
    if robot.floating_base:
        q[:3] += 0.02 * rng.standard_normal(3)
        q[3:7] = pin.Quaternion(pin.exp3(0.1 * rng.standard_normal(3))).coeffs()
    return q, 0.2 * rng.standard_normal(robot.nv)


def _contacts(robot, mask: int) -> list:
    """The subset ``mask`` (bits) of the robot's feet as contacts, without Baumgarte terms (kp = kd =
    0: the contact rows then say exactly J_c u-dot + J-dot_c v = 0)."""
    if robot.name == "talos":
        return [Contact6D(f, robot, mu=0.6) for i, f in enumerate(SOLES) if mask >> i & 1]
    if robot.name == "solo12":
        return [PointContact(f, robot, mu=0.7) for i, f in enumerate(robot.profile.feet) if mask >> i & 1]
    return []


# ------------------------------------------------------------------------- independent checks
def _contact_jacobians(model, data, q, c) -> np.ndarray:
    """The Jacobian (nf x nv) that maps u-dot / v to the velocities of the points a contact's forces
    act at: a point's origin (LWA linear rows); a sole's 4 corners, v_j = v + w x r_j with r_j the
    corner in world axes, so J_j = J_lin - [r_j]x J_ang."""
    J = pin.computeFrameJacobian(model, data, q, c.frame_id, LWA)
    if isinstance(c, PointContact):
        return J[:3]
    R = data.oMf[c.frame_id].rotation  # computeFrameJacobian updated the frame's placement
    return np.vstack([J[:3] - pin.skew(R @ corner) @ J[3:] for corner in c.corners])


def _check_inverse_dynamics(robot, q, v, res, contacts, torque_limits, joint_limits) -> None:
    model = robot.model
    data = model.createData()
    udot, tau = res.udot, res.tau
    tau_full = np.concatenate([np.zeros(robot.nb), tau])
    # equations of motion, all nv rows: M u-dot + h = S^T tau + sum J_c^T F_c
    lhs = pin.rnea(model, data, q, v, udot)
    rhs = tau_full.copy()
    for c in contacts:
        rhs += _contact_jacobians(model, data, q, c).T @ res.forces[c.name]
    scale = 1.0 + np.abs(pin.crba(model, data, q)).max() * (1.0 + np.abs(udot).max())
    # measured at most 1.4e-12 relative to |M| |u-dot| (300 draws, all robots and forms)
    assert np.abs(lhs - rhs).max() <= 1e-11 * scale, ("equations of motion", np.abs(lhs - rhs).max(), scale)
    # contact accelerations: the classical acceleration of each contact frame at (q, v, u-dot) is zero
    pin.forwardKinematics(model, data, q, v, udot)
    pin.updateFramePlacements(model, data)
    for c in contacts:
        a = pin.getFrameClassicalAcceleration(model, data, c.frame_id, LWA).vector
        a = a[:3] if isinstance(c, PointContact) else a
        # measured at most 2.5e-14 relative to |u-dot| (300 draws)
        assert np.abs(a).max() <= 5e-13 * (1.0 + np.abs(udot).max()), (c.name, a)
        _check_friction(robot, c, res.forces[c.name])
    if torque_limits:  # measured overshoot at most 8.3e-14 relative (300 draws)
        assert np.all(np.abs(tau) <= robot.tau_limit * (1 + 1e-12)), np.max(np.abs(tau) / robot.tau_limit)
    if joint_limits:  # the next step's position inside the joint range (measured: never outside)
        idx, lo, hi = _joint_range(robot)
        vi, ai = v[_vidx(robot, idx)], udot[_vidx(robot, idx)]
        q_next = q[idx] + vi * DT_ID + 0.5 * ai * DT_ID ** 2
        assert np.all(q_next >= lo - 1e-12) and np.all(q_next <= hi + 1e-12)


def _vidx(robot, idx: np.ndarray) -> np.ndarray:
    """The velocity indices of joint coordinates ``idx`` (revolute and prismatic joints: one each)."""
    return idx - (7 if robot.floating_base else 0) + robot.nb


def _check_friction(robot, c, F: np.ndarray) -> None:
    """Each force (a point's, or a sole's corners') in its friction cone about the contact normal, its
    normal component within the contact's bounds (a sole's shared over its 4 corners)."""
    if isinstance(c, PointContact):
        forces, n, fmin, fmax = F.reshape(1, 3), c.normal, c.f_min, c.f_max
    else:
        forces, n = F.reshape(4, 3), robot.frame_placement(c.frame_id).rotation[:, 2]
        fmin, fmax = c.f_min / 4, c.f_max / 4
    for f in forces:
        fn = float(f @ n)
        ft = np.linalg.norm(f - fn * n)
        # measured at most 1.9e-10 N below f_min, and 3.3e-7 N outside the cone (a sole's corner at
        # the pyramid's apex, f_n ~ 1e-12, on the Python path; 2.7e-10 elsewhere): the back end
        # holds hard rows to its accuracy, which "solved" bounds by hard_tol = 1e-5
        assert fn >= fmin - 3e-9 and fn <= c.weight * fmax + 3e-9, (c.name, fn)
        assert ft <= c.mu * fn + 3e-6, (c.name, ft, c.mu * fn)


def _check_idk(robot, q, qdot, limits, ee, gain) -> None:
    """With limits: ``q + q-dot dt`` in the joint range, ``|q-dot| <= v_max`` on the joints. Without:
    the top task met, ``J q-dot = K (p* - p)`` (J from Pinocchio; no limit can hold it back)."""
    if limits:
        idx, lo, hi = _joint_range(robot)
        q_next = q[idx] + qdot[_vidx(robot, idx)] * DT_IK
        assert np.all(q_next >= lo - 1e-12) and np.all(q_next <= hi + 1e-12)  # (measured: never outside)
        vmax = robot.model.velocityLimit[robot.nb:]
        # measured at most 2.4e-14 rad/s over (100 draws)
        assert np.all(np.abs(qdot[robot.nb:]) <= vmax * (1 + 1e-12)), np.max(np.abs(qdot[robot.nb:]) / vmax)
        return
    data = robot.model.createData()
    J = pin.computeFrameJacobian(robot.model, data, q, ee.frame_id, LWA)[:3]
    e = ee.target - data.oMf[ee.frame_id].translation
    # measured at most 2.2e-9 relative (the 1e-6 damping tie-break and the cascade's hold band)
    assert np.abs(J @ qdot - gain * e).max() <= 2e-8 * (1.0 + np.abs(gain * e).max())


# ------------------------------------------------------------------------------------ properties
@pytest.mark.slow
@_examples(200)
@given(name=st.sampled_from(ROBOTS), contact_mask=st.integers(0, 15), eliminate_tau=st.booleans(),
       torque_limits=st.booleans(), joint_limits=st.booleans(), priority=st.booleans(),
       seed=st.integers(0, 2 ** 32 - 1))
def test_inverse_dynamics_solved_holds_against_pinocchio(name, contact_mask, eliminate_tau, torque_limits,
                                                         joint_limits, priority, seed):
    robot = _robot(name)
    rng = np.random.default_rng(seed)
    q, v = _state(robot, rng)
    robot.update(q, v)
    contacts = _contacts(robot, contact_mask)
    if robot.floating_base:
        top = ComTask(robot, kp=float(rng.uniform(10, 200)))
        top.set_target(robot.com + 0.1 * rng.standard_normal(3))
    else:
        top = FramePositionTask(EE[name], robot, kp=float(rng.uniform(10, 500)))
        top.set_target(robot.frame_position(EE[name]) + 0.2 * rng.standard_normal(3))
    post = PostureTask(robot, kp=float(rng.uniform(1, 50)), weight=1e-2)
    post.set_target(robot.joint_positions(q) + 0.2 * rng.standard_normal(robot.na))
    stack = Stack([[top], [post]] if priority else [[top, post]])
    idf = InverseDynamics(robot, stack, contacts, eliminate_tau=eliminate_tau, torque_limits=torque_limits,
                          joint_limits=joint_limits, dt=DT_ID)
    res = idf.solve()
    if not (torque_limits or joint_limits):
        assert res.status == "solved", (res.status, res.message)
    if res.status == "solved":
        _check_inverse_dynamics(robot, q, v, res, contacts, torque_limits, joint_limits)


@_examples(100)
@given(name=st.sampled_from(ROBOTS), limits=st.booleans(), seed=st.integers(0, 2 ** 32 - 1))
def test_idk_solved_holds_against_pinocchio(name, limits, seed):
    robot = _robot(name)
    rng = np.random.default_rng(seed)
    q, v = _state(robot, rng)
    robot.update(q, np.zeros(robot.nv))
    gain = float(rng.uniform(0.5, 10))
    ee = FramePositionTask(EE[name], robot, gain=gain)
    ee.set_target(robot.frame_position(EE[name]) + 0.1 * rng.standard_normal(3))
    post = PostureTask(robot, gain=1.0, weight=1e-2)
    ik = IKSolver(robot, Stack([[ee], [post]]), limits=limits, dt=DT_IK)
    res = ik.solve(DT_IK)
    if not limits:
        assert res.status == "solved", (res.status, res.message)
    if res.status == "solved":
        _check_idk(robot, q, res.qdot, limits, ee, gain)


@pytest.mark.parametrize("name", ["solo12", "ur5"])
def test_no_contact_dynamics_rows_hold(name):
    """The cases of issue 19 item 1, named: an airborne solo12 with a CoM task, and ur5 without
    contacts, in both forms: the equations of motion on all nv rows and the torque limits hold."""
    robot = _robot(name)
    q = robot.standing_configuration() if robot.floating_base else robot.q0.copy()
    if robot.floating_base:
        q[2] += 0.3  # airborne
    v = np.zeros(robot.nv)
    robot.update(q, v)
    if robot.floating_base:
        top = ComTask(robot, kp=50.0)
        top.set_target(robot.com + np.array([0.05, 0.0, 0.1]))
    else:
        top = FramePositionTask("tool0", robot, kp=5000.0)
        top.set_target(robot.frame_position("tool0") + 0.3)
    for eliminate_tau in (True, False):
        res = InverseDynamics(robot, Stack([[top, PostureTask(robot, kp=10.0, weight=1e-3)]]), [],
                              eliminate_tau=eliminate_tau).solve()
        assert res.status == "solved"
        _check_inverse_dynamics(robot, q, v, res, [], torque_limits=True, joint_limits=False)
