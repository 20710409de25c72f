"""Errors raised by wbc. Every error names what is wrong (the frame, the vector, the task)."""

from __future__ import annotations


class WbcError(Exception):
    """Base class of every error wbc raises on purpose."""


class ModelError(WbcError, ValueError):
    """A robot could not be loaded, or a model query names something the robot does not have."""


class UnknownFrameError(ModelError, KeyError):
    """A frame name that the robot model does not contain."""

    def __init__(self, name: str, robot: str, candidates: list[str]):
        import difflib

        close = difflib.get_close_matches(name, candidates, n=4)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        super().__init__(f"robot {robot!r} has no frame {name!r}{hint}")
        self.name = name

    def __str__(self) -> str:  # KeyError would add quotes around the message
        return str(self.args[0])


class InputError(WbcError, ValueError):
    """A vector of the wrong size, a NaN/inf value or another malformed input."""


class ConfigError(WbcError, ValueError):
    """A robot profile or task stack file with unknown keys, kinds or values."""


class InfeasibleError(WbcError, RuntimeError):
    """A stack whose hard constraints cannot be met (the culprit level and task are named)."""
