"""Joint friction and armature: the JointFriction model, the MuJoCo plant applying it, the torque
controllers' feed-forward cancelling it, and the profile's [dynamics] table."""

from __future__ import annotations

import textwrap

import mujoco
import numpy as np
import pytest

import wbc
from wbc.errors import ConfigError, InputError
from wbc.control_laws.joint_space import ComputedTorque, JointImpedance
from wbc.model import JointFriction
from wbc.plants.mujoco_plant import MujocoPlant

COULOMB = np.array([6.0, 6.0, 4.0, 1.5, 1.5, 1.5])   # N m
VISCOUS = np.array([3.0, 3.0, 2.0, 0.5, 0.5, 0.5])   # N m s/rad


@pytest.fixture(scope="module")
def ur5():
    return wbc.load_robot("ur5")


# ---------------------------------------------------------------------------- the model
def test_torque_is_smoothed_coulomb_plus_viscous():
    f = JointFriction(3, coulomb=[2.0, 0.0, 1.0], viscous=[0.5, 1.0, 0.0], v_eps=0.01)
    v = np.array([0.3, -0.2, -1.0])
    # far from zero velocity tanh(v / v_eps) = sign(v) to 1e-12: F_c sign(v) + F_v v
    np.testing.assert_allclose(f.torque(v), [2.0 + 0.15, -0.2, -1.0], atol=1e-10)
    assert np.array_equal(f.torque(-v), -f.torque(v))  # odd: friction opposes either direction
    np.testing.assert_array_equal(f.torque(np.zeros(3)), 0.0)
    # slope at v = 0: F_c / v_eps + F_v (central difference)
    h = 1e-7
    slope = (f.torque(np.full(3, h)) - f.torque(np.full(3, -h))) / (2 * h)
    np.testing.assert_allclose(slope, [2.0 / 0.01 + 0.5, 1.0, 1.0 / 0.01], rtol=1e-6)
    assert JointFriction(2).is_zero and not f.is_zero


@pytest.mark.parametrize("kw, match", [
    ({"coulomb": -1.0}, "coulomb must be >= 0"),
    ({"viscous": [0.1, -0.2]}, r"viscous must be >= 0.*joints \[1\]"),
    ({"coulomb": [1.0, np.nan]}, "finite"),
    ({"coulomb": [1.0, 2.0, 3.0]}, "size 2"),
    ({"v_eps": 0.0}, "v_eps must be positive"),
])
def test_bad_friction_is_an_input_error(kw, match):
    with pytest.raises(InputError, match=match):
        JointFriction(2, **kw)
    with pytest.raises(InputError, match="size 2"):
        JointFriction(2).torque(np.zeros(3))


# ---------------------------------------------------------------------------- the plant
def test_plant_applies_frictionloss_and_damping(ur5):
    fr = JointFriction(ur5.na, COULOMB, VISCOUS)
    plant = MujocoPlant(ur5, joint_friction=fr)
    m, d = plant.model, plant.data
    np.testing.assert_array_equal(m.dof_frictionloss, COULOMB)
    np.testing.assert_array_equal(m.dof_damping, VISCOUS)
    # the damping force MuJoCo applies is -F_v v
    v = np.linspace(-1.0, 1.0, ur5.nv)
    plant.reset(ur5.q0, v)
    np.testing.assert_allclose(d.qfrc_damper, -VISCOUS * v, atol=1e-12)
    # stiction: gravity compensation plus a torque below F_c on each joint, for 0.2 s from rest. Without
    # friction the arm swings away (1.5 rad on the light last wrist joint); with it, it creeps only
    # (MuJoCo's dry friction is a soft constraint: 0.015 rad there)
    ur5.update(ur5.q0, np.zeros(ur5.nv))
    moved = []
    for p in (plant, MujocoPlant(ur5)):
        p.reset(ur5.q0)
        for _ in range(200):
            p.step(ur5.g + 0.8 * COULOMB)
        moved.append(np.abs(p.state()[0] - ur5.q0))
    assert moved[1].max() > 1.0
    assert moved[0].max() < 0.05 * moved[1].max()


# ---------------------------------------------------------------------------- compensation
def _track(robot, controller, plant, duration=2.0):
    """RMS and max over time and joints of the tracking error of q*(t) = q0 + A sin(w t)."""
    A = np.array([0.3, 0.3, 0.3, 0.4, 0.4, 0.4])
    w = 2 * np.pi * 0.5
    q0 = robot.q0.copy()
    plant.reset(q0, A * w)
    err = []
    for k in range(int(round(duration / plant.dt))):
        t = k * plant.dt
        q_ref, v_ref, a_ref = q0 + A * np.sin(w * t), A * w * np.cos(w * t), -A * w * w * np.sin(w * t)
        q, v = plant.state()
        err.append(q_ref - q)
        plant.step(controller.compute(q, v, q_ref, v_ref, a_ref))
    e = np.array(err)
    return float(np.sqrt(np.mean(e ** 2))), float(np.abs(e).max())


@pytest.mark.slow
@pytest.mark.parametrize("friction_velocity", ["reference", "measured"])
def test_friction_feedforward_cuts_ur5_tracking_error(ur5, friction_velocity):
    """ur5 in MuJoCo with Coulomb + viscous joint friction, computed torque at omega = 20 rad/s:
    with the feed-forward the tracking error is at least 3x smaller. Measured (RMS over the 6 joints
    and 2 s; max in brackets): 0.0831 rad (0.291) without; with the feed-forward at the reference
    velocity 2.41e-4 rad (1.69e-3), 345x smaller; at the measured velocity 0.0165 rad (0.115), 5.0x."""
    fr = JointFriction(ur5.na, COULOMB, VISCOUS, v_eps=0.01)
    plant = MujocoPlant(ur5, joint_friction=fr)
    plain = ComputedTorque.from_frequency(ur5, 20.0, 1.0)
    comp = ComputedTorque.from_frequency(ur5, 20.0, 1.0, friction=fr, friction_velocity=friction_velocity)
    rms0, max0 = _track(ur5, plain, plant)
    rms1, max1 = _track(ur5, comp, plant)
    rms_free, max_free = _track(ur5, plain, MujocoPlant(ur5))
    msg = (f"{friction_velocity}: RMS (max) without the feed-forward {rms0:.3g} rad ({max0:.3g}), with it "
           f"{rms1:.3g} ({max1:.3g}): {rms0 / rms1:.1f}x ({max0 / max1:.1f}x); no friction in the plant "
           f"{rms_free:.3g} ({max_free:.3g})")
    print(msg)
    assert rms0 > 1e-2, msg  # friction matters: the uncompensated error is not small (seen 0.0831 rad)
    if friction_velocity == "reference":  # seen 345x (RMS), 172x (max)
        assert 50.0 * rms1 <= rms0 and 30.0 * max1 <= max0, msg
    else:  # measured: the last wrist joint still sticks at reversals: seen 5.0x (RMS)
        assert 3.0 * rms1 <= rms0, msg
    # without friction in the plant the controller tracks: compensation removes what friction adds
    assert rms_free < 1e-3, msg  # seen 1.2e-4 rad


def test_impedance_controller_takes_the_feedforward(ur5):
    fr = JointFriction(ur5.na, COULOMB, VISCOUS)
    ctl = JointImpedance(ur5, 100.0, 10.0, friction=fr)
    plain = JointImpedance(ur5, 100.0, 10.0)
    q = ur5.q0.copy()
    v = np.full(ur5.nv, 0.1)
    v_ref = np.linspace(-0.5, 0.5, ur5.nv)
    np.testing.assert_allclose(ctl.compute(q, v, q, v_ref) - plain.compute(q, v, q, v_ref), fr.torque(v_ref))
    meas = JointImpedance(ur5, 100.0, 10.0, friction=fr, friction_velocity="measured")
    np.testing.assert_allclose(meas.compute(q, v, q, v_ref) - plain.compute(q, v, q, v_ref), fr.torque(v))
    with pytest.raises(InputError, match="JointFriction of 6"):
        JointImpedance(ur5, 1.0, 1.0, friction=JointFriction(5))
    with pytest.raises(InputError, match="friction_velocity"):
        ComputedTorque(ur5, 1.0, 1.0, friction=fr, friction_velocity="desired")


# ---------------------------------------------------------------------------- the profile
PROFILE = """
name = "ur5_friction"
floating_base = false
end_effector = "tool0"

[source]
example_robot_data = "ur5"

[limits]
torque = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]

[dynamics]
coulomb = [6.0, 6.0, 4.0, 1.5, 1.5, 1.5]
viscous = 0.5
armature = [0.3, 0.3, 0.2, 0.05, 0.05, 0.05]
"""


def test_profile_dynamics_reach_the_model_and_the_plant(tmp_path, ur5):
    path = tmp_path / "ur5_friction.toml"
    path.write_text(textwrap.dedent(PROFILE))
    robot = wbc.load_robot("ur5", profile=str(path))
    armature = np.array([0.3, 0.3, 0.2, 0.05, 0.05, 0.05])
    np.testing.assert_array_equal(robot.model.armature, armature)
    # M includes the reflected rotor inertia on its diagonal
    q = ur5.q0 + 0.1
    robot.update(q, np.zeros(robot.nv))
    ur5.update(q, np.zeros(ur5.nv))
    np.testing.assert_allclose(robot.M, ur5.M + np.diag(armature), atol=1e-12)
    plant = MujocoPlant(robot)
    np.testing.assert_array_equal(plant.model.dof_armature, armature)
    np.testing.assert_array_equal(plant.model.dof_frictionloss, COULOMB)
    np.testing.assert_array_equal(plant.model.dof_damping, 0.5)
    # and MuJoCo's mass matrix is Pinocchio's with the armature
    plant.reset(q)
    np.testing.assert_allclose(plant.mass_matrix(), robot.M, atol=1e-10)
    assert ur5.model.armature.sum() == 0.0  # the shared ur5 model is untouched


def test_negative_friction_in_a_profile_is_named(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(textwrap.dedent(PROFILE).replace("viscous = 0.5", "viscous = -0.5"))
    with pytest.raises((ConfigError, InputError), match="viscous"):
        wbc.load_robot("ur5", profile=str(path))
