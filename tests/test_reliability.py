"""Bounded time and an honest status (issue 11): absurd but finite states and gains answer within a
watchdog (a test of behaviour, not of speed), a hard infeasibility is never reported as a success,
and the controller's message is never empty unless it solved."""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp

import numpy as np
import pytest

import wbc
from wbc.controller import WholeBodyController
from wbc.errors import InputError
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, FramePoseTask, PostureTask
from wbc.tasks.contact import Contact6D, PointContact

from _reference import torque_limits

WATCHDOG_S = 10.0


def _in_child(fn, q):
    try:
        q.put(("ok", fn()))
    except Exception as exc:  # noqa: BLE001 - reported to the parent
        q.put(("raised", f"{type(exc).__name__}: {exc}"))


def under_watchdog(fn):
    """Run fn() in a forked process; fail the test if it does not answer within WATCHDOG_S."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_in_child, args=(fn, q))
    p.start()
    p.join(WATCHDOG_S)
    if p.is_alive():
        p.kill()
        p.join()
        pytest.fail(f"no answer within the {WATCHDOG_S:g} s watchdog (a hang)")
    return q.get(timeout=5)


def _solo_controller():
    robot = wbc.load_robot("solo12")
    q = robot.standing_configuration()
    robot.update(q, np.zeros(robot.nv))
    contacts = [PointContact(f, robot, mu=robot.profile.friction) for f in robot.profile.feet]
    com = ComTask(robot, kp=100)
    com.set_target_from_robot(robot)
    base = FrameOrientationTask("base_link", robot, kp=100)
    base.set_target_from_robot(robot)
    stack = Stack([[com, base], [PostureTask(robot, kp=10, weight=1e-3)]])
    return robot, q, WholeBodyController(robot, InverseDynamics(robot, stack, contacts))


@pytest.mark.parametrize("speed", [1e3, 1e5, 1e200])
def test_absurd_velocities_answer_failed_with_a_safe_command(speed):
    def run():
        robot, q, ctl = _solo_controller()
        out = ctl.compute(0.0, q, np.full(robot.nv, speed))
        return out.status, out.message, out.tau, out.tau_qp, ctl.safe_damping, torque_limits(robot)

    kind, val = under_watchdog(run)
    assert kind == "ok", val
    status, message, tau, tau_qp, kd, lim = val
    msg = f"status {status!r}, message {message!r}, tau {tau}, before the clip {tau_qp}"
    assert np.all(np.isfinite(tau)), msg
    if status != "solved":
        assert message, "a status other than solved needs a message"
    if status == "failed":  # the safe command: clip(-kd v_j, +-limits), computed here
        np.testing.assert_array_equal(tau, np.clip(np.full(len(lim), -kd * speed), -lim, lim), err_msg=msg)
    else:  # the QP's own torques (before the clip) hold the limits, or the status says they did not
        over = np.abs(tau_qp) > lim + 1e-5
        assert not over.any() or (status == "degraded" and "clipped" in message), msg
    if speed >= 1e5:
        assert status == "failed"


def test_overflowing_gain_fails_fast_instead_of_hanging():
    def run():
        robot = wbc.load_robot("ur5")
        robot.update(robot.q0, np.zeros(robot.nv))
        t = FramePoseTask("tool0", robot, gain=1e300)
        t.set_target(robot.frame_placement("tool0").act(wbc.model.robot.pin.SE3(np.eye(3), np.ones(3))))
        res = IKSolver(robot, Stack([[t], [PostureTask(robot)]])).solve(1e-3)
        return res.status, res.message, res.qdot

    kind, val = under_watchdog(run)
    assert kind == "ok", val
    status, message, qdot = val
    assert status == "failed" and "pose:tool0" in message
    assert np.all(np.isfinite(qdot))


def test_solve_before_update_and_bad_dt_are_refused():
    robot = wbc.load_robot("ur5")
    ik = IKSolver(robot, Stack([[PostureTask(robot)]]))
    with pytest.raises(InputError, match="update"):
        ik.solve(1e-3)
    robot.update(robot.q0, np.zeros(robot.nv))
    for dt in (float("inf"), 0.0, -1e-3, float("nan"), "x"):
        with pytest.raises(InputError, match="dt"):
            ik.solve(dt)


def test_hard_infeasibility_after_a_soft_level_is_infeasible_not_degraded():
    """Talos at a wild state with torque limits it cannot meet: the status says infeasible and
    names the culprit, and the controller returns the safe command with a message."""
    robot = wbc.load_robot("talos")
    q = robot.standing_configuration()
    rng = np.random.default_rng(0)
    q[7:] += 0.8 * rng.standard_normal(robot.na)
    v = 3.0 * rng.standard_normal(robot.nv)
    robot.update(q, v)
    contacts = [Contact6D(f, robot) for f in ("left_sole_link", "right_sole_link")]
    com = ComTask(robot, kp=1e4)
    com.set_target(robot.com + np.array([0.3, 0.0, 0.3]))
    saved = robot.tau_limit.copy()
    try:
        robot.tau_limit[:] = 0.5
        stack = Stack([[com], [PostureTask(robot, kp=10, weight=1e-3)]])
        idf = InverseDynamics(robot, stack, contacts)
        with _counting_proxsuite_calls() as prox_calls:
            res = idf.solve()
        assert res.status == "infeasible", res.status
        # decided by the least-violation check before any other back end is tried
        assert prox_calls == [], prox_calls
        assert res.message and res.culprit()
        ctl = WholeBodyController(robot, idf)
        out = ctl.compute(0.0, q, v)
        assert out.status == "failed" and out.message
        # the safe command: joint damping clipped to the 0.5 N m set above, computed here
        np.testing.assert_array_equal(out.tau, np.clip(-ctl.safe_damping * v[6:], -0.5, 0.5))
    finally:
        robot.tau_limit[:] = saved


@contextlib.contextmanager
def _counting_proxsuite_calls():
    """The keys of the ProxSuite QPs solved inside the block (the one back-end layer's ProxSuite)."""
    from wbc.solvers.backends import ProxsuiteBackend

    calls, orig = [], ProxsuiteBackend.solve

    def counted(self, *args, key=None, **kwargs):
        calls.append(key[1:] if isinstance(key, tuple) else key)
        return orig(self, *args, key=key, **kwargs)

    ProxsuiteBackend.solve = counted
    try:
        yield calls
    finally:
        ProxsuiteBackend.solve = orig


@pytest.mark.slow
def test_a_pushed_trot_through_failing_ticks_is_bit_identical_on_a_rerun():
    """solo12 trotting, pushed 0.4 m/s toward the back left with sensor noise (push-recovery sweep
    run 9): after the push, some ticks' hard rows cannot be met (friction against torque limits)
    and others need the fallbacks. Under DAQP none of them reaches ProxSuite, whose results vary
    with the heap layout at the rounding level, so a rerun in the same process, after other
    allocations, gives the same torques bit for bit (the sweep's reproducibility)."""
    from wbc.perturb import Perturbations, Push
    from wbc.run import simulate
    from wbc.scenario import load_scenario

    a = math.radians(135.0)
    perturb = Perturbations(pushes=(Push(time=1.0, velocity=(0.4 * math.cos(a), 0.4 * math.sin(a), 0.0)),),
                            encoder_noise=0.001, imu_noise=0.002)
    runs, junk = [], []
    for rep in range(2):
        junk.append([np.empty(int(n)) for n in np.random.default_rng(rep).integers(1, 4000, 40)])
        with _counting_proxsuite_calls() as prox_calls:
            s = simulate(load_scenario("trot"), robot_name="solo12", duration=1.4, seed=0, progress=False,
                         write_files=False, perturb=perturb, record=True)
        assert prox_calls == [], prox_calls
        runs.append(s["log"])
    status = runs[0]["status"]
    assert (status == "failed").sum() >= 3 and status[-1] == "solved" and not s["fell"]  # the path was taken
    assert np.array_equal(runs[0]["tau"], runs[1]["tau"]) and np.array_equal(runs[0]["q"], runs[1]["q"])
    assert list(status) == list(runs[1]["status"])


def test_a_contact_of_another_robot_is_refused():
    solo = wbc.load_robot("solo12")
    go2 = wbc.load_robot("go2")
    c = PointContact(solo.profile.feet[0], solo)
    with pytest.raises(InputError, match="built for robot"):
        InverseDynamics(go2, Stack([[PostureTask(go2)]]), [c])
