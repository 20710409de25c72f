"""The compiled plan (wbc/plan.py) and its one-call solver (wbc/solvers/qp.py).

* the plan's vectorised rows equal the tasks' own Python rows (``acceleration_rows`` /
  ``velocity_rows``, the contacts' ``motion_rows`` / ``force_jacobian``) to 1e-12, on an arm, a
  quadruped and a humanoid at random states, targets, gains, weights and masks;
* the solution equals an independent optimum: the rows built from Pinocchio and the task
  definitions in the test, solved by nested least squares (numpy) and certified by its KKT
  conditions (scipy), for equal weights and strict levels, both inverse-dynamics forms, DAQP and
  ProxSuite;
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
from scipy.optimize import lsq_linear

import wbc
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, PostureTask
from wbc.tasks.contact import Contact6D, PointContact


@pytest.fixture(scope="module")
def robots():
    return {name: wbc.load_robot(name) for name in ("ur5", "solo12", "talos")}


def _state(robot, rng, scale=0.3):
    """A state drawn from ``rng`` alone (pin.randomConfiguration draws from Pinocchio's global C++
    generator, whose state depends on whatever ran before in the process)."""
    if not robot.floating_base:  # (ur5: revolute joints, q within the range clipped to +-3 rad)
        q = rng.uniform(robot.model.lowerPositionLimit.clip(-3, 3), robot.model.upperPositionLimit.clip(-3, 3))
    else:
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


# ------------------------------------------------------------------ an independent reference solve
# The optimum these tests compare with is computed here, from Pinocchio called on a fresh Data and the
# task and contact definitions of docs/theory.md §3, §5-§6 (never from the plan's rows or wbc's own
# solvers): the rows are built by hand and the hierarchy solved by nested least squares (numpy's SVD
# lstsq, each level in the nullspace of those above). With inequalities (inverse dynamics: friction
# pyramids, normal-force and torque bounds) the rows active at the plan's answer are held as
# equalities, and the reference is then *certified* optimal on its own: it meets every inequality,
# and each level's KKT conditions hold at it with multipliers of the right sign (scipy's bounded
# least squares, lsq_linear), which for a convex problem is necessary and sufficient.
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class _Pin:
    """Pinocchio's terms at (q, v), on fresh Data: M (symmetric), h = rnea(q, v, 0), LWA frame
    Jacobians and classical drifts, the CoM, its Jacobian and drift."""

    def __init__(self, robot, q, v):
        model = self.model = robot.model
        self.q, self.v, self.robot = q, v, robot
        self.data = d = model.createData()
        M = pin.crba(model, d, q)
        self.M = np.triu(M) + np.triu(M, 1).T
        self.h = pin.rnea(model, d, q, v, np.zeros(model.nv))
        self.acc = model.createData()  # the drifts: forward kinematics at u-dot = 0
        pin.forwardKinematics(model, self.acc, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, self.acc)
        pin.centerOfMass(model, self.acc, q, v, np.zeros(model.nv))
        self.Jcom = pin.jacobianCenterOfMass(model, model.createData(), q)

    def frame(self, fid):
        """(J (6 x nv), drift J-dot v (6), placement) of a frame, LOCAL_WORLD_ALIGNED."""
        J = pin.computeFrameJacobian(self.model, self.model.createData(), self.q, fid, LWA)
        return J, pin.getFrameClassicalAcceleration(self.model, self.acc, fid, LWA).vector, self.acc.oMf[fid]


def _task_terms(P, t):
    """(J, e, drift), all rows, of a built-in task by its definition (docs/theory.md §3.4, §6)."""
    if isinstance(t, ComTask):
        return P.Jcom, t.target - P.acc.com[0], P.acc.acom[0]
    if isinstance(t, PostureTask):
        r = P.robot
        J = np.zeros((t.full_dim, r.nv))
        J[np.arange(t.full_dim), r.nb + t.joint_idx] = 1.0
        return J, t.target - P.q[(7 if r.floating_base else 0) + t.joint_idx], np.zeros(t.full_dim)
    J, a, T = P.frame(t.frame_id)
    if isinstance(t, FramePositionTask):
        return J[:3], t.target - T.translation, a[:3]
    if isinstance(t, FrameOrientationTask):
        return J[3:], pin.log3(t.target @ T.rotation.T), a[3:]
    e = np.concatenate([t.target.translation - T.translation, pin.log3(t.target.rotation @ T.rotation.T)])
    return J, e, a


def _task_rows(P, t, level):
    """sqrt(w) (J, b) of a task's selected rows: velocity b = v_ref + K e; acceleration
    b = a_ref + Kp e + Kd (v_ref - J v) - J-dot v."""
    J, e, drift = _task_terms(P, t)
    if level == "velocity":
        b = t.v_ref + t.gain * e
    else:
        b = t.a_ref + t.kp * e + t.kd * (t.v_ref - J @ P.v) - drift
    sw = np.sqrt(t.weight)[t.mask]
    return sw[:, None] * J[t.mask], sw * b[t.mask]


def _force_jacobian(P, c):
    """The rows mapping v to the velocities of the points a contact's forces act at: a point's origin
    (linear rows), a sole's corners (v + w x r_j = J_lin - [r_j]x J_ang, r_j in world axes)."""
    J, a, T = P.frame(c.frame_id)
    if isinstance(c, PointContact):
        return J[:3]
    return np.vstack([J[:3] - pin.skew(T.rotation @ corner) @ J[3:] for corner in c.corners])


def _lexicographic(levels, n, rcond=1e-10):
    """The lexicographic least-squares optimum of [(A, b)] (level 0 first): each level solved by
    minimum-norm least squares in the nullspace of the levels above (SVD)."""
    x, N = np.zeros(n), np.eye(n)
    for A, b in levels:
        if N.shape[1] == 0:
            break
        AN = A @ N
        z = np.linalg.lstsq(AN, b - A @ x, rcond=rcond)[0]
        x = x + N @ z
        _, s, Vt = np.linalg.svd(AN)
        rank = int(np.sum(s > rcond * s[0])) if s.size and s[0] > 0 else 0
        N = N @ Vt[rank:].T
    return x


def _kkt_residual(x, E, C_up, C_lo, levels):
    """The largest relative KKT residual over the levels at x: level k's gradient
    A_k^T (A_k x - b_k) must be -(E; the levels above; C_up; -C_lo)^T y with y >= 0 on the active
    inequality rows (scipy's lsq_linear finds the best such y). 0: x is lexicographically optimal.
    (Relative to |A| (|A x| + |b|), the gradient's scale: a level met exactly has g ~ 0.)"""
    worst = 0.0
    for k, (A, b) in enumerate(levels):
        g = A.T @ (A @ x - b)
        scale = np.linalg.norm(A) * (np.linalg.norm(A @ x) + np.linalg.norm(b))
        free = np.vstack([E] + [Aj for Aj, _ in levels[:k]])
        B = np.vstack([free, C_up, -C_lo]).T
        lb = np.r_[np.full(free.shape[0], -np.inf), np.zeros(C_up.shape[0] + C_lo.shape[0])]
        y = lsq_linear(B, -g, bounds=(lb, np.inf), method="bvls", tol=1e-14).x
        worst = max(worst, np.linalg.norm(B @ y + g) / scale)
    return worst


def _id_reference(robot, q, v, stack, contacts, x_hat):
    """The inverse-dynamics optimum in (u-dot, F), certified (see the section's comment).

    Hard: the unactuated rows of M u-dot + h = S^T tau + J_f^T F, the contact motion rows
    J_c u-dot = -J-dot_c v - Kd J_c v, and the inequalities active at ``x_hat`` held at their bounds;
    the user levels, the last with each contact's net force regularised toward its weight share of
    m g along its normal (sqrt(reg_weight) rows). Returns (x, [(name, A, b)] of the user levels, tau of
    x, its smallest inequality margin, its largest relative KKT residual)."""
    P = _Pin(robot, q, v)
    nv, nb = robot.nv, robot.nb
    Jf = np.vstack([_force_jacobian(P, c) for c in contacts])
    nF = Jf.shape[0]
    n = nv + nF
    E = [np.hstack([P.M[:nb], -Jf[:, :nb].T])]
    e = [-P.h[:nb]]
    for c in contacts:
        J, a, _ = P.frame(c.frame_id)
        J, a = (J[:3], a[:3]) if isinstance(c, PointContact) else (J, a)
        E.append(np.hstack([J, np.zeros((J.shape[0], nF))]))
        e.append(-a - c.kd * (J @ v))
    E, e = np.vstack(E), np.concatenate(e)
    C, lo, hi = _id_inequalities(robot, P, contacts, Jf)
    Cx = C @ x_hat
    up, dn = Cx >= hi - 1e-6, Cx <= lo + 1e-6  # the rows active at the plan's answer (N, N m)
    user = _user_levels(robot, P, stack, contacts, n)
    levels = [(A, b) for _, A, b in user]
    x = _lexicographic([(np.vstack([E, C[up], C[dn]]), np.concatenate([e, hi[up], lo[dn]]))] + levels, n)
    tau = P.M[nb:] @ x[:nv] + P.h[nb:] - Jf[:, nb:].T @ x[nv:]
    margin = float(min(np.min(C @ x - lo), np.min(hi - C @ x)))
    return x, user, tau, margin, _kkt_residual(x, E, C[up], C[dn], levels)


def _user_levels(robot, P, stack, contacts, n):
    """[(name, A, b)] of the user levels over x = (u-dot, F), the force regularisation on the last."""
    nv = robot.nv
    mg = robot.mass * np.linalg.norm(robot.gravity)
    wsum = sum(c.weight for c in contacts)
    out = []
    for k, lv in enumerate(stack.levels):
        rows = [_task_rows(P, t, "acceleration") for t in lv.tasks]
        A = [np.hstack([J, np.zeros((J.shape[0], n - nv))]) for J, _ in rows]
        b = [b for _, b in rows]
        if k == len(stack.levels) - 1:
            off = nv
            for c in contacts:
                sw = np.sqrt(c.reg_weight)
                R = np.zeros((3, n))
                R[:, off:off + c.nf] = sw * np.tile(np.eye(3), (1, c.nf // 3))
                A.append(R)
                b.append(sw * c.normal * mg * c.weight / wsum)
                off += c.nf
        out.append((lv.name, np.vstack(A), np.concatenate(b)))
    return out


def _id_inequalities(robot, P, contacts, Jf):
    """(C, lo, hi) over x = (u-dot, F): each force inside the square pyramid inscribed in its
    friction cone (faces +-t1, +-t2 about the normal n, slope mu cos(pi/4); a point contact's
    t1 = n x e_x, t2 = n x t1, a sole's its own x and y axes), f_min <= n.f <= w f_max (a sole: per
    corner, a quarter), and -tau_max <= M_a u-dot + h_a - J_f,a^T F <= tau_max."""
    nv, nb, nF = robot.nv, robot.nb, Jf.shape[0]
    rows, lo, hi = [], [], []
    off = nv
    for c in contacts:
        if isinstance(c, PointContact):
            nrm = c.normal
            t1 = np.cross(nrm, [1.0, 0.0, 0.0])
            t1 /= np.linalg.norm(t1)
            t2, fmin, fmax = np.cross(nrm, t1), c.f_min, c.f_max
        else:
            R = P.frame(c.frame_id)[2].rotation
            nrm, t1, t2, fmin, fmax = R[:, 2], R[:, 0], R[:, 1], c.f_min / 4, c.f_max / 4
        mu = c.mu * np.cos(np.pi / 4)
        for j in range(c.nf // 3):
            for d in (t1, -t1, t2, -t2, nrm):
                r = np.zeros(nv + nF)
                r[off + 3 * j:off + 3 * j + 3] = d - (mu * nrm if d is not nrm else 0.0)
                rows.append(r)
            lo += [-np.inf] * 4 + [fmin]
            hi += [0.0] * 4 + [c.weight * fmax]
        off += c.nf
    C = np.vstack(rows + [np.hstack([P.M[nb:], -Jf[:, nb:].T])])
    tmax = robot.tau_limit
    return C, np.r_[lo, -tmax - P.h[nb:]], np.r_[hi, tmax - P.h[nb:]]


@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
@pytest.mark.parametrize("mode", ["equal", "priority"])
@pytest.mark.parametrize("name", ["solo12", "talos"])
@pytest.mark.parametrize("eliminate_tau", [True, False], ids=["reduced", "full"])
def test_id_solution_equals_independent_optimum(robots, name, mode, backend, eliminate_tau):
    """Inverse dynamics, both forms, against the optimum built from Pinocchio and solved by nested
    least squares here (see the section's comment): each user level's residual, the solution itself
    where it is unique (one strictly convex level), and the equations of motion on all nv rows."""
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
        res = InverseDynamics(robot, stack, contacts, backend=backend, eliminate_tau=eliminate_tau).solve()
        assert res.status == "solved", res.message
        x = np.concatenate([res.udot] + [res.forces[c.name] for c in contacts])
        x_ref, user, tau_ref, margin, kkt = _id_reference(robot, q, v, stack, contacts, x)
        # the reference meets every inequality and is certified optimal (measured: margin >= -5.5e-13,
        # KKT residual <= 1.4e-13 relative, rounding)
        assert margin >= -1e-10 and kkt <= 1e-11, (margin, kkt)
        # lexicographic optimum: each level's residual is the reference's, to the back ends' accuracy
        # and the plan's force tie-break (1e-10 / N^2 on the contact forces in every level's QP, which
        # moves a level's residual by ~1e-6): measured at most 3.8e-6 relative (talos, priority)
        for lv_name, A, b in user:
            r_plan, r_ref = np.linalg.norm(A @ x - b), np.linalg.norm(A @ x_ref - b)
            assert abs(r_plan - r_ref) <= 1e-5 * max(1.0, r_ref), (lv_name, r_plan, r_ref)
        if mode == "equal":  # one strictly convex level: the solution itself is unique
            # measured at most 4.9e-8 relative on u-dot; tau 7.9e-6 (the tie-break is 1e-5 of the
            # force regularisation's weight, so the forces, and tau through J_f^T F, move by ~1e-5)
            assert np.abs(res.udot - x_ref[:robot.nv]).max() <= 5e-7 * max(1.0, np.abs(x_ref).max())
            assert np.abs(res.tau - tau_ref).max() <= 3e-5 * max(1.0, np.abs(tau_ref).max())
        # the physics holds on all nv rows: rnea(q, v, u-dot) = S^T tau + J_f^T F (pin.rnea, here)
        P = _Pin(robot, q, v)
        Jf = np.vstack([_force_jacobian(P, c) for c in contacts])
        rhs = np.concatenate([np.zeros(robot.nb), res.tau]) + Jf.T @ x[robot.nv:]
        resid = pin.rnea(robot.model, robot.model.createData(), q, v, res.udot) - rhs
        assert np.abs(resid).max() < 1e-11 * max(1.0, np.abs(P.h).max())  # measured 6.0e-13 relative


@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_idk_priority_equals_independent_optimum(robots, backend):
    """IDK with one task per level (strict priorities, no limits) against the nested least-squares
    optimum of the tasks' rows built from Pinocchio here, level by level."""
    robot = robots["ur5"]
    rng = np.random.default_rng(11)
    for trial in range(5):
        q, _ = _state(robot, rng)
        robot.update(q, np.zeros(robot.nv))
        tasks = _random_tasks(robot, rng, FRAMES["ur5"])
        res = IKSolver(robot, Stack([[t] for t in tasks]), backend=backend, limits=False).solve(1e-2)
        assert res.status == "solved"
        P = _Pin(robot, q, np.zeros(robot.nv))
        levels = [_task_rows(P, t, "velocity") for t in tasks]
        x_ref = _lexicographic(levels, robot.nv)
        for k, (t, (A, b)) in enumerate(zip(tasks, levels)):
            r1, r0 = np.linalg.norm(A @ res.qdot - b), np.linalg.norm(A @ x_ref - b)
            # the strict levels are exact (tests/test_lexicographic.py): measured at most 2.6e-11
            # relative under DAQP, 2.4e-7 under ProxSuite (the reference was the cascade's bound, its
            # proximal term and hold band, until the levels were held exactly; issue 21)
            tol = 2e-6 * max(1.0, r0)
            assert abs(r1 - r0) <= tol, (t.name, r1, r0, tol)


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


@pytest.mark.parametrize("native", [True, False], ids=["kernel", "python"])
def test_check_finite_refuses_exactly_the_entries_past_their_bounds(robots, monkeypatch, native):
    """check_finite's per-tick test (the kernel's one pass, or sums of squares) stands for the
    maxima: entries within MAX_ROW (G, equality targets) and BIG (bounds) pass however many of them
    are large (a sum of squares past MAX_ROW^2 then hands the decision to the maxima); one entry past
    its bound, or a NaN, is refused with its row group named. (A NaN upper bound of an inequality
    row passed before: max(x, nan) is x in Python.)"""
    from wbc.errors import InputError
    from wbc.plan import BIG, MAX_ROW, check_finite

    if native and not wbc.kernel.enabled():
        pytest.skip("the kernel is not built")
    monkeypatch.setenv("WBC_KERNEL", "1" if native else "0")
    robot = robots["solo12"]
    q, v, contacts, com = _standing(robot)
    idf = InverseDynamics(robot, Stack([[com, PostureTask(robot, kp=10.0, weight=1e-3)]]), contacts)
    idf.solve()
    plan = idf.plan
    assert (plan.kernel is not None) == native
    G0, lo0, hi0 = plan.G.copy(), plan.lo.copy(), plan.hi.copy()
    eq = np.flatnonzero(plan.sense == 5)
    ineq = np.flatnonzero(plan.sense != 5)
    group = {r: g.name for g in plan.groups for r in range(g.start, g.stop)}

    def reset():
        plan.G[:], plan.lo[:], plan.hi[:] = G0, lo0, hi0

    def refused(row):
        with pytest.raises(InputError, match="non-finite or absurd rows") as exc:
            check_finite(plan)
        assert group[row] in str(exc.value)
        reset()

    check_finite(plan)  # the tick's own rows pass
    plan.G[:] = 0.9 * MAX_ROW  # sum of squares 0.81 m n MAX_ROW^2 > MAX_ROW^2, every entry within
    plan.hi[eq] = -0.9 * MAX_ROW
    plan.lo[ineq], plan.hi[ineq] = -BIG, BIG  # "no bound" on every inequality row
    check_finite(plan)
    reset()
    r, c = int(eq[-1]), plan.n - 1
    plan.G[r, c] = 1.1 * MAX_ROW
    refused(r)
    plan.G[r, c] = np.nan
    refused(r)
    plan.hi[eq[0]] = -1.1 * MAX_ROW  # an equality row's target
    refused(int(eq[0]))
    plan.lo[ineq[0]] = np.nan
    refused(int(ineq[0]))
    plan.hi[ineq[-1]] = 1.1 * BIG
    refused(int(ineq[-1]))
    plan.hi[ineq[-1]] = np.nan
    refused(int(ineq[-1]))
    plan.lo[ineq[-1]] = -np.inf
    refused(int(ineq[-1]))
