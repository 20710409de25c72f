"""Mobile manipulator: a nonholonomic planar base (x, y, theta) carrying an arm, through IDK.

Model (:func:`build_mobile_manipulator`): prismatic x -> prismatic y -> revolute z (world-frame base
velocities, docs/theory.md §12.1) then an arm appended with ``pinocchio.appendModel`` at the base's yaw
frame (ur5 from example-robot-data, or a 3-link planar-vertical arm built here), plus a box for the
base in the visual model.

Control (:class:`MobileManipulatorIK`): the no-slip Pfaffian constraint ``A^T(q) qdot = 0``
(:func:`wbc.systems.wheeled.nonholonomic_rows`) is the FIRST, hard, level of the hierarchy; the
joint limits (IKSolver's hard level) and the stack's levels follow, in the IKSolver's compiled plan
(one hierarchical solve per tick). Every lower level is solved in the optimal set of the no-slip
rows, so the lateral base velocity is zero to the solver's tolerance whatever the tasks ask. Optional
base trajectory tracking (a Kanayama law giving (v, omega), mapped by G(q)) is a level of its own.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..certificate import ROLLING, RTOL, KinematicsCertifier, check
from ..errors import InfeasibleError, InputError
from ..formulations.idk import IKSolver
from ..model.robot import RobotModel
from ..plan import LevelSpec, Plan
from ..stack import Stack
from ..tasks.base import Task
from .wheeled import KanayamaController, Unicycle, nonholonomic_rows, planar_base_layout

__all__ = ["build_mobile_manipulator", "MobileManipulatorIK", "lateral_velocity_of"]


def _three_link_arm():
    m = pin.Model()
    geo = pin.GeometryModel()
    parent = 0
    lengths = (0.4, 0.35, 0.25)
    axes = (pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRY())
    place = [pin.SE3(np.eye(3), np.array([0, 0, 0.1]))] + \
        [pin.SE3(np.eye(3), np.array([0, 0, lengths[i]])) for i in range(2)]
    for i, (jm, P) in enumerate(zip(axes, place)):
        L = lengths[i]
        jid = m.addJoint(parent, jm, P, f"arm_joint{i + 1}", np.array([50.0]), np.array([2.0]),
                         np.array([-2.8]), np.array([2.8]))
        m.appendBodyToJoint(jid, pin.Inertia.FromCylinder(1.0, 0.03, L), pin.SE3(np.eye(3), np.array([0, 0, L / 2])))
        m.addFrame(pin.Frame(f"arm_link{i + 1}", jid, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        try:
            import hppfcl as fcl
        except ImportError:  # pragma: no cover
            import coal as fcl
        g = pin.GeometryObject(f"arm_link{i + 1}_geom", jid, pin.SE3(np.eye(3), np.array([0, 0, L / 2])),
                               fcl.Cylinder(0.03, L))
        g.meshColor = np.array([0.2, 0.5, 0.8, 1.0])
        geo.addGeometryObject(g)
        parent = jid
    m.addFrame(pin.Frame("tool", parent, pin.SE3(np.eye(3), np.array([0, 0, lengths[2]])), pin.FrameType.OP_FRAME))
    return m, geo, "tool"


def build_mobile_manipulator(arm: str = "ur5", *, base_size=(0.6, 0.4, 0.2), v_base: float = 1.0,
                             w_base: float = 1.5) -> RobotModel:
    """A RobotModel (fixed root) with joints base_x, base_y, base_theta and the arm's joints.

    ``arm``: "ur5" (example-robot-data) or "3link". The end-effector frame is stored on
    ``robot.ee_frame``; ``robot.base_v_indices`` are the base velocity columns."""
    try:
        import hppfcl as fcl
    except ImportError:  # pragma: no cover
        import coal as fcl
    base = pin.Model()
    bgeo = pin.GeometryModel()
    inf = np.array([1e20])
    j = base.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "base_x", np.array([1e3]), np.array([v_base]),
                      -inf, inf)
    base.appendBodyToJoint(j, pin.Inertia.Zero(), pin.SE3.Identity())
    j = base.addJoint(j, pin.JointModelPY(), pin.SE3.Identity(), "base_y", np.array([1e3]), np.array([v_base]),
                      -inf, inf)
    base.appendBodyToJoint(j, pin.Inertia.Zero(), pin.SE3.Identity())
    j = base.addJoint(j, pin.JointModelRZ(), pin.SE3.Identity(), "base_theta", np.array([1e3]),
                      np.array([w_base]), -inf, inf)
    hx, hy, hz = (0.5 * s for s in base_size)
    base.appendBodyToJoint(j, pin.Inertia.FromBox(20.0, *base_size), pin.SE3(np.eye(3), np.array([0, 0, hz])))
    fid = base.addFrame(pin.Frame("base_link", j, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    top = base.addFrame(pin.Frame("base_top", j, pin.SE3(np.eye(3), np.array([0, 0, 2 * hz])), pin.FrameType.OP_FRAME))
    g = pin.GeometryObject("base_box", j, pin.SE3(np.eye(3), np.array([0, 0, hz])), fcl.Box(*base_size))
    g.meshColor = np.array([0.6, 0.6, 0.6, 1.0])
    bgeo.addGeometryObject(g)
    del fid
    if arm == "ur5":
        from ..model.loader import _load_erd

        ur = _load_erd("ur5")
        am, ageo, ee = ur.model, ur.visual_model, "tool0"
        q_arm = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    elif arm == "3link":
        am, ageo, ee = _three_link_arm()
        q_arm = np.array([0.0, 0.4, 0.8])
    else:
        raise InputError(f"arm must be 'ur5' or '3link', got {arm!r}")
    model, geo = pin.appendModel(base, am, bgeo, ageo, top, pin.SE3.Identity())
    model.name = f"mobile_{arm}"
    q0 = pin.neutral(model)
    q0[3:] = q_arm
    robot = RobotModel(model, name=f"mobile_{arm}", floating_base=False, visual_model=geo, collision_model=geo, q0=q0)
    robot.ee_frame = ee
    robot.base_v_indices, frame, _ = planar_base_layout(model)
    if frame != "world":  # pragma: no cover - we built PX/PY/RZ
        raise InputError("expected a PX, PY, RZ base")
    return robot


def lateral_velocity_of(robot: RobotModel, q, v) -> float:
    """Sideways base velocity ``-sin(th) x_dot + cos(th) y_dot``."""
    ix, iy, ith = robot.base_v_indices
    th = float(q[ith])
    return float(-np.sin(th) * v[ix] + np.cos(th) * v[iy])


class _NoSlip(Task):
    """The no-slip rows A^T(q) qdot = 0 of the base (a hard equality level)."""

    def __init__(self, owner: "MobileManipulatorIK"):
        super().__init__("no_slip", 1, gain=0.0)
        self.owner = owner

    def compute_error(self, robot: RobotModel) -> np.ndarray:
        return np.zeros(1)

    def compute_jacobian(self, robot: RobotModel) -> np.ndarray:
        A, _ = nonholonomic_rows(self.owner.base_q(), robot.base_v_indices, robot.nv, frame="world")
        return A

    def compute_drift(self, robot: RobotModel) -> np.ndarray:
        return np.zeros(1)


class _BaseTracking(Task):
    """Base velocity rows qdot_base = G(q) (v, omega) of the Kanayama law (a level of its own)."""

    def __init__(self, owner: "MobileManipulatorIK", weight: float):
        super().__init__("base_tracking", 3, gain=0.0, weight=weight)
        self.owner = owner

    def compute_error(self, robot: RobotModel) -> np.ndarray:
        return np.zeros(3)

    def compute_jacobian(self, robot: RobotModel) -> np.ndarray:
        J = np.zeros((3, robot.nv))
        J[np.arange(3), list(robot.base_v_indices)] = 1.0
        return J

    def compute_drift(self, robot: RobotModel) -> np.ndarray:
        return np.zeros(3)

    def velocity_rows(self, robot: RobotModel, dt: float):
        o = self.owner
        qb = o.base_q()
        q_ref, v_ref, w_ref = o.base_ref
        v, w = o.kanayama(qb, q_ref, v_ref, w_ref)
        return self.compute_jacobian(robot), Unicycle.input_map(qb) @ np.array([v, w])


class MobileManipulatorIK(IKSolver):
    """IDK with the no-slip rows as a hard first level (one plan, one solver call per tick).

    levels = [nonholonomic + joint limits (hard: A^T(q) qdot = 0, limits), base tracking (if a base
    reference is set), *stack levels]. ``solve(dt)`` returns the :class:`~wbc.solution.Solution`
    (``.qdot``); :meth:`step` returns qdot and raises :class:`InfeasibleError` on failure.
    """

    def __init__(self, robot: RobotModel, stack: Stack, *, damping: float = 1e-6, backend: str = "daqp",
                 kanayama: KanayamaController | None = None, base_weight: float = 1.0, dt: float = 1e-2):
        if not hasattr(robot, "base_v_indices"):
            robot.base_v_indices, frame, _ = planar_base_layout(robot.model)
            if frame != "world":
                raise InputError("MobileManipulatorIK needs a PX, PY, RZ base (world-frame velocities)")
        super().__init__(robot, stack, damping=damping, backend=backend, dt=dt)
        self.kanayama = kanayama or KanayamaController()
        self.base_ref = None
        self._no_slip = _NoSlip(self)
        self._tracking = _BaseTracking(self, base_weight)
        self.last = None

    def set_base_reference(self, q_ref, v_ref: float, omega_ref: float) -> None:
        q_ref = np.asarray(q_ref, float)
        if q_ref.shape != (3,) or not np.all(np.isfinite(q_ref)):
            raise InputError(f"base reference must be finite (x, y, theta), got {q_ref}")
        if self.base_ref is None:
            self._version += 1
        self.base_ref = (q_ref, float(v_ref), float(omega_ref))

    def clear_base_reference(self) -> None:
        if self.base_ref is not None:
            self._version += 1
        self.base_ref = None

    def base_q(self) -> np.ndarray:
        ix, iy, ith = self.robot.base_v_indices
        q = self.robot.q
        return np.array([q[ix], q[iy], q[ith]])  # nq == nv for PX, PY, RZ at the root

    def level_specs(self) -> list[LevelSpec]:
        specs = super().level_specs()
        if self.hard:
            specs[0].tasks.insert(0, self._no_slip)
        else:
            specs.insert(0, LevelSpec("hard", hard=True, tasks=[self._no_slip]))
        if self.base_ref is not None:
            specs.insert(1, LevelSpec("base_tracking", tasks=[self._tracking]))
        return specs

    def make_certifier(self, plan: Plan) -> KinematicsCertifier:
        """IDK's joint and velocity-limit margins and the rolling constraint: the base's sideways
        velocity ``-sin(theta) x-dot + cos(theta) y-dot`` (m/s, :func:`lateral_velocity_of`, the
        model of the wheels, not the plan's no-slip rows), within ``hard_tol + 1e-9 |base velocity|``."""
        atol = self.solver.hard_tol
        ix, iy, _ = self.robot.base_v_indices

        def rolling(x: np.ndarray, dt: float) -> tuple[float, float]:
            lat = abs(lateral_velocity_of(self.robot, self.robot.q, x))
            return lat, atol + RTOL * max(abs(float(x[ix])), abs(float(x[iy])))

        return KinematicsCertifier(self.robot, self.hard, atol=atol, extra=[(check(ROLLING), rolling)])

    def step(self, dt: float) -> np.ndarray:
        res = self.solve(dt)
        self.last = res
        if res.status in ("infeasible", "failed"):
            raise InfeasibleError(res.culprit() or res.message)
        return res.qdot

    def run(self, q0, duration: float, dt: float = 0.01, on_step=None) -> dict:
        """Kinematic closed loop: q <- q (+) qdot dt. ``on_step(t, self)`` may move targets.
        Returns logs t, q, qdot, lateral velocity, ee position."""
        r = self.robot
        q = np.asarray(q0, float).copy()
        n = int(round(duration / dt))
        T, Q, V, LAT, EE = [], [], [], [], []
        fid = r.frame_id(r.ee_frame) if hasattr(r, "ee_frame") else None
        for k in range(n):
            t = k * dt
            r.update(q, np.zeros(r.nv))
            if on_step is not None:
                on_step(t, self)
            qd = self.step(dt)
            T.append(t)
            Q.append(q.copy())
            V.append(qd.copy())
            LAT.append(lateral_velocity_of(r, q, qd))
            EE.append(r.frame_position(fid).copy() if fid is not None else np.zeros(3))
            q = r.integrate(q, qd * dt)
        return {"t": np.array(T), "q": np.array(Q), "qdot": np.array(V), "lateral": np.array(LAT),
                "ee": np.array(EE), "q_final": q}
