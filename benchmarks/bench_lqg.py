"""LQG study of the KUKA's G (issue item 4): perfect / finite_difference / kalman on the same noisy
sensors, seeded random pushes; the filter's bandwidth trade-off; prints JSON.

    python benchmarks/bench_lqg.py [--seeds 10 [4]] [--pushes 4] [--noise 2e-5 1e-4]
                                   [--bandwidths 12 25 50 100] [--sweep-seeds 3]
                                   [--period 0.002] [--plant-step S] [--plant-steps 0.001 0.002]
                                   [--step-seeds 4] [--workers 2] [--report reports/kuka_lqg.md]

Every run is the shipped ``kuka_write_G_lqg`` (encoders, wrist F/T sensor, the apparent-mass LQR)
with the estimator, the encoder noise and the controller period set, and ``--pushes`` random
pushes drawn from the seed (random time, in-plane direction, 2-5 N, 0.2 s); the seed also seeds
the sensors. ``--seeds`` gives one count for every noise level, or one per level. Ratios are per seed (the same sensors and pushes), then the median over seeds.
``--plant-step`` sets the plant's time step (default: the scenario's, or the controller period
if that is shorter). ``--plant-steps`` adds the plant-step control: the Kalman runs of
``--step-seeds`` seeds at each plant step (the first is the reference), the per-seed ratios of
tracking, contour, pen force, depth, push deviation, cost and chatter to the reference's, and
their CPU real-time factors (the physics a coarser plant step must keep).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from _study import encode_once, load_now, random_pushes, run_all, scratch, table, finish_report
from cewrite_drake.simulation.scenario import load_scenario

ESTIMATORS = ("perfect", "finite_difference", "kalman")
STEP_KEYS = ("tracking_rmse_mm", "contour_rmse_mm", "pen_force_min_N", "pen_force_mean_N", "pen_force_std_N",
             "plane_error_max_mm", "push_deviation_mean_mm", "realised_cost_per_s", "force_chatter_N",
             "estimate_rmse_v_rad_per_s", "realtime_factor_cpu")
KEYS = ("realised_cost_per_s", "realised_cost_input_per_s", "force_chatter_N", "tracking_rmse_mm", "contour_rmse_mm",
        "push_deviation_mean_mm", "pen_force_min_N", "pen_force_std_N", "estimate_rmse_q_rad",
        "estimate_rmse_v_rad_per_s", "realtime_factor_cpu")


def summarise(metrics: dict) -> dict:
    out = {k: metrics.get(k) for k in KEYS + STEP_KEYS if k in metrics}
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
    ap.add_argument("--period", type=float, default=0.002, help="controller, sensor and filter period [s]")
    ap.add_argument("--plant-step", type=float, default=None, help="plant time step [s] (default: the scenario's, "
                    "or the period if shorter)")
    ap.add_argument("--plant-steps", type=float, nargs="*", default=[], help="plant steps of the plant-step control [s]")
    ap.add_argument("--step-seeds", type=int, default=4, help="seeds of the plant-step control")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report", help="write the Markdown tables here")
    args = ap.parse_args(argv)
    seeds = args.seeds * len(args.noise) if len(args.seeds) == 1 else args.seeds
    if (len(seeds) != len(args.noise) or min(seeds) < 1 or args.pushes < 0 or args.workers < 1
            or not all(n >= 0 for n in args.noise) or not all(h > 0 for h in args.plant_steps)
            or (args.plant_step is not None and not args.plant_step > 0)):
        print("error: need one --seeds count (>= 1) or one per noise level, --pushes >= 0, --workers >= 1 and "
              "non-negative noise", file=sys.stderr)
        return 2
    t0, load0 = time.time(), load_now()
    g = encode_once("GShape", scratch(), load_scenario("kuka_write_G_lqg").letter.precision)
    step = args.plant_step
    if step is None:
        step = min(load_scenario("kuka_write_G_lqg").plant_config.time_step, args.period)
    args.plant_step = step
    base = ["letter.shape=''", f"letter.artifact={g}", f"robot.controller_period={args.period}",
            f"plant_config.time_step={step}"]
    cases, keys = [], []
    for noise, n_seeds in zip(args.noise, seeds):
        for seed in range(n_seeds):
            for est in ESTIMATORS:
                cases.append(("kuka_write_G_lqg", base + [f"random_seed={seed}", f"robot.estimator={est}",
                                                          f"robot.sensors.encoder_noise_rad={noise}"],
                              random_pushes(seed, args.pushes), ()))
                keys.append(("levels", noise, seed, est))
    # The Kalman variants at the first noise level: the bandwidth sweep and the plant-step control.
    variants = [("sweep", bw, args.sweep_seeds, f"robot.estimator_bandwidth_hz={bw}") for bw in args.bandwidths]
    variants += [("steps", h, args.step_seeds, f"plant_config.time_step={h}") for h in args.plant_steps]
    for kind, x, n_seeds, override in variants:
        for seed in range(n_seeds):
            cases.append(("kuka_write_G_lqg", base + [f"random_seed={seed}", "robot.estimator=kalman", override,
                                                      f"robot.sensors.encoder_noise_rad={args.noise[0]}"],
                          random_pushes(seed, args.pushes), ()))
            keys.append((kind, x, seed, "kalman"))
    results = run_all(cases, args.workers)
    levels, sweep, steps, errors = {}, {}, {}, []
    for key, res in zip(keys, results):
        if "error" in res:
            errors.append({"case": list(key), "error": res["error"]})
            continue
        kind, x, seed, est = key
        target = {"levels": levels, "sweep": sweep, "steps": steps}[kind]
        target.setdefault(x, {}).setdefault(seed, {})[est] = summarise(res["metrics"])
    perfect_by_seed = {seed: v.get("perfect") for seed, v in levels.get(args.noise[0], {}).items()}
    out = {"settings": vars(args) | {"report": args.report}, "machine": {"load_average_1min_at_start": load0},
           "errors": errors, "levels": {}, "bandwidth_sweep": {}, "plant_steps": {}}
    for noise, by_seed in levels.items():
        s = {
            "cost_kalman_over_perfect": ratio_table(by_seed, "kalman", "perfect", "realised_cost_per_s"),
            "cost_kalman_over_finite_difference": ratio_table(by_seed, "kalman", "finite_difference", "realised_cost_per_s"),
            "cost_finite_difference_over_perfect": ratio_table(by_seed, "finite_difference", "perfect", "realised_cost_per_s"),
            # The floor of kalman / finite_difference: no estimator beats the exact state.
            "cost_perfect_over_finite_difference": ratio_table(by_seed, "perfect", "finite_difference", "realised_cost_per_s"),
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
    if steps:
        h0 = args.plant_steps[0]
        for h, by_seed in steps.items():
            pairs = {seed: {"this": v["kalman"], "ref": steps[h0].get(seed, {}).get("kalman")} for seed, v in by_seed.items()}
            out["plant_steps"][str(h)] = {
                "medians": {k: float(np.median([v["kalman"][k] for v in by_seed.values()])) for k in STEP_KEYS},
                "ratios_to_first": {k: ratio_table(pairs, "this", "ref", k) for k in STEP_KEYS},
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
             f"--sweep-seeds {args.sweep_seeds} --period {args.period:g} --plant-step {args.plant_step:g}"
             + (f" --plant-steps {' '.join(f'{h:g}' for h in args.plant_steps)} --step-seeds {args.step_seeds}" if args.plant_steps else "")
             + f"`; {'/'.join(map(str, args.seeds))} seeds x {args.pushes} random pushes "
             "(2-5 N, 0.2 s, random in-plane direction); ratios are per seed, median over seeds. The scenario is "
             "`kuka_write_G_lqg` with the estimator, the encoder noise, the controller period and the plant step set.", ""]
    for noise, level in out["levels"].items():
        lines += [f"## Encoder noise {float(noise):g} rad ({len(level['runs'])} seeds)", ""]
        rows = [[est] + [level["medians"][est][k] for k in KEYS] for est in ESTIMATORS]
        lines += [table(rows, ["estimator"] + list(KEYS)), ""]
        lines += [table([[k, v] for k, v in level["ratios"].items()], ["ratio (median over seeds)", "value"]), ""]
        r = level["ratios"]
        lines += [f"No estimator costs less than the exact state, so kalman / finite_difference cannot go below "
                  f"perfect / finite_difference = {r['cost_perfect_over_finite_difference']:.3g} here; the filter sits "
                  f"at {r['cost_kalman_over_perfect']:.3g} x perfect, {r['cost_kalman_over_finite_difference']:.3g} x "
                  "finite differences.", ""]
    lines += ["## Filter bandwidth (encoder noise %g rad, %d seeds)" % (args.noise[0], args.sweep_seeds), ""]
    rows = [[float(bw)] + list(v.values()) for bw, v in out["bandwidth_sweep"].items()]
    if rows:
        lines += [table(rows, ["bandwidth_hz"] + list(next(iter(out["bandwidth_sweep"].values())).keys())), ""]
    if out["plant_steps"]:
        h0 = args.plant_steps[0]
        lines += [f"## Plant time step (kalman, encoder noise {args.noise[0]:g} rad, {args.step_seeds} seeds)", "",
                  f"Medians over seeds, then the per-seed ratio to the {h0:g} s plant (median over seeds).", ""]
        rows = []
        for h, v in out["plant_steps"].items():
            rows.append([f"{float(h):g} s"] + [v["medians"][k] for k in STEP_KEYS])
            if float(h) != h0:
                rows.append([f"{float(h):g} / {h0:g}"] + [v["ratios_to_first"][k] for k in STEP_KEYS])
        lines += [table(rows, ["plant step"] + list(STEP_KEYS)), ""]
    finish_report(args.report, lines, out)


if __name__ == "__main__":
    sys.exit(main())
