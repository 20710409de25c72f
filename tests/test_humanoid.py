"""Talos balance on two 6D (flat) feet with the inverse dynamics QP (issues 4 and 6).

Talos at example-robot-data's half_sitting (``robot.q0``; its soles are at z = 0), two Contact6D
soles (corners at +0.1 / -0.11 m along x, +-0.069 m along y, mu = 0.3), CoM and torso orientation
on level 0, posture on level 1. One QP solve must give a static equilibrium: finite torques inside
the limits, total normal force m g, each foot's centre of pressure inside its sole, every corner
force inside its friction pyramid and the equations of motion met.

MuJoCo: the talos profile's ``[feet] sole = [0.1, 0.11, 0.069, 0.069]`` makes :class:`MujocoPlant`
build a thin box per sole (4 corner contacts, the Contact6D corners); a 3 s closed loop at 1 kHz with
the same stack and a +-3 cm lateral CoM sway must stay up, track the CoM, keep every plant contact
force in the Coulomb cone and the torques inside the limits, with no failed tick.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.controller import WholeBodyController
from wbc.errors import ConfigError, ModelError
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, PostureTask
from wbc.tasks.contact import Contact6D, friction_pyramid

from _reference import cone_excess, torque_limits

FEET = ("left_sole_link", "right_sole_link")
SOLE = dict(lxp=0.1, lxn=0.11, lyp=0.069, lyn=0.069)
MU = 0.3


@pytest.fixture(scope="module")
def talos():
    return wbc.load_robot("talos")


def build(robot, q, *, posture_weight=1.0, com_offset=(0.0, 0.0, 0.0)):
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [Contact6D(f, robot, mu=MU, **SOLE) for f in FEET]
    for c in contacts:
        c.set_anchor_from_robot(robot)
    com = ComTask(robot, kp=20.0)
    com.set_target(robot.com + np.asarray(com_offset))
    torso = FrameOrientationTask("torso_2_link", robot, kp=10.0)
    torso.set_target_from_robot(robot)
    posture = PostureTask(robot, kp=10.0, weight=posture_weight)
    posture.set_target_from_robot(robot)
    stack = Stack([[com, torso], [posture]])
    return InverseDynamics(robot, stack, contacts), contacts, com, torso


def centre_of_pressure(contact, F, robot):
    """CoP (x, y) in the sole frame and the normal force, from the 4 corner forces."""
    T = robot.frame_placement(contact.frame_id)
    w = contact.wrench(F, robot)
    f, tau = T.rotation.T @ w[:3], T.rotation.T @ w[3:]
    return np.array([-tau[1] / f[2], tau[0] / f[2]]), f[2]


def check_contacts(robot, contacts, res, tol=1e-6):
    for c in contacts:
        F = res.forces[c.name]
        cop, fn = centre_of_pressure(c, F, robot)
        assert fn > 0, (c.name, fn)
        assert -SOLE["lxn"] - tol <= cop[0] <= SOLE["lxp"] + tol, (c.name, cop)
        assert -SOLE["lyn"] - tol <= cop[1] <= SOLE["lyp"] + tol, (c.name, cop)
        n = robot.frame_placement(c.frame_id).rotation[:, 2]
        G = friction_pyramid(MU, 4, n)
        for k, f in enumerate(F.reshape(4, 3)):
            assert n @ f >= -tol, (c.name, k, f)
            assert np.all(G @ f <= tol * max(1.0, n @ f)), (c.name, k, f, G @ f)
            # the 4-face pyramid is inscribed in the cone: also inside the Coulomb cone
            ft = f - (n @ f) * n
            assert np.linalg.norm(ft) <= MU * (n @ f) + tol


def dynamics_residual(robot, contacts, res):
    Jf = np.vstack([c.force_jacobian(robot) for c in contacts])
    F = np.concatenate([res.forces[c.name] for c in contacts])
    return robot.M @ res.udot + robot.nle - robot.S.T @ res.tau - Jf.T @ F


def total_vertical_force(contacts, res):
    return sum(res.forces[c.name].reshape(4, 3)[:, 2].sum() for c in contacts)


def total_normal_force(robot, contacts, res):
    return sum(robot.frame_placement(c.frame_id).rotation[:, 2] @ res.forces[c.name].reshape(4, 3).sum(0)
               for c in contacts)


@pytest.mark.slow
def test_q0_is_half_sitting_on_the_floor(talos):
    import example_robot_data as erd

    np.testing.assert_allclose(talos.q0, erd.load("talos").q0)
    # the soles are on z = 0 (to 2 micrometres), so the standing configuration is q0 itself
    np.testing.assert_allclose(talos.standing_configuration(), talos.q0, atol=1e-5)
    talos.update(talos.q0, np.zeros(talos.nv))
    for f in FEET:
        T = talos.frame_placement(f)
        assert abs(T.translation[2]) < 1e-5
        assert T.rotation[2, 2] > 0.9999


def test_standing_balance_one_solve(talos):
    q = talos.q0.copy()
    ctrl, contacts, com, torso = build(talos, q)
    res = ctrl.solve()
    assert res.ok, res.culprit()
    r = talos
    assert res.tau.shape == (r.na,) and np.all(np.isfinite(res.tau))
    assert np.all(np.abs(res.tau) <= r.tau_limit + 1e-6)
    mg = r.mass * np.linalg.norm(r.gravity)
    # world-vertical total force = m g (to 1e-6: the QP's force tie-break, 1e-10 / N^2, lets the CoM
    # accelerate by ~1e-6 m/s^2); the soles are tilted 2 mrad in half_sitting, so the sum of the
    # normal (sole z) components is m g cos(tilt), 1.5e-6 below m g
    assert total_vertical_force(contacts, res) == pytest.approx(mg, rel=1e-6)
    assert total_normal_force(r, contacts, res) == pytest.approx(mg, rel=1e-5)
    check_contacts(r, contacts, res)
    assert np.abs(dynamics_residual(r, contacts, res)).max() < 1e-8
    # a static equilibrium: CoM and torso do not accelerate (to the 1e-6 m/s^2 of the force
    # tie-break, see above), the joints barely do
    assert np.abs(r.com_jacobian @ res.udot).max() < 1e-5
    assert np.abs(torso.compute_jacobian(r) @ res.udot).max() < 1e-5
    assert np.abs(res.udot).max() < 1e-2
    # the load is shared between the feet (the CoM is about midway)
    fl = [centre_of_pressure(c, res.forces[c.name], r)[1] for c in contacts]
    assert 0.4 * mg < fl[0] < 0.6 * mg and 0.4 * mg < fl[1] < 0.6 * mg


def test_low_posture_weight_stands_still(talos):
    """With the quadruped README's posture weight 1e-3 Talos stands still (issue 11): the force
    regularisation pulls each sole's net force toward its share of m g and leaves the CoP free, so
    the static equilibrium is reachable. (Regularising each corner toward zero force, as the first
    version did, made the joints accelerate at ~0.6-0.99 rad/s^2 here: a tuning trap.)"""
    ctrl, contacts, _, _ = build(talos, talos.q0.copy(), posture_weight=1e-3)
    res = ctrl.solve()
    assert res.ok
    check_contacts(talos, contacts, res)
    assert np.abs(dynamics_residual(talos, contacts, res)).max() < 1e-8
    assert np.abs(res.udot).max() < 1e-3


def test_com_acceleration_to_the_left_loads_the_right_foot(talos):
    """A CoM target 4 cm to the left: the CoM must accelerate left, which needs the net CoP to the
    right of the CoM (c-ddot_y ~ g (c_y - p_y) / c_z): the right foot takes the load at this instant."""
    ctrl, contacts, com, _ = build(talos, talos.q0.copy(), com_offset=(0.0, 0.04, 0.0))
    res = ctrl.solve()
    assert res.ok, res.culprit()
    r = talos
    check_contacts(r, contacts, res)
    assert np.abs(dynamics_residual(r, contacts, res)).max() < 1e-8
    # the CoM accelerates as asked (kp e = 0.8 m/s^2 to the left). Here the HQP takes its QP path (a
    # corner force reaches 0): its Tikhonov term qp_reg = 1e-8 is not negligible against the CoM
    # rows' curvature in force space (~1/m^2), so the level-0 residual is ~3e-4 m/s^2, not ~1e-14
    # as on the closed-form path. Hence the 1e-3 tolerance.
    np.testing.assert_allclose(r.com_jacobian @ res.udot, [0.0, 20.0 * 0.04, 0.0], atol=1e-3)
    fn = [centre_of_pressure(c, res.forces[c.name], r)[1] for c in contacts]
    # the right foot carries more of the load (the regularisation pulls each sole's net force to
    # its share of m g, so part of the net CoP shift is made inside the soles, not by the split)
    assert fn[1] > 1.2 * fn[0]
    # net CoP (world y) against the linear inverted pendulum estimate
    p_y = sum(fn[k] * (r.frame_position(c.frame_id)[1] + centre_of_pressure(c, res.forces[c.name], r)[0][1])
              for k, c in enumerate(contacts)) / sum(fn)
    lip = r.com[1] - 0.8 * r.com[2] / 9.81
    print(f"net CoP y {p_y:.4f} m, LIP estimate {lip:.4f} m")
    assert abs(p_y - lip) < 0.02
    mg = r.mass * np.linalg.norm(r.gravity)
    assert total_vertical_force(contacts, res) == pytest.approx(mg * (1 + (r.com_jacobian @ res.udot)[2] / 9.81),
                                                                rel=1e-8)


def test_com_acceleration_beyond_the_soles_is_limited_by_the_cop(talos):
    """Ask for a forward CoM acceleration (20 m/s^2) that needs the CoP behind the heels
    (c-ddot_x = g (c_x - p_x) / c_z): the hard contact constraints win, the CoP sits on the heel
    edge of both soles and the CoM accelerates less."""
    ctrl, contacts, com, _ = build(talos, talos.q0.copy(), com_offset=(1.0, 0.0, 0.0))  # 20 m/s^2 asked
    res = ctrl.solve()
    assert res.ok, res.culprit()
    r = talos
    check_contacts(r, contacts, res, tol=1e-5)
    assert np.abs(dynamics_residual(r, contacts, res)).max() < 1e-7
    ax = (r.com_jacobian @ res.udot)[0]
    assert 0.0 < ax < 20.0
    cops = [centre_of_pressure(c, res.forces[c.name], r)[0][0] for c in contacts]
    for x in cops:
        assert x == pytest.approx(-SOLE["lxn"], abs=1e-4)  # on the heel edge


# ------------------------------------------------------------------------------------ MuJoCo plant
def test_profile_sole_key(tmp_path):
    from wbc.profiles import load_profile

    assert load_profile("talos").sole == (SOLE["lxp"], SOLE["lxn"], SOLE["lyp"], SOLE["lyn"])
    assert load_profile("solo12").sole is None  # old profiles: sphere feet, no sole
    base = 'name = "x"\n[source]\nexample_robot_data = "talos"\n[feet]\nframes = ["left_sole_link"]\n'
    for bad in ("[0.1, 0.1, 0.1]", "[0.1, -0.1, 0.1, 0.1]", '["a", 0.1, 0.1, 0.1]', "0.1"):
        f = tmp_path / "x.toml"
        f.write_text(base + f"sole = {bad}\n")
        with pytest.raises(ConfigError, match="sole"):
            load_profile(f)


def test_plant_sole_boxes_on_the_floor(talos):
    from wbc.plants import MujocoPlant

    plant = MujocoPlant(talos)
    assert plant.sole == (SOLE["lxp"], SOLE["lxn"], SOLE["lyp"], SOLE["lyn"])
    # the model agrees with Pinocchio (armature 0.1 on the joints that have it, in both)
    np.testing.assert_array_equal(plant.model.dof_armature, talos.model.armature)
    q, v = plant.state()
    talos.update(q, v)
    T = plant.velocity_transform(q)
    assert np.abs(plant.mass_matrix() - T.T @ talos.M @ T).max() < 1e-10
    # standing height from the soles: half_sitting's soles roll 1.7 mrad, so one long edge of each
    # sole is 0.12 mm below the frame origin; the plant lifts the base by that, RobotModel's
    # (radius-based) standing configuration does not
    q_st = plant.standing_configuration()
    assert 0.0 < q_st[2] - talos.q0[2] < 2e-4
    np.testing.assert_allclose(q, q_st, atol=1e-12)
    low = plant.foot_lowest_z(q)
    assert all(abs(z) < 1e-12 for z in low.values()), low
    # each box's bottom vertices are the Contact6D corners
    for f in FEET:
        g = plant.model.geom(f"foot_{f}").id
        assert plant.model.geom_type[g] == 6  # mjGEOM_BOX
        P = talos.frame_placement(f)
        c6 = Contact6D(f, talos, **SOLE)
        np.testing.assert_allclose(plant.sole_corners(), c6.corners)
        R, p = plant.data.geom_xmat[g].reshape(3, 3), plant.data.geom_xpos[g]
        h = plant.model.geom_size[g]
        box = np.array([p + R @ (h * [sx, sy, -1]) for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))])
        np.testing.assert_allclose(box, (P.rotation @ c6.corners.T).T + P.translation, atol=1e-12)
    # the corner contacts are found at reset (the lower long edge of each sole touches)
    pts = plant.contact_points()
    assert {f for f, _, _ in pts} == set(FEET) and len(pts) >= 4
    # sphere feet are still available; radius 0 without a sole is a clear error
    assert MujocoPlant(talos, sole=False, foot_radius=0.02).sole is None
    with pytest.raises(ModelError, match="radius"):
        MujocoPlant(talos, sole=False)


def test_plant_foot_wrenches_sum_the_corner_forces_about_the_pinocchio_foot_origin(talos):
    """Each foot's wrench is [sum f_i; sum (p_i - o) x f_i] over its contact points, o the foot frame's
    origin: checked against Pinocchio's frame position and np.cross in the test, after 20 ms of
    standing with zero torque (7 of the 8 corners in contact)."""
    from wbc.plants import MujocoPlant

    plant = MujocoPlant(talos)
    for _ in range(20):
        plant.step(np.zeros(talos.na))
    talos.update(*plant.state())
    W = plant.foot_wrenches()
    ref = {f: np.zeros(6) for f in FEET}
    pts = plant.contact_points()
    for foot, p, f in pts:
        ref[foot][:3] += f
        ref[foot][3:] += np.cross(p - talos.frame_position(foot), f)
    assert len(pts) >= 6 and set(W) == set(FEET)
    for foot in FEET:
        assert W[foot][2] > 100.0  # each sole loaded (136 N measured at 20 ms)
        np.testing.assert_allclose(W[foot][:3], ref[foot][:3], rtol=0, atol=1e-9)  # measured 0 N
        # measured 5.5e-4 / 7.0e-4 N m against torques of 3.3 N m: MuJoCo's geom pose lags the stepped
        # state by one step (~5e-6 m of sole motion x the 136 N on it)
        np.testing.assert_allclose(W[foot][3:], ref[foot][3:], rtol=0, atol=5e-3)


@pytest.mark.slow
def test_plant_foot_radius_override_resets_on_the_floor():
    """Regression: MujocoPlant(..., foot_radius=x) used to reset at robot.standing_configuration(),
    computed with the profile's radius, so the feet started (x - r_profile) deep in the floor."""
    from wbc.plants import MujocoPlant

    robot = wbc.load_robot("solo12")
    r0 = robot.profile.foot_radius
    np.testing.assert_array_equal(MujocoPlant(robot).state()[0], robot.standing_configuration())
    for rad in (r0 + 0.01, 0.5 * r0):
        plant = MujocoPlant(robot, foot_radius=rad)
        q, _ = plant.state()
        assert q[2] == pytest.approx(robot.standing_configuration()[2] + rad - r0, abs=1e-12)
        for f in plant.feet:
            g = plant.model.geom(f"foot_{f}").id
            assert plant.model.geom_size[g][0] == rad
        assert min(plant.data.geom_xpos[plant.model.geom(f"foot_{f}").id][2] - rad for f in plant.feet) \
            == pytest.approx(0.0, abs=1e-12)


def _smooth_sway(t, A, w, t_ramp):
    """y = A e(t) sin(w t) with a smoothstep envelope e over [0, t_ramp]; (y, y', y'')."""
    s = min(t / t_ramp, 1.0)
    e, de, dde = 3 * s * s - 2 * s ** 3, 6 * s * (1 - s) / t_ramp, (6 - 12 * s) / t_ramp ** 2
    if s >= 1.0:
        de = dde = 0.0
    sn, cs = np.sin(w * t), np.cos(w * t)
    return A * e * sn, A * (de * sn + e * w * cs), A * (dde * sn + 2 * de * w * cs - e * w * w * sn)


@pytest.mark.slow
def test_talos_balance_closed_loop_mujoco(talos):
    """3 s at 1 kHz on the sole boxes: stand, and sway the CoM +-3 cm laterally at 0.5 Hz (amplitude
    ramped in over 1 s with a smoothstep, feed-forward velocity and acceleration). Same stack as the
    one-solve tests (CoM kp 20 + torso orientation on level 0, posture weight 1 + force
    regularisation on level 1, two Contact6D).

    At 0.5 Hz the LIP ZMP swings +-A (1 + c_z w^2 / g) = +-5.7 cm between the feet (+-8.5 cm), so the
    lighter foot keeps ~250 N. A faster ramp (0.5 s) adds 2 A e' w cos(w t) ~ 0.56 m/s^2 of lateral
    acceleration: the lighter foot then unloads to ~8 N, its CoP reaches the inner edge, the outer
    corners lift (6 contacts) and the vertical force dips to 0.90 m g: the 6D-contact model no longer
    holds. Measured (1 kHz, this machine): ~8 s; CoM error RMS 0.026 mm (max 0.066 mm); |tau|/limit
    0.28; sum f_z = m g to 2e-4 after 0.1 s; min foot force 250 N; CoP >= 26 mm inside the soles;
    sole sliding 0.07 mm.

    Plant contact forces: every corner contact is checked against MuJoCo's elliptic cone (met to
    1e-14 N). The soles start at zero penetration with half_sitting's 1.7 mrad roll (2 corners per
    foot touching): for the first ~8 ms the corner forces sit on the cone (|f_t| / f_n = mu, a few
    hundredths of a mm of sliding) while the 4 corners settle. Later a lightly loaded corner can
    reach |f_t| / f_n ~ 0.27 (MuJoCo's soft contact spreads the tangential force about evenly over
    the corners, ~3 N each, while the normal force follows the CoP: 12 N on the unloaded edge); the
    net force of each sole stays at |f_t| / f_n <= 0.07."""
    from wbc.plants import MujocoPlant

    DT, T, A, F_SWAY, T_RAMP = 1e-3, 3.0, 0.03, 0.5, 1.0
    plant = MujocoPlant(talos, dt=DT)
    q, v = plant.state()
    ctrl, contacts, com, _ = build(talos, q)
    wbcc = WholeBodyController(talos, ctrl)
    c0 = com.target.copy()
    anchors = {c.frame: c.anchor.translation.copy() for c in contacts}
    h0 = q[2]
    w = 2 * np.pi * F_SWAY
    status = {"solved": 0, "degraded": 0, "failed": 0}
    err, fz, cop_margin, fn_foot_min = [], [], np.inf, np.inf
    tau_ratio = cone = cone_ratio = foot_ratio = 0.0
    limit = torque_limits(talos)  # the URDF's effort limits, read from the Pinocchio model
    clipped, qp_cone = 0, -np.inf
    pm, pd = talos.model, talos.model.createData()  # the soles' normals by forward kinematics here
    sole_ids = {c.name: pm.getFrameId(c.frame) for c in contacts}
    fell = None
    lxp, lxn, lyp, lyn = plant.sole
    for k in range(int(round(T / DT))):
        t = k * DT
        y, dy, ddy = _smooth_sway(t, A, w, T_RAMP)
        target = c0 + [0.0, y, 0.0]
        com.set_target(target, velocity=[0.0, dy, 0.0], acceleration=[0.0, ddy, 0.0])
        q, v = plant.state()
        out = wbcc.compute(t, q, v)  # runs talos.update(q, v)
        status[out.status] += 1
        assert np.all(np.isfinite(out.tau))
        tau_ratio = max(tau_ratio, float(np.max(np.abs(out.tau_qp) / limit)))  # before the clip
        clipped += out.n_clipped > 0
        pin.framesForwardKinematics(pm, pd, q)
        for name, fid in sole_ids.items():  # each corner force of the QP in the cone about the sole normal
            n = pd.oMf[fid].rotation[:, 2]
            for f in out.forces[name].reshape(4, 3):
                qp_cone = max(qp_cone, cone_excess(f, n, MU), -float(f @ n))
        err.append(talos.com - target)
        for _, _, f in plant.contact_points():  # every corner contact in MuJoCo's (elliptic) cone
            ft = np.hypot(f[0], f[1])
            cone = max(cone, ft - MU * f[2], -f[2])
            if f[2] > 1e-3:
                cone_ratio = max(cone_ratio, ft / f[2])
        W = plant.foot_wrenches()
        fz.append(sum(x[2] for x in W.values()))
        if t >= 0.05:  # after the first touch-down transient (the soles start at zero penetration)
            for ft_name, wr in W.items():
                R = talos.frame_placement(ft_name).rotation
                fl, tl = R.T @ wr[:3], R.T @ wr[3:]
                fn_foot_min = min(fn_foot_min, fl[2])
                foot_ratio = max(foot_ratio, float(np.hypot(fl[0], fl[1]) / fl[2]))
                cx, cy = -tl[1] / fl[2], tl[0] / fl[2]
                cop_margin = min(cop_margin, lxp - cx, cx + lxn, lyp - cy, cy + lyn)
        plant.step(out.tau)
        if fell is None and (q[2] < h0 - 0.1 or talos.frame_placement("torso_2_link").rotation[2, 2] < 0.95):
            fell = t
    q, v = plant.state()
    talos.update(q, v)
    e = np.linalg.norm(np.asarray(err), axis=1)
    rms, rms_late, emax = (float(np.sqrt(np.mean(x ** 2))) for x in (e, e[1000:], e))
    emax = float(e.max())
    slide = max(float(np.linalg.norm((talos.frame_position(f) - anchors[f])[:2])) for f in FEET)
    mg = talos.mass * np.linalg.norm(talos.gravity)
    fz = np.asarray(fz)
    msg = (f"status {status}, fell at {fell}, QP's max |tau|/limit {tau_ratio:.3f}, clipped ticks {clipped}, "
           f"plant clips {plant.torque_clips}, QP's cone excess {qp_cone:.2e} N, "
           f"cone excess {cone:.2e} N (max |f_t|/f_n of a corner {cone_ratio:.3f}, of a foot after 50 ms "
           f"{foot_ratio:.3f}, mu {MU}), CoM error RMS "
           f"{rms * 1e3:.3f} mm (after 1 s {rms_late * 1e3:.3f} mm, max {emax * 1e3:.3f} mm), "
           f"sum f_z / m g in [{fz[100:].min() / mg:.4f}, {fz[100:].max() / mg:.4f}] after 0.1 s, "
           f"min foot normal force {fn_foot_min:.1f} N, min CoP margin {cop_margin * 1e3:.2f} mm, "
           f"sole sliding {slide * 1e3:.3f} mm")
    print(msg)
    assert fell is None, msg
    assert status["failed"] == 0 and status["degraded"] == 0, msg
    assert tau_ratio <= 1.0 and clipped == 0, msg  # seen 0.28 of the limits
    assert qp_cone <= 1e-5, msg  # the solver's hard-row tolerance (N)
    assert cone <= 1e-6, msg
    assert foot_ratio < 0.5 * MU, msg  # the soles' net forces keep well inside the cone
    assert rms < 3e-4 and emax < 6e-4, msg  # seen RMS 0.030 mm, max 0.067 mm
    assert fn_foot_min > 0.1 * mg, msg  # both feet stay loaded (no lift-off of a whole foot)
    assert cop_margin > -1e-3, msg  # CoPs inside the soles (1 mm: penetration-midpoint contacts)
    assert np.all(np.abs(fz[100:] / mg - 1) < 2e-3), msg  # seen [0.9998, 1.0001]
    assert slide < 1e-3, msg  # seen 0.078 mm
