"""Where the time of one control step goes: per-part medians and a cProfile listing.

    python benchmarks/profile_step.py [--steps 300] [--problems solo12_balance:equal,ur5_ik:equal]
                                      [--cprofile] [--top 25]

For each problem (benchmarks/wbc_problems.py, same states as benchmarks/run.py) it times, per step
(perf_counter_ns, medians over the timed steps):

* ``update``   robot.update(q, v) (the Pinocchio pass + caches)
* ``fill``     the plan's fill (wbc/plan.py: frame gather, task and physics rows) + the row check
* ``solve``    the solver call(s) (wbc/solvers/qp.py) and the hard-row check
* ``post``     the rest of formulation.solve (named blocks, tau recovery, the Solution)
* ``diag``     reading ``Solution.levels`` (the diagnostics, computed on first read)
* ``step``     update + formulation.solve() as the benchmark times it

``--cprofile`` adds a function-level profile of the same steps (cumulative and own time).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import wbc_problems as WP  # noqa: E402

DEFAULT = "solo12_balance:equal,solo12_balance:priority,solo12_trot:equal,ur5_ik:equal,solo12_ik:equal"


def _states(p, n):
    if isinstance(p, WP.IKProblem):
        return None
    return WP.C.state_sequence(p.robot.model, p.q0, n)


def profile(name: str, mode: str, steps: int, warmup: int, backend: str = "daqp", prof=None) -> dict:
    p = WP.make(name, mode, backend)
    r = p.robot
    n = steps + warmup
    is_ik = isinstance(p, WP.IKProblem)
    form = p.ik if is_ik else p.id
    qs, vs = (None, None) if is_ik else _states(p, n)
    q = p.q0.copy()
    v0 = np.zeros(r.nv)
    parts = {"update": [], "fill": [], "solve": [], "diag": [], "step": []}
    for k in range(n):
        if is_ik:
            p.moving[0].set_target(p.target((k + 1) * WP.IK_DT))
            qk, vk = q, v0
        else:
            qk, vk = qs[k], vs[k]
        # 1) the step as the benchmark times it
        if prof is not None and k >= warmup:
            prof.enable()
        t0 = time.perf_counter_ns()
        r.update(qk, vk)
        res = form.solve(WP.IK_DT) if is_ik else form.solve()
        t1 = time.perf_counter_ns()
        if prof is not None and k >= warmup:
            prof.disable()
        # 2) the same step in parts (the solver is warm either way)
        t2 = time.perf_counter_ns()
        r.update(qk, vk)
        t3 = time.perf_counter_ns()
        res2 = form.solve(WP.IK_DT) if is_ik else form.solve()
        t4 = time.perf_counter_ns()
        _ = res2.levels
        t5 = time.perf_counter_ns()
        if k >= warmup:
            parts["step"].append(t1 - t0)
            parts["update"].append(t3 - t2)
            parts["fill"].append(res2.fill_us * 1e3)
            parts["solve"].append(res2.solve_us * 1e3)
            parts["diag"].append(t5 - t4)
        if is_ik:
            q = WP.pin.integrate(r.model, q, res.qdot * WP.IK_DT)
    med = {k: float(np.median(v)) / 1e3 for k, v in parts.items()}
    med["post"] = med["step"] - med["update"] - med["fill"] - med["solve"]
    return {"problem": name, "mode": mode, "parts": med, "status": res.status}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=30)
    ap.add_argument("--problems", default=DEFAULT, help="comma-separated problem:mode")
    ap.add_argument("--backend", default="daqp")
    ap.add_argument("--cprofile", action="store_true")
    ap.add_argument("--top", type=int, default=25)
    a = ap.parse_args(argv)
    for item in a.problems.split(","):
        name, _, mode = item.partition(":")
        prof = cProfile.Profile() if a.cprofile else None
        d = profile(name, mode or "equal", a.steps, a.warmup, a.backend, prof)
        pr = d["parts"]
        print(f"{name:16s} {d['mode']:8s} step {pr['step']:7.1f} us | update {pr['update']:6.1f} "
              f"fill {pr['fill']:6.1f} solve {pr['solve']:6.1f} post {pr['post']:6.1f} | diagnostics read "
              f"{pr['diag']:6.1f} | {d['status']}", flush=True)
        if prof is not None:
            s = io.StringIO()
            st = pstats.Stats(prof, stream=s)
            st.sort_stats("tottime").print_stats(a.top)
            print(s.getvalue())


if __name__ == "__main__":
    main()
