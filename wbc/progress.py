"""The progress of every run (closed loops, systems, sweeps): one implementation, two renderings.

On a terminal (``stream.isatty()``) a one-line ``tqdm`` bar that redraws itself in place; on any
other stream (a log file, a pipe, a CI log) a few whole lines, one as the count passes each of
:data:`MARKS` (25, 50, 75 and 100 %), so a log holds four lines, not hundreds of ``\\r`` updates
on one line.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from tqdm import tqdm

#: percentages at which a non-terminal stream gets a line
MARKS = (25, 50, 75, 100)


class Progress:
    """``total`` steps of ``unit`` (or percent: ``unit="%"``, ``total=100``) on ``stream`` (default:
    ``sys.stderr`` at construction).

    :meth:`update` after each step, or :meth:`fraction` from a callback that knows only how far it
    is; :meth:`postfix` sets a short status shown after the count, :meth:`write` prints a message
    without breaking the bar. Disabled (``enabled=False``, or ``total <= 0``) it prints nothing. Use
    it as a context manager (or call :meth:`close`) so the bar's line is finished."""

    def __init__(self, total: int, enabled: bool = True, desc: str = "simulating", unit: str = "tick",
                 stream: TextIO | None = None):
        self.total = max(int(total), 0)
        self.n = 0
        self.desc, self.unit = desc, unit
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bool(enabled) and self.total > 0
        isatty = getattr(self.stream, "isatty", None)
        self.tty = self.enabled and callable(isatty) and bool(isatty())
        self._postfix = ""
        self._next_mark = 0  # index into MARKS of the next line to print (non-terminal)
        self._t0 = time.perf_counter()
        self._bar = tqdm(total=self.total, desc=f"  {desc}", unit=unit, unit_scale=unit != "%", file=self.stream,
                         leave=True, mininterval=0.25, dynamic_ncols=True) if self.tty else None

    def update(self, n: int = 1) -> None:
        """``n`` more steps done."""
        self.n += n
        if self._bar is not None:
            self._bar.update(n)
        elif self.enabled:
            while self._next_mark < len(MARKS) and 100 * self.n >= MARKS[self._next_mark] * self.total:
                self._line(MARKS[self._next_mark])
                self._next_mark += 1

    def fraction(self, f: float) -> None:
        """A fraction ``f`` in [0, 1] of the run done (the count never moves back)."""
        k = min(self.total, max(0, int(round(f * self.total))))
        if k > self.n:
            self.update(k - self.n)

    def postfix(self, text: str) -> None:
        """A short status shown after the count (e.g. ``"done 3, failed 0"``)."""
        self._postfix = text
        if self._bar is not None:
            self._bar.set_postfix_str(text)

    def write(self, message: str) -> None:
        """One line of ``message`` on the stream (above the bar on a terminal)."""
        if self._bar is not None:
            self._bar.write(message, file=self.stream)
        else:
            print(message, file=self.stream, flush=True)

    def _line(self, pct: int, note: str = "") -> None:
        count = "" if self.unit == "%" else f" ({self.n}/{self.total} {self.unit}s)"
        post = f", {self._postfix}" if self._postfix else ""
        elapsed = time.perf_counter() - self._t0
        print(f"  {self.desc}: {pct:3d}%{count}{note}, {elapsed:.1f} s{post}", file=self.stream, flush=True)

    def close(self) -> None:
        """Finish the bar's line (a run stopped early gets a last line with its count)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self.enabled and self.n < self.total and self._next_mark < len(MARKS):
            self._line(100 * self.n // self.total, " stopped")
            self._next_mark = len(MARKS)

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
