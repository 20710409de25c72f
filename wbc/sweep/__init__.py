"""Sweeps: many closed-loop runs of one scenario on Ray (``wbc sweep SPEC.toml``).

:mod:`.spec` parses a spec into runs, :mod:`.engine` runs them as Ray tasks (one per run, with a
time limit), :mod:`.results` writes ``runs.parquet`` and the per-run records as runs finish,
:mod:`.report` draws ``plots.png``, :mod:`.cli` is the command line. Ray and pyarrow are the
optional ``sweep`` extra (``pip install ".[sweep]"``); importing this package needs neither.
"""

from .spec import Axis, Run, SweepSpec, load_spec

__all__ = ["Axis", "Run", "SweepSpec", "load_spec"]
