"""Sweep engine benchmark: 2 workers vs 1 on real encode tasks, and Dask's malloc trim setting.

Runs the same small encode sweep (GShape, seeds 0..N-1, short CEM) three times on the embedded
cluster: 1 worker, 2 workers, and 2 workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (Dask's default,
which the engine unsets). Prints JSON: per run the whole sweep's wall seconds, the busy span (first
task start to last task end, without cluster start-up), the median task wall and CPU seconds, and
the speed-ups. Timings on a shared machine: the 1-minute load average is reported with them.

Usage: ``python benchmarks/bench_sweep.py [--tasks 12] [--iterations 100] [--out reports]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _provenance import emit_json

from cewrite_drake.sweeps.engine import run_sweep
from cewrite_drake.sweeps.spec import load_spec


def one(spec_path, out, workers):
    t0 = time.perf_counter()
    summary = run_sweep(load_spec(spec_path), out, workers=workers, progress=False)
    wall = time.perf_counter() - t0
    records = [json.loads(p.read_text()) for p in Path(out).glob("runs/*/metrics.json")]
    start = min(r["started"] for r in records)
    end = max(r["started"] + r["wall_s"] for r in records)
    return {"workers": workers, "ok": summary.ok, "sweep_wall_s": wall, "busy_span_s": end - start,
            "task_wall_s_median": float(np.median([r["wall_s"] for r in records])),
            "task_cpu_s_median": float(np.median([r["cpu_s"] for r in records]))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=12)
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--out", default=None, help="folder for sweep_bench.json (default: print only)")
    args = parser.parse_args(argv)
    results = {"load_average_1min_start": os.getloadavg()[0], "tasks": args.tasks, "iterations": args.iterations}
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "bench.yaml"
        spec.write_text(f"job: encode\ngrid:\n  shape: [GShape]\n  seed: {list(range(args.tasks))}\n"
                        f"  iterations: [{args.iterations}]\n")
        results["one_worker"] = one(spec, Path(tmp) / "w1", 1)
        results["two_workers"] = one(spec, Path(tmp) / "w2", 2)
        os.environ["MALLOC_TRIM_THRESHOLD_"] = "65536"  # inherited by the workers: Dask's default
        results["two_workers_malloc_trim_65536"] = one(spec, Path(tmp) / "w2t", 2)
        del os.environ["MALLOC_TRIM_THRESHOLD_"]
    one_w, two_w, trim = results["one_worker"], results["two_workers"], results["two_workers_malloc_trim_65536"]
    results["speedup_busy_span"] = one_w["busy_span_s"] / two_w["busy_span_s"]
    results["speedup_whole_sweep"] = one_w["sweep_wall_s"] / two_w["sweep_wall_s"]
    results["malloc_trim_task_cpu_ratio"] = trim["task_cpu_s_median"] / two_w["task_cpu_s_median"]
    results["load_average_1min_end"] = os.getloadavg()[0]
    emit_json(results, args.out, "sweep_bench.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
