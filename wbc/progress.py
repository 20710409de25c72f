"""The progress bar of every closed-loop run: a ``tqdm`` bar on stderr, counted in control ticks."""

from __future__ import annotations

import sys

from tqdm import tqdm


class Progress:
    """``total`` ticks (or percent: ``unit="%"``, ``total=100``); :meth:`update` after each tick, or :meth:`fraction` from a callback that
    knows only how far it is. Disabled (``enabled=False``, or ``total <= 0``) it prints nothing.
    Use it as a context manager (or call :meth:`close`) so the bar's line is finished."""

    def __init__(self, total: int, enabled: bool = True, desc: str = "simulating", unit: str = "tick"):
        self.total = max(int(total), 0)
        self._bar = tqdm(total=self.total, disable=not enabled or self.total == 0, desc=f"  {desc}",
                         unit=unit, unit_scale=unit != "%", file=sys.stderr, leave=True, mininterval=0.25,
                         dynamic_ncols=True)

    def update(self, n: int = 1) -> None:
        """``n`` more ticks done."""
        self._bar.update(n)

    def fraction(self, f: float) -> None:
        """A fraction ``f`` in [0, 1] of the run done (the bar never moves back)."""
        k = min(self.total, max(0, int(round(f * self.total))))
        if k > self._bar.n:
            self._bar.update(k - self._bar.n)

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
