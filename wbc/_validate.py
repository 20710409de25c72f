"""Input checks shared by every layer: one home, one clear error per bad input.

Every check takes the ``name`` of what it checks (it leads the message: "task 'com' weight", or
"reach.toml: level 0, task 1 (com): target.position") and the error class to raise:
:class:`~wbc.errors.InputError` (the default) for values passed at run time, and
:class:`~wbc.errors.ConfigError` for values read from files and configuration.

* :func:`real` -- a real numeric array (float64): no complex values (no silent cast that drops the
  imaginary part), no strings, booleans or other objects;
* :func:`scalar`, :func:`vector`, :func:`matrix` -- a real, finite number / vector / matrix of a given
  size, optionally positive or non-negative;
* :func:`per_axis` -- a scalar broadcast to, or a vector of, ``n`` finite non-negative values (gains,
  weights);
* :func:`mask` -- ``n`` booleans selecting rows; :func:`robot_model` -- a :class:`~wbc.model.RobotModel`;
* :func:`check_keys` -- a table (dict) whose keys are all allowed, an unknown key named with the
  closest allowed ones (:func:`did_you_mean`, ``difflib``).
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .errors import ConfigError, InputError, WbcError, did_you_mean  # (did_you_mean: re-exported)

__all__ = ["did_you_mean", "real", "scalar", "vector", "matrix", "finite", "per_axis", "mask", "task_options", "robot_model",
           "check_keys", "string", "boolean"]

ErrorType = type[WbcError]


def _kind_word(a: np.ndarray) -> str:
    return {"c": "complex numbers", "U": "strings", "S": "bytes", "b": "booleans", "O": "non-numeric objects",
            "M": "dates", "m": "time deltas", "V": "raw records"}.get(a.dtype.kind, f"dtype {a.dtype}")


def real(x: Any, name: str, *, error: ErrorType = InputError) -> np.ndarray:
    """``x`` as a float64 array; complex, string, boolean or object entries raise ``error``.

    A float64 array passes through without a copy. Ragged nested lists raise ``error`` too.
    """
    if isinstance(x, np.ndarray) and x.dtype == np.float64:
        return x
    if isinstance(x, (str, bytes)):
        raise error(f"{name} must be numbers, got the string {x!r}")
    try:
        a = np.asarray(x)
    except (ValueError, TypeError) as exc:  # ragged lists, objects numpy cannot hold
        raise error(f"{name} must be numbers (a scalar or a regular array), got {x!r}: {exc}") from None
    k = a.dtype.kind
    if k in "fiu":
        return a.astype(np.float64, copy=False)
    if k == "O":  # Python numbers mixed with other objects: accept only real numbers
        try:
            flat = [float(v) if isinstance(v, (int, float, np.integer, np.floating))
                    and not isinstance(v, (bool, np.bool_)) else None for v in a.ravel()]
        except (TypeError, ValueError):
            flat = [None]
        if all(v is not None for v in flat):
            return np.asarray(flat, dtype=np.float64).reshape(a.shape)
    raise error(f"{name} must be real numbers, got {_kind_word(a)} ({_short(x)})")


def _short(x: Any, limit: int = 80) -> str:
    s = repr(x)
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _finite_or_raise(a: np.ndarray, name: str, error: ErrorType) -> None:
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a.ravel()))
        raise error(f"{name} has non-finite entries (NaN or inf) at indices {bad[:10].tolist()}"
                    f"{' ...' if bad.size > 10 else ''}")


def _sign_or_raise(a: np.ndarray, name: str, positive: bool, nonnegative: bool, error: ErrorType) -> None:
    if positive and np.any(a <= 0):
        raise error(f"{name} must be > 0, got {_short(a.tolist() if a.ndim else float(a))}")
    if nonnegative and np.any(a < 0):
        raise error(f"{name} must be >= 0, got {_short(a.tolist() if a.ndim else float(a))}")


def scalar(x: Any, name: str, *, positive: bool = False, nonnegative: bool = False,
           error: ErrorType = InputError) -> float:
    """A real, finite number (``positive``: > 0, ``nonnegative``: >= 0)."""
    if isinstance(x, (bool, np.bool_)):
        raise error(f"{name} must be a number, got the boolean {x!r}")
    a = real(x, name, error=error)
    if a.ndim != 0:
        raise error(f"{name} must be a single number, got shape {a.shape}")
    v = float(a)
    if not np.isfinite(v):
        raise error(f"{name} must be finite, got {v}")
    _sign_or_raise(a, name, positive, nonnegative, error)
    return v


def vector(x: Any, size: int, name: str, *, positive: bool = False, nonnegative: bool = False,
           error: ErrorType = InputError) -> np.ndarray:
    """A real, finite vector of length ``size`` (float64)."""
    a = real(x, name, error=error)
    if a.ndim != 1:
        raise error(f"{name} must be a 1-D vector of size {size}, got shape {a.shape}")
    if a.shape[0] != size:
        raise error(f"{name} must have {size} values, got {a.shape[0]} (a vector of size {size})")
    _finite_or_raise(a, name, error)
    _sign_or_raise(a, name, positive, nonnegative, error)
    return a


def finite(x: Any, name: str, *, error: ErrorType = InputError) -> np.ndarray:
    """A real array of any shape with only finite entries."""
    a = real(x, name, error=error)
    _finite_or_raise(a, name, error)
    return a


def matrix(x: Any, shape: tuple[int, int], name: str, *, error: ErrorType = InputError) -> np.ndarray:
    """A real, finite array of the given ``shape``."""
    a = real(x, name, error=error)
    if a.shape != tuple(shape):
        raise error(f"{name} must have shape {tuple(shape)}, got {a.shape}")
    _finite_or_raise(a, name, error)
    return a


def per_axis(x: Any, n: int, name: str, *, positive: bool = False, error: ErrorType = InputError) -> np.ndarray:
    """A scalar broadcast to, or a vector of, size ``n``: finite and non-negative (gains, weights).

    ``positive``: every entry > 0 (limits). Returns a new float64 array of shape ``(n,)``.
    """
    a = real(x, name, error=error)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise error(f"{name} must be a scalar or a vector of size {n}, got shape {a.shape}")
    _finite_or_raise(a, name, error)
    _sign_or_raise(a, name, positive, not positive, error)
    return np.array(a, dtype=np.float64)


def mask(x: Any, n: int, name: str, *, error: ErrorType = InputError) -> np.ndarray:
    """A row selection: ``n`` booleans (True/False, or 0/1 integers), as a bool array."""
    if isinstance(x, (str, bytes)):
        raise error(f"{name} must be {n} booleans, got the string {x!r}")
    try:
        a = np.asarray(x)
    except (ValueError, TypeError):
        raise error(f"{name} must be {n} booleans, got {_short(x)}") from None
    if a.dtype.kind in "iu" and a.size and np.all((a == 0) | (a == 1)):
        a = a.astype(bool)
    if a.dtype.kind != "b":
        raise error(f"{name} must be {n} booleans (true/false), got {_kind_word(a) if a.dtype.kind != 'f' else 'floats'}"
                    f" ({_short(x)})")
    if a.shape != (n,):
        raise error(f"{name} must have {n} entries, got shape {a.shape}")
    return a


def task_options(name: str, dim: int, kw: dict[str, Any]) -> dict[str, Any]:
    """A built-in task's keyword options, checked before :class:`~wbc.tasks.base.Task` stores them:
    ``mask`` must be ``dim`` booleans (the base class checks ``gain``, ``kp``, ``kd``, ``weight``:
    finite, >= 0, a scalar or ``dim`` values). Returns ``kw`` with the mask as a bool array."""
    if kw.get("mask") is not None:
        kw = {**kw, "mask": mask(kw["mask"], dim, f"task {name!r} mask")}
    return kw


#: the module and name of the robot class :func:`robot_model` checks for
_ROBOT_CLASS = ("wbc.model.robot", "RobotModel")


def robot_model(robot: Any, who: str, *, error: ErrorType = InputError) -> Any:
    """``robot`` must be a :class:`~wbc.model.RobotModel` (``who`` names the object being built).

    The class is looked up among the loaded modules rather than imported (wbc.model.robot imports
    this module, and imports run one way): while wbc.model.robot is not loaded no RobotModel exists,
    so nothing can be one.

    Raises:
        ``error``: ``robot`` is not a RobotModel (its type is named).
    """
    cls = getattr(sys.modules.get(_ROBOT_CLASS[0]), _ROBOT_CLASS[1], None)
    if cls is None or not isinstance(robot, cls):
        raise error(f"{who}: robot must be a wbc RobotModel (wbc.load_robot), got {type(robot).__name__}")
    return robot


def string(x: Any, name: str, *, error: ErrorType = ConfigError) -> str:
    """A non-empty string."""
    if not isinstance(x, str) or not x:
        raise error(f"{name} must be a non-empty string, got {_short(x)}")
    return x


def boolean(x: Any, name: str, *, error: ErrorType = ConfigError) -> bool:
    """``True`` or ``False`` (not 0/1, not a string)."""
    if not isinstance(x, (bool, np.bool_)):
        raise error(f"{name} must be true or false, got {_short(x)}")
    return bool(x)


def check_keys(d: Any, allowed: Iterable[str], what: str, *, error: ErrorType = ConfigError) -> Mapping:
    """``d`` must be a table whose keys are all in ``allowed``; ``what`` names it in the message
    ("robots/x.toml: [feet]"). An unknown key gets the closest allowed ones as a hint."""
    if not isinstance(d, Mapping):
        raise error(f"{what} must be a table, got {_short(d)}")
    allowed = sorted(allowed)
    bad = sorted(str(k) for k in d if k not in allowed)
    if bad:
        def named(k: str) -> str:
            close = difflib.get_close_matches(k, allowed, n=2)
            return f"{k!r} (did you mean {' or '.join(map(repr, close))}?)" if close else repr(k)

        plural = "s" if len(bad) > 1 else ""
        raise error(f"{what}: unknown key{plural} {', '.join(named(k) for k in bad)}; allowed: {allowed}")
    return d
