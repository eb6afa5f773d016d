"""Figures of the KUKA writing runs: Fig. 13 (pushes, learned vs constant), Fig. 14, stiffness ellipses.

Drawn by ``benchmarks/bench_simulate.py --reports reports`` only (so kept beside it, not in the
package).

The runs are :class:`~cewrite_drake.simulation.runner.SimulationResult` s of KUKA scenarios:
their ``trace`` arrays, their ``metrics`` and their ``plan``
(:class:`~cewrite_drake.robots.kuka.plan.WritingPlan`). The table is seen from above with the
robot at the bottom: (-y, x) in mm, so the letter reads upright.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cewrite_drake.plots.common import pyplot, save_figure


def _save(fig, path) -> Path:
    """Lay out, write (110 dpi) and close ``fig``; returns ``path``."""
    return save_figure(fig, path, dpi=110)


def _letter_axes(ax):
    ax.set_aspect("equal")
    ax.set_xlabel("-y [mm]")
    ax.set_ylabel("x [mm]")


def _ellipse_points(K, center, scale, n=40):
    """Points (n, 2) of the ellipse {center + scale * K^(1/2) u}: long axis where the arm is stiff."""
    Ks = 0.5 * (K + K.T)
    w, V = np.linalg.eigh(Ks)
    a = np.linspace(0, 2 * np.pi, n)
    u = np.stack([np.cos(a), np.sin(a)], axis=1)
    return center + scale * (u * np.sqrt(np.maximum(w, 0))) @ V.T


def _draw_ellipses(ax, plan, *, every: int, size_mm: float, lw: float) -> float:
    """Stiffness ellipses of ``plan`` every ``every`` samples (the stiffest, end samples excluded,
    drawn ``size_mm`` long); returns that largest stiffness [N/m]."""
    K = plan.gains.K
    p = plan.p_ref * 1000
    kmax = float(np.max(np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, 1, 2)))[:-every]))
    for i in range(0, len(p) - every // 2, every):
        e = _ellipse_points(K[i], p[i], size_mm / np.sqrt(kmax))
        ax.plot(-e[:, 1], e[:, 0], color="tab:blue", lw=lw)
    return kmax


def stiffness_ellipses_figure(plan, path, *, every: int = 40, title: str = "") -> Path:
    """Stiffness ellipses K_t along the letter (axis lengths ~ sqrt of the stiffness)."""
    plt = pyplot()
    path = Path(path)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    p = plan.p_ref * 1000
    ax.plot(-p[:, 1], p[:, 0], "r--", lw=1)
    kmax = _draw_ellipses(ax, plan, every=every, size_mm=6.0, lw=0.8)
    _letter_axes(ax)
    ax.set_title(title or f"stiffness ellipses ({plan.source}); longest = {kmax:.0f} N/m", fontsize=9)
    return _save(fig, path)


def fig13(learned, constant, path) -> Path:
    """Fig. 13: the pushed trace of G (learned gains) and deviation against local normal stiffness."""
    plt = pyplot()
    path = Path(path)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 5))
    for r, style, label in ((learned, "k", "learned Q_t"), (constant, "tab:green", "constant, same mean")):
        w = r.trace["writing"]
        ax.plot(-r.trace["pen_tip"][w, 1] * 1000, r.trace["pen_tip"][w, 0] * 1000, color=style, lw=0.9, label=f"pen ({label})")
    p = learned.plan.p_ref * 1000
    ax.plot(-p[:, 1], p[:, 0], "r--", lw=1, label="reference")
    for r in (learned,):
        for win in r.metrics["perturbations"]:
            t0, t1 = win["window"]
            sel = (r.trace["time"] >= t0) & (r.trace["time"] <= t1 + 0.3)
            ax.plot(-r.trace["pen_tip"][sel, 1] * 1000, r.trace["pen_tip"][sel, 0] * 1000, color="tab:orange", lw=2.5, alpha=0.6)
            i = np.searchsorted(r.trace["time"], t0)
            ax.annotate(f"k_n={win['stiffness_normal']:.0f} N/m", (-r.trace["pen_tip"][i, 1] * 1000, r.trace["pen_tip"][i, 0] * 1000),
                        fontsize=7, xytext=(5, 5), textcoords="offset points")
    _letter_axes(ax)
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title("G written with pushes (orange: pushed + 0.3 s)", fontsize=9)
    for r, marker, label in ((learned, "o", "learned Q_t"), (constant, "s", "constant stiffness")):
        k = [w["stiffness_normal"] for w in r.metrics["perturbations"]]
        d = [w["push_deviation_mm"] for w in r.metrics["perturbations"]]
        ax2.plot(k, d, marker, ms=8, label=label)
    kk = np.linspace(300, 3500, 50)
    f = learned.metrics["perturbations"][0]["magnitude_N"] if learned.metrics["perturbations"] else 0
    ax2.plot(kk, 1000 * f / kk, "k:", lw=1, label="F / k_n (static)")
    ax2.set_xlabel("local normal stiffness k_n [N/m]")
    ax2.set_ylabel("deviation caused by the push [mm]")
    ax2.legend(fontsize=8)
    return _save(fig, path)


def fig14(results: dict, path) -> Path:
    """Fig. 14: letters written with the weights learned from G (one panel per run; with four runs,
    the paper's local-frame weights on top, the global-frame control below)."""
    plt = pyplot()
    path = Path(path)
    cols = 2 if len(results) == 4 else len(results)
    rows = len(results) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 5 * rows))
    for ax, (name, r) in zip(np.ravel(axes), results.items()):
        w = r.trace["writing"]
        p = r.plan.p_ref * 1000
        ax.plot(-p[:, 1], p[:, 0], "r--", lw=1, label="reference")
        ax.plot(-r.trace["pen_tip"][w, 1] * 1000, r.trace["pen_tip"][w, 0] * 1000, "k", lw=0.9, label="pen")
        _draw_ellipses(ax, r.plan, every=40, size_mm=5.0, lw=0.6)
        _letter_axes(ax)
        ax.set_title(f"{name}: RMSE {r.metrics['tracking_rmse_mm']:.2f} mm, contour {r.metrics['contour_rmse_mm']:.2f} mm",
                     fontsize=9)
        ax.legend(fontsize=7)
    return _save(fig, path)


def learned_vs_constant_figure(learned, constant, path) -> Path:
    """Tracking error over time with learned and with constant gains (pushes shaded)."""
    plt = pyplot()
    path = Path(path)
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for r, color, label in ((learned, "k", "learned Q_t"), (constant, "tab:green", "constant (same mean)")):
        e = np.linalg.norm(r.trace["pen_tip"][:, :2] - r.trace["reference"][:, :2], axis=1) * 1000
        ax.plot(r.trace["time"], e, color=color, lw=0.9, label=f"{label}: RMSE {r.metrics['tracking_rmse_mm']:.2f} mm")
        K = r.plan.gains.K
        kn = np.einsum("ti,tij,tj->t", r.plan.normal, K, r.plan.normal)
        ax2.plot(r.plan.t, kn, color=color, lw=0.9, label=f"normal stiffness ({label})")
    for win in learned.metrics["perturbations"]:
        for a in (ax, ax2):
            a.axvspan(*win["window"], color="tab:orange", alpha=0.3)
    ax.set_ylabel("|p - x_ref| [mm]")
    ax2.set_ylabel("k_n [N/m]")
    ax2.set_yscale("log")
    ax2.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    ax2.legend(fontsize=8)
    return _save(fig, path)
