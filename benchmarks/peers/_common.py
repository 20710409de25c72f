"""Shared helpers for the peer benchmark scripts.

Runs inside the peer venvs (numpy + pinocchio of whatever version the peer
needs); must not import wbc or example_robot_data.

State sequence (identical for every dynamics problem, wbc must reproduce it)
----------------------------------------------------------------------------
For step index ``k = 0, 1, ...`` (warmup steps first, then timed steps, one
continuous sequence), with ``dt = 1e-3``, ``A = 0.01``, ``f = 1 Hz``,
``w = 2 pi f`` and the fixed direction ``c[i] = cos(0.5 + 1.3 i)``,
``i = 0..nv-1``::

    t_k = k * dt
    q_k = pin.integrate(model, q0, A * sin(w t_k) * c)
    v_k = A * w * cos(w t_k) * c

So step 0 is ``q = q0`` (exactly) with ``v = A w c``.  The state does not
depend on the solver's output, so every library solves the same sequence
of problems and the solution at any step can be compared.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

DT = 1e-3
AMPLITUDE = 0.01
FREQ_HZ = 1.0


def parser(problems: list[str], description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--problem", required=True, choices=problems)
    p.add_argument("--steps", type=int, default=2000, help="timed control steps")
    p.add_argument("--warmup", type=int, default=200, help="untimed steps before")
    p.add_argument("--urdf", required=True, help="absolute URDF path")
    p.add_argument("--srdf", default=None, help="SRDF with the reference configuration")
    p.add_argument("--package-dir", action="append", default=[], dest="package_dirs",
                   help="dir against which package:// URIs resolve (repeatable)")
    p.add_argument("--json", required=True, help="output file")
    p.add_argument("--dump-steps", default="0",
                   help="comma-separated step indices whose solutions are saved")
    return p


def direction(nv: int) -> np.ndarray:
    return np.cos(0.5 + 1.3 * np.arange(nv))


def state_sequence(model, q0: np.ndarray, n: int):
    """The deterministic (q_k, v_k), k < n, documented at the top of this file."""
    c = direction(model.nv)
    w = 2.0 * math.pi * FREQ_HZ
    qs, vs = [], []
    for k in range(n):
        t = k * DT
        qs.append(pin.integrate(model, q0, AMPLITUDE * math.sin(w * t) * c))
        vs.append(AMPLITUDE * w * math.cos(w * t) * c)
    return qs, vs


def reference_configuration(model, srdf: str | None, name: str) -> np.ndarray:
    if srdf is None:
        raise SystemExit(f"--srdf is required (reference configuration {name!r})")
    pin.loadReferenceConfigurations(model, srdf, False)
    try:
        return np.array(model.referenceConfigurations[name], dtype=float)
    except Exception as exc:  # pragma: no cover - message only
        raise SystemExit(f"no reference configuration {name!r} in {srdf}") from exc


def stats_us(ns: list[int] | np.ndarray) -> dict:
    a = np.asarray(ns, dtype=float) / 1e3
    if a.size == 0:
        return {}
    return {
        "median_us": float(np.median(a)),
        "p90_us": float(np.percentile(a, 90)),
        "p99_us": float(np.percentile(a, 99)),
        "mean_us": float(a.mean()),
        "min_us": float(a.min()),
        "max_us": float(a.max()),
        "n": int(a.size),
    }


def versions(**libs) -> dict:
    v = {"pinocchio": pin.__version__, "numpy": np.__version__,
         "python": platform.python_version()}
    v.update(libs)
    return v


def tolist(x):
    if isinstance(x, dict):
        return {k: tolist(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [tolist(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return x


def write_json(path: str, payload: dict) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(tolist(payload), indent=1))


def now() -> int:
    return time.perf_counter_ns()


class CheckFailed(RuntimeError):
    pass


def check(cond: bool, what: str, failures: list[str]) -> None:
    if not cond:
        failures.append(what)


def finish(path: str, payload: dict, failures: list[str]) -> None:
    payload["sane"] = not failures
    payload["failures"] = failures
    write_json(path, payload)
    t = payload.get("timing", {}).get("step", {})
    print(f"{payload.get('library')} {payload.get('problem')}: "
          f"median {t.get('median_us', float('nan')):.1f} us, "
          f"p90 {t.get('p90_us', float('nan')):.1f} us, sane={not failures}",
          flush=True)
    if failures:
        print("FAILED checks:\n  " + "\n  ".join(failures[:20]), file=sys.stderr)
        sys.exit(2)
