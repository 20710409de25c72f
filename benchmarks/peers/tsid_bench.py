"""TSID peer benchmark: per-control-step wall time of TSID 1.7.1 (pin 3.4.0).

Run with the python of ``benchmarks/.venvs/tsid`` (see benchmarks/_venvs.py)::

    python tsid_bench.py --problem solo12_balance --steps 2000 --warmup 200 \
        --urdf .../solo12.urdf --srdf .../solo.srdf --package-dir ... --json out.json

Model: ``tsid.RobotWrapper(urdf, package_dirs, pin.JointModelFreeFlyer())``,
i.e. the plain URDF with a free-flyer root; no rotor inertia / gear ratio
(armature 0).  ``q0`` is the SRDF reference configuration ("standing" for
solo12, "half_sitting" for talos).  Gravity: pinocchio default (-9.81 z).

State at step k: see ``_common.py`` (q_k = integrate(q0, 0.01 sin(2 pi t_k) c),
v_k = 0.01 * 2 pi cos(2 pi t_k) c, c[i] = cos(0.5 + 1.3 i), t_k = k * 1e-3).
All task references are fixed, taken at q0.

Gains: every task/contact uses ``Kd = 2 sqrt(Kp)`` (per component).
Structure: TSID standard HQP with 2 levels.  Level 0 (hard constraints):
the floating-base dynamics, rigid-contact motion tasks (priority 0) with
their friction/normal-force inequalities, and the actuation bounds when
present.  Level 1 (one weighted least-squares cost): the motion tasks with
their weights + each contact's force regularisation
``w_f * ||f - 0||^2`` (``w_f = 1e-5``, weight vector all ones).
Decision variables: dv (nv) and the contact forces; tau is recovered from
the dynamics (``getActuatorForces``).

Problems
--------
solo12_balance
    contacts: ContactPoint on FL_FOOT, FR_FOOT, HL_FOOT, HR_FOOT;
    world-aligned (useLocalFrame(False)), normal +z, mu = 0.7
    (TSID linearises the cone as the 4-sided pyramid
    |f_x| <= mu f_z, |f_y| <= mu f_z, i.e. the one circumscribing the
    circular cone -- verified numerically), 0 <= f_z <= 100 N, Kp = 10,
    reference = foot placement at q0, force reg weight 1e-5.
    com: TaskComEquality, Kp = 100, weight 1, ref = com(q0).
    orientation: TaskSE3Equality on "base_link", mask = angular only
    [0,0,0,1,1,1], Kp = 100, weight 1, ref = base_link placement at q0.
    posture: TaskJointPosture (12 joints), Kp = 10, weight 1e-3, ref = q0[7:].
solo12_balance_tau
    solo12_balance + TaskActuationBounds -2.7 <= tau <= 2.7 Nm (all 12
    joints) as a level-0 constraint.
solo12_trot
    as solo12_balance but contacts only on FL_FOOT and HR_FOOT, plus swing
    tasks TaskSE3Equality on FR_FOOT and HL_FOOT, position only (mask
    [1,1,1,0,0,0]), world-aligned (useLocalFrame(False)), Kp = 100,
    weight 1, ref = foot placement at q0 translated by +0.03 m in world z.
talos_balance
    Talos (erd talos_reduced.urdf, q0 = "half_sitting").
    contacts: Contact6d on leg_left_sole_fix_joint and
    leg_right_sole_fix_joint, 4 vertices (3D forces, same pyramid
    |f_x|, |f_y| <= mu f_z per vertex) in the sole frame
    x in {-lxn, +lxp}, y in {-lyn, +lyp}, z = 0 with lxp = 0.1,
    lxn = 0.11, lyp = lyn = 0.069; normal +z, mu = 0.3, per-vertex
    0 <= f_z <= 1000 N, Kp = 10, ref = sole placement at q0, force reg
    weight 1e-5 (on the 6D wrench, weight vector all ones).
    com: Kp = 100, weight 1.  orientation: "torso_2_link", angular mask,
    Kp = 100, weight 1.  posture (32 joints): Kp = 10, weight 1e-3.

Timing per step (time.perf_counter_ns): ``data`` = computeProblemData(t, q, v),
``solve`` = SolverHQuadProgFast.solve, ``step`` = data + solve + reading
dv, tau and the contact forces out of the solution.
"""

from __future__ import annotations

import math
import sys
from importlib.metadata import version as dist_version
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

try:  # the tsid 1.7.1 wheel ships tsid/tsid/__init__.py + tsid/tsid_pywrap*.so
    import tsid as _tsid_pkg

    tsid = _tsid_pkg if hasattr(_tsid_pkg, "RobotWrapper") else None
except ImportError:  # pragma: no cover
    tsid = None
if tsid is None:
    from tsid import tsid_pywrap as tsid  # type: ignore[no-redef]

PROBLEMS = ["solo12_balance", "solo12_balance_tau", "solo12_trot", "talos_balance"]

# ---- problem constants (documented above) -----------------------------------
W_FORCE_REG = 1e-5
KP_CONTACT = 10.0
KP_COM, W_COM = 100.0, 1.0
KP_ORI, W_ORI = 100.0, 1.0
KP_POSTURE, W_POSTURE = 10.0, 1e-3
KP_SWING, W_SWING = 100.0, 1.0
SWING_DZ = 0.03
SOLO_FEET = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]
SOLO_MU, SOLO_FMIN, SOLO_FMAX = 0.7, 0.0, 100.0
SOLO_TAU_MAX = 2.7
TALOS_SOLES = ["leg_left_sole_fix_joint", "leg_right_sole_fix_joint"]
TALOS_LXP, TALOS_LXN, TALOS_LYP, TALOS_LYN = 0.1, 0.11, 0.069, 0.069
TALOS_MU, TALOS_FMIN, TALOS_FMAX = 0.3, 0.0, 1000.0


def kd(kp: float) -> float:
    return 2.0 * math.sqrt(kp)


class Problem:
    def __init__(self, name: str, args):
        self.name = name
        self.robot = tsid.RobotWrapper(
            args.urdf, list(args.package_dirs), pin.JointModelFreeFlyer(), False)
        self.model = model = self.robot.model()
        ref = "half_sitting" if name.startswith("talos") else "standing"
        self.q0 = C.reference_configuration(model, args.srdf, ref)
        na = model.nv - 6
        self.na = na
        self.form = form = tsid.InverseDynamicsFormulationAccForce("tsid", self.robot, False)
        form.computeProblemData(0.0, self.q0, np.zeros(model.nv))
        data = form.data()
        self.contacts: list[tuple[str, str, object]] = []  # (name, frame, contact)
        self.tasks = []  # keep python refs alive
        self.tau_max = None
        self.mu = None
        self.fmin = self.fmax = None

        if name.startswith("solo12"):
            feet = ["FL_FOOT", "HR_FOOT"] if name == "solo12_trot" else SOLO_FEET
            self.mu, self.fmin, self.fmax = SOLO_MU, SOLO_FMIN, SOLO_FMAX
            for frame in feet:
                c = tsid.ContactPoint("contact_" + frame, self.robot, frame,
                                      np.array([0.0, 0.0, 1.0]), SOLO_MU, SOLO_FMIN, SOLO_FMAX)
                c.setKp(KP_CONTACT * np.ones(3))
                c.setKd(kd(KP_CONTACT) * np.ones(3))
                c.useLocalFrame(False)
                c.setReference(self.robot.framePosition(data, model.getFrameId(frame)))
                c.setRegularizationTaskWeightVector(np.ones(3))
                form.addRigidContact(c, W_FORCE_REG)
                self.contacts.append((c.name, frame, c))
            ori_frame = "base_link"
        elif name == "talos_balance":
            self.mu, self.fmin, self.fmax = TALOS_MU, TALOS_FMIN, TALOS_FMAX
            pts = np.zeros((3, 4))
            pts[0, :] = [-TALOS_LXN, -TALOS_LXN, TALOS_LXP, TALOS_LXP]
            pts[1, :] = [-TALOS_LYN, TALOS_LYP, -TALOS_LYN, TALOS_LYP]
            self.vertices = pts
            for frame in TALOS_SOLES:
                c = tsid.Contact6d("contact_" + frame, self.robot, frame, pts,
                                   np.array([0.0, 0.0, 1.0]), TALOS_MU, TALOS_FMIN, TALOS_FMAX)
                c.setKp(KP_CONTACT * np.ones(6))
                c.setKd(kd(KP_CONTACT) * np.ones(6))
                c.setReference(self.robot.framePosition(data, model.getFrameId(frame)))
                c.setRegularizationTaskWeightVector(np.ones(6))
                form.addRigidContact(c, W_FORCE_REG)
                self.contacts.append((c.name, frame, c))
            ori_frame = "torso_2_link"
        else:
            raise SystemExit(f"unknown problem {name}")

        com = tsid.TaskComEquality("task-com", self.robot)
        com.setKp(KP_COM * np.ones(3))
        com.setKd(kd(KP_COM) * np.ones(3))
        form.addMotionTask(com, W_COM, 1, 0.0)
        com_traj = tsid.TrajectoryEuclidianConstant("traj-com", self.robot.com(data))
        com.setReference(com_traj.computeNext())
        self.tasks += [com, com_traj]

        ori = tsid.TaskSE3Equality("task-orientation", self.robot, ori_frame)
        ori.setKp(KP_ORI * np.ones(6))
        ori.setKd(kd(KP_ORI) * np.ones(6))
        ori.setMask(np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0]))
        form.addMotionTask(ori, W_ORI, 1, 0.0)
        ori_traj = tsid.TrajectorySE3Constant(
            "traj-orientation", self.robot.framePosition(data, model.getFrameId(ori_frame)))
        ori.setReference(ori_traj.computeNext())
        self.tasks += [ori, ori_traj]

        post = tsid.TaskJointPosture("task-posture", self.robot)
        post.setKp(KP_POSTURE * np.ones(na))
        post.setKd(kd(KP_POSTURE) * np.ones(na))
        form.addMotionTask(post, W_POSTURE, 1, 0.0)
        post_traj = tsid.TrajectoryEuclidianConstant("traj-posture", self.q0[7:].copy())
        post.setReference(post_traj.computeNext())
        self.tasks += [post, post_traj]

        self.swing = []
        if name == "solo12_trot":
            for frame in ["FR_FOOT", "HL_FOOT"]:
                t = tsid.TaskSE3Equality("task-swing-" + frame, self.robot, frame)
                t.setKp(KP_SWING * np.ones(6))
                t.setKd(kd(KP_SWING) * np.ones(6))
                t.setMask(np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]))
                t.useLocalFrame(False)
                H = self.robot.framePosition(data, model.getFrameId(frame)).copy()
                H.translation = H.translation + np.array([0.0, 0.0, SWING_DZ])
                traj = tsid.TrajectorySE3Constant("traj-swing-" + frame, H)
                t.setReference(traj.computeNext())
                form.addMotionTask(t, W_SWING, 1, 0.0)
                self.tasks += [t, traj]
                self.swing.append((frame, H.translation.copy()))

        if name == "solo12_balance_tau":
            self.tau_max = SOLO_TAU_MAX
            b = tsid.TaskActuationBounds("task-actuation-bounds", self.robot)
            b.setBounds(-SOLO_TAU_MAX * np.ones(na), SOLO_TAU_MAX * np.ones(na))
            form.addActuationTask(b, 1.0, 0, 0.0)
            self.tasks.append(b)

        self.solver = tsid.SolverHQuadProgFast("qp-solver")
        self.solver.resize(form.nVar, form.nEq, form.nIn)


def sanity(p: Problem, q, v, dv, tau, forces: dict, failures: list, k: int, info: dict):
    """Finite, floating-base dynamics consistent, contact forces admissible."""
    model = p.model
    tag = f"step {k}"
    allv = np.concatenate([dv, tau] + list(forces.values()))
    C.check(bool(np.all(np.isfinite(allv))), f"{tag}: non-finite solution", failures)
    d = model.createData()
    M = pin.crba(model, d, q)
    h = pin.nonLinearEffects(model, d, q, v)
    pin.computeJointJacobians(model, d, q)
    pin.updateFramePlacements(model, d)
    rhs = M @ dv + h
    rhs[6:] -= tau
    for name, frame, c in p.contacts:
        fid = model.getFrameId(frame)
        f = forces[name]
        if isinstance(c, tsid.ContactPoint):
            J = pin.getFrameJacobian(model, d, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            rhs -= J.T @ f
            fn, ft = f[2], max(abs(f[0]), abs(f[1]))
            C.check(p.fmin - 1e-6 <= fn <= p.fmax + 1e-6, f"{tag}: {frame} f_z={fn:.4g} out of bounds", failures)
            C.check(ft <= p.mu * fn + 1e-6, f"{tag}: {frame} outside friction pyramid", failures)
            info["max_ft_over_fn"] = max(info.get("max_ft_over_fn", 0.0), ft / max(fn, 1e-12))
        else:
            # Contact6d: 12 vertex forces (sole frame); wrench = G f in the
            # sole frame, applied through the LOCAL frame jacobian.
            W = c.getForceGeneratorMatrix @ f if not callable(c.getForceGeneratorMatrix) \
                else c.getForceGeneratorMatrix() @ f
            J = pin.getFrameJacobian(model, d, fid, pin.LOCAL)
            rhs -= J.T @ W
            for i in range(4):
                fi = f[3 * i:3 * i + 3]
                C.check(p.fmin - 1e-6 <= fi[2] <= p.fmax + 1e-6,
                        f"{tag}: {frame} vertex {i} f_z={fi[2]:.4g} out of bounds", failures)
                C.check(max(abs(fi[0]), abs(fi[1])) <= p.mu * fi[2] + 1e-6,
                        f"{tag}: {frame} vertex {i} outside friction pyramid", failures)
    res = float(np.max(np.abs(rhs)))
    info["max_dynamics_residual"] = max(info.get("max_dynamics_residual", 0.0), res)
    C.check(res < 1e-6 * max(1.0, float(np.max(np.abs(h)))),
            f"{tag}: dynamics residual {res:.3g}", failures)
    if p.tau_max is not None:
        C.check(float(np.max(np.abs(tau))) <= p.tau_max + 1e-6, f"{tag}: |tau| > {p.tau_max}", failures)


def main(argv=None):
    args = C.parser(PROBLEMS, __doc__.splitlines()[0]).parse_args(argv)
    p = Problem(args.problem, args)
    n = args.warmup + args.steps
    qs, vs = C.state_sequence(p.model, p.q0, n)
    dump = {int(s) for s in args.dump_steps.split(",") if s.strip()}
    form, solver = p.form, p.solver
    step_ns, data_ns, solve_ns = [], [], []
    failures: list[str] = []
    info: dict = {}
    dumped = {}
    names = [c[0] for c in p.contacts]
    for k in range(n):
        q, v = qs[k], vs[k]
        t0 = C.now()
        hqp = form.computeProblemData(k * C.DT, q, v)
        t1 = C.now()
        sol = solver.solve(hqp)
        t2 = C.now()
        dv = form.getAccelerations(sol)
        tau = form.getActuatorForces(sol)
        fall = form.getContactForces(sol)
        t3 = C.now()
        if k >= args.warmup:
            data_ns.append(t1 - t0)
            solve_ns.append(t2 - t1)
            step_ns.append(t3 - t0)
        if sol.status != 0:
            failures.append(f"step {k}: solver status {sol.status}")
            continue
        forces = {nm: np.array(form.getContactForce(nm, sol)) for nm in names}
        sanity(p, q, v, np.array(dv), np.array(tau), forces, failures, k, info)
        if k in dump:
            dumped[str(k)] = {
                "q": q, "v": v, "dv": np.array(dv), "tau": np.array(tau),
                "forces": {fr: forces[nm] for nm, fr, _ in p.contacts},
                "forces_all": np.array(fall),
            }
    payload = {
        "library": "tsid",
        "problem": args.problem,
        "versions": C.versions(tsid=dist_version("tsid")),
        "steps": args.steps,
        "warmup": args.warmup,
        "dt": C.DT,
        "sizes": {"nq": p.model.nq, "nv": p.model.nv, "nVar": form.nVar,
                  "nEq": form.nEq, "nIn": form.nIn},
        "contact_frames": [c[1] for c in p.contacts],
        "force_layout": ("world-aligned 3D force per point contact" if p.name.startswith("solo12")
                         else "per sole: 4 vertices x (fx, fy, fz) in the sole frame"),
        "q0": p.q0,
        "timing": {"step": C.stats_us(step_ns), "data": C.stats_us(data_ns),
                   "solve": C.stats_us(solve_ns)},
        "raw_ns": {"step": step_ns, "data": data_ns, "solve": solve_ns},
        "checks": info,
        "solutions": dumped,
    }
    C.finish(args.json, payload, failures)


if __name__ == "__main__":
    main()
