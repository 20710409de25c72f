"""The compiled plan (wbc/plan.py) and its one-call solver (wbc/solvers/qp.py).

* the plan's vectorised rows equal the tasks' own Python rows (``acceleration_rows`` /
  ``velocity_rows``, the contacts' ``motion_rows`` / ``force_jacobian``) to 1e-12, on an arm, a
  quadruped and a humanoid at random states, targets, gains, weights and masks;
* the solution equals the nested-nullspace reference (``HierarchicalQP`` over rows assembled
  independently of the plan) for equal weights and strict levels, with DAQP and ProxSuite;
* the steady-state tick allocates no problem-sized array (tracemalloc);
* targets, gains and weights changed between ticks reach the rows without a recompile; a
  structural change recompiles; a known structure reuses its cached plan.
"""

from __future__ import annotations

import gc
import tracemalloc

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.formulations.idk import IKSolver, assemble_level
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.solvers.hqp import HierarchicalQP, LevelRows
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, PostureTask
from wbc.tasks.contact import Contact6D, PointContact


@pytest.fixture(scope="module")
def robots():
    return {name: wbc.load_robot(name) for name in ("ur5", "solo12", "talos")}


def _state(robot, rng, scale=0.3):
    q = pin.randomConfiguration(robot.model, robot.model.lowerPositionLimit.clip(-3, 3),
                                robot.model.upperPositionLimit.clip(-3, 3)) if not robot.floating_base else None
    if robot.floating_base:
        q = robot.standing_configuration() if robot.profile and robot.profile.feet else robot.q0.copy()
        q[7:] += scale * rng.standard_normal(robot.na)
        q[:3] += 0.05 * rng.standard_normal(3)
        quat = pin.Quaternion(pin.exp3(0.2 * rng.standard_normal(3)))
        q[3:7] = quat.coeffs()
    v = scale * rng.standard_normal(robot.nv)
    return q, v


def _random_tasks(robot, rng, frames):
    tasks = []
    for i, f in enumerate(frames):
        kind = rng.integers(3)
        kw = dict(kp=float(rng.uniform(1, 200)), kd=float(rng.uniform(1, 30)), gain=float(rng.uniform(0.5, 5)),
                  weight=rng.uniform(0.1, 3.0, 6 if kind == 0 else 3))
        if kind == 0:
            t = FramePoseTask(f, robot, name=f"pose{i}", **kw)
            mask = rng.random(6) > 0.3
            mask[0] = True
            t.set_mask(mask)
            R = pin.exp3(0.3 * rng.standard_normal(3))
            t.set_target(pin.SE3(R, rng.standard_normal(3) * 0.1), velocity=rng.standard_normal(6),
                         acceleration=rng.standard_normal(6))
        elif kind == 1:
            t = FramePositionTask(f, robot, name=f"pos{i}", **kw)
            t.set_target(rng.standard_normal(3) * 0.2, velocity=rng.standard_normal(3))
        else:
            t = FrameOrientationTask(f, robot, name=f"ori{i}", **kw)
            t.set_target(pin.exp3(0.5 * rng.standard_normal(3)), acceleration=rng.standard_normal(3))
        tasks.append(t)
    if robot.floating_base:
        c = ComTask(robot, kp=float(rng.uniform(10, 100)), weight=rng.uniform(0.5, 2, 3))
        c.set_target(rng.standard_normal(3) * 0.05 + np.array([0, 0, 0.3]))
        tasks.append(c)
    p = PostureTask(robot, kp=float(rng.uniform(1, 20)), weight=float(rng.uniform(1e-3, 1e-1)), gain=1.0)
    p.set_target(robot.joint_positions(robot.q0) + 0.1 * rng.standard_normal(robot.na))
    tasks.append(p)
    return tasks


FRAMES = {"ur5": ["tool0", "wrist_2_link"], "solo12": ["base_link", "FL_FOOT"],
          "talos": ["torso_2_link", "gripper_left_joint", "left_sole_link"]}


def _contacts(robot):
    if robot.name == "talos":
        return [Contact6D(f, robot) for f in ("left_sole_link", "right_sole_link")]
    if robot.profile and len(robot.profile.feet) == 4:
        return [PointContact(f, robot, mu=0.7, kd=2.0) for f in robot.profile.feet]
    return []


def _standing(robot):
    """The robot updated at its standing posture, at rest: (q, v, its contacts, a CoM task holding
    the current CoM)."""
    q, v = robot.standing_configuration(), np.zeros(robot.nv)
    robot.update(q, v)
    com = ComTask(robot, kp=50.0)
    com.set_target_from_robot(robot)
    return q, v, _contacts(robot), com


@pytest.mark.parametrize("name", ["ur5", "solo12", "talos"])
@pytest.mark.parametrize("level", ["velocity", "acceleration"])
def test_plan_rows_equal_python_rows(robots, name, level):
    """Every built-in row the plan writes equals the task's / contact's own Python method."""
    robot = robots[name]
    rng = np.random.default_rng(7)
    for trial in range(3):
        q, v = _state(robot, rng)
        robot.update(q, v)
        frames = [f for f in FRAMES[name] if robot.model.existFrame(f)]
        tasks = _random_tasks(robot, rng, frames)
        stack = Stack([tasks[: len(tasks) // 2], tasks[len(tasks) // 2:]])
        if level == "velocity":
            form = IKSolver(robot, stack, limits=False)
            contacts = []
        else:
            contacts = _contacts(robot)
            form = InverseDynamics(robot, stack, contacts)
        form.solve(1e-2)
        plan = form.plan
        for g in plan.groups:
            t = next((x for x in tasks if x.name == g.name), None)
            if t is None:
                continue
            J, b = t.velocity_rows(robot, 1e-2) if level == "velocity" else t.acceleration_rows(robot, 1e-2)
            sw = np.sqrt(t.row_weights())[:, None]
            rows = slice(g.start, g.stop)
            assert np.abs(plan.G[rows, :robot.nv] - sw * J).max() < 1e-12, g.name
            assert np.abs(plan.hi[rows] - sw[:, 0] * b).max() < 1e-10 * max(1.0, np.abs(b).max()), g.name
            assert np.array_equal(plan.lo[rows], plan.hi[rows])
        for c in contacts:
            g = next(x for x in plan.groups if x.name == c.name)
            J, b = c.motion_rows(robot)
            assert np.abs(plan.G[g.start:g.stop, :robot.nv] - J).max() < 1e-12
            assert np.abs(plan.hi[g.start:g.stop] - b).max() < 1e-10
            f = plan.blocks[c.name]
            assert np.abs(plan.Jf[f.start - robot.nv:f.stop - robot.nv] - c.force_jacobian(robot)).max() < 1e-12
        if contacts:  # dynamics rows against Pinocchio directly
            g = next(x for x in plan.groups if x.name == "dynamics")
            M = pin.crba(robot.model, robot.model.createData(), q)
            M = np.triu(M) + np.triu(M, 1).T
            h = pin.nonLinearEffects(robot.model, robot.model.createData(), q, v)
            assert np.abs(plan.G[g.start:g.stop, :robot.nv] - M[:robot.nb]).max() < 1e-10
            assert np.abs(plan.hi[g.start:g.stop] + h[:robot.nb]).max() < 1e-9


def _reference_id_levels(robot, stack, contacts, dt):
    """The inverse-dynamics hierarchy assembled row by row from Pinocchio and the tasks' and contacts'
    own methods (not the plan): [physics], [limits], user levels (force regularisation on the last)."""
    nv, nb, na = robot.nv, robot.nb, robot.na
    nF = sum(c.nf for c in contacts)
    n = nv + nF
    Jf = np.vstack([c.force_jacobian(robot) for c in contacts])
    M, h = robot.M, robot.nle
    A_dyn = np.hstack([M[:nb], -Jf[:, :nb].T])
    mot = [c.motion_rows(robot) for c in contacts]
    A_mot = np.hstack([np.vstack([J for J, _ in mot]), np.zeros((sum(b.size for _, b in mot), nF))])
    A0 = np.vstack([A_dyn, A_mot])
    b0 = np.concatenate([-h[:nb]] + [b for _, b in mot])
    z = np.zeros((0, n))
    e = np.zeros(0)
    physics = LevelRows("physics", A0, b0, np.ones(A0.shape[0]), z, e, e, hard=True)
    C, lo, hi = [], [], []
    off = nv
    for c in contacts:
        R = robot.frame_placement(c.frame_id).rotation
        Cc, l, u = c.force_inequalities(R)
        blk = np.zeros((Cc.shape[0], n))
        blk[:, off:off + c.nf] = Cc
        C.append(blk)
        lo.append(l)
        hi.append(u)
        off += c.nf
    C.append(np.hstack([M[nb:], -Jf[:, nb:].T]))
    lo.append(-robot.tau_limit - h[nb:])
    hi.append(robot.tau_limit - h[nb:])
    limits = LevelRows("limits", z, e, e, np.vstack(C), np.concatenate(lo), np.concatenate(hi), hard=True)
    out = [physics, limits]
    mg = robot.mass * np.linalg.norm(robot.gravity)
    wsum = sum(c.weight for c in contacts)
    for k, lv in enumerate(stack.levels):
        L = assemble_level(lv.name, lv.tasks, lv.constraints, robot, dt, "acceleration", n)
        if k == len(stack.levels) - 1:  # each contact's net force toward its share of m g
            fref = np.concatenate([c.normal * mg * c.weight / wsum for c in contacts])
            A = np.zeros((3 * len(contacts), n))
            off = nv
            for i, c in enumerate(contacts):
                A[3 * i:3 * i + 3, off:off + c.nf] = np.tile(np.eye(3), (1, c.nf // 3))
                off += c.nf
            w = np.concatenate([np.full(3, c.reg_weight) for c in contacts])
            L = LevelRows(L.name, np.vstack([L.A, A]), np.concatenate([L.b, fref]), np.concatenate([L.w, w]),
                          L.C, L.lo, L.hi)
        out.append(L)
    return out, n


@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
@pytest.mark.parametrize("mode", ["equal", "priority"])
@pytest.mark.parametrize("name", ["solo12", "talos"])
def test_id_solution_equals_reference_hierarchy(robots, name, mode, backend):
    robot = robots[name]
    rng = np.random.default_rng(3)
    q = robot.standing_configuration()
    for trial in range(3):
        v = 0.2 * rng.standard_normal(robot.nv)
        robot.update(q, v)
        contacts = _contacts(robot)
        com = ComTask(robot, kp=50.0)
        com.set_target(robot.com + 0.01 * rng.standard_normal(3))
        base = FrameOrientationTask("base_link" if name == "solo12" else "torso_2_link", robot, kp=50.0)
        base.set_target_from_robot(robot)
        post = PostureTask(robot, kp=10.0, weight=1e-3)
        stack = Stack([[com, base, post]] if mode == "equal" else [[com], [base], [post]])
        idf = InverseDynamics(robot, stack, contacts, backend=backend)
        res = idf.solve()
        assert res.status == "solved", res.message
        levels, n = _reference_id_levels(robot, stack, contacts, idf.dt)
        ref = HierarchicalQP("daqp").solve(levels, n)
        assert ref.status == "solved"
        # lexicographic optimum: each level's residual is the reference's, to the back ends'
        # accuracy and the plan's force tie-break (1e-10 / N^2 on the contact forces, which moves a
        # level's residual by ~1e-6 at most: 1.4e-6 m/s^2 on Talos's CoM level, measured)
        tol = 1e-5
        for L in levels[2:]:
            sw = np.sqrt(L.w)
            r_plan = np.linalg.norm(sw * (L.A @ res.x - L.b))
            r_ref = np.linalg.norm(sw * (L.A @ ref.x - L.b))
            assert abs(r_plan - r_ref) <= tol * max(1.0, r_ref), (L.name, r_plan, r_ref)
        if mode == "equal":  # one strictly convex level: the solution itself is unique
            assert np.abs(res.udot - ref.x[:robot.nv]).max() < 1e-5 * max(1.0, np.abs(ref.x).max())
        # the physics holds: M udot + h = S^T tau + J_f^T F
        Jf = np.vstack([c.force_jacobian(robot) for c in contacts])
        F = np.concatenate([res.forces[c.name] for c in contacts])
        resid = robot.M @ res.udot + robot.nle - np.concatenate([np.zeros(robot.nb), res.tau]) - Jf.T @ F
        assert np.abs(resid).max() < 1e-6


@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_idk_priority_equals_reference(robots, backend):
    robot = robots["ur5"]
    rng = np.random.default_rng(11)
    for trial in range(5):
        q, _ = _state(robot, rng)
        robot.update(q, np.zeros(robot.nv))
        tasks = _random_tasks(robot, rng, FRAMES["ur5"])
        stack = Stack([[t] for t in tasks])
        ik = IKSolver(robot, stack, backend=backend, limits=False)
        res = ik.solve(1e-2)
        assert res.status == "solved"
        levels = [assemble_level(lv.name, lv.tasks, [], robot, 1e-2, "velocity", robot.nv) for lv in stack.levels]
        ref = HierarchicalQP("daqp", damping=0.0).solve(levels, robot.nv)
        # strict priority: level by level, the plan's residual is the reference's (lexicographic optimum)
        for L in levels:
            sw = np.sqrt(L.w)
            r1 = np.linalg.norm(sw * (L.A @ res.qdot - L.b))
            r0 = np.linalg.norm(sw * (L.A @ ref.x - L.b))
            # (the cascade's proximal term, 1e-10 toward the level above, and its 1e-9 hold band let a
            # lower level move by ~1e-5 relative: 1.02e-5 was measured once on level 1 of a random stack)
            assert abs(r1 - r0) <= 1e-4 * max(1.0, r0), (L.name, r1, r0)


def test_steady_state_tick_allocates_no_problem_sized_array(robots):
    robot = robots["solo12"]
    q, v, contacts, com = _standing(robot)
    stack = Stack([[com, PostureTask(robot, kp=10.0, weight=1e-3)]])
    idf = InverseDynamics(robot, stack, contacts)
    for _ in range(5):
        robot.update(q, v)
        idf.solve()
    g_bytes = idf.plan.G.nbytes
    tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    for _ in range(50):
        robot.update(q, v)
        idf.solve()
    gc.collect()
    cur, peak = tracemalloc.get_traced_memory()
    for _ in range(200):
        robot.update(q, v)
        idf.solve()
    gc.collect()
    cur2, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # what a tick allocates is the Solution (x, its named blocks, the diagnostics snapshot: a few
    # vectors of the row count), never a copy of G: the peak above baseline stays below G's size
    assert peak - base < g_bytes, (peak - base, g_bytes)
    assert cur2 - cur < 1024  # nothing accumulates over 200 more ticks


def test_changes_reach_rows_without_recompile_and_structure_recompiles(robots):
    robot = robots["ur5"]
    robot.update(robot.q0, np.zeros(robot.nv))
    ee = FramePositionTask("tool0", robot, gain=2.0)
    post = PostureTask(robot, gain=1.0, weight=1e-2)
    stack = Stack([[ee], [post]])
    ik = IKSolver(robot, stack)
    ik.solve()
    plan = ik.plan
    ee.set_target(ee.target + 0.1)
    ee.gain = 3.0
    post.weight = 0.5
    ik.solve()
    assert ik.plan is plan
    g = next(x for x in plan.groups if x.name == ee.name)
    J, b = ee.velocity_rows(robot, ik.dt)
    assert np.allclose(plan.hi[g.start:g.stop], b)
    gp = next(x for x in plan.groups if x.name == "posture")
    assert np.allclose(plan.G[gp.start:gp.stop, :robot.nv], np.sqrt(0.5) * post.compute_jacobian(robot))
    extra = FrameOrientationTask("tool0", robot)
    stack.add(extra, 1)
    ik.solve()
    assert ik.plan is not plan
    stack.remove(extra.name)
    ik.solve()
    assert ik.plan is plan  # the first structure again: its cached plan


def test_python_task_fills_its_rows(robots):
    """A user's own Task subclass runs through a python entry of the plan."""
    from wbc.tasks.base import Task

    robot = robots["ur5"]

    class JointSum(Task):
        def __init__(self):
            super().__init__("joint_sum", 1, gain=1.0)
            self.target = 0.3

        def compute_error(self, r):
            return np.array([self.target - r.q.sum()])

        def compute_jacobian(self, r):
            return np.ones((1, r.nv))

        def compute_drift(self, r):
            return np.zeros(1)

    robot.update(robot.q0, np.zeros(robot.nv))
    t = JointSum()
    ik = IKSolver(robot, Stack([[t], [PostureTask(robot, gain=1.0)]]), limits=False)
    res = ik.solve(1e-2)
    assert res.status == "solved"
    assert abs(res.qdot.sum() - (0.3 - robot.q0.sum())) < 1e-7


def test_infeasible_hard_rows_are_named_not_solved(robots):
    robot = robots["solo12"]
    q, v, contacts, com = _standing(robot)
    saved = robot.tau_limit.copy()
    try:
        robot.tau_limit[:] = 1e-3  # cannot hold the weight
        idf = InverseDynamics(robot, Stack([[com]]), contacts)
        res = idf.solve()
        assert res.status == "infeasible"
        assert "torque_limits" in res.message or "dynamics" in res.message or "friction" in res.message
        assert res.culprit()
    finally:
        robot.tau_limit[:] = saved


def test_static_robot_carries_its_weight_under_equal_weights(robots):
    """The force reference is the weight share: a static robot carries m g to 1e-6 (issue 11)."""
    for name in ("solo12", "talos"):
        robot = robots[name]
        q, _, contacts, com = _standing(robot)
        post = PostureTask(robot, kp=10.0, weight=1e-3)
        post.set_target_from_robot(robot)
        res = InverseDynamics(robot, Stack([[com, post]]), contacts).solve()
        Fz = sum(float(np.sum(f.reshape(-1, 3)[:, 2])) for f in res.forces.values())
        mg = robot.mass * np.linalg.norm(robot.gravity)
        assert abs(Fz - mg) < 1e-6 * mg, (name, Fz, mg)
        if name == "talos":
            assert np.abs(res.udot).max() < 1e-3
