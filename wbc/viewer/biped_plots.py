"""PNG summary of a humanoid walking run: CoM, ZMP and DCM against the support polygon, step by step.

Uses the figure helpers of :mod:`wbc.viewer.plots` (object-oriented matplotlib on Agg).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..gaits.support import sole_corners_world
from .plots import _as, _figure, _ROW_IN, _save, stance_intervals

__all__ = ["plot_biped"]


def _top_view(_ax, t, st, fxy, yaw, sole, com, xi, xr, zmp, zr) -> None:
    """Rows 0-1: the top view (footprints of every stance, CoM, DCM and ZMP with references)."""
    T = len(t)
    ax = _ax(0, 0, 6, rs=2)
    for i, col in ((0, "C0"), (1, "C3")):
        for a, b in stance_intervals(t, st[:, i]):
            k = min(int(np.searchsorted(t, 0.5 * (a + b))), T - 1)
            c = sole_corners_world([fxy[k, i, 0], fxy[k, i, 1], yaw[k, i]], sole)
            ax.fill(c[:, 0], c[:, 1], color=col, alpha=0.15, lw=0.8, ec=col)
    ax.plot(com[:, 0], com[:, 1], "k", lw=1.2, label="CoM")
    ax.plot(xr[:, 0], xr[:, 1], "C2--", lw=1.0, label="DCM ref")
    ax.plot(xi[:, 0], xi[:, 1], "C2", lw=0.8, label="DCM")
    ax.plot(zr[:, 0], zr[:, 1], "C1--", lw=1.0, label="ZMP ref")
    ax.plot(zmp[:, 0], zmp[:, 1], "C1.", ms=0.6, alpha=0.5, label="ZMP (measured)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("top view: footprints (blue left, red right), CoM, DCM and ZMP [m]", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", ncol=5)


def _against_time(_ax, t, st, com, xi, xr, zmp, zr) -> None:
    """Row 2: forward and lateral CoM / DCM / ZMP against time, shaded by stance."""
    for j, (c0, c1, lbl) in enumerate(((0, 3, "x"), (3, 6, "y"))):
        ax = _ax(2, c0, c1)
        for i, col in ((0, "C0"), (1, "C3")):
            for a, b in stance_intervals(t, st[:, i]):
                ax.axvspan(a, b, color=col, alpha=0.06, lw=0)
        ax.plot(t, com[:, j], "k", lw=1.0, label="CoM")
        ax.plot(t, xi[:, j], "C2", lw=0.8, label="DCM")
        ax.plot(t, xr[:, j], "C2--", lw=1.0, label="DCM ref")
        ax.plot(t, zmp[:, j], "C1", lw=0.5, alpha=0.6, label="ZMP")
        ax.plot(t, zr[:, j], "C1--", lw=1.0, label="ZMP ref")
        ax.set_title(f"{lbl} [m] (shaded: stance, blue left, red right)", fontsize=9)
        if j == 0:
            ax.legend(fontsize=7, loc="upper left", ncol=5)


def _margin_and_torso(_ax, t, mg, ss, rp) -> None:
    """Row 3: the ZMP margin and the torso roll / pitch."""
    ax = _ax(3, 0, 3)
    ax.plot(t, 1e3 * mg, "C7", lw=0.6, label="all ticks")
    m_ss = np.where(ss, mg, np.nan)
    ax.plot(t, 1e3 * m_ss, "C1", lw=1.0, label="single support")
    ax.axhline(0.0, color="r", lw=0.8)
    smin = float(np.nanmin(m_ss)) if np.isfinite(m_ss).any() else float("nan")
    ax.set_title(f"ZMP margin to the support polygon [mm]  (single support min {1e3 * smin:.1f})", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    ax = _ax(3, 3, 6)
    ax.plot(t, np.degrees(rp[:, 0]), "C0", lw=1.0, label="roll")
    ax.plot(t, np.degrees(rp[:, 1]), "C1", lw=1.0, label="pitch")
    ax.set_title(f"torso roll / pitch [deg]  (band roll {np.degrees(np.ptp(rp[:, 0])):.2f}, "
                 f"pitch {np.degrees(np.ptp(rp[:, 1])):.2f})", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")


def _velocity(_ax, t, v, vc) -> None:
    """Row 4: the pelvis velocity against the command."""
    for j, lbl in enumerate(("vx [m/s]", "vy [m/s]", "wz [rad/s]")):
        ax = _ax(4, 2 * j, 2 * j + 2)
        ax.plot(t, v[:, j], "C0", lw=0.8, label="pelvis")
        ax.plot(t, vc[:, j], "k--", lw=1.2, label="command")
        ax.set_title(lbl, fontsize=9)
        if j == 0:
            ax.legend(fontsize=7, loc="best")


def _forces_torques_tick(_ax, t, f, foot_names, tau, lim, tk) -> None:
    """Row 5: the sole normal forces, max |tau| / limit and the control tick."""
    T = len(t)
    ax = _ax(5, 0, 2)
    for i, n in enumerate(foot_names):
        ax.plot(t, f[:, i, 2], lw=0.8, label=n)
    ax.set_title("sole normal force [N]", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax = _ax(5, 2, 4)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(tau) / np.where(lim > 0, lim, np.nan)
    rmax = np.nanmax(ratio, axis=1) if T else np.zeros(0)
    ax.plot(t, rmax, "k", lw=1.0)
    ax.axhline(1.0, color="r", ls="--", lw=1.0)
    ax.set_title(f"max |tau| / limit  (peak {float(np.nanmax(rmax)) if T else float('nan'):.2f})", fontsize=9)
    ax = _ax(5, 4, 6)
    ax.plot(t, tk / 1e3, "C4", lw=0.6)
    ax.set_title(f"control tick [ms]  (median {np.median(tk) / 1e3:.2f}, p99 {np.percentile(tk, 99) / 1e3:.2f})",
                 fontsize=9)
    ax.set_xlabel("t [s]", fontsize=8)


def plot_biped(path, *, t, com, zmp, zmp_ref, dcm, dcm_ref, foot_xy, foot_yaw, stance, sole, base_vel,
               base_vel_cmd, torso_rp, margin, single, contact_forces, foot_names, tau, tau_limit, tick_us,
               title=None) -> Path:
    """Multi-panel PNG of a biped run.

    Shapes (T samples): ``t`` (T,); ``com``, ``zmp`` (measured), ``zmp_ref``, ``dcm`` (measured),
    ``dcm_ref`` (T, 2) world xy [m]; ``foot_xy`` (T, 2, 2) sole origins, ``foot_yaw`` (T, 2) or None
    (flat heading); ``stance`` (T, 2) bool; ``sole`` (lxp, lxn, lyp, lyn); ``base_vel``,
    ``base_vel_cmd`` (T, 3); ``torso_rp`` (T, 2) [rad]; ``margin`` (T,) signed ZMP margin [m] (NaN
    where unknown); ``single`` (T,) bool; ``contact_forces`` (T, 2, 3); ``tau`` (T, na);
    ``tick_us`` (T,).

    Rows: top view (footprints of every stance, CoM, measured ZMP, DCM and references); lateral and
    forward CoM / ZMP / DCM against time over the support interval of the feet (shaded by stance);
    ZMP margin to the support polygon (single support marked) and the torso roll / pitch band;
    velocity vs command; sole normal forces, |tau| / limit and the control tick.
    """
    t = _as("t", t, (None,))
    T = len(t)
    com, zmp, zr, xi, xr = (_as(n, a, (T, 2)) for n, a in (("com", com), ("zmp", zmp), ("zmp_ref", zmp_ref),
                                                          ("dcm", dcm), ("dcm_ref", dcm_ref)))
    fxy = _as("foot_xy", foot_xy, (T, 2, 2))
    yaw = np.zeros((T, 2)) if foot_yaw is None else _as("foot_yaw", foot_yaw, (T, 2))
    st = np.asarray(stance, dtype=bool).reshape(T, 2)
    v, vc = _as("base_vel", base_vel, (T, 3)), _as("base_vel_cmd", base_vel_cmd, (T, 3))
    rp = _as("torso_rp", torso_rp, (T, 2))
    mg = _as("margin", margin, (T,))
    ss = np.asarray(single, dtype=bool).reshape(T)
    f = _as("contact_forces", contact_forces, (T, 2, 3))
    tau = _as("tau", tau, (T, None))
    lim = np.broadcast_to(np.asarray(tau_limit, float), (tau.shape[1],))
    tk = _as("tick_us", tick_us, (T,))
    nrows = 6
    fig = _figure(nrows)
    gs = fig.add_gridspec(nrows, 6, hspace=0.6, wspace=0.45, left=0.05, right=0.99,
                          top=1 - (0.7 if title else 0.35) / (_ROW_IN * nrows), bottom=0.45 / (_ROW_IN * nrows))
    if title:
        fig.suptitle(title, fontsize=11)

    def _ax(r, c0, c1, rs=1):
        ax = fig.add_subplot(gs[r:r + rs, c0:c1])
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        return ax

    _top_view(_ax, t, st, fxy, yaw, sole, com, xi, xr, zmp, zr)
    _against_time(_ax, t, st, com, xi, xr, zmp, zr)
    _margin_and_torso(_ax, t, mg, ss, rp)
    _velocity(_ax, t, v, vc)
    _forces_torques_tick(_ax, t, f, foot_names, tau, lim, tk)
    return _save(fig, path)
