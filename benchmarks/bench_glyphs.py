"""Glyph library encoding: ``cewrite glyphs`` on a 10-glyph folder, 2 workers against 1.

The folder: ten single-stroke LASA glyphs (:data:`_lasa_glyphs.BENCH_TEN`, 7 demos x 1000
samples each). Each configuration runs the whole command (a new process: start-up, reading,
the embedded Dask cluster for 2 workers, encoding, writing), alternating 1 and 2 workers
``--repeats`` times; the ratio is the median wall time on 1 worker over that on 2 (target
>= 1.6). The two outputs must be byte-identical. Each run's CPU seconds (the command's and its
workers') and the cores it got (CPU over wall) say what the machine gave it. Prints one JSON document (with the command,
machine and load) and with ``--out`` writes ``glyphs_bench.json`` there.

Usage: ``python benchmarks/bench_glyphs.py [--repeats 2] [--iterations 200] [--out reports]``
"""

from __future__ import annotations

import argparse
import hashlib
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _lasa_glyphs import BENCH_TEN, write_glyph_folder
from _provenance import emit_json

TARGET_RATIO = 1.6


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.iterdir()):
        h.update(p.name.encode() + p.read_bytes())
    return h.hexdigest()[:16]


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run(src: Path, out: Path, workers: int, iterations: int) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of one ``cewrite glyphs`` (cpu: of it and its worker processes)."""
    argv = [sys.executable, "-m", "cewrite_drake.cli", "glyphs", "--from", str(src), "--out", str(out),
            "--workers", str(workers), "--iterations", str(iterations), "--quiet", "--force"]
    t0, c0 = time.perf_counter(), _children_cpu_s()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0, _children_cpu_s() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--iterations", type=int, default=200, help="CEM iterations per stroke (default: cewrite's)")
    parser.add_argument("--out", help="folder for glyphs_bench.json")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        src = write_glyph_folder(Path(tmp) / "src", BENCH_TEN)
        walls, cpus = {1: [], 2: []}, {1: [], 2: []}
        loads = []
        for _ in range(args.repeats):
            for workers in (1, 2):
                loads.append(os.getloadavg()[0])
                wall, cpu = run(src, Path(tmp) / f"out{workers}", workers, args.iterations)
                walls[workers].append(wall)
                cpus[workers].append(cpu)
        same = _digest(Path(tmp) / "out1") == _digest(Path(tmp) / "out2")
    median = {w: statistics.median(v) for w, v in walls.items()}
    ratio = median[1] / median[2]
    emit_json({
        "glyphs": BENCH_TEN, "strokes": len(BENCH_TEN), "iterations": args.iterations, "repeats": args.repeats,
        "wall_s": {str(w): [round(x, 2) for x in v] for w, v in walls.items()},
        "cpu_s": {str(w): [round(x, 2) for x in v] for w, v in cpus.items()},
        # The cores the machine gave each run (CPU over wall): 2 workers can only beat 1 where this
        # exceeds 1 (with the kernel's autogroups, a busy machine gives a session its share, however
        # many processes it runs).
        "cores_used": {str(w): [round(c / x, 2) for c, x in zip(cpus[w], v)] for w, v in walls.items()},
        "median_wall_s": {str(w): round(v, 2) for w, v in median.items()},
        "speedup_2_over_1": round(ratio, 3), "target": TARGET_RATIO, "met": ratio >= TARGET_RATIO,
        "outputs_identical": same, "load_1min_before_each_run": [round(x, 2) for x in loads],
        "cores": os.cpu_count(),
    }, args.out, "glyphs_bench.json")


if __name__ == "__main__":
    main()
