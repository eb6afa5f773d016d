"""Simulate a KUKA writing scenario: ``simulate`` (library, no files) and ``run_scenario_file`` (CLI layer).

``simulate`` builds the diagram, runs it in chunks while watching for divergence (NaN, blown
joint limits, pen off the paper too long) and returns the logs and metrics. ``run_scenario_file``
adds the Meshcat recording and writes ``metrics.json``, ``trace.npz``, ``recording.html`` and the
figures into a folder.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from threadpoolctl import threadpool_limits

from ..artifacts import atomic_savez, atomic_write_text
from ..errors import UserError
from ..simulate import advance_checked, check_robot_state, quiet_meshcat
from .plan import WritingPlan, plan_scenario
from .scenario import KukaScenario, load_scenario, resolve

#: Seconds after a push window in which its deviation still counts (the recovery).
RECOVERY_S = 0.3
#: Divergence checks: joint-limit overshoot [rad], pen height above the surface [m].
LIMIT_MARGIN = 0.05
LIFT_HEIGHT = 0.002
CHECK_PERIOD = 0.01


@dataclass
class SimulationResult:
    """Logs and metrics of one run.

    Attributes:
        t: (N,) log times [s]; p_WP: (N, 3) pen tip [m]; p_ref: (N, 2) reference [m];
        f_contact: (N, 3) force of the table on the pen [N]; in_contact: (N,) 0/1;
        push: (N, 3) applied push [N]; writing: (N,) bool, inside the writing time.
        metrics: the JSON-able metrics (see :func:`metrics_of`).
        plan: the writing plan.
    """

    t: np.ndarray
    p_WP: np.ndarray
    p_ref: np.ndarray
    f_contact: np.ndarray
    in_contact: np.ndarray
    push: np.ndarray
    writing: np.ndarray
    metrics: dict
    plan: WritingPlan

    def trace_arrays(self) -> dict:
        return dict(
            time=self.t, pen_tip=self.p_WP, reference=self.p_ref, contact_force=self.f_contact,
            in_contact=self.in_contact, applied_force=self.push, writing=self.writing,
        )


def simulate(
    *, scenario: KukaScenario, plan: WritingPlan | None = None, end_time: float | None = None,
    meshcat=None, on_built=None,
) -> SimulationResult:
    """Run ``scenario`` (artifact paths already resolved) and measure it.

    Args:
        scenario: the scenario.
        plan: its writing plan if already made (default: made by the builder).
        end_time: stop early at this simulated time [s] (default: the scenario's end).
        meshcat: a ``Meshcat`` to draw in, or None.
        on_built: optional callback ``f(built)`` called with the built diagram before simulating
            (e.g. to start a Meshcat recording).

    Raises:
        UserError: if the simulation diverges (with the simulated time).
    """
    from pydrake.systems.analysis import Simulator

    from .diagram import build_kuka_writing_diagram

    built = build_kuka_writing_diagram(scenario=scenario, plan=plan, meshcat=meshcat)
    plan = built.plan
    if on_built is not None:
        on_built(built)
    diagram, plant = built.diagram, built.plant
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, built.iiwa, built.q_start)
    simulator.Initialize()
    t_final = scenario.end_time if end_time is None else min(float(end_time), scenario.end_time)
    lo = plant.GetPositionLowerLimits()[:7] - LIMIT_MARGIN
    hi = plant.GetPositionUpperLimits()[:7] + LIMIT_MARGIN
    wall0, cpu0 = time.perf_counter(), time.process_time()
    # One BLAS thread: the controller's small products are slower with a thread pool, more so
    # on a loaded machine.
    with threadpool_limits(limits=1, user_api="blas"):
        _advance(simulator, t_final, scenario, plan, diagram, lo, hi)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    log = built.trace_log.FindLog(context)
    push = built.push_log.FindLog(context)
    tt = log.sample_times()
    data = log.data().T
    p_ref = np.stack([np.interp(tt, plan.t, plan.p_ref[:, j]) for j in range(2)], axis=1)
    writing = (tt >= plan.t_start) & (tt <= plan.t_end)
    result = SimulationResult(
        t=tt, p_WP=data[:, :3], p_ref=p_ref, f_contact=data[:, 3:6], in_contact=data[:, 6],
        push=push.data().T, writing=writing, metrics={}, plan=plan,
    )
    result.metrics = metrics_of(
        result, scenario, sim_seconds=context.get_time(), wall_seconds=wall, cpu_seconds=cpu, friction=built.friction
    )
    return result


def _advance(simulator, t_final, scenario, plan, diagram, lo, hi) -> None:
    """Advance to ``t_final`` in CHECK_PERIOD chunks; raise :class:`UserError` on divergence.

    Checked every CHECK_PERIOD: a finite arm state within its joint limits (+ LIMIT_MARGIN),
    and the pen on the paper: the pen is meant to touch it the whole run (it starts pressed at
    the start point, writes the letter in one stroke and stays at the end point: settle, writing
    and hold alike), so off the paper (no contact and the tip LIFT_HEIGHT above the surface) for
    more than ``max_lift_s`` at any time is a divergence.
    """
    trace_port = diagram.GetOutputPort("pen.trace")
    state_port = diagram.GetOutputPort("iiwa.state")
    last_touch = [0.0]

    def check(t, context):
        check_arm_state(t, state_port.Eval(context), lo, hi)
        tr = trace_port.Eval(context)
        if tr[6] > 0.5 or tr[2] < plan.surface_z + LIFT_HEIGHT:
            last_touch[0] = t
        elif t - last_touch[0] > scenario.max_lift_s:
            raise UserError(
                f"simulation diverged at t = {t:.3f} s: the pen left the paper for more than "
                f"{scenario.max_lift_s:g} s (tip {1000 * (tr[2] - plan.surface_z):.1f} mm above it)"
            )

    advance_checked(simulator, t_final, period=CHECK_PERIOD, check=check)


def check_arm_state(t: float, x, lo, hi) -> None:
    """The arm's divergence check: :func:`cewrite_drake.simulate.check_robot_state` on (14,) q, v."""
    check_robot_state(t, x, lo, hi, robot="arm")


def metrics_of(
    r: SimulationResult, scenario: KukaScenario, *, sim_seconds: float, wall_seconds: float,
    cpu_seconds: float = float("nan"), friction: float = float("nan"),
) -> dict:
    """The run's metrics (mm, N, N/m, s).

    ``tracking_rmse_mm``: pen tip to reference in the writing plane over the writing time;
    ``tracking_rmse_unperturbed_mm``: the same without the push windows and their recovery;
    ``perturbations``: per window, ``max_deviation_mm`` (largest distance to the reference from
    t0 to t1 + recovery), ``push_deviation_mm`` (that distance minus the median distance in the
    0.3 s before the push), ``stiffness_normal`` / ``stiffness_tangent`` (N/m at the window's
    middle); ``contact_fraction`` (share of writing-time samples with the pen touching);
    ``realtime_factor`` = sim / wall seconds, ``realtime_factor_cpu`` = sim / CPU seconds of this
    process (what the run costs when it does not share its core).
    """
    e = np.linalg.norm(r.p_WP[:, :2] - r.p_ref, axis=1) * 1000.0
    w = r.writing
    quiet = w.copy()
    windows = []
    for p in scenario.perturbations:
        t0, t1 = p.window
        quiet &= ~((r.t >= t0) & (r.t <= t1 + RECOVERY_S))
        sel = (r.t >= t0) & (r.t <= t1 + RECOVERY_S)
        before = (r.t >= t0 - 0.3) & (r.t < t0)
        mid = 0.5 * (t0 + t1)
        max_dev = float(e[sel].max()) if sel.any() else float("nan")
        base = float(np.median(e[before])) if before.any() else 0.0
        windows.append({
            "window": [float(t0), float(t1)], "direction": p.direction, "magnitude_N": float(p.magnitude_N),
            "profile": p.profile, "max_deviation_mm": max_dev, "push_deviation_mm": max_dev - base,
            "stiffness_normal": r.plan.stiffness_normal(mid), "stiffness_tangent": r.plan.stiffness_tangent(mid),
        })

    def rms(mask):
        return float(np.sqrt(np.mean(e[mask] ** 2))) if mask.any() else float("nan")

    fz = r.f_contact[:, 2]
    K = r.plan.gains.K
    eig = np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, 1, 2)))
    return {
        "source": r.plan.source,
        "gains": scenario.gains,
        "letter_height_m": scenario.letter_height_m,
        "friction_coefficient": friction,
        "pen_force_command_N": scenario.pen_force_N,
        "pen_force_mean_N": float(fz[w].mean()) if w.any() else float("nan"),
        "pen_force_std_N": float(fz[w].std()) if w.any() else float("nan"),
        "tracking_rmse_mm": rms(w),
        "tracking_rmse_unperturbed_mm": rms(quiet),
        "tracking_max_error_mm": float(e[w].max()) if w.any() else float("nan"),
        "contact_fraction": float(np.mean(r.in_contact[w] > 0.5)) if w.any() else float("nan"),
        "perturbations": windows,
        "stiffness_range_N_per_m": [float(eig.min()), float(eig.max())],
        "stiffness_mean_N_per_m": float(np.mean(np.trace(K, axis1=1, axis2=2)) / 2),
        "sim_seconds": float(sim_seconds),
        "wall_seconds": float(wall_seconds),
        "realtime_factor": float(sim_seconds / wall_seconds) if wall_seconds > 0 else float("nan"),
        "cpu_seconds": float(cpu_seconds),
        "realtime_factor_cpu": float(sim_seconds / cpu_seconds) if cpu_seconds > 0 else float("nan"),
    }


def _json_safe(value):
    """``value`` with NaN/inf floats as None (undefined quantities, e.g. no writing time in a short run)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def write_outputs(result: SimulationResult, out_dir, *, html: str | None = None, figures: bool = True) -> list[Path]:
    """Write ``metrics.json``, ``trace.npz``, ``recording.html`` (if given) and figures into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [
        atomic_write_text(out_dir / "metrics.json", json.dumps(_json_safe(result.metrics), indent=1) + "\n"),
        atomic_savez(out_dir / "trace.npz", **result.trace_arrays()),
    ]
    if html is not None:
        paths.append(atomic_write_text(out_dir / "recording.html", html))
    if figures:
        from .report import trace_figure

        paths.append(trace_figure(result, out_dir / "trace.png"))
    return paths


def run_scenario(scenario: KukaScenario, out_dir, *, end_time: float | None = None, record: bool = True) -> dict:
    """Simulate a resolved ``scenario`` with a Meshcat recording and write every output into ``out_dir``.

    The plan (artifacts, encodings, the letter's fit on the table) is made before the Meshcat
    opens, and the Meshcat opens without its "listening at" log line: a user error is then the
    only line on stderr.
    """
    plan = plan_scenario(scenario)
    meshcat = quiet_meshcat() if record else None

    def start(built):
        if built.visualizer is not None:
            built.visualizer.StartRecording(set_transforms_while_recording=False)

    result = simulate(scenario=scenario, plan=plan, end_time=end_time, meshcat=meshcat, on_built=start)
    html = None
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        html = meshcat.StaticHtml()
    write_outputs(result, out_dir, html=html)
    return _json_safe(result.metrics)


def run_scenario_file(path: Path, out_dir: Path) -> dict:
    """``cewrite simulate``: load the scenario at ``path`` and write its outputs into ``out_dir``."""
    path = Path(path)
    scenario = resolve(load_scenario(path), path.resolve().parent)
    return run_scenario(scenario, out_dir)


def shortened(scenario: KukaScenario, **changes) -> KukaScenario:
    """A copy of ``scenario`` with ``changes`` (tests and benchmarks)."""
    return dataclasses.replace(scenario, **changes)


def run_demo(out_dir, *, cost=None, progress: bool = False) -> Path:
    """``cewrite demo``: the main job on built-in defaults, everything under ``out_dir``.

    Writes the encoding figures and ``encoding/G.npz`` (GShape encoded with seed 0 unless
    ``cost`` names a GShape cost model), a copy of ``diagrams/kuka_write_G.yaml`` that uses that
    artifact (``kuka_write_G.yaml``, the path relative to it), and the KUKA run in ``kuka_G/``
    (metrics.json, trace.npz, recording.html, trace.png). Everything is written into a
    temporary folder beside ``out_dir`` that replaces it at the end, so a failed demo leaves no
    partial folder (and an older ``out_dir`` as it was). Returns the path of ``recording.html``.
    """
    from pydrake.common.yaml import yaml_dump_typed

    from ..report import write_encoding_report
    from ..resources import DIAGRAMS_DIR
    from ..simulate import staged_output_dir

    out_dir = Path(out_dir)
    scenario = load_scenario(DIAGRAMS_DIR / "kuka_write_G.yaml")
    with staged_output_dir(out_dir) as tmp:
        write_encoding_report(out_dir=tmp / "encoding", cost=cost, particle=None, seed=0, progress=progress, save_costs=True)
        artifact = str(Path(cost).resolve()) if cost else "encoding/G.npz"  # relative: resolves next to the copy
        scenario = dataclasses.replace(scenario, letter=dataclasses.replace(scenario.letter, shape="", artifact=artifact))
        path = atomic_write_text(tmp / "kuka_write_G.yaml", yaml_dump_typed(scenario))
        run_scenario_file(path, tmp / "kuka_G")
    return out_dir / "kuka_G" / "recording.html"
