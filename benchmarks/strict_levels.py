"""Strict levels (issue 21 item 2): accuracy on random stacks and the solo12 3-level solver call.

Accuracy: PlanSolver's strict levels on random stacks (tests/test_lexicographic.py's
``random_stack``) against that file's exact lexicographic reference; the worst level error in units
of the issue's tolerance (1e-6 relative + 1e-8). Speed: benchmarks/wbc_problems.py's solo12 balance
in "priority" mode (3 user levels), the solver's ``_call`` timed with the hierarchy (after) and the
per-level DAQP cascade (before) interleaved tick by tick on one state sequence, in one process.

    python benchmarks/strict_levels.py [--stacks 100] [--steps 300]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE / "peers"))
sys.path.insert(0, str(HERE.parent / "tests"))
import _common as C  # noqa: E402
import test_lexicographic as T  # noqa: E402
import wbc_problems as W  # noqa: E402

from wbc.solvers.qp import PlanSolver  # noqa: E402

SPECS = {"8 variables, 4 levels": (((2, 3), (3, 2), (2, 3), (4, 2)), 8),
         "12 variables, 5 levels": (((3, 4), (2, 2), (5, 0), (3, 3), (6, 2)), 12)}


def accuracy(stacks: int) -> None:
    """The worst level error and the statuses per stack kind, back end and regularization."""
    for name, (spec, n) in SPECS.items():
        for backend in ("daqp", "proxsuite"):
            for reg in (0.0, 0.1):
                rng = np.random.default_rng(11)
                solver = PlanSolver(backend, regularization=reg)
                worst, statuses = 0.0, {}
                below = [(np.eye(n), np.zeros(n), np.zeros((0, n)), np.zeros(0), np.zeros(0))] if reg else []
                for _ in range(stacks):
                    levels = T.random_stack(rng, n=n, spec=spec)
                    v_ref = T.values(levels, T.lexicographic(levels + below, n))[1:]
                    x, status, _, _, _ = solver.solve(T.RowsPlan(levels, n))
                    statuses[status] = statuses.get(status, 0) + 1
                    worst = max(worst, T.level_error(T.values(levels, x)[1:], v_ref))
                print(f"{name:24s} {backend:10s} regularization {reg:<4}: worst {worst:.3g}  {statuses}")


def speed(steps: int) -> None:
    """p10 / median / p90 of the solver call, hierarchy vs cascade, interleaved."""
    prob = W.DynProblem("solo12_balance", "priority", "daqp")
    qs, vs = C.state_sequence(prob.robot.model, prob.q0, steps)
    call = PlanSolver._call
    times: dict[str, list[int]] = {"before (cascade)": [], "after (hierarchy)": []}

    def timed(name, f):
        def run(self, backend, plan, ws):
            t0 = time.perf_counter_ns()
            out = f(self, backend, plan, ws)
            times[name].append(time.perf_counter_ns() - t0)
            return out
        return run

    modes = {"after (hierarchy)": timed("after (hierarchy)", call),
             "before (cascade)": timed("before (cascade)", lambda s, b, p, ws: s._cascade(b, p, ws))}
    try:
        for k in range(steps):
            for name in (list(modes) if k % 2 else list(modes)[::-1]):
                PlanSolver._call = modes[name]
                prob.robot.update(qs[k], vs[k])
                prob.id.solve()
    finally:
        PlanSolver._call = call
    for name, ts in times.items():
        a = np.array(ts[20:]) / 1e3
        print(f"{name:18s} p10 {np.percentile(a, 10):6.1f}  median {np.median(a):6.1f}  p90 {np.percentile(a, 90):6.1f} us")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stacks", type=int, default=100)
    ap.add_argument("--steps", type=int, default=300)
    args = ap.parse_args()
    accuracy(args.stacks)
    speed(args.steps)


if __name__ == "__main__":
    main()
