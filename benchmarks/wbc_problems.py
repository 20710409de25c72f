"""The peer benchmark problems (benchmarks/peers/README.md) solved with wbc.

Same robot files (plain URDF + free flyer, armature 0, loaded through
``_venvs.robot_files``), same q0 (SRDF "standing" / "half_sitting"), same
state sequence (``peers/_common.state_sequence``: q_k = integrate(q0,
0.01 sin(2 pi k dt) c), v_k = 0.01 2 pi cos(2 pi k dt) c), same contacts, gains
(Kd = 2 sqrt(Kp)) and weights as ``peers/tsid_bench.py`` / ``pink_bench.py``.

Modes (dynamics problems):

* ``equal``: one user level holding every motion task with TSID's weights
  (CoM 1, orientation 1, swing 1, posture 1e-3) + force regularisation 1e-5:
  the same QP as TSID's weighted level 1.
* ``priority``: three user levels, ``[CoM, swing] > [orientation] >
  [posture + force regularisation]`` (strict priorities, weights inside a
  level as above).

wbc always adds its two hard levels in front (``physics``: dynamics and
contact motion rows; ``limits``: friction, normal-force and torque bounds).

Friction: wbc's 4-face pyramid is *inscribed* in the cone (faces at
mu cos(pi/4)); TSID's is the circumscribing |f_x|, |f_y| <= mu f_z.  The
contacts are built with ``mu_wbc = mu / cos(pi/4)``, meant to make both pyramids
the same set.  Caveat found here: wbc's ``friction_pyramid(mu, 4, n)`` puts the face
normals on the diagonals (``|f_x| + |f_y| <= mu_wbc cos(pi/4) f_n``), so the result is
TSID's box rotated by 45 deg; the checks below use TSID's box and flag the
difference when friction saturates (talos_balance, priority mode).

Differences that remain (documented, not hidden):

* Contact6D (talos): wbc's motion rows have no Kp term (Kd only), and the force
  regularisation is on the 12 corner forces, TSID's on the 6D wrench.  At
  step 0 the position error is 0, so only the regularisation differs.
* TSID's orientation task works in the local frame, wbc's in the world frame;
  with a uniform weight and full angular mask the cost is the same norm.

Timing: ``perf_counter_ns`` around ``robot.update(q, v)`` + ``solve()``
(+ for IK the integration ``q += v dt`` is outside).  Constraint checks
(dynamics residual with a separate pinocchio Data, friction pyramid, normal
force bounds, torque bounds) run at every step, outside the timed region.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE / "peers"))
sys.path.insert(0, str(HERE.parent))
import _common as C  # noqa: E402  (peers/_common.py: state sequence, stats)
import _venvs  # noqa: E402

import wbc  # noqa: E402
from wbc.formulations import IKSolver  # noqa: E402
from wbc.formulations.inverse_dynamics import InverseDynamics  # noqa: E402
from wbc.stack import Stack  # noqa: E402
from wbc.tasks import ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, PostureTask  # noqa: E402
from wbc.tasks.contact import Contact6D, PointContact  # noqa: E402

DYN_PROBLEMS = ["solo12_balance", "solo12_balance_tau", "solo12_trot", "talos_balance"]
IK_PROBLEMS = ["ur5_ik", "solo12_ik"]
PROBLEMS = DYN_PROBLEMS + IK_PROBLEMS
ROBOT_OF = {"solo12_balance": "solo12", "solo12_balance_tau": "solo12", "solo12_trot": "solo12",
            "talos_balance": "talos", "ur5_ik": "ur5", "solo12_ik": "solo12"}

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
TALOS_MU, TALOS_FMIN, TALOS_FMAX = 0.3, 0.0, 1000.0
PYR = math.cos(math.pi / 4)  # wbc inscribed 4-face pyramid: faces at mu cos(pi/4)
IK_DT = 1e-3


def kd(kp: float) -> float:
    return 2.0 * math.sqrt(kp)


def load(robot_name: str):
    f = _venvs.robot_files(robot_name)
    fb = robot_name != "ur5"
    robot = wbc.load_robot(f["urdf"], floating_base=fb, package_dirs=f["package_dirs"])
    ref = {"solo12": "standing", "talos": "half_sitting"}.get(robot_name)
    if ref:
        q0 = C.reference_configuration(robot.model, f["srdf"], ref)
    else:
        q0 = np.array([0.0, -1.0, 1.0, -1.57, -1.57, 0.0])
    return robot, q0


# ----------------------------------------------------------------------------- dynamics
class DynProblem:
    def __init__(self, name: str, mode: str, backend: str, n_levels: int | None = None):
        if mode not in ("equal", "priority", "levels"):
            raise ValueError(mode)
        self.name, self.mode, self.backend = name, mode, backend
        self.robot, self.q0 = r, q0 = load(ROBOT_OF[name])
        r.update(q0, np.zeros(r.nv))
        self.tau_max = None
        contacts = []
        if name.startswith("solo12"):
            feet = ["FL_FOOT", "HR_FOOT"] if name == "solo12_trot" else SOLO_FEET
            self.mu, self.fmin, self.fmax = SOLO_MU, SOLO_FMIN, SOLO_FMAX
            for fr in feet:
                c = PointContact(fr, r, mu=SOLO_MU / PYR, f_min=SOLO_FMIN, f_max=SOLO_FMAX,
                                 kp=KP_CONTACT, kd=kd(KP_CONTACT), reg_weight=W_FORCE_REG)
                c.set_anchor_from_robot(r)
                contacts.append(c)
            ori_frame = "base_link"
        else:
            self.mu, self.fmin, self.fmax = TALOS_MU, TALOS_FMIN, TALOS_FMAX
            for fr in TALOS_SOLES:
                # wbc's f_max is the sole total (f_max/4 per corner); TSID's is per vertex
                c = Contact6D(fr, r, mu=TALOS_MU / PYR, lxp=0.1, lxn=0.11, lyp=0.069, lyn=0.069,
                              f_min=4 * TALOS_FMIN, f_max=4 * TALOS_FMAX,
                              kd=kd(KP_CONTACT), reg_weight=W_FORCE_REG)  # (a sole takes no kp)
                c.set_anchor_from_robot(r)
                contacts.append(c)
            ori_frame = "torso_2_link"
        self.contacts = contacts
        com = ComTask(r, kp=KP_COM, weight=W_COM)
        com.set_target_from_robot(r)
        ori = FrameOrientationTask(ori_frame, r, kp=KP_ORI, weight=W_ORI)
        ori.set_target_from_robot(r)
        post = PostureTask(r, kp=KP_POSTURE, weight=W_POSTURE)
        post.set_target(q0[7:])
        swing = []
        if name == "solo12_trot":
            for fr in ["FR_FOOT", "HL_FOOT"]:
                t = FramePositionTask(fr, r, kp=KP_SWING, weight=W_SWING)
                t.set_target(r.frame_position(fr) + np.array([0.0, 0.0, SWING_DZ]))
                swing.append(t)
        if mode == "equal":
            levels = [[com, ori] + swing + [post]]
        elif mode == "priority":
            levels = [[com] + swing, [ori], [post]]
        else:  # "levels": n_levels user levels for the scaling study
            items = [com] + swing + [ori, post]
            n_levels = max(1, min(int(n_levels or 1), 5))
            levels = [[] for _ in range(n_levels)]
            # spread the tasks over the levels; extra levels get a copy-free split of the posture
            if n_levels <= len(items):
                for i, t in enumerate(items):
                    levels[min(i, n_levels - 1)].append(t)
            else:
                for i, t in enumerate(items):
                    levels[i].append(t)
                na = r.na
                joints = list(r.model.names)[2:]
                post.__init__(r, kp=KP_POSTURE, weight=W_POSTURE, joints=joints[: na // 2], name="posture_a")
                post.set_target(q0[7:][: na // 2])
                rest = len(items)
                extra = n_levels - rest
                chunks = np.array_split(np.arange(na // 2, na), extra)
                for li, ch in enumerate(chunks):
                    pt = PostureTask(r, kp=KP_POSTURE, weight=W_POSTURE,
                                     joints=[joints[i] for i in ch], name=f"posture_{li}")
                    pt.set_target(q0[7:][ch])
                    levels[rest + li].append(pt)
            levels = [lv for lv in levels if lv]
        self.stack = Stack(levels)
        if name == "solo12_balance_tau":
            self.tau_max = SOLO_TAU_MAX
            r.tau_limit[:] = SOLO_TAU_MAX
        self.id = InverseDynamics(r, self.stack, contacts, backend=backend, eliminate_tau=True,
                                  torque_limits=self.tau_max is not None)
        self.check_data = r.model.createData()

    def check(self, q, v, res, info: dict, failures: list, k: int):
        m, d = self.robot.model, self.check_data
        tag = f"step {k}"
        if not res.ok:
            failures.append(f"{tag}: status {res.status}: {res.message}")
        vals = np.concatenate([res.udot, res.tau] + list(res.forces.values()))
        if not np.all(np.isfinite(vals)):
            failures.append(f"{tag}: non-finite solution")
            return
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(m, d, q, v)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        rhs = M @ res.udot + h
        rhs[6:] -= res.tau
        worst = 0.0
        for c in self.contacts:
            f = res.forces[c.name]
            J = pin.getFrameJacobian(m, d, c.frame_id, pin.LOCAL_WORLD_ALIGNED)
            if isinstance(c, PointContact):
                rhs -= J[:3].T @ f
                pts = [(f, np.eye(3))]
            else:
                R = d.oMf[c.frame_id].rotation
                for i, cc in enumerate(c.corners):
                    rr = R @ cc
                    Jc = J[:3] - pin.skew(rr) @ J[3:]
                    rhs -= Jc.T @ f[3 * i:3 * i + 3]
                pts = [(f[3 * i:3 * i + 3], R) for i in range(4)]
            for fw, R in pts:
                fl = R.T @ fw  # in the contact frame (normal = z)
                fn, ft = fl[2], max(abs(fl[0]), abs(fl[1]))
                fmax = self.fmax
                if not (self.fmin - 1e-6 <= fn <= fmax + 1e-6):
                    failures.append(f"{tag}: {c.frame} f_n={fn:.4g} out of bounds")
                if ft > self.mu * fn + 1e-6:
                    failures.append(f"{tag}: {c.frame} outside friction pyramid")
                worst = max(worst, ft / max(fn, 1e-12))
        resid = float(np.max(np.abs(rhs)))
        info["max_dynamics_residual"] = max(info.get("max_dynamics_residual", 0.0), resid)
        info["max_ft_over_fn"] = max(info.get("max_ft_over_fn", 0.0), worst)
        if resid > 1e-6 * max(1.0, float(np.max(np.abs(h)))):
            failures.append(f"{tag}: dynamics residual {resid:.3g}")
        if self.tau_max is not None:
            info["max_abs_tau"] = max(info.get("max_abs_tau", 0.0), float(np.max(np.abs(res.tau))))
            if float(np.max(np.abs(res.tau))) > self.tau_max + 1e-6:
                failures.append(f"{tag}: |tau| > {self.tau_max}")

    def run(self, steps: int, warmup: int) -> dict:
        r = self.robot
        n = warmup + steps
        qs, vs = C.state_sequence(r.model, self.q0, n)
        step_ns, failures, info = [], [], {}
        level_us: dict[str, list[float]] = {}
        first = None
        for k in range(n):
            q, v = qs[k], vs[k]
            t0 = time.perf_counter_ns()
            r.update(q, v)
            res = self.id.solve()
            t1 = time.perf_counter_ns()
            if k >= warmup:
                step_ns.append(t1 - t0)
                for part, us in (("fill", res.fill_us), ("solve", res.solve_us)):
                    level_us.setdefault(part, []).append(us)
            self.check(q, v, res, info, failures, k)
            if k == 0:
                first = {"udot": res.udot.copy(), "tau": res.tau.copy(),
                         "forces": {c.frame: res.forces[c.name].copy() for c in self.contacts}}
        return _result("wbc", self, step_ns, level_us, info, failures, first)


# ----------------------------------------------------------------------------- IK
class IKProblem:
    """Closed-loop differential IK like pink_bench: target at t=(k+1) dt, solve, q += v dt.

    Pink's cost ``1/2 ||cost (J v dt + e)||^2`` is wbc's weight cost^2 on rows
    ``J v = e / dt`` (gain 1/dt).  Limits: wbc's joint position (through dt)
    and velocity limits as a hard level (Pink: configuration gain 0.5 + URDF
    velocity limits -- not identical).
    """

    def __init__(self, name: str, mode: str, backend: str):
        self.name, self.mode, self.backend = name, mode, backend
        self.robot, self.q0 = r, q0 = load(ROBOT_OF[name])
        r.update(q0, np.zeros(r.nv))
        g = 1.0 / IK_DT
        self.moving = []
        post = PostureTask(r, gain=g, weight=1e-3 ** 2)
        post.set_target(q0[7:] if r.floating_base else q0)
        if name == "ur5_ik":
            t = FramePoseTask("tool0", r, gain=g, weight=1.0)
            t.set_target_from_robot(r)
            self.T0 = r.frame_placement("tool0").copy()
            self.moving = [t]
            main = [t]
        else:
            t = FramePoseTask("base_link", r, gain=g, weight=1.0)
            t.set_target_from_robot(r)
            self.T0 = r.frame_placement("base_link").copy()
            self.moving = [t]
            feet = []
            for fr in SOLO_FEET:
                ft = FramePositionTask(fr, r, gain=g, weight=1.0)
                ft.set_target_from_robot(r)
                feet.append(ft)
            main = feet + [t]
        levels = [main + [post]] if mode == "equal" else [main, [post]]
        self.stack = Stack(levels)
        self.ik = IKSolver(r, self.stack, backend=backend, damping=0.0)
        self.contacts = []

    def target(self, t: float) -> pin.SE3:
        T = self.T0.copy()
        if self.name == "ur5_ik":
            T.translation = T.translation + 0.05 * np.array([0.0, math.sin(2 * math.pi * t),
                                                              1 - math.cos(2 * math.pi * t)])
        else:
            T.translation = T.translation + np.array([0.0, 0.0, 0.02 * math.sin(2 * math.pi * t)])
        return T

    def run(self, steps: int, warmup: int) -> dict:
        r = self.robot
        q = self.q0.copy()
        v0 = np.zeros(r.nv)
        step_ns, failures, info = [], [], {}
        level_us: dict[str, list[float]] = {}
        first = None
        task = self.moving[0]
        for k in range(warmup + steps):
            task.set_target(self.target((k + 1) * IK_DT))
            t0 = time.perf_counter_ns()
            r.update(q, v0)
            res = self.ik.solve(IK_DT)
            t1 = time.perf_counter_ns()
            if k >= warmup:
                step_ns.append(t1 - t0)
                for part, us in (("fill", res.fill_us), ("solve", res.solve_us)):
                    level_us.setdefault(part, []).append(us)
            qd = res.qdot
            if not res.ok or not np.all(np.isfinite(qd)):
                failures.append(f"step {k}: IK failed ({res.status}: {res.message})")
                break
            q = pin.integrate(r.model, q, qd * IK_DT)
            # checks outside the timing: limits and tracking error of the moving task
            jq = q[7:] if r.floating_base else q
            if np.any(jq < r.q_lower - 1e-6) or np.any(jq > r.q_upper + 1e-6):
                failures.append(f"step {k}: joint position limit")
            qa = qd[r.nb:]
            if np.any(np.abs(qa) > r.v_limit + 1e-6):
                failures.append(f"step {k}: joint velocity limit")
            d = r.model.createData()
            pin.framesForwardKinematics(r.model, d, q)
            err = float(np.linalg.norm(d.oMf[task.frame_id].translation - task.target.translation))
            info["max_tracking_err_m"] = max(info.get("max_tracking_err_m", 0.0), err)
            if k > 10 and err > 1e-3:
                failures.append(f"step {k}: tracking error {err:.3g} m")
            if k == 0:
                first = {"qdot": qd.copy()}
        return _result("wbc", self, step_ns, level_us, info, failures, first)


def _result(lib, p, step_ns, level_us, info, failures, first) -> dict:
    return {
        "library": lib,
        "problem": p.name,
        "mode": p.mode,
        "backend": p.backend,
        "timing": {"step": C.stats_us(step_ns)},
        "raw_ns": {"step": list(map(int, step_ns))},
        "levels_us": {k: float(np.median(v)) for k, v in level_us.items()},
        "checks": info,
        "failures": failures[:20],
        "n_failures": len(failures),
        "sane": not failures,
        "first": first,
    }


def make(name: str, mode: str, backend: str = "daqp", **kw):
    if name in IK_PROBLEMS:
        return IKProblem(name, mode, backend)
    return DynProblem(name, mode, backend, **kw)


def run_problem(name: str, mode: str = "equal", backend: str = "daqp", steps: int = 300,
                warmup: int = 50, **kw) -> dict:
    return make(name, mode, backend, **kw).run(steps, warmup)


if __name__ == "__main__":  # quick manual check
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("problem", choices=PROBLEMS)
    ap.add_argument("--mode", default="equal")
    ap.add_argument("--backend", default="daqp")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--warmup", type=int, default=20)
    a = ap.parse_args()
    d = run_problem(a.problem, a.mode, a.backend, a.steps, a.warmup)
    print(d["timing"]["step"], d["levels_us"], d["checks"], d["failures"][:5])
