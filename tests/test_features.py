"""The features of the built-in tasks (wbc/tasks/features.py) against Pinocchio, and the plan's rows
against the declarations.

* each feature kind's value, Jacobian and drift equal Pinocchio's, called here on a Data of the
  test's own (forwardKinematics, getFrameJacobian LOCAL_WORLD_ALIGNED, getFrameClassicalAcceleration,
  centerOfMass, jacobianCenterOfMass), and finite differences along q (+) t v: of the frame
  placement / CoM / joint coordinates for the Jacobian, of J v for the drift (the classical
  acceleration at u-dot = 0: v constant along the curve); on ur5 and solo12 at seeded random q, v;
* each feature's error is the target (-) current: current (+) e reaches the target (r + e = r*,
  exp3(e) R = R*, world axes, docs/theory.md §3.4);
* every built-in task of a compiled plan (velocity and acceleration levels, the Python fill and the
  kernel) writes the rows its declaration names: masked pose, position, orientation, CoM and
  posture tasks, their rows of G and of the bounds built here from Pinocchio and the laws of
  docs/theory.md §3.5 / §7.2;
* a Task subclass that declares no feature and implements no ``compute_*`` is refused by name when
  its plan is compiled.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import ConfigError, InputError
from wbc.plan import LevelSpec, compile_plan, fill
from wbc.tasks import ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, PostureTask, Task
from wbc.tasks.features import ComFeature, FrameFeature, JointFeature

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
EPS = 1e-6  # central differences: truncation O(EPS^2 |q'''|), rounding O(1e-16 / EPS)


@pytest.fixture(scope="module")
def robots():
    """Private copies (the tests move their state)."""
    return {name: wbc.load_robot(name) for name in ("ur5", "solo12")}


def _state(robot, seed):
    rng = np.random.default_rng(seed)
    q = robot.random_configuration(rng, scale=0.6)
    v = rng.standard_normal(robot.nv)
    robot.update(q, v)
    return q, v


def _frames(robot):
    """Two frames: the last one (a tool or foot) and one half way along the model."""
    fr = robot.model.frames
    return [fr[len(fr) - 1].name, fr[len(fr) // 2].name]


def _pin_frame(model, q, fid):
    """(oMf, J LWA 6 x nv) of frame ``fid`` at q, on a Data of the test's own."""
    d = model.createData()
    pin.computeJointJacobians(model, d, q)
    pin.updateFramePlacements(model, d)
    return d.oMf[fid].copy(), pin.getFrameJacobian(model, d, fid, LWA).copy()


def _pin_frame_drift(model, q, v, fid):
    d = model.createData()
    pin.forwardKinematics(model, d, q, v, np.zeros(model.nv))
    return pin.getFrameClassicalAcceleration(model, d, fid, LWA).vector.copy()


def _fd(f, model, q, v):
    """d/dt f(q (+) t v) at t = 0, central differences (f returns an array or an SE3; an SE3's rate
    is [r-dot; omega] in world axes, omega from log3(R+ R-^T))."""
    a, b = f(pin.integrate(model, q, EPS * v)), f(pin.integrate(model, q, -EPS * v))
    if isinstance(a, pin.SE3):
        return np.concatenate([(a.translation - b.translation), pin.log3(a.rotation @ b.rotation.T)]) / (2 * EPS)
    return (a - b) / (2 * EPS)


def _fd_columns(f, model, q):
    """The Jacobian of f along each tangent basis direction (nv columns)."""
    return np.column_stack([_fd(f, model, q, e) for e in np.eye(model.nv)])


ROWS = {"pose": slice(0, 6), "position": slice(0, 3), "orientation": slice(3, 6)}


@pytest.mark.parametrize("name", ["ur5", "solo12"])
@pytest.mark.parametrize("part", ["pose", "position", "orientation"])
def test_frame_feature_against_pinocchio(robots, name, part):
    robot = robots[name]
    model = robot.model
    for seed in range(3):
        q, v = _state(robot, seed)
        for frame in _frames(robot):
            fid = robot.frame_id(frame)
            f = FrameFeature(fid, part)
            M, J6 = _pin_frame(model, q, fid)
            r = ROWS[part]
            val = f.value(robot)
            # (the same Pinocchio quantities by another call sequence: measured 0)
            assert np.abs(val.translation - M.translation).max() < 1e-14
            assert np.abs(val.rotation - M.rotation).max() < 1e-14
            J = f.jacobian(robot)
            assert J.shape == (f.dim, robot.nv)
            assert np.abs(J - J6[r]).max() < 1e-14
            # finite differences of the placement: measured <= 2.8e-10 (ur5, solo12)
            Jfd = _fd_columns(lambda qq: _pin_frame(model, qq, fid)[0], model, q)
            assert np.abs(J - Jfd[r]).max() < 3e-9, (frame, np.abs(J - Jfd[r]).max())
            dr = f.drift(robot)
            assert np.abs(dr - _pin_frame_drift(model, q, v, fid)[r]).max() < 1e-13  # measured 0
            # finite differences of J v along q (+) t v (v constant: u-dot = 0): measured <= 2.4e-10
            Jv_fd = _fd(lambda qq: _pin_frame(model, qq, fid)[1] @ v, model, q, v)
            assert np.abs(dr - Jv_fd[r]).max() < 3e-9 * max(1.0, np.abs(Jv_fd).max()), frame


@pytest.mark.parametrize("name", ["ur5", "solo12"])
def test_frame_feature_error_reaches_the_target(robots, name):
    """current (+) e = target: r + e_lin = r*, exp3(e_ang) R = R* (world axes)."""
    robot = robots[name]
    rng = np.random.default_rng(3)
    _state(robot, 4)
    fid = robot.frame_id(_frames(robot)[0])
    M = robot.frame_placement(fid)
    T = pin.SE3(pin.exp3(rng.uniform(-1, 1, 3)) @ M.rotation, M.translation + rng.uniform(-0.3, 0.3, 3))
    e = FrameFeature(fid, "pose").error(robot, T, np.zeros(6))
    assert np.abs(M.translation + e[:3] - T.translation).max() < 1e-15  # measured 0
    assert np.abs(pin.exp3(e[3:]) @ M.rotation - T.rotation).max() < 5e-15  # measured 4.4e-16
    e3 = FrameFeature(fid, "position").error(robot, T.translation, np.zeros(3))
    assert np.abs(M.translation + e3 - T.translation).max() < 1e-15
    e3 = FrameFeature(fid, "orientation").error(robot, T.rotation, np.zeros(3))
    assert np.abs(pin.exp3(e3) @ M.rotation - T.rotation).max() < 5e-15


@pytest.mark.parametrize("name", ["ur5", "solo12"])
def test_com_feature_against_pinocchio(robots, name):
    robot = robots[name]
    model = robot.model
    f = ComFeature()
    com = lambda qq: pin.centerOfMass(model, model.createData(), qq).copy()  # noqa: E731
    jcom = lambda qq: pin.jacobianCenterOfMass(model, model.createData(), qq).copy()  # noqa: E731
    for seed in range(3):
        q, v = _state(robot, 10 + seed)
        d = model.createData()
        pin.centerOfMass(model, d, q, v, np.zeros(model.nv))
        assert np.abs(f.value(robot) - d.com[0]).max() < 3e-15  # measured 2.2e-16
        assert np.abs(f.jacobian(robot) - jcom(q)).max() < 3e-15  # measured 1.5e-16
        assert np.abs(f.jacobian(robot) - _fd_columns(com, model, q)).max() < 1e-9  # measured 1.1e-10
        assert np.abs(f.drift(robot) - d.acom[0]).max() < 3e-14  # measured 2.8e-15
        Jv_fd = _fd(lambda qq: jcom(qq) @ v, model, q, v)  # measured 2.2e-10 (relative)
        assert np.abs(f.drift(robot) - Jv_fd).max() < 3e-9 * max(1.0, np.abs(Jv_fd).max())
        c_star = d.com[0] + np.array([0.1, -0.2, 0.05])
        assert np.abs(f.value(robot) + f.error(robot, c_star, np.zeros(3)) - c_star).max() < 1e-15


@pytest.mark.parametrize("name", ["ur5", "solo12"])
def test_joint_feature_against_pinocchio(robots, name):
    robot = robots[name]
    model = robot.model
    idx = np.array([robot.na - 1, 0, robot.na // 2])  # out of order: the task's axes keep it
    f = JointFeature.of(robot, idx)
    names = [model.names[i] for i in range(1, model.njoints) if model.joints[i].nv == 1]  # the actuated
    assert [robot.joint_index(n) for n in names] == list(range(robot.na))
    qi = np.array([model.joints[model.getJointId(names[j])].idx_q for j in idx])
    for seed in range(2):
        q, v = _state(robot, 20 + seed)
        assert np.array_equal(f.value(robot), q[qi])
        Jfd = _fd_columns(lambda qq: qq[qi], model, q)  # measured 8.2e-11 (rounding of q +- EPS e_i)
        assert np.abs(f.jacobian(robot) - Jfd).max() < 1e-9
        assert np.array_equal(f.drift(robot), np.zeros(3))
        q_star = q[qi] + np.array([0.1, -0.2, 0.3])
        assert np.abs(q[qi] + f.error(robot, q_star, np.zeros(3)) - q_star).max() < 1e-15


def test_builtin_tasks_declare_their_feature(robots):
    robot = robots["solo12"]
    fr = "FL_FOOT"
    fid = robot.frame_id(fr)
    for cls, part, cols in ((FramePoseTask, "pose", range(6)), (FramePositionTask, "position", range(3)),
                            (FrameOrientationTask, "orientation", range(3, 6))):
        f = cls(fr, robot).feature
        assert type(f) is FrameFeature and f.frame_id == fid and f.part == part
        assert f.cols.tolist() == list(cols)
    assert type(ComTask(robot).feature) is ComFeature
    p = PostureTask(robot, joints=["HR_KFE", "FL_HAA"])
    assert type(p.feature) is JointFeature
    assert p.feature.cols.tolist() == [robot.joint_index("HR_KFE"), robot.joint_index("FL_HAA")]
    with pytest.raises(InputError, match="part must be one of"):
        FrameFeature(fid, "twist")
    with pytest.raises(InputError, match="frame_id must be a frame index"):
        FrameFeature("FL_FOOT", "pose")


def _tasks(robot, rng):
    """Masked built-in tasks of every kind, random gains, weights, targets and reference rates."""
    fr = _frames(robot)[0]
    out = []
    for cls, m, mask in ((FramePoseTask, 6, [1, 0, 1, 1, 1, 0]), (FramePositionTask, 3, [0, 1, 1]),
                         (FrameOrientationTask, 3, [1, 0, 1]), (ComTask, 3, [1, 1, 0]),
                         (PostureTask, robot.na, None)):
        kw = dict(kp=rng.uniform(1, 100, m), kd=rng.uniform(1, 20, m), gain=rng.uniform(0.5, 5, m),
                  weight=rng.uniform(0.1, 3, m), mask=None if mask is None else np.array(mask, bool))
        t = cls(fr, robot, **kw) if cls in (FramePoseTask, FramePositionTask, FrameOrientationTask) else cls(robot, **kw)
        t.set_reference_derivatives(rng.standard_normal(m), rng.standard_normal(m))
        out.append(t)
    pose, pos, ori, com, post = out
    M = robot.frame_placement(pose.frame_id)
    pose.set_target(pin.SE3(pin.exp3(rng.uniform(-0.5, 0.5, 3)) @ M.rotation, M.translation + rng.uniform(-0.1, 0.1, 3)))
    pos.set_target(M.translation + rng.uniform(-0.1, 0.1, 3))
    ori.set_target(pin.exp3(rng.uniform(-0.5, 0.5, 3)) @ M.rotation)
    com.set_target(robot.com + rng.uniform(-0.05, 0.05, 3))
    post.set_target(robot.joint_positions(robot.q) + rng.uniform(-0.2, 0.2, robot.na))
    return out


def _expected_rows(robot, t, q, v, level):
    """(sqrt(w) J, sqrt(w) b) of task ``t``'s selected axes, from Pinocchio calls made here and the
    laws v_ref + K e (velocity, docs/theory.md §3.5) or a_ref + Kp e + Kd (v_ref - J v) - J-dot v
    (acceleration, §7.2)."""
    model = robot.model
    if isinstance(t, PostureTask):
        off = 7 if robot.floating_base else 0
        J = np.zeros((t.full_dim, robot.nv))
        J[np.arange(t.full_dim), robot.nb + t.joint_idx] = 1.0
        e, drift = t.target - q[off + t.joint_idx], np.zeros(t.full_dim)
    elif isinstance(t, ComTask):
        d = model.createData()
        pin.centerOfMass(model, d, q, v, np.zeros(model.nv))
        J, e, drift = pin.jacobianCenterOfMass(model, d, q), t.target - d.com[0], d.acom[0].copy()
    else:
        M, J6 = _pin_frame(model, q, t.frame_id)
        a6 = _pin_frame_drift(model, q, v, t.frame_id)
        T = t.target if isinstance(t, FramePoseTask) else None
        r_star = T.translation if T is not None else (t.target if isinstance(t, FramePositionTask) else None)
        R_star = T.rotation if T is not None else (t.target if isinstance(t, FrameOrientationTask) else None)
        e6 = np.concatenate([r_star - M.translation if r_star is not None else np.zeros(3),
                             pin.log3(R_star @ M.rotation.T) if R_star is not None else np.zeros(3)])
        r = slice(0, 6) if T is not None else slice(0, 3) if r_star is not None else slice(3, 6)
        J, e, drift = J6[r], e6[r], a6[r]
    if level == "velocity":
        b = t.v_ref + t.gain * e
    else:
        b = t.a_ref + t.kp * e + t.kd * (t.v_ref - J @ v) - drift
    ax = t.mask
    sw = np.sqrt(t.weight[ax])
    return sw[:, None] * J[ax], sw * b[ax]


@pytest.mark.parametrize("name", ["ur5", "solo12"])
@pytest.mark.parametrize("level", ["velocity", "acceleration"])
@pytest.mark.parametrize("kernel", ["0", "1"])
def test_plan_reads_the_rows_each_declaration_names(robots, monkeypatch, name, level, kernel):
    """The rows of G and the bounds of every built-in task equal the rows built here from
    Pinocchio (measured <= 2.4e-16 on G, 5.7e-16 on the bounds relative to their size)."""
    robot = robots[name]
    monkeypatch.setenv("WBC_KERNEL", kernel)
    rng = np.random.default_rng(11)
    q, v = _state(robot, 30)
    tasks = _tasks(robot, rng)
    plan = compile_plan(robot, [LevelSpec("a", tasks=tasks[:2]), LevelSpec("b", tasks=tasks[2:])], [],
                        level_kind=level, dt=1e-2)
    assert (plan.kernel is not None) == (kernel == "1")
    for seed in range(2):
        q, v = _state(robot, 31 + seed)
        fill(plan, robot, 1e-2)
        for t in tasks:
            g = next(x for x in plan.groups if x.name == t.name)
            assert g.stop - g.start == t.dim
            G, b = _expected_rows(robot, t, q, v, level)
            assert np.abs(plan.G[g.start:g.stop, :robot.nv] - G).max() < 3e-15, t.name
            assert np.abs(plan.hi[g.start:g.stop] - b).max() < 6e-15 * max(1.0, np.abs(b).max()), t.name
            assert np.array_equal(plan.lo[g.start:g.stop], plan.hi[g.start:g.stop])
            # and the task's own rows (wbc/tasks/base.py) read the same feature
            J, bt = t.velocity_rows(robot, 1e-2) if level == "velocity" else t.acceleration_rows(robot, 1e-2)
            sw = np.sqrt(t.row_weights())
            assert np.abs(sw[:, None] * J - G).max() < 3e-15, t.name  # measured 2.4e-16
            assert np.abs(sw * bt - b).max() < 6e-15 * max(1.0, np.abs(b).max()), t.name  # 2.7e-16


class _NoRows(Task):
    """A user's task that declares no feature and implements none of the compute_*."""


def test_task_without_feature_or_rows_is_named_at_compile(robots):
    robot = robots["ur5"]
    _state(robot, 0)
    t = _NoRows("mine", 3)
    with pytest.raises(ConfigError, match=r"task 'mine' \(_NoRows\) declares no feature.*compute_error"):
        compile_plan(robot, [LevelSpec("a", tasks=[t])], [], level_kind="velocity", dt=1e-2)
