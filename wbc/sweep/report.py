"""The sweep report: ``plots.png`` from ``runs.parquet``, and the numbers behind it.

A run *survives* when it finished (status ``ok``) without falling. Panels:

* **push-recovery polar map** (when the push size is varied): for each push direction ``d``, the
  largest push size ``s`` such that every run at ``(d, s')`` survived for every tried ``s' <= s``
  (all seeds and other axes together; 0 when the smallest size already failed): the size up to
  which the push is survived without exception, drawn as a closed curve. Every tried ``(d, s)``
  is a dot coloured by its survival rate (a larger push can be survived when a smaller one was
  not: the outcome depends on the gait phase the push meets);
* **survival rate per axis value**: one bar chart per varied axis (a number axis with more than
  :data:`MAX_BARS` distinct values, e.g. a random sample, is binned into that many equal bins);
* **speed error distribution**: histogram of ``speed_error`` (m/s, the planar distance between
  the mean and the commanded velocity) over the surviving runs.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from .results import read_meta
from .spec import axis_value

MAX_BARS = 12
_COLS = 3
_PANEL_IN = 5.0
_DPI = 100


def _survived(cols: dict[str, list]) -> np.ndarray:
    return np.array([st == "ok" and f is False for st, f in zip(cols["status"], cols["fell"])], dtype=bool)


def push_map(cols: dict[str, list]) -> dict[float, dict[str, Any]]:
    """Per push direction (deg): ``largest`` size (m/s) up to which every run survived (every
    tried size not above it, all runs at each) and ``rate`` = {size: survival rate}."""
    ok = _survived(cols)
    by: dict[float, dict[float, list[bool]]] = defaultdict(lambda: defaultdict(list))
    for d, s, k in zip(cols["push_direction"], cols["push_size"], ok):
        by[float(d)][float(s)].append(bool(k))
    out = {}
    for d in sorted(by):
        rate = {s: float(np.mean(v)) for s, v in sorted(by[d].items())}
        largest = 0.0
        for s, r in rate.items():  # ascending sizes: stop at the first size not always survived
            if r < 1.0:
                break
            largest = s
        out[d] = {"largest": largest, "rate": rate}
    return out


def survival_by_axis(cols: dict[str, list], axis: str) -> tuple[list[str], list[float], list[int]]:
    """(labels, survival rates, run counts) per value of ``axis`` (binned past :data:`MAX_BARS`)."""
    ok = _survived(cols)
    vals = cols[axis]
    distinct = sorted(set(vals), key=lambda x: (x is None, x))
    if len(distinct) > MAX_BARS and all(isinstance(v, (int, float)) for v in distinct):
        x = np.asarray(vals, float)
        edges = np.linspace(x.min(), x.max(), MAX_BARS + 1)
        idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, MAX_BARS - 1)
        labels = [f"{edges[i]:.3g}-{edges[i + 1]:.3g}" for i in range(MAX_BARS)]
        rates = [float(ok[idx == i].mean()) if (idx == i).any() else math.nan for i in range(MAX_BARS)]
        return labels, rates, [int((idx == i).sum()) for i in range(MAX_BARS)]
    labels, rates, counts = [], [], []
    for v in distinct:
        m = np.array([w == v for w in vals])
        labels.append(f"{v:g}" if isinstance(v, float) else str(v))
        rates.append(float(ok[m].mean()))
        counts.append(int(m.sum()))
    return labels, rates, counts


def load_runs(path: Path) -> tuple[dict[str, list], dict[str, Any]]:
    """``runs.parquet`` as columns (lists) and its metadata."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pydict(), read_meta(path)


def write_report(runs_path: Path, png: Path) -> dict[str, Any]:
    """Draw ``png`` from ``runs_path``; returns the numbers shown (counts, the push map)."""
    from matplotlib import cm
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols, meta = load_runs(runs_path)
    for a in meta["axes"]:  # vector / component axes: one label column per axis
        if a not in cols:
            cols[a] = [str(axis_value(dict(zip(cols, row)), a)) for row in zip(*cols.values())]
    n = len(cols["run"])
    ok = _survived(cols) if n else np.zeros(0, bool)
    varied = [a for a in meta["axes"] if a in cols and len(set(cols[a])) > 1]
    has_push = "push_size" in varied or ("push_direction" in varied and any(s > 0 for s in cols["push_size"]))
    panels = (["push"] if has_push else []) + ["speed"] + varied
    rows = math.ceil(len(panels) / _COLS)
    fig = Figure(figsize=(_PANEL_IN * _COLS, _PANEL_IN * rows), dpi=_DPI)
    FigureCanvasAgg(fig)
    status_counts = {s: cols["status"].count(s) for s in sorted(set(cols["status"]))}
    fig.suptitle(f"wbc sweep {meta['name']} ({meta['scenario']}): {n} runs, {int(ok.sum())} survived, "
                 f"{sum(1 for f in cols['fell'] if f)} fell; status {status_counts}")
    stats: dict[str, Any] = {"runs": n, "survived": int(ok.sum()), "status": status_counts}
    for i, what in enumerate(panels):
        if what == "push":
            ax = fig.add_subplot(rows, _COLS, i + 1, projection="polar")
            pm = push_map(cols)
            stats["push_map"] = {d: v["largest"] for d, v in pm.items()}
            for d, v in pm.items():
                s = list(v["rate"])
                ax.scatter(np.radians([d] * len(s)), s, c=[cm.RdYlGn(v["rate"][x]) for x in s], s=25,
                           edgecolors="k", linewidths=0.3, zorder=3)
            th = np.radians(list(pm) + [next(iter(pm))])
            r = [v["largest"] for v in pm.values()]
            ax.plot(th, r + r[:1], "b-", lw=2, label="largest push survived (it and all smaller, every run)")
            ax.fill(th, r + r[:1], color="b", alpha=0.12)
            ax.set_ylim(0, 1.05 * max(max(v["rate"]) for v in pm.values()))
            ax.set_theta_zero_location("N")  # forward (+x, 0 deg) up; +y (the robot's left) to the left
            ax.set_title("push recovery: largest push survived per direction (m/s)\n"
                         "dots: tried pushes, green = all survived, red = none", fontsize=9)
            ax.legend(loc="lower left", fontsize=7, bbox_to_anchor=(-0.1, -0.15))
        elif what == "speed":
            ax = fig.add_subplot(rows, _COLS, i + 1)
            e = np.array([x for x, k in zip(cols["speed_error"], ok) if k and x is not None], float)
            if len(e):
                ax.hist(e, bins=min(30, max(5, len(e) // 3)), color="tab:blue", edgecolor="k", lw=0.3)
                ax.axvline(float(np.median(e)), color="r", ls="--", label=f"median {np.median(e):.3f} m/s")
                ax.legend(fontsize=8)
                stats["speed_error_median"] = float(np.median(e))
            else:
                ax.text(0.5, 0.5, "no surviving runs", ha="center", transform=ax.transAxes)
            ax.set_xlabel("|mean (vx, vy) - command| (m/s)")
            ax.set_ylabel("runs")
            ax.set_title("speed error of the surviving runs", fontsize=9)
        else:
            ax = fig.add_subplot(rows, _COLS, i + 1)
            labels, rates, counts = survival_by_axis(cols, what)
            x = np.arange(len(labels))
            ax.bar(x, [0 if math.isnan(r) else r for r in rates], color="tab:green", edgecolor="k", lw=0.3)
            for xi, r, c in zip(x, rates, counts):
                ax.text(xi, (0 if math.isnan(r) else r) + 0.02, f"n={c}", ha="center", fontsize=7)
            ax.set_xticks(x, labels, rotation=45 if len(labels) > 5 else 0, fontsize=7)
            ax.set_ylim(0, 1.12)
            ax.set_ylabel("survival rate")
            ax.set_title(f"survival per {what}", fontsize=9)
            stats[f"survival_by_{what}"] = dict(zip(labels, rates))
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=_DPI, format="png")
    return stats
