"""Shared helpers of the KUKA studies (bench_lqg.py, bench_push_study.py): seeded random pushes,
runs of a shipped scenario with overrides, a small seeded process pool, and Markdown tables.

Each run is ``run_case((scenario_name, overrides, pushes))`` in a worker; the result holds the
metrics and, on request, a few trace arrays (numpy, not pickled to disk).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import tempfile
from pathlib import Path

import numpy as np

from _provenance import stamped
from cewrite_drake.files import atomic_write_text
from cewrite_drake.simulation.metrics import json_safe
from cewrite_drake.simulation.runner import run
from cewrite_drake.simulation.scenario import Push, load_scenario


def encode_once(shape: str, folder: Path, precision: str = "local-diagonal") -> str:
    """The cost model of a LASA shape (seed 0, the ``precision`` model: by default the paper's,
    which the shipped KUKA scenarios name), encoded once into ``folder``."""
    from cewrite_drake.learning.data import load_lasa
    from cewrite_drake.learning.encode import EncodeSettings, encode

    path = Path(folder) / f"{shape}_{precision}.npz"
    if not path.exists():
        encode(load_lasa(shape), EncodeSettings(seed=0, precision=precision)).save(path)
    return str(path)


def random_pushes(seed: int, count: int, *, t_range=(1.5, 10.0), magnitude=(2.0, 5.0), duration=0.2,
                  spacing=0.8) -> list[dict]:
    """``count`` pushes with random start times in ``t_range`` [s] at least ``spacing`` apart,
    random in-plane directions (``fixed`` world vectors) and magnitudes [N], seeded."""
    rng = np.random.default_rng(10_000 + seed)
    times = []
    while len(times) < count:
        t = float(rng.uniform(*t_range))
        if all(abs(t - s) >= spacing for s in times):
            times.append(t)
    out = []
    for t in sorted(times):
        a = float(rng.uniform(0, 2 * np.pi))
        out.append({"window": [round(t, 3), round(t + duration, 3)], "direction": "fixed",
                    "vector": [float(np.cos(a)), float(np.sin(a)), 0.0], "magnitude_N": float(rng.uniform(*magnitude))})
    return out


def run_case(case) -> dict:
    """One run: ``case = (scenario, overrides [str], pushes [dict] or None, keep [trace keys])``."""
    name, overrides, pushes, keep = case
    s = load_scenario(name, list(overrides) + ["recording.enabled=false"])
    if pushes is not None:
        s = dataclasses.replace(s, perturbations=[Push(**p) for p in pushes])
        s.validate()
    try:
        r = run(s)
    except Exception as e:  # noqa: BLE001 - a diverged run is a result of the study
        return {"overrides": list(overrides), "error": str(e).splitlines()[0]}
    out = {"overrides": list(overrides), "metrics": json_safe(r.metrics)}
    if keep:
        out["trace"] = {k: r.trace[k] for k in keep}
    return out


def run_all(cases, workers: int) -> list[dict]:
    """``run_case`` over ``cases`` in order, on ``workers`` processes (1: in this process)."""
    if workers <= 1:
        return [run_case(c) for c in cases]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        return pool.map(run_case, cases, chunksize=1)


def table(rows: list[list], header: list[str]) -> str:
    """A Markdown table (floats to 4 significant digits)."""
    def cell(v):
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def scratch() -> Path:
    """A scratch folder for the encoded letters of a study (removed by the OS's tmp policy)."""
    return Path(tempfile.mkdtemp(prefix="cewrite_study_"))


def load_now() -> float:
    return os.getloadavg()[0]


def finish_report(path, lines: list[str], out: dict) -> None:
    """Write a study's markdown ``lines`` to ``path`` (atomically), ending with the runs that
    diverged (``out["errors"]``) and the machine's load at the start and the wall time."""
    if out["errors"]:
        lines = lines + ["Diverged runs:", ""] + [f"- {e['case']}: {e['error']}" for e in out["errors"]] + [""]
    lines = lines + [f"Load average at start {out['machine']['load_average_1min_at_start']:.2f}; "
                     f"wall {out['wall_seconds']:.0f} s.", ""]
    atomic_write_text(path, stamped("\n".join(lines)))
