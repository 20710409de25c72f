"""Time the task reference setters (issue 21 item 3): ``set_target``, reference derivatives, gains.

Each case is timed with :func:`timeit.repeat` (``--repeat`` batches of ``--number`` calls; the
default 100 x 1000 is 10^5 calls); the figures are the median and the 90th percentile of the
batches' per-call means, in microseconds of the thread's CPU time (``time.thread_time``: on a
machine shared with other jobs, wall time counts the time the process waits for a core). The
setters are called with the shapes and types the tasks were built for (ndarrays of float64, a
pinocchio.SE3): the steady state of a control loop.

Run it against any tree (``PYTHONPATH=<tree> python benchmarks/target_setters.py``); ``--against
<other tree>`` runs both trees in alternating child processes (``--rounds`` each) and prints one
table, so that the two are measured on the same machine at the same time (per tree and case, the
smaller of the rounds' medians and of their p90s).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import timeit

import numpy as np


def cases() -> dict[str, tuple]:
    """{case name: (callable, ...)} on solo12: each callable is one setter call."""
    import pinocchio as pin

    import wbc
    from wbc.tasks import (ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, MomentumTask,
                           PostureTask)

    r = wbc.load_robot("solo12")
    foot, base = r.profile.feet[0], r.profile.base_frame
    com = ComTask(r)
    pose = FramePoseTask(base, r)
    pos = FramePositionTask(foot, r)
    ori = FrameOrientationTask(base, r)
    post = PostureTask(r)
    mom = MomentumTask(r)
    p3, v3, a3 = np.array([0.01, 0.02, 0.3]), np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.2, 0.0])
    v6, a6 = np.r_[v3, 0.0, 0.0, 0.1], np.r_[a3, 0.0, 0.0, 0.0]
    R = pin.rpy.rpyToMatrix(0.1, -0.05, 0.3)
    T = pin.SE3(R, p3)
    T4 = T.homogeneous.copy()
    qj = r.profile.nominal_joints.copy()
    h6 = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.02])
    g3 = np.array([50.0, 60.0, 70.0])
    pl = p3.tolist()

    def setter(task, attr, value):
        return lambda: setattr(task, attr, value)

    return {
        "ComTask.set_target(p)": lambda: com.set_target(p3),
        "ComTask.set_target(p, v, a)": lambda: com.set_target(p3, v3, a3),
        "ComTask.set_target(list)": lambda: com.set_target(pl),
        "FramePoseTask.set_target(SE3)": lambda: pose.set_target(T),
        "FramePoseTask.set_target(SE3, v, a)": lambda: pose.set_target(T, v6, a6),
        "FramePoseTask.set_target(4x4)": lambda: pose.set_target(T4),
        "FramePositionTask.set_target(p)": lambda: pos.set_target(p3),
        "FrameOrientationTask.set_target(R)": lambda: ori.set_target(R),
        "PostureTask.set_target(q12)": lambda: post.set_target(qj),
        "set_reference_derivatives(v, a) [com]": lambda: com.set_reference_derivatives(v3, a3),
        "MomentumTask.set_target(h)": lambda: mom.set_target(h6),
        "MomentumTask.set_target(h, rate)": lambda: mom.set_target(h6, h6),
        "task.kp = 50.0 [com]": setter(com, "kp", 50.0),
        "task.kp = vector(3) [com]": setter(com, "kp", g3),
        "task.kd = 10.0 [com]": setter(com, "kd", 10.0),
        "task.weight = 2.0 [com]": setter(com, "weight", 2.0),
        "task.gain = 1.0 [com]": setter(com, "gain", 1.0),
    }


def measure(number: int, repeat: int) -> dict[str, list[float]]:
    """{case: [median us, p90 us]} of ``repeat`` batches of ``number`` calls each."""
    out = {}
    for name, fn in cases().items():
        fn()  # the first call (full checks) is not timed: the steady state is
        per_call = np.array(timeit.repeat(fn, number=number, repeat=repeat, timer=time.thread_time)) / number * 1e6
        out[name] = [float(np.median(per_call)), float(np.percentile(per_call, 90))]
    return out


def _child(tree: str, number: int, repeat: int) -> dict[str, list[float]]:
    env = {**os.environ, "PYTHONPATH": tree}
    cmd = [sys.executable, os.path.abspath(__file__), "--number", str(number), "--repeat", str(repeat), "--json"]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(res.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--number", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=100)
    ap.add_argument("--against", help="another tree (e.g. /work/main): time both, alternating")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if not a.against:
        res = measure(a.number, a.repeat)
        if a.json:
            print(json.dumps(res))
        else:
            for k, (med, p90) in res.items():
                print(f"{k:42s} {med:8.2f} {p90:8.2f}")
        return
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    runs: dict[str, list[dict]] = {a.against: [], here: []}
    for _ in range(a.rounds):
        for tree in runs:
            runs[tree].append(_child(tree, a.number, a.repeat))
    print(f"| setter | before ({a.against}) median / p90 us | after (this tree) median / p90 us |")
    print("|---|---|---|")
    for k in runs[here][0]:
        b = [min(r[k][i] for r in runs[a.against]) for i in (0, 1)]
        f = [min(r[k][i] for r in runs[here]) for i in (0, 1)]
        print(f"| `{k}` | {b[0]:.2f} / {b[1]:.2f} | {f[0]:.2f} / {f[1]:.2f} |")


if __name__ == "__main__":
    main()
