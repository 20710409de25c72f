"""wbc's records: the ``wbc`` logger and its children, and a rate limit for conditions that repeat
every control tick.

wbc logs through ``logging.getLogger("wbc")`` and children named after the part that speaks
(``wbc.solver``: fallbacks, degraded, infeasible and failed ticks; ``wbc.controller``: clipped
torques and refused states; ``wbc.model``: the defaults chosen for a robot without a profile). The
package adds only a ``NullHandler``: nothing is printed until the application configures logging,
e.g. ``logging.basicConfig(level=logging.DEBUG)`` (README, "Logging"). Levels: WARNING for a tick
that returned no solution (infeasible, failed, a refused state), INFO for a default chosen,
DEBUG for a tick solved by a fallback, a degraded tick and clipped torques.

In a loop a condition that holds on every tick gives at most one record per ``period`` (1 s by
default) per condition: the first at once, then one per period saying how many like it were held
back (:class:`TickLog`).
"""

from __future__ import annotations

import logging
import time
from typing import Callable

__all__ = ["TickLog", "ROOT"]

ROOT = "wbc"  #: the name of wbc's logger


class TickLog:
    """Rate-limited records of repeated per-tick conditions, kept by the object that logs them.

    Args:
        name: the logger's name (a child of ``wbc``).
        period: seconds (of ``clock``) between two records of one condition.
        clock: the time source (``time.monotonic``).

    A record of a condition ``key`` is written if none was in the last ``period``; otherwise it is
    counted, and the next record written says ``(N more like it in the last T s)``. A logger that
    is not enabled for the level costs one ``isEnabledFor`` call and nothing is counted.
    """

    __slots__ = ("logger", "period", "clock", "_last", "_held")

    def __init__(self, name: str, period: float = 1.0, clock: Callable[[], float] = time.monotonic):
        self.logger = logging.getLogger(name)
        self.period = float(period)
        self.clock = clock
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def record(self, level: int, key: str, msg: str, *args) -> bool:
        """Log ``msg % args`` at ``level`` unless ``key`` was logged less than ``period`` ago
        (then count it). Returns whether a record was written."""
        if not self.logger.isEnabledFor(level):
            return False
        now = self.clock()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._held[key] = self._held.get(key, 0) + 1
            return False
        held = self._held.pop(key, 0)
        self._last[key] = now
        if held:
            msg = f"{msg} ({held} more like it in the last {now - last:.1f} s)"
        self.logger.log(level, msg, *args)
        return True

    def solution(self, status: str, method: str, message: str) -> None:
        """The record of one solve that was not a plain "solved" (a fallback, degraded, infeasible
        or failed): WARNING for infeasible / failed, DEBUG otherwise."""
        if status in ("infeasible", "failed"):
            self.record(logging.WARNING, status, "QP %s (%s): %s", status, method, message)
        elif status == "degraded":
            self.record(logging.DEBUG, status, "QP degraded (%s): %s", method, message)
        else:
            self.record(logging.DEBUG, "fallback", "QP %s by a fallback (%s)", status, method)
