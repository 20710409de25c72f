"""A MuJoCo plant built from the Pinocchio model, so the simulator and the controller share one robot.

A robot loaded from an MJCF file (``robot.mjcf``) is simulated from that same file
(:meth:`MujocoPlant._spec_from_mjcf`: MuJoCo parses it, the plant sets its options, adds the floor
and replaces the file's actuators by torque motors). Any other robot's MuJoCo model is generated
from ``robot.model`` with ``mujoco.MjSpec`` (no MJCF file, no meshes):

* one MuJoCo body per Pinocchio joint, placed at ``model.jointPlacements[j]`` in its parent's body,
  with the joint at the body origin. The body frame after the joint motion is then Pinocchio's
  joint frame, so ``model.inertias[j]`` (mass, lever, rotational inertia about the CoM in the joint
  frame) maps directly to ``mass``, ``ipos`` and ``fullinertia``. MuJoCo's dof order equals
  Pinocchio's ``v`` order; joint armature comes from ``model.armature``. Joint friction
  (``joint_friction=`` or the profile's ``[dynamics] coulomb, viscous``, see
  :mod:`wbc.model.friction`) becomes each actuated joint's ``frictionloss`` (Coulomb, N m) and
  ``damping`` (viscous, N m s/rad); without it there is none.
* joint kinds: free flyer (root only), revolute X/Y/Z and unaligned, prismatic X/Y/Z and unaligned,
  unbounded revolute (cos/sin in Pinocchio's q, an angle in MuJoCo's qpos). Ranges come from the
  model limits and are set only where both bounds are finite.
* one torque motor per actuated joint: gear 1, ``ctrlrange = forcerange = +-tau_limit``.
  :meth:`MujocoPlant.step` clips (and counts) before MuJoCo sees the torque, so MuJoCo's own clamp
  never silently changes a command.
* contacts: a sphere of the profile's foot radius at each foot frame (in the body of the frame's
  parent joint, at the frame placement) and a floor plane at z = 0. Only foot-floor pairs collide
  (feet: contype 1 conaffinity 0; floor: contype 0 conaffinity 1), so there is no self-collision.
  condim 3, friction ``mu`` on both geoms (MuJoCo takes the max).
* flat feet (humanoid soles): where the profile has ``[feet] sole = [lxp, lxn, lyp, lyn]`` (or the
  ``sole=`` argument is given), each foot is instead a thin box (``sole_thickness``, 1 cm) whose
  bottom face is the sole rectangle in the foot frame's z = 0 plane (corners at x = +lxp / -lxn,
  y = +lyp / -lyn, the corners of :class:`wbc.tasks.contact.Contact6D`). A box rather than 4 corner
  spheres: MuJoCo's plane-box collider puts one contact at each penetrating vertex, so a flat sole
  gets exactly the 4 corner contacts the controller models (a corner sphere's contact point moves by
  ``r sin(tilt)`` as the foot tilts, and a sphere needs a radius offset in the standing height), and
  the foot is one geom, so :meth:`contact_forces`, :meth:`foot_wrenches` and
  :meth:`frame_contact_force` sum over it directly. Measured (Talos at half_sitting under
  InverseDynamics with two Contact6D, 1 ms, default solref/solimp): steady penetration 0.03 mm, all
  8 corners in contact; the soles start at zero penetration with 2 corners each touching (the
  1.7 mrad roll of half_sitting), so the vertical force peaks at 1.5 m g in the first 5 ms, is
  within 1 % of m g after 20 ms and 5e-4 after 50 ms, with no chatter.
* standing height: :meth:`standing_configuration` raises ``q0``'s base so the plant's own foot
  geometry (the ``foot_radius`` spheres, or the sole boxes) touches z = 0; :meth:`reset` starts
  there. (``RobotModel.standing_configuration`` uses the profile's radius, which differs when
  ``foot_radius=`` overrides it.)
* the model is checked against the plant after compiling (:mod:`wbc.plants.agreement`: body poses,
  masses, mass matrix, joint ranges, motor limits); a disagreement is a :class:`ModelError`.
* feet: the profile's ``[feet] frames``, or ``feet=[...]`` (frame names). A floating-base robot
  with nothing that can touch the floor (no feet, spheres, attached shapes, MJCF geoms or
  thrusters) is refused with a :class:`ModelError` that names its lowest leaf frames
  (:func:`leaf_frames`) as ``feet=[...]``; ``feet=[]`` says so on purpose (free flight).
* optional ``terrain`` (a :class:`wbc.terrain.Terrain`: steps, slopes, stairs): static geoms
  colliding like the floor, the floor plane at the terrain's lowest height
  (:func:`wbc.terrain.add_terrain_geoms`).
* optional (for arms in contact): ``obstacles`` fixed in the world: the :class:`wbc.tasks.Shape`
  objects collision avoidance takes (sphere, box, capsule, plane; :func:`_shape_geom`), so one
  scene serves both, or boxes as ``{"name", "size" (half extents), "pos", "friction"}`` dicts or
  ``(name, size, pos, friction)`` tuples, optional ``"quat"`` wxyz, ``"solref"``, ``"solimp"``;
  ``attached`` Shapes on robot frames (massless geoms in the frame's body, colliding like
  ``ee_spheres``); and ``ee_spheres = {frame: radius}``: a massless
  sphere at each frame (in the body of its parent joint). Spheres collide with the floor and the
  obstacles only (spheres like feet: contype 1 conaffinity 0; obstacles like the floor: contype 0
  conaffinity 1). Obstacles have geom priority 1, so a sphere-obstacle contact takes the
  obstacle's friction, solref and solimp. :meth:`MujocoPlant.frame_contact_force` reads the
  world-frame force on a sphere. Sliding a sphere across a rigid (default solimp) box chatters:
  MuJoCo's soft contact trades normal against friction residual and the sphere hops (measured:
  a 10 N push sliding at 4 cm/s with mu 0.3 gives 0-65 N); a compliant surface layer
  ``solimp=(0.0, 0.95, 0.002)`` (impedance rising from 0 over 2 mm of penetration) removes it.

* optional (for multirotors and aerial manipulators): ``thrusters`` = a
  :class:`wbc.formulations.actuated.Thrusters` (rotor joints, hub positions, axes, spin, b, d, w_max).
  Each rotor is a site (z along its axis) in the body of its joint with a site actuator of gear
  ``[0, 0, b, 0, 0, -spin d]``: ``step(tau, thrust=w2)`` sets the control to w^2, giving thrust
  ``b w^2`` along the axis at the hub and drag torque ``-spin d w^2`` about it (MuJoCo's own actuator
  transmission, not xfrc_applied, so the wrench is integrated like any other actuator force).

Options (see ``DEFAULT_SOLREF``/``DEFAULT_SOLIMP``):

* ``timestep = dt`` (1 ms default), gravity from ``model.gravity``.
* integrator ``implicitfast``: for this model (no joint damping, torque motors) it is the
  semi-implicit Euler step at the same cost, and it stays stable if damping or velocity-dependent
  actuators are added later.
* cone ``elliptic`` (true Coulomb cone, Newton solver): the controllers use an inner friction
  pyramid, so the plant is never more restrictive than the controller's model of friction.
* solref ``(max(0.005, 4 dt), 1)``: time constant 5 ms (>= 2 dt, MuJoCo's stability bound),
  critically damped; solimp ``(0.95, 0.99, 0.001)``. Measured steady penetration of solo12's
  feet standing: 0.105 mm, well below the 1-2 mm budget, with no bounce or chatter.

Conventions: Pinocchio's q = [p, quat xyzw, joints], v = [v_base in the base frame, omega_base in the
base frame, qdot]; MuJoCo's free joint qpos = [p, quat wxyz], qvel = [v_base in the WORLD frame,
omega_base in the body frame]. :meth:`MujocoPlant.pin_to_mj` and :meth:`MujocoPlant.mj_to_pin`
convert. Because the linear velocities differ by the base rotation R, MuJoCo's mass matrix is
``T^T M_pin T`` with ``T = blockdiag(R^T, I, I)`` (v_pin = T qvel), and its qacc's linear part is
``R (a_lin + omega x v_lin)`` of Pinocchio's.
"""

from __future__ import annotations

import math
from typing import Callable

import mujoco
import numpy as np
import pinocchio as pin

from .._validate import vector
from ..errors import InputError, ModelError
from ..model.friction import JointFriction, profile_friction
from ..model.robot import RobotModel
from ..tasks.collision import Shape
from ..terrain import Terrain, add_terrain_geoms
from .agreement import check_agreement

_isfinite = math.isfinite
_F64 = np.dtype(np.float64)  # (dtypes compared by identity: 30 ns)

DEFAULT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
DEFAULT_TIMECONST = 0.005

_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    c = pin.Quaternion(R).coeffs()  # x y z w
    return np.array([c[3], c[0], c[1], c[2]])


def _shape_geom(s: Shape) -> dict:
    """MuJoCo geom type, size, pos and quat (wxyz) of a :class:`wbc.tasks.Shape` in its parent's frame:
    sphere [r]; box [hx, hy, hz] (half extents, as the Shape's); capsule [r, half length] along local
    z (coal's Capsule(r, 2 half length) is also along z); plane: MuJoCo's infinite plane (size
    [0, 0, 1]) through the Shape's point with its local z along the normal (the solid side behind)."""
    if s.kind == "plane":
        n = np.asarray(s.normal, dtype=float)
        R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), n).toRotationMatrix()
        return {"type": mujoco.mjtGeom.mjGEOM_PLANE, "size": np.array([0.0, 0.0, 1.0]),
                "pos": np.asarray(s.position, dtype=float), "quat": _quat_wxyz(R)}
    kind = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "box": mujoco.mjtGeom.mjGEOM_BOX,
            "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE}[s.kind]
    size = np.zeros(3)
    size[:len(s.size)] = s.size
    return {"type": kind, "size": size, "pos": np.asarray(s.position, dtype=float),
            "quat": _quat_wxyz(np.asarray(s.rotation, dtype=float))}


def leaf_frames(robot: RobotModel, tol: float = 0.02) -> list[str]:
    """The likely feet of a legged robot: on every leaf joint (a joint no other joint hangs from), its
    lowest frame at ``robot.q0``; those within ``tol`` (m) of the lowest of them, in joint order."""
    pm = robot.model
    d = pm.createData()
    pin.framesForwardKinematics(pm, d, robot.q0)
    parents = set(pm.parents[j] for j in range(1, pm.njoints))
    best: list[tuple[float, str]] = []
    for j in range(1, pm.njoints):
        if j in parents:
            continue
        on = [(float(d.oMf[i].translation[2]), f.name) for i, f in enumerate(pm.frames) if f.parentJoint == j]
        if on:
            best.append(min(on))
    if not best:
        return []
    zmin = min(z for z, _ in best)
    return [n for z, n in best if z <= zmin + tol]


def _joint_kind(jm) -> tuple[str, np.ndarray | None]:
    """('free' | 'hinge' | 'slide' | 'hinge_unbounded', axis)."""
    s = jm.shortname()
    if s == "JointModelFreeFlyer":
        return "free", None
    for pre, kind in (("JointModelR", "hinge"), ("JointModelP", "slide")):
        if s in (pre + "X", pre + "Y", pre + "Z"):
            return kind, _AXES[s[-1]]
    if s in ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ"):
        return "hinge_unbounded", _AXES[s[-1]]
    if s == "JointModelRevoluteUnaligned":
        return "hinge", np.asarray(jm.extract().axis, dtype=float).copy()
    if s == "JointModelPrismaticUnaligned":
        return "slide", np.asarray(jm.extract().axis, dtype=float).copy()
    if s == "JointModelRevoluteUnboundedUnaligned":
        return "hinge_unbounded", np.asarray(jm.extract().axis, dtype=float).copy()
    raise ModelError(f"MujocoPlant: Pinocchio joint type {s} is not supported")


class MujocoPlant:
    """MuJoCo simulation of a :class:`RobotModel`, with states in Pinocchio's convention.

    ``motor``: optional actuator model applied to the commanded torques before clipping; either a
    callable ``motor(tau_cmd, qdot, dt) -> tau`` or an object with ``torque(tau_cmd, qdot, dt)``.
    ``torque_clips`` counts the (step, joint) entries that were clipped to ``tau_limit``.
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        dt: float = 1e-3,
        floor_friction: float | None = None,
        foot_radius: float | None = None,
        visual_meshes: bool = False,
        motor=None,
        solref: tuple[float, float] | None = None,
        solimp: tuple[float, ...] | None = None,
        cone: str = "elliptic",
        obstacles: list | None = None,
        ee_spheres: dict[str, float] | None = None,
        thrusters=None,
        sole=None,
        sole_thickness: float = 0.01,
        joint_friction: JointFriction | None = None,
        attached: list | None = None,
        feet: list[str] | None = None,
        terrain: Terrain | None = None,
    ):
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive number, got {dt}")
        if visual_meshes:
            raise ModelError("MujocoPlant: visual meshes are not built (the meshcat viewer draws the robot)")
        self.robot = robot
        self.dt = float(dt)
        prof = robot.profile
        self.mu = float(floor_friction if floor_friction is not None else (prof.friction if prof else 0.8))
        self.foot_radius = float(foot_radius if foot_radius is not None else (prof.foot_radius if prof else 0.02))
        self.feet: list[str] = self._feet(feet)
        self.sole: tuple[float, float, float, float] | None = self._foot_sole(sole, sole_thickness)
        self.sole_thickness = float(sole_thickness)
        self.solref = tuple(solref) if solref is not None else (max(DEFAULT_TIMECONST, 4 * self.dt), 1.0)
        self.solimp = tuple(solimp) if solimp is not None else DEFAULT_SOLIMP
        if cone not in ("elliptic", "pyramidal"):
            raise InputError(f"cone must be 'elliptic' or 'pyramidal', got {cone!r}")
        self.cone = cone
        self.tau_limit = np.asarray(robot.tau_limit, dtype=float).copy()
        if motor is not None and not callable(motor) and not hasattr(motor, "torque"):
            raise InputError("motor must be callable motor(tau_cmd, qdot, dt) or have .torque(tau_cmd, qdot, dt)")
        self._motor = motor
        self.torque_clips = 0
        self.last_clipped = np.zeros(robot.na, dtype=bool)
        self._scene_shapes(obstacles, attached, ee_spheres)
        if terrain is not None and not isinstance(terrain, Terrain):
            raise InputError(f"MujocoPlant: terrain must be a wbc.terrain.Terrain, got {type(terrain).__name__}")
        self.terrain: Terrain | None = terrain
        self._actuators(joint_friction, thrusters)
        self._build()
        self._compile(feet)
        self.reset(self.standing_configuration())

    # ------------------------------------------------------------------ construction steps
    def _foot_sole(self, sole, sole_thickness: float) -> tuple[float, float, float, float] | None:
        """The foot geometry: the sole rectangle (lxp, lxn, lyp, lyn; m, each > 0) of box feet (``sole``
        None: the profile's; False: none), or None for sphere feet (then ``foot_radius`` must be
        positive where there are feet). Raises InputError / ModelError."""
        prof = self.robot.profile
        if sole is None:
            sole = prof.sole if prof is not None else None
        elif sole is False:
            sole = None
        if sole is not None:
            sole = vector(sole, 4, "sole (lxp, lxn, lyp, lyn)")
            if np.any(sole <= 0):
                raise InputError(f"sole (lxp, lxn, lyp, lyn) must be positive, got {sole}")
            sole = tuple(float(x) for x in sole)
            if not (np.isfinite(sole_thickness) and sole_thickness > 0):
                raise InputError(f"sole_thickness must be positive, got {sole_thickness}")
        elif self.feet and not (np.isfinite(self.foot_radius) and self.foot_radius > 0):
            raise ModelError(f"MujocoPlant: foot radius must be positive for sphere feet, got {self.foot_radius} "
                             f"(flat feet: give the profile [feet] sole = [lxp, lxn, lyp, lyn] or sole=)")
        return sole

    def _scene_shapes(self, obstacles: list | None, attached: list | None,
                      ee_spheres: dict[str, float] | None) -> None:
        """The world obstacles, the attached shapes (names distinct from each other and from "floor")
        and the end-effector spheres (known frames, radius > 0, m)."""
        robot = self.robot
        self.obstacles = [self._obstacle(o) for o in (obstacles or [])]
        self.attached = [self._attached(s) for s in (attached or [])]
        names = [o["name"] for o in self.obstacles] + [a.name for a in self.attached] + ["floor"]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InputError(f"MujocoPlant: geometry names {dup} are used twice (obstacles, attached, 'floor')")
        self.ee_spheres: dict[str, float] = {}
        for f, rad in (ee_spheres or {}).items():
            robot.frame_id(f)  # raises UnknownFrameError
            if not (np.isfinite(rad) and rad > 0):
                raise InputError(f"ee_spheres[{f!r}]: radius must be positive, got {rad}")
            self.ee_spheres[f] = float(rad)

    def _actuators(self, joint_friction: JointFriction | None, thrusters) -> None:
        """The joint friction (the argument, else the profile's ``[dynamics]``; None: none, or the MJCF
        file's) and the thrusters (checked for a Thrusters' attributes)."""
        robot = self.robot
        jf = joint_friction if joint_friction is not None else profile_friction(robot.profile, robot.na)
        if jf is not None and (not isinstance(jf, JointFriction) or jf.n != robot.na):
            raise InputError(f"joint_friction must be a wbc.model.JointFriction of {robot.na} joints, got {jf!r}")
        self.joint_friction: JointFriction | None = jf
        self.thrusters = thrusters
        self.thrust_clips = 0
        if thrusters is not None:
            for attr in ("joints", "positions", "axes", "spin", "b", "d", "w_max"):
                if not hasattr(thrusters, attr):
                    raise InputError(f"thrusters must be a wbc.formulations.actuated.Thrusters (missing {attr!r})")

    def _compile(self, feet: list[str] | None) -> None:
        """Compile the spec, check it against the robot (:func:`check_agreement`, a ModelError on a
        disagreement), look up the feet's, spheres' and floor's geom ids (``feet`` the argument, for
        :meth:`_require_contact_geometry`) and allocate the mass-matrix and contact-force buffers."""
        self._model = self.spec.compile()
        self._data = mujoco.MjData(self._model)
        check_agreement(self)  # the plant simulates the robot the controller models, or a ModelError
        self._foot_geom_ids = [self._model.geom(f"foot_{f}").id for f in self.feet]
        self._geom_to_foot = {g: f for g, f in zip(self._foot_geom_ids, self.feet)}
        self._geom_to_foot_id = {f: g for g, f in self._geom_to_foot.items()}
        self._frame_geom = {f: self._model.geom(f"ee_{f}").id for f in self.ee_spheres}
        for f in self.feet:
            self._frame_geom.setdefault(f, self._model.geom(f"foot_{f}").id)
        self._floor_id = self._model.geom("floor").id
        self._require_contact_geometry(feet)
        self._Mbuf = np.zeros((self._model.nv, self._model.nv))
        self._cf = np.zeros(6)
        self._index_state()

    def _index_state(self) -> None:
        """The index arrays of :meth:`state` (one take per joint kind instead of a loop over the
        joints: 86 -> 12 us on solo12, CPU time) and of the contact reads (geom id -> foot index,
        -1 for any other geom)."""
        qadr = self._model.jnt_qposadr
        plain = [(iq, int(qadr[j])) for j, (kind, iq, _) in enumerate(self._joints) if kind in ("hinge", "slide")]
        unb = [(iq, int(qadr[j])) for j, (kind, iq, _) in enumerate(self._joints) if kind == "hinge_unbounded"]
        free = [(iq, iv, int(qadr[j])) for j, (kind, iq, iv) in enumerate(self._joints) if kind == "free"]
        self._q_plain = np.array([a for a, _ in plain], dtype=np.intp)
        self._mj_plain = np.array([b for _, b in plain], dtype=np.intp)
        self._q_unb = np.array([a for a, _ in unb], dtype=np.intp)
        self._mj_unb = np.array([b for _, b in unb], dtype=np.intp)
        self._free = free[0] if free else None  # (the root joint only: checked at build)
        self._geom_foot = np.full(self._model.ngeom, -1, dtype=np.intp)
        self._geom_foot[self._foot_geom_ids] = np.arange(len(self.feet))

    # ------------------------------------------------------------------ model building
    def _build(self) -> None:
        robot = self.robot
        # the pose of each Pinocchio joint frame in its MuJoCo body (identity unless MJCF says otherwise)
        self._joint_in_body: dict[int, pin.SE3] = {}
        if robot.mjcf is not None:
            spec, bodies = self._spec_from_mjcf()
        else:
            spec, bodies = self._spec_from_model()
        self._add_geoms(spec, bodies)
        self.spec = spec

    def _spec_from_model(self):
        """The MuJoCo spec generated from ``robot.model`` (module docstring): bodies, joints, motors,
        floor. Returns the spec and the MuJoCo body of each Pinocchio joint."""
        robot, pm = self.robot, self.robot.model
        spec = mujoco.MjSpec()
        spec.modelname = f"wbc_{robot.name}"
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        spec.compiler.autolimits = False
        spec.compiler.degree = False  # ranges in radians (MjSpec defaults to degrees)
        self._set_options(spec)
        self._add_floor(spec)

        bodies = {0: spec.worldbody}
        # per-joint conversion info: (kind, idx_q, idx_v, qposadr filled after compile)
        self._joints: list[tuple[str, int, int]] = []
        first_actuated = 2 if robot.floating_base else 1
        for j in range(1, pm.njoints):
            jm = pm.joints[j]
            kind, axis = _joint_kind(jm)
            if kind == "free" and (j != 1 or pm.parents[j] != 0):
                raise ModelError("MujocoPlant: a free flyer is only supported as the root joint")
            M = pm.jointPlacements[j]
            body = bodies[pm.parents[j]].add_body(
                name=pm.names[j], pos=M.translation.copy(), quat=_quat_wxyz(M.rotation),
            )
            Y = pm.inertias[j]
            I = Y.inertia
            body.mass = float(Y.mass)
            body.ipos = np.asarray(Y.lever, dtype=float).copy()
            body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
            body.explicitinertial = True
            bodies[j] = body
            iq, iv = jm.idx_q, jm.idx_v
            if kind == "free":
                body.add_freejoint(name=pm.names[j])
            else:
                jt = body.add_joint(
                    name=pm.names[j],
                    type=mujoco.mjtJoint.mjJNT_SLIDE if kind == "slide" else mujoco.mjtJoint.mjJNT_HINGE,
                    axis=axis / np.linalg.norm(axis),
                )
                lo, hi = pm.lowerPositionLimit[iq], pm.upperPositionLimit[iq]
                if kind != "hinge_unbounded" and np.isfinite(lo) and np.isfinite(hi) and lo < hi:
                    jt.limited = mujoco.mjtLimited.mjLIMITED_TRUE
                    jt.range = [lo, hi]
                else:
                    jt.limited = mujoco.mjtLimited.mjLIMITED_FALSE
                jt.armature = float(pm.armature[iv])
                jt.damping = [0.0, 0.0, 0.0]
                jt.frictionloss = 0.0
                if j >= first_actuated:
                    self._set_joint_friction(jt, iv - robot.nb)
            self._joints.append((kind, iq, iv))
            if j >= first_actuated:
                self._add_motor(spec, pm.names[j], float(self.tau_limit[iv - robot.nb]))
        return spec, bodies

    # -- shared by both builds
    def _set_options(self, spec) -> None:
        """The plant's simulation options (module docstring): dt, gravity, implicitfast, cone, Newton."""
        opt = spec.option
        opt.timestep = self.dt
        opt.gravity = np.asarray(self.robot.model.gravity.linear, dtype=float)
        opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if self.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
        opt.solver = mujoco.mjtSolver.mjSOL_NEWTON

    def _add_floor(self, spec) -> None:
        spec.worldbody.add_geom(
            name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], pos=[0, 0, 0],
            contype=0, conaffinity=1, condim=3, friction=[self.mu, 0.005, 0.0001],
            solref=list(self.solref), solimp=list(self.solimp),
        )

    @staticmethod
    def _add_motor(spec, joint: str, lim: float) -> None:
        """One torque motor on ``joint``: gear 1, ``ctrlrange = forcerange = +-lim``."""
        act = spec.add_actuator(name=f"motor_{joint}", target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gear = [1, 0, 0, 0, 0, 0]
        act.gainprm = [1] + [0] * 9
        act.biasprm = [0] * 10
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-lim, lim]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-lim, lim]

    def _set_joint_friction(self, jt, i: int) -> None:
        """Actuated joint ``i``: Coulomb friction as MuJoCo ``frictionloss`` (N m), viscous friction as
        ``damping`` (N m s/rad), from :attr:`joint_friction` (left as they are when it is None)."""
        jf = self.joint_friction
        if jf is None:
            return
        jt.frictionloss = float(jf.coulomb[i])
        jt.damping = [float(jf.viscous[i]), 0.0, 0.0]

    def _spec_from_mjcf(self):
        """The MuJoCo spec of a robot loaded from an MJCF file: that file as MuJoCo parses it (bodies,
        inertias, joints, geoms and their contact settings, joint damping / frictionloss / armature),
        with the plant's options (:meth:`_set_options`), a floor plane named ``floor`` unless the file
        has a geom of that name, and its actuators replaced by one torque motor per actuated joint.
        The armature is ``robot.model.armature`` (the file's, or the profile's), friction the
        profile's where it gives one. The joints must be the Pinocchio model's, in the same order;
        joint springs (``stiffness``), ``ref`` offsets and equality constraints, which the Pinocchio
        model does not hold, raise :class:`ModelError`."""
        robot, pm = self.robot, self.robot.model
        path = robot.mjcf
        try:
            spec = mujoco.MjSpec.from_file(str(path))
            ref = spec.compile()
        except Exception as exc:
            raise ModelError(f"MujocoPlant: MuJoCo could not load the MJCF file {path}: {exc}") from exc
        if ref.neq:
            raise ModelError(f"MujocoPlant: {path} has {ref.neq} equality constraints, which the Pinocchio "
                             "model does not hold")
        names = [pm.names[j] for j in range(1, pm.njoints)]
        mj_names = [ref.joint(i).name for i in range(ref.njnt)]
        if ref.njnt != len(names) or any(a != b for a, b in zip(names, mj_names) if a and b):
            raise ModelError(f"MujocoPlant: the joints of {path} ({mj_names}) are not the Pinocchio model's "
                             f"({names})")
        for a in list(spec.actuators):
            spec.delete(a)
        self._set_options(spec)
        if not any(g.name == "floor" for g in spec.geoms):
            self._add_floor(spec)
        mj_types = {"free": mujoco.mjtJoint.mjJNT_FREE, "hinge": mujoco.mjtJoint.mjJNT_HINGE,
                    "hinge_unbounded": mujoco.mjtJoint.mjJNT_HINGE, "slide": mujoco.mjtJoint.mjJNT_SLIDE}
        bodies = {0: spec.worldbody}
        self._joints = []
        first_actuated = 2 if robot.floating_base else 1
        for j in range(1, pm.njoints):
            kind, _ = _joint_kind(pm.joints[j])
            jt = spec.joints[j - 1]
            iq, iv = pm.joints[j].idx_q, pm.joints[j].idx_v
            if jt.type != mj_types[kind] or int(ref.jnt_dofadr[j - 1]) != iv:
                raise ModelError(f"MujocoPlant: joint {mj_names[j - 1]!r} of {path} is a MuJoCo "
                                 f"{jt.type.name} at dof {int(ref.jnt_dofadr[j - 1])}, Pinocchio's is "
                                 f"{pm.joints[j].shortname()} at dof {iv}")
            if kind != "free" and (float(ref.jnt_stiffness[j - 1]) != 0.0 or float(ref.qpos0[ref.jnt_qposadr[j - 1]]) != 0.0):
                raise ModelError(f"MujocoPlant: joint {mj_names[j - 1]!r} of {path} has a spring (stiffness) or "
                                 "a ref offset, which the Pinocchio model does not hold")
            body = jt.parent
            bodies[j] = body
            fr = [f for f in pm.frames if f.parentJoint == j and f.type == pin.FrameType.BODY and f.name == body.name]
            if fr:
                self._joint_in_body[j] = fr[0].placement.inverse()
            if kind != "free":
                jt.armature = float(pm.armature[iv])
                if j >= first_actuated:
                    self._set_joint_friction(jt, iv - robot.nb)
            self._joints.append((kind, iq, iv))
            if j >= first_actuated:
                self._add_motor(spec, jt.name, float(self.tau_limit[iv - robot.nb]))
        spec.modelname = f"wbc_{robot.name}"
        return spec, bodies

    def _add_geoms(self, spec, bodies) -> None:
        """Feet, end-effector spheres, obstacles and thrusters (module docstring)."""
        robot, pm = self.robot, self.robot.model
        for f in self.feet:
            fr = pm.frames[robot.frame_id(f)]
            jid = fr.parentJoint
            if jid == 0:
                raise ModelError(f"MujocoPlant: foot frame {f!r} is attached to the universe")
            P = self._joint_in_body.get(jid, pin.SE3.Identity()) * fr.placement
            if self.sole is None:
                kind, size, pos = mujoco.mjtGeom.mjGEOM_SPHERE, [self.foot_radius, 0, 0], P.translation.copy()
            else:
                lxp, lxn, lyp, lyn = self.sole
                h = 0.5 * self.sole_thickness
                centre = np.array([0.5 * (lxp - lxn), 0.5 * (lyp - lyn), h])  # in the foot frame
                kind, size = mujoco.mjtGeom.mjGEOM_BOX, [0.5 * (lxp + lxn), 0.5 * (lyp + lyn), h]
                pos = P.translation + P.rotation @ centre
            bodies[jid].add_geom(
                name=f"foot_{f}", type=kind, size=size, pos=pos, quat=_quat_wxyz(P.rotation),
                contype=1, conaffinity=0, condim=3, friction=[self.mu, 0.005, 0.0001],
                solref=list(self.solref), solimp=list(self.solimp), mass=0.0,
            )
        for f, rad in self.ee_spheres.items():
            fr = pm.frames[robot.frame_id(f)]
            jid = fr.parentJoint
            if jid == 0:
                raise ModelError(f"MujocoPlant: end-effector frame {f!r} is attached to the universe")
            P = self._joint_in_body.get(jid, pin.SE3.Identity()) * fr.placement
            bodies[jid].add_geom(
                name=f"ee_{f}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[rad, 0, 0],
                pos=P.translation.copy(), quat=_quat_wxyz(P.rotation),
                contype=1, conaffinity=0, condim=3, friction=[self.mu, 0.005, 0.0001],
                solref=list(self.solref), solimp=list(self.solimp), mass=0.0,
            )
        for s in self.attached:
            fr = pm.frames[robot.frame_id(s.frame)]
            if fr.parentJoint == 0:
                raise ModelError(f"MujocoPlant: attached shape {s.name!r} is on frame {s.frame!r}, which is fixed to "
                                 "the world (give it as an obstacle)")
            P = self._joint_in_body.get(fr.parentJoint, pin.SE3.Identity()) * fr.placement * s.placement()
            g = _shape_geom(s)
            bodies[fr.parentJoint].add_geom(
                name=s.name, type=g["type"], size=g["size"], pos=P.translation.copy(), quat=_quat_wxyz(P.rotation),
                contype=1, conaffinity=0, condim=3, friction=[self.mu, 0.005, 0.0001],
                solref=list(self.solref), solimp=list(self.solimp), mass=0.0,
            )
        for ob in self.obstacles:
            spec.worldbody.add_geom(
                name=ob["name"], type=ob["type"], size=ob["size"], pos=ob["pos"],
                quat=ob["quat"], contype=0, conaffinity=1, condim=3, priority=1,
                friction=[ob["friction"], 0.005, 0.0001],
                solref=ob["solref"], solimp=ob["solimp"],
            )
        if self.terrain is not None:
            add_terrain_geoms(spec, self.terrain, friction=self.mu, solref=self.solref, solimp=self.solimp)
        if self.thrusters is not None:
            self._add_thrusters(spec, bodies)

    def _add_thrusters(self, spec, bodies) -> None:
        """Optional rotors: one site per rotor (z along the rotor axis) in the body of its joint and one
        site actuator with ``gear = [0, 0, b, 0, 0, -spin d]``: control = w^2 (rad^2/s^2) in
        ``[0, w_max^2]``, force ``b w^2`` along the axis at the hub and drag torque ``-spin d w^2``
        about it (the convention of :mod:`wbc.formulations.actuated`). Rotor inertia and gyroscopic
        effects are neglected (as in docs/theory.md §11.1's virtual-input model)."""
        th = self.thrusters
        for i in range(len(th.positions)):
            j = int(th.joints[i])
            if j not in bodies or j == 0:
                raise ModelError(f"MujocoPlant: thruster {i} is on joint {j}, which has no body")
            a = np.asarray(th.axes[i], dtype=float)
            a = a / np.linalg.norm(a)
            # rotation taking z to a
            z = np.array([0.0, 0.0, 1.0])
            c = float(z @ a)
            if c > 1 - 1e-12:
                R = np.eye(3)
            elif c < -1 + 1e-12:
                R = np.diag([1.0, -1.0, -1.0])
            else:
                R = pin.exp3(np.cross(z, a) / np.linalg.norm(np.cross(z, a)) * np.arccos(c))
            bodies[j].add_site(name=f"rotor_{i}", pos=np.asarray(th.positions[i], float).copy(),
                               quat=_quat_wxyz(R))
            act = spec.add_actuator(name=f"thrust_{i}", target=f"rotor_{i}", trntype=mujoco.mjtTrn.mjTRN_SITE)
            act.gear = [0, 0, float(th.b), 0, 0, -float(th.spin[i]) * float(th.d)]
            act.gainprm = [1] + [0] * 9
            act.biasprm = [0] * 10
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [0.0, float(th.w_max) ** 2]

    def _feet(self, feet) -> list[str]:
        """The foot frames: ``feet`` (distinct frame names) where given, else the profile's."""
        if feet is None:
            return list(self.robot.profile.feet) if self.robot.profile is not None else []
        if isinstance(feet, str) or not all(isinstance(f, str) for f in feet):
            raise InputError(f"MujocoPlant: feet must be a list of frame names, got {feet!r}")
        feet = list(feet)
        for f in feet:
            self.robot.frame_id(f)  # raises UnknownFrameError naming the frame
        if len(set(feet)) != len(feet):
            raise InputError(f"MujocoPlant: feet lists a frame twice: {feet}")
        return feet

    def _attached(self, s) -> Shape:
        if not isinstance(s, Shape) or s.frame is None or s.kind == "plane":
            raise InputError(f"MujocoPlant: attached= takes wbc.tasks.Shape spheres, boxes and capsules on a robot "
                             f"frame (frame='...'), got {s!r}")
        self.robot.frame_id(s.frame)  # raises UnknownFrameError
        return s

    def _require_contact_geometry(self, feet) -> None:
        """A floating-base robot with nothing that touches the floor would fall through it: raise
        :class:`ModelError` naming the likely feet, unless ``feet=[]`` was given on purpose (free
        flight) or the robot has thrusters."""
        r = self.robot
        if not r.floating_base or feet is not None or self.thrusters is not None:
            return
        m, floor = self._model, self._floor_id
        touch = (m.geom_contype & m.geom_conaffinity[floor]) | (m.geom_conaffinity & m.geom_contype[floor])
        moving = m.body_weldid[m.geom_bodyid] != 0
        if np.any((touch != 0) & moving):
            return
        cands = leaf_frames(r)
        raise ModelError(
            f"MujocoPlant: robot {r.name!r} has a floating base and no contact geometry (its profile names no "
            f"feet), so it would fall through the floor. Name the foot frames, e.g. the lowest leaf frames at "
            f"robot.q0: MujocoPlant(robot, feet={cands!r}) (spheres of foot_radius={self.foot_radius:g} m), "
            "or pass feet=[] for a robot that is not meant to touch the floor (a multirotor: thrusters=...)")

    def _obstacle(self, o) -> dict:
        if isinstance(o, Shape):
            if o.frame is not None:
                raise InputError(f"MujocoPlant: obstacle {o.name!r} is on frame {o.frame!r}: pass it in attached=")
            g = _shape_geom(o)
            return {"name": o.name, "friction": self.mu, "solref": list(self.solref),
                    "solimp": (list(self.solimp) + list(DEFAULT_SOLIMP[len(self.solimp):]))[:5], **g}
        if isinstance(o, dict):
            d = dict(o)
        else:
            try:
                name, size, pos, *rest = o
            except (TypeError, ValueError):
                raise InputError(f"obstacle {o!r}: expected a dict or (name, size, pos, friction)") from None
            d = {"name": name, "size": size, "pos": pos, "friction": rest[0] if rest else None}
        if "name" not in d or "size" not in d or "pos" not in d:
            raise InputError(f"obstacle {o!r}: needs name, size (half extents) and pos")
        size = vector(d["size"], 3, f"obstacle {d['name']!r} size")
        if np.any(size <= 0):
            raise InputError(f"obstacle {d['name']!r}: half extents must be positive, got {size}")
        fr = d.get("friction")
        fr = self.mu if fr is None else float(fr)
        if not (np.isfinite(fr) and fr >= 0):
            raise InputError(f"obstacle {d['name']!r}: friction must be >= 0, got {fr}")
        quat = vector(d.get("quat", (1.0, 0.0, 0.0, 0.0)), 4, f"obstacle {d['name']!r} quat")
        solref = [float(x) for x in d.get("solref") or self.solref]
        solimp = [float(x) for x in d.get("solimp") or self.solimp]
        if len(solref) != 2 or not 3 <= len(solimp) <= 5:
            raise InputError(f"obstacle {d['name']!r}: solref needs 2 numbers, solimp 3 to 5")
        solimp = (solimp + list(DEFAULT_SOLIMP[len(solimp):]))[:5]
        return {"name": str(d["name"]), "type": mujoco.mjtGeom.mjGEOM_BOX, "size": size.copy(),
                "pos": vector(d["pos"], 3, "pos").copy(),
                "friction": fr, "quat": quat / np.linalg.norm(quat), "solref": solref, "solimp": solimp}

    # ------------------------------------------------------------------ properties
    @property
    def model(self) -> mujoco.MjModel:
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        return self._data

    @property
    def time(self) -> float:
        return float(self._data.time)

    # ------------------------------------------------------------------ conversions
    def pin_to_mj(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio (q, v) -> MuJoCo (qpos, qvel)."""
        q, v = self.robot.check_state(q, v)
        qpos = np.empty(self._model.nq)
        qvel = v.copy()
        pm = self.robot.model
        for j, (kind, iq, iv) in enumerate(self._joints, start=1):
            a = self._model.jnt_qposadr[j - 1]
            if kind == "free":
                M = pm.jointPlacements[1] * pin.XYZQUATToSE3(q[iq:iq + 7])
                R = M.rotation
                qpos[a:a + 3] = M.translation
                qpos[a + 3:a + 7] = _quat_wxyz(R)
                qvel[iv:iv + 3] = R @ v[iv:iv + 3]
            elif kind == "hinge_unbounded":
                qpos[a] = np.arctan2(q[iq + 1], q[iq])
            else:
                qpos[a] = q[iq]
        return qpos, qvel

    def mj_to_pin(self, qpos, qvel) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo (qpos, qvel) -> Pinocchio (q, v).

        Raises:
            InputError: a qpos or qvel of the wrong size or with a NaN / inf entry."""
        return self._to_pin(vector(qpos, self._model.nq, "qpos"), vector(qvel, self._model.nv, "qvel"))

    def _to_pin(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`mj_to_pin` of checked arrays: the free root joint's pose (MuJoCo's wxyz quaternion,
        normalised, to Pinocchio's joint frame) and its linear velocity (world -> base axes), the
        bounded joints copied, an unbounded hinge's angle as (cos, sin)."""
        q = np.empty(self.robot.nq)
        v = qvel.copy()
        q[self._q_plain] = qpos[self._mj_plain]
        if self._q_unb.size:
            ang = qpos[self._mj_unb]
            q[self._q_unb] = np.cos(ang)
            q[self._q_unb + 1] = np.sin(ang)
        if self._free is not None:
            iq, iv, a = self._free
            w = qpos[a + 3:a + 7]
            w = w / np.linalg.norm(w)
            Mw = pin.SE3(pin.Quaternion(w[0], w[1], w[2], w[3]).toRotationMatrix(), qpos[a:a + 3].copy())
            M = self.robot.model.jointPlacements[1].inverse() * Mw
            q[iq:iq + 7] = pin.SE3ToXYZQUAT(M)
            v[iv:iv + 3] = Mw.rotation.T @ qvel[iv:iv + 3]
        return q, v

    def velocity_transform(self, q) -> np.ndarray:
        """T (nv x nv) with v_pin = T qvel at configuration q (identity for a fixed base)."""
        T = np.eye(self.robot.nv)
        if self.robot.floating_base:
            R = (self.robot.model.jointPlacements[1] * pin.XYZQUATToSE3(np.asarray(q)[:7])).rotation
            T[:3, :3] = R.T
        return T

    # ------------------------------------------------------------------ foot geometry
    def sole_corners(self) -> np.ndarray:
        """The 4 sole corners (4 x 3) in the foot frame, Contact6D's order; raises without soles."""
        if self.sole is None:
            raise ModelError("this plant has sphere feet (no sole)")
        lxp, lxn, lyp, lyn = self.sole
        return np.array([[lxp, lyp, 0.0], [lxp, -lyn, 0.0], [-lxn, -lyn, 0.0], [-lxn, lyp, 0.0]])

    def foot_lowest_z(self, q) -> dict[str, float]:
        """World height of the lowest point of each foot's collision geometry at configuration q
        (sphere feet: centre z - radius; sole feet: the lowest sole corner)."""
        pm = self.robot.model
        d = pm.createData()
        pin.framesForwardKinematics(pm, d, np.asarray(q, dtype=float))
        out = {}
        for f in self.feet:
            T = d.oMf[self.robot.frame_id(f)]
            if self.sole is None:
                out[f] = float(T.translation[2]) - self.foot_radius
            else:
                out[f] = float(np.min(T.translation[2] + self.sole_corners() @ T.rotation[2]))
        return out

    def standing_configuration(self) -> np.ndarray:
        """``robot.q0`` with the base raised (or lowered) so the lowest point of this plant's foot
        geometry touches z = 0 (equal to ``robot.standing_configuration()`` for sphere feet of the
        profile's radius). Fixed-base robots and robots without feet: ``robot.q0``."""
        r = self.robot
        q = r.q0.copy()
        if not r.floating_base or not self.feet:
            return q
        if self.sole is None:
            # same expression as RobotModel.standing_configuration, with this plant's radius
            d = r.model.createData()
            pin.framesForwardKinematics(r.model, d, q)
            zmin = min(d.oMf[r.frame_id(f)].translation[2] for f in self.feet)
            q[2] += self.foot_radius - zmin
        else:
            q[2] -= min(self.foot_lowest_z(q).values())
        return q

    # ------------------------------------------------------------------ simulation
    def reset(self, q, v=None) -> None:
        """Set the state (Pinocchio convention), time 0, clear counters; runs mj_forward."""
        v = np.zeros(self.robot.nv) if v is None else v
        qpos, qvel = self.pin_to_mj(q, v)
        d = self._data
        mujoco.mj_resetData(self._model, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        d.ctrl[:] = 0.0
        self.torque_clips = 0
        self.thrust_clips = 0
        self.last_clipped[:] = False
        mujoco.mj_forward(self._model, d)

    def step(self, tau, n: int = 1, thrust=None) -> None:
        """Apply joint torques ``tau`` (na) for ``n`` steps of ``dt``.

        With ``thrusters``: ``thrust`` = rotor squared speeds w^2 (one per rotor, required), clipped
        to ``[0, w_max^2]`` and counted in ``thrust_clips``.

        Raises :class:`InputError` for a wrong size or a NaN/inf entry. The motor hook (if any)
        runs first; then torques beyond ``tau_limit`` are clipped and counted in ``torque_clips``.
        """
        na = self.robot.na
        # (the common case, a float64 array of na finite entries, in Python floats: 1 us, the full
        # check 9 us; anything else gets the full check, which converts it or names what is wrong)
        if not (type(tau) is np.ndarray and tau.dtype is _F64 and tau.shape == (na,) and _isfinite(sum(tau.tolist()))):
            tau = vector(tau, na, "tau")
        w2 = None
        if self.thrusters is not None:
            if thrust is None:
                raise InputError("this plant has thrusters: pass thrust = rotor w^2 (one per rotor)")
            w2 = vector(thrust, len(self.thrusters.positions), "thrust")
            hi = float(self.thrusters.w_max) ** 2
            bad = (w2 < 0) | (w2 > hi * (1 + 1e-9))
            if bad.any():
                self.thrust_clips += int(bad.sum())
                w2 = np.clip(w2, 0.0, hi)
        elif thrust is not None:
            raise InputError("thrust given, but the plant was built without thrusters")
        d, m = self._data, self._model
        nb = self.robot.nb
        for _ in range(int(n)):
            t = tau
            if self._motor is not None:
                qdot = d.qvel[nb:]
                f = self._motor.torque if hasattr(self._motor, "torque") else self._motor
                t = np.asarray(f(tau, qdot.copy(), self.dt), dtype=float)
                if t.shape != tau.shape or not np.all(np.isfinite(t)):
                    raise InputError(f"motor model returned a bad torque {t!r}")
            lim, clipped = self.tau_limit, self.last_clipped
            np.greater(np.abs(t), lim, out=clipped)
            k = int(np.count_nonzero(clipped))
            if k:
                self.torque_clips += k
                t = np.clip(t, -lim, lim)
            if w2 is None:
                d.ctrl[:] = t
            else:
                d.ctrl[:t.size] = t
                d.ctrl[t.size:] = w2
            mujoco.mj_step(m, d)
            qacc = d.qacc
            if not _isfinite(sum(qacc.tolist())) and not np.all(np.isfinite(qacc)):  # (a sum that overflows: the exact test)
                raise ModelError(f"MuJoCo simulation diverged at t = {d.time:.4f} s")

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Current (q, v) in Pinocchio's convention.

        Raises:
            InputError: the simulation's state has a NaN or inf (it diverged)."""
        d = self._data
        qpos, qvel = d.qpos, d.qvel
        if not _isfinite(float(qpos.sum()) + float(qvel.sum())):  # (NaN and inf fail it)
            return self.mj_to_pin(qpos, qvel)  # (raises the error naming the entry)
        return self._to_pin(qpos, qvel)

    def apply_base_impulse(self, dv_world) -> None:
        """Add a world-frame velocity change to the base linear velocity (push tests)."""
        if not self.robot.floating_base:
            raise ModelError("apply_base_impulse needs a floating base robot")
        dv = vector(dv_world, 3, "dv_world")
        self._data.qvel[0:3] += dv  # MuJoCo's free-joint linear velocity is world-frame
        mujoco.mj_forward(self._model, self._data)

    # ------------------------------------------------------------------ plant perturbations
    def add_payload(self, mass: float, offset=(0.0, 0.0, 0.0)) -> None:
        """Fix a point mass ``mass`` (kg) to the base at ``offset`` (m, base frame), in the plant only.

        The base body becomes the union of the two: with the base's mass m1, centre of mass c1 and
        inertia I1 (about c1), and the point p = offset, m = m1 + mass, c = (m1 c1 + mass p) / m, and
        by the parallel-axis theorem I = I1 + m1 S(c1 - c) + mass S(p - c), S(d) = |d|^2 1 - d d^T.
        The model is recompiled (the state is kept; call :meth:`reset` to restart)."""
        if not self.robot.floating_base:
            raise ModelError("add_payload needs a floating base robot")
        if not (np.isfinite(mass) and mass >= 0):
            raise InputError(f"payload mass must be finite and >= 0, got {mass}")
        p = vector(offset, 3, "payload offset")
        if mass == 0:
            return
        body = self.spec.body(self.robot.model.names[1])
        m1, c1 = float(body.mass), np.array(body.ipos, dtype=float)
        xx, yy, zz, xy, xz, yz = (float(x) for x in body.fullinertia)
        I1 = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        mt = m1 + float(mass)
        c = (m1 * c1 + mass * p) / mt

        def S(d: np.ndarray) -> np.ndarray:
            return float(d @ d) * np.eye(3) - np.outer(d, d)

        I = I1 + m1 * S(c1 - c) + mass * S(p - c)
        body.mass = mt
        body.ipos = c
        body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
        self._recompile()

    def scale_masses(self, scale: float) -> None:
        """Multiply every body's mass and rotational inertia by ``scale`` (> 0), in the plant only
        (centres of mass unchanged). The model is recompiled (the state is kept)."""
        if not (np.isfinite(scale) and scale > 0):
            raise InputError(f"mass scale must be finite and > 0, got {scale}")
        for body in self.spec.bodies[1:]:  # [0] is the world
            body.mass = float(body.mass) * scale
            body.fullinertia = [float(x) * scale for x in body.fullinertia]
        self._recompile()

    def set_floor_height(self, z: float) -> None:
        """Move the floor plane to height ``z`` (m; a hole's bottom when the rest of the ground is
        ``obstacles`` boxes). The model is recompiled (the state is kept)."""
        if not np.isfinite(z):
            raise InputError(f"floor height must be finite, got {z}")
        self.spec.geom("floor").pos = [0.0, 0.0, float(z)]
        self._recompile()

    def _recompile(self) -> None:
        """Compile the edited spec; MuJoCo keeps the state and the names (so the ids) of the old model."""
        self._model, self._data = self.spec.recompile(self._model, self._data)
        mujoco.mj_forward(self._model, self._data)

    # ------------------------------------------------------------------ contacts
    def contact_forces(self) -> dict[str, np.ndarray]:
        """World-frame force the ground applies on each foot (sum over its contacts; 0 if none)."""
        out = {f: np.zeros(3) for f in self.feet}
        for foot, _, f in self._foot_contacts():
            out[foot] += f
        return out

    def _foot_contacts(self) -> list[tuple[str, int, np.ndarray]]:
        """``(foot, contact index i, world force on the foot)`` for every active foot contact.

        ``mj_contactForce`` gives the force in the contact frame, whose rows (``contact.frame``) are
        the normal and the two tangents in world axes, acting on geom2: f_world = +-F^T f_c. In Python
        floats on the batched contact arrays (24 -> 5 us a contact, CPU time on solo12: the
        per-contact struct and the 3 x 3 matmul were most of it)."""
        d, m = self._data, self._model
        if not d.ncon:
            return []
        con = d.contact
        feet, cf, frames, out = self.feet, self._cf, con.frame, []
        for i, (k1, k2) in enumerate(self._geom_foot[con.geom].tolist()):
            if k2 >= 0:
                k, s = k2, 1.0
            elif k1 >= 0:
                k, s = k1, -1.0
            else:
                continue
            mujoco.mj_contactForce(m, d, i, cf)
            f0, f1, f2 = cf.tolist()[:3]
            a, b, c, e, g, h, u, w, z = frames[i].tolist()  # the rows: normal, tangent 1, tangent 2
            out.append((feet[k], i, np.array([s * (a * f0 + e * f1 + u * f2), s * (b * f0 + g * f1 + w * f2),
                                              s * (c * f0 + h * f1 + z * f2)])))
        return out

    def foot_wrenches(self) -> dict[str, np.ndarray]:
        """Per foot: the world-frame wrench ``[f; tau]`` the ground applies on the foot geometry, the
        torque taken about the foot frame's origin (world axes, like ``Contact6D.wrench``); zeros when
        the foot touches nothing. For a sole, the centre of pressure in the foot frame is
        ``(-tau_y, tau_x) / f_z`` of ``R^T f``, ``R^T tau``."""
        out = {f: np.zeros(6) for f in self.feet}
        contacts = self._foot_contacts()
        pos = self._data.contact.pos if contacts else None
        for foot, i, f in contacts:
            # frame origin from MuJoCo's own kinematics (the state may not be in the Pinocchio model)
            o = self._foot_origin(foot)
            w = out[foot]
            w[:3] += f
            # + r x f in Python floats (np.cross costs ~10 us on 3-vectors; the same products)
            (r0, r1, r2), (f0, f1, f2) = (pos[i] - o).tolist(), f.tolist()
            w[3] += r1 * f2 - r2 * f1
            w[4] += r2 * f0 - r0 * f2
            w[5] += r0 * f1 - r1 * f0
        return out

    def contact_points(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """Every active foot-floor contact as ``(foot, world position, world force on the foot)``:
        for a flat sole on the floor, one per penetrating box vertex (the 4 corners)."""
        contacts = self._foot_contacts()
        pos = self._data.contact.pos if contacts else None
        return [(foot, pos[i].copy(), f) for foot, i, f in contacts]

    def contact_normals(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """Every active foot contact as ``(foot, world unit normal into the foot, world force on the
        foot)``: the normal of the surface the foot touches (a stair's riser as well as its tread)."""
        contacts = self._foot_contacts()
        if not contacts:
            return []
        con = self._data.contact
        frames, into = con.frame, self._geom_foot[con.geom[:, 1]] >= 0  # (the foot is geom2)
        return [(foot, (1.0 if into[i] else -1.0) * frames[i, :3], f) for foot, i, f in contacts]

    def _foot_origin(self, foot: str) -> np.ndarray:
        """World position of the foot frame's origin from MuJoCo's geom pose."""
        g = self._geom_to_foot_id[foot]
        p = self._data.geom_xpos[g]
        if self.sole is None:
            return np.array(p)
        lxp, lxn, lyp, lyn = self.sole
        centre = np.array([0.5 * (lxp - lxn), 0.5 * (lyp - lyn), 0.5 * self.sole_thickness])
        return p - self._data.geom_xmat[g].reshape(3, 3) @ centre

    def frame_contact_force(self, frame: str) -> np.ndarray:
        """World-frame force the environment applies on the sphere of ``frame`` (an ``ee_spheres``
        frame or a foot), summed over its contacts; zeros when it touches nothing."""
        gid = self._frame_geom.get(frame)
        if gid is None:
            raise InputError(f"frame {frame!r} has no contact sphere; spheres: {sorted(self._frame_geom)}")
        out = np.zeros(3)
        d, m = self._data, self._model
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if g2 == gid:
                sign = 1.0
            elif g1 == gid:
                sign = -1.0
            else:
                continue
            mujoco.mj_contactForce(m, d, i, self._cf)
            out += sign * (c.frame.reshape(3, 3).T @ self._cf[:3])
        return out

    def foot_in_contact(self) -> dict[str, bool]:
        """Whether each foot sphere has an active contact with the floor."""
        d = self._data
        if not d.ncon:
            return {f: False for f in self.feet}
        hit = set(self._geom_foot[d.contact.geom].ravel().tolist())
        return {f: k in hit for k, f in enumerate(self.feet)}

    def mass_matrix(self) -> np.ndarray:
        """MuJoCo's dense mass matrix (in MuJoCo's qvel coordinates) at the current state."""
        mujoco.mj_fullM(self._model, self._data, self._Mbuf)
        return self._Mbuf.copy()
