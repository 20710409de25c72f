"""MujocoPlant: the generated MuJoCo model agrees with Pinocchio, stands solo12, rejects bad input."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import InputError
from wbc.plants import MujocoPlant

ROBOTS = ["solo12", "go2", "ur5"]
N_STATES = 10
TOL = 1e-9


@pytest.fixture(scope="module", params=ROBOTS)
def setup(request):
    robot = wbc.load_robot(request.param)
    plant = MujocoPlant(robot)
    plant.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # free-space dynamics
    return robot, plant


def _states(robot, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(N_STATES):
        q = robot.random_configuration(rng)
        v = rng.standard_normal(robot.nv)
        tau = rng.uniform(-0.5, 0.5, robot.na) * robot.tau_limit
        yield q, v, tau


def _forward(plant, q, v, tau=None):
    qpos, qvel = plant.pin_to_mj(q, v)
    d = plant.data
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    d.ctrl[:] = 0.0 if tau is None else tau
    mujoco.mj_forward(plant.model, d)
    return qpos, qvel


def test_model_matches_pinocchio_structure(setup):
    robot, plant = setup
    m = plant.model
    assert m.nv == robot.nv and m.nu == robot.na
    assert np.allclose(m.dof_armature, 0.0) and np.allclose(m.dof_damping, 0.0)
    assert np.allclose(m.actuator_ctrlrange[:, 1], robot.tau_limit)
    assert np.allclose(m.actuator_forcerange[:, 1], robot.tau_limit)
    assert np.allclose(m.opt.gravity, robot.model.gravity.linear)
    # a fixed base's universe inertia (ur5's base link) moves with nothing: neither side counts it
    assert abs(m.body_mass.sum() - pin.computeTotalMass(robot.model)) < 1e-9


def test_mass_matrix_and_gravity_agree(setup):
    robot, plant = setup
    eM = eg = 0.0
    Mmj = np.zeros((robot.nv, robot.nv))
    for q, v, _ in _states(robot):
        _forward(plant, q, np.zeros(robot.nv))
        mujoco.mj_fullM(plant.model, plant.data, Mmj)
        robot.update(q, np.zeros(robot.nv))
        T = plant.velocity_transform(q)  # v_pin = T qvel, so M_mj = T^T M T, g_mj = T^T g
        eM = max(eM, np.abs(Mmj - T.T @ robot.M @ T).max())
        g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
        eg = max(eg, np.abs(plant.data.qfrc_bias - T.T @ g).max())
    assert eM < TOL, f"{robot.name}: max |M_mj - M_pin| = {eM:.3e}"
    assert eg < TOL, f"{robot.name}: max |g_mj - g_pin| = {eg:.3e}"


def test_gravity_agrees_with_robot_g(setup):
    robot, plant = setup
    eg = 0.0
    for q, _, _ in _states(robot, seed=1):
        _forward(plant, q, np.zeros(robot.nv))
        robot.update(q, np.zeros(robot.nv))
        T = plant.velocity_transform(q)
        eg = max(eg, np.abs(plant.data.qfrc_bias - T.T @ robot.g).max())
    assert eg < TOL, f"{robot.name}: max |qfrc_bias - T^T robot.g| = {eg:.3e}"


def test_forward_dynamics_agree(setup):
    robot, plant = setup
    pdata = robot.model.createData()
    err = 0.0
    for q, v, tau in _states(robot, seed=2):
        _forward(plant, q, v, tau)
        assert plant.data.nefc == 0  # no contacts, no active limits
        a = pin.aba(robot.model, pdata, q, v, np.concatenate([np.zeros(robot.nb), tau]))
        if robot.floating_base:
            # qvel_lin = R v_lin  =>  qacc_lin = R (a_lin + omega x v_lin)
            R = plant.velocity_transform(q)[:3, :3].T
            a = a.copy()
            a[:3] = R @ (a[:3] + np.cross(v[3:6], v[:3]))
        err = max(err, np.abs(plant.data.qacc - a).max())
    assert err < TOL, f"{robot.name}: max |qacc - aba| = {err:.3e}"


def test_state_conversion_round_trip_and_frame_velocities(setup):
    robot, plant = setup
    m, d = plant.model, plant.data
    vel = np.zeros(6)
    for q, v, _ in _states(robot, seed=3):
        qpos, qvel = plant.pin_to_mj(q, v)
        q2, v2 = plant.mj_to_pin(qpos, qvel)
        assert np.abs(pin.difference(robot.model, q, q2)).max() < 1e-12
        assert np.abs(v - v2).max() < 1e-12
        _forward(plant, q, v)
        robot.update(q, v)
        # every body: MuJoCo's world-aligned velocity at the body origin vs Pinocchio's joint frame
        for j in range(1, robot.model.njoints):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, j, vel, 0)  # [omega; v], world
            w = pin.getVelocity(robot.model, robot.data, j, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            assert np.abs(vel[3:] - w.linear).max() < 1e-9
            assert np.abs(vel[:3] - w.angular).max() < 1e-9
            assert np.abs(d.xpos[j] - robot.data.oMi[j].translation).max() < 1e-12
        for f in plant.feet:
            gid = m.geom(f"foot_{f}").id
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, gid, vel, 0)
            assert np.abs(vel[3:] - robot.frame_velocity(f)[:3]).max() < 1e-9
            assert np.abs(d.geom_xpos[gid] - robot.frame_position(f)).max() < 1e-12
    # state() reads the simulator back in Pinocchio's convention
    q, v, _ = next(_states(robot, seed=4))
    plant.reset(q, v)
    qs, vs = plant.state()
    assert np.abs(pin.difference(robot.model, q, qs)).max() < 1e-12 and np.abs(v - vs).max() < 1e-12


@pytest.mark.slow
def test_solo12_stands_under_pd_plus_gravity():
    robot = wbc.load_robot("solo12")
    plant = MujocoPlant(robot)
    q0 = robot.standing_configuration()
    plant.reset(q0)
    # g[6:] compensates the legs' own weight only, not the body weight the stance legs carry; with
    # the profile's joint_kp = 3 the base sags ~3 cm, so the test uses stiffer joints of its own.
    kp, kd = 20.0, 0.2
    qj0 = q0[7:]
    z0 = q0[2]
    zmin = zmax = z0
    steps = int(round(2.0 / plant.dt))
    zero_v = np.zeros(robot.nv)
    for _ in range(steps):
        q, v = plant.state()
        robot.update(q, zero_v, check=False)
        tau = robot.g[6:] + kp * (qj0 - q[7:]) - kd * v[6:]
        plant.step(tau)
        zmin, zmax = min(zmin, plant.data.qpos[2]), max(zmax, plant.data.qpos[2])
    assert abs(plant.time - 2.0) < 1e-9
    assert zmax - z0 < 0.02 and z0 - zmin < 0.02, f"base z in [{zmin:.4f}, {zmax:.4f}], start {z0:.4f}"
    assert plant.torque_clips <= 5, f"{plant.torque_clips} torque clips"
    forces = plant.contact_forces()
    contact = plant.foot_in_contact()
    assert all(contact.values()), contact
    total = sum(forces.values())
    mg = robot.mass * -robot.model.gravity.linear[2]
    assert abs(total[2] - mg) < 0.05 * mg, f"sum of contact forces {total}, m g = {mg:.3f}"
    assert np.abs(total[:2]).max() < 0.05 * mg
    # feet do not sink more than ~2 mm into the floor
    for f in plant.feet:
        gid = plant.model.geom(f"foot_{f}").id
        assert plant.data.geom_xpos[gid][2] > plant.foot_radius - 2e-3


def test_base_impulse_and_contact_free_flight():
    robot = wbc.load_robot("solo12")
    plant = MujocoPlant(robot)
    q0 = robot.standing_configuration()
    q0[2] += 1.0
    plant.reset(q0)
    assert not any(plant.foot_in_contact().values())
    assert all(np.all(f == 0) for f in plant.contact_forces().values())
    plant.apply_base_impulse([0.3, -0.2, 0.0])
    q, v = plant.state()
    R = pin.Quaternion(q[3:7]).toRotationMatrix()
    assert np.allclose(R @ v[:3], [0.3, -0.2, 0.0], atol=1e-12)


def test_bad_torque_input_raises():
    robot = wbc.load_robot("solo12")
    plant = MujocoPlant(robot)
    with pytest.raises(InputError, match="non-finite"):
        plant.step(np.full(robot.na, np.nan))
    with pytest.raises(InputError, match="size 12"):
        plant.step(np.zeros(robot.na + 1))
    t0 = plant.time
    plant.step(np.full(robot.na, 100.0))  # beyond the 2.7 N m limit: clipped and counted
    assert plant.torque_clips == robot.na and plant.last_clipped.all()
    assert np.allclose(plant.data.ctrl, robot.tau_limit)
    assert plant.time > t0


def test_motor_hook_is_applied():
    robot = wbc.load_robot("solo12")
    seen = {}

    class Halve:
        def torque(self, tau_cmd, qdot, dt):
            seen["args"] = (tau_cmd.copy(), qdot.shape, dt)
            return 0.5 * tau_cmd

    plant = MujocoPlant(robot, motor=Halve())
    plant.step(np.ones(robot.na))
    assert np.allclose(plant.data.ctrl, 0.5) and seen["args"][1] == (robot.na,) and seen["args"][2] == plant.dt
    plant2 = MujocoPlant(robot, motor=lambda tau, qdot, dt: np.zeros_like(tau))
    plant2.step(np.ones(robot.na))
    assert np.allclose(plant2.data.ctrl, 0.0)
