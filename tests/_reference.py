"""References the closed-loop tests check wbc against, computed without wbc's own rows or limits.

* :func:`torque_limits`: a robot's actuated-joint torque limits read from its profile file
  (robots/<name>.toml, ``[limits] torque``) with Python's own TOML reader, else from the Pinocchio
  model's ``effortLimit`` (the URDF's / MJCF's numbers), not from ``robot.tau_limit``;
* :func:`cone_excess`: how far a contact force lies outside the Coulomb cone |f_t| <= mu f_n of a
  normal the test computes;
* :class:`ControllerTape`: every :class:`~wbc.controller.ControlOutput` a block of code produced
  (the QP's torques before the clip, the status, the clipped joints), whichever runner built the
  controller.
"""

from __future__ import annotations

import contextlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"


def torque_limits(robot) -> np.ndarray:
    """(na,) N m: ``[limits] torque`` of robots/<robot.name>.toml (one value or one per joint) when it
    has one, else the Pinocchio model's effortLimit of the actuated joints."""
    path = ROBOTS_DIR / f"{robot.name}.toml"
    if path.exists():
        lim = tomllib.loads(path.read_text()).get("limits", {}).get("torque")
        if lim is not None:
            return np.broadcast_to(np.asarray(lim, dtype=float), (robot.na,)).copy()
    m = robot.model
    return np.asarray(m.effortLimit[m.nv - robot.na:], dtype=float).copy()


def cone_excess(f, normal, mu: float) -> float:
    """|f_t| - mu f_n (N) for a force f (3,) and a unit normal: > 0 outside the Coulomb cone."""
    f = np.asarray(f, dtype=float)
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    fn = float(f @ n)
    return float(np.linalg.norm(f - fn * n)) - mu * fn


@dataclass
class ControllerTape:
    """What every WholeBodyController.compute returned inside :func:`tape` (in call order)."""

    tau_qp: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    status: list = field(default_factory=list)
    message: list = field(default_factory=list)
    n_clipped: list = field(default_factory=list)
    forces: list = field(default_factory=list)

    def count(self, status: str) -> int:
        return sum(s == status for s in self.status)

    @property
    def clipped_ticks(self) -> int:
        """Ticks on which the controller clipped at least one joint's torque."""
        return sum(n > 0 for n in self.n_clipped)

    def tau_qp_ratio(self, limit: np.ndarray) -> float:
        """max over the ticks that commanded the QP's torques of max_j |tau_qp_j| / limit_j."""
        r = [float(np.max(np.abs(t) / limit)) for t, s in zip(self.tau_qp, self.status) if s != "failed"]
        return max(r, default=0.0)

    def over_limit(self, limit: np.ndarray, *, solved_only: bool = False, tol: float = 1e-5) -> int:
        """Ticks that commanded the QP's torques with one beyond ``limit`` by more than ``tol`` (N m,
        the solvers' hard-row tolerance); ``solved_only``: only those whose status says "solved"
        (each such tick hid a clip)."""
        return sum(bool(np.any(np.abs(t) > limit + tol)) and (s == "solved" if solved_only else s != "failed")
                   for t, s in zip(self.tau_qp, self.status))


@contextlib.contextmanager
def tape():
    """Record every WholeBodyController.compute output in the block (the runners build their own
    controllers, so the recording is on the class)."""
    from wbc.controller import WholeBodyController

    rec, orig = ControllerTape(), WholeBodyController.compute

    def compute(self, *args, **kwargs):
        out = orig(self, *args, **kwargs)
        rec.tau_qp.append(np.array(out.tau_qp, dtype=float))
        rec.tau.append(np.array(out.tau, dtype=float))
        rec.status.append(out.status)
        rec.message.append(out.message)
        rec.n_clipped.append(out.n_clipped)
        rec.forces.append({k: np.array(v, dtype=float) for k, v in out.forces.items()})
        return out

    WholeBodyController.compute = compute
    try:
        yield rec
    finally:
        WholeBodyController.compute = orig


def check_random_configuration(robot) -> None:
    """Shapes, normalisation and limits, checked joint by joint on Pinocchio's model."""
    pm = robot.model
    nbq = 7 if robot.floating_base else 0
    assert robot.q_lower.shape == robot.q_upper.shape == (robot.nq - nbq,)
    assert robot.v_limit.shape == robot.tau_limit.shape == (robot.na,)
    rng = np.random.default_rng(0)
    for scale in (1.0, 0.3):
        q = robot.random_configuration(rng, scale)
        assert q.shape == (robot.nq,) and np.all(np.isfinite(q))
        assert pin.isNormalized(pm, q, 1e-12), robot.name
        for jm in pm.joints[1:]:
            if jm.nq == 1:
                lo, hi = pm.lowerPositionLimit[jm.idx_q], pm.upperPositionLimit[jm.idx_q]
                assert lo - 1e-12 <= q[jm.idx_q] <= hi + 1e-12 or not np.isfinite(lo + hi), robot.name
        robot.update(q, np.zeros(robot.nv))  # a state the model accepts
