"""kuka_write_G_real over seeds of its plant errors: does the controller hold up on an arm that
is not its model? (issue 19's targets, reports/kuka_real.md)

Per variant (the shipped scenario, plus ``--set`` overrides) and per seed ``k`` (``random_seed=k``:
a new draw of every plant error, sensor noise and jitter; the letter is encoded once, seed 0):
completed, mean pen force [N] (target 2 +- 0.2), contact fraction (>= 0.99), contour RMSE [mm]
(<= 1; the metric version of this branch), the compliant/stiff push-deviation ratio (>= 2).

    python benchmarks/bench_kuka_real.py --seeds 20 --workers 1
    python benchmarks/bench_kuka_real.py --seeds 4 --delays 0.003 0.004 0.006 0.008 0.012 --report reports/kuka_real_delays.md
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from _study import encode_once, finish_report, load_now, run_all, scratch, table

VARIANTS = {
    "kalman + joint torque, tared in the air (shipped)": [],
    "kalman + wrist F/T, on the paper from the start (shipped before 2026-12-22)": [
        "robot.force_sensor=wrist", "robot.tare_s=0"],
    "kalman + wrist F/T, with the approach": ["robot.force_sensor=wrist"],
    "perfect state (control)": ["robot.estimator=perfect", "robot.predictor_delay_s=0", "robot.disturbance_compensation=0"],
    "perfect state, wrist F/T on the paper (the control before 2026-12-22)": [
        "robot.estimator=perfect", "robot.predictor_delay_s=0", "robot.disturbance_compensation=0", "robot.force_sensor=wrist",
        "robot.tare_s=0"],
    "kalman + joint torque, untared": ["robot.tare_s=0"],
    "kalman + wrist, force kp 1": ["robot.force_sensor=wrist", "robot.tare_s=0", "robot.pen_force_kp=1.0"],
    "kalman + wrist, integral clamp 1 N": ["robot.force_sensor=wrist", "robot.tare_s=0", "robot.pen_force_i_max_N=1.0"],
    "kalman + joint torque, normal damping 40 N s/m only (shipped before 2026-12-22 06:40)": [
        "robot.pen_down_damping_per_s=0"],
    "kalman + joint torque, Smith-predictor state prediction over the nominal loop delay": [
        "robot.predictor_delay_s=NOMINAL"],
    "kalman + joint torque, the controller before its friction model and predictor (main b09908c)": [
        "robot.friction_model.coulomb_N_m=[]", "robot.friction_model.viscous_N_m_s_per_rad=[]",
        "robot.predictor_delay_s=0", "robot.disturbance_compensation=0"],
}


def summarise(results: list[dict]) -> dict:
    ok = [r["metrics"] for r in results if "metrics" in r]
    out = {"runs": len(results), "completed": len(ok)}
    if not ok:
        return out
    f = np.array([m["pen_force_mean_N"] for m in ok])
    c = np.array([m["contact_fraction"] for m in ok])
    e = np.array([m["contour_rmse_mm"] for m in ok])
    ratio = np.array([m["perturbations"][0]["deviation_along_push_mm"] / m["perturbations"][1]["deviation_along_push_mm"]
                      for m in ok])
    inside = (np.abs(f - 2.0) <= 0.2) & (c >= 0.99) & (e <= 1.0) & (ratio >= 2.0)
    out["per_seed"] = [{"pen_force_mean_N": float(a), "pen_force_min_N": float(m["pen_force_min_N"]),
                        "contact_fraction": float(b), "contour_rmse_mm": float(x), "push_ratio": float(r),
                        "all_targets": bool(i)} for a, b, x, r, i, m in zip(f, c, e, ratio, inside, ok)]
    out.update(force_mean_range=[float(f.min()), float(f.max())], contact_min=float(c.min()),
               contour_max_mm=float(e.max()), contour_median_mm=float(np.median(e)),
               ratio_min=float(ratio.min()), all_targets=int(inside.sum()),
               cpu_realtime_median=float(np.median([m["realtime_factor_cpu"] for m in ok])))
    jt = [m["pen_force_joint_torque_mean_N"] for m in ok if "pen_force_joint_torque_mean_N" in m]
    if jt:
        out["joint_torque_estimate_mean_range"] = [float(min(jt)), float(max(jt))]
    return out


def _largest_prefix(delays, ok) -> str:
    """The largest of the sorted ``delays`` [s] up to which every one is in ``ok``, as text."""
    best = None
    for d in sorted(delays):
        if d not in ok:
            break
        best = d
    return "none of these delays" if best is None else f"{best * 1e3:g} ms"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed-start", type=int, default=0, help="the first seed (random_seed = start .. start + seeds - 1)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), help="which variants (names of VARIANTS)")
    ap.add_argument("--delays", type=float, nargs="*", default=[],
                    help="each variant (default: the shipped one) at these actuation delays [s] (jitter 1 ms); "
                         "a variant's NOMINAL is the delay plus the sensing delay (the loop delay a controller may "
                         "be told, never the plant's draw)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scenario override for the --delays runs (e.g. robot.force_sensor=wrist), repeatable")
    ap.add_argument("--report", default="reports/kuka_real.md")
    args = ap.parse_args()
    if args.delays:  # the largest delay that stays stable, per variant
        chosen = args.variants if args.variants != list(VARIANTS) else [next(iter(VARIANTS))]
        sensing = 0.001  # kuka_write_G_real's robot.plant.sensing_delay_s (nominal)
        for name in chosen:
            for d in args.delays:
                sets = [o.replace("NOMINAL", f"{d + sensing:g}") for o in VARIANTS[name]]
                VARIANTS[f"{name}: actuation delay {d * 1e3:g} ms"] = sets + args.set + [f"robot.actuation_delay_s={d}"]
        args.variants = [f"{name}: actuation delay {d * 1e3:g} ms" for name in chosen for d in args.delays]
    seeds = range(args.seed_start, args.seed_start + args.seeds)
    letter = encode_once("GShape", scratch())
    t0 = time.perf_counter()
    out = {"machine": {"load_average_1min_at_start": load_now()}, "variants": {}, "errors": []}
    for name in args.variants:
        cases = [("kuka_write_G_real", [f"letter.artifact={letter}", "letter.shape=''", f"random_seed={k}"]
                  + VARIANTS[name], None, []) for k in seeds]
        results = run_all(cases, args.workers)
        out["variants"][name] = summarise(results)
        out["errors"] += [{"case": f"{name}, seed {k}", "error": r["error"]} for k, r in zip(seeds, results) if "error" in r]
        print(name, json.dumps({k: v for k, v in out["variants"][name].items() if k != "per_seed"}), flush=True)
    out["wall_seconds"] = time.perf_counter() - t0
    rows = []
    for name, s in out["variants"].items():
        rows.append([name, f"{s['completed']}/{s['runs']}",
                     "-" if "force_mean_range" not in s else "{:.3f}-{:.3f}".format(*s["force_mean_range"]),
                     s.get("contact_min", float("nan")), s.get("contour_max_mm", float("nan")),
                     s.get("ratio_min", float("nan")), f"{s.get('all_targets', 0)}/{s['runs']}",
                     "-" if "joint_torque_estimate_mean_range" not in s
                     else "{:.3f}-{:.3f}".format(*s["joint_torque_estimate_mean_range"])])
    summary = []
    if args.delays:
        for name in chosen:
            held = [d for d in args.delays if out["variants"][f"{name}: actuation delay {d * 1e3:g} ms"].get(
                "all_targets", 0) == args.seeds]
            stable = [d for d in args.delays if out["variants"][f"{name}: actuation delay {d * 1e3:g} ms"]["completed"]
                      == args.seeds]
            summary.append(f"- {name}: every target held in every run up to "
                           f"{_largest_prefix(args.delays, held)}; every run completed up to "
                           f"{_largest_prefix(args.delays, stable)}.")
        summary.append("")
    lines = ["# kuka_write_G_real over seeds of its plant errors" + (" and actuation delays" if args.delays else ""), "",
             f"{args.seeds} seeds per variant (random_seed = {seeds[0]}..{seeds[-1]}: every plant error, noise and "
             "jitter redrawn; the letter encoded once). Targets: pen force 2 +- 0.2 N, contact >= 99 %, contour "
             "RMSE <= 1 mm (two-sided: ink to reference and reference to ink), compliant/stiff push ratio >= 2.", "",
             table(rows, ["variant", "completed", "mean pen force range [N]", "min contact", "max contour [mm]",
                          "min push ratio", "all targets", "joint-torque force estimate [N]"]), "", *summary]
    finish_report(args.report, lines, out)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
