"""Matplotlib summaries of closed-loop runs (PNG, Agg; no display needed).

Only the object-oriented matplotlib API is used (``Figure`` + Agg canvas), so
importing this module never switches the global pyplot backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["plot_run", "plot_tracking", "stance_intervals"]

_DPI = 100
_WIDTH_IN = 16.0
_ROW_IN = 2.6


def _figure(nrows):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(_WIDTH_IN, _ROW_IN * nrows), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # no bbox_inches="tight": the PNG size is exactly figsize * dpi
    fig.savefig(path, dpi=_DPI, format="png")
    return path


def _as(name, x, shape):
    """Validate and convert ``x`` to float array of ``shape`` (None = any)."""
    a = np.asarray(x, dtype=float)
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        raise InputError(f"{name}: expected shape {shape}, got {a.shape}")
    return a


def stance_intervals(t, mask):
    """Contiguous True runs of ``mask`` as (t_start, t_end) pairs; a run ends
    at the time of its first False sample (or one sample period after the last
    sample)."""
    t = np.asarray(t, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if len(t) == 0:
        return []
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    out = []
    for s, e in zip(starts, ends):
        te = t[e] if e < len(t) else t[-1] + step
        out.append((float(t[s]), float(te)))
    return out


def _velocity_row(_ax, t, v, vc) -> None:
    """Row 0: the base velocity (vx, vy, wz) against the command."""
    T = len(t)
    for j, (lbl, unit) in enumerate([("vx", "m/s"), ("vy", "m/s"), ("wz", "rad/s")]):
        ax = _ax(0, 2 * j, 2 * j + 2)
        ax.plot(t, v[:, j], "C0", lw=1.0, label="measured")
        ax.plot(t, vc[:, j], "k--", lw=1.2, label="command", zorder=3)
        rms = float(np.sqrt(np.nanmean((v[:, j] - vc[:, j]) ** 2))) if T else float("nan")
        ax.set_title(f"base {lbl} [{unit}]  (rms err {rms:.3f})", fontsize=9)
        if j == 0:
            ax.legend(fontsize=7, loc="best")


def _state_row(_ax, t, h, rpy, st) -> None:
    """Row 1: the base height, the base attitude and the solve time."""
    ax = _ax(1, 0, 2)
    ax.plot(t, h, "C2", lw=1.0)
    ax.set_title("base height [m]", fontsize=9)
    ax = _ax(1, 2, 4)
    for j, lbl in enumerate(["roll", "pitch", "yaw"]):
        ax.plot(t, np.degrees(rpy[:, j]), f"C{j}", lw=1.0, label=lbl)
    ax.set_title("base attitude [deg]", fontsize=9)
    ax.legend(fontsize=7, loc="best", ncol=3)
    ax = _ax(1, 4, 6)
    ax.plot(t, st, "C4", lw=0.8)
    finite = st[np.isfinite(st)]
    if finite.size:
        ax.axhline(np.median(finite), color="k", ls=":", lw=0.8)
        ax.set_title(
            f"solve time [us]  (median {np.median(finite):.0f}, "
            f"p99 {np.percentile(finite, 99):.0f}, max {finite.max():.0f})",
            fontsize=9,
        )
    else:
        ax.set_title("solve time [us]", fontsize=9)


def _foot_rows(_ax, t, f, sched, names, f_ref=None, f_wbc=None) -> None:
    """One panel per foot (two per row from row 2): the normal force and the force magnitude over
    the shaded scheduled-stance intervals; with ``f_ref`` (T, nf, 3) also the planner's force
    reference (the MPC's first-step force) against them, with ``f_wbc`` the whole-body QP's planned
    normal force."""
    T, nf = f.shape[0], f.shape[1]
    fz = f[:, :, 2]
    fmag = np.linalg.norm(f, axis=2)
    fmax = float(np.nanmax(fmag)) if np.isfinite(fmag).any() else 1.0
    for i in range(nf):
        r, c = 2 + i // 2, (i % 2) * 3
        ax = _ax(r, c, c + 3)
        for a, b in stance_intervals(t, sched[:, i]):
            ax.axvspan(a, b, color="0.85", lw=0, zorder=0)
        ax.plot(t, fmag[:, i], "C1", lw=2.2, alpha=0.6, label="|f|")
        ax.plot(t, fz[:, i], "C0", lw=1.0, label="f normal (z)")
        extra = ""
        if f_ref is not None:
            ax.plot(t, f_ref[:, i, 2], "k--", lw=0.9, label="MPC f_z (predicted)", zorder=3)
            ax.plot(t, np.linalg.norm(f_ref[:, i, :2], axis=1), "C3:", lw=0.9, label="MPC |f_xy|", zorder=3)
            if f_wbc is not None:
                ax.plot(t, f_wbc[:, i, 2], "C2", lw=0.7, alpha=0.8, label="WBC f_z (planned)", zorder=2)
            err = fz[:, i] - f_ref[:, i, 2]
            extra = f"; rms f_z - MPC {np.sqrt(np.nanmean(err ** 2)):.0f} N"
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylim(min(-0.05 * fmax, float(np.nanmin(fz)) if np.isfinite(fz).any() else 0.0),
                    1.1 * max(fmax, 1e-9))
        frac = float(sched[:, i].mean()) if T else 0.0
        ax.set_title(f"contact force {names[i]} [N]  (shaded: scheduled stance, "
                     f"duty {frac:.2f}{extra})", fontsize=9)
        if i == 0:
            ax.legend(fontsize=7, loc="upper right", ncol=2 if f_ref is not None else 1)


def _prediction_row(_ax, row: int, pred: dict) -> None:
    """The MPC's predicted CoM (``pred``: ``mpc_t`` (S,), ``mpc_states`` (S, N+1, 13), ``dt`` the
    step [s]): its horizon from every few solves (thin) over the measured CoM at each solve (thick,
    the solves' x_0): world vx, vy and height; the title's error is the prediction at the next
    solve's time (interpolated) minus the state measured there."""
    ts, X, dt = np.asarray(pred["mpc_t"]), np.asarray(pred["mpc_states"]), float(pred["dt"])
    hz = np.arange(X.shape[1]) * dt
    every = max(1, len(ts) // 60)
    for j, (col, lbl) in enumerate([(9, "CoM vx [m/s]"), (10, "CoM vy [m/s]"), (5, "CoM height [m]")]):
        ax = _ax(row, 2 * j, 2 * j + 2)
        for s in range(0, len(ts), every):
            ax.plot(ts[s] + hz, X[s, :, col], "C3", lw=0.6, alpha=0.6,
                    label="MPC prediction" if s == 0 else None)
        ax.plot(ts, X[:, 0, col], "C0", lw=1.4, label="measured at the solve")
        err = [np.interp(ts[s + 1] - ts[s], hz, X[s, :, col]) - X[s + 1, 0, col] for s in range(len(ts) - 1)]
        rms = float(np.sqrt(np.mean(np.square(err)))) if err else 0.0
        ax.set_title(f"{lbl}  (MPC: {len(ts)} solves, rms error at the next solve {rms:.3g})", fontsize=9)
        if j == 0:
            ax.legend(fontsize=7, loc="best")


def _torque_row(ax, t, tau, lim) -> None:
    """The last row: |tau| / limit per joint, their max and the limit line at 1."""
    T, na = tau.shape
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(tau) / np.where(lim > 0, lim, np.nan)
    for j in range(na):
        ax.plot(t, ratio[:, j], lw=0.5, alpha=0.6)
    if na:
        rmax = np.nanmax(ratio, axis=1) if np.isfinite(ratio).any() else np.zeros(T)
        ax.plot(t, rmax, "k", lw=1.3, label="max over joints")
        peak = float(np.nanmax(rmax)) if np.isfinite(rmax).any() else float("nan")
    else:
        peak = float("nan")
    ax.axhline(1.0, color="r", ls="--", lw=1.2, label="limit")
    ax.set_ylim(0.0, max(1.15, 1.05 * peak if np.isfinite(peak) else 1.15))
    ax.set_title(f"|tau| / tau_limit per joint  (peak {peak:.2f})", fontsize=9)
    ax.set_xlabel("t [s]", fontsize=8)
    ax.legend(fontsize=7, loc="upper right")


def plot_run(
    path,
    *,
    t,
    base_vel,
    base_vel_cmd,
    base_height,
    base_rpy,
    contact_forces,
    contact_schedule,
    foot_names=None,
    tau,
    tau_limit,
    solve_time_us,
    title=None,
    force_reference=None,
    prediction=None,
    force_planned=None,
) -> Path:
    """Multi-panel PNG summary of a legged run. Shapes (T samples, nf feet, na actuated joints): ``t`` (T,); ``base_vel``,
    ``base_vel_cmd`` (T, 3) = [vx, vy, wz]; ``base_height`` (T,);
    ``base_rpy`` (T, 3) [rad]; ``contact_forces`` (T, nf, 3) world frame [N];
    ``contact_schedule`` (T, nf) bool (scheduled stance); ``foot_names``
    (nf,) or None; ``tau`` (T, na) [Nm]; ``tau_limit`` (na,) or scalar [Nm];
    ``solve_time_us`` (T,); optional: ``force_reference``, ``force_planned`` (T, nf, 3): an MPC's
    forces and the QP's planned ones against the realised; ``prediction``: an MPC's solves
    (``mpc_t`` (S,), ``mpc_states`` (S, N+1, 13), ``dt``): a row of predicted over measured CoM.

    Layout: row 1 vx/vy/wz vs command; row 2 base height, roll/pitch/yaw, solve time; then one
    panel per foot (two per row) with the normal force and the force magnitude over shaded
    scheduled-stance intervals; last row |tau|/limit per joint, their max, and the limit line at
    1. The PNG is 1600 px wide and 260 px per row high. Returns the ``Path`` written.
    """
    t = _as("t", t, (None,))
    T = len(t)
    v = _as("base_vel", base_vel, (T, 3))
    vc = _as("base_vel_cmd", base_vel_cmd, (T, 3))
    h = _as("base_height", base_height, (T,))
    rpy = _as("base_rpy", base_rpy, (T, 3))
    f = _as("contact_forces", contact_forces, (T, None, 3))
    nf = f.shape[1]
    sched = np.asarray(contact_schedule, dtype=bool)
    if sched.shape != (T, nf):
        raise InputError(f"contact_schedule: expected shape {(T, nf)}, got {sched.shape}")
    tau = _as("tau", tau, (T, None))
    na = tau.shape[1]
    lim = np.broadcast_to(np.asarray(tau_limit, dtype=float), (na,))
    st = _as("solve_time_us", solve_time_us, (T,))
    names = list(foot_names) if foot_names is not None else [f"foot {i}" for i in range(nf)]
    if len(names) != nf:
        raise InputError(f"foot_names: expected {nf} names, got {len(names)}")

    f_ref, f_wbc = (None if x is None else _as(k, x, (T, nf, 3))
                    for k, x in (("force_reference", force_reference), ("force_planned", force_planned)))
    if prediction is not None and not {"mpc_t", "mpc_states", "dt"} <= set(prediction):
        raise InputError(f"prediction: needs mpc_t, mpc_states, dt, got {sorted(prediction)}")
    foot_rows = (nf + 1) // 2
    nrows = 2 + foot_rows + 1 + (prediction is not None)
    fig = _figure(nrows)
    gs = fig.add_gridspec(nrows, 6, hspace=0.55, wspace=0.45,
                          left=0.05, right=0.99, top=1 - (0.7 if title else 0.35) / (_ROW_IN * nrows),
                          bottom=0.45 / (_ROW_IN * nrows))
    if title:
        fig.suptitle(title, fontsize=11)

    def _ax(r, c0, c1):
        ax = fig.add_subplot(gs[r, c0:c1])
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        return ax

    _velocity_row(_ax, t, v, vc)
    _state_row(_ax, t, h, rpy, st)
    _foot_rows(_ax, t, f, sched, names, f_ref, f_wbc)
    if prediction is not None:
        _prediction_row(_ax, 2 + foot_rows, prediction)
    _torque_row(_ax(nrows - 1, 0, 6), t, tau, lim)
    return _save(fig, path)


def plot_tracking(path, t, reference, measured, labels, *, title=None, units="") -> Path:
    """Reference vs measured signals (arm tracking runs) as a PNG.

    ``reference``, ``measured``: (T, n) (or (T,) for one signal); ``labels``:
    n names. One panel per signal (three per row) plus an error-norm panel.
    The PNG is 1600 px wide and 260 px per row high. Returns the ``Path``.
    """
    t = _as("t", t, (None,))
    T = len(t)
    ref = np.asarray(reference, dtype=float)
    meas = np.asarray(measured, dtype=float)
    if ref.ndim == 1:
        ref = ref[:, None]
    if meas.ndim == 1:
        meas = meas[:, None]
    if ref.shape != meas.shape or ref.shape[0] != T:
        raise InputError(f"reference {ref.shape} and measured {meas.shape} must both be (T={T}, n)")
    n = ref.shape[1]
    labels = list(labels)
    if len(labels) != n:
        raise InputError(f"labels: expected {n}, got {len(labels)}")

    npanels = n + 1
    nrows = int(np.ceil(npanels / 3)) if n >= 3 else npanels
    ncols = 3 if n >= 3 else 1
    fig = _figure(nrows)
    gs = fig.add_gridspec(nrows, ncols, hspace=0.55, wspace=0.25, left=0.05, right=0.99,
                          top=1 - (0.7 if title else 0.35) / (_ROW_IN * nrows), bottom=0.45 / (_ROW_IN * nrows))
    if title:
        fig.suptitle(title, fontsize=11)
    suffix = f" [{units}]" if units else ""
    for k in range(n):
        ax = fig.add_subplot(gs[k // ncols, k % ncols])
        ax.plot(t, meas[:, k], "C0", lw=1.0, label="measured")
        ax.plot(t, ref[:, k], "k--", lw=1.2, label="reference", zorder=3)
        err = meas[:, k] - ref[:, k]
        ax.set_title(f"{labels[k]}{suffix}  (rms err {np.sqrt(np.nanmean(err ** 2)):.3g}, "
                     f"max {np.nanmax(np.abs(err)):.3g})", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        if k == 0:
            ax.legend(fontsize=7, loc="best")
    ax = fig.add_subplot(gs[n // ncols, n % ncols])
    en = np.linalg.norm(meas - ref, axis=1)
    ax.plot(t, en, "C3", lw=1.0)
    ax.set_title(f"tracking error norm{suffix}", fontsize=9)
    ax.set_xlabel("t [s]", fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=8)
    return _save(fig, path)
