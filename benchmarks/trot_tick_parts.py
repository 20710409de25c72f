"""Where the `wbc run trot` tick spends its time, per part (issue 21 item 4: measure).

Runs ``wbc run <stack>`` (``wbc.cli``) in this process with timing wrappers around the parts of a
tick and of the run loop, and prints, per part, the median and the mean over the run's ticks of its
time per tick (us): inclusive (the part with what it calls) and self (without the wrapped parts it
calls). Times are the thread's CPU time (``time.thread_time_ns``): on a machine shared with other
jobs the wall clock counts the time the process waits for a core. Each wrapped call adds the
wrapper's own cost (measured and printed: the ``per call`` line); a part's self time carries the
wrappers of the parts it calls.

    PYTHONPATH=$PWD python benchmarks/trot_tick_parts.py [-- wbc run arguments]
"""

from __future__ import annotations

import inspect
import sys
import time
from collections import defaultdict

import numpy as np

_now = time.thread_time_ns


class PartTimer:
    """Inclusive and self time of wrapped callables, summed per run-loop iteration."""

    def __init__(self):
        self.stack: list[list] = []  # [name, t0, time of wrapped callees, wrapped calls below]
        self.incl: dict[str, int] = defaultdict(int)
        self.below: dict[str, int] = defaultdict(int)  # wrapped calls made inside the part
        self.self_: dict[str, int] = defaultdict(int)
        self.calls: dict[str, int] = defaultdict(int)
        self.rows: list[tuple[dict, dict, dict]] = []

    def wrap(self, name: str, fn):
        timer = self

        def wrapped(*a, **kw):
            st = timer.stack
            fr = [name, _now(), 0, 0]
            st.append(fr)
            try:
                return fn(*a, **kw)
            finally:
                dt = _now() - fr[1]
                st.pop()
                timer.incl[name] += dt
                timer.self_[name] += dt - fr[2]
                timer.calls[name] += 1
                timer.below[name] += fr[3]
                if st:
                    st[-1][2] += dt
                    st[-1][3] += 1 + fr[3]

        wrapped.__wrapped__ = fn
        return wrapped

    def flush(self) -> None:
        """End one iteration: its sums become a row."""
        self.rows.append((dict(self.incl), dict(self.self_), dict(self.calls), dict(self.below)))
        self.incl.clear()
        self.below.clear()
        self.self_.clear()
        self.calls.clear()


def install(timer: PartTimer) -> None:
    """Wrap the parts of a tick and of the run loop (class attributes and module-level names)."""
    import wbc.formulations.base as fb
    import wbc.kernel as kn
    import wbc.plan as pl
    from wbc.controller import WholeBodyController
    from wbc.formulations.inverse_dynamics import InverseDynamics
    from wbc.gaits.command import BaseReference
    from wbc.gaits.scheduler import GaitScheduler
    from wbc.gaits.swing import SwingTrajectory
    from wbc.quadruped_control import LocomotionController
    from wbc.model.robot import RobotModel
    from wbc.plants.mujoco_plant import MujocoPlant
    from wbc.solvers.qp import PlanSolver
    from wbc.stack import Stack

    methods = [
        (LocomotionController, "compute", "tick (LocomotionController.compute)"),
        (RobotModel, "update", "robot.update"),
        (LocomotionController, "plan", "plan (gait, swing, footholds)"),
        (GaitScheduler, "update", "plan: GaitScheduler.update"),
        (GaitScheduler, "ramp_weight", "plan: GaitScheduler.ramp_weight"),
        (BaseReference, "step", "plan: BaseReference.step"),
        (LocomotionController, "_base_target", "plan: _base_target"),
        (LocomotionController, "_foothold", "plan: _foothold (Raibert)"),
        (SwingTrajectory, "evaluate", "plan: SwingTrajectory.evaluate"),
        (SwingTrajectory, "reset", "plan: SwingTrajectory.reset"),
        (SwingTrajectory, "retarget", "plan: SwingTrajectory.retarget"),
        (Stack, "add", "plan: Stack.add"),
        (Stack, "remove", "plan: Stack.remove"),
        (InverseDynamics, "set_contacts", "plan: set_contacts"),
        (WholeBodyController, "compute", "controller.compute"),
        (fb.Formulation, "solve", "formulation.solve"),
        (fb.Formulation, "ensure_plan", "solve: ensure_plan"),
        (PlanSolver, "solve", "solve: QP (PlanSolver.solve)"),
        (MujocoPlant, "step", "loop: plant.step"),
        (MujocoPlant, "state", "loop: plant.state"),
        (MujocoPlant, "foot_in_contact", "loop: plant.foot_in_contact"),
        (MujocoPlant, "contact_forces", "loop: plant.contact_forces"),
    ]
    for cls, attr, name in methods:
        static = isinstance(inspect.getattr_static(cls, attr), staticmethod)
        w = timer.wrap(name, getattr(cls, attr))
        setattr(cls, attr, staticmethod(w) if static else w)
    fb.fill = timer.wrap("solve: plan.fill", fb.fill)
    fb.check_finite = timer.wrap("solve: check_finite", fb.check_finite)
    pl._sync_task = timer.wrap("fill: _sync_task (targets, gains)", pl._sync_task)
    for obj in vars(kn).values():
        if isinstance(obj, type) and "fill" in vars(obj):
            obj.fill = timer.wrap("fill: kernel.fill", obj.fill)


def wrapper_cost() -> float:
    """us added by one wrapped call (a no-op wrapped, minus the no-op)."""
    t = PartTimer()
    f = t.wrap("x", lambda: None)
    g = lambda: None  # noqa: E731
    n = 20000
    a = _now()
    for _ in range(n):
        f()
    b = _now()
    for _ in range(n):
        g()
    c = _now()
    return ((b - a) - (c - b)) / n / 1e3


def main(argv: list[str]) -> None:
    import wbc.cli

    timer = PartTimer()
    install(timer)
    from wbc.plants.mujoco_plant import MujocoPlant

    state = MujocoPlant.state
    it = "iteration (whole run loop)"

    def state_iteration(self, *a, **kw):  # an iteration of the run loop starts at plant.state()
        st = timer.stack
        if st and st[0][0] == it:
            fr = st.pop(0)
            dt = _now() - fr[1]
            timer.incl[it] += dt
            timer.self_[it] += dt - fr[2]
            timer.below[it] += fr[3]
            timer.flush()
        st.append([it, _now(), 0, 0])
        return state(self, *a, **kw)

    MujocoPlant.state = state_iteration
    args = argv or ["run", "trot", "--duration", "2", "--out", "/tmp/h7"]
    try:
        wbc.cli.main(args)
    except SystemExit:
        pass
    rows = [r for r in timer.rows if "tick (LocomotionController.compute)" in r[2]][1:]  # (the first compiles)
    names = sorted({k for r in rows for k in r[0]}, key=lambda k: -np.mean([r[0].get(k, 0) for r in rows]))
    c = wrapper_cost()
    print(f"\n{len(rows)} ticks; one wrapped call costs {c:.2f} us (CPU time); 'net' is the inclusive time"
          " less that cost times the wrapped calls made inside the part")
    print(f"{'part':44s} {'net med':>9s} {'net mean':>9s} {'self med':>9s} {'self mean':>9s} {'calls':>6s}")
    for k in names:
        inc = np.array([r[0].get(k, 0) / 1e3 - c * r[3].get(k, 0) for r in rows])
        sf = np.array([r[1].get(k, r[0].get(k, 0)) for r in rows]) / 1e3
        calls = np.mean([r[2].get(k, 1 if k in r[0] else 0) for r in rows])
        print(f"{k:44s} {np.median(inc):9.1f} {inc.mean():9.1f} {np.median(sf):9.1f} {sf.mean():9.1f} {calls:6.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
