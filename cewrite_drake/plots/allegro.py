"""Figures of the Allegro decoding: Fig. 11 (cost of the sampled trajectories over the CEM
iterations) and Fig. 12 (the hand writing: the pen path over the letter, and snapshots), plus
the Graphviz picture of the scenario's diagram.

``python -m cewrite_drake.plots.allegro RUN_DIR [--out reports]`` draws them from the outputs
of ``cewrite simulate allegro_write_e --out RUN_DIR``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ..artifacts import JointTrajectory
from ..robots.allegro import grasp
from ..robots.allegro.kinematics import virtual_frame
from ..robots.allegro.model import hand_plant
from .common import graphviz_svg, pyplot, save_figure

FINGERS = {  # body chains drawn in the snapshots, palm first
    "index": ["link_0", "link_1", "link_2", "link_3", "link_3_tip"],
    "middle": ["link_4", "link_5", "link_6", "link_7", "link_7_tip"],
    "ring": ["link_8", "link_9", "link_10", "link_11", "link_11_tip"],
    "thumb": ["link_12", "link_13", "link_14", "link_15", "link_15_tip"],
}


def plot_cost_history(trajectory, path) -> Path:
    """Fig. 11: median, mean and the 10-90 % band and range of the sampled costs per iteration."""
    plt = pyplot()
    h = np.asarray(trajectory.cost_history)
    it = np.arange(1, len(h) + 1)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.fill_between(it, h.min(axis=1), h.max(axis=1), color="0.85", label="range of the N samples")
    ax.fill_between(it, np.percentile(h, 10, axis=1), np.percentile(h, 90, axis=1), color="0.65", label="10-90 %")
    ax.plot(it, h.mean(axis=1), color="k", lw=1.0, label="mean")
    ax.plot(it, np.median(h, axis=1), color="tab:red", lw=1.0, label="median")
    ax.plot(it, trajectory.mean_cost_history, color="tab:blue", lw=1.0, ls="--", label="CEM mean trajectory")
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("cost J = sum_t C(kappa(q_t)) + penalties")
    s = trajectory.meta.get("settings", {})
    ax.set_title(f"Fig. 11: decoding 'e' on the Allegro hand (N = {h.shape[1]}, seed {s.get('seed')})")
    ax.legend(fontsize=8)
    return save_figure(fig, path, dpi=130)


def plot_pen_path(trajectory, path, *, executed=None, executed_label="executed (PD replay, Drake)") -> Path:
    """Fig. 12 (left): the decoded and executed pen paths over the scaled reference, in mm."""
    plt = pyplot()
    origin = np.asarray(trajectory.meta["plane_origin"])
    axes = np.asarray(trajectory.meta["plane_axes"])

    def in_plane(p):
        return (np.asarray(p) - origin) @ axes * 1e3

    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    ref = in_plane(trajectory.reference)
    ax.plot(ref[:, 0], ref[:, 1], color="0.6", lw=4, label="reference x_ref (scaled)")
    pen = in_plane(trajectory.pen_tip)
    ax.plot(pen[:, 0], pen[:, 1], color="tab:blue", lw=1.2, label="decoded kappa(q)")
    if executed is not None:
        ex = in_plane(executed)
        ax.plot(ex[:, 0], ex[:, 1], color="tab:red", lw=0.8, ls="--", label=executed_label)
    ax.plot(*ref[0], "ko", ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x on the paper [mm]")
    ax.set_ylabel("y on the paper [mm]")
    m = trajectory.meta.get("metrics", {})
    ax.set_title(f"pen path: decoded RMSE {m.get('pen_rmse_mm', float('nan')):.2f} mm "
                 f"({trajectory.meta.get('letter_height_m', 0) * 1e3:.0f} mm letter)", fontsize=9)
    ax.legend(fontsize=8, loc="best")
    return save_figure(fig, path, dpi=130)


def plot_snapshots(trajectory, path, *, n: int = 5) -> Path:
    """Fig. 12 (right): the hand at ``n`` instants (finger chains from Drake's kinematics), the
    pen, and the ink written so far."""
    plt = pyplot()
    plant = hand_plant()
    context = plant.CreateDefaultContext()
    T = len(trajectory.t)
    picks = np.linspace(0, T - 1, n).astype(int)
    fig = plt.figure(figsize=(3.0 * n, 3.4))
    ink = np.asarray(trajectory.pen_tip)
    chains = []
    for i in picks:
        plant.SetPositions(context, trajectory.q[i])
        palm = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("palm_link")).translation()
        chains.append({name: np.array([palm] + [plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(b)).translation()
                                                for b in chain]) for name, chain in FINGERS.items()})
    everything = np.vstack([ink] + [p for c in chains for p in c.values()])
    lo, hi = everything.min(axis=0) - 0.005, everything.max(axis=0) + 0.005
    for k, i in enumerate(picks):
        ax = fig.add_subplot(1, n, k + 1, projection="3d")
        for name, pts in chains[k].items():
            ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", ms=2, lw=2, color="0.5" if name == "ring" else "k")
        tips = np.array([trajectory.contacts[i, j] for j in range(3)]) if trajectory.contacts.shape[1] == 3 else None
        if tips is not None:
            origin, _ = virtual_frame(*tips)
            pen = np.array([origin, ink[i]])
            ax.plot(pen[:, 0], pen[:, 1], pen[:, 2], color="tab:red", lw=3)
        ax.plot(ink[: i + 1, 0], ink[: i + 1, 1], ink[: i + 1, 2], color="tab:blue", lw=1.5)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo)
        ax.view_init(elev=20, azim=-60)
        ax.set_title(f"t = {trajectory.t[i]:.1f} s", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
    fig.suptitle("Fig. 12: snapshots of the decoded writing motion (thumb, index, middle hold the pen)", fontsize=10)
    return save_figure(fig, path, dpi=110)


def plot_grasp(path, *, pen_force_N: float = 0.7, squeeze_N: float = 1.5, friction: float = 0.8, mu: float = 1.0) -> Path:
    """The physical grasp: the pen, the three pads, their contacts, the static-balance forces the
    pads apply and the friction cones (the pads' mu and the controller's design cone), side view
    and view along the pen."""
    g = grasp.tripod_geometry()
    f = grasp.static_forces(g.contacts, g.normals, g.p_WCom, grasp.pen_wrench(g, g.p_WCom, paper_force_N=pen_force_N),
                            squeeze_N)
    ratio = grasp.friction_ratio(f, g.normals)
    plt = pyplot()
    fig = plt.figure(figsize=(11, 5))
    names = ("thumb", "index", "middle")
    colors = ("tab:green", "tab:orange", "tab:purple")
    u = np.linspace(0, 2 * np.pi, 24)
    for k, (elev, azim, title) in enumerate(((15, -100, "side"), (np.degrees(np.arcsin(g.axis[2])), 180, "along the pen"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        end = g.p_WTip + 0.07 * g.axis
        ax.plot(*np.stack([g.p_WTip, end]).T * 1e3, color="tab:red", lw=6, alpha=0.6, label="pen (4 mm radius)")
        for c, n, fc, pc, name, col, r in zip(g.contacts, g.normals, f, g.pad_centres, names, colors, ratio):
            sph = pc[:, None, None] + grasp.PAD_RADIUS * np.array([np.outer(np.cos(u), np.sin(u[:12])),
                                                                  np.outer(np.sin(u), np.sin(u[:12])),
                                                                  np.outer(np.ones_like(u), np.cos(u[:12]))])
            ax.plot_wireframe(*(sph * 1e3), color=col, alpha=0.15, lw=0.5)
            ax.scatter(*(c * 1e3), color=col, s=25)
            ax.quiver(*(c * 1e3), *(fc * 5), color=col, lw=1.5)  # 5 mm per N
            a = -n  # the cone opens along the inward normal
            e1 = np.cross(a, [0, 0, 1.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(a, e1)
            for m, ls in ((mu, "-"), (friction, ":")):
                rim = c[:, None] + 0.008 * (a[:, None] + m * (np.outer(e1, np.cos(u)) + np.outer(e2, np.sin(u))))
                ax.plot(*(rim * 1e3), color=col, ls=ls, lw=0.8)
                for i in range(0, len(u), 6):
                    ax.plot(*np.stack([c, rim[:, i]]).T * 1e3, color=col, ls=ls, lw=0.5)
            ax.text(*(pc * 1e3 + [0, 0, 14]), f"{name}\n|f| {np.linalg.norm(fc):.2f} N, ft/fn {r:.2f}", fontsize=7)
        ax.scatter(*(g.p_WTip * 1e3), color="k", s=15)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.view_init(elev=elev, azim=azim)
        ax.set_box_aspect((1, 1, 1))
        lo, hi = np.min(g.pad_centres, axis=0) * 1e3 - 20, np.max(g.pad_centres, axis=0) * 1e3 + 20
        lo[2] = 0.0
        span = (hi - lo).max()
        for setter, a0 in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo):
            setter(a0, a0 + span)
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"The tripod grasp of the physical pen: contacts, static-balance pad forces ({squeeze_N:g} N squeeze, "
                 f"{pen_force_N:g} N on the paper; arrows 5 mm/N), friction cones mu {mu:g} (solid) and {friction:g} (dotted)",
                 fontsize=9)
    return save_figure(fig, path, dpi=110)


def write_report(run_dir, out_dir="reports", *, diagram_svg=None) -> list[Path]:
    """All Allegro figures from a run folder of ``cewrite simulate allegro_write_e``."""
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    trajectory = JointTrajectory.load(run_dir / "decoded.npz")
    with np.load(run_dir / "trace.npz", allow_pickle=False) as trace:
        executed = trace["pen_tip"][trace["writing"]]
        physical = "contact_forces" in trace.files  # the physical pen's run logs the pads' forces
    # The physical pen is run by the object-level impedance, the virtual one replayed by a joint PD.
    label = "executed pen body (object impedance, Drake)" if physical else "executed (PD replay, Drake)"
    paths = [
        plot_cost_history(trajectory, out_dir / "allegro_fig11_cost.png"),
        plot_pen_path(trajectory, out_dir / "allegro_fig12_pen_path.png", executed=executed, executed_label=label),
        plot_snapshots(trajectory, out_dir / "allegro_fig12_snapshots.png"),
    ]
    if diagram_svg is not None:
        paths.append(graphviz_svg((run_dir / "diagram.dot").read_text(), diagram_svg))
    return paths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--out", default="reports")
    parser.add_argument("--diagram-svg", default=None, help="also render the run's diagram.dot to this SVG")
    args = parser.parse_args(argv)
    for p in write_report(args.run_dir, args.out, diagram_svg=args.diagram_svg):
        print(p)
    metrics = json.loads((Path(args.run_dir) / "metrics.json").read_text())
    print(json.dumps({k: v for k, v in metrics.items() if k != "scenario"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
