"""PlaCo peer benchmark: per-step wall time of placo.DynamicsSolver (placo 0.9.3, pin 3.7.0).

Run with the python of ``benchmarks/.venvs/placo``::

    python placo_bench.py --problem solo12_balance --steps 2000 --warmup 200 \
        --urdf .../solo12.urdf --srdf .../solo.srdf --package-dir ... --json out.json

Model: ``placo.RobotWrapper`` on the erd solo12.urdf (PlaCo adds the
free-flyer root itself), collisions ignored, ``package://`` mesh URIs
rewritten to absolute paths found under ``--package-dir`` (PlaCo loads the
visual meshes and cannot resolve package URIs).  q0 = SRDF "standing".
State at step k: the deterministic sequence of ``_common.py`` (same as the
TSID benchmark).  All references fixed, taken at q0.

Problem "solo12_balance" (PlaCo's nearest equivalent of the TSID one):
    contacts: ``add_unilateral_point_contact`` on FL_FOOT, FR_FOOT,
    HL_FOOT, HR_FOOT, built on a position task (world target = foot
    position at q0) configured "hard", Kp = 10, Kd = 2 sqrt(10);
    mu = 0.7 (normal = world z), weight_forces = weight_tangentials = 1e-5.
    PlaCo has no max normal force (TSID: 100 N, inactive at this state).
    com: ``add_com_task(com(q0))``, soft, weight 1, Kp 100, Kd 20.
    orientation: ``add_orientation_task("base_link", R(q0))``, soft,
    weight 1, Kp 100, Kd 20.
    posture: ``add_joints_task`` on the 12 joints, target q0[7:], soft,
    weight 1e-3, Kp 10, Kd 2 sqrt(10).
    Solver: dt = 1e-3, damping = 0, torque_cost = 0, joint / velocity /
    torque limits disabled (the TSID problem has none).

Timing per step (time.perf_counter_ns): ``data`` = set robot.state (q, qd)
+ robot.update_kinematics(), ``solve`` = solver.solve(False) (PlaCo builds
its QP inside solve), ``step`` = data + solve + reading qdd, tau and the
contact wrenches.
"""

from __future__ import annotations

import math
import os
import re
import sys
from importlib.metadata import version as dist_version
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

import placo  # noqa: E402

PROBLEMS = ["solo12_balance"]
FEET = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]
MU = 0.7
W_FORCE = 1e-5
KP_CONTACT = 10.0
KP_COM, W_COM = 100.0, 1.0
KP_ORI, W_ORI = 100.0, 1.0
KP_POSTURE, W_POSTURE = 10.0, 1e-3
TORQUE_COST = 0.0


def kd(kp):
    return 2.0 * math.sqrt(kp)


def urdf_with_absolute_meshes(urdf: str, package_dirs: list[str]) -> str:
    txt = Path(urdf).read_text()

    def rep(m):
        rel = m.group(1)
        for d in package_dirs:
            cand = os.path.join(d, rel)
            if os.path.exists(cand):
                return cand
        return m.group(0)

    return re.sub(r"package://([^\"'<>\s]+)", rep, txt)


class Problem:
    def __init__(self, args):
        self.robot = robot = placo.RobotWrapper(
            str(Path(args.urdf).parent), placo.Flags.ignore_collisions,
            urdf_with_absolute_meshes(args.urdf, args.package_dirs))
        self.model = model = robot.model
        self.q0 = C.reference_configuration(model, args.srdf, "standing")
        robot.state.q = self.q0.copy()
        robot.state.qd = np.zeros(model.nv)
        robot.update_kinematics()
        self.solver = s = placo.DynamicsSolver(robot)
        s.dt = C.DT
        s.damping = 0.0
        s.torque_cost = TORQUE_COST
        s.enable_joint_limits(False)
        s.enable_velocity_limits(False)
        s.enable_torque_limits(False)
        self.keep = []
        self.contacts = []
        for foot in FEET:
            pt = s.add_position_task(foot, robot.get_T_world_frame(foot)[:3, 3].copy())
            pt.configure("contact_" + foot, "hard", 1.0)
            pt.kp = KP_CONTACT
            pt.kd = kd(KP_CONTACT)
            c = s.add_unilateral_point_contact(pt)
            c.mu = MU
            c.weight_forces = W_FORCE
            c.weight_tangentials = W_FORCE
            self.keep.append(pt)
            self.contacts.append((foot, c))
        com = s.add_com_task(robot.com_world().copy())
        com.configure("com", "soft", W_COM)
        com.kp, com.kd = KP_COM, kd(KP_COM)
        ori = s.add_orientation_task("base_link",
                                     robot.get_T_world_frame("base_link")[:3, :3].copy())
        ori.configure("orientation", "soft", W_ORI)
        ori.kp, ori.kd = KP_ORI, kd(KP_ORI)
        post = s.add_joints_task()
        names = [model.names[j] for j in range(2, model.njoints)]
        post.set_joints({n: float(self.q0[model.joints[model.getJointId(n)].idx_q]) for n in names})
        post.configure("posture", "soft", W_POSTURE)
        post.kp, post.kd = KP_POSTURE, kd(KP_POSTURE)
        self.keep += [com, ori, post]


def sanity(p, q, v, qdd, tau, forces, failures, k, info):
    model = p.model
    tag = f"step {k}"
    C.check(bool(np.all(np.isfinite(np.concatenate([qdd, tau] + list(forces.values()))))),
            f"{tag}: non-finite solution", failures)
    d = model.createData()
    M = pin.crba(model, d, q)
    h = pin.nonLinearEffects(model, d, q, v)
    pin.computeJointJacobians(model, d, q)
    pin.updateFramePlacements(model, d)
    rhs = M @ qdd + h
    tau_full = tau if tau.size == model.nv else np.concatenate([np.zeros(6), tau])
    rhs -= tau_full
    C.check(float(np.max(np.abs(tau_full[:6]))) < 1e-8, f"{tag}: torque on the free flyer", failures)
    for foot, f in forces.items():
        J = pin.getFrameJacobian(model, d, model.getFrameId(foot), pin.LOCAL_WORLD_ALIGNED)[:3]
        rhs -= J.T @ f
        ft = max(abs(f[0]), abs(f[1]))
        C.check(f[2] >= -1e-6, f"{tag}: {foot} pulls (f_z={f[2]:.3g})", failures)
        C.check(math.hypot(f[0], f[1]) <= MU * f[2] * math.sqrt(2) + 1e-6,
                f"{tag}: {foot} outside friction pyramid", failures)
        info["max_ft_over_fn"] = max(info.get("max_ft_over_fn", 0.0), ft / max(f[2], 1e-12))
    res = float(np.max(np.abs(rhs)))
    info["max_dynamics_residual"] = max(info.get("max_dynamics_residual", 0.0), res)
    C.check(res < 1e-6 * max(1.0, float(np.max(np.abs(h)))), f"{tag}: dynamics residual {res:.3g}", failures)


def main(argv=None):
    args = C.parser(PROBLEMS, __doc__.splitlines()[0]).parse_args(argv)
    p = Problem(args)
    robot, solver = p.robot, p.solver
    n = args.warmup + args.steps
    qs, vs = C.state_sequence(p.model, p.q0, n)
    dump = {int(s) for s in args.dump_steps.split(",") if s.strip()}
    step_ns, data_ns, solve_ns = [], [], []
    failures: list[str] = []
    info: dict = {}
    dumped = {}
    for k in range(n):
        q, v = qs[k], vs[k]
        t0 = C.now()
        robot.state.q = q
        robot.state.qd = v
        robot.update_kinematics()
        t1 = C.now()
        res = solver.solve(False)
        t2 = C.now()
        qdd = np.array(res.qdd)
        tau = np.array(res.tau)
        forces = {foot: np.array(c.wrench) for foot, c in p.contacts}
        t3 = C.now()
        if k >= args.warmup:
            data_ns.append(t1 - t0)
            solve_ns.append(t2 - t1)
            step_ns.append(t3 - t0)
        if not res.success:
            failures.append(f"step {k}: solve failed")
            continue
        sanity(p, q, v, qdd, tau, forces, failures, k, info)
        if k in dump:
            dumped[str(k)] = {"q": q, "v": v, "dv": qdd, "tau": tau, "forces": forces}
    payload = {
        "library": "placo",
        "problem": args.problem,
        "versions": C.versions(placo=dist_version("placo")),
        "steps": args.steps,
        "warmup": args.warmup,
        "dt": C.DT,
        "sizes": {"nq": p.model.nq, "nv": p.model.nv},
        "contact_frames": FEET,
        "force_layout": "world 3D force per point contact (contact.wrench)",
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
