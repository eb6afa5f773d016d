"""Figures of the encoding: Figs. 6-8 of the paper and the NLL curve (PNG files).

Every figure draws cost models it is given; none runs an algorithm (the models come from
:func:`cewrite_drake.learning.report_models.report_models` or from files).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scipy.spatial import cKDTree
from matplotlib.patches import Ellipse

from ..artifacts import CostModel
from ..learning.data import ParticleSettings
from ..learning.report_models import FIG7_ITERATIONS
from ..numerics.frames import normal_variance, weights_along
from .common import pyplot, save_figure

__all__ = ["FIG7_ITERATIONS", "cost_heat_map", "draw_encoding_figures", "fig6_particle", "fig7_iterations",
           "fig8_ellipses", "loo_likelihood", "nll_curve", "std_ellipses"]


def std_ellipses(model: CostModel, every: int):
    """Ellipses of one standard deviation of the Boltzmann density exp(-C_t) at every ``every``-th step.

    Returns (index (k,), centre (k, 2), width (k,), height (k,), angle_deg (k,)): full axis
    lengths ``2 / sqrt(2 q)`` along q_local's axes (width: the first, at phi_local from the
    tangent; height: the second), in the demos' units. The ellipses turn with the letter in
    both models and, for local-full, also against its tangent. A small ellipse is a large
    weight (stiff), a large one a small weight (compliant).
    """
    u1, _ = model.principal_frames()
    idx = np.arange(0, model.n_steps, every)
    q = model.q_local[idx]
    width = 2.0 / np.sqrt(2.0 * q[:, 0])
    height = 2.0 / np.sqrt(2.0 * q[:, 1])
    angle = np.degrees(np.arctan2(u1[idx, 1], u1[idx, 0]))
    return idx, model.x_ref[idx], width, height, angle


def cost_heat_map(model: CostModel, *, scale=1.0, resolution=(500, 200), margin=0.15):
    """``exp(-C_t(x))`` on a grid around the letter, with t the nearest point of x_ref.

    The paper's "heating" picture: an unnormalised Gaussian tube, wide where Q_t is small.
    Returns (x (nx,), y (ny,), heat (ny, nx)); positions multiplied by ``scale`` for plotting.
    """
    pts = np.concatenate([model.demos.reshape(-1, 2), model.x_ref])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = margin * (hi - lo).max()
    xs = np.linspace(lo[0] - pad, hi[0] + pad, resolution[0])
    ys = np.linspace(lo[1] - pad, hi[1] + pad, resolution[1])
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    _, nearest = cKDTree(model.x_ref).query(grid)
    e = grid - model.x_ref[nearest]
    heat = np.exp(-np.einsum("gi,gij,gj->g", e, model.Q[nearest], e))
    return xs * scale, ys * scale, heat.reshape(len(ys), len(xs))


def _draw_ellipses(ax, model: CostModel, every: int, color="tab:red", max_size=None):
    idx, centre, width, height, angle = std_ellipses(model, every)
    if max_size is not None:
        width, height = np.minimum(width, max_size), np.minimum(height, max_size)
    for c, w, h, a in zip(centre, width, height, angle):
        ax.add_patch(Ellipse(c, w, h, angle=a, fill=True, alpha=0.25, color=color, lw=0))
        ax.add_patch(Ellipse(c, w, h, angle=a, fill=False, alpha=0.8, color=color, lw=0.6))


def _plot_demos(ax, model: CostModel, scale: float = 1.0):
    """The training demos in grey, positions multiplied by ``scale``."""
    for i, d in enumerate(model.demos * scale):
        ax.plot(d[:, 0], d[:, 1], color="0.65", lw=0.8, label="demonstrations" if i == 0 else None)


def fig6_particle(model: CostModel, path: Path) -> Path:
    """Fig. 6: particle demos, x_ref, Q_t ellipses, and q_nor over the steps with the windows."""
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 6.5), gridspec_kw={"height_ratios": [1.2, 1]})
    scale = 1000.0  # metres -> mm on the plot
    _plot_demos(ax, model, scale)
    ax.plot(model.x_ref[:, 0] * scale, model.x_ref[:, 1] * scale, color="k", lw=1.6, label="learned $x_{ref}$")
    # The paper's "heating" picture: exp(-C_t(x)) over the plane, t of the nearest point of x_ref.
    x_mm, y_mm, heat = cost_heat_map(model, scale=scale)
    ax.pcolormesh(x_mm, y_mm, heat, cmap="Reds", shading="auto", alpha=0.8, zorder=0)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title("Fig. 6: particle demonstrations, $x_{ref}$ and exp(-C$_t$) (red: wide = small weight)")
    ax.legend(loc="upper left", fontsize=8)
    steps = np.arange(model.n_steps)
    # t^T Q t and n^T Q n: q_local itself for local-diagonal, the same reading for local-full.
    q = weights_along(model.Q, *model.frames())
    bx.semilogy(steps, q[:, 1] * scale**-2, color="tab:red", label="$q_{nor} = n^T Q n$ (normal)")
    bx.semilogy(steps, q[:, 0] * scale**-2, color="tab:blue", label="$q_{tan} = t^T Q t$ (tangent)")
    windows = ParticleSettings().windows
    for first, last, _ in windows:
        bx.axvspan(first, last, color="0.85")
    bx.set_xlabel("step")
    bx.set_ylabel("weight [1/mm$^2$]")
    bx.legend(fontsize=8)
    bx.set_title("perturbation windows shaded: " + ", ".join(f"[{a}, {b}] N(0, {v:g})" for a, b, v in windows))
    return save_figure(fig, path)


def fig7_iterations(model: CostModel, path: Path) -> Path:
    """Fig. 7: x_ref samples at the first iterations, starting from the straight line."""
    plt = pyplot()
    its = list(model.snapshot_iterations)
    if not its:
        raise ValueError("this cost model holds no snapshots (encode with snapshot_iterations)")
    cols = 5
    rows = int(np.ceil(len(its) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 3 * rows), sharex=True, sharey=True)
    for k, ax in enumerate(np.atleast_1d(axes).ravel()):
        if k >= len(its):
            ax.axis("off")
            continue
        _plot_demos(ax, model)
        for j, x in enumerate(model.snapshots[k]):
            ax.plot(x[:, 0], x[:, 1], color="tab:blue", lw=0.6, alpha=0.6, label="samples" if j == 0 else None)
        if len(model.snapshot_means) == len(its):
            m = model.snapshot_means[k]
            ax.plot(m[:, 0], m[:, 1], color="k", lw=1.6, label="mean ($x_{ref}$)")
        if k == 0:
            ax.legend(fontsize=7, loc="lower left")
        ax.set_title(f"iteration {its[k]}", fontsize=9)
        ax.set_aspect("equal", adjustable="box")
    fig.suptitle("Fig. 7: sampled reference trajectories over the first CEM iterations (start: a straight line)")
    return save_figure(fig, path)


def fig8_ellipses(model: CostModel, path: Path, title: str = "G") -> Path:
    """Fig. 8: demos, x_ref and local-frame ellipses; q_tan, q_nor over the phase."""
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5.2))
    _plot_demos(ax, model)
    ax.plot(model.x_ref[:, 0], model.x_ref[:, 1], color="k", lw=1.4, label="learned $x_{ref}$")
    _draw_ellipses(ax, model, every=25, max_size=20.0)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"Fig. 8: {title} ({model.precision_model}), 1-sigma ellipses of exp(-C$_t$) (small = stiff)")
    ax.legend(fontsize=8)
    q = weights_along(model.Q, *model.frames())
    bx.semilogy(model.t, q[:, 1], color="tab:red", label="$q_{nor} = n^T Q n$")
    bx.semilogy(model.t, q[:, 0], color="tab:blue", label="$q_{tan} = t^T Q t$")
    if model.precision_model != "local-diagonal":
        cx = bx.twinx()
        cx.plot(model.t, np.degrees(model.phi_local), color="tab:green", lw=0.9, label="$\\phi$ (axes from the tangent)")
        cx.set_ylabel("$\\phi$ [deg]", color="tab:green")
        cx.legend(fontsize=8, loc="lower right")
    var_nor = normal_variance(model.demos, model.x_ref)
    bx.semilogy(model.t, 1.0 / (2.0 * np.maximum(var_nor, 1e-12)), color="tab:red", ls=":", lw=0.8,
                label="1 / (2 var$_{nor}$) of the demos")
    bx.set_xlabel("phase t")
    bx.set_ylabel("weight [1/unit$^2$]")
    bx.set_ylim(np.min(q) / 3, np.max(q) * 3)
    bx.legend(fontsize=8)
    bx.set_title("weights along the local frame")
    return save_figure(fig, path)


def nll_curve(models: dict[str, CostModel], path: Path) -> Path:
    """The NLL (demo units) of the CEM mean over the iterations, one panel per model."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(models), figsize=(5 * len(models), 3.8), squeeze=False)
    for ax, (name, m) in zip(axes[0], models.items()):
        h = m.nll_history
        ax.plot(np.arange(1, len(h) + 1), h, color="tab:blue")
        ax.set_xlabel("iteration")
        ax.set_ylabel("NLL")
        ax.set_title(f"{name}: NLL (eq. 9) of the CEM mean")
        # The first iterations drop by orders of magnitude more than the rest; show the tail
        # (a model encoded with 0 or 1 iterations has no drop to zoom into).
        if len(h) and h[0] > h.min():
            ax.set_ylim(h.min() - 0.02 * (h[0] - h.min()), h.min() + 0.3 * (h[0] - h.min()))
    return save_figure(fig, path)


def loo_likelihood(per_shape: dict, path: Path, reference: str = "mean") -> Path:
    """Per-shape held-out log-likelihood per step of every model minus ``reference``'s.

    ``per_shape``: {shape: {model: {"loglik_per_step": float, ...}}} (the leave-one-out
    benchmark's medians over folds). Shapes sorted by the first model's gain.
    """
    plt = pyplot()
    shapes = list(per_shape)
    models = [m for m in next(iter(per_shape.values())) if m != reference]
    gain = {m: np.array([per_shape[s][m]["loglik_per_step"] - per_shape[s][reference]["loglik_per_step"]
                         for s in shapes]) for m in models}
    order = np.argsort(gain[models[0]])
    fig, ax = plt.subplots(figsize=(12, 4.8))
    x = np.arange(len(shapes))
    markers = "osD^vx*"
    for k, m in enumerate(models):
        ax.plot(x, gain[m][order], markers[k % len(markers)], ms=5, label=m, alpha=0.85)
    ax.axhline(0.0, color="0.4", lw=0.8)
    ax.set_xticks(x)
    ax.set_xticklabels([shapes[i] for i in order], rotation=70, fontsize=7)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylabel(f"held-out log-lik. per step - {reference}'s [nats]")
    ax.set_title("LASA leave-one-out: held-out log-likelihood per step against the plain per-time mean (median over folds)")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def draw_encoding_figures(out_dir, gshape: CostModel, particle: CostModel) -> list[Path]:
    """Write Fig. 6 (``particle``), Fig. 7 (when ``gshape`` holds snapshots), Fig. 8 (``gshape``)
    and the NLL curve of both into the folder ``out_dir`` (created); returns the written paths."""
    out_dir = Path(out_dir)
    written = [fig6_particle(particle, out_dir / "fig6_particle.png")]
    if len(gshape.snapshot_iterations):
        written.append(fig7_iterations(gshape, out_dir / "fig7_G_iterations.png"))
    written.append(fig8_ellipses(gshape, out_dir / "fig8_G_ellipses.png"))
    written.append(nll_curve({"GShape": gshape, "particle": particle}, out_dir / "nll_curve.png"))
    return written
