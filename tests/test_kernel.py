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
