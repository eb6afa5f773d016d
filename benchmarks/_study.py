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
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from cewrite_drake.files import atomic_write_text
from cewrite_drake.robots.kuka.model import make_controller_plant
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


class ElbowPush(LeafSystem):
    """Pushes on the KUKA's elbow (the origin of ``iiwa_link_4``) during time windows, as joint
    torques ``J_E^T f`` on the station's ``sim.applied_generalized_force`` (a study's
    disturbance: the simulator's, it reads the plant's true state).

    Input port: ``state`` (14) the plant's [q; v]. Output port: ``tau`` (7) [N m].
    """

    def __init__(self, pushes):
        super().__init__()
        self._arm = make_controller_plant()
        self._frame = self._arm.GetBodyByName("iiwa_link_4").body_frame()
        self._pushes = [(float(p["window"][0]), float(p["window"][1]),
                         float(p["magnitude_N"]) * np.asarray(p["vector"], dtype=float) / np.linalg.norm(p["vector"]))
                        for p in pushes]
        self._state = self.DeclareVectorInputPort("state", 14)
        self.DeclareVectorOutputPort("tau", 7, self.CalcTau)

    def CalcTau(self, context, output):
        t = context.get_time()
        f = sum((v for t0, t1, v in self._pushes if t0 <= t < t1), np.zeros(3))
        if not np.any(f):
            output.SetFromVector(np.zeros(7))
            return
        ctx = self._arm.CreateDefaultContext()
        self._arm.SetPositions(ctx, self._state.Eval(context)[:7])
        W = self._arm.world_frame()
        Jv = self._arm.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, self._frame, np.zeros(3), W, W)
        output.SetFromVector(Jv.T @ f)


def _elbow_extend(pushes):
    def extend(builder, station, ports):
        push = builder.AddNamedSystem("elbow_push", ElbowPush(pushes))
        builder.Connect(station.GetOutputPort("truth.state"), push.get_input_port())
        builder.Connect(push.get_output_port(), station.GetInputPort("sim.applied_generalized_force"))
    return extend


def run_case(case) -> dict:
    """One run: ``case = (scenario, overrides [str], pushes [dict] or None, keep [trace keys][, elbow
    pushes [dict] (window, vector, magnitude_N)])``."""
    name, overrides, pushes, keep = case[:4]
    elbow = case[4] if len(case) > 4 else None
    s = load_scenario(name, list(overrides) + ["recording.enabled=false"])
    if pushes is not None:
        s = dataclasses.replace(s, perturbations=[Push(**p) for p in pushes])
        s.validate()
    try:
        r = run(s, extend=_elbow_extend(elbow) if elbow else None)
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
