"""Does the MuJoCo plant simulate the robot the controller models? A check run when a plant is built.

:class:`~wbc.plants.mujoco_plant.MujocoPlant` compiles its MuJoCo model either from the robot's
MJCF file or from the Pinocchio model itself. Either way, :func:`check_agreement` compares the two
compiled models before the first step and raises :class:`~wbc.errors.ModelError` naming the
first disagreement, with both values:

* kinematics, at ``robot.q0`` and two more configurations: the world pose of the MuJoCo body of
  every Pinocchio joint j against ``oMi[j] * X_j^-1`` (X_j: the joint frame in its body, the
  identity unless an MJCF joint sits off its body's origin), to :data:`POSE_TOL`;
* masses: each Pinocchio joint's mass against the MuJoCo bodies welded to its body
  (``body_weldid``), to :data:`MASS_RTOL`;
* the mass matrix at ``robot.q0`` (inertias, armature): MuJoCo's ``M_mj`` against ``T^T M T``
  (T = dv_pin / dqvel, the plant's :meth:`velocity_transform`), to :data:`MASS_RTOL` of max |M|;
* joint ranges: a limited MuJoCo hinge / slide joint has the model's ``[lower, upper]``, and a
  joint with finite model limits is limited in MuJoCo;
* torque limits: the motor of every actuated joint clamps at the robot's ``tau_limit``.

Cost: three kinematics passes and one mass matrix of each model, once per plant (measured on a
busy 2-core machine: 3.6 ms for the ur5, 11 ms for Talos; a plant takes seconds to build).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from ..errors import ModelError
from ..model.mjcf import mass_mismatches

#: m, and on the rotation matrix's entries: the two compilations agree to ~1e-15 when they agree
POSE_TOL = 1e-9
#: relative: MuJoCo stores masses and inertias in double precision, as Pinocchio does
MASS_RTOL = 1e-8
#: MuJoCo's joint types as ints (a numpy int is not ``in`` a tuple of the pybind enums)
_HINGE_SLIDE = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


def _who(plant) -> str:
    r = plant.robot
    return f"MujocoPlant of robot {r.name!r}" + (f" ({r.mjcf})" if r.mjcf is not None else "")


def _check_poses(plant, m: mujoco.MjModel) -> None:
    r, pm = plant.robot, plant.robot.model
    d, pd = mujoco.MjData(m), pm.createData()
    rng = np.random.default_rng(0)  # a fixed sequence, not a test of randomness
    for q in (r.q0, r.random_configuration(rng, 0.8), r.random_configuration(rng, 0.8)):
        d.qpos[:] = plant.pin_to_mj(q, np.zeros(r.nv))[0]
        mujoco.mj_kinematics(m, d)
        pin.forwardKinematics(pm, pd, q)
        for j in range(1, pm.njoints):
            bid = int(m.jnt_bodyid[j - 1])
            X = plant._joint_in_body.get(j)
            want = pd.oMi[j] if X is None else pd.oMi[j] * X.inverse()
            got_p, got_R = d.xpos[bid], d.xmat[bid].reshape(3, 3)
            err = max(float(np.linalg.norm(want.translation - got_p)), float(np.abs(want.rotation - got_R).max()))
            if err > POSE_TOL:
                raise ModelError(f"{_who(plant)}: the body of joint {pm.names[j]!r} is at {np.round(got_p, 6)} in "
                                 f"MuJoCo, at {np.round(want.translation, 6)} in the model ({err:.3g} m | rad apart)")


def _check_masses(plant, m: mujoco.MjModel) -> None:
    r, pm = plant.robot, plant.robot.model
    bad = mass_mismatches(pm, m, MASS_RTOL)
    if bad:
        j, m_pin, m_mj = bad[0]
        raise ModelError(f"{_who(plant)}: the body of joint {pm.names[j]!r} weighs {m_mj:.6g} kg in MuJoCo, "
                         f"{m_pin:.6g} kg in the model")
    d = mujoco.MjData(m)
    qpos, qvel = plant.pin_to_mj(r.q0, np.zeros(r.nv))
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    Mmj = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, Mmj)
    T = plant.velocity_transform(r.q0)
    pd = pm.createData()
    Mp = pin.crba(pm, pd, r.q0)
    Mp = np.triu(Mp) + np.triu(Mp, 1).T
    Mp = T.T @ Mp @ T
    err = float(np.abs(Mmj - Mp).max())
    if err > MASS_RTOL * max(1.0, float(np.abs(Mp).max())):
        i, k = np.unravel_index(int(np.argmax(np.abs(Mmj - Mp))), Mp.shape)
        raise ModelError(f"{_who(plant)}: the mass matrices differ by {err:.3g} at entry ({i}, {k}) "
                         f"(MuJoCo {Mmj[i, k]:.6g}, model {Mp[i, k]:.6g}): inertias or armature disagree")


def _check_ranges(plant, m: mujoco.MjModel) -> None:
    r, pm = plant.robot, plant.robot.model
    for j in range(1, pm.njoints):
        jm, jid = pm.joints[j], j - 1
        if int(m.jnt_type[jid]) not in _HINGE_SLIDE or jm.nq != 1:
            continue
        lo, hi = float(pm.lowerPositionLimit[jm.idx_q]), float(pm.upperPositionLimit[jm.idx_q])
        finite = np.isfinite(lo) and np.isfinite(hi) and lo < hi
        if m.jnt_limited[jid]:
            mlo, mhi = (float(x) for x in m.jnt_range[jid])
            if not finite or abs(mlo - lo) > POSE_TOL or abs(mhi - hi) > POSE_TOL:
                raise ModelError(f"{_who(plant)}: joint {pm.names[j]!r} has range [{mlo:.6g}, {mhi:.6g}] in MuJoCo, "
                                 f"[{lo:.6g}, {hi:.6g}] in the model")
        elif finite:
            raise ModelError(f"{_who(plant)}: joint {pm.names[j]!r} is unlimited in MuJoCo, limited to "
                             f"[{lo:.6g}, {hi:.6g}] in the model")
    for k, name in enumerate(r.joint_names):
        aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor_{name}")
        lim = float(plant.tau_limit[k])
        if aid < 0:
            raise ModelError(f"{_who(plant)}: joint {name!r} has no motor")
        got = float(m.actuator_forcerange[aid, 1]) if m.actuator_forcelimited[aid] else np.inf
        if got != lim and not (np.isinf(got) and np.isinf(lim)):
            raise ModelError(f"{_who(plant)}: the motor of joint {name!r} clamps at {got:.6g}, the robot's torque "
                             f"limit is {lim:.6g}")


def check_agreement(plant) -> None:
    """Raise :class:`ModelError` where ``plant``'s compiled MuJoCo model and its robot's Pinocchio
    model disagree (module docstring: poses at 3 configurations, masses, the mass matrix, joint
    ranges, torque limits)."""
    m = plant.model
    _check_poses(plant, m)
    _check_masses(plant, m)
    _check_ranges(plant, m)
