"""Closed-loop balance in MuJoCo at 1 kHz: InverseDynamics + WholeBodyController on solo12 and go2.

Stack: level 0 = CoM (kp 200) + base orientation (kp 200), level 1 = posture (kp 10) + the contact
force regularisation; 4 point contacts with mu = robot.profile.friction and a 4-face pyramid.
Scenarios: (a) lateral CoM sway +-3 cm at 0.5 Hz, (b) base roll / pitch +-0.2 rad sinusoids, (c) lift
one foot (CoM over the support triangle, contact weight ramped to 0, contact removed, foot raised
5 cm, 3 s on three legs), (d) lateral push (base velocity +0.5 m/s), (e) bad input.
Throughout: no fall, no solver failure, no NaN; the QP's torques *before the controller's clip*
within the torque limits read from the robot's profile file (tests/_reference.py), no tick clipped,
no tick "degraded"; the QP's contact forces inside the Coulomb cone of coefficient mu about the
floor's normal (computed here), and the plant's contact forces inside MuJoCo's cone. The stance
feet's sliding (the ground point of each foot sphere, not its centre, which moves when the sphere
rolls) is reported, and bounded except after the push. Measured numbers are in the assertion
messages, the values seen when the bounds were set in comments next to them.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.controller import WholeBodyController
from wbc.errors import UnknownFrameError
from wbc.formulations.inverse_dynamics import InverseDynamics
from wbc.plants import MujocoPlant
from wbc.stack import Stack
from wbc.tasks import ComTask, FrameOrientationTask, FramePositionTask, PostureTask
from wbc.tasks.contact import PointContact

from _reference import cone_excess, torque_limits

DT = 1e-3
ROBOTS = ["solo12", "go2"]
FLOOR_NORMAL = np.array([0.0, 0.0, 1.0])
HARD_TOL = 1e-5  # the solver's hard-row tolerance (PlanSolver.hard_tol, N m and N): what "solved" promises


class Rig:
    """Robot, plant, tasks, contacts, formulation and controller for a standing quadruped."""

    def __init__(self, name: str, kp_com: float = 200.0, kp_ori: float = 200.0, kp_posture: float = 10.0):
        self.robot = r = wbc.load_robot(name)
        self.plant = MujocoPlant(r, dt=DT)
        self.q0 = r.standing_configuration()
        self.plant.reset(self.q0)
        r.update(self.q0, np.zeros(r.nv))
        self.mu = r.profile.friction
        self.feet = list(r.profile.feet)
        self.contacts = [PointContact(f, r, mu=self.mu, n_faces=4, f_max=2.5 * r.mass * 9.81) for f in self.feet]
        self.com = ComTask(r, kp=kp_com)
        self.com.set_target_from_robot(r)
        self.com0 = self.com.target.copy()
        self.ori = FrameOrientationTask(r.profile.base_frame, r, name="base_orientation", kp=kp_ori)
        self.ori.set_target_from_robot(r)
        self.R0 = self.ori.target.copy()
        self.posture = PostureTask(r, kp=kp_posture)
        self.stack = Stack([[self.com, self.ori], [self.posture]])
        self.id = InverseDynamics(r, self.stack, list(self.contacts), backend="daqp", dt=DT)
        self.ctl = WholeBodyController(r, self.id)
        self.h0 = float(self.q0[2])
        self.t = 0.0
        self.limit = torque_limits(r)  # read from robots/<name>.toml, not from robot.tau_limit
        self.log = dict(status={"solved": 0, "degraded": 0, "failed": 0}, tau_ratio=0.0, tau_excess=-np.inf,
                        clipped=0, cone=0.0, cone_ratio=0.0, qp_cone=-np.inf, nan=False, fell=None, messages=[],
                        slip=0.0)
        self.slip = {f: 0.0 for f in self.feet}  # accumulated sliding of the sphere's ground point
        self.stance = set(self.feet)
        self.radius = self.plant.foot_radius

    def step(self, hook=None):
        """One control tick: read the plant, compute, check, step. Returns (q, v, out)."""
        r, p, lg = self.robot, self.plant, self.log
        q, v = p.state()
        out = self.ctl.compute(self.t, q, v)
        lg["status"][out.status] += 1
        if out.status != "solved" and len(lg["messages"]) < 3:
            lg["messages"].append(f"t={self.t:.3f}: {out.status}: {out.message}")
        if not (np.all(np.isfinite(out.tau)) and np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            lg["nan"] = True
        # the QP's torques before the clip, against the profile's limits (not the clipped out.tau)
        lg["tau_ratio"] = max(lg["tau_ratio"], float(np.max(np.abs(out.tau_qp) / self.limit)))
        lg["tau_excess"] = max(lg["tau_excess"], float(np.max(np.abs(out.tau_qp) - self.limit)))
        lg["clipped"] += out.n_clipped > 0
        for c in self.contacts:  # the QP's forces in the cone about the floor normal
            if c.name in out.forces:
                lg["qp_cone"] = max(lg["qp_cone"], cone_excess(out.forces[c.name], FLOOR_NORMAL, self.mu),
                                    -float(out.forces[c.name] @ FLOOR_NORMAL))
        for f in p.contact_forces().values():
            fn, ft = f[2], math.hypot(f[0], f[1])
            lg["cone"] = max(lg["cone"], ft - self.mu * fn, -fn)
            if fn > 1e-3:
                lg["cone_ratio"] = max(lg["cone_ratio"], ft / fn)
        if out.status != "failed":  # robot.update(q, v) ran in compute
            for f in self.stance:
                # sliding velocity of the ground point of the foot sphere: v_c + omega x (-r e_z)
                # (the sphere centre, the ID's contact point, also moves when the sphere rolls)
                tw = r.frame_velocity(f)
                vs = tw[:3] + np.cross(tw[3:], [0.0, 0.0, -self.radius])
                self.slip[f] += float(np.linalg.norm(vs[:2])) * DT
            lg["slip"] = max(self.slip.values())
        if hook is not None:
            hook(q, v, out)
        p.step(out.tau)
        self.t += DT
        rpy = pin.rpy.matrixToRpy(pin.Quaternion(np.asarray(q[3:7])).toRotationMatrix())
        if lg["fell"] is None and (q[2] < 0.6 * self.h0 or abs(rpy[0]) > 0.8 or abs(rpy[1]) > 0.8):
            lg["fell"] = self.t
        return q, v, out

    def summary(self) -> str:
        lg = self.log
        return (f"{self.robot.name}: status {lg['status']}, QP's max |tau|/limit {lg['tau_ratio']:.3f} (max "
                f"|tau| - limit {lg['tau_excess']:.2e} N m), clipped ticks {lg['clipped']}, max cone excess of the "
                f"QP's forces {lg['qp_cone']:.2e} N, of the plant's {lg['cone']:.2e} N (max |f_t|/f_n "
                f"{lg['cone_ratio']:.3f}, mu {self.mu}), "
                f"max stance-foot sliding {lg['slip'] * 1e3:.2f} mm, fell at {lg['fell']}, NaN {lg['nan']}, failures {lg['messages']}")

    def check_invariants(self, msg: str) -> None:
        lg = self.log
        assert lg["fell"] is None, msg
        assert not lg["nan"], msg
        assert lg["status"]["failed"] == 0 and lg["status"]["degraded"] == 0, msg
        assert lg["clipped"] == 0, msg
        assert lg["tau_excess"] <= HARD_TOL, msg  # the QP's own torques, before any clip
        assert lg["qp_cone"] <= HARD_TOL, msg  # the QP's forces in the Coulomb cone (inscribed pyramid)
        assert lg["cone"] <= 1e-6, msg


def _rms(x) -> float:
    x = np.asarray(x)
    return float(np.sqrt(np.mean(x * x)))


# ------------------------------------------------------------------------------------------- (a)
@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_com_lateral_sway(name):
    rig = Rig(name)
    A, f, T = 0.03, 0.5, 4.0
    w = 2 * math.pi * f
    err = []

    for k in range(int(T / DT)):
        t = k * DT
        c = rig.com0 + [0.0, A * math.sin(w * t), 0.0]
        rig.com.set_target(c, velocity=[0.0, A * w * math.cos(w * t), 0.0],
                           acceleration=[0.0, -A * w * w * math.sin(w * t), 0.0])
        rig.step()
        if t >= 1.0:
            err.append(rig.robot.com - c)  # robot.com is the CoM of the state just read
    e = np.asarray(err)
    rms = _rms(np.linalg.norm(e, axis=1))
    rms_y = _rms(e[:, 1])
    msg = (f"{rig.summary()}; CoM sway +-{A * 100:.0f} cm at {f} Hz: RMS error {rms * 1e3:.3f} mm "
           f"(lateral {rms_y * 1e3:.3f} mm, max {np.abs(e).max() * 1e3:.3f} mm) after 1 s")
    print(msg)
    rig.check_invariants(msg)
    assert rms < 5e-4, msg  # seen solo12 0.062 mm, go2 0.052 mm
    assert rig.log["slip"] < 5e-3, msg  # seen solo12 0.90 mm, go2 1.19 mm


# ------------------------------------------------------------------------------------------- (b)
@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_base_roll_pitch(name, axis):
    rig = Rig(name)
    A, f, T = 0.2, 0.5, 4.0
    w = 2 * math.pi * f
    e_axis = np.array([1.0, 0.0, 0.0]) if axis == "roll" else np.array([0.0, 1.0, 0.0])
    err, err_axis = [], []
    for k in range(int(T / DT)):
        t = k * DT
        ang = A * math.sin(w * t)
        Rd = rig.R0 @ pin.exp3(ang * e_axis)
        ax_w = rig.R0 @ e_axis  # world axis of the rotation: omega = R0 e ang-dot, alpha = R0 e ang-ddot
        rig.ori.set_target(Rd, velocity=ax_w * A * w * math.cos(w * t),
                           acceleration=-ax_w * A * w * w * math.sin(w * t))
        q, _, _ = rig.step()
        if t >= 1.0:
            Rb = rig.robot.frame_placement(rig.robot.profile.base_frame).rotation
            e = pin.log3(Rd @ Rb.T)
            err.append(np.linalg.norm(e))
            err_axis.append(float(e @ ax_w))
    rms, rms_ax = _rms(err), _rms(err_axis)
    msg = (f"{rig.summary()}; base {axis} +-{A} rad at {f} Hz: RMS orientation error {rms:.2e} rad "
           f"(about the {axis} axis {rms_ax:.2e} rad, max {max(err):.2e} rad) after 1 s")
    print(msg)
    rig.check_invariants(msg)
    assert rms < 1e-3, msg  # seen 8.7e-5 to 1.07e-4 rad (solo12 and go2, roll and pitch)
    assert rig.log["slip"] < 3e-3, msg  # seen 0.10-0.44 mm


# ------------------------------------------------------------------------------------------- (c)
def _blend(t, t0, T):
    """Cosine blend s(t) in [0, 1] over [t0, t0 + T] with its first and second derivatives."""
    if t <= t0:
        return 0.0, 0.0, 0.0
    if t >= t0 + T:
        return 1.0, 0.0, 0.0
    x = (t - t0) / T
    return (0.5 - 0.5 * math.cos(math.pi * x), 0.5 * math.pi / T * math.sin(math.pi * x),
            0.5 * (math.pi / T) ** 2 * math.cos(math.pi * x))


@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_lift_one_foot(name):
    rig = Rig(name)
    r = rig.robot
    lifted = 0  # front left
    stance = [f for i, f in enumerate(rig.feet) if i != lifted]
    tri = np.array([r.frame_position(f)[:2] for f in stance])
    centroid = tri.mean(axis=0)
    c_start = rig.com0.copy()
    c_goal = c_start.copy()
    c_goal[:2] = centroid
    t_shift, t_ramp0, t_ramp, t_lift, T_lift, t_hold = 1.0, 1.0, 0.3, 1.3, 0.5, 3.0
    T = t_lift + T_lift + t_hold
    contact = rig.contacts[lifted]
    swing = FramePositionTask(rig.feet[lifted], r, name="swing", kp=400.0)
    p_foot0 = None
    hmin, hmax, foot_z, lifted_contact = np.inf, -np.inf, [], []
    removed = False
    for k in range(int(round(T / DT))):
        t = k * DT
        s, sd, sdd = _blend(t, 0.0, t_shift)
        d = c_goal - c_start
        rig.com.set_target(c_start + s * d, velocity=sd * d, acceleration=sdd * d)
        if t_ramp0 <= t < t_ramp0 + t_ramp:
            contact.weight = max(0.0, 1.0 - (t - t_ramp0) / t_ramp)
        if t >= t_lift and not removed:
            contact.weight = 0.0
            f_lift = rig.plant.contact_forces()[rig.feet[lifted]].copy()  # after the ramp, before removal
            rig.stance.discard(rig.feet[lifted])
            rig.id.remove_contact(contact.name)
            r.update(*rig.plant.state())
            p_foot0 = r.frame_position(rig.feet[lifted]).copy()
            swing.set_target(p_foot0)
            rig.stack.add(swing, level=0)
            removed = True
        if removed:
            s2, sd2, sdd2 = _blend(t, t_lift, T_lift)
            dz = np.array([0.0, 0.0, 0.05])
            swing.set_target(p_foot0 + s2 * dz, velocity=sd2 * dz, acceleration=sdd2 * dz)
        q, _, _ = rig.step()
        hmin, hmax = min(hmin, q[2]), max(hmax, q[2])
        if removed:
            foot_z.append(r.frame_position(rig.feet[lifted])[2] - p_foot0[2])
            lifted_contact.append(rig.plant.foot_in_contact()[rig.feet[lifted]])
    fz = np.asarray(foot_z)
    hold = fz[int(T_lift / DT):]
    com_xy_err = float(np.linalg.norm(r.com[:2] - centroid))
    msg = (f"{rig.summary()}; three-leg balance: base height in [{hmin:.4f}, {hmax:.4f}] m (start "
           f"{rig.h0:.4f}, band {(hmax - hmin) * 100:.2f} cm), lifted foot +{hold.min() * 100:.2f}..."
           f"+{hold.max() * 100:.2f} cm during the {t_hold} s hold, lifted foot touching the floor in "
           f"{int(np.sum(lifted_contact[int(T_lift / DT):]))} ticks, final CoM-centroid distance "
           f"{com_xy_err * 1e3:.2f} mm, plant force on the foot at the end of the weight ramp "
           f"{np.round(f_lift, 3)} N (f_max {2.5 * r.mass * 9.81:.1f} N, robot weight {r.mass * 9.81:.1f} N)")
    print(msg)
    rig.check_invariants(msg)
    assert f_lift[2] < 0.05 * r.mass * 9.81, msg  # the ramp unloaded the foot before the contact went
    assert max(rig.h0 - hmin, hmax - rig.h0) < 0.02, msg  # seen solo12 1.1 mm, go2 2.6 mm
    assert rig.log["slip"] < 3e-3, msg  # seen solo12 0.31 mm, go2 0.42 mm
    assert np.all(np.abs(hold - 0.05) < 0.01), msg
    assert not any(lifted_contact[int(T_lift / DT):]), msg


# ------------------------------------------------------------------------------------------- (d)
@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_lateral_push_recovery(name):
    rig = Rig(name)
    t_push, T_after = 0.5, 2.0
    peak = 0.0
    for k in range(int(round((t_push + T_after) / DT))):
        t = k * DT
        if k == int(round(t_push / DT)):
            rig.plant.apply_base_impulse([0.0, 0.5, 0.0])
        rig.step()
        if t >= t_push:
            peak = max(peak, float(np.linalg.norm(rig.robot.com - rig.com.target)))
    q, v = rig.plant.state()
    rig.robot.update(q, v)
    err = float(np.linalg.norm(rig.robot.com - rig.com.target))
    msg = (f"{rig.summary()}; push +0.5 m/s lateral: peak CoM deviation {peak * 100:.2f} cm, "
           f"{T_after} s after the push {err * 1e3:.2e} mm, base at {np.round(q[:3], 4)}")
    print(msg)
    rig.check_invariants(msg)
    assert peak > 1e-2, msg  # the push did move the robot: seen solo12 2.29 cm, go2 2.45 cm
    assert err < 2e-7, msg  # seen solo12 1.1e-10 m, go2 1.6e-8 m


# ------------------------------------------------------------------------------------------- (e)
def test_unknown_contact_frame():
    r = wbc.load_robot("solo12")
    with pytest.raises(UnknownFrameError, match="NO_SUCH_FOOT"):
        PointContact("NO_SUCH_FOOT", r)
    with pytest.raises(UnknownFrameError):
        FramePositionTask("FL_FOT", r)


@pytest.mark.parametrize("which", ["q", "v"])
def test_nan_state_gives_safe_command(which):
    """A NaN in q: the safe command is the joint damping -kd v_j, clipped to the profile's limits
    (v = 20 rad/s on one joint saturates it: 20 kd > 2.7 N m); a NaN in v: zero torque."""
    rig = Rig("solo12")
    q, v = rig.plant.state()
    q, v = q.copy(), np.zeros(rig.robot.nv)
    v[6:] = np.linspace(-0.5, 0.5, rig.robot.na)
    v[9] = 20.0
    (q if which == "q" else v)[8] = np.nan
    out = rig.ctl.compute(0.0, q, v)
    raw = -rig.ctl.safe_damping * v[6:] if which == "q" else np.zeros(rig.robot.na)
    expect = np.clip(raw, -rig.limit, rig.limit)
    msg = f"status {out.status!r}, message {out.message!r}, tau {out.tau}, expected {expect}"
    assert out.status == "failed", msg
    np.testing.assert_array_equal(out.tau, expect, err_msg=msg)
    np.testing.assert_array_equal(out.tau_qp, raw, err_msg=msg)
    assert out.n_clipped == (1 if which == "q" else 0), msg
    # the controller recovers on the next good state
    q, v = rig.plant.state()
    assert rig.ctl.compute(0.001, q, v).status == "solved"


def test_infeasible_hard_limits_give_safe_command():
    """Torque limits of 1e-6 N m fix tau ~ 0, which with 4 hard point contacts determines u-dot and
    F uniquely (constrained forward dynamics: F ~ m g / 4); a normal-force lower bound of 100 N per
    foot then cannot be met: the hard 'limits' level is infeasible."""
    rig = Rig("solo12")
    r = rig.robot
    r.tau_limit[:] = 1e-6
    for c in rig.contacts:
        c.f_min = 100.0
    q, v = rig.plant.state()
    r.update(q, v)
    res = rig.id.solve()
    out = rig.ctl.compute(0.0, q, v)
    msg = (f"HQP status {res.status!r} ({res.culprit()}); controller status {out.status!r}, "
           f"message {out.message!r}, tau {out.tau}")
    assert res.status in ("infeasible", "failed"), msg
    assert out.status == "failed", msg
    assert np.all(np.isfinite(out.tau)) and np.all(np.abs(out.tau) <= 1e-6), msg
    # keep running the loop for 50 ticks: every tick reports failure with the damping command
    # clip(-kd v_j, +-1e-6 N m) computed here
    for _ in range(50):
        q, v, o = rig.step()
        assert o.status == "failed", o.message
        np.testing.assert_array_equal(o.tau, np.clip(-rig.ctl.safe_damping * v[6:], -1e-6, 1e-6))
