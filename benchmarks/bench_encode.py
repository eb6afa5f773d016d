"""Encoding benchmark: speed, optimiser comparison, partition estimators, leave-one-out, synthetic.

Prints one JSON document and writes ``reports/encode_results.{json,md}``:

* ``timing``: GShape on default settings (wall seconds, iterations, evaluations per second), and
  ``timing_paper``: the same with the paper's precision model (``local-diagonal``).
* ``optimizers``: our CEM vs pycma's CMA-ES (separable and full) with the same evaluation budget,
  and scipy's L-BFGS-B (central-difference gradients, one vectorised call per gradient) from the
  same straight-line start on the closed-form NLL (``start="line"``, the paper's; the default
  local-full encoding starts at its closed-form optimum, which leaves an optimiser little to show).
* ``partition``: closed-form vs sampled log Z: wall time and held-out NLL (demo 6 of G, N, W, heee).
* ``leave_one_out``: for every LASA shape, train on demos 0-5 and compare x_ref's RMSE to demo 6
  with that of the plain mean of demos 0-5; Spearman of q_nor against 1 / var_nor; held-out NLL.
  ``leave_one_out_paper``: the same for the paper's precision model. (All 7 folds and the
  peers: ``benchmarks/bench_loo.py`` / the sweep.)
* ``synthetic``: the Sec. IV-A pattern numbers.

Usage: ``python benchmarks/bench_encode.py [--quick] [--out reports]`` (needs the bench extra).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from scipy.optimize import minimize as scipy_minimize
from scipy.stats import spearmanr

from _provenance import stamped
from cewrite_drake.artifacts import atomic_write_text
from cewrite_drake.numerics.frames import normal_variance, tangent_normal, weights_along
from cewrite_drake.learning.data import lasa_shapes, load_lasa, particle_demos
from cewrite_drake.learning.encode import EncodeSettings, EncodingProblem, _minimize_cma, encode, heldout_nll


def loo_numbers(model, train, held_out):
    mean = train.mean(axis=0)
    rmse = lambda x: float(np.sqrt(np.mean(np.sum((x - held_out) ** 2, axis=1))))  # noqa: E731
    var_nor = normal_variance(train, model.x_ref)
    inner = slice(50, len(mean) - 50)
    return {
        "rmse_x_ref": rmse(model.x_ref),
        "rmse_mean": rmse(mean),
        "ratio": rmse(model.x_ref) / rmse(mean),
        "spearman_q_nor": float(spearmanr(_q_nor(model)[inner], 1.0 / var_nor[inner]).statistic),
        "heldout_nll": heldout_nll(model.x_ref, model.Q, held_out),
    }


def _q_nor(model):
    """n^T Q_t n along x_ref's normal: q_local[:, 1] for the paper's model, the same reading for local-full."""
    return weights_along(model.Q, *tangent_normal(model.x_ref))[:, 1]


def split(shape):
    demos = load_lasa(shape)
    return demos.select(range(6)), demos.positions[6]


def bench_timing(settings):
    train, _ = split("GShape")
    encode(train, replace(settings, iterations=3))  # warm caches and imports
    t0 = time.perf_counter()
    m = encode(train, settings)
    wall = time.perf_counter() - t0
    return {
        "shape": "GShape", "demos": "0-5", "wall_seconds": wall, "iterations": settings.iterations,
        "samples": settings.samples, "evaluations": m.meta["evaluations"],
        "evaluations_per_second": m.meta["evaluations"] / wall, "final_nll": m.meta["final_nll"],
        "target_wall_seconds": 10.0,
    }


def _lbfgs(problem, theta0, max_evaluations):
    R = problem.constraints.basis()
    P = R.shape[1]
    h = 1e-5
    evaluations = [0]
    history = []

    def fun(y):
        Y = y[None] + np.vstack([np.zeros(P), h * np.eye(P), -h * np.eye(P)])
        f = problem.nll(theta0 + Y @ R.T)
        evaluations[0] += len(Y)
        history.append(float(f[0]))
        return f[0], (f[1 : P + 1] - f[P + 1 :]) / (2 * h)

    res = scipy_minimize(fun, np.zeros(P), jac=True, method="L-BFGS-B",
                         options={"maxfun": max(1, max_evaluations // (2 * P + 1)), "maxiter": 10**6})
    return theta0 + res.x @ R.T, evaluations[0], str(res.message)


OPTIMIZER_ROWS = ("cem", "cem_scalar", "cma_sep", "cma_full", "lbfgsb", "lbfgsb_converged")


def bench_optimizers(settings, shapes):
    out = {}
    for shape in shapes:
        train, held = split(shape)
        rows = {}
        budget = (settings.samples + 1) * settings.iterations
        # One problem serves every row: it is a deterministic, stateless function of theta.
        problem = EncodingProblem(train.positions, settings, np.random.default_rng(0))
        theta0 = problem.initial_theta()
        for name in OPTIMIZER_ROWS:
            t0 = time.perf_counter()
            note = ""
            if name in ("cem", "cem_scalar"):
                # cem_scalar: one soft weight per sample (no local credit), with CSA step-size control.
                m = encode(train, replace(settings, local_credit=(name == "cem")))
                theta = None
                evaluations = m.meta["evaluations"]
            elif name.startswith("cma"):
                theta, _, evaluations = _minimize_cma(
                    problem, theta0, problem.initial_sigma(), settings, np.random.default_rng(settings.seed),
                    False, None, diagonal=(name == "cma_sep"),
                )
            elif name == "lbfgsb":
                theta, evaluations, note = _lbfgs(problem, theta0, budget)
            else:  # L-BFGS-B to its own convergence, capped at 100 x the budget
                theta, evaluations, note = _lbfgs(problem, theta0, 100 * budget)
            wall = time.perf_counter() - t0
            if theta is not None:
                x_ref, q_local, Q, _ = problem.weights(theta)
                m = SimpleNamespace(x_ref=x_ref, q_local=q_local, Q=Q)
                final = float(problem.to_units(problem.nll(theta[None])[0]))
            else:
                final = m.meta["final_nll"]
            row = {"final_nll": final, "wall_seconds": wall, "evaluations": evaluations}
            row.update(loo_numbers(m, train.positions, held))
            if note:
                row["message"] = note
            rows[name] = row
        rows["start_nll"] = float(problem.to_units(problem.nll(theta0[None])[0]))
        rows["cem_minus_cma_sep_nll"] = rows["cem"]["final_nll"] - rows["cma_sep"]["final_nll"]
        out[shape] = rows
    return out


def bench_partition(settings, shapes):
    out = {}
    for shape in shapes:
        train, held = split(shape)
        row = {}
        for partition in ("closed-form", "sampled"):
            s = replace(settings, partition=partition)
            t0 = time.perf_counter()
            m = encode(train, s)
            row[partition] = {"wall_seconds": time.perf_counter() - t0, **loo_numbers(m, train.positions, held)}
        out[shape] = row
    return out


def bench_loo(settings, shapes):
    rows = {}
    for shape in shapes:
        train, held = split(shape)
        rows[shape] = loo_numbers(encode(train, settings), train.positions, held)
    ratios = np.array([r["ratio"] for r in rows.values()])
    return {
        "shapes": rows, "target_ratio": 1.05, "n_shapes": len(rows),
        "n_within_target": int(np.sum(ratios <= 1.05)), "worst": max(rows, key=lambda k: rows[k]["ratio"]),
        "median_ratio": float(np.median(ratios)),
    }


def bench_synthetic(settings):
    demos = particle_demos(np.random.default_rng(settings.seed))
    m = encode(demos, settings)
    q = _q_nor(m)
    steps = np.arange(len(q))
    w1, w2 = (steps >= 300) & (steps <= 350), (steps >= 700) & (steps <= 750)
    spread = float(np.abs(demos.positions[..., 1]).max())
    return {
        "median_q_nor_window_300_350": float(np.median(q[w1])),
        "median_q_nor_window_700_750": float(np.median(q[w2])),
        "median_q_nor_outside": float(np.median(q[~(w1 | w2)])),
        "x_ref_max_deviation_over_spread": float(np.abs(m.x_ref[:, 1]).max() / spread),
        "plain_mean_max_deviation_over_spread": float(np.abs(demos.positions[..., 1].mean(0)).max() / spread),
    }


def markdown(results) -> str:
    t, tp = results["timing"], results["timing_paper"]
    lines = [
        "# Encoding results",
        "",
        "Produced by `python benchmarks/bench_encode.py` on this repository's 2-core machine "
        f"(cewrite {results['package_version']}, seed {results['seed']}).",
        "",
        f"GShape, demos 0-5, defaults ({t['iterations']} iterations x {t['samples']} samples): "
        f"**{t['wall_seconds']:.2f} s** wall, {t['evaluations_per_second']:.0f} NLL evaluations/s "
        f"(target <= {t['target_wall_seconds']:.0f} s); the paper's local-diagonal model: {tp['wall_seconds']:.2f} s.",
        "",
        f"Default precision model: `{results['settings']['precision']}`, covariance settings "
        f"{results['settings']['covariance']} (see `EncodeSettings`). The optimiser and partition tables "
        "below use the default model; the optimisers start from the paper's straight line (`start: line`, "
        "x_ref's initial CEM variance 0.05).",
        "",
        "## Optimisers at equal budget (closed-form NLL, demo units; lower is better)",
        "",
        "`cem_scalar` is the same CEM with one soft weight per sample (no local credit) and CSA step-size "
        "control. `lbfgsb_converged` runs L-BFGS-B until its own convergence test stops it or it has used 100 x the "
        "budget (the stop message of each shape is listed below the table).",
        "",
        "| shape | start NLL | optimiser | final NLL | evaluations | wall s | LOO ratio | Spearman q_nor |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for shape, rows in results["optimizers"].items():
        for name in OPTIMIZER_ROWS:
            r = rows[name]
            lines.append(
                f"| {shape} | {rows['start_nll']:.0f} | {name} | {r['final_nll']:.1f} | {r['evaluations']} | "
                f"{r['wall_seconds']:.1f} | {r['ratio']:.3f} | {r['spearman_q_nor']:.2f} |"
            )
    lines += [""] + [f"- {shape}, lbfgsb_converged: {rows['lbfgsb_converged'].get('message', '')}"
                     for shape, rows in results["optimizers"].items()]
    lines += ["", "## Partition function (held-out NLL of demo 6, exact log Z; lower is better)", "",
              "| shape | closed-form: held-out NLL | wall s | sampled (K=%d): held-out NLL | wall s |"
              % results["settings"]["partition_samples"], "|---|---|---|---|---|"]
    for shape, row in results["partition"].items():
        c, s = row["closed-form"], row["sampled"]
        lines.append(f"| {shape} | {c['heldout_nll']:.1f} | {c['wall_seconds']:.1f} | {s['heldout_nll']:.1f} | {s['wall_seconds']:.1f} |")
    loo, lp = results["leave_one_out"], results["leave_one_out_paper"]
    lines += ["", f"## Leave-one-out (train 0-5, test 6): {loo['n_within_target']}/{loo['n_shapes']} shapes "
              f"within ratio {loo['target_ratio']} (paper's model: {lp['n_within_target']}/{lp['n_shapes']})", "",
              "Held-out NLL of demo 6 (lower is better), default model / paper's model. One fold; all 7 folds with "
              "the peers are in `reports/loo_results.md`.", "",
              "| shape | RMSE x_ref | RMSE mean | ratio | Spearman q_nor | held-out NLL | paper: ratio | paper: held-out NLL |",
              "|---|---|---|---|---|---|---|---|"]
    for shape, r in loo["shapes"].items():
        flag = "" if r["ratio"] <= loo["target_ratio"] else " **over**"
        p = lp["shapes"][shape]
        pflag = "" if p["ratio"] <= lp["target_ratio"] else " **over**"
        lines.append(f"| {shape} | {r['rmse_x_ref']:.2f} | {r['rmse_mean']:.2f} | {r['ratio']:.3f}{flag} | "
                     f"{r['spearman_q_nor']:.2f} | {r['heldout_nll']:.0f} | {p['ratio']:.3f}{pflag} | {p['heldout_nll']:.0f} |")
    lines += ["", "## Synthetic particle (Sec. IV-A)", "", "q_nor = n^T Q_t n along x_ref's normal.", ""]
    for label, key in (("default", "synthetic"), ("paper's model", "synthetic_paper")):
        s = results[key]
        lines += [f"- {label}: median q_nor [1/m^2]: window [300, 350] {s['median_q_nor_window_300_350']:.3g}, "
                  f"window [700, 750] {s['median_q_nor_window_700_750']:.3g}, outside {s['median_q_nor_outside']:.3g}; "
                  f"x_ref's largest deviation from the line: {100 * s['x_ref_max_deviation_over_spread']:.1f} % of the demos' "
                  f"spread (plain mean of the 8 demos: {100 * s['plain_mean_max_deviation_over_spread']:.1f} %)"]
    lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="G only for the comparisons, 4 shapes for leave-one-out")
    parser.add_argument("--out", default="reports", help="folder for encode_results.{json,md}")
    args = parser.parse_args(argv)
    import cewrite_drake

    settings = EncodeSettings()
    paper = EncodeSettings(precision="local-diagonal")
    compare = ["GShape"] if args.quick else ["GShape", "NShape", "WShape", "heee"]
    results = {
        "package_version": cewrite_drake.__version__, "seed": settings.seed,
        "settings": {**settings.__dict__, "covariance": settings.covariance},
        "timing": bench_timing(settings),
        "timing_paper": bench_timing(paper),
        "optimizers": bench_optimizers(replace(settings, start="line"), compare),
        "partition": bench_partition(settings, compare),
        "leave_one_out": bench_loo(settings, compare if args.quick else lasa_shapes()),
        "leave_one_out_paper": bench_loo(paper, compare if args.quick else lasa_shapes()),
        "synthetic": bench_synthetic(settings),
        "synthetic_paper": bench_synthetic(paper),
    }
    text = json.dumps(results, indent=1)
    print(text)
    out = Path(args.out)
    atomic_write_text(out / "encode_results.json", text + "\n")
    atomic_write_text(out / "encode_results.md", stamped(markdown(results)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
