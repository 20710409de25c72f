"""The seams between the model and the plant (issue 19 items 3, 6, 7; issue 23 item 9), each checked
against MuJoCo's own compilation and kinematics or against Pinocchio, not against wbc's rows:

* an MJCF arm on a jointless pedestal: Pinocchio 4.1 drops the pedestal's pose (upstream 2782); the
  loaded model must put every frame where ``mj_kinematics`` does, and the actuators' ranges become
  torque limits;
* a plant whose model disagrees with the robot is refused by name;
* a legged robot without a profile gets feet in the plant or a ModelError whose advice works;
* ``random_configuration`` on models with unbounded joints (nq != nv);
* the plant's obstacles are the same ``Shape`` objects collision avoidance takes.
"""

from __future__ import annotations

import ast
import re
import textwrap

import example_robot_data
import mujoco
import numpy as np
import pinocchio as pin
import pytest

import wbc
from _reference import check_random_configuration as _check_random_configuration
from wbc.errors import InputError, ModelError
from wbc.plants.mujoco_plant import MujocoPlant
from wbc.tasks import CollisionAvoidance, Shape

# A 3-joint arm on a pedestal: the pedestal is a jointless root body, placed and rotated (45 deg
# about z); the motors are limited by ctrlrange (j1, j2: +-30 N m), and by forcerange through a
# gear (j3: gear 2, forcerange +-7.5 -> +-15 N m at the joint).
PEDESTAL_XML = """
<mujoco model="pedestal_arm">
  <compiler angle="radian"/>
  <worldbody>
    <body name="pedestal" pos="0.1 0 0.1" quat="0.9238795 0 0 0.3826834">
      <geom name="pedestal_geom" type="cylinder" size="0.05 0.05" pos="0 0 0.01" mass="2"/>
      <site name="pedestal_top" pos="0 0 0.05"/>
      <body name="link1" pos="0 0 0.05">
        <joint name="j1" type="hinge" axis="0 0 1" range="-2 2"/>
        <inertial pos="0 0 0.15" mass="1.2" diaginertia="0.01 0.012 0.003"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.04"/>
        <body name="link2" pos="0 0 0.3">
          <joint name="j2" type="hinge" axis="0 1 0" pos="0.01 0 0.02" range="-1.5 1.5"/>
          <inertial pos="0.12 0 0" mass="0.8" diaginertia="0.004 0.006 0.002"/>
          <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.03"/>
          <body name="link3" pos="0.25 0 0">
            <joint name="j3" type="hinge" axis="0 1 0" range="-2 2"/>
            <inertial pos="0.08 0 0" mass="0.4" diaginertia="0.001 0.002 0.0015"/>
            <geom type="sphere" size="0.03" pos="0.1 0 0"/>
            <site name="tip" pos="0.16 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1" joint="j1" ctrlrange="-30 30" ctrllimited="true"/>
    <motor name="m2" joint="j2" ctrlrange="-30 30" ctrllimited="true"/>
    <motor name="m3" joint="j3" gear="2" forcerange="-7.5 7.5" forcelimited="true"/>
  </actuator>
</mujoco>
"""


@pytest.fixture
def pedestal(tmp_path):
    p = tmp_path / "pedestal_arm.xml"
    p.write_text(textwrap.dedent(PEDESTAL_XML))
    return p


def _mj_positions(path, qpos):
    """MuJoCo's own forward kinematics of the file: site, body and geom world positions."""
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    return m, d


# ---------------------------------------------------------------------------- issue 19 item 3
def test_mjcf_root_body_pose_is_kept_frames_match_mujoco(pedestal):
    """Every frame of the loaded model at MuJoCo's position (on main the tip is 100 mm off: the
    pedestal's pos/quat dropped); measured agreement ~1e-16 m, asserted to 1e-9."""
    robot = wbc.load_robot(str(pedestal))
    for q in ([0.0, 0.0, 0.0], [0.4, -0.7, 1.1], [-1.9, 1.2, -0.3]):
        q = np.array(q)
        m, d = _mj_positions(pedestal, q)
        robot.update(q, np.zeros(3))
        for site in ("tip", "pedestal_top"):
            np.testing.assert_allclose(robot.frame_position(site), d.site_xpos[m.site(site).id], atol=1e-9)
        for body in ("link1", "link2", "link3", "pedestal"):
            T = robot.frame_placement(body)
            np.testing.assert_allclose(T.translation, d.xpos[m.body(body).id], atol=1e-9)
            np.testing.assert_allclose(T.rotation, d.xmat[m.body(body).id].reshape(3, 3), atol=1e-9)
        # the pedestal's collision geometry (on the universe) where MuJoCo has it
        gm, gd = robot.collision_model, robot.collision_model.createData()
        pin.updateGeometryPlacements(robot.model, robot.data, gm, gd, q)
        gid = gm.getGeometryId("pedestal_geom")
        np.testing.assert_allclose(gd.oMg[gid].translation, d.geom_xpos[m.geom("pedestal_geom").id], atol=1e-9)


def test_mjcf_actuator_ranges_become_torque_limits(pedestal):
    """ctrlrange +-30 (gain 1, gear 1) -> 30 N m; gear 2 x forcerange +-7.5 -> 15 N m (main: inf)."""
    robot = wbc.load_robot(str(pedestal))
    np.testing.assert_array_equal(robot.tau_limit, [30.0, 30.0, 15.0])
    # MuJoCo itself: the largest joint torque the file's motor m3 delivers is 15 N m
    m = mujoco.MjModel.from_xml_path(str(pedestal))
    d = mujoco.MjData(m)
    d.ctrl[:] = 1e3
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qfrc_actuator, [30.0, 30.0, 15.0])


def test_mjcf_arm_reaches_its_target_in_the_plant(pedestal):
    """IK toward a point in the plant: the tip MuJoCo reports ends at the target (main: 100 mm off)."""
    from wbc.formulations.idk import IKSolver
    from wbc.stack import Stack
    from wbc.tasks import FramePositionTask

    robot = wbc.load_robot(str(pedestal))
    plant = MujocoPlant(robot)
    target = np.array([0.25, 0.35, 0.55])
    task = FramePositionTask("tip", robot, gain=5.0, target=target)
    ik = IKSolver(robot, Stack([[task]]))
    q = np.array([0.3, 0.2, 0.4])
    for _ in range(400):
        robot.update(q, np.zeros(3))
        q = robot.integrate(q, ik.solve(0.01).qdot * 0.01)
    plant.reset(q)
    tip = plant.data.site_xpos[plant.model.site("tip").id]
    assert np.linalg.norm(tip - target) < 1e-4, tip  # measured 1e-7 (the IK converges, the frames agree)


def test_mjcf_joints_pinocchio_drops_are_refused(pedestal, tmp_path):
    """A second root body with a joint: Pinocchio 4.1 keeps 3 of 4 joints; a ModelError names j4."""
    text = textwrap.dedent(PEDESTAL_XML).replace(
        "</worldbody>", '<body name="cart" pos="1 1 0"><joint name="j4" type="slide" axis="1 0 0"/>'
        '<geom type="box" size="0.1 0.1 0.1"/></body></worldbody>')
    p = tmp_path / "two_roots.xml"
    p.write_text(text)
    with pytest.raises(ModelError, match="missing: \\['j4'\\]"):
        wbc.load_robot(str(p))


def test_plant_refuses_a_model_that_disagrees_with_its_file(pedestal):
    """The plant compiled from the file is checked against the robot's model: a joint moved 1 cm, a
    body 10 % heavier or a changed range is a ModelError naming it."""
    robot = wbc.load_robot(str(pedestal))
    MujocoPlant(robot)  # agrees
    M = robot.model.jointPlacements[2]
    robot.model.jointPlacements[2] = pin.SE3(M.rotation, M.translation + np.array([0.01, 0.0, 0.0]))
    with pytest.raises(ModelError, match="joint 'j2'"):
        MujocoPlant(robot)
    robot = wbc.load_robot(str(pedestal))
    Y = robot.model.inertias[3]
    robot.model.inertias[3] = pin.Inertia(1.1 * Y.mass, Y.lever, Y.inertia)
    with pytest.raises(ModelError, match="joint 'j3' weighs"):
        MujocoPlant(robot)
    robot = wbc.load_robot(str(pedestal))
    lo = robot.model.lowerPositionLimit.copy()
    lo[0] = -1.0
    robot.model.lowerPositionLimit = lo
    with pytest.raises(ModelError, match="joint 'j1' has range"):
        MujocoPlant(robot)


def test_urdf_plant_agrees_with_the_model():
    """The generated plant of a URDF robot passes the same check, and it is not vacuous: MuJoCo's
    body positions equal Pinocchio's joint placements (independent forward kinematics)."""
    robot = wbc.load_robot("ur5")
    plant = MujocoPlant(robot)
    q = robot.random_configuration(np.random.default_rng(1))
    plant.reset(q)
    robot.update(q, np.zeros(robot.nv))
    for j in range(1, robot.model.njoints):
        bid = plant.model.jnt_bodyid[j - 1]
        np.testing.assert_allclose(plant.data.xpos[bid], robot.data.oMi[j].translation, atol=1e-12)


# ---------------------------------------------------------------------------- issue 19 item 6
def _advice(err: str) -> list[str]:
    m = re.search(r"feet=(\[[^\]]*\])", err)
    assert m, err
    return ast.literal_eval(m.group(1))


@pytest.fixture(scope="module")
def b1():
    return wbc.load_robot("b1")  # no profile; ~5-15 s to load (meshes), so once


def test_legged_robot_without_profile_is_refused_and_the_advice_works(b1):
    """b1 without a profile: main's plant has no contact geometry and the robot falls to z = -4.3 m.
    Now the plant refuses with a ModelError that names the feet; following it literally gives a
    robot that stands on the floor under a PD posture hold (MuJoCo's contact, 0.5 s)."""
    robot = b1
    assert robot.profile.feet == ()
    with pytest.raises(ModelError, match="no contact geometry") as ei:
        MujocoPlant(robot)
    feet = _advice(str(ei.value))
    assert sorted(feet) == ["FL_foot", "FR_foot", "RL_foot", "RR_foot"]
    plant = MujocoPlant(robot, feet=feet)
    q0 = plant.standing_configuration()
    plant.reset(q0)
    for _ in range(500):
        q, v = plant.state()
        robot.update(q, v)
        tau = robot.g[6:] + 200.0 * (q0[7:] - q[7:]) - 5.0 * v[6:]
        plant.step(np.clip(tau, -robot.tau_limit, robot.tau_limit))
    q, _ = plant.state()
    assert q[2] > 0.5 * q0[2], q[2]  # measured: the base stays within a few cm of its start
    for f in feet:
        z = plant.data.geom_xpos[plant.model.geom(f"foot_{f}").id][2]
        assert z > plant.foot_radius - 3e-3, (f, z)  # on the floor, not through it
    assert all(plant.foot_in_contact().values())


def test_feet_argument_is_checked_and_free_flight_is_explicit(b1):
    robot = b1
    with pytest.raises(wbc.UnknownFrameError, match="FR_fot"):
        MujocoPlant(robot, feet=["FR_fot"])
    with pytest.raises(InputError, match="twice"):
        MujocoPlant(robot, feet=["FR_foot", "FR_foot"])
    plant = MujocoPlant(robot, feet=[])  # on purpose: nothing touches the floor
    assert plant.feet == []


# ---------------------------------------------------------------------------- issue 19 item 7
FAST = ["kinova", "double_pendulum_continuous", "falcon_bravo7_no_ee", "solo12", "ur5"]


@pytest.mark.slow
@pytest.mark.parametrize("name", FAST)
def test_random_configuration_with_unbounded_joints(name):
    """kinova (fixed, nq 9 nv 6), a continuous double pendulum, a floating bravo7 (nq 16 nv 12), and
    two nq = nv (+1) robots; main raises a numpy broadcast error on the first three."""
    _check_random_configuration(wbc.load_robot(name))


def test_random_configuration_other_joint_kinds():
    """A spherical joint (nq 4, nv 3) sampled by Pinocchio; the revolute after it inside its range."""
    m = pin.Model()
    j1 = m.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    m.appendBodyToJoint(j1, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    j2 = m.addJoint(j1, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0, 0, 0.3])), "elbow",
                    np.array([5.0]), np.array([3.0]), np.array([-0.5]), np.array([0.7]))
    m.appendBodyToJoint(j2, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    robot = wbc.load_robot(m, name="ball_arm")
    _check_random_configuration(robot)


# ---------------------------------------------------------------------------- issue 23 item 9
def _segment_distance(p, a, b):
    t = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(p - (a + t * (b - a)))


def test_plant_takes_the_collision_shapes():
    """One scene for both: the Shapes collision avoidance takes become MuJoCo geoms; MuJoCo's
    mj_geomDistance from a 5 cm tool sphere to each equals the closed form (sphere: centre distance
    - radii; capsule: distance to its segment - radii; box: distance to the box - radius; plane:
    height above it - radius) and coal's distance from CollisionAvoidance (measured agreement 1e-12;
    asserted 1e-6: MuJoCo's convex-convex distance is iterative)."""
    robot = wbc.load_robot("ur5")
    robot.update(robot.q0, np.zeros(robot.nv))
    p = robot.frame_position("tool0").copy()
    Rz = pin.rpy.rpyToMatrix(0.3, -0.2, 0.5)
    shapes = [Shape.sphere("ball", 0.08, p + [0.0, 0.25, 0.0]),
              Shape.capsule("cap", 0.04, 0.1, p + [0.2, 0.0, 0.05], Rz),
              Shape.box("block", (0.05, 0.06, 0.07), p + [-0.25, 0.0, 0.0], Rz),
              Shape.plane("table", (0.0, 0.0, 1.0), p - [0.0, 0.0, 0.3])]
    tool = Shape.sphere("tool_ball", 0.05, frame="tool0")
    plant = MujocoPlant(robot, obstacles=shapes, attached=[tool])
    plant.reset(robot.q0)
    m, d = plant.model, plant.data
    np.testing.assert_allclose(d.geom_xpos[m.geom("tool_ball").id], p, atol=1e-12)
    ca = CollisionAvoidance(robot, obstacles=shapes, attached=[tool], pairs=[("tool_ball", s.name) for s in shapes],
                            d_safe=0.0, d_influence=5.0)
    ca.velocity_bounds(robot, 0.01)
    ax = Rz[:, 2]
    local = Rz.T @ (p - shapes[2].position)
    outside = np.maximum(np.abs(local) - np.array([0.05, 0.06, 0.07]), 0.0)
    closed = {"ball": np.linalg.norm(p - shapes[0].position) - 0.08 - 0.05,
              "cap": _segment_distance(p, shapes[1].position - 0.1 * ax, shapes[1].position + 0.1 * ax) - 0.04 - 0.05,
              "block": np.linalg.norm(outside) - 0.05,
              "table": 0.3 - 0.05}
    fromto = np.zeros(6)
    for k, s in enumerate(shapes):
        d_mj = mujoco.mj_geomDistance(m, d, m.geom("tool_ball").id, m.geom(s.name).id, 2.0, fromto)
        assert d_mj == pytest.approx(closed[s.name], abs=1e-6), s.name
        assert ca.distances[k] == pytest.approx(closed[s.name], abs=1e-6), s.name


def test_plant_shape_errors_name_the_shape():
    robot = wbc.load_robot("ur5")
    with pytest.raises(InputError, match="attached="):
        MujocoPlant(robot, obstacles=[Shape.sphere("b", 0.1, frame="tool0")])
    with pytest.raises(InputError, match="attached="):
        MujocoPlant(robot, attached=[Shape.sphere("b", 0.1, (1, 0, 0))])
    with pytest.raises(InputError, match="used twice"):
        MujocoPlant(robot, obstacles=[Shape.sphere("b", 0.1, (1, 0, 0)), Shape.sphere("b", 0.1, (2, 0, 0))])
