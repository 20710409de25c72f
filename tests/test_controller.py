"""The per-tick controller object: no global state, two controllers on two robots side by side."""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from wbc.controller import WholeBodyController
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, PostureTask
from wbc.tasks.contact import PointContact

from _reference import torque_limits

HARD_TOL = 1e-5  # the solver's hard-row tolerance (PlanSolver.hard_tol, N m)


def _controller(name: str, **options) -> tuple[wbc.RobotModel, WholeBodyController, np.ndarray]:
    robot = wbc.load_robot(name)
    q = robot.standing_configuration()
    robot.update(q, np.zeros(robot.nv))
    contacts = [PointContact(f, robot, mu=robot.profile.friction) for f in robot.profile.feet]
    com = ComTask(robot, kp=100.0)
    com.set_target_from_robot(robot)
    ori = FrameOrientationTask(robot.profile.base_frame, robot, kp=100.0)
    ori.set_target_from_robot(robot)
    stack = Stack([[com, ori], [PostureTask(robot, kp=10.0, weight=1.0)]])
    return robot, WholeBodyController(robot, InverseDynamics(robot, stack, contacts, **options)), q


@pytest.mark.slow
def test_two_controllers_on_two_robots_do_not_interfere():
    rng = np.random.default_rng(3)
    r1, c1, q1 = _controller("solo12")
    r2, c2, q2 = _controller("go2")
    states1 = [(q1, 0.05 * rng.standard_normal(r1.nv)) for _ in range(5)]
    states2 = [(q2, 0.05 * rng.standard_normal(r2.nv)) for _ in range(5)]
    # alone
    alone1 = [c1.compute(0.001 * k, q, v).tau_qp.copy() for k, (q, v) in enumerate(states1)]
    _, c1b, _ = _controller("solo12")
    _, c2b, _ = _controller("go2")
    # interleaved with a second robot's controller in the same process
    mixed1, mixed2 = [], []
    for k in range(5):
        mixed1.append(c1b.compute(0.001 * k, *states1[k]))
        mixed2.append(c2b.compute(0.001 * k, *states2[k]))
    alone2 = [c2.compute(0.001 * k, q, v).tau_qp.copy() for k, (q, v) in enumerate(states2)]
    for a, b in zip(alone1, mixed1):
        np.testing.assert_allclose(a, b.tau_qp, atol=1e-9, rtol=0)
    for a, b in zip(alone2, mixed2):
        np.testing.assert_allclose(a, b.tau_qp, atol=1e-9, rtol=0)
    # and the two robots' commands are what they should be: solved, weight-bearing (the QP's normal
    # forces carry m g to 10 %: the states move), the QP's own torques (before the clip) finite and
    # within the profiles' limits
    for out, r in ((mixed1[-1], r1), (mixed2[-1], r2)):
        assert out.status == "solved" and out.n_clipped == 0, out.message
        fz = sum(f[2] for f in out.forces.values())
        assert abs(fz - r.mass * 9.81) < 0.1 * r.mass * 9.81, (r.name, fz, r.mass * 9.81)
        assert np.all(np.isfinite(out.tau_qp)) and np.all(np.abs(out.tau_qp) <= torque_limits(r) + HARD_TOL)


def test_a_clipped_tick_is_degraded_and_names_the_joints():
    """Inverse dynamics without its torque-limit rows (``torque_limits=False``): the controller's
    clip is then all that keeps the command within the limits, and a tick it clips says so. The
    limits are set here to 1 N m above the QP's torques except on one joint, 5e-4 N m below (a clip
    smaller than the 1e-3 of the largest limit that the controller used to ignore)."""
    robot, ctl, q = _controller("solo12", torque_limits=False)
    v = np.zeros(robot.nv)
    first = ctl.compute(0.0, q, v)
    assert first.status == "solved" and first.n_clipped == 0, first.message
    tau0 = first.tau_qp.copy()
    j = int(np.argmax(np.abs(tau0)))
    lim = np.abs(tau0) + 1.0
    lim[j] = abs(tau0[j]) - 5e-4
    robot.tau_limit[:] = lim
    out = ctl.compute(0.001, q, v)
    msg = f"status {out.status!r}, message {out.message!r}, tau_qp {out.tau_qp}, limits {lim}"
    np.testing.assert_allclose(out.tau_qp, tau0, rtol=0, atol=1e-9, err_msg=msg)  # the same QP
    assert out.status == "degraded", msg
    assert out.clipped.tolist() == [k == j for k in range(robot.na)], msg
    assert out.n_clipped == 1 and robot.joint_names[j] in out.message and "clipped" in out.message, msg
    # the command is the clip of this tick's QP torque, exactly (tau_qp itself is the warm-started
    # re-solve, within 1e-15 of tau0)
    np.testing.assert_array_equal(out.tau, np.clip(out.tau_qp, -lim, lim), err_msg=msg)


def test_compute_reports_status_and_levels():
    robot, ctl, q = _controller("solo12")
    out = ctl.compute(0.0, q, np.zeros(robot.nv))
    assert out.status == "solved", out.message
    names = [lv.name for lv in out.levels]
    assert names[:2] == ["physics", "limits"], names
    fz = sum(f[2] for f in out.forces.values())
    assert abs(fz - robot.mass * 9.81) < 1e-3 * robot.mass * 9.81, fz
    bad = ctl.compute(0.001, np.full(robot.nq, np.nan), np.zeros(robot.nv))
    assert bad.status == "failed" and np.all(np.isfinite(bad.tau)) and "q" in bad.message
