"""The output folder of a run: ``playback.html``, ``plots.png`` and ``summary.json``, written by one
function for every kind of run (legged, multirotor, fixed wing, mobile manipulator, IK stack)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np


def _json_default(x: Any):
    """numpy scalars and arrays in a summary become JSON numbers and lists."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    raise TypeError(f"summary value {x!r} ({type(x).__name__}) is not JSON serialisable")


def summary_json(summary: dict, indent: int | None = 2) -> str:
    """The summary as summary.json's text (numpy values as numbers and lists; ``indent=None``: one line)."""
    return json.dumps(summary, indent=indent, default=_json_default)


def write_run(out_dir: Path | str, summary: dict, *, model=None, visual_model=None, qs=None, dt: float | None = None,
              title: str = "", plot: Callable[[Path], object] | None = None, **playback_options) -> list[Path]:
    """Write the run's files into ``out_dir`` (created with its parents) and return their paths.

    * ``playback.html`` when ``qs`` (configurations of ``model``, one every ``dt`` s) is given:
      :func:`wbc.viewer.playback.write_playback` with ``playback_options``;
    * ``plots.png`` when ``plot`` is given: ``plot(path)`` draws it;
    * ``summary.json`` always.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if qs is not None:
        from .playback import write_playback

        write_playback(out / "playback.html", model, visual_model, qs, dt, title=title, **playback_options)
        written.append(out / "playback.html")
    if plot is not None:
        plot(out / "plots.png")
        written.append(out / "plots.png")
    (out / "summary.json").write_text(summary_json(summary))
    written.append(out / "summary.json")
    return written
