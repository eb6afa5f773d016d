"""Regenerate every file of ``reports/``: the commands that make them, in order, one after another.

    python benchmarks/regenerate_reports.py            # all of them (estimated 1-1.5 h on 2 cores)
    python benchmarks/regenerate_reports.py --list     # the plan: each step's commands, outputs, time
    python benchmarks/regenerate_reports.py --only encoding,kuka

Each step's time is an estimate from the step's own last run (the wall time its report records,
or the per-task time times the tasks, as ``source`` says), on the project's 2-core machine; the
whole has not been timed end to end. Scratch files (cost models, sweep folders) go to ``--runs``
(default ``runs/regenerate``). The first failing command stops it (exit 1); every report is
written atomically, so a stopped run leaves each report either old or new.

Every ``reports/*.md`` is named by a step (``tests/test_repo.py`` checks): in its ``outputs``
when the step's commands write it, or in its ``by_hand`` when it is written by hand from what the
step's commands print (``allegro_results.md`` and ``allegro_physical.md`` from the JSON of the
``allegro`` step, ``allegro_real.md`` from the ``allegro_real`` step's runs). A report with a
hand-written dated section after its generated table keeps that section in
``benchmarks/report_notes/`` and its step appends it (``["append", NOTES, REPORT]``), so that the
step rewrites the report as it is (``kuka_real.md``).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
CEWRITE = [PY, "-m", "cewrite_drake.cli"]


@dataclass(frozen=True)
class Step:
    """One report (or a few) and the commands that make it.

    Attributes:
        name: for ``--only``.
        commands: argv lists, run in ``ROOT``; ``{runs}`` and ``{reports}`` are replaced. A
            command whose last word is ``> FILE`` has its stdout written to FILE.
        outputs: what it writes into ``reports/``.
        seconds: the estimated wall time on 2 cores, and where the estimate comes from.
        by_hand: reports written by hand from what the commands print (not rewritten by the step).
    """

    name: str
    commands: tuple
    outputs: tuple
    seconds: tuple[float, str]
    by_hand: tuple = ()


def _steps() -> list[Step]:
    py, cw = [PY], CEWRITE
    return [
        Step("encoding", (cw + ["report", "--out", "{reports}", "--quiet"],),
             ("fig6_particle.png", "fig7_G_iterations.png", "fig8_G_ellipses.png", "nll_curve.png"),
             (15, "two default encodings of about 1 s each (encode_results.md) and four figures")),
        Step("startup", (py + ["benchmarks/bench_startup.py", "--out", "{reports}"],), ("cli_startup.json",),
             (20, "three commands of 0.1-2 s, 6 runs each")),
        Step("encode", (py + ["benchmarks/bench_encode.py", "--out", "{reports}"],),
             ("encode_results.md", "encode_results.json"), (780, "777 s at a load of 3-4, beside a test run")),
        Step("lasa_loo", (cw + ["sweep", "lasa_loo", "--out", "{runs}/lasa_loo", "--workers", "2", "--quiet"],
                          py + ["benchmarks/sweep_reports.py", "lasa_loo", "{runs}/lasa_loo", "--out", "{reports}"],
                          ["copy", "{runs}/lasa_loo/results.csv", "{reports}/lasa_loo_results.csv"]),
             ("lasa_loo.md", "lasa_loo.json", "lasa_loo.png", "lasa_loo_results.csv"),
             (450, "210 encodings of about 3.3 s (loo_results.md's per-fold time) on 2 workers, and the peers")),
        Step("loo", (py + ["benchmarks/bench_loo.py", "--peers", "{reports}/lasa_loo_results.csv", "--out", "{reports}"],),
             ("loo_results.md", "loo_results.json", "loo_likelihood.png"),
             (700, "210 folds x (3.2 + 3.3) s per fold's two encodings (loo_results.md) on 2 workers")),
        Step("kuka", (py + ["benchmarks/bench_simulate.py", "--reports", "{reports}"],),
             ("kuka_results.md", "kuka_fig13_G_pushed.png", "kuka_fig14_N_W_with_G_cost.png",
              "kuka_stiffness_ellipses_G.png", "kuka_learned_vs_constant.png"),
             (150, "12 KUKA runs of 2-12 s simulated at the 1.1-2.5 x real time kuka_results.md records")),
        Step("kuka_lqg", (py + ["benchmarks/bench_lqg.py", "--seeds", "10", "4", "--pushes", "4", "--bandwidths", "12", "25",
                                "50", "--sweep-seeds", "2", "--period", "0.001", "--report", "{reports}/kuka_lqg_1kHz.md"],
                          py + ["benchmarks/bench_lqg.py", "--seeds", "10", "4", "--pushes", "4", "--bandwidths", "12", "25",
                                "50", "--sweep-seeds", "2", "--period", "0.002", "--plant-steps", "0.001", "0.002",
                                "--step-seeds", "6", "--report", "{reports}/kuka_lqg.md"]),
             ("kuka_lqg_1kHz.md", "kuka_lqg.md"), (690, "331 s + 358 s, the walls the two reports record")),
        Step("kuka_push_study", (py + ["benchmarks/bench_push_study.py", "--scenario", "kuka_write_G_lqg", "--delays", "0",
                                       "--baseline-delays", "0", "--pushes", "12", "--seeds", "2", "--magnitude", "6",
                                       "--tube-pushes", "8", "--workers", "1", "--report", "{reports}/kuka_push_study.md"],),
             ("kuka_push_study.md",), (None, "the wall the report records")),
        Step("kuka_real", (py + ["benchmarks/bench_kuka_real.py", "--seeds", "20", "--workers", "1", "--variants",
                                 "kalman + wrist F/T, on the paper from the start (shipped before 2026-12-22)",
                                 "perfect state, wrist F/T on the paper (the control before 2026-12-22)",
                                 "kalman + joint torque, untared", "--report", "{reports}/kuka_real.md"],
                           ["append", "benchmarks/report_notes/kuka_real.md", "{reports}/kuka_real.md"]),
             ("kuka_real.md",), (2300, "2300 s, the wall the report records")),
        Step("kuka_real_delays",
             (py + ["benchmarks/bench_kuka_real.py", "--seeds", "4", "--workers", "1", "--delays", "0.003", "0.004",
                    "0.005", "0.006", "0.008", "--report", "{reports}/kuka_real_delays.md"],
              py + ["benchmarks/bench_kuka_real.py", "--seeds", "4", "--workers", "1", "--delays", "0.010", "0.012",
                    "--report", "{reports}/kuka_real_delays_10_12.md"],
              # the controller before the pen-down normal damping (its key at 0, the default of other scenarios)
              py + ["benchmarks/bench_kuka_real.py", "--seeds", "4", "--workers", "1", "--delays", "0.003", "0.004",
                    "0.005", "0.006", "0.008", "--set", "robot.pen_down_damping_per_s=0",
                    "--report", "{reports}/kuka_real_delays_before.md"]),
             ("kuka_real_delays.md", "kuka_real_delays_10_12.md", "kuka_real_delays_before.md"),
             (None, "the walls the reports record (20 and 8 runs at load 5-10)")),
        Step("kuka_real_damping",
             (py + ["benchmarks/bench_kuka_real.py", "--seeds", "10", "--workers", "1", "--variants",
                    "kalman + joint torque, tared in the air (shipped)", "--report", "{reports}/kuka_real_z_damping.md"],
              py + ["benchmarks/bench_kuka_real.py", "--seeds", "10", "--seed-start", "10", "--workers", "1", "--variants",
                    "kalman + joint torque, tared in the air (shipped)",
                    "--report", "{reports}/kuka_real_z_damping_10_19.md"],
              py + ["benchmarks/bench_kuka_mc_bound.py", "--report", "{reports}/kuka_real_monte_carlo_bound.md"],
              py + ["benchmarks/bench_kuka_speed.py", "--repeats", "2", "--out", "{reports}"]),
             ("kuka_real_z_damping.md", "kuka_real_z_damping_10_19.md", "kuka_real_monte_carlo_bound.md", "kuka_speed.json"),
             (360, "153 s for seeds 10-19 at load 2 (957 s for seeds 0-9 at load 10), and the bound and speed benches")),
        Step("kuka_profile", (py + ["benchmarks/profile_kuka_run.py", "--out", "{reports}"],), ("kuka_profile.json",),
             (60, "one run of kuka_write_G_real under py-spy (the bench extra), 2026-12-22 at load 6-8"),
             by_hand=("kuka_speed.md",)),
        Step("kuka_real_joint_torque",
             (py + ["benchmarks/bench_kuka_real.py", "--seeds", "10", "--workers", "1", "--variants",
                    "kalman + wrist F/T, on the paper from the start (shipped before 2026-12-22)",
                    "kalman + joint torque, tared in the air (shipped)", "--report", "{reports}/kuka_real_joint_torque.md"],
              py + ["benchmarks/bench_kuka_real.py", "--seeds", "10", "--seed-start", "10", "--workers", "1", "--variants",
                    "kalman + joint torque, tared in the air (shipped)",
                    "kalman + wrist F/T, on the paper from the start (shipped before 2026-12-22)",
                    "--report", "{reports}/kuka_real_joint_torque_10_19.md"],
              py + ["benchmarks/bench_kuka_real.py", "--seeds", "10", "--workers", "1", "--variants",
                    "kalman + wrist F/T, with the approach", "kalman + joint torque, untared",
                    "--report", "{reports}/kuka_real_wrist_approach.md"]),
             ("kuka_real_joint_torque.md", "kuka_real_joint_torque_10_19.md", "kuka_real_wrist_approach.md"),
             (900, "274 s, 263 s and 365 s, the walls the reports record (20 runs each)")),
        Step("kuka_push_study_real", (py + ["benchmarks/bench_push_study.py", "--delays", "0", "0.001", "0.002", "0.003",
                                            "--baseline-delays",
                                            "0.002", "--pushes", "12", "--seeds", "2", "--tube-pushes", "0", "--workers", "1",
                                            "--report", "{reports}/kuka_push_study_real.md"],),
             ("kuka_push_study_real.md",), (3750, "3751 s, the wall the report records (load 5-11)")),
        Step("kuka_push_identification", (py + ["benchmarks/bench_push_identification.py", "--seed", "0", "--pushes", "12",
                                                "--report", "{reports}/kuka_push_identification.md"],),
             ("kuka_push_identification.md",), (1170, "1169 s, the wall the report records (load 11)")),
        Step("kuka_friction_model",
             (py + ["benchmarks/bench_kuka_real.py", "--seeds", "6", "--workers", "1", "--variants",
                    "kalman + joint torque, tared in the air (shipped)", "--report", "{reports}/kuka_real_friction.md"],
              py + ["benchmarks/bench_kuka_real.py", "--seeds", "14", "--seed-start", "6", "--workers", "1", "--variants",
                    "kalman + joint torque, tared in the air (shipped)",
                    "kalman + joint torque, the controller before its friction model and predictor (main b09908c)",
                    "--report", "{reports}/kuka_real_friction_6_19.md"],
              py + ["benchmarks/bench_kuka_real.py", "--seeds", "4", "--workers", "1", "--delays", "0.005", "0.008",
                    "--report", "{reports}/kuka_real_delays_friction.md"],
              py + ["benchmarks/bench_push_study.py", "--delays", "0.002", "--baseline-delays", "0.002", "--pushes", "6",
                    "--seeds", "2", "--tube-pushes", "0", "--workers", "1", "--report", "{reports}/kuka_push_study_real_2ms.md"],
              py + ["benchmarks/bench_push_study.py", "--delays", "0", "0.001", "0.003", "--baseline-delays", "--pushes", "6",
                    "--seeds", "2", "--tube-pushes", "0", "--workers", "1", "--report", "{reports}/kuka_push_study_real_0_1_3ms.md"],
              py + ["benchmarks/bench_push_identification.py", "--seed", "0", "--pushes", "12", "--variants",
                    "shipped plant", "--report", "{reports}/kuka_push_identification_friction.md"]),
             ("kuka_real_friction.md", "kuka_real_friction_6_19.md", "kuka_real_delays_friction.md",
              "kuka_push_study_real_2ms.md", "kuka_push_study_real_0_1_3ms.md", "kuka_push_identification_friction.md"),
             (4500, "the walls the reports record: 384-1196 s each at a load of 6-9")),
        Step("write_speed", (py + ["benchmarks/bench_write.py", "--scenario", "kuka_write_G_real", "--repeats", "3",
                                   "> {reports}/write_speed_kuka_write_G_real.json"],),
             ("write_speed_kuka_write_G_real.json",), (None, "three texts and three letters on kuka_write_G_real")),
        Step("stations_bus", (py + ["benchmarks/bench_bus.py", "--end-s", "5", "--report", "{reports}/stations_bus.md"],),
             ("stations_bus.md",), (60, "two processes against one, 5 s simulated at two status periods")),
        Step("kuka_real_sweep", (cw + ["sweep", "kuka_real_monte_carlo", "--out", "{runs}/real_mc", "--workers", "2",
                                       "--quiet"],
                                 py + ["benchmarks/sweep_reports.py", "kuka_real_monte_carlo", "{runs}/real_mc",
                                       "--out", "{reports}"]),
             ("sweep_kuka_real_monte_carlo.md",), (1900, "200 tasks, 1881 s wall on 2 workers at a load of 2-5")),
        Step("kuka_sweeps", (cw + ["sweep", "kuka_push_monte_carlo", "--out", "{runs}/mc", "--workers", "2", "--limit", "12",
                                   "--quiet"],
                             py + ["benchmarks/sweep_reports.py", "kuka_push_monte_carlo", "{runs}/mc", "--out", "{reports}"],
                             ["copy", "{runs}/mc/results.csv", "{reports}/sweep_kuka_push_monte_carlo_results.csv"],
                             cw + ["sweep", "kuka_R_tool_grid", "--out", "{runs}/grid", "--workers", "2", "--quiet"],
                             py + ["benchmarks/sweep_reports.py", "kuka_R_tool_grid", "{runs}/grid", "--out", "{reports}"],
                             ["copy", "{runs}/grid/results.csv", "{reports}/sweep_kuka_R_tool_grid_results.csv"]),
             ("sweep_kuka_push_monte_carlo.md", "sweep_kuka_push_monte_carlo.png", "sweep_kuka_push_monte_carlo_results.csv",
              "sweep_kuka_R_tool_grid.md", "sweep_kuka_R_tool_grid.png", "sweep_kuka_R_tool_grid_results.csv"),
             (150, "18 KUKA runs of about 12 s simulated at about 2 x real time, on 2 workers")),
        Step("probes", (py + ["benchmarks/probe_report.py", "--out", "{reports}"],), ("probes.md",),
             (150, "the probe tests of issue 21, two of them with a process or a cluster")),
        Step("sweep_bench", (py + ["benchmarks/bench_sweep.py", "--out", "{reports}"],), ("sweep_bench.json",),
             (40, "three sweeps of 5-9 s (sweep_bench.json) and their clusters' start")),
        Step("glyphs_bench", (py + ["benchmarks/bench_glyphs.py", "--out", "{reports}"],), ("glyphs_bench.json",),
             (250, "four cewrite glyphs runs of 52-77 s at a load of 8-9 (glyphs_bench.json)")),
        Step("allegro", (cw + ["encode", "--shape", "heee", "--precision", "local-diagonal", "--quiet", "--out", "{runs}/e.npz"],
                         cw + ["decode", "--cost", "{runs}/e.npz", "--quiet", "--out", "{runs}/e_allegro.npz"],
                         py + ["benchmarks/bench_decode.py", "--cost", "{runs}/e.npz", "> {reports}/allegro_decode.json"],
                         cw + ["simulate", "allegro_write_e", "--out", "{runs}/allegro_e", "--quiet", "--force",
                               "--set", "letter.artifact={runs}/e.npz", "--set", 'letter.shape=""', "--set", "robot.pen=virtual",
                               "--set", "perturbations=[]", "--set", "plant_config.contact_model=point"],
                         py + ["-m", "cewrite_drake.plots.allegro", "{runs}/allegro_e", "--out", "{reports}"],
                         py + ["benchmarks/bench_allegro_physical.py", "--cost", "{runs}/e.npz", "--trajectory",
                               "{runs}/e_allegro.npz", "--seeds", "10", "> {reports}/allegro_physical.json"]),
             ("allegro_fig11_cost.png", "allegro_fig12_pen_path.png", "allegro_fig12_snapshots.png",
              "allegro_decode.json", "allegro_physical.json"),
             (None, "not measured as a whole; the physical pen runs at about 0.5 x real time (allegro_physical.md)"),
             by_hand=("allegro_results.md", "allegro_physical.md")),
        Step("allegro_real", (cw + ["sweep", "allegro_real_monte_carlo", "--out", "{runs}/allegro_real_mc", "--workers", "1",
                                    "--quiet"],
                              py + ["benchmarks/sweep_reports.py", "allegro_real_monte_carlo", "{runs}/allegro_real_mc",
                                    "--out", "{reports}"],
                              cw + ["sweep", "allegro_ideal_monte_carlo", "--out", "{runs}/allegro_ideal_mc", "--workers", "1",
                                    "--quiet"],
                              py + ["benchmarks/sweep_reports.py", "allegro_ideal_monte_carlo", "{runs}/allegro_ideal_mc",
                                    "--out", "{reports}"],
                              py + ["benchmarks/bench_allegro_tick.py", "--cost", "{runs}/e.npz", "--trajectory",
                                    "{runs}/e_allegro.npz", "--seed", "2", "> {reports}/allegro_tick.json"],
                              py + ["benchmarks/allegro_grasp_capacity.py", "> {reports}/allegro_grasp_capacity.json"],
                              py + ["benchmarks/allegro_fourth_contact.py", "--trajectory", "{runs}/e_allegro.npz",
                                    "> {reports}/allegro_fourth_contact.json"],
                              py + ["benchmarks/allegro_ideal_support.py", "--cost", "{runs}/e.npz", "--trajectory",
                                    "{runs}/e_allegro.npz", "--seeds", "44", "8284", "11", "22", "66", "33", "672739", "55",
                                    "--force", "0", "0.15", "0.4", "--phi-deg", "-136", "0",
                                    "> {reports}/allegro_ideal_support.json"],
                              *(py + ["benchmarks/allegro_ideal_support.py", "--cost", "{runs}/e.npz", "--trajectory",
                                      "{runs}/e_allegro.npz", "--seeds", "44", "8284", "11", "22", "66", "33", "672739", "55",
                                      "--force", "1", "--phi-deg", "0", "--stiffness", k,
                                      f"> {{reports}}/allegro_support_follow_k{k}.json"] for k in ("1000", "3000")),
                              py + ["benchmarks/allegro_ideal_support.py", "--cost", "{runs}/e.npz", "--trajectory",
                                    "{runs}/e_allegro.npz", "--seeds", "44", "8284", "11", "22", "66", "33", "672739", "55",
                                    "--force", "0.15", "0.4", "--phi-deg", "-136", "0", "--told",
                                    "> {reports}/allegro_support_told.json"]),
             ("sweep_allegro_real_monte_carlo.md", "sweep_allegro_ideal_monte_carlo.md", "allegro_tick.json", "allegro_grasp_capacity.json", "allegro_fourth_contact.json", "allegro_ideal_support.json",
              "allegro_support_follow_k1000.json", "allegro_support_follow_k3000.json", "allegro_support_told.json"), (4700, "829 s and 1680 s wall for the two 30-task sweeps with paired controls on 1 worker, 1e5 ticks, and ~15 min of ideal-support runs (88 runs, load 3-6)"),
             by_hand=("allegro_real.md", "allegro_speed.md")),
    ]


def _shown(path: Path) -> str:
    """``path`` relative to the repository when inside it (what the reports then quote)."""
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        return str(path)


def _expand(word: str, runs: Path, reports: Path) -> str:
    return word.replace("{runs}", _shown(runs)).replace("{reports}", _shown(reports))


def _run(command, runs: Path, reports: Path) -> int:
    argv = [_expand(w, runs, reports) for w in command]
    if argv[0] == "copy":
        shutil.copyfile(argv[1], argv[2])
        return 0
    if argv[0] == "append":  # a report's hand-written section after its generated part
        report = Path(argv[2])
        text = report.read_text().rstrip("\n") + "\n\n" + Path(ROOT / argv[1]).read_text()
        tmp = report.with_name(f".{report.name}.tmp")
        tmp.write_text(text)
        tmp.replace(report)
        return 0
    out = None
    if argv[-1].startswith("> "):
        out, argv = Path(argv[-1][2:]), argv[:-1]
    print("$ " + " ".join(argv), flush=True)
    if out is None:
        return subprocess.run(argv, cwd=ROOT).returncode
    result = subprocess.run(argv, cwd=ROOT, stdout=subprocess.PIPE)
    if result.returncode == 0:
        tmp = out.with_name(f".{out.name}.tmp")
        tmp.write_bytes(result.stdout)
        tmp.replace(out)
    return result.returncode


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list", action="store_true", help="print the steps and their estimated times; run nothing")
    parser.add_argument("--only", help="comma-separated step names (default: all)")
    parser.add_argument("--runs", default="runs/regenerate", help="folder for scratch files (default %(default)s)")
    parser.add_argument("--reports", default="reports", help="the reports folder (default %(default)s)")
    args = parser.parse_args(argv)
    steps = _steps()
    if args.only:
        wanted = args.only.split(",")
        unknown = [w for w in wanted if w not in {s.name for s in steps}]
        if unknown:
            parser.error(f"unknown step {unknown[0]!r}; steps: {', '.join(s.name for s in steps)}")
        steps = [s for s in steps if s.name in wanted]
    runs, reports = (ROOT / args.runs).resolve(), (ROOT / args.reports).resolve()
    if args.list:
        known = sum(s.seconds[0] for s in steps if s.seconds[0] is not None)
        for s in steps:
            est = "?" if s.seconds[0] is None else f"~{s.seconds[0] / 60:.0f} min"
            by_hand = f"; by hand from its output: {', '.join(s.by_hand)}" if s.by_hand else ""
            print(f"{s.name:<16} {est:>8}  {', '.join(s.outputs)}{by_hand}\n{'':<26}({s.seconds[1]})")
        print(f"estimated: {known / 60:.0f} min for the steps with an estimate, plus the ones marked ?")
        return 0
    runs.mkdir(parents=True, exist_ok=True)
    for s in steps:
        t0 = time.perf_counter()
        for command in s.commands:
            if _run(command, runs, reports) != 0:
                print(f"error: step {s.name} failed", file=sys.stderr)
                return 1
        print(f"{s.name}: {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
