"""UR5 in MuJoCo behind a bank of DC motors (wbc.systems.actuators.JointMotors), docs/theory.md §10.1-§10.2.

Motors (assumed, not a real UR5 drive): joints 1-3 k_t = k_v = 0.07, R_a = 0.5 Ohm, K_r = 100,
I_m = 5e-5 kg m^2 (armature 0.5 kg m^2); joints 4-6 k_t = k_v = 0.04, R_a = 1 Ohm, K_r = 100,
I_m = 1e-5 (armature 0.1).  The reflected inertia K_r^2 I_m is set as the joint armature before the
plant is built (JointMotors.apply_armature), so MuJoCo's and Pinocchio's M agree.

Voltage mode, decentralized PI position loop per joint designed by design_position_loop
(w_n = 10 rad/s, zeta = 0.7; T_p > T_m), with gravity feed-forward: a 0.1 rad step of each joint
alone (the others held) follows the docs/theory.md §10.2 closed-loop TF with I = M_ii(q0) / K_r^2 within 3 % of the
step (measured 1.0-2.6 %; the wrist_3 joint, whose M_66 is exactly constant, 1.2 % -- the 1 ms
zero-order hold and the one-step delay of the back-emf in the plant).  M_ii depends only on the
outboard joints, so with the others held it stays constant during the step; what is left is the
coupling M_ij qdd_j and the Coriolis terms.
"""

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.control_laws.joint_space import ComputedTorque
from wbc.systems.actuators import (DCMotor, DecentralizedPositionControl, JointMotors, UnstableDesignError,
                                   design_position_loop, is_hurwitz, position_feedback_closed_loop,
                                   step_response_from_tf)

mujoco = pytest.importorskip("mujoco")
from wbc.plants.mujoco_plant import MujocoPlant  # noqa: E402

BIG = dict(k_t=0.07, k_v=0.07, R_a=0.5, K_r=100.0, I_m=5e-5)
SMALL = dict(k_t=0.04, k_v=0.04, R_a=1.0, K_r=100.0, I_m=1e-5)
DT = 1e-3
STEP = 0.1


def _motors(mode="voltage", **kw):
    extra = {k: kw.pop(k) for k in ("F_m", "L_a") if k in kw}
    return JointMotors([DCMotor(**BIG, **extra)] * 3 + [DCMotor(**SMALL, **extra)] * 3, mode=mode, **kw)


@pytest.fixture(scope="module")
def arm():
    robot = wbc.load_robot("ur5")
    jm = _motors()
    jm.apply_armature(robot)
    plant = MujocoPlant(robot, motor=jm, dt=DT)
    robot.update(robot.q0, np.zeros(6))
    Mdiag = np.diag(robot.M).copy()
    data = robot.model.createData()
    grav = lambda q: pin.computeGeneralizedGravity(robot.model, data, np.asarray(q, float))  # noqa: E731
    return robot, jm, plant, Mdiag, grav


def _step(plant, jm, ctl, q0, j, T):
    plant.reset(q0)
    jm.reset()
    ctl.reset()
    qref = q0.copy()
    qref[j] += STEP
    n = int(round(T / DT))
    Q = np.empty((n + 1, len(q0)))
    Q[0] = q0
    for k in range(n):
        q, _ = plant.state()
        plant.step(ctl(q, qref, DT))
        Q[k + 1] = plant.state()[0]
    return np.arange(n + 1) * DT, Q


def test_armature_is_reflected_rotor_inertia(arm):
    robot, jm, plant, Mdiag, _ = arm
    assert np.allclose(robot.model.armature, jm.reflected_inertia)
    assert np.allclose(jm.reflected_inertia, [0.5] * 3 + [0.1] * 3)
    plant.reset(robot.q0)
    assert np.allclose(np.diag(plant.mass_matrix()), Mdiag, rtol=1e-9)   # MuJoCo armature = K_r^2 I_m
    assert np.allclose(plant.model.dof_armature, jm.reflected_inertia)


@pytest.mark.parametrize("j", range(6))
def test_voltage_mode_step_matches_seed_closed_loop(arm, j):
    robot, jm, plant, Mdiag, grav = arm
    ctl = DecentralizedPositionControl.design(jm, Mdiag, bandwidth=10.0, damping=0.7, gravity_ff=grav)
    km, Tm = jm.k_m_T_m(Mdiag)
    assert ctl.T_p[j] > Tm[j]                                   # the textbook design rule
    t, Q = _step(plant, jm, ctl, robot.q0.copy(), j, 1.5)
    num, den = ctl.closed_loop(j, Mdiag)
    assert is_hurwitz(den)
    y = robot.q0[j] + STEP * step_response_from_tf(num, den, t)
    err = np.abs(Q[:, j] - y).max() / STEP
    assert err < 0.03, f"joint {j}: max deviation from the docs/theory.md §10.2 TF {100 * err:.2f} % of the step"
    assert abs(Q[-1, j] - robot.q0[j] - STEP) < 1e-3 * STEP      # integral action: no steady error
    assert plant.torque_clips == 0


def test_without_gravity_feedforward_transient_sags_but_no_steady_error(arm):
    """Gravity is a constant disturbance at the motor torque; the PI's integrator (upstream of it)
    removes it in steady state, but the transient departs from the TF: shoulder lift (j = 1)
    measured 24 % of the step vs 1.7 % with the feed-forward."""
    robot, jm, plant, Mdiag, grav = arm
    j = 1
    errs = {}
    for ff in (True, False):
        ctl = DecentralizedPositionControl.design(jm, Mdiag, bandwidth=10.0, damping=0.7,
                                                  gravity_ff=grav if ff else None)
        t, Q = _step(plant, jm, ctl, robot.q0.copy(), j, 1.5)
        y = robot.q0[j] + STEP * step_response_from_tf(*ctl.closed_loop(j, Mdiag), t)
        errs[ff] = np.abs(Q[:, j] - y).max() / STEP
        assert abs(Q[-1, j] - robot.q0[j] - STEP) < 1e-3 * STEP
    assert errs[False] > 5 * errs[True] and errs[False] > 0.1


@pytest.mark.slow
def test_Tp_below_Tm_rejected_and_unstable_in_the_plant(arm):
    robot, jm, plant, Mdiag, grav = arm
    j = 4  # wrist_2
    km, Tm = jm.k_m_T_m(Mdiag)
    good = design_position_loop(km[j], Tm[j], bandwidth=10.0, damping=0.7)
    with pytest.raises(UnstableDesignError, match="T_p"):
        design_position_loop(km[j], Tm[j], T_p=0.5 * Tm[j], K_p=good.K_p)
    with pytest.raises(UnstableDesignError, match="bandwidth"):
        DecentralizedPositionControl.design(jm, Mdiag, bandwidth=1.0 / Tm.min(), damping=0.7)
    # the same K_p with T_p = 0.5 T_m: growing oscillation in MuJoCo, as the TF's RHP poles say
    Tp_bad = 0.5 * Tm[j]
    assert not is_hurwitz(position_feedback_closed_loop(km[j], Tm[j], good.K_p, Tp_bad)[1])
    ctl = DecentralizedPositionControl.design(jm, Mdiag, bandwidth=10.0, damping=0.7, gravity_ff=grav)
    ctl.T_p[j] = Tp_bad
    t, Q = _step(plant, jm, ctl, robot.q0.copy(), j, 4.0)
    e = np.abs(Q[:, j] - robot.q0[j] - STEP)
    early, late = e[(t > 0.5) & (t < 1.5)].max(), e[t > 3.0].max()
    # poles -46, 0.36 +- 8.2j: envelope e^{0.36 t}; measured growth rate 0.32 /s, x2.2 over 2.5 s
    assert late > 1.8 * early
    y = robot.q0[j] + STEP * step_response_from_tf(*position_feedback_closed_loop(km[j], Tm[j], good.K_p, Tp_bad), t)
    assert np.abs(Q[:, j] - y).max() < 0.2 * np.abs(y - robot.q0[j] - STEP).max()   # measured 12 %


def _track(robot, motor, T=3.0):
    plant = MujocoPlant(robot, motor=motor, dt=DT)
    if motor is not None:
        motor.reset()
    q0 = robot.q0.copy()
    A, w = np.array([0.3, 0.2, 0.3, 0.4, 0.4, 0.5]), 2 * np.pi * 0.5
    ctl = ComputedTorque.from_frequency(robot, 20.0, 1.0)
    n = int(round(T / DT))
    E = np.empty((n, 6))
    for k in range(n):
        q, v = plant.state()
        t = k * DT
        qr, vr, ar = q0 + A * np.sin(w * t), A * w * np.cos(w * t), -A * w * w * np.sin(w * t)
        E[k] = qr - q
        plant.step(ctl.compute(q, v, qr, vr, ar))
    return np.sqrt((E**2).mean(axis=0)), plant


@pytest.mark.slow
def test_torque_mode_fast_current_loop_is_the_ideal_torque_plant():
    """Computed torque (w = 20 rad/s) tracking 0.5 Hz sines on all joints.  Ideal torque plant vs
    JointMotors(mode="torque", current_bandwidth=2000 rad/s, L_a = 0.5 mH, F_m = 1e-5 (0.1 N m s/rad
    at the joint, uncompensated), V_max = 48 V): the per-joint RMS error is within 25 % of the ideal
    plant's (measured ratio 0.99-1.17, worst on wrist_3) and never saturates; a 5 V supply saturates
    the driver and degrades tracking."""
    robot = wbc.load_robot("ur5")
    motors = _motors("torque", F_m=1e-5, L_a=5e-4, current_bandwidth=2000.0, V_max=48.0)
    motors.apply_armature(robot)
    rms_ideal, _ = _track(robot, None)
    rms_motor, plant = _track(robot, motors)
    assert motors.voltage_saturations == 0 and plant.torque_clips == 0
    assert np.all(rms_motor < 1.25 * rms_ideal), (rms_motor / rms_ideal)
    assert np.all(rms_motor < 6e-3)
    weak = _motors("torque", F_m=1e-5, L_a=5e-4, current_bandwidth=2000.0, V_max=5.0)
    rms_weak, _ = _track(robot, weak)
    assert weak.voltage_saturations > 0
    assert rms_weak.max() > 2 * rms_ideal.max()
