"""The compiled model pass (wbc.kernel.gather) against Pinocchio called from Python.

The reference for every output is Pinocchio's Python API on a separate ``Data``:
``computeAllTerms`` + ``updateFramePlacements``, then per frame ``getFrameJacobian`` (LOCAL_WORLD_ALIGNED),
``oMf`` and ``getFrameClassicalAcceleration`` (LOCAL_WORLD_ALIGNED), and ``M``, ``nle``, ``com[0]``,
``Jcom``. Both run the same library, so they must agree to rounding (1e-12) at random states of an
arm (ur5), a quadruped (solo12) and a humanoid (talos). The Data the kernel leaves behind must also
equal the reference's (the Python side reads it after the kernel). Bad input raises InputError from
the Python wrapper, and the C++ boundary rejects it on its own when called directly.
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc import kernel
from wbc._kernel import gather as raw_gather
from wbc.errors import InputError

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TOL = 1e-12
ROBOTS = ["ur5", "solo12", "talos"]
_CACHE: dict[str, wbc.RobotModel] = {}


def robot_of(name: str) -> wbc.RobotModel:
    if name not in _CACHE:
        _CACHE[name] = wbc.load_robot(name)
    return _CACHE[name]


def frames_of(robot: wbc.RobotModel, rng: np.random.Generator) -> np.ndarray:
    """The profile's feet (if any), the last frame, the universe frame and a few random ones."""
    feet = [robot.frame_id(f) for f in (robot.profile.feet if robot.profile and robot.profile.feet else [])]
    extra = rng.choice(robot.model.nframes, size=4, replace=False).tolist()
    return np.array(feet + [robot.model.nframes - 1, 0] + extra, dtype=np.int32)


def random_state(robot: wbc.RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return robot.random_configuration(rng), 2.0 * rng.standard_normal(robot.nv)


def reference(model: pin.Model, q: np.ndarray, v: np.ndarray, ids: np.ndarray):
    d = model.createData()
    pin.computeAllTerms(model, d, q, v)
    pin.updateFramePlacements(model, d)
    J = np.vstack([pin.getFrameJacobian(model, d, int(f), LWA) for f in ids]) if len(ids) else np.zeros((0, model.nv))
    pose = np.array([np.r_[d.oMf[int(f)].rotation.ravel(), d.oMf[int(f)].translation] for f in ids]).reshape(-1, 12)
    acc = np.array([pin.getFrameClassicalAcceleration(model, d, int(f), LWA).vector for f in ids]).reshape(-1, 6)
    return d, kernel.GatherBuffers(J, pose, acc, d.M.copy(), d.nle.copy(), d.com[0].copy(), d.Jcom.copy())


@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_gather_matches_pinocchio(name):
    robot = robot_of(name)
    rng = np.random.default_rng(15)
    data = robot.model.createData()
    worst = 0.0
    for _ in range(5):
        q, v = random_state(robot, rng)
        ids = frames_of(robot, rng)
        out = kernel.GatherBuffers.allocate(robot.nv, len(ids))
        for a in (out.J, out.pose, out.acc, out.M, out.nle, out.com, out.Jcom):
            a.fill(np.nan)  # every entry must be written
        kernel.gather_into(robot.model, data, q, v, ids, out)
        d_ref, ref = reference(robot.model, q, v, ids)
        for field in ("J", "pose", "acc", "M", "nle", "com", "Jcom"):
            got, want = getattr(out, field), getattr(ref, field)
            assert got.shape == want.shape, field
            err = float(np.max(np.abs(got - want))) if got.size else 0.0
            assert err <= TOL, f"{name} {field}: max error {err:.3g}"
            worst = max(worst, err)
        # the shared Data is left as the Python path leaves it
        assert np.max(np.abs(data.M - d_ref.M)) <= TOL
        assert np.max(np.abs(data.Ag - d_ref.Ag)) <= TOL
        for f in ids:
            assert np.max(np.abs(data.oMf[int(f)].homogeneous - d_ref.oMf[int(f)].homogeneous)) <= TOL
    print(f"{name}: worst |kernel - pinocchio| = {worst:.3g}")


def test_gather_no_frames_and_repeated_frames():
    robot = robot_of("solo12")
    rng = np.random.default_rng(1)
    q, v = random_state(robot, rng)
    out = kernel.GatherBuffers.allocate(robot.nv, 0)
    kernel.gather_into(robot.model, robot.model.createData(), q, v, np.zeros(0, dtype=np.int32), out)
    _, ref = reference(robot.model, q, v, np.zeros(0, dtype=np.int32))
    assert np.max(np.abs(out.M - ref.M)) <= TOL
    foot = robot.frame_id(robot.profile.feet[0])
    out2 = kernel.GatherBuffers.allocate(robot.nv, 2)
    kernel.gather_into(robot.model, robot.model.createData(), q, v, np.array([foot, foot], dtype=np.int32), out2)
    assert np.array_equal(out2.J[:6], out2.J[6:]) and np.array_equal(out2.acc[0], out2.acc[1])


def _call(robot, **override):
    """gather on solo12's feet with valid arguments, except those in ``override``."""
    ids = np.array([robot.frame_id(f) for f in robot.profile.feet], dtype=np.int32)
    out = kernel.GatherBuffers.allocate(robot.nv, len(ids))
    args = dict(model=robot.model, data=robot.model.createData(), q=robot.q0.copy(), v=np.zeros(robot.nv),
                frame_ids=ids, J=out.J, pose=out.pose, acc=out.acc, M=out.M, nle=out.nle, com=out.com, Jcom=out.Jcom)
    args.update(override)
    return args


def _bad_cases(robot):
    nv, k = robot.nv, len(robot.profile.feet)
    ro = np.zeros((3, nv))
    ro.flags.writeable = False
    nan_v = np.zeros(nv)
    nan_v[3] = np.nan
    other = robot_of("ur5")
    # case -> (the arguments that differ, a word the error message must contain)
    return {
        "q size": (dict(q=np.zeros(robot.nq + 1)), "q has extent"),
        "q list": (dict(q=robot.q0.tolist()), "q must be"),
        "v nan": (dict(v=nan_v), "v has a non-finite entry at index 3"),
        "q inf": (dict(q=np.full(robot.nq, np.inf)), "q has a non-finite"),
        "frame out of range": (dict(frame_ids=np.array([0] * (k - 1) + [robot.model.nframes], dtype=np.int32)),
                               f"frame_ids\\[{k - 1}\\] = {robot.model.nframes} is not a frame"),
        "negative frame": (dict(frame_ids=np.array([-1] + [0] * (k - 1), dtype=np.int32)), "frame_ids\\[0\\] = -1"),
        "frame ids int64": (dict(frame_ids=np.zeros(k, dtype=np.int64)), "frame_ids must have dtype int32"),
        "J rows": (dict(J=np.zeros((6 * k - 1, nv))), "J has extent"),
        "J float32": (dict(J=np.zeros((6 * k, nv), dtype=np.float32)), "J must have dtype float64"),
        "J Fortran order": (dict(J=np.zeros((6 * k, nv), order="F")), "J must be a writable C-contiguous"),
        "pose shape": (dict(pose=np.zeros((k, 16))), "pose has extent"),
        "acc strided": (dict(acc=np.zeros((k, 12))[:, ::2]), "acc must be"),
        "M list": (dict(M=[[0.0] * nv] * nv), "M must be"),
        "M 1-D": (dict(M=np.zeros(nv * nv)), "M must have 2 dimension"),
        "nle size": (dict(nle=np.zeros(nv + 1)), "nle has extent"),
        "com size": (dict(com=np.zeros(4)), "com has extent"),
        "Jcom read-only": (dict(Jcom=ro), "Jcom must be a writable"),
        "data of another model": (dict(data=other.model.createData()), "data was not created by this model"),
        "data not a data": (dict(data=np.zeros(3)), "data must be a pinocchio.Data"),
        "model not a model": (dict(model="solo12"), "model must be a pinocchio.Model"),
    }


@pytest.mark.parametrize("case", list(_bad_cases(robot_of("solo12"))))
def test_bad_input_raises_input_error(case):
    robot = robot_of("solo12")
    override, message = _bad_cases(robot)[case]
    with pytest.raises(InputError, match=message):
        kernel.gather(**_call(robot, **override))


@pytest.mark.parametrize("case", list(_bad_cases(robot_of("solo12"))))
def test_cpp_boundary_rejects_bad_buffers_on_its_own(case):
    """Called directly, the extension raises a plain TypeError/ValueError instead of touching memory."""
    robot = robot_of("solo12")
    override, message = _bad_cases(robot)[case]
    with pytest.raises((TypeError, ValueError), match=message):
        raw_gather(*_call(robot, **override).values())


def test_cpp_boundary_rejects_wrong_argument_count():
    with pytest.raises(TypeError, match="12 arguments"):
        raw_gather(1, 2, 3)


# ---------------------------------------------------------------------------------- the plan's fill
# The kernel's fill of a compiled plan (wbc.kernel.PlanKernel) against the Python fill of the same
# structure (WBC_KERNEL=0, the reference): two formulations over the same stack and contacts, one
# compiled with the kernel and one without, filled at the same random states, targets, gains,
# weights, masks, ramp weights and anchors; every buffer the fill writes must agree to 1e-12
# (relative to the entry's magnitude where it exceeds 1: M and h reach hundreds on Talos).
from wbc.formulations.idk import IKSolver  # noqa: E402
from wbc.formulations.inverse_dynamics import InverseDynamics  # noqa: E402
from wbc.plan import fill as plan_fill  # noqa: E402
from wbc.stack import Stack  # noqa: E402
from wbc.tasks import ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, PostureTask  # noqa: E402
from wbc.tasks.base import Task  # noqa: E402
from wbc.tasks.contact import Contact6D, PointContact  # noqa: E402
from wbc.tasks.limits import JointLimits  # noqa: E402

#: (record, field) of the plan buffers the fills write (wbc/plan_records.py; "": the plan itself)
BUFFERS = (("", "G"), ("", "lo"), ("", "hi"), ("feat", "Jfeat"), ("feat", "drift"), ("feat", "val"), ("feat", "rot"),
           ("feat", "Jv"), ("tasks", "e"), ("tasks", "rhs"), ("tasks", "J"), ("contact", "rhs"), ("contact", "J"),
           ("contact", "Jf"), ("contact", "cweights"), ("force_reg", "share"))
TASK_FRAMES = {"ur5": ["tool0", "wrist_2_link", "forearm_link"], "solo12": ["base_link", "FL_FOOT", "HR_FOOT"],
               "talos": ["torso_2_link", "gripper_left_joint", "left_sole_link", "arm_right_4_link"]}


class JointSum(Task):
    """A user's own task (a Python entry of the plan): the sum of the joint positions."""

    def __init__(self):
        super().__init__("joint_sum", 1, gain=1.0, kp=5.0, kd=1.0)
        self.target = 0.3

    def compute_error(self, r):
        return np.array([self.target - r.q[-r.na:].sum()])

    def compute_jacobian(self, r):
        J = np.zeros((1, r.nv))
        J[0, r.nb:] = 1.0
        return J

    def compute_drift(self, r):
        return np.zeros(1)


def _tasks(robot, rng):
    tasks = []
    for i, f in enumerate(TASK_FRAMES[robot.name]):
        kind = i % 3
        kw = dict(kp=float(rng.uniform(1, 200)), kd=float(rng.uniform(1, 30)), gain=float(rng.uniform(0.5, 5)),
                  weight=rng.uniform(0.1, 3.0, 6 if kind == 0 else 3))
        if kind == 0:
            t = FramePoseTask(f, robot, name=f"pose{i}", **kw)
            t.set_mask(np.array([True, True, False, True, False, True]) if i else np.ones(6, bool))
        elif kind == 1:
            t = FramePositionTask(f, robot, name=f"pos{i}", **kw)
        else:
            t = FrameOrientationTask(f, robot, name=f"ori{i}", **kw)
            t.set_mask(np.array([True, False, True]))
        tasks.append(t)
    if robot.floating_base:
        tasks.append(ComTask(robot, kp=float(rng.uniform(10, 100)), weight=rng.uniform(0.5, 2, 3)))
    post = PostureTask(robot, kp=float(rng.uniform(1, 20)), weight=float(rng.uniform(1e-3, 1e-1)), gain=1.0)
    mask = np.ones(robot.na, bool)
    mask[rng.choice(robot.na, size=2, replace=False)] = False
    post.set_mask(mask)
    return tasks + [post, JointSum()]


def _near_rotation(robot, frame_id, rng) -> np.ndarray:
    """A target rotation within 2.5 rad of the frame's current one: log3 is ill-conditioned near pi
    (its derivative grows as 1/sin(theta)), where the two paths' 3x3 products, rounded differently
    by numpy's BLAS and by Eigen, would give orientation errors that differ by far more than 1e-12."""
    w = rng.standard_normal(3)
    w *= rng.uniform(0.0, 2.5) / np.linalg.norm(w)
    return robot.frame_placement(frame_id).rotation @ pin.exp3(w)


def _retarget(tasks, robot, rng):
    """New targets, reference derivatives, gains and weights (the plan syncs them by version)."""
    for t in tasks:
        if isinstance(t, FramePoseTask):
            t.set_target(pin.SE3(_near_rotation(robot, t.frame_id, rng), 0.2 * rng.standard_normal(3)),
                         velocity=rng.standard_normal(6), acceleration=rng.standard_normal(6))
        elif isinstance(t, FramePositionTask):
            t.set_target(0.3 * rng.standard_normal(3), velocity=rng.standard_normal(3))
        elif isinstance(t, FrameOrientationTask):
            t.set_target(_near_rotation(robot, t.frame_id, rng), acceleration=rng.standard_normal(3))
        elif isinstance(t, ComTask):
            t.set_target(np.array([0, 0, 0.4]) + 0.05 * rng.standard_normal(3), velocity=rng.standard_normal(3))
        elif isinstance(t, PostureTask):
            t.set_target(robot.joint_positions(robot.q0) + 0.2 * rng.standard_normal(robot.na))
        if not isinstance(t, JointSum):
            t.kp = float(rng.uniform(1, 100))
            t.weight = rng.uniform(0.1, 2.0, t.mask.size)


def _contacts(robot, rng):
    if robot.name == "talos":
        return [Contact6D(f, robot, mu=float(rng.uniform(0.3, 0.9)), kd=float(rng.uniform(0, 5)))
                for f in ("left_sole_link", "right_sole_link")]
    if robot.name == "solo12":
        return [PointContact(f, robot, mu=0.7, kd=2.0, kp=(10.0 if i % 2 else 0.0), n_faces=4 + i)
                for i, f in enumerate(robot.profile.feet)]
    return []


def _state(robot, rng):
    q = robot.random_configuration(rng, scale=0.5)
    if robot.floating_base:
        q[:3] = 0.1 * rng.standard_normal(3) + np.array([0, 0, 0.5])
    return q, rng.standard_normal(robot.nv)


def _compare(ref, ker) -> float:
    worst = 0.0
    for rec, name in BUFFERS:
        a, b = (getattr(getattr(p, rec) if rec else p, name) for p in (ker, ref))
        assert a.shape == b.shape, name
        if a.size == 0:
            continue
        err = float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))
        assert err <= TOL, f"{name}: kernel and Python fill differ by {err:.3g}"
        worst = max(worst, err)
    return worst


SEED_OFFSET = int(os.environ.get("WBC_TEST_SEED", "0"))  # another seed: WBC_TEST_SEED=N
FILL_CASES = [("ur5", "velocity", {}), ("ur5", "acceleration", {}),
              ("ur5", "acceleration", dict(joint_limits=True)), ("solo12", "velocity", {}),
              ("solo12", "acceleration", {}), ("solo12", "acceleration", dict(force_reference="contact")),
              ("solo12", "acceleration", dict(eliminate_tau=False, joint_limits=True)),
              ("talos", "acceleration", {}), ("talos", "acceleration", dict(force_reference="contact")),
              ("talos", "acceleration", dict(eliminate_tau=False, joint_limits=True)),
              # no contacts: the physics rows are filled all the same (wbc.plan.PhysicsLayout)
              ("ur5", "acceleration", dict(eliminate_tau=False, joint_limits=True)),
              ("solo12", "acceleration", dict(contacts=False)),
              ("talos", "acceleration", dict(contacts=False, eliminate_tau=False))]


@pytest.mark.parametrize("name,level,options", FILL_CASES,
                         ids=[f"{n}-{lv}-{'-'.join(o) or 'default'}" for n, lv, o in FILL_CASES])
def test_kernel_fill_equals_python_fill(name, level, options, monkeypatch):
    robot = robot_of(name)
    rng = np.random.default_rng([FILL_CASES.index((name, level, options)), SEED_OFFSET])
    q, v = _state(robot, rng)
    robot.update(q, v)
    tasks = _tasks(robot, rng)
    stack = Stack([tasks[:2], tasks[2:]])
    kw = {k: o for k, o in options.items() if k != "contacts"}
    contacts = _contacts(robot, rng) if level == "acceleration" and options.get("contacts", True) else []

    def formulation():
        if level == "velocity":
            return IKSolver(robot, stack, dt=1e-2)
        return InverseDynamics(robot, stack, contacts, dt=1e-3, **kw)

    monkeypatch.setenv("WBC_KERNEL", "0")  # read when a plan is compiled
    ref = formulation()
    ref.ensure_plan(ref.dt)
    monkeypatch.setenv("WBC_KERNEL", "1")
    ker = formulation()
    ker.ensure_plan(ker.dt)
    worst = 0.0
    for tick in range(6):
        q, v = _state(robot, rng)
        robot.update(q, v)
        _retarget(tasks, robot, rng)
        for i, c in enumerate(contacts):
            c.weight = 0.0 if (tick + i) % 4 == 0 else float(rng.uniform(0, 1))  # ramps, one may be off
            c.anchor = robot.frame_position(c.frame_id) + 0.01 * rng.standard_normal(3) \
                if isinstance(c, PointContact) else c.anchor
            if options.get("force_reference") == "contact":
                c.f_ref[:] = rng.standard_normal(c.nf) * 20.0
            if isinstance(c, Contact6D):  # the Python fill reads a sole's friction and size every tick
                c.mu, c.f_max = float(rng.uniform(0.3, 0.9)), float(rng.uniform(100, 1e4))
                c.corners *= rng.uniform(0.9, 1.1)
        p_ref, p_ker = ref.ensure_plan(ref.dt), ker.ensure_plan(ker.dt)
        assert p_ref.kernel is None and p_ker.kernel is not None
        gain, a_max = float(rng.uniform(0.1, 1.0)), float(rng.uniform(5, 100))
        for p in (p_ref, p_ker):  # the joint limits' parameters, and (tick 3) their arrays replaced
            for e in p.py_constraints:
                cn = e.constraint
                if isinstance(cn, JointLimits):
                    cn.gain, cn.a_max = gain, a_max
                    if tick == 3:
                        cn.lo, cn.hi = cn.lo - 0.05, cn.hi + 0.05
        plan_fill(p_ref, robot, ref.dt)
        plan_fill(p_ker, robot, ker.dt)
        worst = max(worst, _compare(p_ref, p_ker))
    print(f"{name} {level} {options}: worst relative difference {worst:.3g}")


@pytest.mark.parametrize("kernel_on", ["0", "1"])
@pytest.mark.parametrize("name,eliminate_tau", [("solo12", True), ("solo12", False), ("ur5", True), ("ur5", False)])
def test_no_contact_physics_rows_against_pinocchio(name, eliminate_tau, kernel_on, monkeypatch):
    """Without contacts the physics rows hold M and h all the same (issue 19 item 1: on main a6e6e06
    they stayed zero on both paths): the dynamics rows [M_u | -S_u^T] = -h_u (tau eliminated: the nb
    base rows; full form: all nv rows), the torque-limit rows M_a u-dot within -tau_max - h_a ..
    tau_max - h_a (full form: the tau block within +-tau_max), against pin.crba and pin.rnea here."""
    monkeypatch.setenv("WBC_KERNEL", kernel_on)
    robot = robot_of(name)
    rng = np.random.default_rng(9)
    q, v = _state(robot, rng)
    robot.update(q, v)
    form = InverseDynamics(robot, Stack([[PostureTask(robot, kp=10.0)]]), [], eliminate_tau=eliminate_tau)
    plan = form.ensure_plan(form.dt)
    assert (plan.kernel is not None) == (kernel_on == "1")
    plan_fill(plan, robot, form.dt)
    d = robot.model.createData()
    M = pin.crba(robot.model, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(robot.model, d, q, v, np.zeros(robot.nv))
    nv, nb, tmax = robot.nv, robot.nb, robot.tau_limit
    groups = {g.name: slice(g.start, g.stop) for g in plan.groups}
    scale = max(1.0, np.abs(M).max(), np.abs(h).max())
    nd = nb if eliminate_tau else nv
    if nd:
        dr = groups["dynamics"]
        assert plan.G[dr, :nv].shape == (nd, nv)
        assert np.abs(plan.G[dr, :nv] - M[:nd]).max() <= 1e-12 * scale
        assert np.abs(plan.lo[dr] + h[:nd]).max() <= 1e-12 * scale and np.array_equal(plan.lo[dr], plan.hi[dr])
        if not eliminate_tau:  # -S^T tau: the actuated rows of the tau block
            assert np.array_equal(plan.G[dr, nv:], -np.vstack([np.zeros((nb, robot.na)), np.eye(robot.na)]))
    else:
        assert "dynamics" not in groups
    tl = groups["torque_limits"]
    if eliminate_tau:
        assert np.abs(plan.G[tl, :nv] - M[nb:]).max() <= 1e-12 * scale
        assert np.abs(plan.lo[tl] - (-tmax - h[nb:])).max() <= 1e-12 * scale
        assert np.abs(plan.hi[tl] - (tmax - h[nb:])).max() <= 1e-12 * scale
    else:
        assert np.array_equal(plan.G[tl], np.hstack([np.zeros((robot.na, nv)), np.eye(robot.na)]))
        assert np.array_equal(plan.lo[tl], -tmax) and np.array_equal(plan.hi[tl], tmax)


def test_kernel_solution_equals_python_solution(monkeypatch):
    """Same buffers, same solver: the solved torques and forces agree too (solo12 balance)."""
    robot = robot_of("solo12")
    rng = np.random.default_rng(5)
    q = robot.standing_configuration()
    robot.update(q, np.zeros(robot.nv))
    com = ComTask(robot, kp=50.0)
    com.set_target_from_robot(robot)
    post = PostureTask(robot, kp=10.0, weight=1e-3)
    contacts = [PointContact(f, robot) for f in robot.profile.feet]
    stack = Stack([[com, post]])
    monkeypatch.setenv("WBC_KERNEL", "0")
    ref = InverseDynamics(robot, stack, contacts)
    ref.ensure_plan(ref.dt)
    monkeypatch.setenv("WBC_KERNEL", "1")
    ker = InverseDynamics(robot, stack, contacts)
    ker.ensure_plan(ker.dt)
    assert ref.plan.kernel is None and ker.plan.kernel is not None
    for _ in range(3):
        robot.update(q, 0.1 * rng.standard_normal(robot.nv))
        a, b = ref.solve(), ker.solve()
        assert a.status == b.status == "solved"
        assert np.max(np.abs(a.tau - b.tau)) <= 1e-9 * max(1.0, np.max(np.abs(a.tau)))


def test_kernel_bind_rejects_a_corrupt_plan(monkeypatch):
    """An index that points outside its buffer is refused when the plan is bound, not used."""
    robot = robot_of("solo12")
    robot.update(robot.standing_configuration(), np.zeros(robot.nv))
    monkeypatch.setenv("WBC_KERNEL", "0")
    form = InverseDynamics(robot, Stack([[ComTask(robot)]]), [PointContact(f, robot) for f in robot.profile.feet])
    plan = form.ensure_plan(form.dt)
    plan.contact.dst[0] = plan.G.shape[0]  # one past the last row
    with pytest.raises(InputError, match="contact.dst"):
        kernel.PlanKernel(plan, robot)
    plan.contact.dst[0] = 0
    plan.tasks.src[0] = -1
    with pytest.raises(InputError, match="tasks.src"):
        kernel.PlanKernel(plan, robot)


def test_wbc_kernel_env_selects_the_path(monkeypatch):
    robot = robot_of("ur5")
    robot.update(robot.q0, np.zeros(robot.nv))
    stack = Stack([[PostureTask(robot, gain=1.0)]])
    monkeypatch.setenv("WBC_KERNEL", "0")
    assert not kernel.enabled() and IKSolver(robot, stack).ensure_plan(1e-3).kernel is None
    monkeypatch.setenv("WBC_KERNEL", "1")
    assert kernel.enabled() and IKSolver(robot, stack).ensure_plan(1e-3).kernel is not None
    monkeypatch.delenv("WBC_KERNEL")
    assert kernel.enabled()  # built: the default


@pytest.mark.slow
def test_property_suite_through_the_kernel(monkeypatch):
    """The reliability issue's property-based suite (tests/test_properties.py), with the kernel required:
    no NaN, an answer within the watchdog, statuses consistent with the recomputed residuals, the
    priority property and DAQP/ProxSuite agreement hold on the compiled fill as on the Python one."""
    import test_properties as props  # tests/ is on sys.path (pytest's rootdir insertion)

    monkeypatch.setenv("WBC_KERNEL", "1")
    props.test_arm_idk()
    for name in ("solo12", "talos"):
        props.test_legged_inverse_dynamics(name=name)


def test_default_path_is_the_kernel_when_built(monkeypatch):
    """With WBC_KERNEL unset the plans use the kernel, so every other test runs through it too."""
    monkeypatch.delenv("WBC_KERNEL", raising=False)
    robot = robot_of("solo12")
    robot.update(robot.standing_configuration(), np.zeros(robot.nv))
    form = InverseDynamics(robot, Stack([[ComTask(robot)]]), [PointContact(f, robot) for f in robot.profile.feet])
    assert form.ensure_plan(form.dt).kernel is not None


# ---------------------------------------------------------------------------------- the model update
@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_model_update_equals_python_update(name, monkeypatch):
    """RobotModel.update's compiled pass writes what its Python pass writes (M, nle, g, b, com and the
    Data the frame queries read), and rejects the same states with the same named InputError."""
    # both loaded here: the module's cached robot may have been loaded under another test's
    # WBC_KERNEL=0 (the order depends on how xdist shares the tests out)
    monkeypatch.delenv("WBC_KERNEL", raising=False)
    ker = wbc.load_robot(name)
    assert ker._kernel_update is not None
    monkeypatch.setenv("WBC_KERNEL", "0")
    ref = wbc.load_robot(name)
    assert ref._kernel_update is None
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, v = random_state(ker, rng)
        ref.update(q, v)
        ker.update(q, v)
        for a, b in ((ker.M, ref.M), (ker.nle, ref.nle), (ker.g, ref.g), (ker.b, ref.b), (ker.com, ref.com),
                     (ker.q, ref.q), (ker.v, ref.v), (ker.data.Jcom, ref.data.Jcom), (ker.data.Ag, ref.data.Ag)):
            assert np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))) <= TOL
        fid = ker.model.nframes - 1
        assert np.max(np.abs(ker.frame_jacobian(fid) - ref.frame_jacobian(fid))) <= TOL
    ker.update(q.tolist(), v.tolist())  # array-likes take the Python checks, then the same pass
    assert np.array_equal(ker.q, q)
    bad = [(np.full(ker.nq, np.nan), v), (q, np.full(ker.nv, np.inf)), (q[:-1], v), (q, 1e5 * np.ones(ker.nv))]
    if ker.floating_base:
        q2 = q.copy()
        q2[3:7] *= 1.1
        bad.append((q2, v))
    for qb, vb in bad:
        with pytest.raises(InputError) as e_ref:
            ref.update(qb, vb)
        with pytest.raises(InputError) as e_ker:
            ker.update(qb, vb)
        assert str(e_ker.value) == str(e_ref.value)
