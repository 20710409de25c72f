"""Convex MPC over the single-rigid-body model: the condensed dense QP and its solve.

Over a horizon of N steps of dt (:mod:`wbc.mpc.srb`), with the yaw held at its value at the solve::

    x_{k+1} = A_d x_k + B_d,k u_k,        k = 0 .. N-1

u_k stacks the forces of the feet in contact during step k only (a foot in the air has no force
variable: f = 0 by construction). Condensed (Di Carlo et al. 2018, eq. 27), X = (x_1 .. x_N)::

    X = S_x x_0 + S_u U,      S_x[k] = A_d^(k+1),      S_u[k, j] = A_d^(k-j) B_d,j  (j <= k)

and the QP in U alone (eq. 28-31)::

    min_U  1/2 U^T H U + f^T U,     H = S_u^T Q S_u + R,    f = S_u^T Q (S_x x_0 - X_ref)
    s.t.   |f_x|, |f_y| <= mu f_z          (friction pyramid, 4 rows per foot and step)
           f_min <= f_z <= s_k,i f_max     (normal-force bounds, simple bounds; s_k,i in [0, 1]
                                            the WBC's force ramp, 1 unless given)

Q = diag(q) per step (13 weights, the g entry 0) and R = r I (the force weight, N^-2). H is dense
(nu x nu, nu = 3 x the foot-steps in contact, at most 12 N), the constraints sparse; the QP goes to
DAQP (Arnstrom et al. 2022) warm started from the previous solution shifted by the time elapsed,
with ProxSuite's dense solver as the fall-back when DAQP reports no optimum.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..solvers.backends import QPSettings, make_backend
from . import srb

#: DAQP's infinity (a bound at or beyond it is no bound)
_INF = 1e30


@dataclass(frozen=True)
class MPCWeights:
    """State weights ``q`` (12: roll, pitch, yaw, x, y, z, wx, wy, wz, vx, vy, vz; the same every
    step) and the force weight ``r`` [N^-2]. Defaults: the MIT Cheetah open-source convex MPC's
    (``ConvexMPCLocomotion``: 0.25, 0.25, 10, 2, 2, 50, 0, 0, 0.3, 0.2, 0.2, 0.1; alpha 4e-5), with
    the roll / pitch and height-rate weights raised (measured on go2: see benchmarks/RESULTS.md)."""

    q: tuple = (5.0, 5.0, 10.0, 2.0, 2.0, 50.0, 0.05, 0.05, 0.3, 1.0, 1.0, 0.5)
    r: float = 1e-6

    def __post_init__(self):
        q = tuple(float(x) for x in self.q)
        if len(q) != 12 or not all(math.isfinite(x) and x >= 0 for x in q):
            raise InputError(f"MPC state weights must be 12 finite numbers >= 0 (roll, pitch, yaw, x, y, z, "
                             f"wx, wy, wz, vx, vy, vz), got {list(self.q)}")
        if not (math.isfinite(self.r) and self.r > 0):
            raise InputError(f"MPC force weight must be > 0, got {self.r}")
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "r", float(self.r))


@dataclass
class MPCProblem:
    """One solve's data: ``x0`` (13), ``x_ref`` (N x 13, the states at steps 1..N), ``contact``
    (N x n_feet bool: foot in contact during step k), ``levers`` (N x n_feet x 3, foot - CoM in
    world at step k), ``yaw`` (the linearisation yaw), ``dt`` [s]; ``f_scale`` (N x n_feet in
    [0, 1], or None: all 1): the normal-force bound of foot i in step k is ``f_scale[k, i] f_max``
    (the whole-body QP's contact force ramp, so the MPC plans only forces it can realise)."""

    x0: np.ndarray
    x_ref: np.ndarray
    contact: np.ndarray
    levers: np.ndarray
    yaw: float
    dt: float
    f_scale: np.ndarray | None = None


@dataclass
class MPCSolution:
    """``forces`` (N x n_feet x 3, world; 0 for feet in the air), ``states`` (N+1 x 13: x_0 and the
    prediction x_1..x_N), ``U`` (the QP's variables), ``ok`` (an optimum was found), ``method``
    ("daqp", "proxsuite" or "failed"), ``iterations``, ``solve_time_s`` (build + solve, wall) and
    ``solve_cpu_s`` (the same, this thread's CPU time: what the solve costs on a shared machine)."""

    forces: np.ndarray
    states: np.ndarray
    U: np.ndarray
    ok: bool
    method: str
    iterations: int
    solve_time_s: float
    solve_cpu_s: float = 0.0


@dataclass
class CondensedQP:
    """The dense QP ``min 1/2 U^T H U + f^T U`` s.t. ``lo <= U`` (simple bounds, first ``nu``
    entries) and ``lo <= C U <= hi`` (the rest); ``Sx``, ``Su`` the prediction maps; ``index``
    (nu/3 x 2) the (step, foot) of each force triple."""

    H: np.ndarray
    f: np.ndarray
    C: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    Sx: np.ndarray
    Su: np.ndarray
    index: np.ndarray


class ConvexMPC:
    """The convex MPC of a rigid body (module docstring).

    ``ConvexMPC(body, horizon, dt, weights=None, mu=0.6, f_min=0.0, f_max=None)``: ``horizon`` N
    steps of ``dt`` s; ``mu`` the friction coefficient of the pyramid; normal force in
    ``[f_min, f_max]`` N (f_max default: 2.5 m g, twice a pronk's landing impulse share).

    Raises:
        InputError: a horizon that is not a positive integer, dt <= 0, mu <= 0, bad force bounds.
    """

    def __init__(self, body: srb.RigidBody, horizon: int, dt: float, weights: MPCWeights | None = None,
                 mu: float = 0.6, f_min: float = 0.0, f_max: float | None = None):
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise InputError(f"MPC horizon must be an integer >= 1 step, got {horizon!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise InputError(f"MPC step dt must be > 0 s, got {dt!r}")
        if not (math.isfinite(mu) and mu > 0):
            raise InputError(f"MPC friction coefficient must be > 0, got {mu}")
        f_max = 2.5 * body.mass * srb.G if f_max is None else float(f_max)
        if not (0 <= f_min < f_max < math.inf):
            raise InputError(f"MPC normal-force bounds need 0 <= f_min < f_max < inf, got {f_min}, {f_max}")
        self.body = body
        self.N = int(horizon)
        self.dt = float(dt)
        self.weights = weights or MPCWeights()
        self.mu, self.f_min, self.f_max = float(mu), float(f_min), f_max
        q = np.zeros(srb.NX)
        q[:12] = self.weights.q
        self._sqrt_q = np.tile(np.sqrt(q), self.N)
        self._q = np.tile(q, self.N)
        self._I_inv = np.linalg.inv(body.inertia)
        self._cons: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # the QP back ends (wbc.solvers.backends): DAQP, and ProxSuite as the fall-back
        self._daqp = make_backend("daqp", QPSettings.for_mpc())
        self._prox = None
        self._last: MPCSolution | None = None
        self._last_index: np.ndarray | None = None

    # ------------------------------------------------------------------ build
    def check(self, p: MPCProblem) -> None:
        """Sizes and finiteness of ``p`` (InputError naming the field)."""
        N = self.N
        nf = p.contact.shape[1] if np.ndim(p.contact) == 2 else -1
        for name, a, shape in (("x0", p.x0, (srb.NX,)), ("x_ref", p.x_ref, (N, srb.NX)),
                               ("contact", p.contact, (N, nf)), ("levers", p.levers, (N, nf, 3))):
            if np.shape(a) != shape:
                raise InputError(f"MPC problem {name}: expected shape {shape}, got {np.shape(a)}")
            if name != "contact" and not np.all(np.isfinite(a)):
                raise InputError(f"MPC problem {name} has a NaN or inf entry")
        if abs(p.dt - self.dt) > 1e-12:
            raise InputError(f"MPC problem dt {p.dt} differs from the MPC's step {self.dt}")
        if p.f_scale is not None:
            fs = p.f_scale
            if np.shape(fs) != (N, nf):
                raise InputError(f"MPC problem f_scale: expected shape {(N, nf)}, got {np.shape(fs)}")
            if not np.all((fs >= 0.0) & (fs <= 1.0)):  # (False for NaN)
                raise InputError("MPC problem f_scale must lie in [0, 1] (a fraction of f_max)")

    def build(self, p: MPCProblem) -> CondensedQP:
        """The condensed QP of ``p`` (module docstring)."""
        N, nx = self.N, srb.NX
        disc = srb.discretise(p.yaw, p.dt)
        Apow = np.empty((N + 1, nx, nx))
        Apow[0] = np.eye(nx)
        for k in range(1, N + 1):
            Apow[k] = disc.Ad @ Apow[k - 1]
        index = np.argwhere(p.contact)            # (step, foot) of each force triple, step-major
        nc = len(index)
        Sx = Apow[1:].reshape(N * nx, nx)
        Bd = self._input_blocks(disc, p.yaw, p.levers[index[:, 0], index[:, 1]])    # (nc, 13, 3)
        # P[c, d] = A_d^d B_d,c; the block of x_{j+1} and triple c (of step k_c) is P[c, j - k_c], j >= k_c
        P = Apow[None, :N] @ Bd[:, None]                                              # (nc, N, 13, 3)
        D = np.arange(N)[:, None] - index[None, :, 0]                                 # (N, nc)
        blocks = P[np.arange(nc)[None, :], np.maximum(D, 0)]                          # (N, nc, 13, 3)
        blocks[D < 0] = 0.0
        Su = blocks.transpose(0, 2, 1, 3).reshape(N * nx, 3 * nc)
        nu = 3 * nc
        W = Su * self._sqrt_q[:, None]
        H = W.T @ W
        H[np.diag_indices(nu)] += self.weights.r
        err = Sx @ p.x0 - p.x_ref.reshape(-1)
        f = Su.T @ (self._q * err)
        C, lo, hi = self._constraints(len(index))
        if p.f_scale is not None:  # the normal-force bounds of this solve (the cached rows are read-only)
            cap = self.f_max * p.f_scale[index[:, 0], index[:, 1]]
            lo, hi = lo.copy(), hi.copy()
            hi[2:3 * len(index):3] = cap
            lo[2:3 * len(index):3] = np.minimum(self.f_min, cap)
        return CondensedQP(H, f, C, lo, hi, Sx, Su, index)

    def _input_blocks(self, disc: srb.Discretisation, yaw: float, levers: np.ndarray) -> np.ndarray:
        """B_d of each force triple (nc x 13 x 3): B_pre[:, omega] I_w^-1 [r]x + B_pre[:, v] / m."""
        Rz = srb.rot_z(yaw)
        Iw_inv = Rz @ self._I_inv @ Rz.T
        x, y, z = levers[:, 0], levers[:, 1], levers[:, 2]
        S = np.zeros((len(levers), 3, 3))
        S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -z, y, -x
        S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = z, -y, x
        return (disc.Bpre[:, srb.OMEGA] @ Iw_inv) @ S + disc.Bpre[None, :, srb.VEL] / self.body.mass

    def _constraints(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Simple bounds on every variable (f_z in [f_min, f_max], f_x, f_y free) and the 4 pyramid rows
        of each of the ``n`` force triples (built once per n; read-only)."""
        got = self._cons.get(n)
        if got is None:
            got = self._cons[n] = self._build_constraints(n)
        return got

    def _build_constraints(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        mu = self.mu
        blk = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu]])
        C = np.zeros((4 * n, 3 * n))
        for i in range(n):
            C[4 * i:4 * i + 4, 3 * i:3 * i + 3] = blk
        lo_b = np.tile([-_INF, -_INF, self.f_min], n)
        hi_b = np.tile([_INF, _INF, self.f_max], n)
        lo = np.concatenate([lo_b, np.full(4 * n, -_INF)])
        hi = np.concatenate([hi_b, np.zeros(4 * n)])
        return C, lo, hi

    # ------------------------------------------------------------------ solve
    def warm_start(self, index: np.ndarray, shift: int) -> np.ndarray:
        """A start point for the variables ``index``: the previous solution's force of the same foot
        ``shift`` steps later where it had one, else the weight share m g / (feet in contact)."""
        U0 = np.empty(3 * len(index))
        counts = np.bincount(index[:, 0], minlength=self.N) if len(index) else np.zeros(self.N, int)
        prev = {}
        if self._last is not None and self._last_index is not None:
            for j, (k, i) in enumerate(self._last_index.tolist()):
                prev[(k, i)] = j
        mg = self.body.mass * srb.G
        for j, (k, i) in enumerate(index.tolist()):
            pj = prev.get((k + shift, i))
            if pj is not None:
                U0[3 * j:3 * j + 3] = self._last.U[3 * pj:3 * pj + 3]
            else:
                U0[3 * j:3 * j + 3] = (0.0, 0.0, mg / max(counts[k], 1))
        return U0

    def solve(self, p: MPCProblem, shift: int = 1) -> MPCSolution:
        """Build and solve ``p``; ``shift``: steps elapsed since the previous solve (warm start)."""
        t0, c0 = time.perf_counter(), time.thread_time()
        self.check(p)
        qp = self.build(p)
        nu = qp.H.shape[0]
        ok, method, it = True, "daqp", 0
        if nu == 0:
            U = np.zeros(0)
        else:
            U0 = self.warm_start(qp.index, shift)
            sense = np.zeros(qp.lo.size, dtype=np.int32)
            r = self._daqp.solve(qp.H, qp.f, qp.C, qp.lo, qp.hi, sense, x0=U0)
            U, flag, it = r.x, r.flag, r.iterations
            if flag < 1 or not np.all(np.isfinite(U)):
                U, ok = self._proxsuite(qp, U0)
                method = "proxsuite" if ok else "failed"
                if not ok:
                    U = U0
        forces = np.zeros((self.N, p.contact.shape[1], 3))
        forces[qp.index[:, 0], qp.index[:, 1]] = np.reshape(U, (-1, 3))
        states = np.empty((self.N + 1, srb.NX))
        states[0] = p.x0
        states[1:] = (qp.Sx @ p.x0 + qp.Su @ U).reshape(self.N, srb.NX)
        sol = MPCSolution(forces, states, np.array(U, dtype=float), ok, method, it, time.perf_counter() - t0,
                          time.thread_time() - c0)
        self._last, self._last_index = sol, qp.index
        return sol

    def _proxsuite(self, qp: CondensedQP, U0: np.ndarray) -> tuple[np.ndarray, bool]:
        """The fall-back: ProxSuite's dense solver on the same QP (box rows folded into C)."""
        if self._prox is None:
            self._prox = make_backend("proxsuite", QPSettings.for_mpc_fallback())
        nu = qp.H.shape[0]
        C = np.vstack([np.eye(nu), qp.C])
        r = self._prox.solve(qp.H, qp.f, C, np.maximum(qp.lo, -1e20), np.minimum(qp.hi, 1e20), x0=U0, key="mpc")
        return np.array(r.x), bool(r.ok)
