import numpy as np
import pinocchio as pin
import pytest

from wbc.systems.wheeled import (Bicycle, DifferentialDrive, KanayamaController, Unicycle, circle_reference,
                                 lateral_velocity, nonholonomic_rows, planar_base_layout)

rng = np.random.default_rng(0)


def test_unicycle_G_spans_nullspace():
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 3)
        A, G = Unicycle.constraint(q), Unicycle.input_map(q)
        assert np.abs(A @ G).max() < 1e-14
        assert np.linalg.matrix_rank(G) == 2  # = 3 - rank(A^T)


@pytest.mark.parametrize("drive", ["front", "rear"])
def test_bicycle_G_spans_nullspace(drive):
    bike = Bicycle(L=1.3, drive=drive)
    for _ in range(50):
        q = np.r_[rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi), rng.uniform(-1.2, 1.2)]
        A, G = bike.constraint(q), bike.input_map(q)
        assert np.abs(A @ G).max() < 1e-13
        assert np.linalg.matrix_rank(A) == 2 and np.linalg.matrix_rank(G) == 2


def test_bicycle_motion_satisfies_both_constraints():
    bike = Bicycle(L=1.0)
    q = np.zeros(4)
    for k in range(400):
        u = (1.0, 0.4 * np.cos(0.02 * k))
        qd = bike.qdot(q, u)
        assert np.abs(bike.constraint(q) @ qd).max() < 1e-12
        q = bike.step(q, *u, 0.01)
    # front wheel also does not slip: its velocity is along theta + phi
    assert np.isfinite(q).all() and np.linalg.norm(q[:2]) > 1.0


def test_wheel_speed_round_trip():
    dd = DifferentialDrive(r=0.08, d=0.42)
    for _ in range(100):
        v, w = rng.uniform(-2, 2), rng.uniform(-3, 3)
        wr, wl = dd.twist_to_wheels(v, w)
        v2, w2 = dd.wheels_to_twist(wr, wl)
        assert abs(v - v2) < 1e-12 and abs(w - w2) < 1e-12
    assert dd.wheels_to_twist(10.0, 10.0) == pytest.approx((0.8, 0.0))
    assert dd.wheels_to_twist(5.0, -5.0) == pytest.approx((0.0, 2 * 0.08 * 5 / 0.42))


def test_exact_unicycle_step_is_a_circle_arc():
    q = np.array([0.3, -0.2, 0.7])
    v, w = 1.2, 0.8
    R = v / w
    c = q[:2] + R * np.array([-np.sin(q[2]), np.cos(q[2])])
    q1 = Unicycle.step(q, v, w, 1.7)
    assert np.linalg.norm(q1[:2] - c) == pytest.approx(R, rel=1e-12)
    assert q1[2] == pytest.approx(0.7 + 0.8 * 1.7)
    # small-omega branch is continuous with the arc branch
    a = Unicycle.step(q, v, 1e-6, 0.5)
    b = Unicycle.step(q, v, 0.0, 0.5)
    assert np.abs(a - b).max() < 1e-6


def test_kanayama_tracks_circle_from_offset():
    ctrl = KanayamaController()
    dd = DifferentialDrive(r=0.1, d=0.5)
    q = np.array([-0.3, 0.4, 0.5])
    dt, T = 0.01, 30.0
    errs, lat = [], []
    for k in range(int(T / dt)):
        t = k * dt
        qr, vr, wr = circle_reference(t, radius=2.0, speed=0.6)
        v, w = ctrl(q, qr, vr, wr)
        wR, wL = dd.twist_to_wheels(v, w)
        v, w = dd.wheels_to_twist(wR, wL)
        qd = Unicycle.qdot(q, (v, w))
        lat.append(lateral_velocity(q[2], qd[0], qd[1]))
        q = dd.step_wheels(q, wR, wL, dt)
        errs.append(np.linalg.norm(qr[:2] - q[:2]))
    errs = np.array(errs)
    assert errs[0] > 0.3
    assert errs.max() < 1.0                      # bounded
    assert errs[int(20 / dt):].max() < 0.01      # converged
    assert np.abs(lat).max() < 1e-12             # never slips sideways


def test_base_never_slips_sideways_along_run():
    """Integrate a random wheel-speed profile; the finite-difference body
    lateral velocity vanishes (exact integration)."""
    dd = DifferentialDrive(r=0.1, d=0.4)
    q = np.zeros(3)
    dt = 0.005
    for k in range(2000):
        wR, wL = 5 + 3 * np.sin(0.01 * k), 5 + 3 * np.cos(0.013 * k)
        q1 = dd.step_wheels(q, wR, wL, dt)
        # mean heading over the step for the chord of the arc
        thm = 0.5 * (q[2] + q1[2])
        vl = lateral_velocity(thm, (q1[0] - q[0]) / dt, (q1[1] - q[1]) / dt)
        assert abs(vl) < 1e-9
        q = q1


def _kkt_min_norm(J, xdot, A):
    n = J.shape[1]
    K = np.block([[J.T @ J + 1e-9 * np.eye(n), A.T], [A, np.zeros((A.shape[0], A.shape[0]))]])
    rhs = np.r_[J.T @ xdot, np.zeros(A.shape[0])]
    return np.linalg.solve(K, rhs)[:n]


def test_nonholonomic_rows_pinocchio_planar_joint():
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    j2 = model.addJoint(jid, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])), "arm")
    model.appendBodyToJoint(j2, pin.Inertia.Random(), pin.SE3.Identity())
    fid = model.addFrame(pin.Frame("tool", j2, 0, pin.SE3(np.eye(3), np.array([0.5, 0, 0])), pin.FrameType.OP_FRAME))
    data = model.createData()
    q = pin.neutral(model)
    q[2:4] = [np.cos(0.4), np.sin(0.4)]
    vidx, frame, th = planar_base_layout(model, q)
    assert frame == "local" and vidx == (0, 1, 2) and th == pytest.approx(0.4)
    dt = 0.01
    for k in range(200):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:2]
        A, b = nonholonomic_rows(th, vidx, model.nv, frame=frame)
        assert A.shape == (1, model.nv) and np.all(b == 0)
        v = _kkt_min_norm(J, np.array([0.2, 0.3]), A)
        assert abs(A @ v) < 1e-9
        assert abs(v[1]) < 1e-9  # body lateral velocity
        q = pin.integrate(model, q, v * dt)
        th = float(np.arctan2(q[3], q[2]))


def test_nonholonomic_rows_world_xy_theta_chain():
    model = pin.Model()
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "x")
    jy = model.addJoint(jx, pin.JointModelPY(), pin.SE3.Identity(), "y")
    jt = model.addJoint(jy, pin.JointModelRZ(), pin.SE3.Identity(), "th")
    model.appendBodyToJoint(jt, pin.Inertia.Random(), pin.SE3.Identity())
    vidx, frame, th = planar_base_layout(model, np.array([0.0, 0.0, 1.1]))
    assert frame == "world" and vidx == (0, 1, 2)
    A, b = nonholonomic_rows(np.array([0.0, 0.0, th]), vidx, model.nv, frame)
    assert np.allclose(A, Unicycle.constraint([0, 0, 1.1]))
    # velocities in the row nullspace are exactly the unicycle motions
    G = Unicycle.input_map([0, 0, 1.1])
    assert np.abs(A @ G).max() < 1e-14
