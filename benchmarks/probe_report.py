"""The hostile-user probes of issue 21 by class, and how each ends now: ``reports/probes.md``.

    python benchmarks/probe_report.py --out reports          # every probe, the slow ones too (~2 min)
    python benchmarks/probe_report.py --out reports --fast   # without the two that start processes

Runs the probe tests (``tests/test_probes.py``, and the metric probes of ``tests/test_metrics.py``)
under pytest, reads each probe's outcome from pytest's JUnit XML, and writes one row per class:
how many probes, how many end as they must (one ``error:`` line before any work, an error row, a
refused writer, a metric that tells the truth), and what the probes are.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

from _provenance import stamped

ROOT = Path(__file__).resolve().parent.parent
#: class -> (what a probe of it did before, what it must do now)
CLASSES = {
    "metric": ("a metric that lies (contour 0.009 mm for a pen that moved 0.04 mm of 332)",
               "two-sided contour and coverage; the run stops with check 'coverage'"),
    "data-loss": ("a sweep folder, a user's files or a second writer's output deleted",
                  "refused in one line; a lock; a killed writer's leftovers cleaned"),
    "sweep-silent": ("rows of two scenarios mixed, columns overwritten, values lost, a module's exit(0)",
                     "bases from the spec's folder, a resume key of every file, lossless columns"),
    "hang": ("no worker left, a task's SystemExit, a silent --address, a paced run deaf to signals",
             "rows for every task, one line within seconds, SIGTERM answered at once"),
    "bound": ("a 1e9-task grid built, 1e9 iterations, 1e-9 s pushes, a 50 MB file parsed",
              "refused from counts and sizes before any work"),
    "traceback": ("a traceback for a bad enum, seed, address, step size, null section",
                  "one error: line, exit 2"),
    "silent": ("checks or logs switched off by a period, a duplicate key, a 1e308 m letter, a trajectory "
               "of G run as heee, a stiffness of -218 N/m",
               "one error: line, exit 2; a deterministic diagram.dot; the stiffness clipped into [0, k_max], recorded"),
}
#: The metric tests that are probes of the issue (test name -> class).
METRIC_PROBES = {
    "test_a_pen_that_does_not_move_stops_with_the_coverage_check": "metric",
    "test_the_cli_refuses_the_probe_in_one_line": "metric",
    "test_a_pen_that_stands_at_the_start_covers_only_its_tolerance": "metric",
    "test_no_log_sample_in_the_writing_is_an_error_not_nulls": "metric",
    "test_diagram_dot_is_the_same_bytes_for_the_same_run": "silent",
}


def probe_class(name: str) -> str | None:
    """The class of a probe test from its pytest name (a parameter ``class/probe`` or the name's prefix)."""
    m = re.search(r"\[([a-z-]+)/", name)
    if m:
        return m.group(1)
    base = name.split("[")[0]
    if base in METRIC_PROBES:
        return METRIC_PROBES[base]
    for prefix, cls in (("test_data_loss_", "data-loss"), ("test_sweep_silent_", "sweep-silent"),
                        ("test_sweep_specs_", "sweep-silent"), ("test_hang_", "hang"), ("test_silent_", "silent")):
        if base.startswith(prefix):
            return cls
    return None


def run_probes(fast: bool) -> list[tuple[str, str, str, float]]:
    """``(class, test name, outcome, seconds)`` of every probe test."""
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "probes.xml"
        argv = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={xml}",
                "tests/test_probes.py", "tests/test_metrics.py"]
        if fast:
            argv += ["-m", "not slow"]
        subprocess.run(argv, cwd=ROOT, check=False)
        tree = ET.parse(xml)
    out = []
    for case in tree.iter("testcase"):
        name = case.get("name", "")
        cls = probe_class(name)
        if cls is None:
            continue
        outcome = "passed"
        for child in case:
            if child.tag in ("failure", "error"):
                outcome = "failed"
            elif child.tag == "skipped":
                outcome = "skipped"
        out.append((cls, name, outcome, float(case.get("time", 0.0))))
    return out


def table(results) -> str:
    by_class = defaultdict(list)
    for cls, name, outcome, seconds in results:
        by_class[cls].append((name, outcome, seconds))
    lines = ["# Probes of issue 21: classes and outcomes", "",
             "Each probe is a test (`tests/test_probes.py`, the metric probes of `tests/test_metrics.py`); "
             "it passes when the probe ends as the right column says.", "",
             "| class | before | now | probes | pass | fail | seconds |", "|---|---|---|---|---|---|---|"]
    for cls, (before, now) in CLASSES.items():
        rows = by_class.get(cls, [])
        passed = sum(o == "passed" for _, o, _ in rows)
        failed = sum(o == "failed" for _, o, _ in rows)
        lines.append(f"| {cls} | {before} | {now} | {len(rows)} | {passed} | {failed} | "
                     f"{sum(s for _, _, s in rows):.1f} |")
    total = sum(len(v) for v in by_class.values())
    passed = sum(o == "passed" for v in by_class.values() for _, o, _ in v)
    lines += ["", f"{passed} of {total} probes end as they must."]
    failed = [(cls, n) for cls, v in by_class.items() for n, o, _ in v if o != "passed"]
    if failed:
        lines += ["", "Not passing:"] + [f"- {cls}: `{n}`" for cls, n in failed]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="folder for probes.md (default: print only)")
    parser.add_argument("--fast", action="store_true", help="skip the probes that start processes")
    args = parser.parse_args(argv)
    text = stamped(table(run_probes(args.fast)))
    print(text)
    if args.out:
        sys.path.insert(0, str(ROOT))
        from cewrite_drake.files import atomic_write_text

        atomic_write_text(Path(args.out) / "probes.md", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
