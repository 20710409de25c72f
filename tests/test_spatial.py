"""Numeric tests for wbc.spatial (docs/theory.md §1, §11.1)."""

import numpy as np
import pinocchio as pin
import pytest

from wbc.spatial import (
    EULER_CONVENTIONS,
    E_P,
    E_P_inv,
    Cx,
    Cy,
    Cz,
    SingularityError,
    angle_axis_to_matrix,
    body_rates_Jr,
    body_rates_Jr_inv,
    cartesian_to_position,
    euler_E,
    euler_E_dot,
    euler_E_inv,
    euler_to_matrix,
    is_rotation_matrix,
    make_transform,
    matrix_to_angle_axis,
    matrix_to_euler,
    matrix_to_quat,
    matrix_to_rpy,
    omega_to_euler_rates,
    position_to_cartesian,
    quat_conjugate,
    quat_from_angle_axis,
    quat_from_pin,
    quat_from_rotvec,
    quat_inverse,
    quat_left_matrix,
    quat_multiply,
    quat_right_matrix,
    quat_rotate,
    quat_to_matrix,
    quat_to_pin,
    quat_to_rotvec,
    rotvec_E,
    rotvec_E_inv,
    rotvec_exp,
    rotvec_log,
    rpy_to_matrix,
    skew,
    transform_compose,
    transform_from_pin,
    transform_inverse,
    transform_point,
    transform_to_pin,
    unskew,
)

N = 200
RNG_SEED = 1234


def rng():
    return np.random.default_rng(RNG_SEED)


def random_rotation(g):
    return pin.exp3(g.uniform(-np.pi, np.pi, 3) * 0.999 / np.sqrt(3))


def random_angles(g, conv):
    a = g.uniform(-np.pi, np.pi, 3)
    if conv in ("ZYZ", "ZXZ"):
        a[1] = g.uniform(0.05, np.pi - 0.05)
    else:
        a[1] = g.uniform(-np.pi / 2 + 0.05, np.pi / 2 - 0.05)
    return a


def omega_from_curve(Cfun, t, h=1e-6):
    """World angular velocity from [w]_x = Cdot C^T by central differences."""
    Cd = (Cfun(t + h) - Cfun(t - h)) / (2 * h)
    W = Cd @ Cfun(t).T
    return np.array([W[2, 1], W[0, 2], W[1, 0]]), W


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


# ---------------------------------------------------------------- elementary
def test_elementary_rotations_match_rodrigues_and_are_rotations():
    g = rng()
    for _ in range(50):
        t = g.uniform(-4, 4)
        for C, ax in ((Cx(t), [1, 0, 0]), (Cy(t), [0, 1, 0]), (Cz(t), [0, 0, 1])):
            assert is_rotation_matrix(C)
            np.testing.assert_allclose(C, pin.exp3(t * np.array(ax, float)), atol=1e-12)
            np.testing.assert_allclose(C, angle_axis_to_matrix(t, ax), atol=1e-12)


def test_skew_unskew():
    g = rng()
    for _ in range(20):
        v, u = g.normal(size=3), g.normal(size=3)
        np.testing.assert_allclose(skew(v) @ u, np.cross(v, u), atol=1e-12)
        np.testing.assert_allclose(unskew(skew(v)), v, atol=1e-12)


# ---------------------------------------------------------------- Euler
@pytest.mark.parametrize("conv", EULER_CONVENTIONS)
def test_euler_round_trip(conv):
    g = rng()
    for _ in range(N):
        a = random_angles(g, conv)
        C = euler_to_matrix(a, conv)
        a2 = matrix_to_euler(C, conv)
        np.testing.assert_allclose(wrap(a2 - a), 0, atol=1e-9)
        # and matrix -> angles -> matrix for random matrices
        R = random_rotation(g)
        np.testing.assert_allclose(euler_to_matrix(matrix_to_euler(R, conv), conv), R, atol=1e-9)


@pytest.mark.parametrize("conv", EULER_CONVENTIONS)
def test_euler_round_trip_at_gimbal_lock(conv):
    g = rng()
    singular = (0.0, np.pi) if conv in ("ZYZ", "ZXZ") else (np.pi / 2, -np.pi / 2)
    for b in singular:
        for _ in range(20):
            a = g.uniform(-np.pi, np.pi, 3)
            a[1] = b
            C = euler_to_matrix(a, conv)
            a2 = matrix_to_euler(C, conv)
            assert np.all(np.isfinite(a2))
            np.testing.assert_allclose(euler_to_matrix(a2, conv), C, atol=1e-9)


def test_euler_definitions_match_products_and_pinocchio():
    g = rng()
    for _ in range(50):
        a = g.uniform(-np.pi, np.pi, 3)
        np.testing.assert_allclose(euler_to_matrix(a, "ZYZ"), Cz(a[0]) @ Cy(a[1]) @ Cz(a[2]), atol=1e-12)
        np.testing.assert_allclose(euler_to_matrix(a, "ZXZ"), Cz(a[0]) @ Cx(a[1]) @ Cz(a[2]), atol=1e-12)
        np.testing.assert_allclose(euler_to_matrix(a, "XYZ"), Cx(a[0]) @ Cy(a[1]) @ Cz(a[2]), atol=1e-12)
        # ZYX [yaw, pitch, roll] == pin.rpy.rpyToMatrix(roll, pitch, yaw)
        np.testing.assert_allclose(
            euler_to_matrix(a, "ZYX"), pin.rpy.rpyToMatrix(a[2], a[1], a[0]), atol=1e-12
        )
        np.testing.assert_allclose(rpy_to_matrix(a), pin.rpy.rpyToMatrix(*a), atol=1e-12)
        R = random_rotation(g)
        np.testing.assert_allclose(matrix_to_rpy(R), pin.rpy.matrixToRpy(R), atol=1e-9)


def test_xyz_extraction_fixes_seed_typo():
    # some texts write gamma = atan2(c12, -c11); that is off by pi for a generic angle
    a = np.array([0.3, -0.4, 0.7])
    C = euler_to_matrix(a, "XYZ")
    assert not np.isclose(np.arctan2(C[0, 1], -C[0, 0]), a[2])
    np.testing.assert_allclose(matrix_to_euler(C, "XYZ"), a, atol=1e-12)


@pytest.mark.parametrize("conv", EULER_CONVENTIONS)
def test_euler_E_against_finite_differences(conv):
    g = rng()
    for _ in range(N // 2):
        a0 = random_angles(g, conv)
        ad = g.normal(size=3)
        add = g.normal(size=3)
        curve = lambda t: euler_to_matrix(a0 + ad * t + 0.5 * add * t * t, conv)  # noqa: E731
        w_fd, W = omega_from_curve(curve, 0.0)
        np.testing.assert_allclose(W, -W.T, atol=1e-7)  # Cdot C^T is skew
        E = euler_E(a0, conv)
        np.testing.assert_allclose(E @ ad, w_fd, atol=1e-7)
        Ei = euler_E_inv(a0, conv)
        np.testing.assert_allclose(Ei @ E, np.eye(3), atol=1e-9)
        np.testing.assert_allclose(E @ Ei, np.eye(3), atol=1e-9)
        np.testing.assert_allclose(omega_to_euler_rates(a0, w_fd, conv), ad, atol=1e-6)
        # angular acceleration: omegadot = E add + Edot ad
        h = 1e-5
        wp, _ = omega_from_curve(curve, h)
        wm, _ = omega_from_curve(curve, -h)
        wdot_fd = (wp - wm) / (2 * h)
        wdot = E @ add + euler_E_dot(a0, ad, conv) @ ad
        np.testing.assert_allclose(wdot, wdot_fd, atol=2e-4)


@pytest.mark.parametrize(
    "conv,b", [("ZYZ", 0.0), ("ZYZ", np.pi), ("ZXZ", 0.0), ("ZXZ", np.pi), ("ZYX", np.pi / 2), ("ZYX", -np.pi / 2), ("XYZ", np.pi / 2), ("XYZ", -np.pi / 2)]
)
def test_euler_E_inv_raises_at_singularity(conv, b):
    a = np.array([0.3, b, -0.2])
    with pytest.raises(SingularityError, match=conv):
        euler_E_inv(a, conv)
    with pytest.raises(ValueError):  # SingularityError is a ValueError
        omega_to_euler_rates(a, [1.0, 0.0, 0.0], conv)
    assert np.linalg.matrix_rank(euler_E(a, conv), tol=1e-9) == 2


def test_body_rates_Jr_against_finite_differences():
    g = rng()
    for _ in range(N // 2):
        rpy = g.uniform(-np.pi, np.pi, 3)
        rpy[1] = g.uniform(-1.5, 1.5)
        rates = g.normal(size=3)
        curve = lambda t: rpy_to_matrix(rpy + rates * t)  # noqa: E731
        w_world, _ = omega_from_curve(curve, 0.0)
        w_body = curve(0.0).T @ w_world
        Jr = body_rates_Jr(rpy)
        np.testing.assert_allclose(Jr @ rates, w_body, atol=1e-7)
        np.testing.assert_allclose(body_rates_Jr_inv(rpy) @ Jr, np.eye(3), atol=1e-9)
        # agrees with Pinocchio's body-frame rpy Jacobian
        np.testing.assert_allclose(Jr, pin.rpy.computeRpyJacobian(rpy, pin.LOCAL), atol=1e-12)
    with pytest.raises(SingularityError, match="pitch"):
        body_rates_Jr_inv([0.2, np.pi / 2, 0.1])


# ---------------------------------------------------------------- angle axis / rotvec
def test_rotvec_exp_log_vs_pinocchio_and_round_trip():
    g = rng()
    for _ in range(N):
        phi = g.normal(size=3)
        phi *= g.uniform(0, np.pi * 0.999) / np.linalg.norm(phi)
        C = rotvec_exp(phi)
        np.testing.assert_allclose(C, pin.exp3(phi), atol=1e-12)
        np.testing.assert_allclose(rotvec_log(C), phi, atol=1e-9)
        np.testing.assert_allclose(rotvec_log(C), pin.log3(C), atol=1e-9)
        th, n = matrix_to_angle_axis(C)
        np.testing.assert_allclose(angle_axis_to_matrix(th, n), C, atol=1e-10)


@pytest.mark.parametrize("t", [0.0, 1e-12, 1e-8, 1e-5, 3e-4, np.pi - 1e-3, np.pi - 1e-7, np.pi])
def test_rotvec_robust_near_zero_and_pi(t):
    g = rng()
    for _ in range(20):
        n = g.normal(size=3)
        n /= np.linalg.norm(n)
        phi = t * n
        C = rotvec_exp(phi)
        assert is_rotation_matrix(C, 1e-12)
        np.testing.assert_allclose(C, angle_axis_to_matrix(t, n), atol=1e-12)
        phi2 = rotvec_log(C)
        if t < np.pi - 1e-6:
            np.testing.assert_allclose(phi2, phi, atol=1e-8)
        np.testing.assert_allclose(rotvec_exp(phi2), C, atol=1e-9)
        assert np.linalg.norm(phi2) <= np.pi + 1e-12


def test_angle_axis_seed_typo_axis_sign():
    # seed: n_y = (c31 - c13)/(2 sin theta) -- wrong sign; correct is c13 - c31
    C = angle_axis_to_matrix(0.8, [0.0, 1.0, 0.0])
    th, n = matrix_to_angle_axis(C)
    np.testing.assert_allclose([th, *n], [0.8, 0.0, 1.0, 0.0], atol=1e-12)
    assert (C[2, 0] - C[0, 2]) / (2 * np.sin(th)) < 0


def test_rotvec_E_against_finite_differences():
    g = rng()
    for scale in (1e-6, 0.5, 2.5):
        for _ in range(30):
            phi = g.normal(size=3)
            phi *= scale / np.linalg.norm(phi)
            pd = g.normal(size=3)
            w_fd, _ = omega_from_curve(lambda t: rotvec_exp(phi + pd * t), 0.0)
            np.testing.assert_allclose(rotvec_E(phi) @ pd, w_fd, atol=1e-7)
            np.testing.assert_allclose(rotvec_E_inv(phi) @ rotvec_E(phi), np.eye(3), atol=1e-9)
            # left Jacobian = pin.Jlog3's inverse convention: Jexp3 is the right Jacobian
            np.testing.assert_allclose(rotvec_E(phi), pin.Jexp3(-phi), atol=1e-9)
    with pytest.raises(SingularityError):
        rotvec_E_inv([2 * np.pi, 0.0, 0.0])


# ---------------------------------------------------------------- quaternions
def random_quat(g):
    q = g.normal(size=4)
    return q / np.linalg.norm(q)


def test_quat_matrix_round_trip_and_pinocchio():
    g = rng()
    for _ in range(N):
        q = random_quat(g)
        C = quat_to_matrix(q)
        assert is_rotation_matrix(C, 1e-12)
        pq = pin.Quaternion(quat_to_pin(q))  # pin takes [x, y, z, w]
        np.testing.assert_allclose(C, pq.toRotationMatrix(), atol=1e-12)
        q2 = matrix_to_quat(C)
        assert q2[0] >= 0
        np.testing.assert_allclose(q2, q * np.sign(q[0]), atol=1e-10)
        np.testing.assert_allclose(quat_from_pin(pq.coeffs()), q, atol=1e-12)
        np.testing.assert_allclose(quat_from_pin(quat_to_pin(q)), q, atol=0)


@pytest.mark.parametrize("t", [0.0, 1e-9, np.pi / 2, np.pi - 1e-9, np.pi])
def test_matrix_to_quat_shepperd_robust(t):
    g = rng()
    for axis in list(np.eye(3)) + [g.normal(size=3) for _ in range(20)]:
        C = angle_axis_to_matrix(t, axis)
        q = matrix_to_quat(C)
        np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-14)
        np.testing.assert_allclose(quat_to_matrix(q), C, atol=1e-12)


def test_quat_product_equals_matrix_product():
    g = rng()
    for _ in range(N):
        p, q = random_quat(g), random_quat(g)
        pq = quat_multiply(p, q)
        np.testing.assert_allclose(quat_to_matrix(pq), quat_to_matrix(p) @ quat_to_matrix(q), atol=1e-12)
        np.testing.assert_allclose(quat_left_matrix(p) @ q, quat_right_matrix(q) @ p, atol=1e-12)
        ref = pin.Quaternion(quat_to_pin(p)) * pin.Quaternion(quat_to_pin(q))
        np.testing.assert_allclose(quat_from_pin(ref.coeffs()), pq, atol=1e-12)
        np.testing.assert_allclose(quat_multiply(q, quat_inverse(q)), [1, 0, 0, 0], atol=1e-12)
        np.testing.assert_allclose(quat_inverse(q), quat_conjugate(q), atol=1e-12)


def test_quat_rotate_equals_matrix_and_sandwich():
    g = rng()
    for _ in range(N):
        q, v = random_quat(g), g.normal(size=3)
        Cv = quat_to_matrix(q) @ v
        np.testing.assert_allclose(quat_rotate(q, v), Cv, atol=1e-12)
        sandwich = quat_multiply(quat_multiply(q, np.concatenate([[0.0], v])), quat_inverse(q))
        np.testing.assert_allclose(sandwich, np.concatenate([[0.0], Cv]), atol=1e-12)


def test_quat_angle_axis_rotvec():
    g = rng()
    for _ in range(50):
        th = g.uniform(0, np.pi)
        n = g.normal(size=3)
        n /= np.linalg.norm(n)
        q = quat_from_angle_axis(th, n)
        np.testing.assert_allclose(quat_to_matrix(q), angle_axis_to_matrix(th, n), atol=1e-12)
        np.testing.assert_allclose(quat_from_rotvec(th * n), q, atol=1e-12)
        np.testing.assert_allclose(quat_to_rotvec(q), th * n, atol=1e-8)


# ---------------------------------------------------------------- positions
@pytest.mark.parametrize("kind", ["cartesian", "cylindrical", "spherical"])
def test_position_round_trip_and_E_P(kind):
    g = rng()
    for _ in range(N):
        r = g.normal(size=3) * 2
        chi = cartesian_to_position(r, kind)
        np.testing.assert_allclose(position_to_cartesian(chi, kind), r, atol=1e-12)
        np.testing.assert_allclose(cartesian_to_position(position_to_cartesian(chi, kind), kind), chi, atol=1e-10)
        # E_P against finite differences of the position map
        h = 1e-6
        J = np.column_stack(
            [
                (position_to_cartesian(chi + h * e, kind) - position_to_cartesian(chi - h * e, kind)) / (2 * h)
                for e in np.eye(3)
            ]
        )
        np.testing.assert_allclose(E_P(chi, kind), J, atol=1e-8)
        np.testing.assert_allclose(E_P_inv(chi, kind) @ E_P(chi, kind), np.eye(3), atol=1e-9)


def test_spherical_convention():
    # theta azimuth, phi polar from +z: [r, theta, phi] = [2, pi/2, pi/2] -> +y
    np.testing.assert_allclose(position_to_cartesian([2.0, np.pi / 2, np.pi / 2], "spherical"), [0, 2, 0], atol=1e-12)
    np.testing.assert_allclose(position_to_cartesian([2.0, 0.3, 0.0], "spherical"), [0, 0, 2], atol=1e-12)


@pytest.mark.parametrize(
    "kind,chi,match",
    [
        ("cylindrical", [0.0, 0.3, 1.0], "rho"),
        ("spherical", [0.0, 0.3, 1.0], "r = 0"),
        ("spherical", [1.0, 0.3, 0.0], "sin"),
        ("spherical", [1.0, 0.3, np.pi], "sin"),
    ],
)
def test_position_singularities_raise(kind, chi, match):
    with pytest.raises(SingularityError, match=match):
        E_P_inv(chi, kind)


# ---------------------------------------------------------------- transforms
def test_transforms_vs_pinocchio():
    g = rng()
    for _ in range(50):
        M1, M2 = pin.SE3.Random(), pin.SE3.Random()
        T1 = make_transform(M1.rotation, M1.translation)
        T2 = transform_from_pin(M2)
        np.testing.assert_allclose(T1, M1.homogeneous, atol=1e-12)
        np.testing.assert_allclose(transform_inverse(T1), M1.inverse().homogeneous, atol=1e-12)
        np.testing.assert_allclose(transform_inverse(T1) @ T1, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(transform_compose(T1, T2), (M1 * M2).homogeneous, atol=1e-12)
        p = g.normal(size=3)
        np.testing.assert_allclose(transform_point(T1, p), M1.act(p), atol=1e-12)
        P = g.normal(size=(5, 3))
        np.testing.assert_allclose(transform_point(T1, P), np.array([M1.act(x) for x in P]), atol=1e-12)
        np.testing.assert_allclose(transform_to_pin(T1).homogeneous, T1, atol=1e-12)


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "fn,args,name",
    [
        (euler_to_matrix, ([0.0, 1.0], "ZYX"), "angles"),
        (euler_to_matrix, ([0.0, np.nan, 1.0], "ZYX"), "angles"),
        (euler_to_matrix, ([0.0, 0.0, 1.0], "XYX"), "convention"),
        (matrix_to_euler, (np.eye(4), "ZYX"), "C"),
        (matrix_to_euler, (2 * np.eye(3), "ZYX"), "rotation"),
        (rotvec_exp, ([np.inf, 0, 0],), "phi"),
        (rotvec_log, (np.full((3, 3), np.nan),), "C"),
        (quat_to_matrix, ([1.0, 0.0, 0.0],), "q"),
        (quat_to_matrix, ([2.0, 0.0, 0.0, 0.0],), "unit"),
        (quat_multiply, ([1.0, 0, 0, 0], [1.0, 0, 0]), "q"),
        (make_transform, (np.eye(3), [0.0, 1.0]), "r"),
        (transform_inverse, (np.ones((4, 4)),), "T"),
        (transform_point, (np.eye(4), [1.0, np.nan, 0.0]), "p"),
        (Cx, (np.nan,), "phi"),
        (E_P, ([1.0, 2.0], "spherical"), "chi"),
        (E_P, ([1.0, 2.0, 3.0], "polar"), "kind"),
    ],
)
def test_invalid_inputs_raise_value_error_naming_argument(fn, args, name):
    with pytest.raises(ValueError, match=name):
        fn(*args)
