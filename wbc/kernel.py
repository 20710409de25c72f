"""The compiled per-tick model pass ``wbc._kernel``, behind the argument checks that keep it safe.

:func:`gather` runs, in one C++ call on Pinocchio's own ``Model``/``Data``,

* ``computeAllTerms(q, v)`` (M symmetrised from its upper triangle, as the Python binding does) and
  ``updateFramePlacements``;
* for each frame id f_i of ``frame_ids``:

  - ``J[6i:6i+6] = J_f`` (6 x nv), the LOCAL_WORLD_ALIGNED frame Jacobian [linear; angular]:
    the frame origin's velocity in world axes is ``J_f v``;
  - ``pose[i] = (R[0,:], R[1,:], R[2,:], p)``, the world placement oMf (12 numbers, m);
  - ``acc[i] = J-dot_f v`` in LOCAL_WORLD_ALIGNED, the *classical* acceleration of the frame origin
    at zero generalized acceleration (``pin.getFrameClassicalAcceleration``: the spatial drift plus
    ``omega x v``), [linear (m/s^2); angular (rad/s^2)];

* ``M`` (nv x nv, full), ``nle = b + g`` (nv), ``com = c`` (3, m) and ``Jcom`` (3 x nv).

Every output is a preallocated float64 C-ordered array written in place. Every argument is checked at
the C++ boundary before any pointer is used (wbc/csrc/views.hpp: types, dtypes, dimensions, extents,
contiguity, writability, finiteness of q and v, frame ids in range, ``data`` created by ``model``);
the wrapper here raises what it reports as :class:`wbc.errors.InputError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin  # loads libpinocchio_default and Boost.Python, which wbc._kernel links

from .errors import InputError

try:
    from . import _kernel
except ImportError as exc:  # an editable checkout that was never built, or a broken build
    raise ImportError(
        f"wbc._kernel (the compiled kernel) cannot be imported ({exc}); build it with "
        "`pip install .` (or `pip install -e .`) from the repository root"
    ) from exc


@dataclass(frozen=True)
class GatherBuffers:
    """The outputs of :func:`gather` for ``k`` frames of a model with ``nv`` velocity coordinates."""

    J: np.ndarray  # (6k, nv) LOCAL_WORLD_ALIGNED frame Jacobians, frame i in rows 6i..6i+5
    pose: np.ndarray  # (k, 12) R row-major, then p
    acc: np.ndarray  # (k, 6) classical acceleration at zero generalized acceleration [lin; ang]
    M: np.ndarray  # (nv, nv)
    nle: np.ndarray  # (nv,)
    com: np.ndarray  # (3,)
    Jcom: np.ndarray  # (3, nv)

    @classmethod
    def allocate(cls, nv: int, k: int) -> GatherBuffers:
        return cls(np.zeros((6 * k, nv)), np.zeros((k, 12)), np.zeros((k, 6)), np.zeros((nv, nv)),
                   np.zeros(nv), np.zeros(3), np.zeros((3, nv)))


def gather(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, frame_ids: np.ndarray,
           J: np.ndarray, pose: np.ndarray, acc: np.ndarray, M: np.ndarray, nle: np.ndarray,
           com: np.ndarray, Jcom: np.ndarray) -> None:
    """One Pinocchio pass at (q, v) and the per-frame terms, written into the given arrays.

    ``q`` (nq) and ``v`` (nv) are float64 arrays, ``frame_ids`` an int32 array of frame indices, the
    outputs preallocated float64 C-ordered arrays of the shapes in the module docstring (see
    :class:`GatherBuffers`). ``data`` is left as ``pin.computeAllTerms`` + ``pin.updateFramePlacements``
    leave it, so Python code that reads ``data`` afterwards sees the same state as on the Python path.

    The checks run in C++ before any pointer is used (they cost well under a microsecond, where the
    same checks in numpy would cost more than the pass itself); their error, naming the argument and
    what is wrong with it, is raised here as :class:`InputError`.
    """
    try:
        _kernel.gather(model, data, q, v, frame_ids, J, pose, acc, M, nle, com, Jcom)
    except (TypeError, ValueError) as e:
        raise InputError(f"kernel.gather: {e}") from None


def gather_into(model: pin.Model, data: pin.Data, q, v, frame_ids, out: GatherBuffers) -> None:
    """:func:`gather` into the arrays of a :class:`GatherBuffers`."""
    gather(model, data, q, v, frame_ids, out.J, out.pose, out.acc, out.M, out.nle, out.com, out.Jcom)
