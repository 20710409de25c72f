r"""Serial manipulators from standard Denavit-Hartenberg tables (docs/theory.md §2.2, §2.3).

Each row ``i = 1..n`` of the table is ``(a_i, alpha_i, d_i, theta_i)`` (standard,
"distal" DH) and the link transform is (docs/theory.md §2.2)::

    {i-1}T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)
             = [[c th, -s th c al,  s th s al, a c th],
                [s th,  c th c al, -c th s al, a s th],
                [0,     s al,       c al,      d     ],
                [0,     0,          0,         1     ]]

Joint ``i`` moves along / about ``z_{i-1}``:

* revolute 'R':  ``theta_i = q_i + theta_offset_i`` (table column 4 is an offset),
* prismatic 'P': ``d_i = q_i + d_i(table)`` (table column 3 is an offset; column 4
  is the constant joint angle).

Because ``Rz(q)`` and ``Tz(q)`` commute with ``Rz(theta) Tz(d)``, the link
transform factors as ``{i-1}T_i = Motion_z(q_i) B_i`` with the constant
``B_i = Rz(theta_off) Tz(d) Tx(a) Rx(alpha)``.  The Pinocchio model therefore
has joint ``i`` (``JointModelRZ`` / ``JointModelPZ``, named ``joint_i``)
attached at DH frame ``i-1`` (placement ``B_{i-1}`` w.r.t. joint ``i-1``,
identity for joint 1 = base frame 0), and an operational frame ``frame_i``
with placement ``B_i`` on joint ``i`` equal to DH frame ``i``; ``"ee"`` is the
last DH frame ``n``.  Pinocchio's ``q`` is the vector of the DH joint
variables ``q_i`` above, so ``oMf["frame_i"] == dh_forward(...)[i]``.

Notes on commonly printed forms (docs/theory.md §2.2-§2.3): the DH matrix above is standard. In the
planar RRR example the printed
``0T_3`` of the planar RRR arm is garbled (its last column is broken over two
matrices); it is ``[[c123, -s123, 0, l1 c1 + l2 c12 + l3 c123],
[s123, c123, 0, l1 s1 + l2 s12 + l3 s123], [0, 0, 1, 0], [0, 0, 0, 1]]``.
The "trigonometric inequalities" often listed with DH tables are identities and read
``c1 c2 + s1 s2 = c(1-2)``, ``c1 c2 - s1 s2 = c(1+2)``, ``s1 c2 - c1 s2 = s(1-2)``,
``s1 c2 + c1 s2 = s(1+2)`` (some texts write ``c12 +- s12`` on the left).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pinocchio as pin

from ..errors import InputError

__all__ = ["dh_transform", "dh_forward", "dh_jacobian", "dh_model", "parse_dh_table", "parse_joint_types"]

#: default link mass [kg] when ``masses`` is not given
DEFAULT_LINK_MASS = 0.1
#: default radius [m] of the solid sphere used for the rotational inertia
DEFAULT_LINK_RADIUS = 0.05
#: default joint limits
DEFAULT_REVOLUTE_LIMIT = np.pi
DEFAULT_PRISMATIC_LIMIT = 1.0
DEFAULT_VELOCITY_LIMIT = 10.0
DEFAULT_EFFORT_LIMIT = 100.0


def _scalar(x, name: str) -> float:
    try:
        v = float(np.asarray(x, dtype=float))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a real scalar") from exc
    if not np.isfinite(v):
        raise InputError(f"{name} must be finite, got {v}")
    return v


def parse_dh_table(table) -> np.ndarray:
    """Validate a DH table: shape (n, 4), n >= 1, finite; rows ``(a, alpha, d, theta)``."""
    try:
        T = np.asarray(table, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError("table must be a numeric (n, 4) array of rows (a, alpha, d, theta_offset)") from exc
    if T.ndim != 2 or T.shape[1] != 4 or T.shape[0] < 1:
        raise InputError(f"table must have shape (n, 4) with n >= 1 (rows a, alpha, d, theta), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputError("table contains non-finite values")
    return T


def parse_joint_types(joint_types, n: int) -> list:
    """``None`` -> all revolute; otherwise a string like ``"RRP"`` or a sequence of
    ``'R'``/``'P'`` (case-insensitive) of length ``n``."""
    if joint_types is None:
        return ["R"] * n
    types = [str(t).upper() for t in joint_types]
    if len(types) != n:
        raise InputError(f"joint_types must have {n} entries (one per DH row), got {len(types)}")
    bad = [t for t in types if t not in ("R", "P")]
    if bad:
        raise InputError(f"joint_types entries must be 'R' (revolute) or 'P' (prismatic), got {bad}")
    return types


def dh_transform(a, alpha, d, theta) -> np.ndarray:
    r"""Standard DH link transform ``{i-1}T_i`` (docs/theory.md §2.2), 4x4 numpy array."""
    a = _scalar(a, "a")
    alpha = _scalar(alpha, "alpha")
    d = _scalar(d, "d")
    theta = _scalar(theta, "theta")
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _row_params(row, jtype: str, qi: float):
    a, alpha, d, theta = row
    if jtype == "R":
        return a, alpha, d, theta + qi
    return a, alpha, d + qi, theta


def _as_q(q, n: int) -> np.ndarray:
    try:
        qv = np.asarray(q, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"q must be a numeric vector of length {n}") from exc
    if qv.shape != (n,):
        raise InputError(f"q must have {n} entries, got {qv.shape}")
    if not np.all(np.isfinite(qv)):
        raise InputError("q contains non-finite values")
    return qv


def dh_forward(table, joint_types=None, q=None) -> list:
    r"""Forward kinematics of a DH chain: the list ``[0T_0, 0T_1, ..., 0T_n]``
    (``n + 1`` 4x4 arrays, ``0T_0 = I``, so that index ``i`` is DH frame ``i``;
    docs/theory.md §2.2-§2.3), ``0T_i = 0T_{i-1} {i-1}T_i(q_i)``.  ``q`` defaults to zeros."""
    T = parse_dh_table(table)
    n = T.shape[0]
    types = parse_joint_types(joint_types, n)
    qv = np.zeros(n) if q is None else _as_q(q, n)
    out = [np.eye(4)]
    for i in range(n):
        out.append(out[-1] @ dh_transform(*_row_params(T[i], types[i], qv[i])))
    return out


def dh_jacobian(table, joint_types=None, q=None) -> np.ndarray:
    r"""Geometric Jacobian (6 x n, rows ``[v; omega]`` in the base frame, for the
    origin ``p`` of DH frame n) built column by column as in docs/theory.md §2.3::

        J_i = [z_{i-1} x (p - p_{i-1}); z_{i-1}]   revolute
        J_i = [z_{i-1};                 0      ]   prismatic
    """
    T = parse_dh_table(table)
    n = T.shape[0]
    types = parse_joint_types(joint_types, n)
    frames = dh_forward(T, types, q)
    p = frames[-1][:3, 3]
    J = np.zeros((6, n))
    for i in range(n):
        z, pi = frames[i][:3, 2], frames[i][:3, 3]
        if types[i] == "R":
            J[:3, i] = np.cross(z, p - pi)
            J[3:, i] = z
        else:
            J[:3, i] = z
    return J


def _link_inertia(mass: float, com: np.ndarray) -> pin.Inertia:
    if mass <= 0:
        return pin.Inertia.Zero()
    I = 0.4 * mass * DEFAULT_LINK_RADIUS**2 * np.eye(3)  # solid sphere
    return pin.Inertia(mass, com, I)


def _link_masses(masses, n: int) -> np.ndarray:
    """The ``n`` link masses (kg): ``DEFAULT_LINK_MASS`` each for None, else ``masses`` (a scalar or
    ``n`` entries, finite and > 0; InputError otherwise)."""
    if masses is None:
        return np.full(n, DEFAULT_LINK_MASS)
    try:
        m = np.broadcast_to(np.asarray(masses, dtype=float), (n,)).copy()
    except (TypeError, ValueError) as exc:
        raise InputError(f"masses must be a scalar or have {n} entries") from exc
    if not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise InputError(f"masses must be finite and > 0, got {m}")
    return m


def dh_model(
    table,
    joint_types: Sequence[str] | str | None = None,
    name: str = "dh_robot",
    masses=None,
) -> pin.Model:
    r"""Build a fixed-base ``pinocchio.Model`` from a standard DH table.

    Parameters
    ----------
    table : (n, 4) array_like
        Rows ``(a, alpha, d, theta_offset)`` (docs/theory.md §2.2).  For a prismatic
        joint column 3 is the offset added to ``q_i`` and column 4 the constant
        angle.
    joint_types : str or sequence of 'R'/'P', optional
        One entry per row, default all revolute.
    name : str
        ``model.name``.
    masses : float or (n,) array_like, optional
        Link masses (default ``DEFAULT_LINK_MASS`` = 0.1 kg each, must be > 0).
        Link ``i`` (moved by joint ``i``) is a small solid sphere of radius
        ``DEFAULT_LINK_RADIUS`` centred half-way between the origins of DH
        frames ``i-1`` and ``i``, which keeps the model valid for dynamics
        (positive-definite mass matrix).

    Returns
    -------
    pinocchio.Model
        Joints ``joint_1..joint_n`` (RZ or PZ), operational frames
        ``frame_1..frame_n`` at the DH frames and ``"ee"`` at DH frame ``n``.
        Position limits: ``+-pi`` (revolute) / ``+-1 m`` (prismatic); velocity
        limit 10, effort limit 100.
    """
    T = parse_dh_table(table)
    n = T.shape[0]
    types = parse_joint_types(joint_types, n)
    m = _link_masses(masses, n)
    if not isinstance(name, str):
        raise InputError("name must be a string")

    model = pin.Model()
    model.name = name
    parent = 0
    prev_frame = 0  # "universe"
    placement = pin.SE3.Identity()
    for i in range(n):
        a, alpha, d, theta = T[i]
        if types[i] == "R":
            jm = pin.JointModelRZ()
            lim = DEFAULT_REVOLUTE_LIMIT
        else:
            jm = pin.JointModelPZ()
            lim = DEFAULT_PRISMATIC_LIMIT
        jid = model.addJoint(
            parent,
            jm,
            placement,
            f"joint_{i + 1}",
            np.array([DEFAULT_EFFORT_LIMIT]),
            np.array([DEFAULT_VELOCITY_LIMIT]),
            np.array([-lim]),
            np.array([lim]),
        )
        # constant part B_i = Rz(theta) Tz(d) Tx(a) Rx(alpha), evaluated at q_i = 0
        B = pin.SE3(dh_transform(a, alpha, d, theta))
        model.appendBodyToJoint(jid, _link_inertia(float(m[i]), 0.5 * B.translation), pin.SE3.Identity())
        jframe = model.addJointFrame(jid, prev_frame)
        model.addBodyFrame(f"link_{i + 1}", jid, pin.SE3.Identity(), jframe)
        prev_frame = model.addFrame(pin.Frame(f"frame_{i + 1}", jid, jframe, B, pin.FrameType.OP_FRAME))
        parent = jid
        placement = B
    model.addFrame(pin.Frame("ee", parent, jframe, placement, pin.FrameType.OP_FRAME))
    return model
