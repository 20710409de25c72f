"""Tests for wbc.model.dh (docs/theory.md §2.2, §2.3)."""

import numpy as np
import pinocchio as pin
import pytest

from wbc.model.dh import dh_forward, dh_jacobian, dh_model, dh_transform

RNG_SEED = 7
L1, L2, L3 = 0.7, 0.5, 0.3
RRR = [[L1, 0.0, 0.0, 0.0], [L2, 0.0, 0.0, 0.0], [L3, 0.0, 0.0, 0.0]]

# classic PUMA 560 (standard DH, Corke) and UR5 tables, rows (a, alpha, d, theta)
PUMA = [
    [0.0, np.pi / 2, 0.0, 0.0],
    [0.4318, 0.0, 0.0, 0.0],
    [0.0203, -np.pi / 2, 0.15005, 0.0],
    [0.0, np.pi / 2, 0.4318, 0.0],
    [0.0, -np.pi / 2, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0],
]
UR5 = [
    [0.0, np.pi / 2, 0.089159, 0.0],
    [-0.425, 0.0, 0.0, 0.0],
    [-0.39225, 0.0, 0.0, 0.0],
    [0.0, np.pi / 2, 0.10915, 0.0],
    [0.0, -np.pi / 2, 0.09465, 0.0],
    [0.0, 0.0, 0.0823, 0.0],
]
# a generic table with offsets and a prismatic joint (SCARA-like + twist)
MIXED = [
    [0.3, 0.2, 0.1, 0.4],
    [0.25, np.pi, 0.0, -0.3],
    [0.0, 0.0, 0.15, 0.7],  # prismatic: d is an offset, theta constant
    [0.05, -0.5, 0.02, 0.1],
]
MIXED_TYPES = "RRPR"


def rrr_fk(q):
    q1, q12, q123 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    return np.array([L1 * np.cos(q1) + L2 * np.cos(q12) + L3 * np.cos(q123),
                     L1 * np.sin(q1) + L2 * np.sin(q12) + L3 * np.sin(q123), 0.0])


def rrr_jacobian(q):
    """Closed form of docs/theory.md §2.3: rows (x, y, omega_z)."""
    s1, s12, s123 = np.sin(q[0]), np.sin(q[0] + q[1]), np.sin(q.sum())
    c1, c12, c123 = np.cos(q[0]), np.cos(q[0] + q[1]), np.cos(q.sum())
    return np.array(
        [
            [-L1 * s1 - L2 * s12 - L3 * s123, -L2 * s12 - L3 * s123, -L3 * s123],
            [L1 * c1 + L2 * c12 + L3 * c123, L2 * c12 + L3 * c123, L3 * c123],
            [1.0, 1.0, 1.0],
        ]
    )


def test_dh_transform_matches_factorization():
    g = np.random.default_rng(RNG_SEED)
    for _ in range(50):
        a, al, d, th = g.normal(size=4)
        Rz = pin.SE3(pin.exp3(np.array([0, 0, th])), np.array([0, 0, d]))
        Rx = pin.SE3(pin.exp3(np.array([al, 0, 0])), np.array([a, 0, 0]))
        np.testing.assert_allclose(dh_transform(a, al, d, th), (Rz * Rx).homogeneous, atol=1e-12)


def test_planar_rrr_fk_and_jacobian_vs_seed_closed_form():
    model = dh_model(RRR, name="rrr")
    data = model.createData()
    fid = model.getFrameId("ee")
    assert model.name == "rrr" and model.nq == 3
    g = np.random.default_rng(RNG_SEED)
    for _ in range(100):
        q = g.uniform(-np.pi, np.pi, 3)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        M = data.oMf[fid]
        np.testing.assert_allclose(M.translation, rrr_fk(q), atol=1e-12)
        np.testing.assert_allclose(M.rotation, pin.exp3(np.array([0, 0, q.sum()])), atol=1e-12)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J[[0, 1, 5]], rrr_jacobian(q), atol=1e-12)
        np.testing.assert_allclose(J[[2, 3, 4]], 0.0, atol=1e-12)
        np.testing.assert_allclose(dh_jacobian(RRR, None, q), J, atol=1e-12)
        # docs/theory.md §2.3 intermediate frames 0T_1, 0T_2
        frames = dh_forward(RRR, "RRR", q)
        np.testing.assert_allclose(frames[1][:3, 3], [L1 * np.cos(q[0]), L1 * np.sin(q[0]), 0], atol=1e-12)
        np.testing.assert_allclose(frames[3][:3, 3], rrr_fk(q), atol=1e-12)


@pytest.mark.parametrize("table,types", [(PUMA, None), (UR5, "RRRRRR"), (MIXED, MIXED_TYPES)])
def test_model_matches_dh_forward_and_jacobian(table, types):
    model = dh_model(table, types)
    data = model.createData()
    n = len(table)
    assert model.nq == n and model.nv == n
    g = np.random.default_rng(RNG_SEED)
    for _ in range(50):
        q = g.uniform(-np.pi, np.pi, n)
        frames = dh_forward(table, types, q)
        assert len(frames) == n + 1
        np.testing.assert_allclose(frames[0], np.eye(4))
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        for i in range(1, n + 1):
            np.testing.assert_allclose(data.oMf[model.getFrameId(f"frame_{i}")].homogeneous, frames[i], atol=1e-12)
        fid = model.getFrameId("ee")
        np.testing.assert_allclose(data.oMf[fid].homogeneous, frames[n], atol=1e-12)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(dh_jacobian(table, types, q), J, atol=1e-11)
        # the chain product by hand, with the joint-variable convention
        T = np.eye(4)
        for (a, al, d, th), jt, qi in zip(table, types or "R" * n, q):
            T = T @ (dh_transform(a, al, d, th + qi) if jt == "R" else dh_transform(a, al, d + qi, th))
        np.testing.assert_allclose(T, frames[n], atol=1e-12)


def test_puma_known_pose():
    T = dh_forward(PUMA, None, np.zeros(6))[-1]
    model = dh_model(PUMA)
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.zeros(6))
    np.testing.assert_allclose(data.oMf[model.getFrameId("ee")].homogeneous, T, atol=1e-12)
    # zero-config position for standard PUMA DH (Corke p560 at qz): x = a2 + a3, y = -d3, z = d4
    np.testing.assert_allclose(T[:3, 3], [0.4318 + 0.0203, -0.15005, 0.4318], atol=1e-12)


def test_prismatic_joint_translates_along_z_prev():
    table = [[0.0, 0.0, 0.2, 0.0], [0.1, -np.pi / 2, 0.05, np.pi / 2]]
    model = dh_model(table, "RP")
    data = model.createData()
    fid = model.getFrameId("ee")
    for q2 in (0.0, 0.3, -0.4):
        q = np.array([0.5, q2])
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        frames = dh_forward(table, "RP", q)
        np.testing.assert_allclose(data.oMf[fid].homogeneous, frames[2], atol=1e-12)
        z1 = frames[1][:3, 2]
        dp = frames[2][:3, 3] - dh_forward(table, "RP", [0.5, 0.0])[2][:3, 3]
        np.testing.assert_allclose(dp, q2 * z1, atol=1e-12)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J[:3, 1], z1, atol=1e-12)
        np.testing.assert_allclose(J[3:, 1], 0.0, atol=1e-12)
    assert model.joints[2].shortname() == "JointModelPZ"


def test_model_is_valid_for_dynamics():
    model = dh_model(UR5, masses=[3.7, 8.4, 2.3, 1.2, 1.2, 0.2])
    data = model.createData()
    g = np.random.default_rng(RNG_SEED)
    masses = [model.inertias[i].mass for i in range(1, model.njoints)]
    np.testing.assert_allclose(masses, [3.7, 8.4, 2.3, 1.2, 1.2, 0.2])
    for _ in range(10):
        q, v, a = g.uniform(-np.pi, np.pi, 6), g.normal(size=6), g.normal(size=6)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.all(np.linalg.eigvalsh(M) > 0)
        tau = pin.rnea(model, data, q, v, a)
        np.testing.assert_allclose(pin.aba(model, data, q, v, tau), a, atol=1e-8)
    default = dh_model(RRR)
    assert all(default.inertias[i].mass > 0 for i in range(1, default.njoints))
    assert np.all(np.isfinite(default.lowerPositionLimit)) and np.all(np.isfinite(default.upperPositionLimit))


@pytest.mark.parametrize(
    "args,match",
    [
        (([[1.0, 0.0, 0.0]],), "shape"),
        (([[1.0, 0.0, np.nan, 0.0]],), "non-finite"),
        ((RRR, "RRX"), "joint_types"),
        ((RRR, "RR"), "joint_types"),
    ],
)
def test_invalid_tables(args, match):
    with pytest.raises(ValueError, match=match):
        dh_model(*args)
    with pytest.raises(ValueError, match=match):
        dh_forward(*args)


def test_invalid_masses_and_q():
    with pytest.raises(ValueError, match="masses"):
        dh_model(RRR, masses=[1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="q"):
        dh_forward(RRR, None, [0.0, 1.0])
