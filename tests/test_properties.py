"""Property-based suite (hypothesis, issue 11) over random stacks, states, targets and gains on an
arm (ur5, IDK), a quadruped (solo12, inverse dynamics) and a humanoid (talos, inverse dynamics):

* no NaN in any output, and an answer within a watchdog (SIGALRM) for every example;
* a status consistent with the residuals recomputed from the problem (Pinocchio's dynamics for ID,
  the limits for IDK): "solved" means the hard rows hold;
* the priority property with inequalities: removing the lower levels does not change level 0's
  residual;
* DAQP and ProxSuite give the same level residuals within their tolerances, compared only where
  ProxSuite produced the answer (its reported method "proxsuite"; a level it fails is solved by DAQP
  and reported "proxsuite+daqp"); a fixed-seed test counts how many answers are ProxSuite's own.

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


def _rnea_check(r, q, v, contacts, res) -> float:
    """max |M u-dot + h - S^T tau - J_f^T F| / max(1, |h|) with M u-dot + h from ``pin.rnea`` and the
    force Jacobians from ``pin.getFrameJacobian`` on a Data of the test's own (not wbc's cache)."""
    d = r.model.createData()
    resid = pin.rnea(r.model, d, q, v, res.udot) - np.concatenate([np.zeros(r.nb), res.tau])
    pin.computeJointJacobians(r.model, d, q)
    pin.updateFramePlacements(r.model, d)
    for c in contacts:
        J = pin.getFrameJacobian(r.model, d, c.frame_id, pin.LOCAL_WORLD_ALIGNED)
        F = res.forces[c.name]
        if isinstance(c, Contact6D):
            R = d.oMf[c.frame_id].rotation
            for k, corner in enumerate(c.corners):
                resid -= (J[:3] - pin.skew(R @ corner) @ J[3:]).T @ F[3 * k:3 * k + 3]
        else:
            resid -= J[:3].T @ F
    h = pin.rnea(r.model, d, q, v, np.zeros(r.nv))
    return float(np.abs(resid).max()) / max(1.0, float(np.abs(h).max()))


def _legged_example(name, seed, n_levels):
    """A random legged inverse-dynamics problem solved with DAQP and with ProxSuite:
    (robot, q, v, stack, contacts, {backend: Solution})."""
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
            out[backend] = InverseDynamics(r, stack, contacts, backend=backend).solve()
    return r, q, v, stack, contacts, out


def _same_optimum(stack, r, a, b) -> bool:
    """Level 0's residual (from the tasks' own rows) agrees between two answers."""
    ra = _residuals(stack, r, a.x, "acceleration", 1e-3)
    rb = _residuals(stack, r, b.x, "acceleration", 1e-3)
    return abs(ra[0] - rb[0]) <= 1e-4 * max(1.0, rb[0])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["solo12", "talos"])
@given(seed=st.integers(0, 2**31 - 1), n_levels=st.integers(1, 3))
def test_legged_inverse_dynamics(name, seed, n_levels):
    r, q, v, stack, contacts, out = _legged_example(name, seed, n_levels)
    for backend, res in out.items():
        vals = np.concatenate([res.udot, res.tau] + list(res.forces.values()))
        assert np.all(np.isfinite(vals))
        if res.status in ("solved", "degraded"):
            assert _dyn_check(r, contacts, res) < 1e-6
            assert _rnea_check(r, q, v, contacts, res) < 1e-6
            assert np.all(np.abs(res.tau) <= r.tau_limit * (1 + 1e-6) + 1e-6)
            for c in contacts:  # normal forces within their (ramped) bounds
                f = res.forces[c.name].reshape(-1, 3)
                fn = f @ (c.normal if isinstance(c, PointContact) else r.frame_placement(c.frame_id).rotation[:, 2])
                assert np.all(fn >= -1e-5)
        else:
            assert res.message
    a, b = out["daqp"], out["proxsuite"]
    # compare DAQP with ProxSuite only where ProxSuite produced the answer: a level it fails is
    # solved by DAQP ("proxsuite+daqp"), a failed solve falls back ("proxsuite>daqp")
    if a.status == b.status == "solved" and a.method == "daqp" and b.method == "proxsuite":
        assert _same_optimum(stack, r, a, b), (a.levels, b.levels)


# examples per robot of the counting test below, and how many of them ProxSuite answered itself
# (measured on 20 fixed seeds: solo12 17, talos 5; the rest were "proxsuite+daqp", "daqp+proxsuite",
# "daqp" or "proxsuite>daqp")
PROX_EXAMPLES = 20
PROX_OWN_MIN = {"solo12": 12, "talos": 3}


@pytest.mark.parametrize("name", ["solo12", "talos"])
def test_proxsuite_answers_are_its_own_and_agree_with_daqp(name):
    """The method a Solution reports is the one that produced it: an answer reported "proxsuite" is
    ProxSuite's on every level (it differs from DAQP's by the back ends' tolerances, not bit for bit),
    it meets the equations of motion against ``pin.rnea``, and it has DAQP's level-0 optimum. At least
    PROX_OWN_MIN of the fixed examples are ProxSuite's own (so the comparison compares two solvers)."""
    own = 0
    for seed in range(PROX_EXAMPLES):
        r, q, v, stack, contacts, out = _legged_example(name, seed, 1 + seed % 3)
        a, b = out["daqp"], out["proxsuite"]
        assert b.method.split(">")[0] in ("proxsuite", "daqp", "proxsuite+daqp", "daqp+proxsuite"), b.method
        if b.status != "solved" or b.method != "proxsuite":
            continue
        assert all(rep.method == "proxsuite" for rep in b.levels), [rep.method for rep in b.levels]
        own += 1
        assert _rnea_check(r, q, v, contacts, b) < 1e-6
        if a.status == "solved":
            assert _same_optimum(stack, r, a, b), (seed, a.levels, b.levels)
    assert own >= PROX_OWN_MIN[name], f"ProxSuite answered {own} of {PROX_EXAMPLES} {name} examples itself"


def test_method_names_the_back_end_that_solved_each_level(monkeypatch):
    """ProxSuite made to fail the last level of a 2-level solo12 cascade: DAQP solves that level and
    the Solution says so ("proxsuite+daqp", that level "daqp", the others "proxsuite"); on main
    a6e6e06 it said "proxsuite" for all."""
    from wbc.solvers.backends import ProxsuiteBackend

    r, q, v, stack, contacts, out = _legged_example("solo12", 1, 2)
    assert len(stack.levels) == 2 and out["proxsuite"].method == "proxsuite"
    real = ProxsuiteBackend.solve
    form = InverseDynamics(r, stack, contacts, backend="proxsuite")
    last = len(form.level_specs()) - 1

    def prox(self, *args, key=None, **kw):
        res = real(self, *args, key=key, **kw)
        if key is not None and key[1:] == ("lvl", last):
            return res._replace(ok=False, status="made to fail by the test")
        return res

    monkeypatch.setattr(ProxsuiteBackend, "solve", prox)
    r.update(q, v)
    res = form.solve()
    assert res.status == "solved"
    assert res.method == "proxsuite+daqp", res.method
    methods = [rep.method for rep in res.levels]
    assert methods[last] == "daqp" and set(methods[2:last]) == {"proxsuite"}, methods
    assert _same_optimum(stack, r, out["daqp"], res)
