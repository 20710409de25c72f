"""Task stacks from TOML (wbc.config): the shipped stacks converge, bad files name the culprit."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.config import list_stacks, load_stack, read_stack_file, run_ik_stack
from wbc.errors import ConfigError, UnknownFrameError
from wbc.formulations import IKSolver
from wbc.tasks import (
    ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, JointLimits, JointVelocityLimits,
    MomentumTask, PostureTask, RelativeFrameTask,
)

SHIPPED = ["reach", "ik_circle", "solo12_base_ik"]


@pytest.fixture(scope="module")
def ur5():
    return wbc.load_robot("ur5")


def write(tmp_path, body: str, name: str = "bad.toml"):
    p = tmp_path / name
    p.write_text('name = "t"\nrobot = "ur5"\nkind = "ik"\n' + body)
    return p


# ------------------------------------------------------------------------------ shipped stacks
def test_shipped_stacks_are_listed():
    assert set(SHIPPED) <= set(list_stacks())
    # the locomotion scenarios are not task stacks
    assert "trot" not in list_stacks()


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_stack_loads_and_converges(name):
    s = run_ik_stack(name)
    assert s["failures"] == 0, s
    assert s["checked"], "a shipped stack must check some task"
    for t in s["checked"]:
        assert s["errors"][t] < 1e-3, (t, s["errors"])
    assert s["converged"]
    assert np.all(np.isfinite(s["q"]))


@pytest.mark.slow
def test_reach_reaches_the_file_target():
    s = run_ik_stack("reach")
    r = wbc.load_robot("ur5")
    d = r.model.createData()
    pin.framesForwardKinematics(r.model, d, s["q"])
    T = d.oMf[r.frame_id("tool0")]
    np.testing.assert_allclose(T.translation, [0.45, 0.25, 0.40], atol=1e-4)
    R = pin.rpy.rpyToMatrix(3.14159, 0.0, -1.2)
    assert np.linalg.norm(pin.log3(R @ T.rotation.T)) < 1e-4


@pytest.mark.slow
def test_ik_circle_tracks_the_circle():
    """At several times the hand is on the circle, at the reference point (not only at the end)."""
    cfg = read_stack_file("ik_circle")
    r = cfg.robot
    (ref,) = cfg.references
    ik = IKSolver(r, cfg.stack)
    task = ref.task
    q, dt = r.q0.copy(), cfg.dt
    c, rho = ref.trajectory.center, ref.trajectory.radius
    worst = 0.0
    angles = []
    for k in range(int(round(4.0 / dt))):  # one full turn
        cfg.update_references(k * dt)
        r.update(q, np.zeros(r.nv))
        p = r.frame_position(task.frame_id)
        worst = max(worst, np.linalg.norm(task.target - p))
        angles.append(np.arctan2(p[1] - c[1], p[0] - c[0]))
        assert abs(np.linalg.norm((p - c)[:2]) - rho) < 2e-3
        assert abs(p[2] - c[2]) < 2e-3
        res = ik.solve(dt)
        assert res.ok
        q = r.integrate(q, res.qdot * dt)
    assert worst < 1e-3, worst
    # it went all the way round
    turned = np.sum(np.abs(np.diff(np.unwrap(angles))))
    assert turned > 1.9 * np.pi


@pytest.mark.slow
def test_solo12_base_ik_keeps_feet_and_moves_base():
    s = run_ik_stack("solo12_base_ik")
    r = wbc.load_robot("solo12")
    d0, d1 = r.model.createData(), r.model.createData()
    pin.framesForwardKinematics(r.model, d0, r.q0)
    pin.framesForwardKinematics(r.model, d1, s["q"])
    for f in r.profile.feet:
        fid = r.frame_id(f)
        np.testing.assert_allclose(d1.oMf[fid].translation, d0.oMf[fid].translation, atol=1e-6)
    b = r.frame_id("base_link")
    np.testing.assert_allclose(d1.oMf[b].translation - d0.oMf[b].translation, [0.03, -0.02, -0.04], atol=1e-4)


def test_load_stack_maps_every_kind(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "joint_limits"
  margin = 0.01
  [[level.task]]
  kind = "joint_velocity_limits"
  v_max = 2.0
[[level]]
  [[level.task]]
  kind = "frame_pose"
  frame = "tool0"
  target = { offset = [0.0, 0.0, 0.05], rpy_offset = [0.0, 0.0, 0.1] }
  [[level.task]]
  kind = "frame_position"
  frame = "wrist_1_link"
  mask = [true, false, true]
  gain = [1.0, 2.0, 3.0]
[[level]]
  [[level.task]]
  kind = "frame_orientation"
  frame = "wrist_3_link"
  weight = 0.5
  [[level.task]]
  kind = "relative_frame"
  frame_a = "base_link"
  frame_b = "tool0"
  target = { offset = [0.01, 0.0, 0.0] }
  [[level.task]]
  kind = "com"
  target = { offset = [0.0, 0.0, -0.01] }
  kp = 50
  kd = 10
  [[level.task]]
  kind = "momentum"
  name = "mom"
  target = [0, 0, 0, 0, 0, 0]
  [[level.task]]
  kind = "posture"
  name = "wrists"
  joints = ["wrist_1_joint", "wrist_2_joint"]
  target = { wrist_2_joint = 0.3 }
""")
    st = load_stack(p, ur5)
    kinds = [[type(x) for x in (*lv.tasks, *lv.constraints)] for lv in st.levels]
    assert kinds == [[JointLimits, JointVelocityLimits], [FramePoseTask, FramePositionTask],
                     [FrameOrientationTask, RelativeFrameTask, ComTask, MomentumTask, PostureTask]]
    pose = st.get("pose:tool0")
    d = ur5.model.createData()
    pin.framesForwardKinematics(ur5.model, d, ur5.q0)
    T0 = d.oMf[ur5.frame_id("tool0")]
    np.testing.assert_allclose(pose.target.translation, T0.translation + [0, 0, 0.05])
    np.testing.assert_allclose(pose.target.rotation, pin.rpy.rpyToMatrix(0, 0, 0.1) @ T0.rotation, atol=1e-12)
    pos = st.get("position:wrist_1_link")
    assert pos.dim == 2 and list(pos.gain) == [1.0, 2.0, 3.0]
    com = st.get("com")
    assert com.kp[0] == 50 and com.kd[0] == 10
    wr = st.get("wrists")
    assert isinstance(wr, PostureTask)
    np.testing.assert_allclose(wr.target, [ur5.q0[3], 0.3])
    assert st.config.robot is ur5
    # the loaded stack runs in the IK solver
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    assert IKSolver(ur5, st).solve(0.01).ok


def test_load_stack_by_name_and_robot_name():
    st = load_stack("reach", "ur5")
    assert isinstance(st.get("pose:tool0"), FramePoseTask)
    assert st.config.robot.name == "ur5"


# ------------------------------------------------------------------------------ bad files
def _err(exc_type, p, robot, *needles):
    with pytest.raises(exc_type) as ei:
        load_stack(p, robot)
    msg = str(ei.value)
    for n in needles:
        assert n in msg, (n, msg)
    return msg


def test_unknown_frame_names_file_level_task(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "posture"
[[level]]
  [[level.task]]
  kind = "posture"
  name = "p2"
  [[level.task]]
  kind = "frame_pose"
  frame = "tool00"
""")
    msg = _err(UnknownFrameError, p, ur5, "bad.toml", "level 1", "task 1", "tool00", "frame_pose")
    assert "did you mean 'tool0'" in msg


def test_unknown_relative_frame(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "relative_frame"
  frame_a = "base_link"
  frame_b = "gripper"
""")
    _err(UnknownFrameError, p, ur5, "bad.toml", "level 0", "task 0", "frame_b", "gripper")


def test_unknown_kind(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "frame_pos"
  frame = "tool0"
""")
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "frame_pos", "frame_position")


def test_missing_kind(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  frame = "tool0"
""")
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "no kind")


def test_unknown_task_key(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "frame_pose"
  frame = "tool0"
  gains = 2.0
""")
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "gains", "frame_pose")


def test_unknown_target_key(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "frame_position"
  frame = "tool0"
  target = { position = [0.4, 0.1, 0.4], rpy = [0, 0, 0] }
""")
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "rpy", "target")


def test_unknown_top_level_and_level_keys(tmp_path, ur5):
    p = write(tmp_path, 'durations = 3.0\n[[level]]\n  [[level.task]]\n  kind = "posture"\n')
    _err(ConfigError, p, ur5, "bad.toml", "durations")
    p = write(tmp_path, '[[level]]\nweight = 2\n  [[level.task]]\n  kind = "posture"\n')
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "weight")


def test_unknown_joint(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "posture"
  joints = ["elbow_joint", "elbo_joint"]
""")
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "elbo_joint", "did you mean 'elbow_joint'")


@pytest.mark.parametrize("target, needle", [
    ("{ position = [0.4, 0.1] }", "target.position must have 3 values"),
    ("{ rpy = [0, 0, 0, 1] }", "target.rpy must have 3 values"),
    ("{ offset = [0.1, 0.0, 0.0, 0.0] }", "target.offset must have 3 values"),
    ('{ position = [0.4, "a", 0.4] }', "target.position"),
])
def test_wrong_size_frame_target(tmp_path, ur5, target, needle):
    p = write(tmp_path, f"""
[[level]]
  [[level.task]]
  kind = "frame_pose"
  frame = "tool0"
  target = {target}
""")
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", needle)


def test_wrong_size_posture_and_momentum_targets(tmp_path, ur5):
    p = write(tmp_path, '[[level]]\n  [[level.task]]\n  kind = "posture"\n  target = [0, 0, 0]\n')
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "6 values")
    p = write(tmp_path, '[[level]]\n  [[level.task]]\n  kind = "momentum"\n  target = [0, 0, 0]\n')
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "6 values")


def test_wrong_size_mask_and_gain(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "frame_pose"
  frame = "tool0"
  mask = [true, true, true]
""")
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "mask")
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "com"
  gain = [1, 2]
""")
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "gain")


def test_bad_trajectory(tmp_path, ur5):
    base = '[[level]]\n  [[level.task]]\n  kind = "frame_position"\n  frame = "tool0"\n  trajectory = '
    p = write(tmp_path, base + '{ kind = "spiral", center = [0, 0, 0], radius = 0.1, period = 1 }\n')
    _err(ConfigError, p, ur5, "bad.toml", "level 0", "task 0", "spiral")
    p = write(tmp_path, base + '{ kind = "circle", center = [0, 0], radius = 0.1, period = 1 }\n')
    _err(ConfigError, p, ur5, "bad.toml", "trajectory.center must have 3 values")
    p = write(tmp_path, base + '{ kind = "circle", center = [0, 0, 0], radius = -0.1, period = 1 }\n')
    _err(ConfigError, p, ur5, "bad.toml", "radius")
    p = write(tmp_path, base + '{ kind = "circle", center = [0, 0, 0], radius = 0.1 }\n')
    _err(ConfigError, p, ur5, "bad.toml", "period")
    p = write(tmp_path, base + '{ kind = "circle", center = [0, 0, 0], radius = 0.1, period = 1, speed = 2 }\n')
    _err(ConfigError, p, ur5, "bad.toml", "speed")


def test_trajectory_only_on_position_tasks(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "frame_orientation"
  frame = "tool0"
  trajectory = { kind = "circle", center = [0, 0, 0], radius = 0.1, period = 1 }
""")
    _err(ConfigError, p, ur5, "bad.toml", "trajectory", "frame_orientation")


def test_duplicate_task_name(tmp_path, ur5):
    p = write(tmp_path, """
[[level]]
  [[level.task]]
  kind = "posture"
[[level]]
  [[level.task]]
  kind = "posture"
""")
    _err(ConfigError, p, ur5, "bad.toml", "level 1", "task 0", "posture")


def test_not_a_stack_file_and_unknown_name(tmp_path, ur5):
    # a locomotion scenario (no kind = "ik")
    with pytest.raises(ConfigError, match="not a task-stack file"):
        load_stack("trot", ur5)
    p = tmp_path / "x.toml"
    p.write_text('kind = "dance"\n')
    with pytest.raises(ConfigError, match="x.toml.*dance"):
        load_stack(p, ur5)
    with pytest.raises(ConfigError, match="unknown task stack 'nope'.*reach"):
        load_stack("nope", ur5)
    p.write_text("kind = [\n")
    with pytest.raises(ConfigError, match="x.toml: invalid TOML"):
        load_stack(p, ur5)
    p.write_text('kind = "ik"\nrobot = "ur5"\n')
    with pytest.raises(ConfigError, match="x.toml: no \\[\\[level\\]\\]"):
        load_stack(p, ur5)
