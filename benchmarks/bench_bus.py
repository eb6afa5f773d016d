"""The KUKA's controller and station in two processes over LCM, at status periods of 1 ms (FRI) and
5 ms (Drake's ``IiwaDriver`` default): missed and late control ticks, jitter, response times and
the writing's tracking, against the same run in one process. Prints JSON.

    python benchmarks/bench_bus.py                      # G from 0.5 s to --end-s 3.0, periods 1 and 5 ms
    python benchmarks/bench_bus.py --periods 0.001 --end-s 5 --report reports/stations_bus.md

Each period: ``cewrite station kuka_write_G`` and ``cewrite simulate kuka_write_G --set
robot.interface=lcm`` (the same overrides, a loopback bus of their own), then the in-process
``cewrite simulate`` as the reference. The letter is encoded once (seed 0) for all of them. The
numbers depend on the machine's load (reported at the start and the end of each pair): real-time
work on 2 cores shares them with whatever else runs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _study import encode_once, table

from cewrite_drake.files import atomic_write_text

CEWRITE = [sys.executable, "-m", "cewrite_drake.cli"]
TIMING_KEYS = ("statuses", "missed_statuses", "late_ticks", "jitter_ms", "max_interval_ms", "response_ms_p50",
               "response_ms_p99", "response_ms_max")


def run_pair(cost: str, period: float, end_s: float, port: int, folder: Path) -> dict:
    """One station + controller pair and the in-process run at status period ``period`` [s]."""
    url = f"udpm://239.241.129.92:{port}?ttl=0"
    common = ["--set", f"letter={{artifact: {cost}}}", "--set", "recording.enabled=false", "--set", "perturbations=[]",
              "--set", f"robot.controller_period={period}", "--set", f"lcm_buses.default.lcm_url={url}",
              "--end-s", str(end_s), "--quiet"]
    load0 = os.getloadavg()[0]
    station = subprocess.Popen(CEWRITE + ["station", "kuka_write_G", "--out", str(folder / "station"), *common],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    controller = subprocess.run(CEWRITE + ["simulate", "kuka_write_G", "--out", str(folder / "controller"),
                                           "--set", "robot.interface=lcm", *common],
                                capture_output=True, text=True, timeout=600)
    _, station_err = station.communicate(timeout=600)
    load1 = os.getloadavg()[0]
    one = subprocess.run(CEWRITE + ["simulate", "kuka_write_G", "--out", str(folder / "one"), *common],
                         capture_output=True, text=True, timeout=600)
    out = {"status_period_ms": 1e3 * period, "load_1min": [round(load0, 2), round(load1, 2)]}
    if controller.returncode or station.returncode or one.returncode:
        out["error"] = (controller.stderr + station_err + one.stderr).strip().splitlines()[-1:]
        return out
    over = json.loads((folder / "station" / "metrics.json").read_text())
    ctl = json.loads((folder / "controller" / "metrics.json").read_text())
    ref = json.loads((folder / "one" / "metrics.json").read_text())
    out["controller"] = {k: ctl["bus"][k] for k in TIMING_KEYS}
    out["station"] = {k: over["bus"][k] for k in ("ticks_with_late_command", "ticks_with_expired_command",
                                                  "malformed_messages")}
    for key in ("tracking_rmse_mm", "contour_rmse_mm", "pen_force_mean_N"):
        out[key] = {"lcm": over[key], "in_process": ref[key], "ratio": over[key] / ref[key]}
    out["realtime_factor"] = {"station": over["realtime_factor"], "controller": ctl["realtime_factor"]}
    return out


def report(results: list[dict], end_s: float) -> str:
    rows = []
    for r in results:
        if "error" in r:
            rows.append([r["status_period_ms"], "error", *[""] * 8, r["load_1min"]])
            continue
        c = r["controller"]
        rows.append([r["status_period_ms"], c["statuses"], c["missed_statuses"], c["late_ticks"],
                     r["station"]["ticks_with_late_command"], c["jitter_ms"], c["response_ms_p99"],
                     r["tracking_rmse_mm"]["lcm"], r["tracking_rmse_mm"]["in_process"],
                     r["tracking_rmse_mm"]["ratio"], r["load_1min"]])
    header = ["status period [ms]", "statuses", "missed", "late answers", "station late steps", "jitter [ms]",
              "response p99 [ms]", "tracking LCM [mm]", "tracking one process [mm]", "ratio", "load (start, end)"]
    return (f"# KUKA over LCM: two processes against one\n\n"
            f"`cewrite station kuka_write_G` and `cewrite simulate kuka_write_G --set robot.interface=lcm`, "
            f"G from 0 to {end_s:g} s (no pushes), against the in-process run. Made by "
            f"`python benchmarks/bench_bus.py {' '.join(sys.argv[1:])}` on {time.strftime('%Y-%m-%d %H:%M')} "
            f"({os.cpu_count()} cores).\n\n" + table(rows, header) + "\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--periods", default="0.001,0.005", help="status periods [s], comma-separated")
    parser.add_argument("--end-s", type=float, default=3.0, help="simulated seconds of each run")
    parser.add_argument("--report", default=None, help="also write a Markdown table here")
    args = parser.parse_args(argv)
    try:
        periods = [float(p) for p in args.periods.split(",")]
    except ValueError:
        print(f"error: --periods expects numbers such as 0.001,0.005, got {args.periods!r}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        cost = encode_once("GShape", Path(tmp))
        results = []
        for i, period in enumerate(periods):
            folder = Path(tmp) / f"p{i}"
            folder.mkdir()
            results.append(run_pair(cost, period, args.end_s, 22500 + (os.getpid() % 1000) * 3 + i, folder))
    print(json.dumps({"results": results}, indent=1))
    if args.report:
        atomic_write_text(Path(args.report), report(results, args.end_s))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
