"""The single-rigid-body (SRB) model of a legged robot and its exact zero-order-hold discretisation.

State (13, Di Carlo et al., "Dynamic Locomotion in the MIT Cheetah 3 Through Convex Model-Predictive
Control", IROS 2018, eq. 16)::

    x = (Theta, p, omega, v, g)       Theta = (roll, pitch, yaw) [rad], p the CoM [m, world],
                                      omega the angular velocity [rad/s, world], v = p-dot [m/s],
                                      g = -9.81 m/s^2 (a constant state, so the model is linear)

Inputs: the ground reaction forces f_i (3 each, world) of the feet. With the body yaw psi held at
its value at the solve (roll and pitch small), the dynamics are linear time-varying::

    Theta-dot = R_z(psi)^T omega                      (eq. 12, small roll / pitch)
    p-dot     = v
    omega-dot = I_w^-1 sum_i [r_i]x f_i,              I_w = R_z(psi) I_b R_z(psi)^T   (eq. 15)
    v-dot     = sum_i f_i / m + g e_z

with r_i = foot_i - p the lever arm of foot i (the foothold at the prediction step, the planned
CoM there) and I_b the body-frame inertia about the CoM. The gyroscopic term omega x I omega is
dropped (eq. 14: small at the angular rates of locomotion).

Discretisation. The continuous state matrix A_c is nilpotent: A_c^3 = 0 (Theta and p are driven
by omega and v, v by g, and omega, g by nothing), so the matrix exponential of the zero-order hold
over a step dt is exactly::

    A_d = I + A_c dt + A_c^2 dt^2 / 2
    B_d = (I dt + A_c dt^2 / 2 + A_c^2 dt^3 / 6) B_c

(the series of e^(A s) integrated over [0, dt] stops after the A_c^2 term): no matrix
exponential is needed per solve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import InputError
from ..model.robot import RobotModel

#: state layout (slices of the 13-vector)
THETA, POS, OMEGA, VEL, GRAV = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), 12
NX = 13
G = 9.81


@dataclass(frozen=True)
class RigidBody:
    """Mass ``mass`` [kg] and body-frame inertia ``inertia`` (3x3, about the CoM) [kg m^2]."""

    mass: float
    inertia: np.ndarray

    def __post_init__(self):
        I = np.asarray(self.inertia, dtype=float)
        if not (math.isfinite(self.mass) and self.mass > 0):
            raise InputError(f"rigid body mass must be > 0 kg, got {self.mass}")
        if I.shape != (3, 3) or not np.all(np.isfinite(I)) or np.linalg.eigvalsh(0.5 * (I + I.T)).min() <= 0:
            raise InputError(f"rigid body inertia must be a symmetric positive-definite 3x3, got {I.tolist()}")
        object.__setattr__(self, "inertia", 0.5 * (I + I.T))

    @staticmethod
    def from_robot(robot: RobotModel, q=None) -> "RigidBody":
        """The composite rigid body of ``robot`` at ``q`` (default: the standing configuration) with
        the base turned to the identity: mass and the rotational block of the centroidal inertia
        (Pinocchio's ``ccrba``), which is then the body-frame inertia about the CoM."""
        q = robot.standing_configuration() if q is None else np.array(q, dtype=float)
        q[3:7] = (0.0, 0.0, 0.0, 1.0)
        d = robot.model.createData()
        pin.ccrba(robot.model, d, q, np.zeros(robot.nv))
        return RigidBody(float(d.Ig.mass), np.array(d.Ig.inertia))


def rot_z(psi: float) -> np.ndarray:
    """R_z(psi) (3x3)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def continuous_a(psi: float) -> np.ndarray:
    """A_c (13x13) at yaw ``psi`` (module docstring)."""
    A = np.zeros((NX, NX))
    A[THETA, OMEGA] = rot_z(psi).T
    A[POS, VEL] = np.eye(3)
    A[11, GRAV] = 1.0
    return A


def skew(r) -> np.ndarray:
    """[r]x with [r]x f = r x f."""
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def continuous_b(body: RigidBody, psi: float, levers: np.ndarray) -> np.ndarray:
    """B_c (13 x 3n) for the feet with lever arms ``levers`` (n x 3, world, foot - CoM)."""
    Rz = rot_z(psi)
    Iw_inv = Rz @ np.linalg.inv(body.inertia) @ Rz.T
    n = len(levers)
    B = np.zeros((NX, 3 * n))
    for i, r in enumerate(levers):
        B[OMEGA, 3 * i:3 * i + 3] = Iw_inv @ skew(r)
        B[VEL, 3 * i:3 * i + 3] = np.eye(3) / body.mass
    return B


@dataclass(frozen=True)
class Discretisation:
    """The exact ZOH maps over ``dt``: A_d = I + A dt + A^2 dt^2 / 2 and ``Bpre`` = I dt + A dt^2 / 2
    + A^2 dt^3 / 6 (so B_d = Bpre @ B_c for any B_c)."""

    dt: float
    Ad: np.ndarray
    Bpre: np.ndarray


def discretise(psi: float, dt: float) -> Discretisation:
    """The exact zero-order-hold discretisation at yaw ``psi`` over ``dt`` [s] (module docstring)."""
    if not (math.isfinite(dt) and dt > 0):
        raise InputError(f"SRB discretisation step must be > 0 s, got {dt}")
    A = continuous_a(psi)
    A2 = A @ A
    I = np.eye(NX)
    return Discretisation(dt, I + A * dt + A2 * (0.5 * dt * dt), I * dt + A * (0.5 * dt * dt) + A2 * (dt ** 3 / 6.0))


def state_from_robot(robot: RobotModel, out: np.ndarray | None = None) -> np.ndarray:
    """The SRB state (13) of ``robot``'s current update: roll, pitch, yaw of the base, the CoM and
    its velocity, the base angular velocity in world, g = -9.81."""
    x = np.empty(NX) if out is None else out
    q, v = robot.q, robot.v
    R = pin.Quaternion(q[3:7]).toRotationMatrix()
    x[THETA] = pin.rpy.matrixToRpy(R)
    x[POS] = robot.com
    x[OMEGA] = R @ v[3:6]
    x[VEL] = robot.com_velocity
    x[GRAV] = -G
    return x
