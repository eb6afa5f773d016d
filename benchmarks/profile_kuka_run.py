"""Where a KUKA run's CPU goes, sampled: py-spy's native profile (Python and C++ frames in one
stack, about 400 samples per CPU second) of one ``kuka_write_G_real`` run, each sample of the
simulation loop put in one bucket (issue 19, item 7):

* ``python: <Class>.<method>``: inside one of our LeafSystems' callbacks (the innermost, so a
  callback that evaluates another's output is not charged for it), with everything under it:
  the pybind11 calls, numpy, and the Drake C++ it asks for (a plant context's kinematics);
* ``plant step``: MultibodyPlant's discrete step with no Python under it (the SAP contact
  solve, the dynamics); the Python the step asks for (the actuation, the pushes) is charged to
  those callbacks;
* ``framework: ...``: Drake's Simulator and Diagram machinery: the witness functions it asks
  every system for after each unrestricted update (for a LeafSystem written in Python a
  pybind11 override lookup), the time propagated to every context, the cache invalidation,
  the next update time, the loggers, Drake's C++ systems (the Kalman filter's
  ``TrajectoryLinearSystem``, ...);
* ``monitors``: the runner's divergence checks (Python, between the simulator's advances).

Unlike ``bench_kuka_speed.py``'s timer (which adds ~5 us to every callback it times) the
sampler costs the process nothing measurable, and it sees what a timer cannot: the pybind11
dispatch around a callback and the framework's per-system work. It needs py-spy
(the ``bench`` extra: ``pip install -e ".[bench]"``; not a dependency of the package).

    python benchmarks/profile_kuka_run.py --out reports
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

from _provenance import emit_json
from _study import load_now

#: What the profiled process runs: the scenario (planned first, outside the loop), unrecorded.
RUN_SCRIPT = """
import json, sys
from cewrite_drake.simulation.runner import plan_scenario, run
from cewrite_drake.simulation.scenario import load_scenario
scenario = load_scenario(sys.argv[1], json.loads(sys.argv[2]))
m = run(scenario, plan=plan_scenario(scenario)).metrics
print(json.dumps({k: m[k] for k in ("cpu_seconds", "sim_seconds", "realtime_factor_cpu")}))
"""

#: A frame of one of our LeafSystems' methods, as py-spy names it (``Class.method (path:line)``).
CALLBACK = re.compile(r"([A-Z]\w*)\.(\w+) \((?:[\w/.\-]*/)?cewrite_drake/[\w/]+\.py:\d+\)")

#: Framework buckets: the first of these found in a sample's stack (outside our callbacks) names it.
FRAMEWORK = (
    ("RedetermineActiveWitnessFunctions", "framework: witness functions asked of every system"),
    ("PropagateTimeChange", "framework: time propagated to every context"),
    ("NoteAll", "framework: cache invalidation after an update"),
    ("NotifySubscribers", "framework: cache invalidation after an update"),
    ("CalcNextUpdateTime", "framework: next update time"),
    ("VectorLogSink", "framework: loggers"),
    ("TrajectoryLinearSystem", "framework: Drake's C++ systems (Kalman filter, holds, sources, ...)"),
    ("PiecewisePolynomial", "framework: Drake's C++ systems (Kalman filter, holds, sources, ...)"),
    ("LinearSystem", "framework: Drake's C++ systems (Kalman filter, holds, sources, ...)"),
    ("InverseDynamics", "framework: Drake's C++ systems (Kalman filter, holds, sources, ...)"),
    ("RandomSource", "framework: Drake's C++ systems (Kalman filter, holds, sources, ...)"),
    ("Adder", "framework: Drake's C++ systems (Kalman filter, holds, sources, ...)"),
)


def bucket(frames: list[str]) -> str | None:
    """The bucket of one sample (its frames, outermost first), or None outside the loop."""
    if not any("advance_checked" in f for f in frames):
        return None
    inside = [i for i, f in enumerate(frames) if "Simulator<double>::AdvanceTo" in f]
    if not inside:
        return "monitors (the runner's checks, Python)"
    below = frames[inside[-1] + 1:]
    ours = [m for m in (CALLBACK.match(f) for f in below) if m]
    if ours:
        return f"python: {ours[-1].group(1)}.{ours[-1].group(2)}"
    if any("CalcStepUnrestricted" in f for f in below):
        return "plant step (SAP contact solve, dynamics)"
    for f in below:
        for tag, name in FRAMEWORK:
            if tag in f:
                return name
    return "framework: other (event dispatch, port evaluation)"


def owner(name: str) -> str:
    """``python: Class.method`` -> ``python: Class`` (helpers of a callback charged to its class)."""
    return name.split(".")[0] if name.startswith("python: ") else name


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="kuka_write_G_real")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--rate", type=int, default=400, help="samples per second")
    ap.add_argument("--out", default="", help="folder to write kuka_profile.json into")
    args = ap.parse_args()
    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    if not Path(spy).exists():
        print("error: py-spy not found (pip install -e \".[bench]\")", file=sys.stderr)
        raise SystemExit(2)
    load0 = load_now()
    overrides = args.set + ["recording.enabled=false"]
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "profile.txt"
        out = subprocess.run([spy, "record", "--native", "-r", str(args.rate), "-f", "raw", "-o", str(raw), "--",
                              sys.executable, "-c", RUN_SCRIPT, args.scenario, json.dumps(overrides)],
                             capture_output=True, text=True, check=True)
        counts, total = Counter(), 0
        for line in raw.read_text().splitlines():
            stack, _, n = line.rpartition(" ")
            total += int(n)
            name = bucket(stack.split(";"))
            if name is not None:
                counts[name] += int(n)
    metrics = json.loads([s for s in out.stdout.splitlines() if s.startswith("{")][-1])
    loop = sum(counts.values())
    by_owner = Counter()
    for name, n in counts.items():
        by_owner[owner(name)] += n
    python = sum(n for name, n in counts.items() if name.startswith("python: "))
    result = {
        "scenario": args.scenario, "overrides": args.set, "run": metrics,
        "load_average_1min": [load0, load_now()], "samples": total, "samples_in_loop": loop,
        "python_callbacks_share": python / loop,
        "by_system": [{"bucket": k, "share": n / loop, "cpu_s": n / loop * metrics["cpu_seconds"]}
                      for k, n in by_owner.most_common()],
        "by_callback": [{"bucket": k, "share": n / loop} for k, n in counts.most_common() if k.startswith("python: ")],
    }
    emit_json(result, args.out, "kuka_profile.json")


if __name__ == "__main__":
    main()
