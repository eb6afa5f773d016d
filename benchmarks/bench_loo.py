"""LASA leave-one-out benchmark of the precision models against the per-time peers; prints JSON.

    python benchmarks/bench_loo.py [--folds 0,1,2,3,4,5,6] [--shapes GShape,heee] [--workers 2] [--out reports]
    python benchmarks/bench_loo.py --encode full --merge old/loo_results.json --out reports   # paper column kept

For every shape and fold k (train on the other six demos, hold out demo k), with
:mod:`cewrite_drake.learning.heldout`: held-out log-likelihood per step (nats, higher is
better) and RMSE of the model's mean to the held-out demo, for

* ``full``: our encoding, default settings (``local-full``), seed 0;
* ``paper``: our encoding with the paper's model (``--precision local-diagonal``), seed 0;
* ``mean``: the plain per-time mean and covariance;
* ``tangent_normal``: the closed-form estimate of the paper's model family;
* ``full_closed_form``: the closed-form estimate of ``full`` (mean, regularised covariance, the
  same leave-one-demo-out choice of its diagonal shrinkage): the CEM's gap to it is the optimiser's;

all floored at the encoding's variance floor; with ``--peers results.csv`` (the ``cewrite sweep
lasa_loo`` table) also its ``gmr`` and ``promp`` columns for the same shape and fold, after a check
that its plain-mean scores are ours to 1e-9. Per shape the median over folds; the targets of
the precision issue are counted on those medians. With ``--out`` it writes
``loo_results.{json,md}`` and ``loo_likelihood.png`` there. Encodings run in a pool of
``--workers`` spawned processes (one BLAS thread each). ``--encode full --merge OLD.json`` encodes
only the default model and takes the ``paper`` column from an earlier run's rows, after checking
that the closed-form columns recomputed here equal that run's to 1e-9 (same demos, same folds).
"""

from __future__ import annotations

import argparse
from collections import Counter
import csv
import json
import os
import shlex
import sys
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from _provenance import stamped
from cewrite_drake.files import atomic_write_text
from cewrite_drake.learning.data import lasa_shapes, load_lasa
from cewrite_drake.learning.encode import EncodeSettings, encode
from cewrite_drake.plots.encoding import loo_likelihood
from cewrite_drake.learning.heldout import (cost_model_gaussian, leave_one_out, local_full_model,
                                            mean_covariance_model, tangent_normal_model)

MODELS = ("full", "paper", "mean", "tangent_normal", "full_closed_form")
SETTINGS = {"full": EncodeSettings(seed=0), "paper": EncodeSettings(seed=0, precision="local-diagonal")}
CLOSED_FORM = ("mean", "tangent_normal", "full_closed_form")


def one_fold(task):
    """Scores {model: {loglik_per_step, rmse}} and encode wall seconds of one (shape, fold)."""
    shape, fold, extra, encoded = task
    train, held = leave_one_out(load_lasa(shape), fold)
    row = {"shape": shape, "fold": fold}
    candidates = {name: EncodeSettings(seed=0, **kw) for name, kw in extra.items()}
    for name, settings in {**{m: SETTINGS[m] for m in encoded}, **candidates}.items():
        t0 = time.perf_counter()
        model = encode(train, settings)
        row[f"{name}_seconds"] = time.perf_counter() - t0
        row[name] = cost_model_gaussian(model).scores(held)
        row[f"{name}_covariance"] = model.meta["covariance"]
    row["mean"] = mean_covariance_model(train).scores(held)
    row["tangent_normal"] = tangent_normal_model(train).scores(held)
    row["full_closed_form"] = local_full_model(train, SETTINGS["full"]).scores(held)
    return row


def merge_rows(rows, path, columns) -> None:
    """Copy ``columns`` (and their seconds, covariance) of an earlier run's rows into ``rows`` (in
    place), after checking that every closed-form column both runs have agrees to 1e-9."""
    with open(path) as f:
        theirs = {(r["shape"], r["fold"]): r for r in json.load(f)["rows"]}
    for row in rows:
        old = theirs.get((row["shape"], row["fold"]))
        if old is None:
            raise SystemExit(f"error: {path} has no row for {row['shape']} held-out demo {row['fold']}")
        for m in CLOSED_FORM:
            if m in old and any(abs(old[m][k] - row[m][k]) > 1e-9 for k in ("loglik_per_step", "rmse")):
                raise SystemExit(f"error: {path}: the {m} scores of {row['shape']} demo {row['fold']} differ from ours")
        for m in columns:
            for key in (m, f"{m}_seconds", f"{m}_covariance"):
                if key in old:
                    row[key] = old[key]


def add_peers(rows, path, peers=("gmr", "promp")) -> tuple:
    """Copy the sweep's peer scores into ``rows`` (in place); returns the peers added."""
    with open(path, newline="") as f:
        table = {(r["shape"], int(r["heldout"])): r for r in csv.DictReader(f) if r.get("status", "ok") == "ok"}
    for row in rows:
        theirs = table.get((row["shape"], row["fold"]))
        if theirs is None:
            raise SystemExit(f"error: {path} has no row for {row['shape']} held-out demo {row['fold']}")
        if abs(float(theirs["mean.loglik_per_step"]) - row["mean"]["loglik_per_step"]) > 1e-9:
            raise SystemExit(f"error: {path}: the plain mean's score of {row['shape']} demo {row['fold']} differs from ours")
        for peer in peers:
            row[peer] = {k: float(theirs[f"{peer}.{k}"]) for k in ("loglik_per_step", "rmse")}
    return tuple(peers)


def summarise(rows, models=MODELS, encoded=tuple(SETTINGS)) -> dict:
    scored = encoded + tuple(m for m in ("full_closed_form",) if m in models)
    shapes = list(dict.fromkeys(r["shape"] for r in rows))
    per_shape = {}
    for shape in shapes:
        mine = [r for r in rows if r["shape"] == shape]
        per_shape[shape] = {
            m: {k: float(np.median([r[m][k] for r in mine])) for k in ("loglik_per_step", "rmse")} for m in models
        }
        for m in models:
            per_shape[shape][m]["rmse_over_mean"] = float(np.median([r[m]["rmse"] / r["mean"]["rmse"] for r in mine]))
    ll = {m: np.array([per_shape[s][m]["loglik_per_step"] for s in shapes]) for m in models}
    ratio = {m: np.array([per_shape[s][m]["rmse_over_mean"] for s in shapes]) for m in models}
    summary = {
        "n_shapes": len(shapes), "folds": sorted({r["fold"] for r in rows}),
        "median_gain_over_mean": {m: float(np.median(ll[m] - ll["mean"])) for m in models},
        "x_ref_rmse_within_1.05_of_mean": {m: int(np.sum(ratio[m] <= 1.05)) for m in encoded},
        "x_ref_rmse_worst": {m: [shapes[int(np.argmax(ratio[m]))], float(np.max(ratio[m]))] for m in encoded},
        "loglik_at_least_tangent_normal": {m: int(np.sum(ll[m] >= ll["tangent_normal"])) for m in scored},
        "full_at_least_paper": int(np.sum(ll["full"] >= ll["paper"])),
        "encode_seconds_median": {m: float(np.median([r[f"{m}_seconds"] for r in rows])) for m in encoded},
        "full_diagonal_shrinkage_chosen": {str(b): n for b, n in sorted(Counter(
            r["full_covariance"]["diagonal_shrinkage"] for r in rows if "full_covariance" in r).items())},
    }
    for peer in models:
        if peer not in MODELS and peer not in encoded:  # peers added from elsewhere (e.g. gmr)
            summary[f"loglik_at_least_{peer}"] = {m: int(np.sum(ll[m] >= ll[peer])) for m in scored}
    return {"summary": summary, "shapes": per_shape}


def markdown(result) -> str:
    s = result["summary"]
    models = list(next(iter(result["shapes"].values())))
    lines = [
        "# LASA leave-one-out: precision models against the per-time peers",
        "",
        "Produced by " + "; then ".join(f"`{c}`" for c in result.get("commands", ["python benchmarks/bench_loo.py --out reports"]))
        + f" ({s['n_shapes']} shapes x folds {','.join(map(str, s['folds']))}, seed 0). Per shape: the median over folds of the held-out "
        "log-likelihood per step (nats, higher is better) and of the RMSE of the model's mean over the plain mean's. "
        "`full`: default encoding (local-full); `paper`: `--precision local-diagonal`; `mean`: per-time mean and "
        "covariance; `tangent_normal`: closed-form estimate of the paper's model family; `full_closed_form`: "
        "closed-form estimate of `full` (the per-time mean and the same regularised covariance); all at the encoding's "
        f"variance floor. `full`'s covariance settings: {result.get('full_covariance')} ('leave-one-out': chosen per "
        "letter and fold among 0.25, 0.5, 0.75, 1 from the six training demos alone, see docs/method.md)."
        + (" Where a run encoded `full` only (`--encode full --merge`), its `paper` column is the earlier run's rows, "
           "whose closed-form columns equal this run's to 1e-9." if any("--merge" in c for c in result.get("commands", [])) else ""),
        "",
        "- median gain over the plain mean [nats/step]: "
        + ", ".join(f"{m} {v:+.2f}" for m, v in s["median_gain_over_mean"].items()),
        "- x_ref RMSE <= 1.05 x the mean's (shapes): " + ", ".join(
            f"{m} {v}/{s['n_shapes']} (worst {s['x_ref_rmse_worst'][m][0]} {s['x_ref_rmse_worst'][m][1]:.3f})"
            for m, v in s["x_ref_rmse_within_1.05_of_mean"].items()),
        f"- full >= paper on {s['full_at_least_paper']}/{s['n_shapes']} shapes",
    ]
    for key, v in s.items():
        if key.startswith("loglik_at_least_"):
            lines.append(f"- log-likelihood >= {key[len('loglik_at_least_'):]} (shapes): "
                         + ", ".join(f"{m} {n}/{s['n_shapes']}" for m, n in v.items()))
    if result.get("extra"):
        lines.append("- extra encodings (EncodeSettings fields over the defaults): "
                     + "; ".join(f"`{m}` {kw}" for m, kw in result["extra"].items()))
    if s.get("full_diagonal_shrinkage_chosen"):
        lines.append("- `full`'s diagonal shrinkage chosen (folds): " + ", ".join(
            f"{b}: {n}" for b, n in s["full_diagonal_shrinkage_chosen"].items()))
    lines.append(f"- encode wall seconds per fold (median, {os.cpu_count()}-core machine shared with other jobs): "
                 + ", ".join(f"{m} {v:.2f}" for m, v in s["encode_seconds_median"].items()))
    lines += ["", "| shape | " + " | ".join(f"{m} loglik" for m in models) + " | full RMSE/mean | paper RMSE/mean |",
              "|---|" + "---|" * (len(models) + 2)]
    for shape, r in result["shapes"].items():
        best = max(models, key=lambda m: r[m]["loglik_per_step"])
        cells = [f"**{r[m]['loglik_per_step']:.2f}**" if m == best else f"{r[m]['loglik_per_step']:.2f}" for m in models]
        lines.append(f"| {shape} | " + " | ".join(cells)
                     + f" | {r['full']['rmse_over_mean']:.3f} | {r['paper']['rmse_over_mean']:.3f} |")
    lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folds", default="0,1,2,3,4,5,6", help="held-out demo indices")
    ap.add_argument("--shapes", help="comma-separated LASA shapes (default: all 30)")
    ap.add_argument("--workers", type=int, default=2, help="spawned worker processes")
    ap.add_argument("--out", help="folder for loo_results.{json,md} and loo_likelihood.png")
    ap.add_argument("--rows", help="re-summarise the rows (and extra encodings) of an earlier loo_results.json; no encoding")
    ap.add_argument("--peers", help="a `cewrite sweep lasa_loo` results.csv whose gmr and promp columns to add")
    ap.add_argument("--encode", default=",".join(SETTINGS), help=f"encodings to run, of {','.join(SETTINGS)}")
    ap.add_argument("--merge", help="an earlier loo_results.json whose rows give the encodings not run (same seed)")
    ap.add_argument("--extra", action="append", default=[], metavar="NAME=JSON",
                    help='another encoding to score, e.g. full_w1=\'{"covariance_window": 1}\' (EncodeSettings fields)')
    args = ap.parse_args(argv)
    shapes = args.shapes.split(",") if args.shapes else lasa_shapes()
    extra = dict(item.split("=", 1) for item in args.extra)
    extra = {name: json.loads(kw) for name, kw in extra.items()}
    encoded = tuple(args.encode.split(","))
    if not set(encoded) <= set(SETTINGS):
        raise SystemExit(f"error: --encode takes {','.join(SETTINGS)}, got {args.encode!r}")
    if set(encoded) != set(SETTINGS) and not (args.merge or args.rows):
        raise SystemExit("error: --encode without every model needs --merge for the others' columns")
    tasks = [(shape, int(k), extra, encoded) for shape in shapes for k in args.folds.split(",")]
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    if args.rows:
        with open(args.rows) as f:
            earlier = json.load(f)
        rows, extra = earlier["rows"], earlier.get("extra", {})
        peers_before = ({m for r in rows for m in r if isinstance(r[m], dict) and not m.endswith("_covariance")}
                        - set(MODELS) - set(extra))
        for row in rows:  # peers are re-added from --peers, not kept
            for m in peers_before:
                row.pop(m, None)
        machine = earlier["machine"]
        full_covariance = earlier.get("full_covariance")
    else:
        with get_context("spawn").Pool(args.workers) as pool:
            rows = pool.map(one_fold, tasks, chunksize=1)
        if args.merge:
            merge_rows(rows, args.merge, [m for m in SETTINGS if m not in encoded])
        machine = None
        full_covariance = SETTINGS["full"].covariance
        if args.merge:
            with open(args.merge) as f:
                earlier = json.load(f)
            machine = {"paper_from": earlier["machine"]}
    peers = add_peers(rows, args.peers) if args.peers else ()
    models = tuple(m for m in MODELS if all(m in r for r in rows))
    result = summarise(rows, models + tuple(extra) + peers, tuple(SETTINGS) + tuple(extra))
    result["peers_from"] = args.peers
    result["full_covariance"] = full_covariance
    command = "python benchmarks/bench_loo.py " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    result["commands"] = (earlier.get("commands", []) if args.rows or args.merge else []) + [command]
    result["extra"] = extra
    result["machine"] = machine if args.rows else {**(machine or {}), "cpus": os.cpu_count(), "workers": args.workers,
                                    "wall_seconds": time.perf_counter() - t0, "load_average_1min_at_start": load0}
    result["rows"] = rows
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        out = Path(args.out)
        atomic_write_text(out / "loo_results.json", text + "\n")
        atomic_write_text(out / "loo_results.md", stamped(markdown(result)))
        shown = [m for m in ("full", "paper", "mean", "tangent_normal", "gmr", "promp") if m in next(iter(result["shapes"].values()))]
        loo_likelihood({k: {m: v[m] for m in shown} for k, v in result["shapes"].items()}, out / "loo_likelihood.png")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # inherited by the spawned workers
    sys.exit(main())
