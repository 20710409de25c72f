"""Bad input is refused where it enters, with the project's error naming what was wrong (issue 11, item 3).

Each test feeds one bad value (a profile key, a contact or task argument, a state) and checks both the
error class (ConfigError for files, InputError for values passed at run time) and that the message
names the culprit: the file, the section and the key, or the object and the argument.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import ConfigError, InputError, ModelError, UnknownFrameError
from wbc.profiles import GAIN_KEYS, SCHEMA, list_profiles, load_profile
from wbc.tasks import (
    ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, JointLimits, JointVelocityLimits,
    MomentumTask, PostureTask, RelativeFrameTask,
)
from wbc.tasks.contact import Contact6D, PointContact

_CACHE: dict[str, wbc.RobotModel] = {}


def robot(name: str) -> wbc.RobotModel:
    if name not in _CACHE:
        _CACHE[name] = wbc.load_robot(name)
    return _CACHE[name]


def raises(exc, fn, *needles):
    """``fn()`` raises ``exc`` (exactly that wbc class or a subclass) and the message holds every needle."""
    with pytest.raises(exc) as ei:
        fn()
    msg = str(ei.value)
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"
    return msg


# ------------------------------------------------------------------------------------ profiles
SOLO = """name = "p"
floating_base = true
base_frame = "base_link"

[source]
example_robot_data = "solo12"

[feet]
frames = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]
radius = 0.0175

[limits]
torque = 2.7
velocity = 40.0

[contact]
friction = 0.7
"""


def profile_file(tmp_path: Path, text: str, name: str = "p.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def edited(old: str, new: str) -> str:
    assert old in SOLO
    return SOLO.replace(old, new)


def test_the_base_profile_of_these_tests_is_valid(tmp_path):
    p = load_profile(profile_file(tmp_path, SOLO))
    assert p.feet == ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT") and p.torque_limit == 2.7
    r = wbc.load_robot("solo12", profile=str(profile_file(tmp_path, SOLO)))
    np.testing.assert_array_equal(r.tau_limit, np.full(12, 2.7))


def test_typo_key_in_feet_section_names_file_section_key_and_suggests(tmp_path):
    f = profile_file(tmp_path, edited("radius = 0.0175", "raduis = 0.0175"))
    raises(ConfigError, lambda: load_profile(f), "p.toml", "[feet]", "'raduis'", "did you mean 'radius'")


@pytest.mark.parametrize("section, line, typo, right", [
    ("top level", 'base_frame = "base_link"', 'base_fram = "base_link"', "base_frame"),
    ("[limits]", "torque = 2.7", "torq = 2.7", "torque"),
    ("[contact]", "friction = 0.7", "fricton = 0.7", "friction"),
    ("[source]", 'example_robot_data = "solo12"', 'example_robot_data = "solo12"\nurdff = "x.urdf"', "urdf"),
])
def test_typo_key_in_every_section(tmp_path, section, line, typo, right):
    f = profile_file(tmp_path, edited(line, typo))
    raises(ConfigError, lambda: load_profile(f), "p.toml", section, f"did you mean '{right}'")


def test_typo_key_in_gains_dynamics_and_actuation(tmp_path):
    f = profile_file(tmp_path, SOLO + "[gains]\njoint_kpp = 3.0\n")
    raises(ConfigError, lambda: load_profile(f), "[gains]", "'joint_kpp'", "did you mean 'joint_kp'")
    f = profile_file(tmp_path, SOLO + "[dynamics]\nviscus = 0.1\n")
    raises(ConfigError, lambda: load_profile(f), "[dynamics]", "'viscus'", "did you mean 'viscous'")
    f = profile_file(tmp_path, SOLO + '[actuation]\ntype = "multirotor"\nw_maxx = 1.0\n')
    raises(ConfigError, lambda: load_profile(f), "[actuation]", "'w_maxx'", "did you mean 'w_max'")


def test_unknown_section_is_refused(tmp_path):
    f = profile_file(tmp_path, SOLO + "[limts]\ntorque = 1.0\n")
    raises(ConfigError, lambda: load_profile(f), "p.toml", "'limts'", "did you mean 'limits'")


@pytest.mark.parametrize("value", ["-2.7", "0.0", "inf", "nan", "[2.7, -1.0]"])
def test_torque_limit_must_be_positive_and_finite(tmp_path, value):
    f = profile_file(tmp_path, edited("torque = 2.7", f"torque = {value}"))
    raises(ConfigError, lambda: load_profile(f), "p.toml", "[limits] torque")


def test_negative_velocity_limit(tmp_path):
    f = profile_file(tmp_path, edited("velocity = 40.0", "velocity = -40.0"))
    raises(ConfigError, lambda: load_profile(f), "[limits] velocity", "> 0")


@pytest.mark.parametrize("value, needle", [("-0.7", "> 0"), ("nan", "finite"), ("inf", "finite"), ("0.0", "> 0")])
def test_friction_must_be_positive_and_finite(tmp_path, value, needle):
    f = profile_file(tmp_path, edited("friction = 0.7", f"friction = {value}"))
    raises(ConfigError, lambda: load_profile(f), "p.toml", "[contact] friction", needle)


def test_duplicated_feet(tmp_path):
    f = profile_file(tmp_path, edited('"HL_FOOT", "HR_FOOT"', '"HL_FOOT", "FL_FOOT"'))
    raises(ConfigError, lambda: load_profile(f), "p.toml", "[feet] frames", "FL_FOOT", "more than once")


@pytest.mark.slow
def test_feet_must_exist_in_the_model(tmp_path):
    f = profile_file(tmp_path, edited('"HR_FOOT"]', '"HR_FOT"]'))
    load_profile(f)  # the frames are checked where the model is loaded
    raises(ConfigError, lambda: wbc.load_robot("solo12", profile=str(f)), "p.toml", "[feet] frames[3]",
           "'HR_FOT'", "did you mean 'HR_FOOT'")
    f = profile_file(tmp_path, edited('base_frame = "base_link"', 'base_frame = "base_lnk"'))
    raises(ConfigError, lambda: wbc.load_robot("solo12", profile=str(f)), "base_frame", "'base_lnk'")


@pytest.mark.parametrize("line, new, needle", [
    ("torque = 2.7", 'torque = "2.7"', "[limits] torque"),
    ("radius = 0.0175", 'radius = "0.0175"', "[feet] radius"),
    ("friction = 0.7", 'friction = "high"', "[contact] friction"),
    ("torque = 2.7", 'torque = [2.7, "x"]', "[limits] torque[1]"),
    ("radius = 0.0175", "radius = true", "[feet] radius"),
])
def test_string_where_a_number_belongs_is_a_config_error(tmp_path, line, new, needle):
    f = profile_file(tmp_path, edited(line, new))
    with pytest.raises(ConfigError) as ei:  # not a bare ValueError from float()
        load_profile(f)
    assert type(ei.value) is ConfigError
    assert "p.toml" in str(ei.value) and needle in str(ei.value), str(ei.value)


def test_per_joint_limit_of_the_wrong_size_is_refused_at_load(tmp_path):
    f = profile_file(tmp_path, edited("torque = 2.7", "torque = [2.7, 2.7, 2.7]"))
    raises(ConfigError, lambda: wbc.load_robot("solo12", profile=str(f)), "p.toml", "[limits] torque", "12")


def test_posture_of_the_wrong_size_is_refused_at_load(tmp_path):
    f = profile_file(tmp_path, SOLO + "[posture]\njoints = [0.1, 0.8]\n")
    raises(ConfigError, lambda: wbc.load_robot("solo12", profile=str(f)), "p.toml", "[posture] joints", "12")


def test_negative_gain(tmp_path):
    f = profile_file(tmp_path, SOLO + "[gains]\njoint_kd = -0.2\n")
    raises(ConfigError, lambda: load_profile(f), "[gains] joint_kd", ">= 0")


def test_wrong_types_of_names_and_flags(tmp_path):
    f = profile_file(tmp_path, edited("floating_base = true", 'floating_base = "yes"'))
    raises(ConfigError, lambda: load_profile(f), "floating_base", "true or false")
    f = profile_file(tmp_path, edited('frames = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]', "frames = [1, 2]"))
    raises(ConfigError, lambda: load_profile(f), "[feet] frames[0]")
    f = profile_file(tmp_path, edited("[feet]", "feet = 3\n[feet_]"))
    raises(ConfigError, lambda: load_profile(f), "p.toml")


def test_invalid_toml_names_the_file(tmp_path):
    f = profile_file(tmp_path, SOLO + "[limits\n")
    raises(ConfigError, lambda: load_profile(f), "p.toml", "invalid TOML")


def test_bad_actuation_values(tmp_path):
    base = SOLO + '[actuation]\ntype = "multirotor"\npositions = [[0.1, 0, 0], [-0.1, 0, 0]]\nb = 1e-5\nd = 1e-7\n'
    f = profile_file(tmp_path, base + "w_max = 800.0\nspin = [1, 2]\n")
    raises(ConfigError, lambda: load_profile(f), "[actuation] spin", "+1 or -1")
    f = profile_file(tmp_path, base + "w_max = -1.0\nspin = [1, -1]\n")
    raises(ConfigError, lambda: load_profile(f), "[actuation] w_max", "> 0")
    f = profile_file(tmp_path, base.replace('"multirotor"', '"rocket"') + "w_max = 1.0\nspin = [1, -1]\n")
    raises(ConfigError, lambda: load_profile(f), "[actuation] type", "rocket")


@pytest.mark.slow
def test_dynamics_section_gives_per_joint_arrays(tmp_path):
    f = profile_file(tmp_path, SOLO + "[dynamics]\ncoulomb = 0.05\nviscous = [" + ", ".join(["0.01"] * 12)
                     + "]\n")
    p = load_profile(f)
    assert p.coulomb == 0.05 and p.armature is None
    r = wbc.load_robot("solo12", profile=str(f))
    np.testing.assert_array_equal(r.profile.coulomb, np.full(12, 0.05))
    np.testing.assert_array_equal(r.profile.viscous, np.full(12, 0.01))
    assert r.profile.armature is None
    assert robot("solo12").profile.coulomb is None  # absent in the shipped profile


@pytest.mark.parametrize("key, value, needle", [
    ("coulomb", "-0.1", ">= 0"), ("viscous", "nan", "finite"), ("armature", '"a"', "numbers"),
    ("armature", "[0.1, -0.1]", ">= 0"),
])
def test_dynamics_values_are_checked(tmp_path, key, value, needle):
    f = profile_file(tmp_path, SOLO + f"[dynamics]\n{key} = {value}\n")
    raises(ConfigError, lambda: load_profile(f), "p.toml", f"[dynamics] {key}", needle)


def test_dynamics_list_of_the_wrong_size_is_refused_at_load(tmp_path):
    f = profile_file(tmp_path, SOLO + "[dynamics]\narmature = [0.1, 0.1]\n")
    raises(ConfigError, lambda: wbc.load_robot("solo12", profile=str(f)), "[dynamics] armature", "12")


@pytest.mark.slow
@pytest.mark.parametrize("name", list_profiles())
def test_every_shipped_profile_follows_the_schema_and_loads(name):
    p = load_profile(name)
    r = robot(name)
    assert set(p.gains) <= GAIN_KEYS
    for f in r.profile.feet:
        r.frame_id(f)
    for lim in (r.profile.torque_limit, r.profile.velocity_limit):
        assert lim is None or (lim.shape == (r.na,) and np.all(lim > 0))
    assert set(SCHEMA) == {"", "source", "feet", "posture", "limits", "contact", "dynamics", "gains", "actuation",
                           "walk", "mpc"}


def test_unknown_profile_name():
    raises(ConfigError, lambda: load_profile("solo13"), "solo13", "did you mean 'solo12'")


# ------------------------------------------------------------------------------------ contacts
@pytest.mark.parametrize("kw, needle", [
    ({"mu": np.inf}, "mu"), ({"mu": np.nan}, "mu"), ({"mu": 0.0}, "mu"), ({"mu": -0.5}, "mu"),
    ({"mu": "0.7"}, "mu"),
    ({"normal": (0.0, 0.0, 0.0)}, "normal"), ({"normal": (0.0, np.nan, 1.0)}, "normal"),
    ({"normal": (0.0, 1.0)}, "normal"),
    ({"f_max": np.nan}, "f_max"), ({"f_min": np.nan}, "f_min"), ({"f_max": np.inf}, "f_max"),
    ({"f_min": 10.0, "f_max": 5.0}, "f_min 10.0 > f_max 5.0"), ({"f_min": -1.0}, "f_min"),
    ({"n_faces": 2}, "n_faces"), ({"n_faces": 4.5}, "n_faces"),
    ({"kp": -1.0}, "kp"), ({"kd": np.nan}, "kd"), ({"reg_weight": -1e-5}, "reg_weight"),
])
def test_point_contact_refuses_bad_arguments(kw, needle):
    solo = robot("solo12")
    raises(InputError, lambda: PointContact("FL_FOOT", solo, **kw), "contact:FL_FOOT", needle)


def test_point_contact_keeps_its_robot_and_normalises_the_normal():
    solo = robot("solo12")
    c = PointContact("FL_FOOT", solo, normal=(0.0, 0.0, 2.0), mu=0.5)
    assert c.robot is solo
    np.testing.assert_array_equal(c.normal, [0.0, 0.0, 1.0])
    raises(InputError, lambda: PointContact("FL_FOOT", "solo12"), "contact:FL_FOOT", "RobotModel")
    raises(UnknownFrameError, lambda: PointContact("FL_FOT", solo), "FL_FOT", "did you mean")


@pytest.mark.parametrize("kw, needle", [
    ({"f_min": 100.0, "f_max": 50.0}, "f_min 100.0 > f_max 50.0"),
    ({"lxp": -0.1}, "lxp"), ({"lxn": 0.0}, "lxn"), ({"lyp": np.nan}, "lyp"), ({"lyn": -0.069}, "lyn"),
    ({"mu": np.inf}, "mu"), ({"f_max": np.nan}, "f_max"), ({"n_faces": 1}, "n_faces"),
])
def test_contact6d_refuses_bad_arguments(kw, needle):
    talos = robot("talos")
    raises(InputError, lambda: Contact6D("left_sole_link", talos, **kw), "contact6d:left_sole_link", needle)


def test_contact6d_keeps_its_robot():
    talos = robot("talos")
    assert Contact6D("left_sole_link", talos).robot is talos


# ------------------------------------------------------------------------------------ tasks
def builders(r):
    """One constructor per built-in task (name, factory(**kw), task dimension)."""
    ee = r.profile.end_effector
    return [
        ("pose:" + ee, lambda **kw: FramePoseTask(ee, r, **kw), 6),
        ("position:" + ee, lambda **kw: FramePositionTask(ee, r, **kw), 3),
        ("orientation:" + ee, lambda **kw: FrameOrientationTask(ee, r, **kw), 3),
        (f"relative:base_link->{ee}", lambda **kw: RelativeFrameTask("base_link", ee, r, **kw), 6),
        ("com", lambda **kw: ComTask(r, **kw), 3),
        ("posture", lambda **kw: PostureTask(r, **kw), r.na),
        ("momentum", lambda **kw: MomentumTask(r, **kw), 6),
    ]


@pytest.mark.parametrize("i", range(7))
def test_every_task_checks_gains_weights_and_masks_and_keeps_its_robot(i):
    r = robot("ur5")
    name, make, dim = builders(r)[i]
    assert make().robot is r
    raises(InputError, lambda: make(gain=-1.0), name, "gain")
    raises(InputError, lambda: make(kp=np.nan), name, "kp")
    raises(InputError, lambda: make(kd="fast"), name, "kd")
    raises(InputError, lambda: make(weight=np.ones(dim + 1)), name, "weight", str(dim))
    raises(InputError, lambda: make(weight=-np.ones(dim)), name, "weight", ">= 0")
    raises(InputError, lambda: make(mask=[True] * (dim - 1)), name, "mask", str(dim))
    raises(InputError, lambda: make(mask=["x"] * dim), name, "mask", "booleans")
    raises(InputError, lambda: make(mask=[0.5] * dim), name, "mask", "booleans")


def test_task_targets_are_checked_at_construction_and_in_setters():
    r = robot("ur5")
    raises(InputError, lambda: FramePositionTask("tool0", r, target=[0.1, np.nan, 0.3]), "position:tool0", "target")
    raises(InputError, lambda: FramePositionTask("tool0", r, target=[0.1, 0.2]), "position:tool0", "3 values")
    raises(InputError, lambda: ComTask(r, target=[0, 0, 1j]), "com", "complex")
    raises(InputError, lambda: PostureTask(r, target=np.zeros(r.na + 1)), "posture", str(r.na))
    raises(InputError, lambda: FramePoseTask("tool0", r, target=np.full((4, 4), np.inf)), "pose:tool0")
    raises(InputError, lambda: FrameOrientationTask("tool0", r, target=2 * np.eye(3)), "orientation:tool0",
           "rotation")
    t = FramePoseTask("tool0", r)
    raises(InputError, lambda: t.set_target(pin.SE3(np.eye(3), np.array([0.0, np.inf, 0.0]))), "pose:tool0")
    m = MomentumTask(r)
    raises(InputError, lambda: m.set_target(np.zeros(5)), "momentum", "6 values")
    rel = RelativeFrameTask("base_link", "tool0", r)
    raises(InputError, lambda: rel.set_target(np.zeros(3), rotation=np.ones((3, 3))), "relative:", "rotation")
    p = PostureTask(r)
    raises(InputError, lambda: p.set_target(["a"] * r.na), "posture", "strings")


def test_posture_joints_are_checked():
    r = robot("ur5")
    raises(InputError, lambda: PostureTask(r, joints=["elbow_joint", "elbow_joint"]), "posture", "more than once")
    raises(InputError, lambda: PostureTask(r, joints="elbow_joint"), "posture", "list of joint names")
    raises(ModelError, lambda: PostureTask(r, joints=["elbo_joint"]), "elbo_joint")


def test_tasks_refuse_a_non_robot():
    raises(InputError, lambda: ComTask("ur5"), "com", "RobotModel")
    raises(InputError, lambda: FramePoseTask("tool0", None), "pose:tool0", "RobotModel")


def test_joint_velocity_limits_v_max_is_checked():
    r = robot("ur5")
    raises(InputError, lambda: JointVelocityLimits(r, v_max=np.ones(r.na + 2)), "joint_velocity_limits", "v_max",
           str(r.na))
    raises(InputError, lambda: JointVelocityLimits(r, v_max=-1.0), "joint_velocity_limits", "v_max", "> 0")
    raises(InputError, lambda: JointVelocityLimits(r, v_max=[np.nan] * r.na), "v_max")
    raises(InputError, lambda: JointVelocityLimits(r, v_max="fast"), "v_max", "string")
    c = JointVelocityLimits(r, v_max=[1.0, np.inf, 2.0, 2.0, 2.0, 2.0])  # inf: that joint has no limit
    assert c.robot is r and c.idx.tolist() == [0, 2, 3, 4, 5]


def test_joint_limits_arguments_are_checked():
    r = robot("ur5")
    raises(InputError, lambda: JointLimits(r, gain=0.0), "joint_limits", "gain")
    raises(InputError, lambda: JointLimits(r, gain=2.0), "joint_limits", "gain", "(0, 1]")
    raises(InputError, lambda: JointLimits(r, a_max=np.inf), "joint_limits", "a_max")
    raises(InputError, lambda: JointLimits(r, margin=-0.1), "joint_limits", "margin")
    raises(InputError, lambda: JointLimits(r, margin=100.0), "joint_limits", "margin", "no room")
    raises(InputError, lambda: JointLimits(r, velocity="yes"), "joint_limits", "velocity")
    assert JointLimits(r).robot is r


@pytest.mark.slow
def test_stack_file_values_of_the_wrong_type_are_config_errors(tmp_path):
    from wbc.config import load_stack

    body = 'name = "t"\nrobot = "ur5"\nkind = "ik"\n[[level]]\n  [[level.task]]\n  kind = "com"\n'
    for extra, needle in (('  gain = "2"\n', "gain"), ("  weight = -1.0\n", "weight"),
                          ("  mask = [1.5, 0.0, 1.0]\n", "mask"), ("  gainn = 1.0\n", "did you mean 'gain'")):
        f = tmp_path / "s.toml"
        f.write_text(body + extra)
        raises(ConfigError, lambda: load_stack(f), "s.toml", "level 0", "task 0", needle)


# ------------------------------------------------------------------------------------ the model
def test_complex_q_is_refused_without_a_silent_cast():
    r = robot("ur5")
    q = r.q0.astype(complex)
    q[1] += 0.5j
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a ComplexWarning would mean a cast happened
        raises(InputError, lambda: r.update(q, np.zeros(r.nv)), "q", "complex")
        raises(InputError, lambda: r.update(r.q0, np.zeros(r.nv, dtype=complex)), "v", "complex")


def test_strings_in_q_are_refused():
    r = robot("ur5")
    raises(InputError, lambda: r.update(["0.1"] * r.nq, np.zeros(r.nv)), "q", "strings")
    raises(InputError, lambda: r.update([0.0] * (r.nq - 1) + [None], np.zeros(r.nv)), "q")
    raises(InputError, lambda: r.update("0" * r.nq, np.zeros(r.nv)), "q", "string")


def test_absurd_velocity_is_refused():
    r = robot("solo12")
    q = r.standing_configuration()
    v = np.zeros(r.nv)
    v[7] = 1e200
    raises(InputError, lambda: r.update(q, v), "solo12", "v", "v[7]", "1e+04")
    v[7] = 2e4
    raises(InputError, lambda: r.update(q, v), "v[7]")
    v[7] = 100.0  # fast but physical
    r.update(q, v)
    assert np.all(np.isfinite(r.nle))


def test_absurd_base_position_is_refused():
    r = robot("solo12")
    q = r.standing_configuration()
    q[0] = 1e7
    raises(InputError, lambda: r.update(q, np.zeros(r.nv)), "q", "q[0]", "1e+06")


def test_wrong_dtype_lists_and_ints_still_accepted():
    """The checks refuse non-real values, not plain Python lists or integer arrays."""
    r = robot("ur5")
    r.update(list(r.q0), np.zeros(r.nv, dtype=int))
    np.testing.assert_array_equal(r.q, r.q0)
    qf = np.asarray(r.q0, dtype=np.float32)
    r.update(qf, np.zeros(r.nv))
    np.testing.assert_allclose(r.q, r.q0, atol=1e-6)


def test_non_finite_dynamics_after_the_pass_raise_and_leave_the_model_not_updated():
    """A state inside the bounds on a model with absurd inertia: nle overflows; update says so."""
    r = wbc.load_robot("ur5")
    r.update(r.q0, np.zeros(r.nv))
    j = r.model.getJointId("elbow_joint")
    r.model.inertias[j] = pin.Inertia(1e305, np.zeros(3), 1e305 * np.eye(3))
    raises(InputError, lambda: r.update(r.q0, np.full(r.nv, 1e3)), "ur5", "nle", "not finite")
    raises(ModelError, lambda: r.nle, "update")


@pytest.mark.slow
def test_profile_torso_frame_is_checked_against_the_model(tmp_path):
    from wbc.model.loader import load_robot
    from wbc.profiles import data_dir

    text = (data_dir("robots") / "talos.toml").read_text()
    assert 'torso_frame = "torso_2_link"' in text
    p = tmp_path / "t.toml"
    p.write_text(text.replace('torso_frame = "torso_2_link"', 'torso_frame = "torso_9_link"'))
    raises(ConfigError, lambda: load_robot("talos", profile=p), "torso_frame", "torso_9_link")
    assert load_robot("talos").profile.torso_frame == "torso_2_link"
