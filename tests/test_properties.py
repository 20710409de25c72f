"""Property-based suite (hypothesis, issue 11) over random stacks, states, targets and gains on an
arm (ur5, IDK), a quadruped (solo12, inverse dynamics) and a humanoid (talos, inverse dynamics):

* no NaN in any output, and an answer within a watchdog (SIGALRM) for every example;
* a status consistent with the residuals recomputed from the problem (Pinocchio's dynamics for ID,
  the limits for IDK): "solved" means the hard rows hold;
* the priority property with inequalities: removing the lower levels does not change level 0's
  residual;
* DAQP and ProxSuite give the same level residuals within their tolerances.

Runs with a fixed seed in CI (``--hypothesis-seed=0`` in pyproject's addopts); pass another
``--hypothesis-seed`` (and ``--hypothesis-profile=explore``) to explore further.
"""

from __future__ import annotations

import signal

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import wbc
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, PostureTask
from wbc.tasks.contact import Contact6D, PointContact

settings.register_profile("ci", max_examples=15, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.register_profile("explore", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.load_profile("ci")

WATCHDOG_S = 10
_ROBOTS: dict = {}


def robot(name):
    if name not in _ROBOTS:
        _ROBOTS[name] = wbc.load_robot(name)
    return _ROBOTS[name]


class _Watchdog:
    def __enter__(self):
        def boom(*_):
            raise TimeoutError(f"no answer within {WATCHDOG_S} s")

        self.old = signal.signal(signal.SIGALRM, boom)
        signal.alarm(WATCHDOG_S)

    def __exit__(self, *exc):
        signal.alarm(0)
        signal.signal(signal.SIGALRM, self.old)
        return False


def _gain(rng):
    return float(10 ** rng.uniform(-2, 4))


def _tasks(r, rng, frames):
    out = []
    for i, f in enumerate(frames):
        k = int(rng.integers(3))
        kw = dict(kp=_gain(rng), kd=_gain(rng), gain=_gain(rng), weight=float(10 ** rng.uniform(-3, 1)))
        if k == 0:
            t = FramePoseTask(f, r, name=f"pose{i}", **kw)
            t.set_target(pin.SE3(pin.exp3(0.5 * rng.standard_normal(3)),
                                 r.frame_position(f) + 0.2 * rng.standard_normal(3)))
        elif k == 1:
            t = FramePositionTask(f, r, name=f"pos{i}", **kw)
            t.set_target(r.frame_position(f) + 0.2 * rng.standard_normal(3))
        else:
            t = FrameOrientationTask(f, r, name=f"ori{i}", **kw)
            t.set_target(pin.exp3(rng.standard_normal(3)))
        out.append(t)
    if r.floating_base:
        c = ComTask(r, kp=_gain(rng))
        c.set_target(r.com + 0.05 * rng.standard_normal(3))
        out.append(c)
    p = PostureTask(r, kp=_gain(rng), gain=_gain(rng), weight=float(10 ** rng.uniform(-4, -1)))
    p.set_target(r.joint_positions(r.q0) + 0.3 * rng.standard_normal(r.na))
    out.append(p)
    return out


def _levels(tasks, rng, n_levels):
    levels = [[] for _ in range(n_levels)]
    for t in tasks[:-1]:
        levels[int(rng.integers(n_levels))].append(t)
    levels[-1].append(tasks[-1])
    return [lv for lv in levels if lv]


def _residuals(stack, r, x, level, dt):
    out = []
    for lv in stack.levels:
        e = 0.0
        for t in lv.tasks:
            J, b = t.velocity_rows(r, dt) if level == "velocity" else t.acceleration_rows(r, dt)
            e += float(np.sum(t.row_weights() * (J @ x[:r.nv] - b) ** 2))
        out.append(np.sqrt(e))
    return out


ARM_FRAMES = ["tool0", "wrist_2_link", "forearm_link"]


@given(seed=st.integers(0, 2**31 - 1), n_levels=st.integers(1, 3), backend=st.sampled_from(["daqp", "proxsuite"]))
def test_arm_idk(seed, n_levels, backend):
    r = robot("ur5")
    rng = np.random.default_rng(seed)
    q = pin.randomConfiguration(r.model, np.full(r.nq, -3.0), np.full(r.nq, 3.0))
    q = np.clip(q, r.q_lower, r.q_upper)
    r.update(q, np.zeros(r.nv))
    tasks = _tasks(r, rng, ARM_FRAMES[: int(rng.integers(1, 4))])
    stack = Stack(_levels(tasks, rng, n_levels))
    dt = 1e-2
    with _Watchdog():
        res = IKSolver(r, stack, backend=backend).solve(dt)
    assert np.all(np.isfinite(res.qdot))
    assert res.status in ("solved", "degraded", "failed", "infeasible")
    if res.status in ("solved", "degraded"):  # the hard rows hold: joint velocity and position limits
        assert np.all(np.abs(res.qdot) <= r.v_limit + 1e-5)
        qn = q + res.qdot * dt
        assert np.all(qn >= r.q_lower - 1e-5) and np.all(qn <= r.q_upper + 1e-5)
    else:
        assert res.message
    # priority: level 0 alone has the same residual
    if res.status == "solved" and len(stack.levels) > 1:
        top = Stack([list(stack.levels[0].tasks)])
        with _Watchdog():
            r0 = IKSolver(r, top, backend=backend).solve(dt)
        if r0.status == "solved":
            a = _residuals(stack, r, res.qdot, "velocity", dt)[0]
            b = _residuals(top, r, r0.qdot, "velocity", dt)[0]
            assert abs(a - b) <= 1e-5 * max(1.0, b), (a, b)


def _dyn_check(r, contacts, res):
    Jf = np.vstack([c.force_jacobian(r) for c in contacts])
    F = np.concatenate([res.forces[c.name] for c in contacts])
    resid = r.M @ res.udot + r.nle - np.concatenate([np.zeros(r.nb), res.tau]) - Jf.T @ F
    return float(np.abs(resid).max()) / max(1.0, float(np.abs(r.nle).max()))


@pytest.mark.parametrize("name", ["solo12", "talos"])
@given(seed=st.integers(0, 2**31 - 1), n_levels=st.integers(1, 3))
def test_legged_inverse_dynamics(name, seed, n_levels):
    r = robot(name)
    rng = np.random.default_rng(seed)
    q = r.standing_configuration()
    q[7:] += 0.1 * rng.standard_normal(r.na)
    q[7:] = np.clip(q[7:], r.q_lower, r.q_upper)
    v = 0.5 * rng.standard_normal(r.nv)
    r.update(q, v)
    if name == "talos":
        contacts = [Contact6D(f, r) for f in ("left_sole_link", "right_sole_link")]
        frames = ["torso_2_link", "gripper_left_joint"]
    else:
        contacts = [PointContact(f, r, mu=0.7) for f in r.profile.feet]
        frames = ["base_link"]
    for c in contacts:
        c.weight = float(rng.uniform(0.0, 1.0)) if rng.random() < 0.3 else 1.0
    tasks = _tasks(r, rng, frames)
    stack = Stack(_levels(tasks, rng, n_levels))
    out = {}
    for backend in ("daqp", "proxsuite"):
        with _Watchdog():
            res = InverseDynamics(r, stack, contacts, backend=backend).solve()
        vals = np.concatenate([res.udot, res.tau] + list(res.forces.values()))
        assert np.all(np.isfinite(vals))
        if res.status in ("solved", "degraded"):
            assert _dyn_check(r, contacts, res) < 1e-6
            assert np.all(np.abs(res.tau) <= r.tau_limit * (1 + 1e-6) + 1e-6)
            for c in contacts:  # normal forces within their (ramped) bounds
                f = res.forces[c.name].reshape(-1, 3)
                fn = f @ (c.normal if isinstance(c, PointContact) else r.frame_placement(c.frame_id).rotation[:, 2])
                assert np.all(fn >= -1e-5)
        else:
            assert res.message
        out[backend] = res
    a, b = out["daqp"], out["proxsuite"]
    if a.status == b.status == "solved":
        ra = _residuals(stack, r, a.x, "acceleration", 1e-3)
        rb = _residuals(stack, r, b.x, "acceleration", 1e-3)
        assert abs(ra[0] - rb[0]) <= 1e-4 * max(1.0, rb[0]), (ra, rb)
