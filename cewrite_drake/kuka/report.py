"""Figures of KUKA writing runs (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def trace_figure(result, path) -> Path:
    """The pen trace over the reference, pushed sections highlighted, and the error over time."""
    plt = _plt()
    path = Path(path)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    w = result.writing
    # Table view from above, robot at the bottom: plot (-y, x) so the letter reads upright.
    ax.plot(-result.plan.p_ref[:, 1] * 1000, result.plan.p_ref[:, 0] * 1000, "r--", lw=1, label="reference")
    ax.plot(-result.p_WP[w, 1] * 1000, result.p_WP[w, 0] * 1000, "k", lw=1, label="pen tip")
    pushed = np.linalg.norm(result.push, axis=1) > 0
    if pushed.any():
        ax.plot(-result.p_WP[pushed, 1] * 1000, result.p_WP[pushed, 0] * 1000, ".", color="tab:orange", ms=2, label="pushed")
    ax.set_aspect("equal")
    ax.set_xlabel("-y [mm]")
    ax.set_ylabel("x [mm]")
    ax.legend(fontsize=8)
    e = np.linalg.norm(result.p_WP[:, :2] - result.p_ref, axis=1) * 1000
    ax2.plot(result.t, e, "k", lw=1, label="|p - x_ref| [mm]")
    ax2.plot(result.t, np.linalg.norm(result.push, axis=1), color="tab:orange", lw=1, label="push [N]")
    ax2.plot(result.t, result.f_contact[:, 2], color="tab:blue", lw=0.8, label="pen force [N]")
    ax2.set_xlabel("t [s]")
    ax2.legend(fontsize=8)
    m = result.metrics
    fig.suptitle(f"{m.get('source', '')}: RMSE {m.get('tracking_rmse_mm', float('nan')):.2f} mm, "
                 f"contact {100 * m.get('contact_fraction', float('nan')):.1f} %", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
