"""Reconcile Pinocchio's model of an MJCF file with MuJoCo's compilation of the same file.

Pinocchio 4.1's MJCF parser (``pinocchio.buildModelFromMJCF``) differs from MuJoCo's compiler where
it matters for control:

* it drops the ``pos`` / ``quat`` of a root body without a joint (upstream pinocchio issue 2782): an
  arm on a pedestal at ``pos="0.1 0 0.1"`` is modelled at the origin, 10 cm off the simulator;
* it keeps only the first root body that carries joints: the joints of a second root body are
  missing from the model; it drops the sites of a jointless root body;
* it reads no actuator: the motors' ``ctrlrange`` / ``forcerange`` become no torque limit;
* joint ranges are taken as MuJoCo compiles them (``limited`` / ``autolimits``), so the model's and
  the simulator's agree by construction.

:func:`reconcile_mjcf` corrects the pose, the sites (operational frames on the universe) and the
limits in place and refuses the missing joints, then checks
the result against MuJoCo's own kinematics (``mj_kinematics``): joint anchors and axes, body and
site frames at ``qpos0`` and three more configurations, and the mass of every rigid group. Each
disagreement that is left raises :class:`~wbc.errors.ModelError` naming the body or joint.

The root correction. Let T_B be MuJoCo's world pose of root body B (a child of the world body)
and P_B Pinocchio's (the frame named B on the universe, identity where the pose was dropped).
Every Pinocchio quantity that hangs from B on the universe joint is expressed in B's frame as if
B were at P_B, so C_B = T_B P_B^-1 moves it where MuJoCo has it: the placements of the frames
and geometries on the universe below B, and ``jointPlacements[j]`` of each joint j whose parent is
the universe and whose frame hangs below B. C_B is the identity once upstream keeps the pose.

Torque limits. MuJoCo's joint force from actuator i with gear g_i on the joint is
``g_i clamp(gain_i ctrl, forcerange_i)``, with ``ctrl`` clamped to ``ctrlrange_i`` (a motor:
fixed gain, no bias), and the sum over the joint's actuators is clamped to the joint's
``actuatorfrcrange``. The largest symmetric torque |tau| <= tau_max the file allows is then
``tau_max = min(actfrc, sum_i |g_i| min(forcerange_i, |gain_i| ctrlrange_i))``, each range read
as its smaller magnitude ``min(-lo, hi)`` (an actuator that cannot push both ways raises); an
actuator without a limit contributes inf (a servo's ``ctrlrange`` bounds its target, not its
force). Joints without an actuator keep the model's limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from ..errors import ModelError

#: tolerance (m, and rad on the rotation's entries) of the kinematic agreement with MuJoCo; the
#: two compilations of one file agree to ~1e-15 where they agree at all (measured on the test arms)
KINEMATIC_TOL = 1e-9
#: relative tolerance of the masses (MuJoCo keeps the file's decimals; Pinocchio too)
MASS_RTOL = 1e-9


def mass_mismatches(model: pin.Model, m: mujoco.MjModel, rtol: float) -> list[tuple[int, float, float]]:
    """``(joint index, Pinocchio mass, MuJoCo mass)`` (kg) of each joint whose body differs from
    MuJoCo's by more than ``rtol`` x max(1 kg, the larger mass); MuJoCo's body is every body welded to
    the joint's (``body_weldid``), as Pinocchio merges fixed joints."""
    out = []
    for j in range(1, model.njoints):
        bid = int(m.jnt_bodyid[j - 1])
        m_mj = float(m.body_mass[m.body_weldid == m.body_weldid[bid]].sum())
        m_pin = float(model.inertias[j].mass)
        if abs(m_mj - m_pin) > rtol * max(1.0, m_mj, m_pin):
            out.append((j, m_pin, m_mj))
    return out

_UNIVERSE = 0
#: MuJoCo's hinge and slide joint types as ints (a numpy int is not ``in`` a tuple of the pybind enums)
_HINGE_SLIDE = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


@dataclass(frozen=True)
class MjcfReport:
    """What :func:`reconcile_mjcf` changed: the root bodies moved (name -> distance moved, m), and
    the joints that got a torque limit from the file's actuators (name -> N m | N)."""

    moved_roots: dict[str, float]
    torque_limits: dict[str, float]


def _se3(xpos, xmat) -> pin.SE3:
    return pin.SE3(np.asarray(xmat, dtype=float).reshape(3, 3).copy(), np.asarray(xpos, dtype=float).copy())


def _root_frame(model: pin.Model, fid: int) -> int:
    """The frame on the universe, child of the universe frame, that frame ``fid`` hangs below."""
    while model.frames[fid].parentFrame != _UNIVERSE:
        fid = model.frames[fid].parentFrame
    return fid


def _check_joints(model: pin.Model, ref: mujoco.MjModel, path: Path) -> None:
    names = [model.names[j] for j in range(1, model.njoints)]
    mj = [ref.joint(i).name for i in range(ref.njnt)]
    missing = [n for n in mj if n and n not in names]
    if ref.njnt != len(names) or missing:
        raise ModelError(
            f"MJCF {path}: Pinocchio's parser kept {len(names)} of the file's {ref.njnt} joints "
            f"(missing: {missing or 'unnamed joints'}); Pinocchio 4.1 reads one root body with joints. "
            "Put the robot under one root body of the worldbody")


def _root_corrections(model: pin.Model, ref: mujoco.MjModel, data: mujoco.MjData, path: Path) -> dict[int, pin.SE3]:
    """C_B (module docstring) of every root frame, keyed by frame index."""
    out: dict[int, pin.SE3] = {}
    for fid, f in enumerate(model.frames):
        if fid == _UNIVERSE or f.parentJoint != _UNIVERSE or f.parentFrame != _UNIVERSE:
            continue
        if f.type != pin.FrameType.BODY:
            continue
        bid = mujoco.mj_name2id(ref, mujoco.mjtObj.mjOBJ_BODY, f.name)
        if bid < 0:
            raise ModelError(f"MJCF {path}: Pinocchio's root body frame {f.name!r} is not a body of the file "
                             "(name every root body of the worldbody)")
        out[fid] = _se3(data.xpos[bid], data.xmat[bid]) * f.placement.inverse()
    return out


def _apply(model: pin.Model, geoms, corr: dict[int, pin.SE3]) -> dict[str, float]:
    """Move everything that hangs below each root frame by its correction (module docstring)."""
    moved = {}
    for fid, C in corr.items():
        d = float(np.linalg.norm(C.translation)) + float(np.linalg.norm(pin.log3(C.rotation)))
        if d > 0.0:
            moved[model.frames[fid].name] = float(np.linalg.norm(C.translation))
    if not moved:
        return moved
    frames = list(model.frames)
    for fid, f in enumerate(frames):
        if fid == _UNIVERSE or f.parentJoint != _UNIVERSE:
            continue
        C = corr.get(_root_frame(model, fid))
        if C is not None:
            f.placement = C * f.placement
            model.frames[fid] = f
    for j in range(1, model.njoints):
        if model.parents[j] != _UNIVERSE:
            continue
        jf = [i for i, f in enumerate(frames) if f.type == pin.FrameType.JOINT and f.parentJoint == j]
        C = corr.get(_root_frame(model, frames[jf[0]].parentFrame)) if jf and frames[jf[0]].parentFrame else None
        if C is not None:
            model.jointPlacements[j] = C * model.jointPlacements[j]
    for gm in geoms:
        for go in gm.geometryObjects:
            if go.parentJoint == _UNIVERSE and go.parentFrame != _UNIVERSE:
                C = corr.get(_root_frame(model, go.parentFrame))
                if C is not None:
                    go.placement = C * go.placement
    return moved


def _add_static_sites(model: pin.Model, ref: mujoco.MjModel, data: mujoco.MjData) -> None:
    """The sites of bodies fixed to the world, which Pinocchio 4.1 drops on a jointless root body, as
    operational frames on the universe at MuJoCo's world pose (they do not move)."""
    for i in range(ref.nsite):
        name, body = ref.site(i).name, int(ref.site_bodyid[i])
        if not name or model.existFrame(name) or ref.body_weldid[body] != 0:
            continue
        bname = ref.body(body).name
        parent = model.getFrameId(bname) if bname and model.existFrame(bname) else _UNIVERSE
        model.addFrame(pin.Frame(name, _UNIVERSE, parent, _se3(data.site_xpos[i], data.site_xmat[i]),
                                 pin.FrameType.OP_FRAME))


def _symmetric(lo: float, hi: float, what: str, path: Path) -> float:
    if lo > 0 or hi < 0:
        raise ModelError(f"MJCF {path}: {what} [{lo:g}, {hi:g}] cannot push both ways; wbc's torque limits "
                         "are symmetric, |tau| <= tau_max")
    return min(-lo, hi)


def _torque_limits(model: pin.Model, ref: mujoco.MjModel, path: Path) -> dict[str, float]:
    """The symmetric torque limit of every actuated joint (module docstring), by joint name."""
    per_joint: dict[int, float] = {}
    for i in range(ref.nu):
        if ref.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        jid = int(ref.actuator_trnid[i, 0])
        what = f"actuator {ref.actuator(i).name or i!r}"
        lim = np.inf
        if ref.actuator_forcelimited[i]:
            lim = _symmetric(*ref.actuator_forcerange[i], f"{what} forcerange", path)
        motor = (ref.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_FIXED
                 and ref.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_NONE)  # force = gain ctrl
        if motor and ref.actuator_ctrllimited[i]:
            lim = min(lim, abs(float(ref.actuator_gainprm[i, 0])) * _symmetric(*ref.actuator_ctrlrange[i],
                                                                                  f"{what} ctrlrange", path))
        per_joint[jid] = per_joint.get(jid, 0.0) + abs(float(ref.actuator_gear[i, 0])) * lim
    out = {}
    for jid, lim in per_joint.items():
        if ref.jnt_actfrclimited[jid]:
            what = f"joint {ref.joint(jid).name!r} actuatorfrcrange"
            lim = min(lim, _symmetric(*ref.jnt_actfrcrange[jid], what, path))
        if np.isfinite(lim):
            out[ref.joint(jid).name] = float(lim)
    return out


def _set_torque_limits(model: pin.Model, limits: dict[str, float]) -> None:
    effort = np.array(model.effortLimit)
    for name, lim in limits.items():
        jm = model.joints[model.getJointId(name)]
        effort[jm.idx_v:jm.idx_v + jm.nv] = lim
    model.effortLimit = effort


def _set_ranges(model: pin.Model, ref: mujoco.MjModel) -> None:
    """The position range of every hinge / slide joint as MuJoCo compiles it: ``jnt_range`` (radians,
    whatever the file's ``compiler angle``) where the joint is limited (``limited``, or ``autolimits``
    with a ``range``), (-inf, inf) where it is not; unbounded hinges (cos, sin) keep theirs."""
    lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    for j in range(1, model.njoints):
        jm, i = model.joints[j], j - 1
        if jm.nq != 1 or int(ref.jnt_type[i]) not in _HINGE_SLIDE:
            continue
        lo[jm.idx_q], hi[jm.idx_q] = ref.jnt_range[i] if ref.jnt_limited[i] else (-np.inf, np.inf)
    model.lowerPositionLimit, model.upperPositionLimit = lo, hi


def reconcile_mjcf(model: pin.Model, geoms, path: str | Path) -> MjcfReport:
    """Correct ``model`` (and the ``geoms`` GeometryModels) in place to MuJoCo's compilation of the
    MJCF file ``path`` and check the result (module docstring).

    Args:
        model: ``pinocchio.buildModelFromMJCF(path)``.
        geoms: its visual / collision ``GeometryModel`` objects (None entries are skipped).
        path: the MJCF file.
    Returns:
        an :class:`MjcfReport` of what changed.
    Raises:
        ModelError: MuJoCo cannot compile the file, Pinocchio missed joints, or a frame, joint or mass
            still disagrees with MuJoCo after the correction (the message names it and both values).
    """
    path = Path(path)
    try:
        ref = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:
        raise ModelError(f"MJCF {path}: MuJoCo could not compile it: {exc}") from exc
    _check_joints(model, ref, path)
    data = mujoco.MjData(ref)
    mujoco.mj_kinematics(ref, data)  # at qpos0
    moved = _apply(model, [g for g in geoms if g is not None], _root_corrections(model, ref, data, path))
    _add_static_sites(model, ref, data)
    limits = _torque_limits(model, ref, path)
    _set_torque_limits(model, limits)
    _set_ranges(model, ref)
    # the posture qpos0 in Pinocchio's coordinates: Pinocchio 4.1 copies MuJoCo's free-joint qpos
    # (the body's pose) into q although its free flyer moves after a joint placement of its own
    model.referenceConfigurations["qpos0"] = _qpos_to_q(model, ref, ref.qpos0)
    check_kinematics(model, ref, path)
    return MjcfReport(moved_roots=moved, torque_limits=limits)


# ---------------------------------------------------------------------------- the check
def _qpos_to_q(model: pin.Model, ref: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """MuJoCo qpos -> Pinocchio q, joint by joint (free: wxyz -> xyzw; unbounded hinge: cos, sin)."""
    q = pin.neutral(model)
    for j in range(1, model.njoints):
        jm, a = model.joints[j], int(ref.jnt_qposadr[j - 1])
        if jm.nq == 7:  # MuJoCo's qpos is the body's pose, Pinocchio's q the joint's motion after its placement
            w, x, y, z = np.asarray(qpos[a + 3:a + 7]) / np.linalg.norm(qpos[a + 3:a + 7])
            body = pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), np.asarray(qpos[a:a + 3], dtype=float))
            q[jm.idx_q:jm.idx_q + 7] = pin.SE3ToXYZQUAT(model.jointPlacements[j].inverse() * body)
        elif jm.nq == 2:
            q[jm.idx_q], q[jm.idx_q + 1] = np.cos(qpos[a]), np.sin(qpos[a])
        else:
            q[jm.idx_q] = qpos[a]
    return q


def _configurations(model: pin.Model, ref: mujoco.MjModel) -> list[np.ndarray]:
    """qpos0 and three configurations with every hinge / slide joint moved (a fixed sequence)."""
    out = [ref.qpos0.copy()]
    for k in (1, 2, 3):
        qpos = ref.qpos0.copy()
        for i in range(ref.njnt):
            if int(ref.jnt_type[i]) in _HINGE_SLIDE:
                a = int(ref.jnt_qposadr[i])
                lo, hi = ref.jnt_range[i] if ref.jnt_limited[i] else (-1.0, 1.0)
                qpos[a] = lo + (hi - lo) * ((0.37 * k + 0.23 * i) % 1.0)
        out.append(qpos)
    return out


#: the MuJoCo object a Pinocchio frame of each type comes from (bodies and sites)
_MJ_OBJECT = {pin.FrameType.BODY: mujoco.mjtObj.mjOBJ_BODY, pin.FrameType.OP_FRAME: mujoco.mjtObj.mjOBJ_SITE}


def _local_axis(jm) -> np.ndarray | None:
    """The unit axis of a one-axis joint in its own frame (None for a free flyer or other kinds)."""
    s = jm.shortname()
    for pre in ("JointModelRUB", "JointModelR", "JointModelP"):
        if s in (pre + "X", pre + "Y", pre + "Z"):
            return np.eye(3)["XYZ".index(s[-1])]
    if s in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned", "JointModelRevoluteUnboundedUnaligned"):
        a = np.asarray(jm.extract().axis, dtype=float)
        return a / np.linalg.norm(a)
    return None


def check_kinematics(model: pin.Model, ref: mujoco.MjModel, path: str | Path) -> None:
    """Raise :class:`ModelError` where Pinocchio's ``model`` and MuJoCo's ``ref`` of one MJCF file
    disagree (:data:`KINEMATIC_TOL`): the world position of every joint anchor and the direction of
    its axis, the pose of every body frame and site at 4 configurations, and the mass of every rigid
    group (a Pinocchio joint's body and what is welded to it, ``body_weldid`` in MuJoCo)."""
    data, pd = mujoco.MjData(ref), model.createData()
    for qpos in _configurations(model, ref):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(ref, data)
        pin.framesForwardKinematics(model, pd, _qpos_to_q(model, ref, qpos))
        for j in range(1, model.njoints):
            err = float(np.linalg.norm(pd.oMi[j].translation - data.xanchor[j - 1]))
            if err > KINEMATIC_TOL:
                raise ModelError(f"MJCF {path}: joint {model.names[j]!r} is at {pd.oMi[j].translation.round(6)} in "
                                 f"Pinocchio's model, at {data.xanchor[j - 1].round(6)} in MuJoCo's "
                                 f"({err * 1e3:.3g} mm apart)")
            axis = _local_axis(model.joints[j])
            if axis is not None:
                w = pd.oMi[j].rotation @ axis
                if float(np.linalg.norm(w - data.xaxis[j - 1])) > KINEMATIC_TOL:
                    raise ModelError(f"MJCF {path}: joint {model.names[j]!r} turns about {w.round(6)} in Pinocchio's "
                                     f"model, about {data.xaxis[j - 1].round(6)} in MuJoCo's")
        for fid, f in enumerate(model.frames):
            kind = _MJ_OBJECT.get(f.type)
            i = mujoco.mj_name2id(ref, kind, f.name) if kind is not None and fid else -1
            if i < 0:
                continue
            body = kind == mujoco.mjtObj.mjOBJ_BODY
            xpos, xmat = (data.xpos[i], data.xmat[i]) if body else (data.site_xpos[i], data.site_xmat[i])
            M = pd.oMf[fid]
            err = max(float(np.linalg.norm(M.translation - xpos)), float(np.abs(M.rotation - xmat.reshape(3, 3)).max()))
            if err > KINEMATIC_TOL:
                raise ModelError(f"MJCF {path}: frame {f.name!r} is at {M.translation.round(6)} in Pinocchio's model, "
                                 f"at {np.asarray(xpos).round(6)} in MuJoCo's ({err:.3g} m | rad apart)")
    bad = mass_mismatches(model, ref, MASS_RTOL)
    if bad:
        j, m_pin, m_mj = bad[0]
        raise ModelError(f"MJCF {path}: the body of joint {model.names[j]!r} weighs {m_pin:.6g} kg in Pinocchio's "
                         f"model, {m_mj:.6g} kg in MuJoCo's")
