"""Pink peer benchmark: per-step wall time of differential IK (pin-pink 4.4.0, pin 4.1.0).

Run with the python of ``benchmarks/.venvs/pink``::

    python pink_bench.py --problem ur5_ik --steps 2000 --warmup 200 \
        --urdf .../ur5_robot.urdf --srdf .../ur5.srdf --package-dir ... --json out.json

Closed loop IK, dt = 1e-3, solver "daqp" (through qpsolvers), Pink's
default damping 1e-12 and Pink's default limits (ConfigurationLimit with
gain 0.5 and VelocityLimit from the URDF; a free-flyer root has none).
At step k (k = 0, 1, ... continuous over warmup + timed steps),
t = (k + 1) * dt: set the moving targets at t, ``v = solve_ik(configuration,
tasks, dt, "daqp")``, ``q = configuration.integrate(v, dt)``,
``configuration.update(q)``.  The state is integrated from the previous
solution (IK is kinematic: no perturbation sequence).

Pink objective (for the wbc side): with dq = v dt,
``sum_tasks 1/2 ||W (J dq + gain * e)||^2 + 1/2 * 1e-12 ||dq||^2`` where
``W = diag(cost)`` -- the cost enters SQUARED -- ``gain = 1``, frame task error
``e = log6(T_frame^-1 T_target)`` (body twist, [linear; angular]),
``J = -Jlog6(T_target^-1 T_frame) J_frame_local``; posture task
``e = q_target (-) q`` on the joints (the free-flyer part is excluded),
``J = [0 | I]``.

Problems
--------
ur5_ik
    erd ur5_robot.urdf (fixed base, 6 joints).  Start
    q_start = [0, -1.0, 1.0, -1.57, -1.57, 0].
    FrameTask "tool0": position_cost 1, orientation_cost 1; target =
    T0 with translation p0 + 0.05 * [0, sin(2 pi t), 1 - cos(2 pi t)]
    (world frame; T0 = tool0 placement at q_start, rotation fixed).
    PostureTask: cost 1e-3, target q_start.
solo12_ik
    erd solo12.urdf with a free-flyer root, q_start = SRDF "standing".
    FrameTask "base_link": position 1, orientation 1, target = base
    placement at q_start translated by [0, 0, 0.02 sin(2 pi t)] (world).
    FrameTask FL_FOOT, FR_FOOT, HL_FOOT, HR_FOOT: position 1,
    orientation 0, target = foot placement at q_start (fixed).
    PostureTask: cost 1e-3, target q_start.

Timing per step (time.perf_counter_ns): ``target`` = set_target calls,
``solve`` = pink.solve_ik, ``update`` = configuration.integrate +
configuration.update, ``step`` = all three.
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

import pink  # noqa: E402
from pink.tasks import FrameTask, PostureTask  # noqa: E402

PROBLEMS = ["ur5_ik", "solo12_ik"]
SOLVER = "daqp"
UR5_Q_START = np.array([0.0, -1.0, 1.0, -1.57, -1.57, 0.0])
UR5_RADIUS = 0.05
SOLO_BASE_DZ = 0.02
FREQ = 1.0
POSTURE_COST = 1e-3
SOLO_FEET = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]


class Problem:
    def __init__(self, name, args):
        self.name = name
        if name == "ur5_ik":
            model = pin.buildModelFromUrdf(args.urdf)
            q = UR5_Q_START.copy()
            self.tracked = ["tool0"]
        else:
            model = pin.buildModelFromUrdf(args.urdf, pin.JointModelFreeFlyer())
            q = C.reference_configuration(model, args.srdf, "standing")
            self.tracked = ["base_link"] + SOLO_FEET
        self.model = model
        self.q_start = q.copy()
        self.configuration = pink.Configuration(model, model.createData(), q)
        post = PostureTask(cost=POSTURE_COST)
        post.set_target(q.copy())
        self.tasks = [post]
        self.frames = {}
        if name == "ur5_ik":
            t = FrameTask("tool0", position_cost=1.0, orientation_cost=1.0)
            self.frames["tool0"] = t
        else:
            self.frames["base_link"] = FrameTask("base_link", position_cost=1.0, orientation_cost=1.0)
            for f in SOLO_FEET:
                self.frames[f] = FrameTask(f, position_cost=1.0, orientation_cost=0.0)
        for f, t in self.frames.items():
            t.set_target_from_configuration(self.configuration)
            self.tasks.append(t)
        self.T0 = {f: self.configuration.get_transform_frame_to_world(f).copy() for f in self.frames}
        self.moving = "tool0" if name == "ur5_ik" else "base_link"

    def target(self, t: float) -> pin.SE3:
        T = self.T0[self.moving].copy()
        w = 2.0 * math.pi * FREQ
        if self.name == "ur5_ik":
            off = UR5_RADIUS * np.array([0.0, math.sin(w * t), 1.0 - math.cos(w * t)])
        else:
            off = np.array([0.0, 0.0, SOLO_BASE_DZ * math.sin(w * t)])
        T.translation = T.translation + off
        return T


def main(argv=None):
    args = C.parser(PROBLEMS, __doc__.splitlines()[0]).parse_args(argv)
    p = Problem(args.problem, args)
    conf, tasks, model = p.configuration, p.tasks, p.model
    moving_task = p.frames[p.moving]
    n = args.warmup + args.steps
    targets = [p.target((k + 1) * C.DT) for k in range(n)]  # precomputed, untimed
    dump = {int(s) for s in args.dump_steps.split(",") if s.strip()}
    step_ns, target_ns, solve_ns, update_ns = [], [], [], []
    failures: list[str] = []
    info = {"max_track_err_m": 0.0}
    dumped = {}
    vmax = model.velocityLimit
    for k in range(n):
        q_before = conf.q.copy()
        t0 = C.now()
        moving_task.set_target(targets[k])
        t1 = C.now()
        v = pink.solve_ik(conf, tasks, C.DT, solver=SOLVER)
        t2 = C.now()
        q = conf.integrate(v, C.DT)
        conf.update(q)
        t3 = C.now()
        if k >= args.warmup:
            target_ns.append(t1 - t0)
            solve_ns.append(t2 - t1)
            update_ns.append(t3 - t2)
            step_ns.append(t3 - t0)
        tag = f"step {k}"
        C.check(bool(np.all(np.isfinite(v))), f"{tag}: non-finite velocity", failures)
        nj0 = 6 if model.joints[1].shortname() == "JointModelFreeFlyer" else 0
        C.check(bool(np.all(np.abs(v[nj0:]) <= vmax[nj0:] + 1e-9)), f"{tag}: velocity limit", failures)
        qj = q[7:] if nj0 else q
        lo = model.lowerPositionLimit[7:] if nj0 else model.lowerPositionLimit
        hi = model.upperPositionLimit[7:] if nj0 else model.upperPositionLimit
        C.check(bool(np.all(qj >= lo - 1e-9) and np.all(qj <= hi + 1e-9)), f"{tag}: position limit", failures)
        # tracking: after the update the moving frame should be on its target
        err = np.linalg.norm(conf.get_transform_frame_to_world(p.moving).translation
                             - targets[k].translation)
        if k >= args.warmup:
            info["max_track_err_m"] = max(info["max_track_err_m"], float(err))
        if k in dump:
            dumped[str(k)] = {"q": q_before, "v": v, "q_next": q,
                              "target_translation": targets[k].translation}
    C.check(info["max_track_err_m"] < 1e-3, f"tracking error {info['max_track_err_m']:.3g} m >= 1 mm", failures)
    payload = {
        "library": "pink",
        "problem": args.problem,
        "versions": C.versions(pink=dist_version("pin-pink"), qpsolvers=dist_version("qpsolvers"),
                               daqp=dist_version("daqp")),
        "solver": SOLVER,
        "steps": args.steps,
        "warmup": args.warmup,
        "dt": C.DT,
        "sizes": {"nq": model.nq, "nv": model.nv},
        "q_start": p.q_start,
        "timing": {"step": C.stats_us(step_ns), "target": C.stats_us(target_ns),
                   "solve": C.stats_us(solve_ns), "update": C.stats_us(update_ns)},
        "raw_ns": {"step": step_ns, "solve": solve_ns, "update": update_ns},
        "checks": info,
        "solutions": dumped,
    }
    C.finish(args.json, payload, failures)


if __name__ == "__main__":
    main()
