"""Joint impedance, computed torque, operational space control, hybrid motion/force, multi-objective
OSC: closed loops in MuJoCo (1 kHz, plant generated from the same Pinocchio model) and algebra.

Measured numbers are in the assertion messages; the values seen when this file was written are in
comments next to each bound.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.errors import ModelError
from wbc.control_laws.joint_space import (ComputedTorque, JointImpedance, frequency_from_gains,
                                          gains_from_frequency)
from wbc.control_laws.operational_space import (HybridForceMotion, OperationalSpaceController,
                                                compliance_equilibrium, nullspace_transpose,
                                                operational_space_quantities, selection_matrices)
from wbc.formulations.multi_objective import MultiObjectiveOSC
from wbc.plants import MujocoPlant
from wbc.stack import Stack
from wbc.tasks.base import Constraint
from wbc.tasks.frame import FramePositionTask
from wbc.tasks.posture import PostureTask

from _reference import torque_limits

DT = 1e-3
EE = {"ur5": "tool0", "panda": "panda_hand_tcp"}
# OSC circle tracking, measured by forward kinematics of the plant's state (bounds ~5-10x of it)
RMS_CIRCLE = {"ur5": 5e-4, "panda": 2e-3}  # m; seen ur5 0.0486 mm, panda 0.216 mm
MAX_CIRCLE = {"ur5": 5e-4, "panda": 3e-3}  # m; seen ur5 0.0567 mm, panda 0.379 mm
ROT_CIRCLE = {"ur5": 1e-5, "panda": 1e-2}  # rad; seen ur5 0.9 urad, panda 1.43 mrad
HYBRID_FORCE = {"ur5": 0.04, "panda": 0.10}  # max relative normal-force error; seen ur5 0.39 %, panda 4.52 %


@pytest.fixture(scope="module")
def ur5():
    return wbc.load_robot("ur5")


def _ee_start(robot, frame):
    robot.update(robot.q0, np.zeros(robot.nv))
    return robot.frame_placement(frame).copy()


# ---------------------------------------------------------------------- joint space
def test_gain_helpers_roundtrip():
    kp, kd = gains_from_frequency(np.array([10.0, 20.0]), 0.7)
    assert np.allclose(kp, [100.0, 400.0]) and np.allclose(kd, [14.0, 28.0])
    w, z = frequency_from_gains(kp, kd)
    assert np.allclose(w, [10.0, 20.0]) and np.allclose(z, 0.7)


def _sine(robot, t, amp=0.2, f=0.5):
    w = 2 * np.pi * f
    ph = np.arange(robot.nv) * 0.5
    q = robot.q0 + amp * np.sin(w * t + ph)
    v = amp * w * np.cos(w * t + ph)
    a = -amp * w * w * np.sin(w * t + ph)
    return q, v, a


def test_joint_impedance_holds_and_sags_without_gravity_compensation(ur5):
    robot = ur5
    robot.update(robot.q0, np.zeros(robot.nv))
    m = np.diag(robot.M).copy()
    omega = 20.0
    kp, kd = omega**2 * m, 2 * omega * m  # joint stiffness scaled by the joint inertia
    plant = MujocoPlant(robot, dt=DT)
    results = {}
    for gc in (True, False):
        ctl = JointImpedance(robot, kp, kd, gravity_compensation=gc)
        plant.reset(robot.q0 + 0.05)
        for _ in range(2000):
            q, v = plant.state()
            plant.step(ctl.compute(q, v, robot.q0))
        q, v = plant.state()
        results[gc] = q - robot.q0
    err_gc = np.abs(results[True]).max()
    print(f"joint impedance hold error {err_gc:.2e} rad")
    assert err_gc < 1e-9, f"PD + g holds q0 to {err_gc:.2e} rad after 2 s"  # seen 1.44e-10
    # without g: equilibrium Kp e = -g(q) (docs/theory.md §6.1), checked at the reached q
    q_sag = robot.q0 + results[False]
    robot.update(q_sag, np.zeros(robot.nv))
    pred = -np.linalg.solve(np.diag(kp), robot.g)
    sag = results[False]
    rel = np.linalg.norm(sag - pred) / np.linalg.norm(pred)
    print(f"no-g sag {np.linalg.norm(sag):.3e} rad, vs Kp^-1 g rel. error {rel:.2e}")
    assert np.linalg.norm(sag) > 1e-3, f"no-g sag {np.linalg.norm(sag):.3g} rad"
    # the residual is the 2 s transient's (a decaying exponential), not rounding's: seen 9.86e-10
    assert rel < 1e-8, f"sag {sag} vs Kp^-1 g {pred}: rel. error {rel:.2e}"


def test_computed_torque_tracks_joint_trajectory_better_than_impedance(ur5):
    robot = ur5
    robot.update(robot.q0, np.zeros(robot.nv))
    m = np.diag(robot.M).copy()
    kp_ct, kd_ct = gains_from_frequency(20.0, 1.0)
    # unclipped: the plant gets the laws' own torques, checked against the profile's limits here
    ct = ComputedTorque(robot, kp_ct, kd_ct, clip=False)
    imp = JointImpedance(robot, kp_ct * m, kd_ct * m, clip=False)
    limit = torque_limits(robot)
    plant = MujocoPlant(robot, dt=DT)
    errs, ratio = {}, {}
    for name, ctl in (("ct", ct), ("imp", imp)):
        q_ref, v_ref, _ = _sine(robot, 0.0)
        plant.reset(q_ref, v_ref)
        e, ratio[name] = [], 0.0
        for k in range(2500):
            t = k * DT
            q_ref, v_ref, a_ref = _sine(robot, t)
            q, v = plant.state()
            if t >= 0.5:
                e.append(np.abs(q - q_ref).max())
            tau = ctl.compute(q, v, q_ref, v_ref, a_ref)
            ratio[name] = max(ratio[name], float(np.max(np.abs(tau) / limit)))
            plant.step(tau)
        errs[name] = max(e)
        assert ratio[name] <= 1.0 and plant.torque_clips == 0, f"{name}: max |tau|/limit {ratio[name]:.3f}"
    print(f"max |tau|/limit: {ratio}")
    print(f"max joint tracking error: computed torque {errs['ct']:.2e} rad, impedance {errs['imp']:.2e} rad")
    assert errs["ct"] < 5e-4, f"computed torque max tracking error {errs['ct']:.2e} rad"  # seen 9.63e-05 (impedance 1.46e-02)
    assert errs["imp"] > 5 * errs["ct"], f"impedance {errs['imp']:.2e} vs computed torque {errs['ct']:.2e}"


def test_torque_clipping_flag(ur5):
    ctl = JointImpedance(ur5, 1e5, 0.0)
    tau = ctl.compute(ur5.q0, np.zeros(6), ur5.q0 + 0.5)
    assert ctl.saturated and ctl.last_clipped.all()
    assert np.allclose(np.abs(tau), ur5.tau_limit)


# ---------------------------------------------------------------------- OSC algebra
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_operational_space_quantities_match_direct(name):
    robot = wbc.load_robot(name)
    frame = EE[name]
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = robot.q0 + 0.3 * rng.standard_normal(robot.nq)
        q = np.clip(q, robot.q_lower, robot.q_upper)
        v = rng.standard_normal(robot.nv)
        robot.update(q, v)
        Lam, mu, p, J = operational_space_quantities(robot, frame, damping=0.0)
        m, d = robot.model, robot.model.createData()
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        Jd = pin.computeFrameJacobian(m, d, q, robot.frame_id(frame), pin.LOCAL_WORLD_ALIGNED)
        # J-dot v by central differences of J(q) v along v (the classical acceleration)
        h = 1e-6

        def Jv(qq):
            return pin.computeFrameJacobian(m, d, qq, robot.frame_id(frame), pin.LOCAL_WORLD_ALIGNED) @ v
        jdv = (Jv(pin.integrate(m, q, h * v)) - Jv(pin.integrate(m, q, -h * v))) / (2 * h)
        g = pin.computeGeneralizedGravity(m, d, q)
        b = pin.nonLinearEffects(m, d, q, v) - g
        Minv = np.linalg.inv(M)
        Lam_d = np.linalg.inv(Jd @ Minv @ Jd.T)
        mu_d = Lam_d @ Jd @ Minv @ b - Lam_d @ jdv
        p_d = Lam_d @ Jd @ Minv @ g
        eL = np.abs(Lam - Lam_d).max() / np.abs(Lam_d).max()
        emu = np.abs(mu - mu_d).max() / max(1.0, np.abs(mu_d).max())
        ep = np.abs(p - p_d).max() / max(1.0, np.abs(p_d).max())
        assert np.allclose(J, Jd)
        assert eL < 1e-8 and emu < 1e-5 and ep < 1e-8, f"{name}: Lambda {eL:.1e} mu {emu:.1e} p {ep:.1e}"
        ev = np.linalg.eigvalsh(Lam)
        assert np.allclose(Lam, Lam.T) and ev.min() > 0, f"Lambda eigenvalues {ev}"
        # damped: still SPD, bounded by 1 / (2 lambda)
        Ld, *_ = operational_space_quantities(robot, frame, damping=1.0)
        evd = np.linalg.eigvalsh(Ld)
        assert evd.min() > 0 and evd.max() <= 0.5 + 1e-12


def test_nullspace_torque_does_not_disturb_task_acceleration():
    robot = wbc.load_robot("panda")
    frame = EE["panda"]
    rng = np.random.default_rng(7)
    osc = OperationalSpaceController(robot, frame, kp=100.0, posture_kp=50.0, damping=0.0, clip=False)
    worst_ns = worst_acc = 0.0
    for _ in range(5):
        q = np.clip(robot.q0 + 0.3 * rng.standard_normal(robot.nq), robot.q_lower, robot.q_upper)
        v = rng.standard_normal(robot.nv)
        robot.update(q, v)
        Lam, mu, p, J = operational_space_quantities(robot, frame, damping=0.0)
        NT = nullspace_transpose(robot, J, Lam)
        tau0 = rng.standard_normal(robot.nv) * 10
        ns = np.abs(J @ np.linalg.solve(robot.M, NT @ tau0)).max()
        worst_ns = max(worst_ns, ns)
        # full law: J q-ddot + J-dot v = w-dot* (forward dynamics by ABA), posture torque included
        T = robot.frame_placement(frame)
        ref = pin.SE3(T.rotation @ pin.exp3(0.1 * rng.standard_normal(3)), T.translation + 0.05)
        tau = osc.compute(ref, rng.standard_normal(6), rng.standard_normal(6), q=q, v=v)
        assert np.abs(osc.tau_null).max() > 1.0
        qdd = pin.aba(robot.model, robot.model.createData(), q, v, tau)
        acc = J @ qdd + robot.frame_drift(frame)
        worst_acc = max(worst_acc, np.abs(acc - osc.acc_des).max() / max(1, np.abs(osc.acc_des).max()))
    assert worst_ns < 1e-9, f"|J M^-1 N^T tau0| = {worst_ns:.1e}"
    assert worst_acc < 1e-8, f"task acceleration error {worst_acc:.1e}"


# ---------------------------------------------------------------------- OSC closed loop
@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_osc_tracks_circle(name):
    robot = wbc.load_robot(name)
    frame = EE[name]
    T0 = _ee_start(robot, frame)
    plant = MujocoPlant(robot, dt=DT)
    plant.reset(robot.q0)
    osc = OperationalSpaceController(robot, frame, kp=400.0, posture_kp=25.0, clip=False)
    limit = torque_limits(robot)
    pm, pd, fid = robot.model, robot.model.createData(), robot.model.getFrameId(frame)
    R, f = 0.10, 0.5
    w = 2 * np.pi * f
    e1, e2 = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])  # vertical circle (y-z)
    c = T0.translation - R * e1
    settle, period = 0.5, 1.0 / f
    pos_err, rot_err, ratio = [], [], 0.0
    for k in range(int((settle + period) / DT)):
        t = k * DT
        th = w * t
        p = c + R * (np.cos(th) * e1 + np.sin(th) * e2)
        dp = R * w * (-np.sin(th) * e1 + np.cos(th) * e2)
        ddp = -R * w * w * (np.cos(th) * e1 + np.sin(th) * e2)
        q, v = plant.state()
        if t >= settle:  # the plant's pose by Pinocchio's forward kinematics here, not osc.error
            pin.framesForwardKinematics(pm, pd, q)
            pos_err.append(np.linalg.norm(pd.oMf[fid].translation - p))
            rot_err.append(np.linalg.norm(pin.log3(T0.rotation.T @ pd.oMf[fid].rotation)))
        tau = osc.compute(pin.SE3(T0.rotation, p), np.r_[dp, 0, 0, 0], np.r_[ddp, 0, 0, 0], q=q, v=v)
        ratio = max(ratio, float(np.max(np.abs(tau) / limit)))  # the law's torques (unclipped)
        plant.step(tau)
    rms = float(np.sqrt(np.mean(np.square(pos_err))))
    msg = (f"{name}: circle r = 10 cm at 0.5 Hz, RMS position error {rms * 1e3:.4f} mm, max "
           f"{max(pos_err) * 1e3:.4f} mm, max orientation error {max(rot_err) * 1e3:.4f} mrad, "
           f"max |tau|/limit {ratio:.3f}, clipped torques {plant.torque_clips}")
    print(msg)
    assert rms < RMS_CIRCLE[name], msg
    assert max(pos_err) < MAX_CIRCLE[name], msg
    assert max(rot_err) < ROT_CIRCLE[name], msg
    assert ratio <= 1.0 and plant.torque_clips == 0, msg


# ---------------------------------------------------------------------- hybrid motion / force
@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_hybrid_force_motion_on_table(name):
    robot = wbc.load_robot(name)
    frame = EE[name]
    T0 = _ee_start(robot, frame)
    rad = 0.01
    top = T0.translation[2] - rad  # the sphere rests on the table top at q0
    table = {"name": "table", "size": [0.4, 0.4, 0.02], "pos": [*T0.translation[:2], top - 0.02],
             "friction": 0.3, "solimp": (0.0, 0.95, 0.002)}  # compliant layer: no sliding chatter
    plant = MujocoPlant(robot, dt=DT, obstacles=[table], ee_spheres={frame: rad})
    plant.reset(robot.q0)
    ctl = HybridForceMotion(robot, frame, kp=400.0, posture_kp=25.0, sigma_p=(1, 1, 0),
                            force_kp=0.5, force_ki=5.0, force_damping=20.0, clip=False)
    limit = torque_limits(robot)
    ratio = 0.0
    Fn, L, Tm, settle = 10.0, 0.08, 2.0, 0.5
    d = np.array([0.0, 1.0, 0.0])
    fz, y = [], []
    for k in range(int((settle + Tm + 0.5) / DT)):
        t = k * DT
        s = min(max((t - settle) / Tm, 0.0), 1.0)  # quintic 0 -> 1
        sh = 10 * s**3 - 15 * s**4 + 6 * s**5
        dsh = (30 * s**2 - 60 * s**3 + 30 * s**4) / Tm
        ddsh = (60 * s - 180 * s**2 + 120 * s**3) / Tm**2
        q, v = plant.state()
        f_env = plant.frame_contact_force(frame)  # the table's force on the sphere
        tau = ctl.compute(pin.SE3(T0.rotation, T0.translation + L * sh * d), np.r_[L * dsh * d, 0, 0, 0],
                          np.r_[L * ddsh * d, 0, 0, 0], force_ref=[0, 0, -Fn], force_measured=-f_env,
                          dt=DT, q=q, v=v)
        ratio = max(ratio, float(np.max(np.abs(tau) / limit)))  # the law's torques (unclipped)
        plant.step(tau)
        if t >= settle:
            fz.append(f_env[2])
            y.append(robot.frame_position(frame)[1])
    fz = np.asarray(fz)
    slide = y[-1] - y[0]
    q, v = plant.state()
    robot.update(q, v)
    pen = top - (robot.frame_position(frame)[2] - rad)
    rel = np.abs(fz - Fn).max() / Fn
    msg = (f"{name}: normal force mean {fz.mean():.3f} N, min {fz.min():.3f}, max {fz.max():.3f}, max rel. "
           f"error {rel * 100:.2f} %, RMS error {np.sqrt(np.mean((fz - Fn) ** 2)):.3f} N, slide "
           f"{slide * 100:.2f} cm, final penetration {pen * 1e3:.3f} mm, max |tau|/limit {ratio:.3f}, "
           f"clips {plant.torque_clips}")
    print(msg)
    assert rel < HYBRID_FORCE[name], msg
    assert 0.05 <= slide <= 0.10, msg  # seen ur5 7.93 cm, panda 7.38 cm
    assert ratio <= 1.0 and plant.torque_clips == 0, msg


def test_selection_matrices_in_rotated_contact_frame():
    C = pin.exp3(np.array([0.3, -0.2, 0.5]))
    S_M, S_F = selection_matrices(C, (1, 1, 0), (1, 0, 1))
    assert np.allclose(S_M + S_F, np.eye(6))
    assert np.allclose(S_M @ S_M, S_M) and np.allclose(S_M @ S_F, 0)
    n = C.T @ np.array([0.0, 0.0, 1.0])  # contact z axis in world
    assert np.allclose(S_F[:3, :3] @ n, n) and np.allclose(S_M[:3, :3] @ n, 0)


# ---------------------------------------------------------------------- multiple objectives
def _conflicting_stack(robot, mode_posture_weight=None):
    T0 = _ee_start(robot, "tool0")
    a = FramePositionTask("tool0", robot, name="A", target=T0.translation + [0.05, 0, 0], kp=100.0)
    b = FramePositionTask("tool0", robot, name="B", target=T0.translation + [-0.05, 0.04, 0], kp=100.0)
    levels = [[a], [b]]
    if mode_posture_weight is not None:
        levels.append([PostureTask(robot, kp=25.0, weight=mode_posture_weight)])
    return Stack(levels), a, b


def test_multi_objective_priority_vs_equal(ur5):
    robot = ur5
    rng = np.random.default_rng(0)
    q = robot.q0 + 0.05 * rng.standard_normal(6)
    v = 0.1 * rng.standard_normal(6)
    stack, a, b = _conflicting_stack(robot)  # (reads the start pose at q0)
    robot.update(q, v)
    Ja, ba = a.acceleration_rows(robot, DT)
    Jb, bb = b.acceleration_rows(robot, DT)
    pri = MultiObjectiveOSC(robot, stack, "priority", damping=0.0)
    eq = MultiObjectiveOSC(robot, stack, "equal", damping=0.0)
    tau_p = pri.compute()
    tau_e = eq.compute()
    res_p = np.abs(Ja @ pri.last.udot - ba).max()
    split = np.abs(Ja @ eq.last.udot - 0.5 * (ba + bb)).max()
    res_e = np.abs(Ja @ eq.last.udot - ba).max()
    msg = (f"priority: |A residual| {res_p:.1e} (B residual {np.abs(Jb @ pri.last.udot - bb).max():.3g}); "
           f"equal: |J udot - (bA + bB)/2| {split:.1e}, A residual {res_e:.3g}")
    assert res_p < 1e-8 and split < 1e-8 and res_e > 1.0, msg
    # tau = M udot + nle reproduces udot in the simulator
    plant = MujocoPlant(robot, dt=DT)
    for tau, ctl in ((tau_p, pri), (tau_e, eq)):
        plant.reset(q, v)
        plant.data.ctrl[:] = tau
        mujoco.mj_forward(plant.model, plant.data)
        assert np.abs(plant.data.qacc - ctl.last.udot).max() < 1e-8


@pytest.mark.slow
def test_multi_objective_closed_loop(ur5):
    """Priority converges to target A; equal priority to the midpoint of A and B."""
    robot = ur5
    plant = MujocoPlant(robot, dt=DT)
    out = {}
    for mode in ("priority", "equal"):
        stack, a, b = _conflicting_stack(robot, mode_posture_weight=1e-4)
        ctl = MultiObjectiveOSC(robot, stack, mode, damping=1e-6)
        plant.reset(robot.q0)
        for _ in range(1500):
            q, v = plant.state()
            plant.step(ctl.compute(q, v, DT))
        q, v = plant.state()
        robot.update(q, v)
        p = robot.frame_position("tool0").copy()
        out[mode] = (np.linalg.norm(p - a.target), np.linalg.norm(p - 0.5 * (a.target + b.target)))
    msg = f"final distances (to A, to midpoint): {out}"
    print(msg)
    assert out["priority"][0] < 1e-3, msg  # seen 3.1e-07 m (equal: 1.0e-06 m from the midpoint)
    assert out["equal"][1] < 1e-3 and out["equal"][0] > 0.04, msg


def test_compliance_equilibrium():
    Kp = np.diag([1000.0, 2000.0, 500.0])
    K_A = np.diag([5000.0, 0.0, 1000.0])
    x_d = np.array([0.1, 0.2, -0.01])
    x_e = np.array([0.11, 0.0, 0.0])
    x, h = compliance_equilibrium(Kp, K_A, x_d, x_e)
    assert np.allclose(Kp @ (x_d - x), K_A @ (x - x_e))  # force balance
    assert np.allclose(h, K_A @ (x - x_e))
    assert np.allclose(x[1], x_d[1])  # no environment stiffness: the set point is reached


class _Contradiction(Constraint):
    """Joint 0's acceleration >= 1 and <= -1 (rad/s^2): no point meets both."""

    def __init__(self, robot):
        super().__init__("contradiction")
        self.C = np.zeros((2, robot.nv))
        self.C[:, 0] = 1.0

    def velocity_bounds(self, robot, dt):
        return self.C, np.array([1.0, -np.inf]), np.array([np.inf, -1.0])

    def acceleration_bounds(self, robot, dt):
        return self.velocity_bounds(robot, dt)


def test_multi_objective_reports_an_unsolved_hierarchy_as_its_status(ur5):
    """The one failure convention of the formulations: solve() returns the status and the culprit
    (on main it raised ModelError), the convenience compute() raises. With the time budget spent
    before the first QP, the level whose inequalities need one fails ("degraded": the levels are
    soft), x stays at the zero step on joint 0 and the contradiction is violated by 1 on each side
    (hand derivation: max(1 - 0, 0 + 1) = 1)."""
    robot = ur5
    robot.update(robot.q0, np.zeros(robot.nv))
    stack = Stack([[PostureTask(robot, kp=5.0)]])
    stack.levels[0].constraints.append(_Contradiction(robot))
    ctl = MultiObjectiveOSC(robot, stack, "priority", backend="daqp")
    ctl.solver.time_limit = 0.0  # no QP starts
    sol = ctl.solve()
    assert sol.status == "degraded" and sol.info["hierarchy"] == "degraded", (sol.status, sol.message)
    assert "contradiction" in sol.message and "not solved" in sol.message, sol.message
    assert sol.levels[0].status == "failed"
    assert sol.levels[0].violation == pytest.approx(1.0, abs=1e-9)  # measured 1.0 exactly (x_0 = 0)
    with pytest.raises(ModelError, match="contradiction"):
        ctl.compute()
