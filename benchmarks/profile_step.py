"""Where the time of one control step goes (issue 6): per-part medians and a cProfile listing.

    python benchmarks/profile_step.py [--steps 300] [--problems solo12_balance:equal,ur5_ik:equal]
                                      [--cprofile] [--top 25]

For each problem (benchmarks/wbc_problems.py, same states as benchmarks/run.py) it times, per step
(perf_counter_ns, medians over the timed steps):

* ``update``   robot.update(q, v) (the Pinocchio pass + caches)
* ``assemble`` formulation.levels() (task rows, contact rows, LevelRows construction)
* ``solve``    HierarchicalQP.solve(levels) and, inside it, each level's ``time_us``
* ``post``     the rest of formulation.solve (tau recovery, result objects)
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
    parts = {"update": [], "assemble": [], "solve": [], "step": []}
    levels: dict[str, list[float]] = {}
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
        L = form.levels(WP.IK_DT) if is_ik else form.levels()
        t4 = time.perf_counter_ns()
        hq = form.solver.solve(L, form.robot.nv if is_ik else form.n_variables())
        t5 = time.perf_counter_ns()
        if k >= warmup:
            parts["step"].append(t1 - t0)
            parts["update"].append(t3 - t2)
            parts["assemble"].append(t4 - t3)
            parts["solve"].append(t5 - t4)
            for rep in hq.levels:
                levels.setdefault(rep.name, []).append(rep.time_us)
        if is_ik:
            q = WP.pin.integrate(r.model, q, res.qdot * WP.IK_DT)
    med = {k: float(np.median(v)) / 1e3 for k, v in parts.items()}
    med["post"] = med["step"] - med["update"] - med["assemble"] - med["solve"]
    lv = {k: float(np.median(v)) for k, v in levels.items()}
    methods = [f"{rep.name}:{rep.method}" for rep in res.levels]
    return {"problem": name, "mode": mode, "parts": med, "levels": lv, "methods": methods}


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
              f"assemble {pr['assemble']:6.1f} solve {pr['solve']:6.1f} post {pr['post']:6.1f} | levels "
              + ", ".join(f"{k} {v:.1f}" for k, v in d["levels"].items())
              + " | " + " ".join(d["methods"]), flush=True)
        if prof is not None:
            s = io.StringIO()
            st = pstats.Stats(prof, stream=s)
            st.sort_stats("tottime").print_stats(a.top)
            print(s.getvalue())


if __name__ == "__main__":
    main()
