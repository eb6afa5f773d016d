"""Benchmark of the Allegro decoding (its targets in reports/allegro_results.md); prints one JSON object.

    python benchmarks/bench_decode.py [--cost runs/e.npz] [--seed 0] [--iterations 1000]

* kappa throughput: the batched numpy kappa against the MultibodyPlant kappa (Drake's
  CalcPointsPositions for the three fingertips, one configuration at a time, then the same
  virtual-frame arithmetic on floats), on the same configurations in the same run, the two
  interleaved over 7 repeats with BLAS on one thread; and the same for the fingertips alone.
* decoding LASA heee on the defaults (N = 15, 1000 iterations): wall time, the decoded pen
  RMSE against the scaled reference, fingertip-distance error, joint-limit violations, and
  the sampled cost (median over the N samples) at the start, at iteration 400 and at the end.
* the decoded motion executed by the shipped ``allegro_write_e`` scenario as the virtual-pen
  replay (``VIRTUAL_REPLAY``; its timing, gains and plant; no recording) with this trajectory: executed tracking RMSE and its ratio
  to the decoded one (the metrics of :data:`cewrite_drake.simulation.metrics.SCHEMA`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np


def kappa_throughput(hand, rng, n_batched=(15 + 1) * 1000, n_plant=1000, repeats=7):
    """Batched kappa on one CEM population (16 x 1000 configurations) against the plant kappa on
    the first ``n_plant`` of the same configurations, interleaved (batched, plant, batched, ...)
    ``repeats`` times so that both see the same load; each side's best time per configuration.
    Also the fingertips alone, and the per-repeat ratios (their median is reported too)."""
    from cewrite_drake.numerics.threads import one_blas_thread
    from cewrite_drake.studies import PlantPenKinematics
    from cewrite_drake.robots.allegro.model import hand_plant

    reference = PlantPenKinematics(hand_plant(), hand.p_VP)
    Q = rng.uniform(hand.lower, hand.upper, size=(n_batched, hand.fk.n_q))
    Qb = Q.reshape(16, -1, hand.fk.n_q)  # one CEM population: (N + 1, T, n_q)
    sub = Q[:n_plant]
    hand.kappa(Qb), hand.fk.tip_positions(Qb)  # first call records and binds the program
    per = {"kappa": [], "tips": [], "plant_kappa": [], "plant_tips": []}

    def clock(fn):
        t = time.perf_counter()
        fn()
        return time.perf_counter() - t

    with one_blas_thread():  # both sides single-threaded, as in decode
        for _ in range(repeats):
            per["kappa"].append(clock(lambda: hand.kappa(Qb)) / n_batched)
            per["plant_kappa"].append(clock(lambda: [reference.pen(q) for q in sub]) / n_plant)
            per["tips"].append(clock(lambda: hand.fk.tip_positions(Qb)) / n_batched)
            per["plant_tips"].append(clock(lambda: [reference.tip_positions(q) for q in sub]) / n_plant)
    best = {k: min(v) for k, v in per.items()}
    ratios = sorted(p / b for p, b in zip(per["plant_kappa"], per["kappa"]))
    pen_plant = np.array([reference.pen(q) for q in sub])
    agree = float(np.abs(hand.kappa.pen(sub) - pen_plant).max())
    return {
        "batched_kappa_configs_per_s": 1 / best["kappa"],
        "plant_kappa_configs_per_s": 1 / best["plant_kappa"],
        "kappa_throughput_ratio": best["plant_kappa"] / best["kappa"],
        "kappa_ratio_per_repeat_min_median_max": [ratios[0], ratios[len(ratios) // 2], ratios[-1]],
        "batched_tips_configs_per_s": 1 / best["tips"],
        "plant_tips_configs_per_s": 1 / best["plant_tips"],
        "tips_throughput_ratio": best["plant_tips"] / best["tips"],
        "batched_ns_per_config": 1e9 * best["kappa"],
        "plant_us_per_config": 1e6 * best["plant_kappa"],
        "max_abs_difference_m": agree,
        "configurations": {"batched": n_batched, "plant": n_plant, "shape_batched": list(Qb.shape),
                           "repeats": repeats},
    }


def execute(traj, out_dir: Path, cost_path=None) -> dict:
    """Run ``traj`` in the shipped ``allegro_write_e`` scenario's virtual-pen replay (written in
    its own duration, no recording; its letter the cost file ``cost_path`` it was decoded from,
    if given, else heee); the run's metrics."""
    from cewrite_drake.robots.allegro.config import VIRTUAL_REPLAY
    from cewrite_drake.simulation.runner import run
    from cewrite_drake.simulation.scenario import load_scenario

    path = traj.save(out_dir / "decoded.npz")
    scenario = load_scenario("allegro_write_e", [f"robot.trajectory={path}", f"timing.writing_s={traj.duration!r}",
                                                 "recording.enabled=false", *VIRTUAL_REPLAY,
                                                 *([f"letter.artifact={os.path.abspath(cost_path)}", 'letter.shape=""']
                                                   if cost_path else [])])
    return run(scenario).metrics


def main(argv=None) -> int:
    from cewrite_drake.artifacts import CostModel
    from cewrite_drake.learning.decode import DecodeSettings
    from cewrite_drake.learning.letters import LetterSource, load_cost
    from cewrite_drake.robots.allegro.decoding import decode_allegro
    from cewrite_drake.robots.allegro.kinematics import writing_hand
    from cewrite_drake.simulation.metrics import json_safe

    parser = argparse.ArgumentParser(description="Allegro decoding benchmark (JSON on stdout)")
    parser.add_argument("--cost", help="heee cost model (default: encode it now; not timed)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--iterations", type=int, default=DecodeSettings().iterations)
    parser.add_argument("--save", help="also save the decoded trajectory here (.npz)")
    args = parser.parse_args(argv)

    hand = writing_hand()
    out = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "load_average_at_start": os.getloadavg()}}
    out["kappa"] = kappa_throughput(hand, np.random.default_rng(args.seed))
    t = time.perf_counter()
    # (Encoded with seed 0 whatever --seed, as the report's cost.)
    cost = CostModel.load(args.cost) if args.cost else load_cost(LetterSource(shape="heee"), 0)
    out["encode_seconds"] = None if args.cost else time.perf_counter() - t
    settings = DecodeSettings(seed=args.seed, iterations=args.iterations)
    t = time.perf_counter()
    traj = decode_allegro(cost, settings, hand=hand)
    wall = time.perf_counter() - t
    if args.save:
        traj.save(args.save)
    h = np.median(traj.cost_history, axis=1)
    at = min(400, len(h)) - 1
    m = traj.meta["metrics"]
    out["decode"] = {
        "samples": settings.samples, "iterations": settings.iterations, "wall_seconds": wall,
        "letter_height_mm": settings.letter_height * 1e3,
        "letter_width_mm": traj.meta["letter_width_m"] * 1e3,
        "pen_rmse_mm": m["pen_rmse_mm"], "pen_rmse_percent_of_height": 100 * m["pen_rmse_fraction"],
        "pen_max_error_mm": m["pen_max_error_mm"], "plane_error_max_mm": m["plane_error_max_mm"],
        "grasp_distance_error_mm": m["grasp_distance_error_mm"],
        "joint_limit_violations": m["joint_limit_violations"],
        "median_cost_initial": float(h[0]), "median_cost_at_400": float(h[at]), "median_cost_final": float(h[-1]),
        "final_over_initial": float(h[-1] / h[0]),
        "at_400_over_final": float(h[at] / h[-1]),
        "mean_trajectory_cost_final": traj.meta["final_cost"],
        "final_cost_terms": traj.meta["final_cost_terms"],
    }
    with tempfile.TemporaryDirectory() as tmp:
        sim = execute(traj, Path(tmp), args.cost)
    out["execute"] = {k: sim[k] for k in ("tracking_rmse_mm", "decoded_tracking_rmse_mm", "tracking_rmse_ratio",
                                          "contour_rmse_mm", "grasp_distance_error_mm", "joint_limit_violations",
                                          "joint_tracking_rmse_rad", "max_abs_actuation_Nm", "sim_seconds",
                                          "realtime_factor")}
    d, k, e = out["decode"], out["kappa"], out["execute"]
    out["targets"] = {
        "kappa_ratio_ge_100": k["kappa_throughput_ratio"] >= 100,
        "decode_le_20s": d["wall_seconds"] <= 20,
        "pen_rmse_le_2_percent": d["pen_rmse_percent_of_height"] <= 2,
        "grasp_within_1mm": d["grasp_distance_error_mm"] <= 1,
        "no_joint_limit_violation": d["joint_limit_violations"] == 0,
        "final_median_le_0.2_initial": d["final_over_initial"] <= 0.2,
        "median_at_400_within_5_percent": abs(d["at_400_over_final"] - 1) <= 0.05,
        "executed_rmse_le_2x_decoded": e["tracking_rmse_ratio"] <= 2,
    }
    out["machine"]["load_average_at_end"] = os.getloadavg()
    print(json.dumps(json_safe(out), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
