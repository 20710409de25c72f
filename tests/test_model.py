"""Numeric checks of the model layer (wbc.model.RobotModel) against independent references.

Theory: docs/theory.md §4.2 (projected Newton-Euler M and g), docs/theory.md §5.2 (floating-base point velocity, contact
kinematics J u-dot + J-dot u = 0), docs/theory.md §4.2 (Christoffel form of b, g_i = dU/dq_i).

References used here are built from per-body quantities (joint Jacobians, body inertias), from
finite differences of forward kinematics / of M, or from other Pinocchio algorithms on a separate
``Data`` (rnea, computeGeneralizedGravity, computeCentroidalMomentumTimeVariation), never from the
cache that ``RobotModel.update`` fills. Each check prints its measured max error (``pytest -s``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import ConfigError, InputError, ModelError, UnknownFrameError
from wbc.profiles import list_profiles

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL

ALL = ["ur5", "panda", "solo12", "go2", "anymal_c", "talos"]
FIXED = ["ur5", "panda"]
FLOATING = ["solo12", "go2", "anymal_c", "talos"]
CENTROIDAL = ["solo12", "go2", "talos", "ur5"]  # ur5 exercises the fixed-base drift branch

_CACHE: dict[str, wbc.model.robot.RobotModel] = {}


def robot_of(name: str):
    """Module-level cache: each robot is loaded once for this file."""
    if name not in _CACHE:
        _CACHE[name] = wbc.load_robot(name)
    return _CACHE[name]


def rel(a, b) -> float:
    """max |a - b| / max |b| (b is the reference)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def states(robot, seed: int, n: int = 3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = robot.random_configuration(rng)
        v = rng.standard_normal(robot.nv)
        yield q, v


def frames_of(robot) -> list[str]:
    p = robot.profile
    out = list(p.feet) if p is not None and p.feet else []
    if p is not None and p.end_effector:
        out.append(p.end_effector)
    if robot.name == "talos":
        out += ["gripper_left_base_link", "gripper_right_fingertip_3_link"]
    return out


def report(label: str, err: float) -> None:
    print(f"[max err] {label}: {err:.3e}")


def body_terms(model, q):
    """Per moving body i: (m_i, Theta_i about its CoM in the joint frame, R_i, world CoM c_i,
    J_S (3 x nv, world CoM velocity), J_R_local (3 x nv, body angular velocity in the joint frame)).
    Built from LOCAL joint Jacobians shifted to the CoM by the inertia's lever."""
    d = model.createData()
    pin.computeJointJacobians(model, d, q)  # also runs forward kinematics
    out = []
    for j in range(1, model.njoints):
        Y = model.inertias[j]
        if Y.mass == 0.0 and not np.any(Y.inertia):
            continue
        J = pin.getJointJacobian(model, d, j, LOCAL)
        c = Y.lever
        Jv, Jw = J[:3], J[3:]
        JS_local = Jv - pin.skew(c) @ Jw  # v_c = v_o + w x c
        R = d.oMi[j].rotation
        out.append((Y.mass, Y.inertia.copy(), R.copy(), d.oMi[j].act(c), R @ JS_local, Jw.copy()))
    return out


# ---------------------------------------------------------------------------------- M, g, b
@pytest.mark.slow
@pytest.mark.parametrize("name", ALL)
def test_mass_matrix_spd_and_projected_newton_euler(name):
    """M = sum_i (J_Si^T m_i J_Si + J_Ri^T Theta_Si J_Ri) (+ reflected rotor armature), SPD."""
    robot = robot_of(name)
    err = 0.0
    for q, v in states(robot, seed=10):
        robot.update(q, v)
        M = robot.M.copy()
        assert M.shape == (robot.nv, robot.nv)
        assert np.array_equal(M, M.T), f"{name}: M not exactly symmetric"
        lam = np.linalg.eigvalsh(M)
        assert lam.min() > 1e-8 * lam.max(), f"{name}: M not positive definite, eig min {lam.min():.3e}"
        ref = np.diag(robot.model.armature.copy())
        for m, Th, _, _, JS, JR in body_terms(robot.model, q):
            ref += m * JS.T @ JS + JR.T @ Th @ JR
        e = rel(M, ref)
        err = max(err, e)
        assert e < 1e-9, f"{name}: M vs projected Newton-Euler sum rel err {e:.3e}"
    report(f"M vs sum J^T m J + J_R^T Theta J_R [{name}]", err)


@pytest.mark.parametrize("name", ALL)
def test_gravity_is_sum_of_body_weights(name):
    """g = -sum_i J_Si^T m_i g0 (summed over bodies) = pin.computeGeneralizedGravity."""
    robot = robot_of(name)
    g0 = robot.model.gravity.linear
    d = robot.model.createData()
    e1 = e2 = 0.0
    for q, v in states(robot, seed=11):
        robot.update(q, v)
        ref = np.zeros(robot.nv)
        for m, _, _, _, JS, _ in body_terms(robot.model, q):
            ref -= JS.T @ (m * g0)
        g_pin = pin.computeGeneralizedGravity(robot.model, d, q)
        e1, e2 = max(e1, rel(robot.g, ref)), max(e2, rel(robot.g, g_pin))
        assert rel(robot.g, ref) < 1e-9, f"{name}: g vs -sum J_S^T m g0 rel err {rel(robot.g, ref):.3e}"
        assert rel(robot.g, g_pin) < 1e-9, f"{name}: g vs computeGeneralizedGravity {rel(robot.g, g_pin):.3e}"
        assert rel(robot.nle, robot.b + robot.g) < 1e-12
    report(f"g vs -sum J_S^T m g0 [{name}]", e1)
    report(f"g vs computeGeneralizedGravity [{name}]", e2)


@pytest.mark.parametrize("name", FIXED)
def test_b_christoffel_form_fixed_base(name):
    """docs/theory.md §4.2: b_i = sum_jk h_ijk qd_k qd_j, h_ijk = dB_ij/dq_k - 1/2 dB_jk/dq_i (FD of M)."""
    robot = robot_of(name)
    model = robot.model
    d = model.createData()
    n, h = robot.nv, 1e-5

    def M_at(q):
        M = pin.crba(model, d, q).copy()
        return np.triu(M) + np.triu(M, 1).T

    err = 0.0
    for q, v in states(robot, seed=12):
        dM = np.empty((n, n, n))  # dM[k] = dB/dq_k
        for k in range(n):
            e = np.zeros(n)
            e[k] = h
            dM[k] = (M_at(pin.integrate(model, q, e)) - M_at(pin.integrate(model, q, -e))) / (2 * h)
        # h_ijk = dB_ij/dq_k - 1/2 dB_jk/dq_i
        H = np.einsum("kij->ijk", dM) - 0.5 * np.einsum("ijk->ijk", dM)
        b_ref = np.einsum("ijk,k,j->i", H, v, v)
        robot.update(q, v)
        e_ = rel(robot.b, b_ref)
        err = max(err, e_)
        assert e_ < 1e-6, f"{name}: b vs Christoffel form rel err {e_:.3e}"
    report(f"b vs Christoffel FD [{name}]", err)


@pytest.mark.parametrize("name", FLOATING)
def test_b_equals_rnea_without_gravity_floating(name):
    robot = robot_of(name)
    model = robot.model
    d = model.createData()
    err = 0.0
    for q, v in states(robot, seed=13):
        robot.update(q, v)
        ref = pin.rnea(model, d, q, v, np.zeros(robot.nv)) - pin.computeGeneralizedGravity(model, d, q)
        # and with gravity switched off in a model copy (no subtraction involved)
        m0 = model.copy()
        m0.gravity.linear[:] = 0.0
        ref0 = pin.rnea(m0, m0.createData(), q, v, np.zeros(robot.nv))
        e_ = max(rel(robot.b, ref), rel(robot.b, ref0))
        err = max(err, e_)
        assert e_ < 1e-9, f"{name}: b vs rnea(q, v, 0) - g rel err {e_:.3e}"
    report(f"b vs rnea(q,v,0)-g [{name}]", err)


# ---------------------------------------------------------------------------------- frames
def _fk(model, d, q, fid):
    pin.framesForwardKinematics(model, d, q)
    return d.oMf[fid].copy()


@pytest.mark.parametrize("name", ALL)
def test_frame_jacobian_matches_fd_of_forward_kinematics(name):
    """LWA Jacobian columns = d/dh of [position; log3 of rotation] along integrate(q, h e_k)."""
    robot = robot_of(name)
    model = robot.model
    d = model.createData()
    h = 1e-6
    eL = eA = eLoc = 0.0
    for q, v in states(robot, seed=14, n=2):
        robot.update(q, v)
        for fr in frames_of(robot):
            fid = robot.frame_id(fr)
            J = robot.frame_jacobian(fr)
            Jfd = np.empty((6, robot.nv))
            for k in range(robot.nv):
                dq = np.zeros(robot.nv)
                dq[k] = h
                Tp = _fk(model, d, pin.integrate(model, q, dq), fid)
                Tm = _fk(model, d, pin.integrate(model, q, -dq), fid)
                Jfd[:3, k] = (Tp.translation - Tm.translation) / (2 * h)
                Jfd[3:, k] = pin.log3(Tp.rotation @ Tm.rotation.T) / (2 * h)
            eL, eA = max(eL, rel(J[:3], Jfd[:3])), max(eA, rel(J[3:], Jfd[3:]))
            assert rel(J[:3], Jfd[:3]) < 1e-6, f"{name}/{fr}: linear Jacobian vs FD {rel(J[:3], Jfd[:3]):.3e}"
            assert rel(J[3:], Jfd[3:]) < 1e-6, f"{name}/{fr}: angular Jacobian vs FD {rel(J[3:], Jfd[3:]):.3e}"
            # LOCAL = blockdiag(R^T, R^T) LWA
            R = robot.frame_placement(fr).rotation
            JL = robot.frame_jacobian(fr, LOCAL)
            ref = np.vstack([R.T @ J[:3], R.T @ J[3:]])
            eLoc = max(eLoc, rel(JL, ref))
            assert rel(JL, ref) < 1e-12
            # placement equals an independent forward kinematics
            T = _fk(model, d, q, fid)
            assert np.allclose(robot.frame_placement(fr).homogeneous, T.homogeneous, atol=1e-12)
            assert np.allclose(robot.frame_velocity(fr), J @ v, atol=1e-12)
    report(f"frame J linear vs FD [{name}]", eL)
    report(f"frame J angular vs FD [{name}]", eA)
    report(f"frame J LOCAL vs R^T J_LWA [{name}]", eLoc)


@pytest.mark.parametrize("name", ALL)
def test_frame_drift_is_time_derivative_of_J_v(name):
    """frame_drift (LWA) = d/dt [J(q(t)) v] at q(t) = integrate(q, v t), v held constant.

    Holding the generalized velocity v constant is pinocchio's zero-acceleration: for a free flyer
    the base twist is held constant in the BASE frame, which is exactly what integrate(q, v t) does.
    Both the linear part (classical acceleration of the frame origin, docs/theory.md §5 J u-dot + J-dot u)
    and the angular part match. (The LOCAL drift is R^T times the LWA one, not d/dt of J_LOCAL v.)
    """
    robot = robot_of(name)
    model = robot.model
    d = model.createData()
    h = 1e-5

    def Jv(q, v, fid):
        pin.computeJointJacobians(model, d, q)
        pin.updateFramePlacements(model, d)
        return pin.getFrameJacobian(model, d, fid, LWA) @ v

    err = eloc = 0.0
    for q, v in states(robot, seed=15):
        robot.update(q, v)
        for fr in frames_of(robot):
            fid = robot.frame_id(fr)
            fd = (Jv(pin.integrate(model, q, v * h), v, fid) - Jv(pin.integrate(model, q, -v * h), v, fid)) / (2 * h)
            a = robot.frame_drift(fr)
            e_ = rel(a, fd)
            err = max(err, e_)
            assert e_ < 1e-6, f"{name}/{fr}: frame_drift vs d/dt(J v) rel err {e_:.3e}"
            R = robot.frame_placement(fr).rotation
            aL = robot.frame_drift(fr, LOCAL)
            ref = np.concatenate([R.T @ a[:3], R.T @ a[3:]])
            eloc = max(eloc, rel(aL, ref))
            assert rel(aL, ref) < 1e-10
    report(f"frame_drift vs FD d/dt(J v) [{name}]", err)
    report(f"frame_drift LOCAL vs R^T LWA [{name}]", eloc)


def test_frame_drift_is_not_spatial_acceleration():
    """The drift is the classical acceleration; the spatial one differs by w x v (non-trivially)."""
    robot = robot_of("solo12")
    q, v = next(states(robot, seed=16, n=1))
    robot.update(q, v)
    fr = "FL_FOOT"
    a = robot.frame_drift(fr)
    spatial = pin.getFrameAcceleration(robot.model, robot.data, robot.frame_id(fr), LWA).vector
    vel = robot.frame_velocity(fr)
    assert np.allclose(a[:3], spatial[:3] + np.cross(vel[3:], vel[:3]), atol=1e-10)
    assert np.linalg.norm(a[:3] - spatial[:3]) > 1e-3


# ---------------------------------------------------------------------------------- CoM, centroidal
@pytest.mark.parametrize("name", ALL)
def test_com_jacobian_and_centroidal_momentum_from_bodies(name):
    """c = sum m_i c_i / m, J_com v = sum m_i v_i / m, A_g v = sum of body momenta about the CoM."""
    robot = robot_of(name)
    ec = ej = eh = eA = 0.0
    for q, v in states(robot, seed=17):
        robot.update(q, v)
        bodies = body_terms(robot.model, q)
        m = sum(b[0] for b in bodies)
        assert abs(m - robot.mass) < 1e-12 * m, f"{name}: mass {robot.mass} vs sum of moving bodies {m}"
        com = sum(b[0] * b[3] for b in bodies) / m
        vcom = sum(b[0] * (b[4] @ v) for b in bodies) / m
        lin = sum(b[0] * (b[4] @ v) for b in bodies)
        ang = np.zeros(3)
        for mi, Th, R, ci, JS, JR in bodies:
            ang += np.cross(ci - com, mi * (JS @ v)) + R @ (Th @ (JR @ v))
        hg = np.concatenate([lin, ang])
        ec = max(ec, np.max(np.abs(robot.com - com)))
        ej = max(ej, rel(robot.com_jacobian @ v, vcom))
        eh = max(eh, rel(robot.centroidal_momentum, hg))
        eA = max(eA, rel(robot.centroidal_matrix @ v, hg))
        assert np.max(np.abs(robot.com - com)) < 1e-12, f"{name}: com"
        assert rel(robot.com_jacobian @ v, vcom) < 1e-9, f"{name}: J_com v {rel(robot.com_jacobian @ v, vcom):.3e}"
        assert rel(robot.com_velocity, vcom) < 1e-9, f"{name}: com_velocity"
        assert rel(robot.centroidal_matrix @ v, hg) < 1e-9, f"{name}: A_g v {rel(robot.centroidal_matrix @ v, hg):.3e}"
        assert rel(robot.centroidal_momentum, hg) < 1e-9, f"{name}: h_g"
    report(f"com abs [m] [{name}]", ec)
    report(f"J_com v vs sum m v / m [{name}]", ej)
    report(f"A_g v vs body momenta [{name}]", eA)
    report(f"h_g vs body momenta [{name}]", eh)


@pytest.mark.parametrize("name", CENTROIDAL)
def test_com_and_centroidal_drift(name):
    """com_drift = d/dt[J_com(q(t)) v], centroidal_drift = d/dt[A_g(q(t)) v] (v constant) and
    = computeCentroidalMomentumTimeVariation(q, v, 0).dhg."""
    robot = robot_of(name)
    model = robot.model
    d = model.createData()
    h = 1e-5

    def Jcv(q, v):
        return pin.jacobianCenterOfMass(model, d, q) @ v

    def Agv(q, v):
        return pin.computeCentroidalMap(model, d, q) @ v

    ec = eh = ep = 0.0
    for q, v in states(robot, seed=18):
        robot.update(q, v)
        qp, qm = pin.integrate(model, q, v * h), pin.integrate(model, q, -v * h)
        fd_c = (Jcv(qp, v) - Jcv(qm, v)) / (2 * h)
        fd_h = (Agv(qp, v) - Agv(qm, v)) / (2 * h)
        dhg = pin.computeCentroidalMomentumTimeVariation(model, d, q, v, np.zeros(robot.nv))
        dhg = d.dhg.vector.copy()
        cd, hd = robot.com_drift.copy(), robot.centroidal_drift.copy()
        ec, eh, ep = max(ec, rel(cd, fd_c)), max(eh, rel(hd, fd_h)), max(ep, rel(hd, dhg))
        assert rel(cd, fd_c) < 1e-6, f"{name}: com_drift vs FD rel err {rel(cd, fd_c):.3e}"
        assert rel(hd, fd_h) < 1e-6, f"{name}: centroidal_drift vs FD rel err {rel(hd, fd_h):.3e}"
        assert rel(hd, dhg) < 1e-9, f"{name}: centroidal_drift vs pinocchio dhg rel err {rel(hd, dhg):.3e}"
        assert rel(cd, dhg[:3] / robot.mass) < 1e-9
    report(f"com_drift vs FD [{name}]", ec)
    report(f"centroidal_drift vs FD [{name}]", eh)
    report(f"centroidal_drift vs pin dhg [{name}]", ep)


@pytest.mark.parametrize("name", ["ur5", "solo12"])
def test_cache_follows_state_changes(name):
    """After update at a new state, every cached query reflects the new state (no stale cache),
    including frame queries read after the drift computation."""
    robot = wbc.load_robot(name)  # private instance: nothing else reads its cache
    ref = robot_of(name)
    (q1, v1), (q2, v2) = list(states(robot, seed=19, n=2))
    fr = frames_of(robot)[0]
    robot.update(q1, v1)
    _ = (robot.frame_jacobian(fr), robot.frame_drift(fr), robot.frame_velocity(fr), robot.centroidal_drift,
         robot.frame_jacobian(fr, LOCAL), robot.frame_drift(fr, LOCAL))
    robot.update(q2, v2)
    _ = robot.centroidal_drift  # fixed base: runs an extra pinocchio pass on robot.data
    got = dict(
        J=robot.frame_jacobian(fr).copy(), JL=robot.frame_jacobian(fr, LOCAL).copy(),
        a=robot.frame_drift(fr).copy(), aL=robot.frame_drift(fr, LOCAL).copy(),
        vel=robot.frame_velocity(fr).copy(), T=robot.frame_placement(fr).homogeneous.copy(),
        M=robot.M.copy(), b=robot.b.copy(), g=robot.g.copy(), hd=robot.centroidal_drift.copy(),
        cd=robot.com_drift.copy(), Ag=robot.centroidal_matrix.copy(), Jc=robot.com_jacobian.copy(),
    )
    ref.update(q2, v2)
    want = dict(
        J=ref.frame_jacobian(fr), JL=ref.frame_jacobian(fr, LOCAL), a=ref.frame_drift(fr),
        aL=ref.frame_drift(fr, LOCAL), vel=ref.frame_velocity(fr), T=ref.frame_placement(fr).homogeneous,
        M=ref.M, b=ref.b, g=ref.g, hd=ref.centroidal_drift, cd=ref.com_drift, Ag=ref.centroidal_matrix,
        Jc=ref.com_jacobian,
    )
    for k in got:
        assert np.allclose(got[k], want[k], rtol=1e-12, atol=1e-12), f"{name}: stale or wrong {k} after re-update"


# ---------------------------------------------------------------------------------- docs/theory.md §5
def test_floating_base_point_velocity_formula_solo12():
    """I v_Q = I v_B + omega x (C_IB B r_BQ) + C_IB B J_Pqj qdot_j, i.e.
    [I, -[C r]x C, C J_Pqj] u with u = [I v_B (world), B omega, qdot_j] (docs/theory.md §5)."""
    robot = robot_of("solo12")
    model = robot.model
    d = model.createData()
    err = 0.0
    for q, v in states(robot, seed=20):
        robot.update(q, v)
        C = pin.Quaternion(q[3:7]).normalized().toRotationMatrix()
        I_vB = C @ v[:3]  # pinocchio's v[:3] is the base-origin velocity in the BASE frame
        u = np.concatenate([I_vB, v[3:6], v[6:]])
        # B r_BQ(q_j) and B J_Pqj: the same legs with the base placed at the world origin
        q_id = q.copy()
        q_id[:7] = [0, 0, 0, 0, 0, 0, 1]
        for foot in robot.profile.feet:
            fid = robot.frame_id(foot)
            JB = pin.computeFrameJacobian(model, d, q_id, fid, LWA)
            B_r = d.oMf[fid].translation.copy()
            B_JP = JB[:3, 6:]
            Cr = C @ B_r
            JQ = np.hstack([np.eye(3), -pin.skew(Cr) @ C, C @ B_JP])
            vQ = JQ @ u
            # same thing written as the sum in the docstring
            vQ2 = I_vB + np.cross(C @ v[3:6], Cr) + C @ B_JP @ v[6:]
            assert np.allclose(vQ, vQ2, atol=1e-12)
            e_ = rel(robot.frame_velocity(foot)[:3], vQ)
            err = max(err, e_)
            assert e_ < 1e-10, f"solo12/{foot}: frame_velocity vs docs/theory.md §5 formula rel err {e_:.3e}"
            # and the position formula I r_IQ = I r_IB + C B r_BQ
            assert np.allclose(robot.frame_position(foot), q[:3] + Cr, atol=1e-12)
    report("solo12 foot velocity vs [I, -[Cr]x C, C J] u", err)


# ---------------------------------------------------------------------------------- bad input
def test_wrong_sizes_name_the_vector_and_sizes():
    robot = robot_of("solo12")
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    with pytest.raises(InputError) as ei:
        robot.update(q[:-1], v)
    assert "q" in str(ei.value) and "19" in str(ei.value) and "18" in str(ei.value)
    with pytest.raises(InputError) as ei:
        robot.update(q, np.zeros(robot.nv + 1))
    assert "v" in str(ei.value) and "18" in str(ei.value) and "19" in str(ei.value)
    with pytest.raises(InputError):
        robot.update(q.reshape(1, -1), v)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_state_raises(bad):
    robot = robot_of("ur5")
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    qb = q.copy()
    qb[2] = bad
    with pytest.raises(InputError) as ei:
        robot.update(qb, v)
    assert "q" in str(ei.value) and "2" in str(ei.value)
    vb = v.copy()
    vb[4] = bad
    with pytest.raises(InputError) as ei:
        robot.update(q, vb)
    assert "v" in str(ei.value) and "4" in str(ei.value)


def test_non_normalized_quaternion_raises():
    robot = robot_of("go2")
    q = robot.q0.copy()
    q[3:7] = [0.1, 0.2, 0.3, 0.9]  # norm ~0.995
    with pytest.raises(InputError, match="quaternion"):
        robot.update(q, np.zeros(robot.nv))
    q[3:7] = 0.0
    with pytest.raises(InputError, match="quaternion"):
        robot.update(q, np.zeros(robot.nv))


def test_unknown_frame_names_it_and_suggests():
    robot = robot_of("solo12")
    robot.update(robot.q0, np.zeros(robot.nv))
    for call in (robot.frame_placement, robot.frame_jacobian, robot.frame_drift, robot.frame_velocity,
                 robot.frame_id):
        with pytest.raises(UnknownFrameError) as ei:
            call("FL_FOT")
        msg = str(ei.value)
        assert "FL_FOT" in msg and "FL_FOOT" in msg and "did you mean" in msg
    assert isinstance(ei.value, ModelError) and isinstance(ei.value, KeyError)


def test_missing_urdf_path_raises_model_error(tmp_path):
    path = tmp_path / "nowhere" / "robot.urdf"
    with pytest.raises(ModelError, match="not found") as ei:
        wbc.load_robot(str(path))
    assert str(path) in str(ei.value)


_URDF = """<?xml version="1.0"?>
<robot name="twolink">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="arm">
    <inertial><origin xyz="0 0 0.1"/><mass value="0.5"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    {geom}
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_urdf_with_missing_meshes_raises_model_error(tmp_path):
    geom = '<visual><geometry><mesh filename="package://nopkg/meshes/does_not_exist.stl"/></geometry></visual>'
    p = tmp_path / "twolink.urdf"
    p.write_text(_URDF.format(geom=geom))
    with pytest.raises(ModelError, match="meshes") as ei:
        wbc.load_robot(str(p))
    assert "does_not_exist.stl" in str(ei.value)
    # the same URDF with a primitive instead of the mesh loads (the error is about the mesh)
    ok = tmp_path / "ok.urdf"
    ok.write_text(_URDF.format(geom='<visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>'))
    r = wbc.load_robot(str(ok))
    assert (r.nq, r.nv, r.floating_base) == (1, 1, False)
    rf = wbc.load_robot(str(ok), floating_base=True)
    assert (rf.nq, rf.nv, rf.floating_base) == (8, 7, True)


def test_unknown_robot_name_raises():
    with pytest.raises((ModelError, ConfigError)) as ei:
        wbc.load_robot("no_such_robot_xyz")
    assert "no_such_robot_xyz" in str(ei.value)


def test_reading_before_update_raises_model_error():
    robot = wbc.load_robot("ur5")
    reads = [
        lambda: robot.M, lambda: robot.nle, lambda: robot.g, lambda: robot.b, lambda: robot.com,
        lambda: robot.com_jacobian, lambda: robot.com_velocity, lambda: robot.centroidal_matrix,
        lambda: robot.centroidal_momentum, lambda: robot.com_drift, lambda: robot.centroidal_drift,
        lambda: robot.frame_placement("tool0"), lambda: robot.frame_jacobian("tool0"),
        lambda: robot.frame_velocity("tool0"), lambda: robot.frame_drift("tool0"),
    ]
    for read in reads:
        with pytest.raises(ModelError, match="update"):
            read()


def test_forcing_fixed_base_on_solo12():
    r = wbc.load_robot("solo12", floating_base=False)
    assert (r.nq, r.nv, r.na, r.nb, r.floating_base) == (12, 12, 12, 0, False)
    assert r.S.shape == (12, 12) and np.array_equal(r.S, np.eye(12))
    rng = np.random.default_rng(21)
    q = r.random_configuration(rng)
    v = rng.standard_normal(12)
    r.update(q, v)
    # the locked model equals the floating one with the base at the identity and zero base velocity
    f = robot_of("solo12")
    qf = np.concatenate([[0, 0, 0, 0, 0, 0, 1], q])
    vf = np.concatenate([np.zeros(6), v])
    f.update(qf, vf)
    assert rel(r.M, f.M[6:, 6:]) < 1e-12
    assert rel(r.g, f.g[6:]) < 1e-12
    assert rel(r.b, f.b[6:]) < 1e-12
    assert np.allclose(r.frame_position("FL_FOOT"), f.frame_position("FL_FOOT"), atol=1e-12)


def test_profile_list():
    profiles = list_profiles()
    for name in ["solo12", "go2", "anymal_c", "ur5", "panda"]:
        assert name in profiles
    for name in ["solo12", "go2", "anymal_c"]:
        r = robot_of(name)
        assert r.floating_base and (r.nq, r.nv) == (19, 18) and len(r.profile.feet) == 4
        for foot in r.profile.feet:
            r.frame_id(foot)
    for name in FIXED:
        r = robot_of(name)
        assert not r.floating_base and r.frame_id(r.profile.end_effector) >= 0


def test_drift_convention_pinocchio_v_constant_not_world_base_velocity():
    """Which velocity is held constant matters for a floating base: frame_drift is d/dt(J v) with
    pinocchio's v (base twist in the BASE frame) constant. Holding the textbook u (world-frame base
    linear velocity) constant instead adds J_base_lin (-omega x v_lin), measurably different."""
    robot = robot_of("solo12")
    model = robot.model
    d = model.createData()
    h = 1e-5
    q, v = next(states(robot, seed=22, n=1))
    robot.update(q, v)
    fid = robot.frame_id("HR_FOOT")
    C = pin.Quaternion(q[3:7]).normalized().toRotationMatrix()
    u_lin = C @ v[:3]

    def f(t):  # world base velocity u_lin, body omega and joint rates held constant
        qt = pin.integrate(model, q, np.concatenate([np.zeros(3), v[3:] * t]))
        qt[:3] = q[:3] + u_lin * t
        Ct = pin.Quaternion(qt[3:7]).normalized().toRotationMatrix()
        vt = np.concatenate([Ct.T @ u_lin, v[3:]])
        pin.computeJointJacobians(model, d, qt)
        pin.updateFramePlacements(model, d)
        return pin.getFrameJacobian(model, d, fid, LWA) @ vt

    fd_u = (f(h) - f(-h)) / (2 * h)
    a = robot.frame_drift("HR_FOOT")
    J = robot.frame_jacobian("HR_FOOT")
    predicted = a + J[:, :3] @ (-np.cross(v[3:6], v[:3]))
    assert rel(fd_u, predicted) < 1e-6, f"u-constant drift {rel(fd_u, predicted):.3e}"
    assert np.linalg.norm(fd_u - a) > 1e-2 * np.linalg.norm(a)
