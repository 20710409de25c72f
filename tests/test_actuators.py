import numpy as np
import pytest

from wbc.systems.actuators import (DCMotor, PositionFeedbackController, PositionVelocityController,
                                   UnstableDesignError, design_position_loop, design_position_velocity_loop,
                                   is_hurwitz, position_feedback_closed_loop, position_velocity_closed_loop,
                                   step_response_from_tf)


def _run_motor(m, u, T, dt):
    n = int(round(T / dt))
    th, w = np.empty(n + 1), np.empty(n + 1)
    th[0], w[0] = m.theta, m.omega
    for k in range(n):
        th[k + 1], w[k + 1] = m.step(u, dt)
    return np.arange(n + 1) * dt, th, w


def test_seed_motor_constants():
    m = DCMotor(k_t=0.04, k_v=0.05, R_a=2.0, I_m=3e-5, F_m=0.0, K_r=40, I_load=0.4)
    assert m.k_m == pytest.approx(1 / m.k_v)
    I = m.I_m + m.I_load / m.K_r**2
    assert m.T_m == pytest.approx(m.R_a * I / (m.k_t * m.k_v))
    assert m.reflected_inertia() == pytest.approx(40**2 * 3e-5)
    num, den = m.tf_position()
    assert np.allclose(num, [m.k_m]) and np.allclose(den, [m.T_m, 1.0, 0.0])


def test_first_order_step_response_matches_tf():
    m = DCMotor(k_t=0.05, k_v=0.05, R_a=1.5, I_m=2e-5, F_m=1e-5, I_load=0.02)
    V = 6.0
    t, th, w = _run_motor(m, V, 0.15, 1e-4)
    w_ref = step_response_from_tf(*m.tf_velocity(), t, V)
    th_ref = step_response_from_tf(*m.tf_position(), t, V)
    # closed form of M(s) = k_m/(s(1+T_m s))
    km, Tm = m.k_m, m.T_m
    assert np.allclose(th_ref, km * V * (t - Tm * (1 - np.exp(-t / Tm))), atol=1e-10)
    assert np.abs(w - w_ref).max() < 1e-6 * km * V
    assert np.abs(th - th_ref).max() < 1e-6 * km * V * t[-1]
    assert w[-1] == pytest.approx(km * V * (1 - np.exp(-t[-1] / Tm)), rel=1e-6)  # velocity generator
    assert m.steady_speed(V) == pytest.approx(km * V)


def test_second_order_with_inductance_matches_tf():
    m = DCMotor(k_t=0.05, k_v=0.05, R_a=1.0, L_a=2e-3, I_m=2e-5, I_load=0.01)
    num, den = m.tf_velocity()
    assert len(den) == 3 and is_hurwitz(den)
    t, th, w = _run_motor(m, 3.0, 0.1, 2e-5)
    w_ref = step_response_from_tf(num, den, t, 3.0)
    assert np.abs(w - w_ref).max() < 1e-5 * np.abs(w_ref).max()
    th_ref = step_response_from_tf(*m.tf_position(), t, 3.0)
    assert np.abs(th - th_ref).max() < 1e-5 * np.abs(th_ref).max()


def test_torque_generator_mode():
    m = DCMotor(mode="current", k_t=0.05, I_m=2e-5, F_m=0.0, I_load=0.0, G_i=2.0)
    t, th, w = _run_motor(m, 1.5, 0.01, 1e-4)
    acc = m.k_t * m.G_i * 1.5 / m.I_m
    assert w[-1] == pytest.approx(acc * t[-1], rel=1e-9)       # torque independent of speed
    assert m.joint_torque() == pytest.approx(m.K_r * m.k_t * 3.0)


def test_design_helper_places_poles_and_Tp_gt_Tm():
    km, Tm = 20.0, 0.008
    d = design_position_loop(km, Tm, bandwidth=30.0, damping=0.7)
    assert d.T_p > Tm and d.stable
    target = np.roots([1.0, 2 * 0.7 * 30.0, 900.0])
    for p in target:
        assert np.min(np.abs(d.poles - p)) < 1e-6
    with pytest.raises(UnstableDesignError, match="bandwidth"):
        design_position_loop(km, Tm, bandwidth=200.0, damping=0.7)
    with pytest.raises(UnstableDesignError, match="T_p"):
        design_position_loop(km, Tm, T_p=0.5 * Tm, K_p=10.0)


def test_Tp_vs_Tm_stability_routh():
    km, Tm, Kp = 20.0, 0.01, 15.0
    for Tp in [1.5 * Tm, 3 * Tm, 30 * Tm]:
        assert is_hurwitz(position_feedback_closed_loop(km, Tm, Kp, Tp)[1])
    for Tp in [0.2 * Tm, 0.9 * Tm]:
        den = position_feedback_closed_loop(km, Tm, Kp, Tp)[1]
        assert not is_hurwitz(den)
        assert np.roots(den).real.max() > 0


def _closed_loop_sim(m, ctrl, ref, T, dt, pv=False):
    n = int(round(T / dt))
    th = np.empty(n + 1)
    th[0] = m.theta
    for k in range(n):
        u = ctrl(ref, m.theta, m.omega, dt) if pv else ctrl(ref, m.theta, dt)
        m.step(u, dt)
        th[k + 1] = m.theta
    return np.arange(n + 1) * dt, th


@pytest.mark.slow
def test_closed_position_loop_sim_matches_tf_and_unstable_case_diverges():
    m = DCMotor(k_t=0.05, k_v=0.05, R_a=1.0, I_m=2e-5, I_load=0.005)
    d = design_position_loop(m.k_m, m.T_m, bandwidth=15.0, damping=0.8)
    dt = 2e-5
    t, th = _closed_loop_sim(m, PositionFeedbackController(d.K_p, d.T_p), 1.0, 0.6, dt)
    ref = step_response_from_tf(d.num, d.den, t, 1.0)
    assert np.abs(th - ref).max() < 5e-3
    assert th[-1] == pytest.approx(1.0, abs=2e-2)
    # T_p < T_m: same K_p, the simulated loop oscillates with a growing envelope,
    # exactly as the (unstable) closed-loop TF predicts
    m2 = DCMotor(k_t=0.05, k_v=0.05, R_a=1.0, I_m=2e-5, I_load=0.005)
    Tp_bad = 0.3 * m2.T_m
    num2, den2 = position_feedback_closed_loop(m2.k_m, m2.T_m, d.K_p, Tp_bad)
    assert not is_hurwitz(den2)
    t2, th2 = _closed_loop_sim(m2, PositionFeedbackController(d.K_p, Tp_bad), 1.0, 6.0, 5e-4)
    ref2 = step_response_from_tf(num2, den2, t2, 1.0)
    assert np.abs(th2 - ref2).max() < 2e-2 * np.abs(ref2).max()  # ZOH PI at 2 kHz vs continuous TF
    early = np.abs(th2[(t2 > 0.5) & (t2 < 1.5)] - 1).max()
    late = np.abs(th2[t2 > 5.0] - 1).max()
    assert late > 5 * early


@pytest.mark.slow
def test_position_velocity_loop_cancels_motor_pole():
    m = DCMotor(k_t=0.05, k_v=0.05, R_a=1.0, I_m=2e-5, I_load=0.005)
    KP, KV, TV = design_position_velocity_loop(m.k_m, m.T_m, omega_n=40.0, zeta=1.0)
    num, den = position_velocity_closed_loop(m.k_m, m.T_m, KP, KV, TV)
    assert is_hurwitz(den)
    poles = np.sort_complex(np.roots(den))
    assert np.allclose(np.sort(poles.real), np.sort([-1 / m.T_m, -40.0, -40.0]), rtol=1e-3)
    t, th = _closed_loop_sim(m, PositionVelocityController(KP, KV, TV), 1.0, 0.4, 2e-5, pv=True)
    ref = step_response_from_tf(num, den, t, 1.0)
    assert np.abs(th - ref).max() < 5e-3
    assert th.max() < 1.0 + 1e-3                # critically damped: no overshoot


# ---------------------------------------------------------------- JointMotors (plant hook)
from wbc.systems.actuators import JointMotors  # noqa: E402


def test_joint_motors_voltage_mode_torque_formula():
    m = DCMotor(k_t=0.05, k_v=0.06, R_a=2.0, K_r=30.0, I_m=1e-5, F_m=2e-5)
    jm = JointMotors(m, 2, mode="voltage")
    v, qd = np.array([10.0, -4.0]), np.array([0.5, -1.0])
    tau = jm.torque(v, qd, 1e-3)
    i = (v - m.k_v * m.K_r * qd) / m.R_a                      # L_a = 0: static electrical equation
    assert np.allclose(jm.current, i)
    assert np.allclose(tau, m.K_r * (m.k_t * i - m.F_m * m.K_r * qd))
    # joint-side damping at zero voltage is K_r^2 (F_m + k_t k_v / R_a)
    assert np.allclose(jm.torque(np.zeros(2), qd, 1e-3), -jm.joint_damping() * qd)
    # voltage limit
    jm2 = JointMotors(m, 2, mode="voltage", V_max=5.0)
    jm2.torque(v, np.zeros(2), 1e-3)
    assert np.allclose(jm2.voltage, [5.0, -4.0]) and jm2.voltage_saturations == 1
    # with inductance: exact exponential approach to the static current
    mL = DCMotor(k_t=0.05, k_v=0.06, R_a=2.0, K_r=30.0, L_a=2e-3)
    jl = JointMotors(mL, 1, mode="voltage")
    jl.torque([10.0], [0.0], 1e-3)
    assert jl.current[0] == pytest.approx(5.0 * (1 - np.exp(-1e-3 * 2.0 / 2e-3)))


def test_joint_motors_torque_mode_current_loop_and_limits():
    m = DCMotor(k_t=0.05, k_v=0.05, R_a=1.0, K_r=50.0, L_a=1e-3)
    jm = JointMotors(m, 1, mode="torque", current_bandwidth=1000.0)
    tau = [jm.torque([10.0], [0.0], 1e-3)[0] for _ in range(10)]
    # first-order current loop: tau_k = 10 (1 - e^{-w_c k dt})
    assert np.allclose(tau, 10.0 * (1 - np.exp(-1000.0 * 1e-3 * np.arange(1, 11))))
    # current limit
    jm = JointMotors(m, 1, mode="torque", current_bandwidth=1e5, i_max=2.0)
    assert jm.torque([10.0], [0.0], 1e-3)[0] == pytest.approx(50 * 0.05 * 2.0, rel=1e-6)
    # voltage limit with back-emf: at speed the reachable current is (V_max - k_v K_r qd) / R_a
    m0 = DCMotor(k_t=0.05, k_v=0.05, R_a=1.0, K_r=50.0)
    jm = JointMotors(m0, 1, mode="torque", current_bandwidth=1e5, V_max=12.0)
    tau = jm.torque([100.0], [2.0], 1e-3)[0]
    assert tau == pytest.approx(50 * 0.05 * (12.0 - 0.05 * 50 * 2.0) / 1.0, rel=1e-6)
    assert jm.voltage_saturations > 0
    with pytest.raises(ValueError):
        JointMotors(m0, mode="speed", n=1)
    with pytest.raises(ValueError):
        JointMotors(m0)


def test_joint_motors_armature_and_seed_constants():
    import wbc
    robot = wbc.load_robot("ur5")
    jm = JointMotors(DCMotor(K_r=80.0, I_m=2e-5, k_t=0.05, k_v=0.05, R_a=1.0), robot.na)
    old = jm.apply_armature(robot)
    assert np.allclose(robot.model.armature, 80.0**2 * 2e-5)
    robot.update(robot.q0, np.zeros(robot.nv))
    Md = np.diag(robot.M).copy()
    robot.model.armature = old
    robot.update(robot.q0, np.zeros(robot.nv))
    assert np.allclose(Md - np.diag(robot.M), 80.0**2 * 2e-5)        # crba includes the armature
    km, Tm = jm.k_m_T_m(Md)
    ref = DCMotor(K_r=80.0, I_m=2e-5, k_t=0.05, k_v=0.05, R_a=1.0, I_load=Md[0] - 80.0**2 * 2e-5)
    assert km[0] == pytest.approx(ref.k_m) and Tm[0] == pytest.approx(ref.T_m)
