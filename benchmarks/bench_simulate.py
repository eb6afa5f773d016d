"""Targets of the KUKA writing issue, measured; prints JSON.

    python benchmarks/bench_simulate.py [--reports reports] [--quick]

Runs (no Meshcat): G unperturbed (with the PI pen-force regulator, and with the
feedforward pen force alone for comparison), G with the two pushes (learned and constant
gains), N and W with G's weights in the local frame (the paper) and in the global frame (the
control of Fig. 14), the LQG scenario (kuka_write_G_lqg at 500 Hz, and at 1 kHz), a 1 s cProfile
of the LQG loop, finite_horizon_lqr for T = 1000, n = 4. Each shape is encoded once (seed 0; the paper's local-diagonal precision model unless --precision local-full, as the shipped KUKA scenarios). With ``--reports`` it writes the
figures reports/kuka_*.png and reports/kuka_results.md from these numbers.
"""

from __future__ import annotations

import argparse
import copy
import cProfile
import dataclasses
import io
import json
import platform
import pstats
import tempfile
import time
from pathlib import Path

import numpy as np

from _study import encode_once
from _provenance import stamped
from cewrite_drake.files import atomic_write_text
from cewrite_drake.learning.letters import LetterSource
from cewrite_drake.numerics.lqr import double_integrator, finite_horizon_lqr, tool_cost
from cewrite_drake.simulation.metrics import json_safe
from cewrite_drake.simulation.runner import run
from cewrite_drake.simulation.scenario import load_scenario


def bench_lqr(repeats: int = 20) -> dict:
    A, B = double_integrator(0.01, 3.0)
    rng = np.random.default_rng(0)
    Q = tool_cost(np.stack([np.diag(rng.uniform(1e3, 1e5, 2)) for _ in range(1000)]))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        finite_horizon_lqr(A, B, Q, 1e-2 * np.eye(2), Q[-1])
        times.append(time.perf_counter() - t0)
    return {"T": 1000, "n": 4, "best_ms": 1000 * min(times), "median_ms": 1000 * float(np.median(times)), "target_ms": 50}


def scenario(name: str, artifacts: dict, *, writing_s: float | None = None, perturbations=None, **robot):
    """The shipped scenario ``name`` on the encoded ``artifacts`` (shape -> path), no recording;
    optionally its writing time, its pushes and ``robot`` fields changed (a controller faster
    than the plant's step steps the plant at the controller's period)."""
    s = load_scenario(name)
    period = robot.get("controller_period")
    if period is not None and period < s.plant_config.time_step:
        plant_config = copy.copy(s.plant_config)
        plant_config.time_step = period
        s = dataclasses.replace(s, plant_config=plant_config)
    weights = s.robot.weights_from
    if weights.shape:
        weights = LetterSource(artifact=artifacts[weights.shape])
    timing = s.timing if writing_s is None else dataclasses.replace(s.timing, writing_s=writing_s)
    return dataclasses.replace(
        s, letter=LetterSource(artifact=artifacts[s.letter.shape]), timing=timing,
        perturbations=s.perturbations if perturbations is None else perturbations,
        recording=dataclasses.replace(s.recording, enabled=False),
        robot=dataclasses.replace(s.robot, weights_from=weights, **robot),
    )


def profile_loop(s, seconds: float = 1.0) -> dict:
    """Where the wall time of a run goes (cProfile, tottime grouped)."""
    pr = cProfile.Profile()
    pr.enable()
    r = run(s, end_time=seconds)
    pr.disable()
    stats = pstats.Stats(pr, stream=io.StringIO())
    total = sum(v[2] for v in stats.stats.values())
    out = {"profiled_seconds": total, "realtime_factor_under_profiler": r.metrics["realtime_factor"]}
    by_func = {}
    for (file, line, func), (cc, nc, tt, ct, callers) in stats.stats.items():
        by_func[(Path(file).name, func)] = (tt, ct)
    # (robots/kuka/systems.py and simulation/systems.py; the reference is Drake's C++
    # TrajectorySource, inside AdvanceTo's own time.)
    def cumulative(*funcs):
        return sum(v[1] for k, v in by_func.items() if k[0] == "systems.py" and k[1] in funcs)

    advance_self = sum(v[0] for k, v in by_func.items() if "AdvanceTo" in k[1])
    def cumulative_in(file, *funcs):
        return sum(v[1] for k, v in by_func.items() if k[0] == file and k[1] in funcs)

    out.update({
        "controller_command_s": cumulative("command"),
        "controller_update_incl_input_eval_s": cumulative("UpdateTorque"),
        "kalman_posterior_s (prediction with M^-1, update)": cumulative_in("sensing.py", "_CalcPosterior"),
        "wrist_sensor_s": cumulative_in("sensing.py", "CalcForce"),
        "encoders_s": cumulative_in("sensing.py", "CalcMeasurement"),
        "perturbation_injector_s": cumulative("CalcSpatialForces", "CalcForce"),
        "pen_trace_s": cumulative("CalcPenTip", "CalcContactForce", "CalcInContact"),
        "advance_to_self_s (plant step, contact, framework, C++ systems)": advance_self,
    })
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reports", help="folder for kuka_*.png and kuka_results.md")
    ap.add_argument("--quick", action="store_true", help="G only, 3 s of writing (smoke run)")
    # The shipped KUKA scenarios reproduce the paper's Figs. 13-14 with the paper's model.
    ap.add_argument("--precision", default="local-diagonal", help="precision model of the encodings (default: the paper's)")
    args = ap.parse_args(argv)
    result = {"machine": {"cpus": __import__("os").cpu_count(), "python": platform.python_version(),
                          "load_average_1min_at_start": __import__("os").getloadavg()[0]}}
    result["precision"] = args.precision
    result["lqr"] = bench_lqr()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        shapes = ["GShape"] if args.quick else ["GShape", "NShape", "WShape"]
        artifacts = {s: encode_once(s, tmp, args.precision) for s in shapes}
        short = {"writing_s": 3.0} if args.quick else {}
        runs = {}
        runs["G_unperturbed"] = run(scenario("kuka_write_G", artifacts, perturbations=[], **short))
        if not args.quick:
            runs["G_unperturbed_feedforward_force"] = run(
                scenario("kuka_write_G", artifacts, perturbations=[], pen_force_kp=0.0, pen_force_ki=0.0))
            runs["G_pushed"] = run(scenario("kuka_write_G", artifacts))
            runs["G_constant_pushed"] = run(scenario("kuka_write_G_constant_stiffness", artifacts))
            runs["G_constant_unperturbed"] = run(scenario("kuka_write_G_constant_stiffness", artifacts, perturbations=[]))
            runs["N_with_G_cost"] = run(scenario("kuka_write_N_with_G_cost", artifacts))
            runs["W_with_G_cost"] = run(scenario("kuka_write_W_with_G_cost", artifacts))
            runs["N_with_G_cost_global"] = run(scenario("kuka_write_N_with_G_cost", artifacts, weights_frame="global"))
            runs["W_with_G_cost_global"] = run(scenario("kuka_write_W_with_G_cost", artifacts, weights_frame="global"))
        runs["G_lqg_pushed"] = run(scenario("kuka_write_G_lqg", artifacts, **short))
        runs["G_lqg_unperturbed"] = run(scenario("kuka_write_G_lqg", artifacts, perturbations=[], **short))
        runs["G_lqg_unperturbed_1kHz"] = run(scenario("kuka_write_G_lqg", artifacts, perturbations=[],
                                                      controller_period=0.001, **short))
        result["runs"] = {k: v.metrics for k, v in runs.items()}
        result["profile_1s"] = profile_loop(scenario("kuka_write_G_lqg", artifacts, perturbations=[]))

    g = runs["G_unperturbed"].metrics
    targets = {
        "G_rmse_mm<=1.5": g["tracking_rmse_mm"],
        "G_contact_fraction>=0.95": g["contact_fraction"],
        "friction_coefficient": g["friction_coefficient"],
        "pen_force_N": g["pen_force_command_N"],
        "pen_force_mean_N (PI regulator)": g["pen_force_mean_N"],
        "realtime_factor>=1 (aim 3)": g["realtime_factor"],
        "realtime_factor_cpu (sim s / process CPU s)": g["realtime_factor_cpu"],
        "lqr_T1000_ms<=50": result["lqr"]["best_ms"],
    }
    if not args.quick:
        p = runs["G_pushed"].metrics["perturbations"]
        c = runs["G_constant_pushed"].metrics["perturbations"]
        targets["push_ratio_compliant_over_stiff>=2 (max deviation)"] = p[0]["max_deviation_mm"] / p[1]["max_deviation_mm"]
        targets["push_ratio_compliant_over_stiff (push deviation)"] = p[0]["push_deviation_mm"] / p[1]["push_deviation_mm"]
        targets["stiff_section_deviation_mm learned vs constant"] = [p[1]["max_deviation_mm"], c[1]["max_deviation_mm"]]
        targets["compliant_section_deviation_mm learned vs constant"] = [p[0]["max_deviation_mm"], c[0]["max_deviation_mm"]]
        targets["unperturbed_rmse_mm learned vs constant"] = [
            g["tracking_rmse_mm"], runs["G_constant_unperturbed"].metrics["tracking_rmse_mm"]]
        ff = runs["G_unperturbed_feedforward_force"].metrics
        targets["pen_force_mean_N (feedforward only)"] = ff["pen_force_mean_N"]
        for L in ("N", "W"):
            targets[f"{L}_rmse_over_G<=1.5"] = runs[f"{L}_with_G_cost"].metrics["tracking_rmse_mm"] / g["tracking_rmse_mm"]
            targets[f"{L}_local_vs_global: tracking / contour RMSE [mm]"] = [
                runs[f"{L}_with_G_cost{sfx}"].metrics[k] for sfx in ("", "_global") for k in ("tracking_rmse_mm", "contour_rmse_mm")]
    lqg = runs["G_lqg_unperturbed"].metrics
    targets["G_lqg_500Hz realtime_factor_cpu>=3"] = lqg["realtime_factor_cpu"]
    targets["G_lqg_1kHz realtime_factor_cpu>=3"] = runs["G_lqg_unperturbed_1kHz"].metrics["realtime_factor_cpu"]
    targets["G_lqg tracking RMSE 500 Hz / 1 kHz [mm]"] = [lqg["tracking_rmse_mm"],
                                                         runs["G_lqg_unperturbed_1kHz"].metrics["tracking_rmse_mm"]]
    result["targets"] = targets
    print(json.dumps(json_safe(result), indent=1))
    if args.reports and not args.quick:
        write_reports(Path(args.reports), runs, result)
    return 0


def write_reports(folder: Path, runs: dict, result: dict) -> None:
    import _kuka_figures as report

    folder.mkdir(parents=True, exist_ok=True)
    report.fig13(runs["G_pushed"], runs["G_constant_pushed"], folder / "kuka_fig13_G_pushed.png")
    report.fig14({"N, G's weights local": runs["N_with_G_cost"], "W, G's weights local": runs["W_with_G_cost"],
                  "N, G's Q_t global": runs["N_with_G_cost_global"], "W, G's Q_t global": runs["W_with_G_cost_global"]},
                 folder / "kuka_fig14_N_W_with_G_cost.png")
    report.stiffness_ellipses_figure(runs["G_pushed"].plan, folder / "kuka_stiffness_ellipses_G.png")
    report.learned_vs_constant_figure(runs["G_pushed"], runs["G_constant_pushed"], folder / "kuka_learned_vs_constant.png")
    t = result["targets"]
    m = result["runs"]
    rows = [
        ("G unperturbed: tracking RMSE [mm] (target <= 1.5)", f"{m['G_unperturbed']['tracking_rmse_mm']:.3f}"),
        ("G unperturbed: max error [mm]", f"{m['G_unperturbed']['tracking_max_error_mm']:.3f}"),
        ("G unperturbed: contact fraction (target >= 0.95)", f"{m['G_unperturbed']['contact_fraction']:.4f}"),
        ("friction coefficient pen/paper; pen force set point / mean with the PI regulator [N]",
         f"{m['G_unperturbed']['friction_coefficient']}; {m['G_unperturbed']['pen_force_command_N']} / {m['G_unperturbed']['pen_force_mean_N']:.3f}"),
        ("G unperturbed: pen force mean / std over the writing time [N], PI regulator vs feedforward only",
         f"{m['G_unperturbed']['pen_force_mean_N']:.3f} / {m['G_unperturbed']['pen_force_std_N']:.3f} vs "
         f"{m['G_unperturbed_feedforward_force']['pen_force_mean_N']:.3f} / {m['G_unperturbed_feedforward_force']['pen_force_std_N']:.3f}"),
        ("G unperturbed, feedforward only: tracking RMSE [mm]", f"{m['G_unperturbed_feedforward_force']['tracking_rmse_mm']:.3f}"),
    ]
    for name in ("G_pushed", "G_constant_pushed"):
        for i, w in enumerate(m[name]["perturbations"]):
            rows.append((f"{name} push {i + 1} {w['window']} s, {w['magnitude_N']} N {w['direction']}: "
                         f"max deviation / push deviation [mm], k_n [N/m]",
                         f"{w['max_deviation_mm']:.2f} / {w['push_deviation_mm']:.2f}, {w['stiffness_normal']:.0f}"))
    rows += [
        ("push ratio compliant / stiff, learned (target >= 2)",
         f"{t['push_ratio_compliant_over_stiff>=2 (max deviation)']:.2f} (push deviation: {t['push_ratio_compliant_over_stiff (push deviation)']:.2f})"),
        ("G unperturbed RMSE learned vs constant [mm]", " vs ".join(f"{v:.3f}" for v in t["unperturbed_rmse_mm learned vs constant"])),
        ("N with G's weights: RMSE [mm], ratio to G (target <= 1.5)",
         f"{m['N_with_G_cost']['tracking_rmse_mm']:.3f}, {t['N_rmse_over_G<=1.5']:.2f}"),
        ("W with G's weights: RMSE [mm], ratio to G (target <= 1.5)",
         f"{m['W_with_G_cost']['tracking_rmse_mm']:.3f}, {t['W_rmse_over_G<=1.5']:.2f}"),
    ]
    for L in ("N", "W"):
        for sfx, frame in (("", "local frame (the paper)"), ("_global", "global frame (control)")):
            r = m[f"{L}_with_G_cost{sfx}"]
            rows.append((f"Fig. 14: {L} with G's weights, {frame}: tracking RMSE / contour RMSE / max error [mm]",
                         f"{r['tracking_rmse_mm']:.3f} / {r['contour_rmse_mm']:.3f} / {r['tracking_max_error_mm']:.2f}"))
    for name in ("G_lqg_unperturbed", "G_lqg_unperturbed_1kHz", "G_lqg_pushed"):
        r = m[name]
        rows.append((f"{name}: tracking / contour RMSE [mm], realised cost [1/s], chatter [N], pen force min / mean [N], "
                     "RTF wall / CPU",
                     f"{r['tracking_rmse_mm']:.3f} / {r['contour_rmse_mm']:.3f}, {r['realised_cost_per_s']:.4f}, "
                     f"{r['force_chatter_N']:.3f}, {r['pen_force_min_N']:.2f} / {r['pen_force_mean_N']:.3f}, "
                     f"{r['realtime_factor']:.2f} / {r['realtime_factor_cpu']:.2f}"))
    rows += [
        ("real-time factor, G unperturbed (perfect state, 1 kHz), no Meshcat: wall / process CPU",
         f"{m['G_unperturbed']['realtime_factor']:.2f} / {m['G_unperturbed']['realtime_factor_cpu']:.2f}"),
        ("real-time factor of every run (wall / CPU)",
         ", ".join(f"{k} {v['realtime_factor']:.2f} / {v['realtime_factor_cpu']:.2f}" for k, v in m.items())),
        ("finite_horizon_lqr T=1000, n=4: best of 20 [ms] (target <= 50)", f"{result['lqr']['best_ms']:.1f}"),
    ]
    prof = result["profile_1s"]
    lines = [
        "# KUKA writing: measured targets",
        "",
        "Regenerate with `python benchmarks/bench_simulate.py --reports reports` "
        f"(2-core machine shared with other jobs; 1-min load average at start {result['machine']['load_average_1min_at_start']:.1f}). "
        f"Letters encoded with the {result['precision']} precision model (the paper's, as the shipped KUKA scenarios; "
        "`--precision local-full` for the encoder's default).",
        "",
        "| quantity | value |",
        "|---|---|",
    ] + [f"| {a} | {b} |" for a, b in rows] + [
        "",
        "Where the time of a 1 s run of kuka_write_G_lqg goes (cProfile, seconds; the profiler itself slows Python down):",
        "",
        "| part | s |",
        "|---|---|",
    ] + [f"| {k} | {v:.3f} |" for k, v in prof.items()] + [
        "",
        "Notes:",
        "",
        f"- Learned vs constant stiffness ({m['G_constant_pushed']['stiffness_mean_N_per_m']:.0f} N/m, the mean of "
        "trace(K_t)/2 of the learned gains): in the stiff section the learned gains deviate less "
        f"({t['stiff_section_deviation_mm learned vs constant'][0]:.2f} vs {t['stiff_section_deviation_mm learned vs constant'][1]:.2f} mm); "
        "the price is the compliant section "
        f"({t['compliant_section_deviation_mm learned vs constant'][0]:.2f} vs {t['compliant_section_deviation_mm learned vs constant'][1]:.2f} mm) "
        "and the unperturbed tracking "
        f"({t['unperturbed_rmse_mm learned vs constant'][0]:.3f} vs {t['unperturbed_rmse_mm learned vs constant'][1]:.3f} mm): "
        "the mean is pulled up by the very stiff end of the letter (the demos all end at the origin), so most of the "
        "letter runs below the constant stiffness and friction (0.3 x 2 N) drags it further.",
        "- Pen force: the controller presses with the set force plus a PI loop on the wrist force/torque sensor's "
        "normal force (the pen weld's reaction force, weight compensated, 0.05 N noise, a per-run bias, 100 Hz "
        "low-pass; gains kp 1, ki 20 1/s, the integral clamped at +-1 N and frozen while the pen is off the paper): mean "
        f"{m['G_unperturbed']['pen_force_mean_N']:.3f} N for {m['G_unperturbed']['pen_force_command_N']} N over G's "
        f"writing time, against {m['G_unperturbed_feedforward_force']['pen_force_mean_N']:.3f} N with the feedforward alone.",
        "- The real-time factor is sim seconds over wall seconds of the simulation loop (no Meshcat), on a 2-core "
        "machine shared with other jobs; the CPU column divides by this process's CPU time instead.",
        "- The gains are the LQR gains of the apparent-mass tool model (reports/kuka_push_study.md checks it). "
        "kuka_write_G and its variants act on the plant's exact state (estimator: perfect); kuka_write_G_lqg acts on a "
        "joint Kalman filter over noisy encoders (reports/kuka_lqg.md compares the estimators).",
        "",
    ]
    atomic_write_text(folder / "kuka_results.md", stamped("\n".join(lines)))


if __name__ == "__main__":
    raise SystemExit(main())
