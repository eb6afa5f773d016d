"""Start-up of the command line: whole-process wall and CPU seconds of a few commands; prints JSON.

    python benchmarks/bench_startup.py [--runs 5] [--out reports]

Each command runs ``--runs`` times after one warm-up (the figures are medians, min and max);
``cewrite encode`` here is one iteration, so that its time is the start-up and the loading of
the demos, not the search. The targets (issue 22): ``--help`` and ``shapes`` <= 0.5 s wall.
With ``--out`` it writes ``cli_startup.json`` there, with the date, machine and load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _provenance import emit_json

CEWRITE = [sys.executable, "-m", "cewrite_drake.cli"]


def _time(argv: list[str], runs: int) -> dict:
    """Median, min and max wall and CPU (user + sys of the child) seconds of ``argv``."""
    walls, cpus = [], []
    for i in range(runs + 1):
        before = os.times()
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        after = os.times()
        if i:  # the first is the warm-up
            walls.append(wall)
            cpus.append(after.children_user - before.children_user + after.children_system - before.children_system)
    return {k: {"median": statistics.median(v), "min": min(v), "max": max(v)} for k, v in
            (("wall_s", walls), ("cpu_s", cpus))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--out", help="folder for cli_startup.json (default: print only)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        commands = {
            "cewrite --help": CEWRITE + ["--help"],
            "cewrite shapes": CEWRITE + ["shapes"],
            "cewrite encode --shape GShape --iterations 1": CEWRITE + [
                "encode", "--shape", "GShape", "--iterations", "1", "--quiet", "--out", str(Path(tmp) / "G.npz")],
        }
        result = {"runs": args.runs, "target_wall_s": {"cewrite --help": 0.5, "cewrite shapes": 0.5},
                  "commands": {name: _time(c, args.runs) for name, c in commands.items()}}
    emit_json(result, args.out, "cli_startup.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
