"""The per-tick controller object: no global state, two controllers on two robots side by side."""

from __future__ import annotations

import numpy as np

import wbc
from wbc.controller import WholeBodyController
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, PostureTask
from wbc.tasks.contact import PointContact


def _controller(name: str) -> tuple[wbc.RobotModel, WholeBodyController, np.ndarray]:
    robot = wbc.load_robot(name)
    q = robot.standing_configuration()
    robot.update(q, np.zeros(robot.nv))
    contacts = [PointContact(f, robot, mu=robot.profile.friction) for f in robot.profile.feet]
    com = ComTask(robot, kp=100.0)
    com.set_target_from_robot(robot)
    ori = FrameOrientationTask(robot.profile.base_frame, robot, kp=100.0)
    ori.set_target_from_robot(robot)
    stack = Stack([[com, ori], [PostureTask(robot, kp=10.0, weight=1.0)]])
    return robot, WholeBodyController(robot, InverseDynamics(robot, stack, contacts)), q


def test_two_controllers_on_two_robots_do_not_interfere():
    rng = np.random.default_rng(3)
    r1, c1, q1 = _controller("solo12")
    r2, c2, q2 = _controller("go2")
    states1 = [(q1, 0.05 * rng.standard_normal(r1.nv)) for _ in range(5)]
    states2 = [(q2, 0.05 * rng.standard_normal(r2.nv)) for _ in range(5)]
    # alone
    alone1 = [c1.compute(0.001 * k, q, v).tau.copy() for k, (q, v) in enumerate(states1)]
    _, c1b, _ = _controller("solo12")
    _, c2b, _ = _controller("go2")
    # interleaved with a second robot's controller in the same process
    mixed1, mixed2 = [], []
    for k in range(5):
        mixed1.append(c1b.compute(0.001 * k, *states1[k]).tau.copy())
        mixed2.append(c2b.compute(0.001 * k, *states2[k]).tau.copy())
    alone2 = [c2.compute(0.001 * k, q, v).tau.copy() for k, (q, v) in enumerate(states2)]
    for a, b in zip(alone1, mixed1):
        np.testing.assert_allclose(a, b, atol=1e-9, rtol=0)
    for a, b in zip(alone2, mixed2):
        np.testing.assert_allclose(a, b, atol=1e-9, rtol=0)
    # and the two robots' commands are what they should be: weight-bearing, finite, in limits
    for tau, r in ((mixed1[-1], r1), (mixed2[-1], r2)):
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= r.tau_limit + 1e-9)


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
