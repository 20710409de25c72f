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

Every output is a preallocated float64 C-ordered array written in place. The arguments are checked
here (sizes, dtypes, contiguity, writability, finiteness, frame ids, that ``data`` belongs to
``model``) and bad input raises :class:`wbc.errors.InputError`; the C++ side checks the buffers
again, so a direct call of ``wbc._kernel`` cannot pass it a pointer of the wrong size either.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin  # loads libpinocchio_default and Boost.Python, which wbc._kernel links

from ._validate import vector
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


def _output(a: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``a`` itself if it is a writable C-contiguous float64 array of ``shape``; InputError otherwise."""
    if not isinstance(a, np.ndarray):
        raise InputError(f"{name} must be a numpy array, got {type(a).__name__}")
    if a.dtype != np.float64 or a.shape != shape:
        raise InputError(f"{name} must be a float64 array of shape {shape}, got {a.dtype} {a.shape}")
    if not a.flags.c_contiguous or not a.flags.writeable:
        raise InputError(f"{name} must be a writable C-contiguous array (the kernel writes it in place)")
    return a


def frame_id_array(model: pin.Model, frame_ids) -> np.ndarray:
    """``frame_ids`` as a C-contiguous int32 vector of valid frame indices of ``model``."""
    ids = np.asarray(frame_ids)
    if ids.ndim != 1 or (ids.size and not np.issubdtype(ids.dtype, np.integer)):
        raise InputError(f"frame_ids must be a vector of frame indices, got {ids.dtype} {ids.shape}")
    bad = ids[(ids < 0) | (ids >= model.nframes)]
    if bad.size:
        raise InputError(f"frame_ids {bad.tolist()} are not frames of the model ({model.nframes} frames)")
    return np.ascontiguousarray(ids, dtype=np.int32)


def check_model_data(model: object, data: object) -> None:
    """InputError unless ``model`` is a pinocchio.Model and ``data`` was created by it."""
    if not isinstance(model, pin.Model):
        raise InputError(f"model must be a pinocchio.Model, got {type(model).__name__}")
    if not isinstance(data, pin.Data):
        raise InputError(f"data must be a pinocchio.Data, got {type(data).__name__}")
    if data.M.shape != (model.nv, model.nv) or len(data.oMf) != model.nframes or len(data.oMi) != model.njoints:
        raise InputError("data was not created by this model (use model.createData())")


def gather(model: pin.Model, data: pin.Data, q, v, frame_ids, J: np.ndarray, pose: np.ndarray,
           acc: np.ndarray, M: np.ndarray, nle: np.ndarray, com: np.ndarray, Jcom: np.ndarray) -> None:
    """One Pinocchio pass at (q, v) and the per-frame terms, written into the given arrays.

    See the module docstring for what each output holds. ``data`` is left as
    ``pin.computeAllTerms`` + ``pin.updateFramePlacements`` leave it, so Python code that reads
    ``data`` afterwards sees the same state as on the Python path.
    """
    check_model_data(model, data)
    nq, nv = model.nq, model.nv
    q = np.ascontiguousarray(vector(q, nq, "q"))
    v = np.ascontiguousarray(vector(v, nv, "v"))
    ids = frame_id_array(model, frame_ids)
    k = ids.shape[0]
    _output(J, (6 * k, nv), "J")
    _output(pose, (k, 12), "pose")
    _output(acc, (k, 6), "acc")
    _output(M, (nv, nv), "M")
    _output(nle, (nv,), "nle")
    _output(com, (3,), "com")
    _output(Jcom, (3, nv), "Jcom")
    try:
        _kernel.gather(model, data, q, v, ids, J, pose, acc, M, nle, com, Jcom)
    except (TypeError, ValueError) as e:  # the C++ boundary's own checks (unreachable after the above)
        raise InputError(f"kernel.gather: {e}") from None


def gather_into(model: pin.Model, data: pin.Data, q, v, frame_ids, out: GatherBuffers) -> None:
    """:func:`gather` into the arrays of a :class:`GatherBuffers`."""
    gather(model, data, q, v, frame_ids, out.J, out.pose, out.acc, out.M, out.nle, out.com, out.Jcom)
