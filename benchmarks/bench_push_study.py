"""Fig. 13 as a study (issue item 5): pushes along G, normal and tangent, several seeds; prints JSON.

    python benchmarks/bench_push_study.py [--scenario kuka_write_G_real] [--delays 0 0.001 0.002 0.003]
        [--pushes 30] [--seeds 3] [--magnitude 6] [--elbow-magnitude 10] [--tube-pushes 8]
        [--workers 2] [--report reports/kuka_push_study.md]

Runs the shipped ``kuka_write_G_real`` (an arm that is not its model; sensors, Kalman filter,
apparent-mass LQR at 500 Hz) at each actuation delay of ``--delays`` (jitter half the delay),
the constant-gain baselines at ``--baseline-delays``. Each seed is one robot (its plant errors,
``robot.plant.seed``); every run draws its own noise (``random_seed``), so the unpushed reference
shares no noise with the pushed runs. Pushes also act on the elbow (``iiwa_link_4``, through
``sim.applied_generalized_force``), where the wrist sensor does not see them. For
each seed, ``--pushes`` push times spread over the letter (jittered by the seed) are pushed once
along the local normal and once along the tangent (0.2 s, ``--magnitude`` N; every other time in
one run, so that a push has recovered before the next); one unpushed run per seed is the
reference of the identification. Per push: the deviation along the push (metrics'
``deviation_along_push_mm``), the learned stiffness along it, and the second-order fit of the
pushed-minus-unpushed displacement along the push (natural frequency, damping ratio, static
compliance) against the design loop (``studies.design_response``).

The fit's input is the external in-plane force on the pen that the wrist F/T sensor measures
(pushed minus unpushed, along the push; its known 100 Hz low-pass undone, the pen's own
inertia m_pen x'' added): the push plus the change of the paper's friction. The push alone is not the force the loop answers: the pen slides
(mu N = 0.6 N), and a push that turns or slows the sliding velocity turns the Coulomb friction,
a force against the perturbation that the push-only fit reads as extra damping. The push-only
fit is reported beside it (``*_push_only``).

Baselines: constant isotropic gains matched on the median stiffness of the learned K_t, and on
equal control effort (the realised u^T R u of the learned gains under the same pushes, matched by
log-log interpolation between two constant stiffnesses). The criterion that is not circular:
the share of the writing time the pen stays inside the demonstrations' 2-sigma tube (each time
sample's demo mean and covariance, Mahalanobis distance <= 2) under ``--tube-pushes`` random
pushes per seed (random time, direction, 4-8 N, 0.2 s).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from scipy.stats import spearmanr

from _study import encode_once, load_now, random_pushes, run_all, scratch, table, finish_report
from cewrite_drake.artifacts import CostModel
from cewrite_drake.robots.kuka.model import PEN_BODY, make_controller_plant
from cewrite_drake.robots.kuka.plan import letter_to_world
from cewrite_drake.simulation.runner import plan_scenario
from cewrite_drake.simulation.scenario import load_scenario
from cewrite_drake.studies import design_response, push_response_fit

SCENARIO = "kuka_write_G_real"
KEEP = ("time", "pen_tip", "push", "f_W")


def push_times(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(20_000 + seed)
    return np.round(np.linspace(1.0, 10.0, n) + rng.uniform(-0.05, 0.05, n), 3)


def pushes_at(times, direction: str, magnitude: float) -> list[dict]:
    return [{"window": [float(t), float(t) + 0.2], "direction": direction, "magnitude_N": magnitude} for t in times]


def tube_fraction(trace: dict, plan, demos_W: np.ndarray) -> float:
    """Share of the writing samples whose pen tip lies within 2 sigma of the demos at that time."""
    t = trace["time"]
    w = (t >= plan.t[0]) & (t <= plan.t[-1])
    idx = np.clip(np.searchsorted(plan.t, t[w]), 0, len(plan.t) - 1)
    mu = demos_W.mean(axis=0)
    d = demos_W - mu
    cov = np.einsum("dti,dtj->tij", d, d) / (len(demos_W) - 1) + 1e-10 * np.eye(2)  # 10 um floor
    e = trace["pen_tip"][w, :2] - mu[idx]
    m2 = np.einsum("ni,nij,nj->n", e, np.linalg.inv(cov[idx]), e)
    return float(np.mean(m2 <= 4.0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=SCENARIO)
    ap.add_argument("--delays", type=float, nargs="+", default=[0.0, 0.001, 0.002, 0.003],
                    help="actuation delays [s] (robot.actuation_delay_s; jitter half the delay when the plant has one)")
    ap.add_argument("--baseline-delays", type=float, nargs="*", default=[0.002],
                    help="the delays at which the constant-gain baselines run too")
    ap.add_argument("--pushes", type=int, default=30)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--magnitude", type=float, default=6.0)
    ap.add_argument("--elbow-magnitude", type=float, default=10.0)
    ap.add_argument("--tube-pushes", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report", help="write the Markdown tables here")
    args = ap.parse_args(argv)
    if args.pushes < 2 or args.seeds < 1 or args.workers < 1 or not args.magnitude > 0 or args.tube_pushes < 0:
        print("error: need --pushes >= 2, --seeds >= 1, --workers >= 1, --magnitude > 0, --tube-pushes >= 0", file=sys.stderr)
        return 2
    if any(d < 0 for d in args.delays):
        print("error: --delays must be non-negative", file=sys.stderr)
        return 2
    t_start, load0 = time.time(), load_now()
    g = encode_once("GShape", scratch(), load_scenario(args.scenario).letter.precision)
    per_delay, errors, rows = {}, [], []
    for delay in args.delays:
        with_baselines = any(abs(delay - b) < 1e-12 for b in args.baseline_delays)
        summary, d_rows, d_errors = one_delay(args, g, delay, with_baselines)
        per_delay[f"{delay * 1e3:g} ms"] = summary
        rows += [{"delay_s": delay, **r} for r in d_rows]
        errors += [{"delay_s": delay, **e} for e in d_errors]
        print(f"delay {delay:g} s", json.dumps({k: v for k, v in summary.items() if k != "tube"}, default=float), flush=True)
    out = {"settings": vars(args), "machine": {"load_average_1min_at_start": load0}, "errors": errors,
           "summary": per_delay, "pushes": rows, "wall_seconds": time.time() - t_start}
    if args.report:
        write_report(args, out)
    print(json.dumps(out, indent=1, default=float))
    return 0


def seeds_of(seed: int, slot: int) -> list[str]:
    """One robot per study seed (``robot.plant.seed``: the same plant errors in every run of the
    seed), independent noise per run (``random_seed``): a pushed and an unpushed run share no noise."""
    return [f"robot.plant.seed={seed}", f"random_seed={1000 + 16 * seed + slot}"]


def elbow_pushes(plan, times, magnitude: float) -> list[dict]:
    """Pushes of ``magnitude`` [N] on the elbow, 0.2 s from each of ``times``, along the letter's
    local normal there (a world vector)."""
    letter = plan.letter
    out = []
    for t in times:
        i = int(np.clip(np.searchsorted(letter.t, t), 0, len(letter.t) - 1))
        out.append({"window": [float(t), float(t) + 0.2], "vector": [float(v) for v in letter.normal[i]],
                    "magnitude_N": magnitude})
    return out


def deviation_vs_free(trace, free, t0: float, u, *, after: float = 0.4) -> float:
    """The largest pen displacement [mm] along ``u`` of a pushed run against the unpushed one over
    [t0, t0 + ``after``] (their logs share the time grid)."""
    t = trace["time"]
    w = (t >= t0) & (t <= t0 + after)
    d = (trace["pen_tip"][w] - free["pen_tip"][w]) @ np.asarray(u, dtype=float)
    return float(1e3 * np.max(d))


def one_delay(args, g: str, delay: float, with_baselines: bool):
    """The study at one actuation ``delay`` [s]: ``(summary, per-push rows, errors)``."""
    shipped = load_scenario(args.scenario)
    period = shipped.robot.controller_period
    # Logs at every tick: the wrist reading of each tick (for the identification's force).
    base = ["letter.shape=''", f"letter.artifact={g}", f"log_period_s={period}", f"robot.actuation_delay_s={delay}"]
    if not shipped.robot.plant.is_model:
        base.append(f"robot.plant.actuation_jitter_s={delay / 2}")
    lowpass_a = float(np.exp(-2.0 * np.pi * shipped.robot.sensors.ft_cutoff_hz * period))
    pen_mass = make_controller_plant().GetBodyByName(PEN_BODY).default_mass()
    learned_plan = plan_scenario(load_scenario(args.scenario, base))
    K = learned_plan.gains.K
    k_median = float(np.median(np.trace(K, axis1=1, axis2=2) / 2))
    k_mean = float(np.mean(np.trace(K, axis1=1, axis2=2) / 2))
    gains = {"learned": ["robot.gains=learned"]}
    if with_baselines:
        gains["constant_median"] = ["robot.gains=constant", f"robot.constant_stiffness_N_per_m={k_median}"]

    def study_cases(name, overrides, with_free):
        cases, keys = [], []
        for seed in range(args.seeds):
            times = push_times(args.pushes, seed)
            for j, direction in enumerate(("normal", "tangent")):
                for half in (0, 1):
                    cases.append((args.scenario, base + overrides + seeds_of(seed, 2 * j + half),
                                  pushes_at(times[half::2], direction, args.magnitude), KEEP))
                    keys.append((name, seed, direction, half))
            if with_free:
                cases.append((args.scenario, base + overrides + seeds_of(seed, 9), [], KEEP))
                keys.append((name, seed, "free", 0))
                for half in (0, 1):  # the same push times on the elbow
                    cases.append((args.scenario, base + overrides + seeds_of(seed, 4 + half), [], KEEP,
                                  elbow_pushes(learned_plan, times[half::2], args.elbow_magnitude)))
                    keys.append((name, seed, "elbow", half))
        return cases, keys

    cases, keys = [], []
    for name, overrides in gains.items():
        c, k = study_cases(name, overrides, name == "learned")
        cases += c
        keys += k
    # The equal-effort match: the constant at the mean stiffness on seed 0's first normal run.
    if with_baselines:
        cases.append((args.scenario, base + ["robot.gains=constant", f"robot.constant_stiffness_N_per_m={k_mean}"]
                      + seeds_of(0, 0), pushes_at(push_times(args.pushes, 0)[0::2], "normal", args.magnitude), ()))
        keys.append(("constant_mean", 0, "normal", 0))
    results = dict(zip(keys, run_all(cases, args.workers)))
    errors = [{"case": list(k), "error": r["error"]} for k, r in results.items() if "error" in r]

    def effort(key):
        r = results.get(key)
        return r["metrics"]["realised_cost_input_per_s"] if r and "metrics" in r else float("nan")

    c, k, k_effort = [], [], float("nan")
    if with_baselines:
        e_learned = effort(("learned", 0, "normal", 0))
        e_med, e_mean = effort(("constant_median", 0, "normal", 0)), effort(("constant_mean", 0, "normal", 0))
        slope = np.log(e_mean / e_med) / np.log(k_mean / k_median)
        k_effort = float(k_median * np.exp(np.log(e_learned / e_med) / slope))
        gains["constant_effort"] = ["robot.gains=constant", f"robot.constant_stiffness_N_per_m={k_effort}"]
        c, k = study_cases("constant_effort", gains["constant_effort"], False)
    tube_cases, tube_keys = [], []
    for name, overrides in gains.items():
        for seed in range(args.seeds if with_baselines else 0):
            tube_cases.append((args.scenario, base + overrides + seeds_of(seed, 7),
                               random_pushes(seed, args.tube_pushes, magnitude=(4.0, 8.0), spacing=0.8), KEEP))
            tube_keys.append((name, seed, "tube", 0))
    results.update(dict(zip(k + tube_keys, run_all(c + tube_cases, args.workers))))
    errors = [{"case": list(k), "error": r["error"]} for k, r in results.items() if "error" in r]

    # Per push rows.
    rows = []
    for (name, seed, direction, half), r in results.items():
        if direction not in ("normal", "tangent") or "metrics" not in r:
            continue
        times = push_times(args.pushes, seed)[half::2]
        free = results.get(("learned", seed, "free", 0), {}).get("trace")
        for t0, p in zip(times, r["metrics"]["perturbations"]):
            row = {"gains": name, "seed": seed, "direction": direction, "t0": float(t0),
                   "deviation_along_push_mm": p["deviation_along_push_mm"],
                   "stiffness_along_push_N_per_m": p["stiffness_along_push"]}
            if name == "learned" and free is not None:
                ident = push_response_fit(r["trace"], free, float(t0), lowpass_a=lowpass_a, pen_mass=pen_mass)
                design = design_response(learned_plan, float(t0) + 0.1, ident["u"])
                row.update({"identified_omega_rad_per_s": ident["omega_rad_per_s"],
                            "identified_damping_ratio": ident["damping_ratio"],
                            "identified_stiffness_N_per_m": 1.0 / ident["static_gain"],
                            "identified_omega_rad_per_s_push_only": ident["omega_rad_per_s_push_only"],
                            "identified_damping_ratio_push_only": ident["damping_ratio_push_only"],
                            "design_omega_rad_per_s": design["omega_rad_per_s"],
                            "design_damping_ratio": design["damping_ratio"],
                            "design_mass_kg": design["mass_kg"]})
            rows.append(row)
    learned = [r for r in rows if r["gains"] == "learned"]
    summary = {"k_median_N_per_m": k_median, "k_mean_N_per_m": k_mean, "k_equal_effort_N_per_m": k_effort}
    # Elbow pushes: the pen's displacement against the unpushed run (independent noise).
    elbow = []
    for seed in range(args.seeds):
        free = results.get(("learned", seed, "free", 0), {}).get("trace")
        for half in (0, 1):
            r = results.get(("learned", seed, "elbow", half), {})
            if free is None or "trace" not in r:
                continue
            for p in elbow_pushes(learned_plan, push_times(args.pushes, seed)[half::2], args.elbow_magnitude):
                t0 = p["window"][0]
                elbow.append({"seed": seed, "t0": t0, "deviation_mm": deviation_vs_free(r["trace"], free, t0, p["vector"]),
                              "stiffness_along_push_N_per_m": learned_plan.stiffness_along(t0 + 0.1, np.asarray(p["vector"]))})
    if elbow:
        summary["elbow_spearman_deviation_vs_inverse_stiffness"] = float(spearmanr(
            [e["deviation_mm"] for e in elbow], [1 / e["stiffness_along_push_N_per_m"] for e in elbow]).statistic)
        summary["elbow_deviation_median_mm"] = float(np.median([e["deviation_mm"] for e in elbow]))
    dev = np.array([r["deviation_along_push_mm"] for r in learned])
    inv_k = np.array([1.0 / r["stiffness_along_push_N_per_m"] for r in learned])
    summary["spearman_deviation_vs_inverse_stiffness"] = float(spearmanr(dev, inv_k).statistic)
    for direction in ("normal", "tangent"):
        sel = [r for r in learned if r["direction"] == direction]
        summary[f"spearman_{direction}"] = float(spearmanr([r["deviation_along_push_mm"] for r in sel],
                                                           [1 / r["stiffness_along_push_N_per_m"] for r in sel]).statistic)
    ident_rows = [r for r in learned if "identified_omega_rad_per_s" in r]
    rel = lambda a, b: abs(a / b - 1.0)  # noqa: E731
    summary["identified_vs_design_damping_ratio_median_rel_error"] = float(np.median(
        [rel(r["identified_damping_ratio"], r["design_damping_ratio"]) for r in ident_rows]))
    summary["identified_vs_design_omega_median_rel_error"] = float(np.median(
        [rel(r["identified_omega_rad_per_s"], r["design_omega_rad_per_s"]) for r in ident_rows]))
    summary["identified_vs_design_damping_ratio_median_rel_error_push_only"] = float(np.median(
        [rel(r["identified_damping_ratio_push_only"], r["design_damping_ratio"]) for r in ident_rows]))
    summary["identified_vs_design_omega_median_rel_error_push_only"] = float(np.median(
        [rel(r["identified_omega_rad_per_s_push_only"], r["design_omega_rad_per_s"]) for r in ident_rows]))
    summary["identified_vs_learned_stiffness_median_rel_error"] = float(np.median(
        [rel(r["identified_stiffness_N_per_m"], r["stiffness_along_push_N_per_m"]) for r in ident_rows]))
    for direction in ("normal", "tangent"):
        sel = [r for r in ident_rows if r["direction"] == direction]
        summary[f"identified_damping_ratio_median_{direction}"] = float(np.median([r["identified_damping_ratio"] for r in sel]))
        summary[f"design_damping_ratio_median_{direction}"] = float(np.median([r["design_damping_ratio"] for r in sel]))
        summary[f"damping_ratio_median_rel_error_{direction}"] = float(np.median(
            [rel(r["identified_damping_ratio"], r["design_damping_ratio"]) for r in sel]))
        summary[f"damping_ratio_median_rel_error_{direction}_push_only"] = float(np.median(
            [rel(r["identified_damping_ratio_push_only"], r["design_damping_ratio"]) for r in sel]))
        summary[f"omega_median_rel_error_{direction}"] = float(np.median(
            [rel(r["identified_omega_rad_per_s"], r["design_omega_rad_per_s"]) for r in sel]))
    # Tangent / normal stiffness ratio: measured (identified static stiffness) vs learned, per (seed, time).
    by_time = {}
    for r in ident_rows:
        by_time.setdefault((r["seed"], r["t0"]), {})[r["direction"]] = r
    ratio_err = []
    for pair in by_time.values():
        if "normal" in pair and "tangent" in pair:
            measured = pair["tangent"]["identified_stiffness_N_per_m"] / pair["normal"]["identified_stiffness_N_per_m"]
            learned_ratio = pair["tangent"]["stiffness_along_push_N_per_m"] / pair["normal"]["stiffness_along_push_N_per_m"]
            ratio_err.append(rel(measured, learned_ratio))
    summary["tangent_over_normal_stiffness_ratio_median_rel_error"] = float(np.median(ratio_err)) if ratio_err else None
    for name in gains:
        sel = [r["deviation_along_push_mm"] for r in rows if r["gains"] == name]
        summary[f"{name}_deviation_along_push_median_mm"] = float(np.median(sel)) if sel else None
        summary[f"{name}_deviation_along_push_max_mm"] = float(np.max(sel)) if sel else None
    # The 2-sigma tube under random pushes.
    cost = CostModel.load(g)
    section = load_scenario(args.scenario, base).robot
    demos_W = letter_to_world(section, cost.x_ref, cost.demos)
    plans = {name: plan_scenario(load_scenario(args.scenario, base + ov)) for name, ov in gains.items()} if with_baselines else {}
    tube = {}
    for name in (gains if with_baselines else ()):
        fr = [tube_fraction(results[(name, s, "tube", 0)]["trace"], plans[name], demos_W)
              for s in range(args.seeds) if "trace" in results.get((name, s, "tube", 0), {})]
        eff = [results[(name, s, "tube", 0)]["metrics"]["realised_cost_input_per_s"]
               for s in range(args.seeds) if "metrics" in results.get((name, s, "tube", 0), {})]
        tube[name] = {"inside_2sigma_fraction_per_seed": fr, "median": float(np.median(fr)) if fr else None,
                      "effort_median": float(np.median(eff)) if eff else None}
    summary["tube"] = tube
    return summary, rows, errors


def write_report(args, out) -> None:
    lines = ["# Fig. 13 as a study: pushes along G", "",
             f"`python benchmarks/bench_push_study.py --scenario {args.scenario} --delays "
             f"{' '.join(f'{d:g}' for d in args.delays)} --pushes {args.pushes} --seeds {args.seeds} --magnitude "
             f"{args.magnitude:g} --elbow-magnitude {args.elbow_magnitude:g} --tube-pushes {args.tube_pushes}`: "
             f"{args.pushes} push times x (normal, tangent) on the pen and the same times on the elbow x {args.seeds} "
             f"seeds, {args.magnitude:g} N ({args.elbow_magnitude:g} N on the elbow) for 0.2 s. Each seed is one robot "
             "(robot.plant.seed: its plant errors), every run its own noise (random_seed): the unpushed reference "
             "shares no noise with the pushed runs. The identification's input is the external in-plane force "
             "the wrist sensor measures (push + the change of the paper's friction; its low-pass undone); "
             "`*_push_only` fits the same displacement to the push alone. Elbow pushes: the largest pen "
             "displacement along the push against the unpushed run, 0-0.4 s after the push starts.", ""]
    for delay, s in out["summary"].items():
        lines += [f"## Actuation delay {delay}", ""]
        keys = [k for k in s if k != "tube"]
        lines += [table([[k, v if not isinstance(v, list) else ", ".join(f"{x:.4g}" for x in v)] for k, v in
                         ((k, s[k]) for k in keys)], ["quantity", "value"]), ""]
        if s.get("tube"):
            lines += ["Inside the demonstrations' 2-sigma tube under random pushes:", ""]
            lines += [table([[name, v["median"], ", ".join(f"{x:.3f}" for x in v["inside_2sigma_fraction_per_seed"]),
                              v["effort_median"]] for name, v in s["tube"].items()],
                            ["gains", "inside fraction (median)", "per seed", "u^T R u per s (median)"]), ""]
    finish_report(args.report, lines, out)


if __name__ == "__main__":
    sys.exit(main())
