"""The contacts' and joint limits' declarations (wbc/tasks/contact.py ContactDeclaration,
wbc/tasks/limits.py LimitDeclaration) against Pinocchio and hand derivations, and the compiled
plan's rows against what the declarations name.

* a point contact (solo12 feet) and a sole (Talos) declare their motion rows (3 translational, 6),
  force block (3, 12), friction rows and whether the frame placement is read; their motion rows and
  force Jacobians equal Pinocchio's, called here on a Data of the test's own (getFrameJacobian
  LOCAL_WORLD_ALIGNED, getFrameClassicalAcceleration; a sole corner's Jacobian is that of an
  operational frame added at the corner to a copy of the model);
* a sole's 4 corner forces sum to the frame wrench about the frame origin, by hand (sum f_i,
  sum (p_i - p) x f_i with the corners' world positions from Pinocchio), and J_f^T F = J^T wrench;
* the friction rows of a sole: each face, by hand, vanishes on the force along its own edge and is
  negative on the normal force;
* the compiled plan's contact rows (kernel and Python fill) are the rows the declaration names:
  the motion group has ``motion_dim`` rows equal to Pinocchio's, the friction group
  ``friction_rows`` rows equal to the pyramids built here, the force Jacobian the corners';
* a joint-limit constraint declares its kind and arrays (the model's limits), the plan fills it
  natively from that kind, and a subclass that overrides the bounds declares nothing.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.plan import LevelSpec, compile_plan, fill
from wbc.kernel import JOINT_LIMITS, JOINT_VELOCITY_LIMITS
from wbc.tasks import ComTask, JointLimits, JointVelocityLimits
from wbc.tasks.contact import POINT_FORCE, SOLE_CORNERS, Contact6D, PointContact
from wbc.tasks.limits import POSITION_LIMITS, VELOCITY_LIMITS

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
SOLES = ("left_sole_link", "right_sole_link")


@pytest.fixture(scope="module")
def robots():
    """Private copies (the tests move their state)."""
    return {name: wbc.load_robot(name) for name in ("solo12", "talos")}


def _state(robot, seed):
    """A standing state perturbed by ``seed`` (base tilted, joints moved, a random velocity)."""
    rng = np.random.default_rng(seed)
    q = robot.standing_configuration()
    q[7:] += 0.2 * rng.standard_normal(robot.na)
    q[3:7] = pin.Quaternion(pin.exp3(0.2 * rng.standard_normal(3))).coeffs()
    v = 0.5 * rng.standard_normal(robot.nv)
    robot.update(q, v)
    return q, v


def _pin_frame(model, q, v, fid):
    """(oMf, J LWA (6 x nv), classical acceleration at u-dot = 0 (6,)) of frame ``fid``."""
    d = model.createData()
    pin.forwardKinematics(model, d, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, d, q)
    pin.updateFramePlacements(model, d)
    return (d.oMf[fid].copy(), pin.getFrameJacobian(model, d, fid, LWA).copy(),
            pin.getFrameClassicalAcceleration(model, d, fid, LWA).vector.copy())


def _corner_jacobians(model, q, fid, corners):
    """The 4 corners' (world position, point Jacobian 3 x nv): operational frames added at the corners
    (sole placement * (I, c)) to a copy of the model."""
    m = pin.Model(model)
    f = m.frames[fid]
    ids = [m.addFrame(pin.Frame(f"corner{i}", f.parentJoint, fid, f.placement * pin.SE3(np.eye(3), c),
                                pin.FrameType.OP_FRAME)) for i, c in enumerate(corners)]
    d = m.createData()
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    return [(d.oMf[i].translation.copy(), pin.getFrameJacobian(m, d, i, LWA)[:3].copy()) for i in ids]


def test_point_contact_declares_its_rows(robots):
    """A foot: 3 translational motion rows (the frame origin's), one 3D force at it, n_faces + 1
    friction rows; the placement is read only with an anchor gain. Rows against Pinocchio
    (measured 0 on J and on b)."""
    robot = robots["solo12"]
    foot = robot.profile.feet[0]
    for kp, kd in ((0.0, 0.0), (30.0, 4.0)):
        c = PointContact(foot, robot, kp=kp, kd=kd, n_faces=6)
        d = c.declaration
        assert (d.motion.part, d.motion.frame_id, d.motion_dim, list(d.motion.cols)) == \
            ("position", robot.frame_id(foot), 3, [0, 1, 2])
        assert (d.force, d.nf, d.n_points, d.friction_rows) == (POINT_FORCE, 3, 1, 7)
        assert d.anchor_gain == kp and d.needs_placement == (kp > 0)
        q, v = _state(robot, 1)
        c.set_anchor_from_robot(robot)
        c.anchor += [0.01, -0.02, 0.005]  # (an anchor error of the Baumgarte term)
        q, v = _state(robot, 2)
        M, J, a = _pin_frame(robot.model, q, v, c.frame_id)
        Jc, b = c.motion_rows(robot)
        assert np.abs(Jc - J[:3]).max() < 1e-15  # measured 0
        expect = -(a[:3] + kd * (J[:3] @ v) + kp * (M.translation - c.anchor))
        assert np.abs(b - expect).max() < 2e-15 * max(1.0, np.abs(expect).max())  # measured 0
        assert np.abs(c.force_jacobian(robot) - J[:3]).max() < 1e-15  # measured 0
        C, lo, hi = c.force_inequalities()
        assert C.shape == (d.friction_rows, d.nf) == (lo.size, 3) == (hi.size, 3)
    c.kp = 0.0  # a plan constant: the declaration follows it
    assert c.declaration.anchor_gain == 0.0 and not c.declaration.needs_placement


def test_sole_declares_its_rows_and_corner_forces(robots):
    """A sole: its whole frame held still (6 rows), forces at its 4 corners (12), 4 (n_faces + 1)
    friction rows, its placement read. J_f against the corners' Pinocchio Jacobians (measured
    1.1e-16); the corner forces' wrench summed by hand about the frame origin (measured 3.6e-15 N m,
    forces of ~50 N)."""
    robot = robots["talos"]
    c = Contact6D(SOLES[0], robot, kd=3.0, lxp=0.11, lxn=0.09, lyp=0.07, lyn=0.06)
    d = c.declaration
    assert (d.motion.part, d.motion_dim, list(d.motion.cols)) == ("pose", 6, [0, 1, 2, 3, 4, 5])
    assert (d.force, d.nf, d.n_points, d.friction_rows, d.anchor_gain, d.needs_placement) == \
        (SOLE_CORNERS, 12, 4, 20, 0.0, True)
    q, v = _state(robot, 3)
    M, J, a = _pin_frame(robot.model, q, v, c.frame_id)
    Jc, b = c.motion_rows(robot)
    assert np.abs(Jc - J).max() < 1e-15  # measured 0
    assert np.abs(b + a + 3.0 * (J @ v)).max() < 2e-15 * max(1.0, np.abs(b).max())  # measured 1.8e-16
    corners = _corner_jacobians(robot.model, q, c.frame_id, c.corners)
    Jf = c.force_jacobian(robot)
    assert np.abs(Jf - np.vstack([Jp for _, Jp in corners])).max() < 1e-15  # measured 1.1e-16
    F = np.random.default_rng(4).standard_normal(12) * 50.0
    f = F.reshape(4, 3)
    hand = np.concatenate([f.sum(axis=0), sum(np.cross(p - M.translation, fi) for (p, _), fi in zip(corners, f))])
    w = c.wrench(F, robot)
    assert np.abs(w - hand).max() < 4e-14  # measured 3.6e-15
    assert np.abs(Jf.T @ F - J.T @ hand).max() < 1e-13  # the same generalized force (measured 1.4e-14)


def test_sole_friction_rows_by_hand(robots):
    """Each corner's face k, (cos a_k t1 + sin a_k t2) . f - mu cos(pi/n) n . f with (t1, t2, n) the
    sole's axes, is 0 on the force along its own edge direction and -mu cos(pi/n) on the unit normal
    force; the normal row reads n . f (measured 1.1e-16, 5.6e-17, 0)."""
    robot = robots["talos"]
    c = Contact6D(SOLES[1], robot, mu=0.4, n_faces=5)
    R = pin.exp3(np.array([0.1, -0.2, 0.3]))
    C, lo, hi = c.force_inequalities(R)
    t1, t2, n = R[:, 0], R[:, 1], R[:, 2]
    m1 = 6
    mu_in = 0.4 * np.cos(np.pi / 5)
    for j in range(4):
        for k in range(5):
            ak = 2 * np.pi * k / 5
            row = C[j * m1 + k, 3 * j:3 * j + 3]
            on_face = n + mu_in * (np.cos(ak) * t1 + np.sin(ak) * t2)  # the face's own edge ray
            assert abs(row @ on_face) < 1e-15
            assert abs(row @ n + mu_in) < 1e-15
            assert np.abs(np.delete(C[j * m1 + k], range(3 * j, 3 * j + 3))).max() == 0.0
        assert np.abs(C[j * m1 + 5, 3 * j:3 * j + 3] - n).max() < 1e-16
        assert hi[j * m1 + 5] == c.f_max / 4


def _contact_plan(robot, contacts, monkeypatch, kernel):
    monkeypatch.setenv("WBC_KERNEL", kernel)
    com = ComTask(robot, kp=20.0)
    com.set_target_from_robot(robot)
    levels = [LevelSpec("hard", hard=True, physics=["dynamics", "contact_motion", "friction"]),
              LevelSpec("soft", tasks=[com], physics=["force_reg"])]
    return compile_plan(robot, levels, contacts, level_kind="acceleration", dt=1e-2)


@pytest.mark.parametrize("name", ["solo12", "talos"])
@pytest.mark.parametrize("kernel", ["0", "1"])
def test_plan_contact_rows_are_the_declared_rows(robots, monkeypatch, name, kernel):
    """The compiled plan's contact motion, force Jacobian and friction rows, for point contacts with
    and without an anchor gain and for soles, equal the rows built here from Pinocchio and the
    pyramids of the declaration's law (measured, both fills: 0 on the motion rows of G, <= 2.4e-16
    relative on their bounds, <= 2.2e-16 on J_f, <= 1.1e-16 on the friction rows)."""
    robot = robots[name]
    q, v = _state(robot, 5)
    if name == "talos":
        contacts = [Contact6D(f, robot, kd=2.0) for f in SOLES]
    else:
        contacts = [PointContact(f, robot, kd=2.0, kp=(25.0 if i % 2 else 0.0))
                    for i, f in enumerate(robot.profile.feet)]
    for c in contacts:
        c.set_anchor_from_robot(robot)
    plan = _contact_plan(robot, contacts, monkeypatch, kernel)
    assert (plan.kernel is not None) == (kernel == "1")
    q, v = _state(robot, 6)
    fill(plan, robot, 1e-2)
    nv = robot.nv
    for c in contacts:
        d = c.declaration
        M, J, a = _pin_frame(robot.model, q, v, c.frame_id)
        g = next(x for x in plan.groups if x.name == c.name)
        assert g.stop - g.start == d.motion_dim
        Jm = J[d.motion.cols]
        anchor = 0.0 if not d.anchor_gain else d.anchor_gain * (M.translation - c.anchor)
        b = -(a[d.motion.cols] + c.kd * (Jm @ v) + anchor)
        assert np.abs(plan.G[g.start:g.stop, :nv] - Jm).max() < 1e-15
        assert np.abs(plan.hi[g.start:g.stop] - b).max() < 2e-15 * max(1.0, np.abs(b).max())
        f = plan.blocks[c.name]
        Jf = plan.Jf[f.start - nv:f.stop - nv]
        if d.force is POINT_FORCE:
            assert np.abs(Jf - J[:3]).max() < 1e-15
        else:
            corners = _corner_jacobians(robot.model, q, c.frame_id, c.corners)
            assert np.abs(Jf - np.vstack([Jp for _, Jp in corners])).max() < 2e-15
        fg = next(x for x in plan.groups if x.name == f"friction:{c.name}")
        assert fg.stop - fg.start == d.friction_rows
        R = M.rotation if d.force is SOLE_CORNERS else np.eye(3)
        C, lo, hi = c.force_inequalities(R)
        assert np.abs(plan.G[fg.start:fg.stop, f] - C).max() < 1e-15
        assert np.array_equal(plan.hi[fg.start:fg.stop], np.minimum(hi, 1e20))


class _OwnBounds(JointLimits):
    """A user's JointLimits whose velocity bounds are its own (halved)."""

    def velocity_bounds(self, robot, dt):
        C, lo, hi = super().velocity_bounds(robot, dt)
        return C, 0.5 * lo, 0.5 * hi


def test_limits_declare_their_kind_and_arrays(monkeypatch):
    """JointLimits / JointVelocityLimits declare their kind and the model's limits (checked against
    Pinocchio's lowerPositionLimit / upperPositionLimit / velocityLimit); the plan fills them
    natively by that kind; a subclass with its own bounds declares nothing and stays a Python entry."""
    robot = wbc.load_robot("ur5")
    jl, vl, own = JointLimits(robot, margin=0.01, gain=0.4), JointVelocityLimits(robot), _OwnBounds(robot, name="own")
    d = jl.limit_declaration
    m = robot.model
    assert d.kind == POSITION_LIMITS and d.q_is_v and (d.gain, d.a_max) == (0.4, 50.0)
    assert np.array_equal(d.lo, m.lowerPositionLimit[d.idx] + 0.01)
    assert np.array_equal(d.hi, m.upperPositionLimit[d.idx] - 0.01)
    assert np.array_equal(d.vmax, m.velocityLimit[d.idx])
    assert d.arrays[0] is jl.idx and d.arrays[2] is jl.lo  # the constraint's own arrays (bound by the kernel)
    dv = vl.limit_declaration
    assert dv.kind == VELOCITY_LIMITS and dv.lo is None and len(dv.arrays) == 2
    assert np.array_equal(dv.vmax, m.velocityLimit[dv.idx])
    assert own.limit_declaration is None
    assert jl.limit_declaration is d  # built once ...
    jl.gain = 0.3  # ... and again when a declared attribute is assigned
    assert jl.limit_declaration is not d and jl.limit_declaration.gain == 0.3
    jl.lo = jl.lo - 0.1
    assert jl.limit_declaration.arrays[2] is jl.lo and jl.limit_declaration.idx is d.idx
    jl.gain, jl.lo = 0.4, d.lo
    monkeypatch.setenv("WBC_KERNEL", "0")
    robot.update(robot.q0, np.zeros(robot.nv))
    plan = compile_plan(robot, [LevelSpec("limits", hard=True, constraints=[jl, vl, own])], [],
                        level_kind="velocity", dt=1e-2)
    assert [(b.constraint, b.kind) for b in plan.limit_blocks] == [(jl, JOINT_LIMITS), (vl, JOINT_VELOCITY_LIMITS)]
    fill(plan, robot, 1e-2)
    g = next(x for x in plan.groups if x.name == own.name)
    _, lo, hi = JointLimits.velocity_bounds(own, robot, 1e-2)
    assert np.array_equal(plan.hi[g.start:g.stop], 0.5 * hi)  # its own law, not the declared one
