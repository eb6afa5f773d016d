"""The figure of one writing run, for either robot: the pen over the reference, and the errors over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..robots.base import LetterPlan
from .common import pyplot, save_figure


def trace_figure(trace: dict, letter: LetterPlan, metrics: dict, path) -> Path:
    """The pen path on the paper over the reference (pushed samples highlighted), and the tracking
    error, the push and (where logged) the pen force over time. Coordinates are the paper's own
    axes (the letter reads upright), in mm."""
    plt = pyplot()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    axes, origin = letter.plane.axes, letter.plane.origin
    ref = (letter.reference - origin) @ axes * 1e3
    pen = (trace["pen_tip"] - origin) @ axes * 1e3
    w = trace["writing"]
    # A text's pen-up transits: gaps in both lines (no ink between the strokes).
    ref[~letter.pen_down(letter.t)] = np.nan
    ax.plot(ref[:, 0], ref[:, 1], "r--", lw=1, label="reference")
    ink = np.where(w[:, None], pen, np.nan)
    ax.plot(ink[:, 0], ink[:, 1], "k", lw=1, label="pen tip")
    pushed = np.linalg.norm(trace["push"], axis=1) > 0
    if pushed.any():
        ax.plot(pen[pushed, 0], pen[pushed, 1], ".", color="tab:orange", ms=2, label="pushed")
    ax.set_aspect("equal")
    ax.set_xlabel("x on the paper [mm]")
    ax.set_ylabel("y on the paper [mm]")
    ax.legend(fontsize=8)
    e = np.linalg.norm((trace["pen_tip"] - trace["reference"]) @ axes, axis=1) * 1e3
    t = trace["time"]
    ax2.plot(t, e, "k", lw=1, label="|p - x_ref| in the plane [mm]")
    ax2.plot(t, np.linalg.norm(trace["push"], axis=1), color="tab:orange", lw=1, label="push [N]")
    if "contact_force" in trace:
        ax2.plot(t, trace["contact_force"][:, 2], color="tab:blue", lw=0.8, label="pen force [N]")
    ax2.set_xlabel("t [s]")
    ax2.legend(fontsize=8)
    rmse = metrics.get("tracking_rmse_mm")
    fig.suptitle(f"{metrics.get('robot', '')} writing {metrics.get('source', '')}: tracking RMSE "
                 f"{float('nan') if rmse is None else rmse:.2f} mm", fontsize=10)
    return save_figure(fig, Path(path), dpi=110)
