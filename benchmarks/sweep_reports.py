"""Tables and figures of the shipped sweeps, from a sweep folder's results.csv.

Usage::

    python benchmarks/sweep_reports.py lasa_loo DIR [--out reports]
    python benchmarks/sweep_reports.py kuka_push_monte_carlo DIR [--out reports]
    python benchmarks/sweep_reports.py kuka_R_tool_grid DIR [--out reports]
    python benchmarks/sweep_reports.py kuka_real_monte_carlo DIR [--out reports]
    python benchmarks/sweep_reports.py allegro_real_monte_carlo DIR [--out reports]
    python benchmarks/sweep_reports.py allegro_ideal_monte_carlo DIR [--out reports]

Prints one JSON document (the summary numbers) and writes ``reports/lasa_loo.{md,json,png}``,
``reports/sweep_kuka_push_monte_carlo.{md,png}``, ``reports/sweep_kuka_R_tool_grid.{md,png}``,
``reports/sweep_kuka_real_monte_carlo.md`` or ``reports/sweep_allegro_{real,ideal}_monte_carlo.md``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from _provenance import stamped
from cewrite_drake.files import atomic_write_text
from cewrite_drake.plots.common import pyplot, save_figure

MODELS = ("ours", "mean", "tangent_normal", "gmr", "promp")


def read(folder):
    path = Path(folder) / "results.csv"
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    sweep = json.loads((Path(folder) / "sweep.json").read_text())
    return rows, sweep


def num(row, key):
    v = row.get(key, "")
    return float(v) if v not in ("", None) else math.nan


# ------------------------------------------------------------------------------------ LASA


def lasa_loo(rows, sweep, out: Path):
    ok = [r for r in rows if r["status"] == "ok"]
    models = [m for m in MODELS if f"{m}.loglik_per_step" in ok[0]]
    ll = {m: np.array([num(r, f"{m}.loglik_per_step") for r in ok]) for m in models}
    rmse = {m: np.array([num(r, f"{m}.rmse") for r in ok]) for m in models}
    shapes = sorted({r["shape"] for r in ok}, key=str.lower)
    folds = sorted({int(r["heldout"]) for r in ok})

    def wins(mask):
        stack = np.stack([ll[m][mask] for m in models])
        return dict(Counter(models[i] for i in np.argmax(stack, axis=0)))

    def wins_among(mask, among):
        stack = np.stack([ll[m][mask] for m in among])
        return dict(Counter(among[i] for i in np.argmax(stack, axis=0)))

    every = np.ones(len(ok), bool)
    fold6 = np.array([int(r["heldout"]) == 6 for r in ok])
    # Per shape: the mean over its folds (one number per shape and model).
    per_shape = {m: {s: float(np.mean([ll[m][i] for i, r in enumerate(ok) if r["shape"] == s])) for s in shapes}
                 for m in models}
    shape_stack = np.array([[per_shape[m][s] for s in shapes] for m in models])
    shape_wins = dict(Counter(models[i] for i in np.argmax(shape_stack, axis=0)))
    gain = {m: float(np.median(ll[m] - ll["mean"])) for m in models}
    ratio = np.array([num(r, "rmse_ratio") for r in ok])
    worst = int(np.nanargmax(ratio))
    summary = {
        "tasks": len(rows), "ok": len(ok), "shapes": len(shapes), "folds": folds, "models": models,
        "wins_loglik_all_tasks": wins(every), "wins_loglik_heldout_6": wins(fold6),
        # The four models of the review's measurement (without our family's closed form):
        "wins_loglik_heldout_6_ours_gmr_promp_mean": wins_among(fold6, [m for m in models if m != "tangent_normal"]),
        "wins_loglik_all_tasks_ours_gmr_promp_mean": wins_among(every, [m for m in models if m != "tangent_normal"]),
        "wins_loglik_per_shape_mean_over_folds": shape_wins,
        "median_loglik_gain_over_mean_nats": gain,
        "median_loglik_gain_over_mean_heldout_6": {m: float(np.median(ll[m][fold6] - ll["mean"][fold6])) for m in models},
        "ours_minus_tangent_normal_median": float(np.median(ll["ours"] - ll["tangent_normal"])) if "tangent_normal" in ll else None,
        "rmse_ratio_median": float(np.nanmedian(ratio)), "rmse_ratio_p90": float(np.nanpercentile(ratio, 90)),
        "rmse_ratio_worst": {"ratio": float(ratio[worst]), "shape": ok[worst]["shape"], "heldout": int(ok[worst]["heldout"])},
        "rmse_ratio_heldout_6_median": float(np.nanmedian(ratio[fold6])),
        "rmse_ratio_heldout_6_worst": {"ratio": float(np.nanmax(ratio[fold6])),
                                       "shape": ok[int(np.flatnonzero(fold6)[np.nanargmax(ratio[fold6])])]["shape"]},
        "median_rmse": {m: float(np.median(rmse[m])) for m in models},
        "task_cpu_s_median": float(np.median([num(r, "cpu_s") for r in ok])),
        "fit_s_median": {m: float(np.nanmedian([num(r, f"{m}.fit_s") for r in ok])) for m in models if m != "ours"},
    }
    lines = [
        "# Leave-one-out over LASA: our encoding and its peers",
        "",
        f"`cewrite sweep lasa_loo --out DIR --workers 2`, then `python benchmarks/sweep_reports.py lasa_loo DIR`: "
        f"{len(ok)} of {len(rows)} tasks ok, {len(shapes)} shapes x folds {folds} (each trained on the other six demos, "
        "default encode settings, seed 0). Every model is a per-time 2-D Gaussian scored on the held-out demo "
        "(`cewrite_drake.learning.heldout`), all with the encoding's variance floor.",
        "",
        "Models: **ours** (x_ref, covariance (2 Q_t)^-1); **mean** (per-time mean and covariance); **tangent_normal** "
        "(per-time mean, variances diagonal in its tangent/normal frame: the closed-form estimator of our model "
        "family); **gmr** (10 components on (phase, x, y), conditioned on the phase, moment-matched); **promp** "
        "(30 weights per coordinate, EM of `movement_primitives`, with its observation noise).",
        "",
        "## Wins on held-out log-likelihood per step (higher wins)",
        "",
        "| model | all tasks | held-out demo 6 | per shape (mean over folds) | median gain over mean [nats/step] | median RMSE [mm] |",
        "|---|---|---|---|---|---|",
    ]
    for m in models:
        lines.append(f"| {m} | {summary['wins_loglik_all_tasks'].get(m, 0)} | {summary['wins_loglik_heldout_6'].get(m, 0)} | "
                     f"{shape_wins.get(m, 0)} | {gain[m]:+.3f} | {summary['median_rmse'][m]:.2f} |")
    w = summary["rmse_ratio_worst"]
    four = [m for m in models if m != "tangent_normal"]
    lines += [
        "",
        "Without the closed-form estimator (ours, mean, GMR, ProMP only): wins on held-out demo 6 "
        + ", ".join(f"{m} {summary['wins_loglik_heldout_6_ours_gmr_promp_mean'].get(m, 0)}" for m in four)
        + "; over all tasks "
        + ", ".join(f"{m} {summary['wins_loglik_all_tasks_ours_gmr_promp_mean'].get(m, 0)}" for m in four) + ".",
        "",
        f"RMSE of x_ref to the held-out demo over the plain mean's: median **{summary['rmse_ratio_median']:.3f}**, "
        f"90th percentile {summary['rmse_ratio_p90']:.3f}, worst {w['ratio']:.3f} ({w['shape']}, demo {w['heldout']}); "
        f"held-out demo 6 only: median {summary['rmse_ratio_heldout_6_median']:.3f}, worst "
        f"{summary['rmse_ratio_heldout_6_worst']['ratio']:.3f} ({summary['rmse_ratio_heldout_6_worst']['shape']}).",
        f"Ours minus the closed-form tangent/normal estimator: median {summary['ours_minus_tangent_normal_median']:+.3f} nats/step.",
        "",
        "## Per shape: held-out log-likelihood per step, mean over the folds",
        "",
        "| shape | " + " | ".join(models) + " | best | RMSE ratio (median) |",
        "|---|" + "---|" * (len(models) + 2),
    ]
    for j, s in enumerate(shapes):
        best = models[int(np.argmax(shape_stack[:, j]))]
        r = np.median([num(x, "rmse_ratio") for x in ok if x["shape"] == s])
        lines.append(f"| {s} | " + " | ".join(f"{per_shape[m][s]:.2f}" for m in models) + f" | {best} | {r:.3f} |")
    lines.append("")
    atomic_write_text(out / "lasa_loo.md", stamped("\n".join(lines)))
    atomic_write_text(out / "lasa_loo.json", json.dumps({"summary": summary, "per_shape": per_shape}, indent=1) + "\n")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(11, 4.5))
    x = np.arange(len(shapes))
    for k, m in enumerate([m for m in models if m != "mean"]):
        d = np.clip([per_shape[m][s] - per_shape["mean"][s] for s in shapes], -2.9, 2.9)  # outliers at the edge
        ax.plot(x + 0.15 * (k - 1.5), d, "o", label=m, ms=4)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, shapes, rotation=70, fontsize=7)
    ax.set_ylabel("held-out log-lik. per step\nminus the plain mean's [nats]")
    ax.set_ylim(-3, 3)
    ax.set_title(f"Leave-one-out over LASA ({len(folds)} folds per shape, mean over folds; beyond +-3 drawn at the edge)")
    ax.legend(fontsize=8, ncol=4)
    save_figure(fig, out / "lasa_loo.png")
    return summary


# ------------------------------------------------------------------------------------ KUKA


def kuka_push_monte_carlo(rows, sweep, out: Path):
    ok = [r for r in rows if r["status"] == "ok"]
    pushes = []
    for r in ok:
        direction = r["perturbations[0].direction"]
        k = num(r, f"perturbations[0].stiffness_{direction}")
        F = num(r, "perturbations[0].magnitude_N")
        d = num(r, "perturbations[0].push_deviation_mm")
        t0 = json.loads(r["perturbations[0].window"])[0]
        pushes.append({"t": t0, "direction": direction, "F": F, "k": k, "dev": d, "static_mm": 1e3 * F / k})
    summary = {"tasks": len(rows), "ok": len(ok), "errors": [r["error"] for r in rows if r["status"] != "ok"]}
    for direction in ("normal", "tangent", "all"):
        sel = [p for p in pushes if direction == "all" or p["direction"] == direction]
        if len(sel) < 3:
            continue
        compliance = np.array([p["dev"] / p["F"] for p in sel])
        inv_k = np.array([1e3 / p["k"] for p in sel])
        summary[direction] = {
            "n": len(sel), "spearman_deviation_per_N_vs_1_over_k": float(spearmanr(compliance, inv_k).statistic),
            "median_deviation_over_static_F_over_k": float(np.median(compliance / inv_k)),
            "median_push_deviation_mm": float(np.median([p["dev"] for p in sel])),
        }
    lines = [
        "# Monte Carlo pushes on the KUKA writing G (sample)",
        "",
        f"Spec `sweeps/kuka_push_monte_carlo.yaml` ({sweep['n_tasks']} draws); this report: {len(ok)} tasks ok of "
        f"{len(rows)} run (`cewrite sweep kuka_push_monte_carlo --out DIR --workers 2 --limit {len(rows)}`; the rest run "
        "with `--resume`). One push per run, 0.2 s, start uniform over the writing time, normal or tangent, N(4, 1) N.",
        "",
        "| direction | pushes | Spearman(deviation / F, 1 / k) | median deviation / (F / k) | median push deviation [mm] |",
        "|---|---|---|---|---|",
    ]
    for direction in ("normal", "tangent", "all"):
        if direction in summary:
            s = summary[direction]
            lines.append(f"| {direction} | {s['n']} | {s['spearman_deviation_per_N_vs_1_over_k']:.2f} | "
                         f"{s['median_deviation_over_static_F_over_k']:.2f} | {s['median_push_deviation_mm']:.2f} |")
    lines += ["", "| start [s] | direction | F [N] | k along the push [N/m] | push deviation [mm] | F / k [mm] |",
              "|---|---|---|---|---|---|"]
    for p in sorted(pushes, key=lambda p: p["t"]):
        lines.append(f"| {p['t']:.2f} | {p['direction']} | {p['F']:.2f} | {p['k']:.0f} | {p['dev']:.2f} | {p['static_mm']:.2f} |")
    lines.append("")
    atomic_write_text(out / "sweep_kuka_push_monte_carlo.md", stamped("\n".join(lines)))
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 4))
    for direction, marker in (("normal", "o"), ("tangent", "s")):
        sel = [p for p in pushes if p["direction"] == direction]
        ax.plot([p["static_mm"] for p in sel], [p["dev"] for p in sel], marker, label=direction, ms=5)
    lim = max([p["static_mm"] for p in pushes] + [p["dev"] for p in pushes]) * 1.1
    ax.plot([0, lim], [0, lim], "k--", lw=0.8, label="deviation = F / k")
    ax.set_xlabel("F / k along the push [mm]")
    ax.set_ylabel("measured push deviation [mm]")
    ax.legend(fontsize=8)
    ax.set_title("Random pushes on G (learned LQR impedance)", fontsize=9)
    save_figure(fig, out / "sweep_kuka_push_monte_carlo.png")
    return summary


def kuka_R_tool_grid(rows, sweep, out: Path):
    ok = [r for r in rows if r["status"] == "ok"]
    table = defaultdict(dict)
    for r in ok:
        table[float(r["robot.tool_mass_kg"])][float(r["robot.control_cost_R"])] = {
            "push1_mm": num(r, "perturbations[0].push_deviation_mm"), "push2_mm": num(r, "perturbations[1].push_deviation_mm"),
            "k_n_push1": num(r, "perturbations[0].stiffness_normal"), "k_n_push2": num(r, "perturbations[1].stiffness_normal"),
            "tracking_rmse_mm": num(r, "tracking_rmse_mm"), "contour_rmse_mm": num(r, "contour_rmse_mm"),
        }
    lines = [
        "# Grid: LQR control cost R x tool model mass on the KUKA writing G",
        "",
        f"`cewrite sweep kuka_R_tool_grid --out DIR --workers 1` ({len(ok)} of {len(rows)} tasks ok); kuka_write_G with its "
        "two 4 N normal pushes (t = 7.4 s compliant section, 9.4 s stiff section), its LQR designed on the point-mass "
        "tool model (the shipped apparent-mass model ignores the mass). Contour RMSE two-sided.",
        "",
        "| tool mass [kg] | R [1/N^2] | push 1 deviation [mm] | k_n at push 1 [N/m] | push 2 deviation [mm] | k_n at push 2 [N/m] | tracking RMSE [mm] | contour RMSE [mm] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m in sorted(table):
        for R in sorted(table[m]):
            c = table[m][R]
            lines.append(f"| {m:g} | {R:g} | {c['push1_mm']:.2f} | {c['k_n_push1']:.0f} | {c['push2_mm']:.2f} | "
                         f"{c['k_n_push2']:.0f} | {c['tracking_rmse_mm']:.3f} | {c['contour_rmse_mm']:.3f} |")
    lines += [""] + [f"- {r['id']}: {r['status']} {r['error']}" for r in rows if r["status"] != "ok"]
    atomic_write_text(out / "sweep_kuka_R_tool_grid.md", stamped("\n".join(lines) + "\n"))
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for m in sorted(table):
        Rs = sorted(table[m])
        axes[0].plot(Rs, [table[m][R]["push1_mm"] for R in Rs], "o-", label=f"tool {m:g} kg, push 1 (7.4 s)")
        axes[0].plot(Rs, [table[m][R]["push2_mm"] for R in Rs], "s--", label=f"tool {m:g} kg, push 2 (9.4 s)")
        axes[1].plot(Rs, [table[m][R]["tracking_rmse_mm"] for R in Rs], "o-", label=f"tool {m:g} kg")
    Rs = sorted({R for m in table for R in table[m]})
    for ax in axes:
        ax.set_xscale("log")
        ax.minorticks_off()
        ax.set_xticks(Rs, [f"{R:g}" for R in Rs])
        ax.set_xlabel("control cost R [1/N^2]")
    axes[0].set_ylabel("push deviation [mm]")
    axes[1].set_ylabel("tracking RMSE [mm]")
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    save_figure(fig, out / "sweep_kuka_R_tool_grid.png")
    return {"tasks": len(rows), "ok": len(ok), "table": {str(k): v for k, v in table.items()}}


def kuka_real_monte_carlo(rows, sweep, out: Path):
    """Success (written, pen force 2 +- 0.2 N, contour <= 1 mm) and the per-task compliant/stiff
    push-deviation ratio of ``sweeps/kuka_real_monte_carlo.yaml``."""
    ok = [r for r in rows if r["status"] == "ok"]
    force = np.array([num(r, "pen_force_mean_N") for r in ok])
    contour = np.array([num(r, "contour_rmse_mm") for r in ok])
    d0 = np.array([num(r, "perturbations[0].deviation_along_push_mm") for r in ok])
    d1 = np.array([num(r, "perturbations[1].deviation_along_push_mm") for r in ok])
    k0 = np.array([num(r, "perturbations[0].stiffness_along_push") for r in ok])
    k1 = np.array([num(r, "perturbations[1].stiffness_along_push") for r in ok])
    success = (np.abs(force - 2.0) <= 0.2) & (contour <= 1.0)
    ratio = d0 / d1
    summary = {"tasks": len(rows), "ok": len(ok), "success": int(success.sum()),
               "success_fraction": float(success.sum() / len(rows)) if rows else math.nan,
               "pen_force_mean_range_N": [float(force.min()), float(force.max())] if ok else [],
               "contour_max_mm": float(contour.max()) if ok else math.nan,
               "ratio_p5": float(np.percentile(ratio, 5)) if ok else math.nan,
               "ratio_min": float(ratio.min()) if ok else math.nan,
               "ratio_over_learned_stiffness_ratio_median": float(np.median(ratio / (k1 / k0))) if ok else math.nan,
               "errors": [r["error"] for r in rows if r["status"] != "ok"]}
    whole = len(rows) >= sweep["n_tasks"]
    how = ("all of the spec" if whole else f"`cewrite sweep kuka_real_monte_carlo --out DIR --workers 1 --limit {len(rows)}`; "
           "the rest run with `--resume`")
    lines = [
        "# Domain-randomised Monte Carlo of the KUKA on an arm that is not its model" + ("" if whole else " (sample)"), "",
        f"Spec `sweeps/kuka_real_monte_carlo.yaml` ({sweep['n_tasks']} draws); this report: {len(ok)} tasks ok of "
        f"{len(rows)} run ({how}). Success: the letter written, mean pen force 2 +- 0.2 N, contour RMSE <= 1 mm (two-sided). "
        "Ratio: the deviation along the compliant-section push over the stiff-section push's (each normal or "
        "tangent at random); over the learned stiffness ratio along the two pushes, 1 is a pen that yields as the "
        "learned K_t says.", "",
        table_rows([[k, v if not isinstance(v, list) else ", ".join(f"{x:.4g}" for x in v)]
                    for k, v in summary.items() if k != "errors"]), "",
        "| plant seed | push directions | pen force [N] | contour [mm] | ratio | learned stiffness ratio |",
        "|---|---|---|---|---|---|",
    ]
    for r, f, c, q, a, b in zip(ok, force, contour, ratio, k0, k1):
        lines.append(f"| {r.get('robot.plant.seed', '')} | {r['perturbations[0].direction']}, {r['perturbations[1].direction']} "
                     f"| {f:.3f} | {c:.3f} | {q:.2f} | {b / a:.2f} |")
    lines.append("")
    atomic_write_text(out / "sweep_kuka_real_monte_carlo.md", stamped("\n".join(lines)))
    return summary


#: The runner's checks that end an Allegro run with the pen out of the hand; a run another check
#: stopped (the tip off the paper, the ink's coverage) held the pen but did not write the letter.
#: Any other failure (a crash, a timeout, an exception) proves nothing of the pen: not held.
PEN_LOST = ("pen_dropped", "fingertip_contact")


def _held(row) -> bool:
    """The run ended with the pen in the hand: written, or stopped by a check that is not a lost pen."""
    if row["status"] == "ok":
        return True
    check = re.search(r"\(check '([a-z_]+)'\)$", row["error"])
    return row["status"] == "error" and row["error"].startswith("simulation diverged") and check is not None \
        and check.group(1) not in PEN_LOST


def _none(key: str) -> str:
    """What a summary's None means, per key."""
    return {"contour_median_mm": "none: over half did not write",
            "push_ratio_median": "not measured: no task paired with a control"}.get(key, "none")


def allegro_real_monte_carlo(rows, sweep, out: Path, *, name: str = "allegro_real_monte_carlo",
                             title: str = "Domain-randomised Monte Carlo of the Allegro on a hand that is not its model"):
    """Issue 20's targets on ``sweeps/allegro_real_monte_carlo.yaml``, every task counted (a
    task that did not write the letter misses the slip and contour targets): the pen held (the
    run ended without the pen dropped or a pad losing it, :func:`_held`), slip <= 1 mm
    (``pen_slip_mm``, the distance slid over a pad), the contour RMSE's median and its share <= 5 % of
    the letter height, and the median compliant/stiff push ratio: each task's deviation per newton
    along the push in the compliant part (``perturbations[1]``) over the stiff part's
    (``perturbations[0]``), the tasks that wrote the letter."""
    n = len(rows)
    ok = [r for r in rows if r["status"] == "ok"]
    held = [r for r in rows if _held(r)]
    contour = np.array([num(r, "contour_rmse_mm") if r["status"] == "ok" else math.inf for r in rows])
    height_mm = np.array([1e3 * num(r, "letter_height_m") if r["status"] == "ok" else math.nan for r in rows])
    slip = np.array([num(r, "pen_slip_mm") if r["status"] == "ok" else math.inf for r in rows])
    # The pen's deviation along each push from the task's control run (the same hand and noise
    # without the pushes): a single run's deviation is mostly the letter's own tracking error
    # (allegro_ideal_monte_carlo with its first push windows: median ratio 0.27 single-run, 1.29 paired).
    paired = [r for r in ok if math.isfinite(num(r, "perturbations[0].paired_deviation_along_push_mm"))
              and math.isfinite(num(r, "perturbations[1].paired_deviation_along_push_mm"))]
    compliance = [[num(r, f"perturbations[{i}].paired_deviation_along_push_mm") / num(r, f"perturbations[{i}].magnitude_N")
                   for i in (0, 1)] for r in paired]
    ratio = np.array([c1 / c0 if c0 != 0 else math.nan for c0, c1 in compliance])
    learned = np.array([num(r, "perturbations[0].stiffness_along_push") / num(r, "perturbations[1].stiffness_along_push")
                        for r in paired])
    within_5pct = int(np.sum(contour <= 0.05 * height_mm)) if n else 0
    summary = {"tasks": n, "written": len(ok), "held": len(held),
               "held_fraction": len(held) / n if n else math.nan,
               "slip_le_1mm_fraction": float(np.mean(slip <= 1.0)) if n else math.nan,
               # None: over half the tasks did not write the letter (their contour counts as infinite)
               "contour_median_mm": float(np.median(contour)) if n and np.isfinite(np.median(contour)) else None,
               "contour_le_5pct_fraction": within_5pct / n if n else math.nan,
               "push_ratio_tasks": len(paired),
               # None: no task has both pushes paired with a control (a spec without paired_control)
               "push_ratio_median": float(np.nanmedian(ratio)) if paired and np.isfinite(ratio).any() else None,
               "learned_stiffness_ratio_median": float(np.median(learned)) if paired else None}
    targets = [("pen held", "held_fraction", ">= 0.95", summary["held_fraction"] >= 0.95),
               ("slip <= 1 mm", "slip_le_1mm_fraction", ">= 0.80", summary["slip_le_1mm_fraction"] >= 0.80),
               ("contour RMSE, median [mm]", "contour_median_mm", "<= 1",
                summary["contour_median_mm"] is not None and summary["contour_median_mm"] <= 1.0),
               ("contour <= 5 % of the letter height", "contour_le_5pct_fraction", ">= 0.90",
                summary["contour_le_5pct_fraction"] >= 0.90),
               ("compliant/stiff push ratio, median", "push_ratio_median", ">= 2",
                summary["push_ratio_median"] is not None and summary["push_ratio_median"] >= 2.0)]
    summary["targets_met"] = {key: bool(met) for _, key, _, met in targets}
    whole = n >= sweep["n_tasks"]
    how = ("all of the spec" if whole else f"`cewrite sweep {name} --out DIR --workers 1 --limit {n}`; "
           "the rest run with `--resume`")
    lines = [
        f"# {title}" + ("" if whole else " (sample)"), "",
        f"Spec `sweeps/{name}.yaml` ({sweep['n_tasks']} draws); this report: {n} tasks ({how}), "
        f"{len(ok)} wrote the letter. Every task counts: one that did not write the letter misses the slip and "
        "contour targets. Held: the run ended without the pen dropped or a pad losing it (a run stopped because "
        "the tip left the paper or the ink missed the letter still held it). Slip: `pen_slip_mm`. Push ratio: "
        "the pen's deviation per newton along the push in the compliant part over the stiff part's, each from the "
        "task's control run (the same hand, noise and plan without the pushes: the spec's `paired_control`), "
        f"median over the {len(paired)} tasks that wrote the letter with both controls (their learned stiffness "
        f"ratio's median: {summary['learned_stiffness_ratio_median'] if paired else 'none'}).", "",
        "| target | measured | wanted | met |", "|---|---|---|---|",
        *[f"| {name} | {_none(key) if summary[key] is None else format(summary[key], '.3g')} "
          f"| {want} | {'yes' if met else 'no'} |" for name, key, want, met in targets], "",
        "| seed | outcome | contour [mm] | slip [mm] | pen estimate error max [mm] | pushes [N] | push ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    ratios = dict(zip((id(r) for r in paired), ratio))
    for r in rows:
        pushes = f"{num(r, 'perturbations[0].magnitude_N'):.2f}, {num(r, 'perturbations[1].magnitude_N'):.2f}"
        if r["status"] == "ok":
            lines.append(f"| {r['random_seed']} | written | {num(r, 'contour_rmse_mm'):.2f} | {num(r, 'pen_slip_mm'):.2f} "
                         f"| {num(r, 'pen_estimate_error_max_mm'):.2f} | {pushes} | "
                         f"{format(ratios[id(r)], '.2f') if id(r) in ratios else ''} |")
        else:
            outcome = r["error"].rsplit(" (check", 1)[0].replace("simulation ", "")  # the check's name is in the text
            lines.append(f"| {r['random_seed']} | {outcome} | | | | {pushes} | |")
    lines.append("")
    atomic_write_text(out / f"sweep_{name}.md", stamped("\n".join(lines)))
    return summary


def allegro_ideal_monte_carlo(rows, sweep, out: Path):
    """The control of :func:`allegro_real_monte_carlo`: the same draws on the ideal sensing and
    the nominal hand (``sweeps/allegro_ideal_monte_carlo.yaml``), scored alike."""
    return allegro_real_monte_carlo(rows, sweep, out, name="allegro_ideal_monte_carlo",
                                    title="The control: the Allegro Monte Carlo's draws on the ideal sensing and the nominal hand")


def table_rows(rows) -> str:
    """A two-column Markdown table (quantity, value) of ``rows``."""
    def cell(v):
        return f"{v:.4g}" if isinstance(v, float) else str(v)
    return "\n".join(["| quantity | value |", "|---|---|"] + [f"| {k} | {cell(v)} |" for k, v in rows])


REPORTS = {"lasa_loo": lasa_loo, "kuka_push_monte_carlo": kuka_push_monte_carlo, "kuka_R_tool_grid": kuka_R_tool_grid,
           "kuka_real_monte_carlo": kuka_real_monte_carlo, "allegro_real_monte_carlo": allegro_real_monte_carlo,
           "allegro_ideal_monte_carlo": allegro_ideal_monte_carlo}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", choices=sorted(REPORTS))
    parser.add_argument("folder", help="the sweep's output folder (with results.csv)")
    parser.add_argument("--out", default="reports")
    args = parser.parse_args(argv)
    rows, sweep = read(args.folder)
    summary = REPORTS[args.sweep](rows, sweep, Path(args.out))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
