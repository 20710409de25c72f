import numpy as np
import pytest

from wbc.systems.multirotor import (GimbalLockError, InfeasibleAllocationError, Multirotor, PositionController,
                                    euler_rates_from_body_rates, euler_rates_matrix, euler_zyx_from_rot,
                                    figure_of_merit, hover_power, quat_to_rot, rot_zyx, rotor_disk_area)

rng = np.random.default_rng(1)


@pytest.fixture(scope="module", params=["hector", "iris"])
def mr(request):
    return Multirotor.from_example_robot_data(request.param)


def test_model_from_example_robot_data():
    h = Multirotor.from_example_robot_data("hector")
    assert h.mass == pytest.approx(1.477)
    assert np.allclose(np.diag(h.inertia), [0.01152, 0.01152, 0.0218])
    assert h.arm_length == pytest.approx(0.215)
    i = Multirotor.from_example_robot_data("iris")
    assert i.mass == pytest.approx(1.535)
    assert i.n_rotors == 4 and np.all(np.abs(i.rotor_positions[:, 0]) == pytest.approx(0.13))


def test_plus_quad_matrix_matches_seed():
    l, b, d = 0.2, 2e-5, 3e-7
    m = Multirotor.plus_quad(1.0, np.eye(3) * 0.01, l, b, d, 900.0)
    w2 = rng.uniform(0, 8e5, 4)
    U = m.mix(w2)
    assert U[0] == pytest.approx(b * w2.sum())
    assert U[1] == pytest.approx(l * b * (w2[3] - w2[1]))          # textbook U2
    assert U[2] == pytest.approx(l * b * (w2[0] - w2[2]))          # textbook M_T pitch l(T1 - T3)
    assert U[3] == pytest.approx(d * (-w2[0] + w2[1] - w2[2] + w2[3]))  # textbook U4
    # cross-check roll/pitch against r x F with F = (0, 0, -T) in FRD
    M = sum(np.cross(m.rotor_positions[i], [0, 0, -b * w2[i]]) for i in range(4))
    assert np.allclose(M[:2], U[1:3])


def test_allocation_round_trip(mr):
    for _ in range(50):
        w2 = rng.uniform(0.1, 0.9, mr.n_rotors) * mr.w_sq_max
        U = mr.mix(w2)
        assert np.allclose(mr.allocate(U), w2, rtol=1e-9)
        assert np.allclose(mr.mix(mr.allocate(U)), U, rtol=1e-9)


def test_allocation_infeasible_raises_and_clip_saturates(mr):
    U = np.array([5 * mr.mass * mr.g, 0, 0, 0])  # more than 4 b w_max^2?
    if U[0] < mr.b * mr.n_rotors * mr.w_sq_max:
        U[0] = 1.5 * mr.b * mr.n_rotors * mr.w_sq_max
    with pytest.raises(InfeasibleAllocationError, match="outside"):
        mr.allocate(U)
    w2 = mr.allocate(U, mode="clip")
    assert np.all(w2 >= 0) and np.all(w2 <= mr.w_sq_max * (1 + 1e-12))
    assert np.allclose(w2, mr.w_sq_max, rtol=1e-6)
    # negative thrust demand on one rotor: pure roll moment at zero thrust
    with pytest.raises(InfeasibleAllocationError):
        mr.allocate([0.0, 0.5, 0.0, 0.0])
    # big yaw demand with hover thrust: clip keeps thrust and gives up yaw first
    Uy = np.array([mr.mass * mr.g, 0, 0, 10.0])
    w2 = mr.allocate(Uy, mode="clip")
    Ur = mr.mix(w2)
    assert np.all(w2 >= -1e-9) and Ur[0] == pytest.approx(mr.mass * mr.g, rel=2e-2)
    assert 0 < Ur[3] < 10.0


def test_hover_equilibrium(mr):
    w2 = mr.hover_w_sq()
    assert np.allclose(w2, mr.mass * mr.g / (4 * mr.b), rtol=1e-12)
    x = mr.make_state(p=(0, 0, -2.0))
    xd = mr.dynamics(x, w2)
    assert np.abs(xd).max() < 1e-12
    for _ in range(500):
        x = mr.step(x, w2, 0.01)
    assert np.abs(x[:3] - [0, 0, -2.0]).max() < 1e-9


def test_free_fall_and_body_dynamics_gravity_direction(mr):
    # NED: with no thrust the vehicle accelerates along +z at g
    x = mr.make_state(euler=(0.2, -0.3, 1.0))
    xd = mr.dynamics(x, np.zeros(4))
    R = quat_to_rot(x[3:7])
    assert np.allclose(R @ xd[7:10], [0, 0, mr.g])


def _step_run(mr, target, yaw=0.0, T=7.0, dt=0.002):
    ctrl = PositionController(mr)
    x = mr.make_state()
    traj = np.empty((int(T / dt), 6))
    for k in range(traj.shape[0]):
        x = mr.step(x, ctrl(x, target, yaw), dt)
        traj[k] = np.r_[x[:3], mr.euler(x)]
    return np.arange(1, traj.shape[0] + 1) * dt, traj


@pytest.mark.slow
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_one_metre_steps(mr, axis):
    target = np.zeros(3)
    target[axis] = 1.0 if axis < 2 else -1.0  # z: 1 m climb (NED z = -1)
    t, traj = _step_run(mr, target)
    y = traj[:, axis] / target[axis]
    assert y.max() <= 1.10                                     # overshoot <= 10 %
    outside = np.nonzero(np.abs(y - 1.0) > 0.05)[0]
    assert t[outside[-1]] < 5.0                               # 5 % settling before 5 s
    assert np.abs(traj[-1, :3] - target).max() < 0.01
    others = [i for i in range(3) if i != axis]
    assert np.abs(traj[:, others]).max() < 0.02               # decoupled


@pytest.mark.slow
def test_yaw_turn_90_deg(mr):
    t, traj = _step_run(mr, np.zeros(3), yaw=np.pi / 2, T=5.0)
    psi = traj[:, 5]
    assert psi.max() <= np.pi / 2 * 1.10
    assert abs(psi[-1] - np.pi / 2) < np.radians(1.0)
    assert np.abs(traj[:, :3]).max() < 0.02


def test_J_r_derivation_and_gimbal_lock():
    for _ in range(20):
        phi, th, psi = rng.uniform(-1.4, 1.4, 3)
        rates = rng.normal(size=3)
        h = 1e-6
        # omega_B from finite differences of C_EB: skew(omega) = C^T C_dot
        C0 = rot_zyx(phi, th, psi)
        C1 = rot_zyx(*(np.array([phi, th, psi]) + h * rates))
        W = C0.T @ (C1 - C0) / h
        omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
        assert np.allclose(euler_rates_matrix(phi, th) @ rates, omega, atol=1e-5)
        assert np.allclose(euler_rates_from_body_rates(phi, th, omega), rates, atol=1e-4)
        assert np.allclose(euler_zyx_from_rot(C0), [phi, th, psi])
    with pytest.raises(GimbalLockError, match="gimbal lock"):
        euler_rates_from_body_rates(0.1, np.pi / 2, [0.0, 0.1, 0.2])
    with pytest.raises(GimbalLockError):
        euler_rates_from_body_rates(0.1, -np.pi / 2 + 1e-8, [0.0, 0.1, 0.2])
    with pytest.raises(GimbalLockError):
        euler_zyx_from_rot(rot_zyx(0.3, np.pi / 2, 0.1))
    # just outside the threshold it still works
    euler_rates_from_body_rates(0.1, np.pi / 2 - 1e-3, [0.0, 0.1, 0.2])


def test_hover_power_and_figure_of_merit():
    m, rho, R = 1.5, 1.225, 0.12
    A = rotor_disk_area(R, 4)
    P = hover_power(m, rho, A)
    T = m * 9.81
    # momentum theory: P = T v_i, v_i = sqrt(T / (2 rho A))
    assert P == pytest.approx(T * np.sqrt(T / (2 * rho * A)), rel=1e-12)
    # 4 rotors each carrying T/4 with area A/4 give the same total
    assert 4 * hover_power(m / 4, rho, A / 4) == pytest.approx(P, rel=1e-12)
    assert figure_of_merit(P, P / 0.65) == pytest.approx(0.65)
    with pytest.raises(ValueError):
        figure_of_merit(P, 0.5 * P)
    with pytest.raises(ValueError):
        hover_power(m, rho, 0.0)
