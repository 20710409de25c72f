"""load_robot from every source a user has: profile and example-robot-data names, URDF and MJCF files,
a pinocchio.Model, locked joints; the MuJoCo plant of an MJCF robot compiled from the same file."""

from __future__ import annotations

import textwrap

import example_robot_data
import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import ConfigError, InputError, ModelError
from wbc.formulations.idk import IKSolver
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.model.loader import DEFAULT_PROFILE_DESCRIPTION, example_robot_data_names
from wbc.plants.mujoco_plant import MujocoPlant
from wbc.stack import Stack
from wbc.tasks import FramePositionTask, PostureTask

from _reference import check_random_configuration

DT = 1e-2

# A 3-link arm: a joint placed off its body origin (j2 pos), a rotated body (euler), an inertia
# rotated off its principal axes (quat), a full inertia, armature, damping and dry friction.
ARM_XML = """
<mujoco model="arm3">
  <compiler angle="radian"/>
  <worldbody>
    <body name="link1" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1" range="-2 2" armature="0.01" damping="0.3" frictionloss="0.1"/>
      <inertial pos="0 0 0.15" mass="1.2" diaginertia="0.01 0.012 0.003"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.04"/>
      <body name="link2" pos="0 0 0.3" euler="0.2 0 0">
        <joint name="j2" type="hinge" axis="0 1 0" pos="0 0 0.02" range="-1.5 1.5"/>
        <inertial pos="0.12 0 0" quat="0.9 0.1 0.2 0.3" mass="0.8" diaginertia="0.004 0.006 0.002"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.03"/>
        <body name="link3" pos="0.25 0 0">
          <joint name="j3" type="hinge" axis="1 0 0" range="-3 3"/>
          <inertial pos="0.08 0.01 0" mass="0.4" fullinertia="0.001 0.002 0.0015 0.0001 0 0.0002"/>
          <geom type="sphere" size="0.03" pos="0.1 0 0"/>
          <site name="tip" pos="0.16 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="j1" kp="10"/>
  </actuator>
</mujoco>
"""

# A floating torso with a two-joint leg; the torso's inertia comes from its geom (no <inertial>).
HOPPER_XML = """
<mujoco model="hopper">
  <compiler angle="degree"/>
  <worldbody>
    <body name="torso" pos="0 0 0.8" quat="0.98 0.1 0.1 0.1">
      <freejoint name="root"/>
      <geom type="box" size="0.1 0.08 0.05" density="1000"/>
      <body name="thigh" pos="0.05 0 -0.05">
        <joint name="hip" type="hinge" axis="0 1 0" range="-60 60"/>
        <inertial pos="0 0 -0.15" mass="1" diaginertia="0.01 0.01 0.002"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03"/>
        <body name="shin" pos="0 0 -0.3">
          <joint name="knee" type="hinge" axis="0 1 0" range="-120 0"/>
          <inertial pos="0 0 -0.15" mass="0.6" diaginertia="0.005 0.005 0.001"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _write(tmp_path, name: str, text: str):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _ik_step(robot: wbc.RobotModel):
    """One IK step toward a point 1 cm off the last frame that moves with a joint. Returns the
    result, the task's Jacobian and its desired velocity kp e (1/s, task gain 1)."""
    robot.update(robot.q0, np.zeros(robot.nv))
    fid = max(i for i, f in enumerate(robot.model.frames) if f.parentJoint > 0)
    task = FramePositionTask(robot.frame_names[fid], robot)
    task.set_target(robot.frame_position(fid) + np.array([0.01, -0.01, 0.01]))
    res = IKSolver(robot, Stack([[task]])).solve(DT)
    return res, task.compute_jacobian(robot).copy(), task.compute_error(robot).copy()


def _check_ik(robot: wbc.RobotModel) -> None:
    res, J, e = _ik_step(robot)
    assert res.status in ("solved", "degraded"), f"{robot.name}: IK status {res.status}"
    assert np.all(np.isfinite(res.qdot)) and res.qdot.shape == (robot.nv,)
    # qdot = 0 is feasible (inside every limit), so the step can only reduce the task residual
    # |J qdot - e| from |e| (damped least squares: at most by what J can do)
    assert np.linalg.norm(J @ res.qdot - e) <= np.linalg.norm(e) * (1 + 1e-9), robot.name


# ---------------------------------------------------------------------------- example-robot-data
def _erd_names() -> list[str]:
    return sorted(example_robot_data.ROBOTS)  # every robot the installed package ships


def _sdf_only(name: str) -> bool:
    loader = example_robot_data.ROBOTS[name]
    return bool(loader.sdf_filename) and not pin.WITH_SDFORMAT


def test_example_robot_data_names_come_from_the_package():
    assert example_robot_data_names() == _erd_names()
    assert len(_erd_names()) >= 70


@pytest.mark.slow
def test_every_example_robot_data_robot_loads_and_takes_an_ik_step():
    """Every robot example-robot-data ships loads (a profile where there is one, else the default
    profile), takes one IK step and draws random configurations inside its limits (nq != nv
    included: issue 19 item 7); the SDF-only ones (Cassie with this Pinocchio) get a ModelError
    that says why."""
    loaded, refused = [], []
    for name in _erd_names():
        if _sdf_only(name):
            with pytest.raises(ModelError, match="SDF") as ei:
                wbc.load_robot(name)
            assert "WITH_SDFORMAT" in str(ei.value) and name in str(ei.value)
            refused.append(name)
            continue
        robot = wbc.load_robot(name)
        assert robot.profile is not None
        _check_ik(robot)
        check_random_configuration(robot)
        loaded.append(name)
    assert len(loaded) + len(refused) == len(_erd_names())
    assert len(refused) <= 1, refused  # only Cassie is SDF-only


def test_sdf_robot_gets_a_clear_error():
    sdf = [n for n in _erd_names() if example_robot_data.ROBOTS[n].sdf_filename]
    if pin.WITH_SDFORMAT:
        pytest.skip("this Pinocchio parses SDF")
    assert "cassie" in sdf
    with pytest.raises(ModelError, match="no SDF parser"):
        wbc.load_robot("cassie")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tiago_no_hand", "bravo7_no_ee", "xarm7", "double_pendulum_continuous"])
def test_robots_without_profile_get_the_default_one(name):
    """No robots/*.toml: the default profile (no feet), limits from the model, the reference posture
    inside the limits; IK takes a step (unbounded revolute joints included: tiago's wheels, bravo7)."""
    robot = wbc.load_robot(name)
    assert robot.profile.description == DEFAULT_PROFILE_DESCRIPTION and robot.profile.feet == ()
    m = robot.model
    np.testing.assert_array_equal(robot.tau_limit, m.effortLimit[robot.nb:])
    for j in range(1, m.njoints):
        jm = m.joints[j]
        if jm.nq == 1:
            lo, hi = m.lowerPositionLimit[jm.idx_q], m.upperPositionLimit[jm.idx_q]
            assert lo - 1e-12 <= robot.q0[jm.idx_q] <= hi + 1e-12
    _check_ik(robot)


def test_zero_limits_of_a_urdf_mean_no_limit():
    """double_pendulum's URDF says lower = upper = effort = velocity = 0 (placeholders): the default
    profile reads no limit there, so IK moves the joints (and inverse dynamics is not pinned to tau = 0)."""
    robot = wbc.load_robot("double_pendulum")
    assert np.all(np.isinf(robot.tau_limit)) and np.all(np.isinf(robot.v_limit))
    assert np.all(np.isinf(robot.q_lower)) and np.all(np.isinf(robot.q_upper))
    res, J, e = _ik_step(robot)
    # no active limit: the step is the minimum-norm least-squares solution of J qdot = e (to the damping)
    np.testing.assert_allclose(res.qdot, np.linalg.pinv(J) @ e, rtol=1e-3, atol=1e-9)
    assert np.linalg.norm(res.qdot) > 0.05


def test_default_profile_runs_inverse_dynamics():
    """A robot without a profile under inverse dynamics: the joint accelerations a posture task asks
    for, with tau = M a + nle (fixed base, no contacts)."""
    robot = wbc.load_robot("xarm7")
    q = robot.q0.copy()
    q[robot.nq - robot.na:] += 0.05
    robot.update(q, np.zeros(robot.nv))
    post = PostureTask(robot, kp=10.0, kd=2.0)
    ctl = InverseDynamics(robot, Stack([[post]]))
    res = ctl.solve()
    assert res.status == "solved"
    a_des = 10.0 * (robot.joint_positions(robot.q0) - robot.joint_positions(q))
    np.testing.assert_allclose(res.udot, a_des, atol=1e-6)
    np.testing.assert_allclose(res.tau, robot.M @ res.udot + robot.nle, atol=1e-6)


def test_locomotion_on_a_robot_without_feet_asks_for_a_profile():
    from wbc.quadruped_control import LocomotionController

    robot = wbc.load_robot("tiago_no_hand")
    with pytest.raises(ConfigError, match="Write a profile") as ei:
        LocomotionController(robot)
    msg = str(ei.value)
    assert "'tiago_no_hand'" in msg and "[feet] frames" in msg and "example_robot_data = \"tiago_no_hand\"" in msg


def test_unknown_name_lists_profiles_and_example_robot_data():
    with pytest.raises(ModelError, match="not a profile") as ei:
        wbc.load_robot("no_such_robot_xyz")
    assert "talos" in str(ei.value) and "solo12" in str(ei.value)


# ---------------------------------------------------------------------------- MJCF
def _mj_vs_pin(robot: wbc.RobotModel, plant: MujocoPlant, rng) -> None:
    """Pinocchio's M and g against MuJoCo's at a random state: in MuJoCo's velocity coordinates
    M_mj = T^T M T and qfrc_bias(v = 0) = T^T g, T = dv_pin / dqvel (module docstring of the plant)."""
    q = robot.random_configuration(rng)
    v = rng.normal(size=robot.nv)
    plant.reset(q, v)
    q2, v2 = plant.state()
    np.testing.assert_allclose(pin.difference(robot.model, q, q2), 0.0, atol=1e-12)  # quaternion sign free
    np.testing.assert_allclose(v2, v, atol=1e-12)
    T = plant.velocity_transform(q)
    robot.update(q, v)
    M = T.T @ robot.M @ T
    np.testing.assert_allclose(plant.mass_matrix(), M, atol=1e-10 * np.abs(M).max())
    plant.reset(q, np.zeros(robot.nv))
    robot.update(q, np.zeros(robot.nv))
    g = T.T @ robot.g
    np.testing.assert_allclose(plant.data.qfrc_bias, g, atol=1e-10 * max(1.0, np.abs(g).max()))


def test_mjcf_arm_loads_and_plant_is_the_same_file(tmp_path):
    path = _write(tmp_path, "arm3.xml", ARM_XML)
    robot = wbc.load_robot(str(path))
    assert not robot.floating_base and robot.nv == 3 and robot.joint_names == ["j1", "j2", "j3"]
    assert robot.mjcf == path.resolve()
    np.testing.assert_array_equal(robot.q_lower, [-2, -1.5, -3])
    np.testing.assert_allclose(robot.model.armature, [0.01, 0, 0])
    assert "tip" in robot.frame_names
    plant = MujocoPlant(robot)
    m = plant.model
    # compiled from the file: its geoms (2 capsules, 1 sphere) and joint damping / frictionloss are
    # there, its position servo is replaced by 3 torque motors
    assert sum(m.geom_type == 3) == 2 and sum(m.geom_type == 2) == 1
    np.testing.assert_allclose(m.dof_damping, [0.3, 0, 0])
    np.testing.assert_allclose(m.dof_frictionloss, [0.1, 0, 0])
    assert m.nu == 3 and np.all(m.actuator_biastype == 0)
    _mj_vs_pin(robot, plant, np.random.default_rng(0))
    _check_ik(robot)


def test_mjcf_plant_places_frame_geoms_in_the_file_bodies(tmp_path):
    """Spheres the plant adds at Pinocchio frames land where Pinocchio puts the frames, also on a body
    whose joint sits off the body origin (j2: the Pinocchio joint frame is not the MuJoCo body frame)."""
    robot = wbc.load_robot(str(_write(tmp_path, "arm3.xml", ARM_XML)))
    plant = MujocoPlant(robot, ee_spheres={"tip": 0.01, "link2": 0.01, "j2": 0.01})
    q = np.array([0.4, -0.7, 1.1])
    plant.reset(q)
    robot.update(q, np.zeros(3))
    for f in ("tip", "link2", "j2"):
        np.testing.assert_allclose(plant.data.geom_xpos[plant.model.geom(f"ee_{f}").id],
                                   robot.frame_position(f), atol=1e-12)


def test_mjcf_floating_base(tmp_path):
    path = _write(tmp_path, "hopper.xml", HOPPER_XML)
    robot = wbc.load_robot(str(path))
    assert robot.floating_base and robot.nq == 9 and robot.nv == 8 and robot.na == 2
    # degrees in the file, radians in the model
    np.testing.assert_allclose(robot.q_lower, np.radians([-60, -120]))
    # the posture is the file's qpos0: the torso where MuJoCo puts it (main: 22 cm off and rotated,
    # Pinocchio 4.1 copies the free joint's qpos into q past a joint placement of its own)
    import mujoco

    ref = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(ref)
    mujoco.mj_kinematics(ref, d)
    robot.update(robot.q0, np.zeros(robot.nv))
    np.testing.assert_allclose(robot.frame_position("torso"), d.xpos[ref.body("torso").id], atol=1e-9)
    np.testing.assert_allclose(robot.frame_placement("torso").rotation, d.xmat[ref.body("torso").id].reshape(3, 3),
                               atol=1e-9)
    plant = MujocoPlant(robot)
    np.testing.assert_allclose(plant.model.body_mass.sum(), robot.mass)
    rng = np.random.default_rng(1)
    for _ in range(2):
        _mj_vs_pin(robot, plant, rng)
    with pytest.raises(ModelError, match="freejoint"):
        wbc.load_robot(str(path), floating_base=False)


def test_mjcf_plant_matches_pinocchio_forward_dynamics(tmp_path):
    """One short simulation: MuJoCo's acceleration from the file equals Pinocchio's ABA under the same
    torque (no contact, no friction), i.e. the plant and the model are one robot."""
    path = _write(tmp_path, "hopper.xml", HOPPER_XML)
    robot = wbc.load_robot(str(path))
    plant = MujocoPlant(robot)
    rng = np.random.default_rng(2)
    q = robot.q0.copy()
    q[2] = 5.0  # high above the floor
    v = rng.normal(size=robot.nv)
    tau = rng.normal(size=robot.na)
    plant.reset(q, v)
    plant.data.ctrl[:] = tau
    import mujoco

    mujoco.mj_forward(plant.model, plant.data)
    a_pin = pin.aba(robot.model, robot.model.createData(), q, v, np.concatenate([np.zeros(6), tau]))
    # qacc in MuJoCo's coordinates: base linear part is R (a_lin + omega x v_lin) (plant docstring)
    R = pin.XYZQUATToSE3(q[:7]).rotation
    a_mj = a_pin.copy()
    a_mj[:3] = R @ (a_pin[:3] + np.cross(v[3:6], v[:3]))
    np.testing.assert_allclose(plant.data.qacc, a_mj, atol=1e-8 * np.abs(a_mj).max())


def test_unparsable_mjcf_is_a_model_error(tmp_path):
    bad = _write(tmp_path, "bad.xml", "<mujoco><worldbody><body><joint type='hinge'</body></worldbody></mujoco>")
    with pytest.raises(ModelError, match="could not parse MJCF"):
        wbc.load_robot(str(bad))
    with pytest.raises(ModelError, match="not found"):
        wbc.load_robot(str(tmp_path / "missing.xml"))
    with pytest.raises(ModelError, match="unknown model file type"):
        wbc.load_robot(str(_write(tmp_path, "robot.obj", "v 0 0 0")))


def test_mjcf_with_spring_joint_refuses_a_plant(tmp_path):
    path = _write(tmp_path, "spring.xml", ARM_XML.replace('range="-3 3"', 'range="-3 3" stiffness="2"'))
    robot = wbc.load_robot(str(path))
    with pytest.raises(ModelError, match="spring"):
        MujocoPlant(robot)


# ---------------------------------------------------------------------------- pinocchio.Model
def test_pinocchio_model_source():
    model = pin.buildSampleModelManipulator()
    geom = pin.buildSampleGeometryModelManipulator(model)
    robot = wbc.load_robot(model, collision_model=geom, name="sample_arm")
    assert robot.name == "sample_arm" and not robot.floating_base and robot.nv == model.nv
    assert robot.collision_model is geom and robot.profile.feet == ()
    assert robot.model is not model  # a copy: the armature a profile sets does not leak back
    _check_ik(robot)
    ff = pin.buildSampleModelHumanoidRandom()
    assert ff.joints[1].shortname() == "JointModelFreeFlyer"
    assert wbc.load_robot(ff).floating_base
    with pytest.raises(ModelError, match="floating_base"):
        wbc.load_robot(model, floating_base=True)
    with pytest.raises(ModelError, match="pinocchio.Model source only"):
        wbc.load_robot("ur5", collision_model=geom)


# ---------------------------------------------------------------------------- locked joints
@pytest.mark.slow
def test_locked_joints_reduce_the_model_and_the_profile():
    full = wbc.load_robot("ur5")
    robot = wbc.load_robot("ur5", locked_joints=["elbow_joint", "wrist_3_joint"])
    assert robot.na == 4 and "elbow_joint" not in robot.joint_names
    keep = [full.joint_index(n) for n in robot.joint_names]
    np.testing.assert_array_equal(robot.tau_limit, full.tau_limit[keep])
    np.testing.assert_array_equal(robot.q0, full.q0[keep])
    # the locked joints hold the profile's posture: the tool frame is where the full robot puts it
    robot.update(robot.q0, np.zeros(robot.nv))
    full.update(full.q0, np.zeros(full.nv))
    np.testing.assert_allclose(robot.frame_placement("tool0").homogeneous,
                               full.frame_placement("tool0").homogeneous, atol=1e-12)
    _check_ik(robot)
    res, _, _ = _ik_step(robot)
    assert res.qdot.shape == (4,)


@pytest.mark.slow
def test_locked_joints_on_a_floating_base_and_an_mjcf(tmp_path):
    talos = wbc.load_robot("talos", locked_joints=["arm_left_1_joint", "arm_left_2_joint"])
    assert talos.floating_base and talos.na == 30
    arm = wbc.load_robot(str(_write(tmp_path, "arm3.xml", ARM_XML)), locked_joints=["j2"])
    assert arm.joint_names == ["j1", "j3"] and arm.mjcf is None  # the plant is built from the reduced model
    plant = MujocoPlant(arm)
    assert plant.model.nv == 2


@pytest.mark.slow
def test_unknown_locked_joint_is_a_model_error():
    with pytest.raises(ModelError, match="no joint 'elbow'.*elbow_joint"):
        wbc.load_robot("ur5", locked_joints=["elbow"])
    with pytest.raises(ModelError, match="list of joint names"):
        wbc.load_robot("ur5", locked_joints="elbow_joint")
    with pytest.raises(ModelError, match="floating base cannot be locked"):
        wbc.load_robot("solo12", locked_joints=["root_joint"])


def test_bad_joint_friction_for_the_plant():
    robot = wbc.load_robot("ur5")
    with pytest.raises(InputError, match="JointFriction of 6"):
        MujocoPlant(robot, joint_friction=wbc.model.JointFriction(5, coulomb=1.0))
