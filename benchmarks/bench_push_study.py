"""Fig. 13 as a study (issue item 5): pushes along G, normal and tangent, several seeds; prints JSON.

    python benchmarks/bench_push_study.py [--scenario kuka_write_G_real] [--delays 0 0.001 0.002 0.003]
        [--pushes 12] [--seeds 3] [--magnitude 6] [--elbow-magnitude 10] [--tube-pushes 8]
        [--baseline-delays 0.002] [--sensor joint_torque|wrist] [--workers 2] [--report reports/kuka_push_study.md]

Runs the shipped ``kuka_write_G_real`` (an arm that is not its model; sensors, Kalman filter,
apparent-mass LQR at 500 Hz) at each actuation delay of ``--delays`` (jitter half the delay),
the constant-gain baselines at ``--baseline-delays``. Each seed is one robot (its plant errors,
``robot.plant.seed``); every run draws its own noise (``random_seed``), so the unpushed reference
shares no noise with the pushed runs. Pushes also act on the elbow (``iiwa_link_4``, through
``sim.applied_generalized_force``), where the wrist sensor does not see them. For
each seed, ``--pushes`` push times spread over the letter (jittered by the seed) are pushed once
along the local normal and once along the tangent (0.2 s, ``--magnitude`` N), in two runs whose
pushes alternate the two directions (:func:`schedule`; a push has recovered before the next);
one unpushed run per seed is the reference of the identification. Per push: the deviation along the push (metrics'
``deviation_along_push_mm``), the learned stiffness along it, and the second-order fit of the
pushed-minus-unpushed displacement along the push (natural frequency, damping ratio, static
compliance) against the design loop (``studies.design_response``).

The fit (``studies.push_response_fit``: an output-error second-order fit) takes as its input the
external in-plane force on the tool that the robot's own sensors measure, pushed minus unpushed
along the push: by default the controller's estimate from the joint torque sensors
(``iiwa.torque_external`` through the pen tip's Jacobian, the scenario's ``force_sensor``), its
100 Hz low-pass and one-tick latency undone; the wrist F/T sensor's reading of the same runs is
fitted beside it (``*_wrist``). That force is the push plus the change of the paper's friction.
The push alone is not the force the loop answers: the pen slides (mu N = 0.6 N), and a push that
turns or slows the sliding velocity turns the Coulomb friction, a force against the perturbation
that the push-only fit reads as extra damping (reported as ``*_push_only``). The design it is
compared with is the discrete loop the LQR was designed for at the controller's period
(``studies.design_response``: u^T K u, u^T D u and the apparent mass along the push).

Baselines in the same table, at ``--baseline-delays``, on the same pushes and seeds:
``constant_effort``, constant isotropic gains at equal control effort (the realised u^T R u of
the learned gains under the same pushes, matched by log-log interpolation between two constant
stiffnesses, the learned median and mean), and ``filtered_difference``, the learned gains acting
on the encoders' backward-difference velocity low-passed at the Kalman filter's bandwidth
(``robot.estimator=filtered_difference``) instead of the filter. The criterion that is not
circular: the share of the writing time the pen stays inside the demonstrations' 2-sigma tube
(each time sample's demo mean and covariance, Mahalanobis distance <= 2) under ``--tube-pushes``
random pushes per seed (random time, direction, 4-8 N, 0.2 s).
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
from cewrite_drake.errors import UserError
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
    ap.add_argument("--pushes", type=int, default=12, help="push times per seed (1-10 s; 12: 0.8 s apart)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--magnitude", type=float, default=6.0)
    ap.add_argument("--elbow-magnitude", type=float, default=10.0)
    ap.add_argument("--tube-pushes", type=int, default=8)
    ap.add_argument("--sensor", choices=("joint_torque", "wrist"),
                    help="the controller's pen-force sensor and the identification's force input (robot.force_sensor; "
                         "default: the scenario's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE", dest="overrides",
                    help="scenario overrides for every run (e.g. a controller setting to try)")
    ap.add_argument("--report", help="write the Markdown tables here")
    args = ap.parse_args(argv)
    if args.pushes < 2 or args.seeds < 1 or args.workers < 1 or not args.magnitude > 0 or args.tube_pushes < 0:
        print("error: need --pushes >= 2, --seeds >= 1, --workers >= 1, --magnitude > 0, --tube-pushes >= 0", file=sys.stderr)
        return 2
    if 9.0 / (args.pushes - 1) < 0.7:
        print(f"error: --pushes {args.pushes} puts the pushes of a run {9.0 / (args.pushes - 1):.2f} s apart, "
              "less than the 0.7 s a push needs to recover (at most 13)", file=sys.stderr)
        return 2
    try:
        load_scenario(args.scenario, args.overrides)  # a bad --set: one error line before the runs
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if any(d < 0 for d in args.delays):
        print("error: --delays must be non-negative", file=sys.stderr)
        return 2
    args.sensor = args.sensor or load_scenario(args.scenario).robot.force_sensor
    args.keep = KEEP + (("pen_force_estimate",) if args.sensor == "joint_torque" else ())
    t_start, load0 = time.time(), load_now()
    g = encode_once("GShape", scratch(), load_scenario(args.scenario).letter.precision)
    per_delay, errors, rows = {}, [], []
    for delay in args.delays:
        with_baselines = any(abs(delay - b) < 1e-12 for b in args.baseline_delays)
        summary, d_rows, d_errors = one_delay(args, g, delay, with_baselines)
        per_delay[f"{delay * 1e3:g} ms"] = summary
        rows += [{"delay_s": delay, **r} for r in d_rows]
        errors += [{"delay_s": delay, **e} for e in d_errors]
        print(f"delay {delay:g} s", json.dumps({k: v for k, v in summary.items() if k not in ("tube", "variants")},
                                               default=float), flush=True)
    out = {"settings": {k: v for k, v in vars(args).items() if k != "keep"}, "machine": {"load_average_1min_at_start": load0}, "errors": errors,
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


#: The study's variants beside the learned controller (the baselines), as scenario overrides
#: (``constant_effort``'s stiffness is matched in the run, :func:`one_delay`).
FILTERED_DIFFERENCE = ["robot.gains=learned", "robot.estimator=filtered_difference", "robot.predictor_delay_s=0",
                       "robot.disturbance_compensation=0"]


def schedule(times, j: int) -> list[tuple[float, str]]:
    """The pushes of pushed run ``j`` (0 or 1) of a seed: ``(t0, direction)`` at every push time,
    normal and tangent alternating, run 1 the other way round, so that the two runs push every
    time once along each direction (a push has recovered before the next, 0.8 s later)."""
    return [(float(t), ("normal", "tangent")[(i + j) % 2]) for i, t in enumerate(times)]


def study_cases(args, base, name, overrides, *, elbow_plan=None):
    """``(cases, keys)`` of one variant: per seed, two pushed runs (:func:`schedule`), one
    unpushed run and, with ``elbow_plan``, the same times on the elbow; every run of a seed is
    the same robot with its own noise (:func:`seeds_of`)."""
    cases, keys = [], []
    for seed in range(args.seeds):
        times = push_times(args.pushes, seed)
        for j in (0, 1):
            pushes = [{"window": [t, t + 0.2], "direction": d, "magnitude_N": args.magnitude} for t, d in schedule(times, j)]
            cases.append((args.scenario, base + overrides + seeds_of(seed, j), pushes, args.keep))
            keys.append((name, seed, "pushed", j))
        cases.append((args.scenario, base + overrides + seeds_of(seed, 9), [], args.keep))
        keys.append((name, seed, "free", 0))
        if elbow_plan is not None:
            cases.append((args.scenario, base + overrides + seeds_of(seed, 4), [], args.keep,
                          elbow_pushes(elbow_plan, times, args.elbow_magnitude)))
            keys.append((name, seed, "elbow", 0))
    # Independent noise: no two runs of a seed share a random_seed (the plant seed is shared).
    for seed in range(args.seeds):
        noise = [c[1][-1] for c, k in zip(cases, keys) if k[1] == seed]
        assert len(set(noise)) == len(noise), noise
    return cases, keys


def one_delay(args, g: str, delay: float, with_baselines: bool):
    """The study at one actuation ``delay`` [s]: ``(summary, per-push rows, errors)``; ``summary``
    holds the learned controller's quantities and, with baselines, ``variants`` (each variant's)."""
    shipped = load_scenario(args.scenario)
    period = shipped.robot.controller_period
    # Logs at every tick: the force reading of each tick (for the identification's force).
    base = ["letter.shape=''", f"letter.artifact={g}", f"log_period_s={period}", f"robot.actuation_delay_s={delay}",
            f"robot.force_sensor={args.sensor}", *args.overrides]
    if not shipped.robot.plant.is_model:
        base.append(f"robot.plant.actuation_jitter_s={delay / 2}")
    lowpass_a = float(np.exp(-2.0 * np.pi * shipped.robot.sensors.ft_cutoff_hz * period))
    pen_mass = make_controller_plant().GetBodyByName(PEN_BODY).default_mass()
    learned_plan = plan_scenario(load_scenario(args.scenario, base))
    K = learned_plan.gains.K
    k_median = float(np.median(np.trace(K, axis1=1, axis2=2) / 2))
    k_mean = float(np.mean(np.trace(K, axis1=1, axis2=2) / 2))
    variants = {"learned": ["robot.gains=learned"]}
    cases, keys = study_cases(args, base, "learned", variants["learned"], elbow_plan=learned_plan)
    if with_baselines:
        variants["filtered_difference"] = FILTERED_DIFFERENCE
        c, k = study_cases(args, base, "filtered_difference", FILTERED_DIFFERENCE)
        cases, keys = cases + c, keys + k
        # The equal-effort match: constants at the median and the mean stiffness on seed 0's first normal run.
        for name, k_c in (("constant_median", k_median), ("constant_mean", k_mean)):
            pushes = [{"window": [t, t + 0.2], "direction": d, "magnitude_N": args.magnitude}
                      for t, d in schedule(push_times(args.pushes, 0), 0)]
            cases.append((args.scenario, base + ["robot.gains=constant", f"robot.constant_stiffness_N_per_m={k_c}"]
                          + seeds_of(0, 0), pushes, ()))
            keys.append((name, 0, "pushed", 0))
    results = dict(zip(keys, run_all(cases, args.workers)))

    def effort(key):
        r = results.get(key)
        return r["metrics"]["realised_cost_input_per_s"] if r and "metrics" in r else float("nan")

    k_effort = float("nan")
    c, k = [], []
    if with_baselines:
        e_learned = effort(("learned", 0, "pushed", 0))
        e_med, e_mean = effort(("constant_median", 0, "pushed", 0)), effort(("constant_mean", 0, "pushed", 0))
        slope = np.log(e_mean / e_med) / np.log(k_mean / k_median)
        k_effort = float(k_median * np.exp(np.log(e_learned / e_med) / slope))
        if np.isfinite(k_effort):
            k_effort = float(np.clip(k_effort, 1.0, shipped.robot.max_stiffness_N_per_m))
            variants["constant_effort"] = ["robot.gains=constant", f"robot.constant_stiffness_N_per_m={k_effort}"]
            c, k = study_cases(args, base, "constant_effort", variants["constant_effort"])
    tube_cases, tube_keys = [], []
    for name, overrides in variants.items():
        for seed in range(args.seeds if with_baselines and args.tube_pushes else 0):
            tube_cases.append((args.scenario, base + overrides + seeds_of(seed, 7),
                               random_pushes(seed, args.tube_pushes, magnitude=(4.0, 8.0), spacing=0.8), args.keep))
            tube_keys.append((name, seed, "tube", 0))
    results.update(dict(zip(k + tube_keys, run_all(c + tube_cases, args.workers))))
    errors = [{"case": list(k), "error": r["error"]} for k, r in results.items() if "error" in r]
    plans = {name: plan_scenario(load_scenario(args.scenario, base + ov)) for name, ov in variants.items()}

    # Per push rows.
    rows = []
    for (name, seed, kind, j), r in results.items():
        if name not in variants or kind != "pushed" or "metrics" not in r:
            continue
        free = results.get((name, seed, "free", 0), {}).get("trace")
        for (t0, direction), pert in zip(schedule(push_times(args.pushes, seed), j), r["metrics"]["perturbations"], strict=True):
            row = {"gains": name, "seed": seed, "direction": direction, "t0": float(t0),
                   "deviation_along_push_mm": pert["deviation_along_push_mm"],
                   "stiffness_along_push_N_per_m": pert["stiffness_along_push"],
                   "effort_per_s": r["metrics"]["realised_cost_input_per_s"],
                   "force_chatter_N": r["metrics"]["force_chatter_N"]}
            if free is not None and "trace" in r:
                try:
                    ident = push_response_fit(r["trace"], free, float(t0), lowpass_a=lowpass_a, force=args.sensor,
                                              pen_mass=pen_mass)
                except (ValueError, np.linalg.LinAlgError) as e:
                    rows.append(row | {"identification_error": str(e)})
                    continue
                design = design_response(plans[name], float(t0) + 0.1, ident["u"], period=period)
                row.update({"identified_omega_rad_per_s": ident["omega_rad_per_s"],
                            "identified_damping_ratio": ident["damping_ratio"],
                            "identified_stiffness_N_per_m": 1.0 / ident["static_gain"],
                            "identified_fit_rms": ident["fit_rms"],
                            "identified_omega_rad_per_s_push_only": ident["omega_rad_per_s_push_only"],
                            "identified_damping_ratio_push_only": ident["damping_ratio_push_only"],
                            "design_omega_rad_per_s": design["omega_rad_per_s"],
                            "design_damping_ratio": design["damping_ratio"],
                            "design_continuous_damping_ratio": design["continuous_damping_ratio"],
                            "design_mass_kg": design["mass_kg"]})
                if args.sensor == "joint_torque":  # the wrist sensor of the same runs, side by side
                    wrist = push_response_fit(r["trace"], free, float(t0), lowpass_a=lowpass_a, force="wrist",
                                              pen_mass=pen_mass)
                    row.update({"identified_damping_ratio_wrist": wrist["damping_ratio"],
                                "identified_omega_rad_per_s_wrist": wrist["omega_rad_per_s"]})
            rows.append(row)
    summary = {"k_median_N_per_m": k_median, "k_mean_N_per_m": k_mean, "k_equal_effort_N_per_m": k_effort}
    summary.update(variant_summary([r for r in rows if r["gains"] == "learned"]))
    # Elbow pushes: the pen's displacement against the unpushed run (independent noise).
    elbow = []
    for seed in range(args.seeds):
        free = results.get(("learned", seed, "free", 0), {}).get("trace")
        r = results.get(("learned", seed, "elbow", 0), {})
        if free is not None and "trace" in r:
            for pert in elbow_pushes(learned_plan, push_times(args.pushes, seed), args.elbow_magnitude):
                t0 = pert["window"][0]
                elbow.append({"seed": seed, "t0": t0, "deviation_mm": deviation_vs_free(r["trace"], free, t0, pert["vector"]),
                              "stiffness_along_push_N_per_m": learned_plan.stiffness_along(t0 + 0.1, np.asarray(pert["vector"]))})
    if elbow:
        summary["elbow_spearman_deviation_vs_inverse_stiffness"] = float(spearmanr(
            [e["deviation_mm"] for e in elbow], [1 / e["stiffness_along_push_N_per_m"] for e in elbow]).statistic)
        summary["elbow_deviation_median_mm"] = float(np.median([e["deviation_mm"] for e in elbow]))
    if with_baselines:
        summary["variants"] = {name: variant_summary([r for r in rows if r["gains"] == name]) for name in variants}
    # The 2-sigma tube under random pushes.
    tube = {}
    if with_baselines and args.tube_pushes:
        cost = CostModel.load(g)
        section = load_scenario(args.scenario, base).robot
        demos_W = letter_to_world(section, cost.x_ref, cost.demos)
        for name in variants:
            fr = [tube_fraction(results[(name, s, "tube", 0)]["trace"], plans[name], demos_W)
                  for s in range(args.seeds) if "trace" in results.get((name, s, "tube", 0), {})]
            eff = [results[(name, s, "tube", 0)]["metrics"]["realised_cost_input_per_s"]
                   for s in range(args.seeds) if "metrics" in results.get((name, s, "tube", 0), {})]
            tube[name] = {"inside_2sigma_fraction_per_seed": fr, "median": float(np.median(fr)) if fr else None,
                          "effort_median": float(np.median(eff)) if eff else None}
    summary["tube"] = tube
    return summary, rows, errors


def _median(values) -> float:
    values = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(values)) if values else float("nan")


def _spearman(a, b) -> float:
    if len(a) < 3 or np.ptp(b) == 0:
        return float("nan")  # constant gains: no stiffness to rank by
    return float(spearmanr(a, b).statistic)


def variant_summary(rows: list[dict]) -> dict:
    """One variant's quantities over its per-push ``rows`` (see :func:`one_delay`)."""
    out = {}
    if not rows:
        return out
    rel = lambda a, b: abs(a / b - 1.0)  # noqa: E731
    dev = [r["deviation_along_push_mm"] for r in rows]
    out["spearman_deviation_vs_inverse_stiffness"] = _spearman(dev, [1.0 / r["stiffness_along_push_N_per_m"] for r in rows])
    for direction in ("normal", "tangent"):
        sel = [r for r in rows if r["direction"] == direction]
        out[f"spearman_{direction}"] = _spearman([r["deviation_along_push_mm"] for r in sel],
                                                 [1.0 / r["stiffness_along_push_N_per_m"] for r in sel])
    ident = [r for r in rows if "identified_damping_ratio" in r]
    if ident:
        out["identified_vs_design_damping_ratio_median_rel_error"] = _median(
            [rel(r["identified_damping_ratio"], r["design_damping_ratio"]) for r in ident])
        out["identified_vs_design_omega_median_rel_error"] = _median(
            [rel(r["identified_omega_rad_per_s"], r["design_omega_rad_per_s"]) for r in ident])
        if "identified_damping_ratio_wrist" in ident[0]:
            out["identified_vs_design_damping_ratio_median_rel_error_wrist"] = _median(
                [rel(r["identified_damping_ratio_wrist"], r["design_damping_ratio"]) for r in ident])
        out["identified_vs_design_damping_ratio_median_rel_error_push_only"] = _median(
            [rel(r["identified_damping_ratio_push_only"], r["design_damping_ratio"]) for r in ident])
        out["identified_vs_learned_stiffness_median_rel_error"] = _median(
            [rel(r["identified_stiffness_N_per_m"], r["stiffness_along_push_N_per_m"]) for r in ident])
        out["fit_rms_median"] = _median([r["identified_fit_rms"] for r in ident])
        for direction in ("normal", "tangent"):
            sel = [r for r in ident if r["direction"] == direction]
            out[f"identified_damping_ratio_median_{direction}"] = _median([r["identified_damping_ratio"] for r in sel])
            if sel and "identified_damping_ratio_wrist" in sel[0]:
                out[f"identified_damping_ratio_median_{direction}_wrist"] = _median(
                    [r["identified_damping_ratio_wrist"] for r in sel])
            out[f"identified_damping_ratio_median_{direction}_push_only"] = _median(
                [r["identified_damping_ratio_push_only"] for r in sel])
            out[f"design_damping_ratio_median_{direction}"] = _median([r["design_damping_ratio"] for r in sel])
            out[f"damping_ratio_median_rel_error_{direction}"] = _median(
                [rel(r["identified_damping_ratio"], r["design_damping_ratio"]) for r in sel])
            out[f"omega_median_rel_error_{direction}"] = _median(
                [rel(r["identified_omega_rad_per_s"], r["design_omega_rad_per_s"]) for r in sel])
        # Tangent / normal stiffness ratio: measured (identified static stiffness) vs the gains', per (seed, time).
        by_time = {}
        for r in ident:
            by_time.setdefault((r["seed"], r["t0"]), {})[r["direction"]] = r
        ratio_err = []
        for pair in by_time.values():
            if "normal" in pair and "tangent" in pair:
                measured = pair["tangent"]["identified_stiffness_N_per_m"] / pair["normal"]["identified_stiffness_N_per_m"]
                planned = pair["tangent"]["stiffness_along_push_N_per_m"] / pair["normal"]["stiffness_along_push_N_per_m"]
                ratio_err.append(rel(measured, planned))
        out["tangent_over_normal_stiffness_ratio_median_rel_error"] = _median(ratio_err)
    out["deviation_along_push_median_mm"] = _median(dev)
    out["deviation_along_push_max_mm"] = float(np.max(dev))
    out["effort_u_R_u_per_s_median"] = _median([r["effort_per_s"] for r in rows])
    out["force_chatter_N_median"] = _median([r["force_chatter_N"] for r in rows])
    out["pushes"] = len(rows)
    return out


def write_report(args, out) -> None:
    lines = ["# Fig. 13 as a study: pushes along G", "",
             f"`python benchmarks/bench_push_study.py --scenario {args.scenario} --sensor {args.sensor} --delays "
             f"{' '.join(f'{d:g}' for d in args.delays)} --baseline-delays {' '.join(f'{d:g}' for d in args.baseline_delays)} "
             f"--pushes {args.pushes} --seeds {args.seeds} --magnitude "
             f"{args.magnitude:g} --elbow-magnitude {args.elbow_magnitude:g} --tube-pushes {args.tube_pushes} "
             f"--workers {args.workers}`: "
             f"{args.pushes} push times x (normal, tangent) on the pen and the same times on the elbow x {args.seeds} "
             f"seeds, {args.magnitude:g} N ({args.elbow_magnitude:g} N on the elbow) for 0.2 s. Each seed is one robot "
             "(robot.plant.seed: its plant errors), every run its own noise (random_seed): the unpushed reference "
             "shares no noise with the pushed runs. The identification (an output-error second-order fit of the "
             "pushed-minus-unpushed displacement along the push, each relative to its mean over the 0.1 s before "
             f"the push) takes as its input the external in-plane force the {args.sensor.replace('_', ' ')} sensors "
             "measure (push + the change of the paper's friction; their low-pass and one-tick latency undone)"
             + ("; `*_wrist`: the wrist F/T sensor of the same runs" if args.sensor == "joint_torque" else "")
             + "; `*_push_only` fits the same displacement to the push alone. The design is the discrete loop "
             "the LQR was designed for at the controller's period (u^T K u, u^T D u and the apparent mass along the "
             "push). Elbow pushes: the largest pen displacement along the push against the unpushed run, "
             "0-0.4 s after the push starts. Baselines (at the baseline delays): `constant_effort`, constant "
             "isotropic gains at the learned gains' control effort (u^T R u); `filtered_difference`, the learned "
             "gains on the encoders' backward-difference velocity low-passed at the Kalman filter's bandwidth.", ""]
    for delay, s in out["summary"].items():
        lines += [f"## Actuation delay {delay}", ""]
        variants = s.get("variants")
        if variants:
            names = list(variants)
            keys = list(dict.fromkeys(k for v in variants.values() for k in v))
            lines += [table([[k] + [variants[n].get(k, "") for n in names] for k in keys], ["quantity"] + names), ""]
            extra = [[k, s[k]] for k in s if k not in ("tube", "variants") and k not in keys]
            lines += ["The learned controller's other quantities:", "", table(extra, ["quantity", "value"]), ""]
        else:
            lines += [table([[k, s[k]] for k in s if k not in ("tube", "variants")], ["quantity", "value"]), ""]
        if s.get("tube"):
            lines += ["Inside the demonstrations' 2-sigma tube under random pushes:", ""]
            lines += [table([[name, v["median"], ", ".join(f"{x:.3f}" for x in v["inside_2sigma_fraction_per_seed"]),
                              v["effort_median"]] for name, v in s["tube"].items()],
                            ["gains", "inside fraction (median)", "per seed", "u^T R u per s (median)"]), ""]
    finish_report(args.report, lines, out)


if __name__ == "__main__":
    sys.exit(main())
