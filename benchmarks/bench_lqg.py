"""LQG study of the KUKA's G (issue item 4): perfect / finite_difference / kalman on the same noisy
sensors, seeded random pushes; the filter's bandwidth trade-off; prints JSON.

    python benchmarks/bench_lqg.py [--seeds 10 [4]] [--pushes 4] [--noise 2e-5 1e-4]
                                   [--bandwidths 12 25 50 100] [--sweep-seeds 3]
                                   [--period 0.001] [--workers 2] [--report reports/kuka_lqg.md]

Every run is the shipped ``kuka_write_G_lqg`` (encoders, wrist F/T sensor, the apparent-mass LQR)
with the estimator, the encoder noise and the controller period set, and ``--pushes`` random
pushes drawn from the seed (random time, in-plane direction, 2-5 N, 0.2 s); the seed also seeds
the sensors. ``--seeds`` gives one count for every noise level, or one per level. Ratios are per seed (the same sensors and pushes), then the median over seeds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from _study import encode_once, load_now, random_pushes, run_all, scratch, table
from cewrite_drake.files import atomic_write_text

ESTIMATORS = ("perfect", "finite_difference", "kalman")
KEYS = ("realised_cost_per_s", "realised_cost_input_per_s", "force_chatter_N", "tracking_rmse_mm", "contour_rmse_mm",
        "push_deviation_mean_mm", "pen_force_min_N", "pen_force_std_N", "estimate_rmse_q_rad",
        "estimate_rmse_v_rad_per_s", "realtime_factor_cpu")


def summarise(metrics: dict) -> dict:
    out = {k: metrics.get(k) for k in KEYS if k in metrics}
    dev = [p["deviation_along_push_mm"] for p in metrics["perturbations"] if p.get("deviation_along_push_mm") is not None]
    out["push_deviation_mean_mm"] = float(np.mean(dev)) if dev else None
    return out


def ratio_table(rows_by_seed: dict, a: str, b: str, key: str) -> float:
    """Median over seeds of rows[a][key] / rows[b][key]."""
    r = [v[a][key] / v[b][key] for v in rows_by_seed.values() if v.get(a) and v.get(b) and v[b][key]]
    return float(np.median(r)) if r else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[10], help="seeds per noise level (one, or one per level)")
    ap.add_argument("--pushes", type=int, default=4)
    ap.add_argument("--noise", type=float, nargs="+", default=[2e-5, 1e-4], help="encoder noise levels [rad]")
    ap.add_argument("--bandwidths", type=float, nargs="*", default=[12.0, 25.0, 50.0, 100.0])
    ap.add_argument("--sweep-seeds", type=int, default=3)
    ap.add_argument("--period", type=float, default=0.001, help="controller, sensor and filter period [s]")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report", help="write the Markdown tables here")
    args = ap.parse_args(argv)
    seeds = args.seeds * len(args.noise) if len(args.seeds) == 1 else args.seeds
    if (len(seeds) != len(args.noise) or min(seeds) < 1 or args.pushes < 0 or args.workers < 1
            or not all(n >= 0 for n in args.noise)):
        print("error: need one --seeds count (>= 1) or one per noise level, --pushes >= 0, --workers >= 1 and "
              "non-negative noise", file=sys.stderr)
        return 2
    t0, load0 = time.time(), load_now()
    g = encode_once("GShape", scratch())
    base = ["letter.shape=''", f"letter.artifact={g}", f"robot.controller_period={args.period}"]
    cases, keys = [], []
    for noise, n_seeds in zip(args.noise, seeds):
        for seed in range(n_seeds):
            for est in ESTIMATORS:
                cases.append(("kuka_write_G_lqg", base + [f"random_seed={seed}", f"robot.estimator={est}",
                                                          f"robot.sensors.encoder_noise_rad={noise}"],
                              random_pushes(seed, args.pushes), ()))
                keys.append(("levels", noise, seed, est))
    for bw in args.bandwidths:
        for seed in range(args.sweep_seeds):
            cases.append(("kuka_write_G_lqg", base + [f"random_seed={seed}", "robot.estimator=kalman",
                                                      f"robot.estimator_bandwidth_hz={bw}",
                                                      f"robot.sensors.encoder_noise_rad={args.noise[0]}"],
                          random_pushes(seed, args.pushes), ()))
            keys.append(("sweep", bw, seed, "kalman"))
    results = run_all(cases, args.workers)
    levels, sweep, errors = {}, {}, []
    for key, res in zip(keys, results):
        if "error" in res:
            errors.append({"case": list(key), "error": res["error"]})
            continue
        kind, x, seed, est = key
        target = levels if kind == "levels" else sweep
        target.setdefault(x, {}).setdefault(seed, {})[est] = summarise(res["metrics"])
    perfect_by_seed = {seed: v.get("perfect") for seed, v in levels.get(args.noise[0], {}).items()}
    out = {"settings": vars(args) | {"report": args.report}, "machine": {"load_average_1min_at_start": load0},
           "errors": errors, "levels": {}, "bandwidth_sweep": {}}
    for noise, by_seed in levels.items():
        s = {
            "cost_kalman_over_perfect": ratio_table(by_seed, "kalman", "perfect", "realised_cost_per_s"),
            "cost_kalman_over_finite_difference": ratio_table(by_seed, "kalman", "finite_difference", "realised_cost_per_s"),
            "cost_finite_difference_over_perfect": ratio_table(by_seed, "finite_difference", "perfect", "realised_cost_per_s"),
            "chatter_finite_difference_over_kalman": ratio_table(by_seed, "finite_difference", "kalman", "force_chatter_N"),
            "tracking_kalman_over_perfect": ratio_table(by_seed, "kalman", "perfect", "tracking_rmse_mm"),
            "contour_kalman_over_perfect": ratio_table(by_seed, "kalman", "perfect", "contour_rmse_mm"),
            "push_deviation_kalman_over_perfect": ratio_table(by_seed, "kalman", "perfect", "push_deviation_mean_mm"),
            "push_deviation_finite_difference_over_perfect": ratio_table(by_seed, "finite_difference", "perfect",
                                                                         "push_deviation_mean_mm"),
        }
        med = {est: {k: float(np.median([v[est][k] for v in by_seed.values() if est in v and v[est].get(k) is not None]))
                     for k in KEYS} for est in ESTIMATORS}
        out["levels"][str(noise)] = {"ratios": s, "medians": med, "runs": by_seed}
    for bw, by_seed in sweep.items():
        pairs = {seed: {"kalman": v["kalman"], "perfect": perfect_by_seed.get(seed)} for seed, v in by_seed.items()}
        out["bandwidth_sweep"][str(bw)] = {
            "cost_over_perfect": ratio_table(pairs, "kalman", "perfect", "realised_cost_per_s"),
            "chatter_N": float(np.median([v["kalman"]["force_chatter_N"] for v in by_seed.values()])),
            "tracking_over_perfect": ratio_table(pairs, "kalman", "perfect", "tracking_rmse_mm"),
            "push_deviation_over_perfect": ratio_table(pairs, "kalman", "perfect", "push_deviation_mean_mm"),
            "estimate_rmse_v_rad_per_s": float(np.median([v["kalman"]["estimate_rmse_v_rad_per_s"] for v in by_seed.values()])),
        }
    out["wall_seconds"] = time.time() - t0
    if args.report:
        write_report(args, out)
    print(json.dumps(out, indent=1, default=float))
    return 0


def write_report(args, out) -> None:

    lines = ["# KUKA LQG study (G, random pushes)", "",
             f"`python benchmarks/bench_lqg.py --seeds {' '.join(map(str, args.seeds))} --pushes {args.pushes} --noise "
             f"{' '.join(f'{n:g}' for n in args.noise)} --bandwidths {' '.join(f'{b:g}' for b in args.bandwidths)} "
             f"--sweep-seeds {args.sweep_seeds} --period {args.period:g}`; {'/'.join(map(str, args.seeds))} seeds x {args.pushes} random pushes "
             "(2-5 N, 0.2 s, random in-plane direction); ratios are per seed, median over seeds. The scenario is "
             "`kuka_write_G_lqg` with the estimator, the encoder noise and the controller period set.", ""]
    for noise, level in out["levels"].items():
        lines += [f"## Encoder noise {float(noise):g} rad ({len(level['runs'])} seeds)", ""]
        rows = [[est] + [level["medians"][est][k] for k in KEYS] for est in ESTIMATORS]
        lines += [table(rows, ["estimator"] + list(KEYS)), ""]
        lines += [table([[k, v] for k, v in level["ratios"].items()], ["ratio (median over seeds)", "value"]), ""]
    lines += ["## Filter bandwidth (encoder noise %g rad, %d seeds)" % (args.noise[0], args.sweep_seeds), ""]
    rows = [[float(bw)] + list(v.values()) for bw, v in out["bandwidth_sweep"].items()]
    if rows:
        lines += [table(rows, ["bandwidth_hz"] + list(next(iter(out["bandwidth_sweep"].values())).keys())), ""]
    if out["errors"]:
        lines += ["Diverged runs:", ""] + [f"- {e['case']}: {e['error']}" for e in out["errors"]] + [""]
    lines += [f"Load average at start {out['machine']['load_average_1min_at_start']:.2f}; wall {out['wall_seconds']:.0f} s.", ""]
    atomic_write_text(args.report, "\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
