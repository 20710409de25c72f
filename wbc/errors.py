"""Errors raised by wbc. Every error names what is wrong (the frame, the vector, the task)."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(name: str, candidates: Iterable[str], n: int = 3) -> str:
    """``"; did you mean 'x', 'y'?"`` naming the closest of ``candidates`` (difflib), or ``""``."""
    close = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=n)
    return f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""


class WbcError(Exception):
    """Base class of every error wbc raises on purpose."""


class ModelError(WbcError, ValueError):
    """A robot could not be loaded, or a model query names something the robot does not have."""


class UnknownFrameError(ModelError, KeyError):
    """A frame name that the robot model does not contain."""

    def __init__(self, name: str, robot: str, candidates: list[str]):
        super().__init__(f"robot {robot!r} has no frame {name!r}{did_you_mean(name, candidates, n=4)}")
        self.name = name

    def __str__(self) -> str:  # KeyError would add quotes around the message
        return str(self.args[0])


class InputError(WbcError, ValueError):
    """A value passed at run time (a state, a target, a gain, a constructor argument) of the wrong size,
    type (complex, string) or range (NaN/inf, negative, absurd magnitude)."""


class ConfigError(WbcError, ValueError):
    """A robot profile, task stack or scenario (a file, or configuration) with unknown keys, kinds or
    values of the wrong type or range; the message names the file, the section and the key."""


class InfeasibleError(WbcError, RuntimeError):
    """A stack whose hard constraints cannot be met (the culprit level and task are named)."""
