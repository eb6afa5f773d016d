"""Speed of a text (issue 23): "We" on the KUKA against the single letter, in the same process.

    python benchmarks/bench_write.py [--repeats 3] [--text We] [--height-m 0.05] [--glyphs DIR] [--scenario kuka_write_G_lqg]

Per repetition, alternately (so that a change of the machine's load hits both alike): the
single-letter scenario (its G encoded once, seed 0; no recording) and the text on the same
scenario (the shipped glyphs, or ``--glyphs``; its pushes, no recording). Each run's real-time
factor is the runner's (simulated seconds over the wall seconds of the simulation loop, planning
excluded) and its CPU factor (over the process's CPU seconds, less sensitive to the other
processes on the machine). Prints JSON: per run, the medians, the text/letter ratios (target
>= 1: the text at least as fast as the letter), the 1-min load at the start and the end.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

import numpy as np

from _study import encode_once, scratch
from cewrite_drake.artifacts import load_library, shipped_library
from cewrite_drake.learning.layout import layout_text
from cewrite_drake.learning.letters import LetterSource
from cewrite_drake.simulation.runner import run
from cewrite_drake.simulation.scenario import load_scenario
from cewrite_drake.simulation.text import run_text


def speed(metrics: dict) -> dict:
    return {k: metrics[k] for k in ("sim_seconds", "wall_seconds", "cpu_seconds", "realtime_factor", "realtime_factor_cpu")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--text", default="We")
    ap.add_argument("--height-m", type=float, default=0.05)
    ap.add_argument("--glyphs", default=None, help="a glyph library folder (default: the shipped glyphs)")
    ap.add_argument("--scenario", default="kuka_write_G_lqg")
    args = ap.parse_args()
    load_start = os.getloadavg()[0]
    base = load_scenario(args.scenario, ["recording.enabled=false"])
    letter = dataclasses.replace(base, letter=LetterSource(artifact=encode_once(base.letter.shape, scratch())))
    library = shipped_library() if args.glyphs is None else load_library(args.glyphs)
    layout = layout_text(args.text, library, height_m=args.height_m, width_m=0.3)
    runs = {"letter": [], "text": []}
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        runs["letter"].append(speed(run(letter).metrics))
        runs["text"].append(speed(run_text(base, layout, text=args.text).metrics))
    med = {name: {k: float(np.median([r[k] for r in rs])) for k in ("realtime_factor", "realtime_factor_cpu")}
           for name, rs in runs.items()}
    out = {
        "scenario": args.scenario, "text": args.text, "height_m": args.height_m, "repeats": args.repeats,
        "runs": runs, "median": med,
        "ratio_text_over_letter": {k: med["text"][k] / med["letter"][k] for k in ("realtime_factor", "realtime_factor_cpu")},
        "target": "ratio >= 1",
        "machine": {"cores": os.cpu_count(), "load_1min_start": load_start, "load_1min_end": os.getloadavg()[0]},
        "wall_seconds": time.perf_counter() - t0,
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
