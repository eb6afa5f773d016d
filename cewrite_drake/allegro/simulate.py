"""Run the Allegro writing scenario: decode (if needed), simulate, record, measure.

``cewrite simulate diagrams/allegro_write_e.yaml --out runs/allegro_e/`` reaches
:func:`run_scenario_file` through :mod:`cewrite_drake.simulate` (which makes the output folder
atomic). It writes ``metrics.json``, ``trace.npz`` (the logged signals), ``recording.html``
(the Meshcat recording, self-contained), ``decoded.npz`` (the joint trajectory that was
executed) and ``diagram.dot`` (the diagram's Graphviz source).
"""

# (No "from __future__ import annotations": yaml_load_typed reads the dataclass field types.)

import json
import math
import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..artifacts import CostModel, atomic_savez, atomic_write_text
from ..decode import DecodeSettings, JointTrajectory, decode, trajectory_metrics
from ..errors import UserError
from ..simulate import advance_checked, check_robot_state, quiet_meshcat

#: Divergence checks: every CHECK_PERIOD [s], joints at most LIMIT_MARGIN [rad] past their limits.
CHECK_PERIOD = 0.01
LIMIT_MARGIN = 0.05


@dataclass
class AllegroScenario:
    """The ``diagrams/allegro_*.yaml`` schema (loaded with ``yaml_load_typed``).

    Attributes:
        robot: must be ``allegro``.
        cost: a cost-model artifact (.npz) of the letter; empty: encode LASA ``heee`` now.
        trajectory: a decoded joint trajectory (.npz); empty: decode now from ``cost``.
        seed, samples, iterations, letter_height: decode settings used when decoding here.
        time_step: the plant's discrete step (s).
        kp, kd: PD gains of the inverse-dynamics controller (1/s^2, 1/s).
        effort_limit: joint torque bound (N m).
        start_time: hold at the grasp before the letter starts (s).
        settle_time: simulated time after the letter ends (s).
        record: write a Meshcat recording (recording.html).
        ink_period: ink and pen drawing period (s).

    Relative paths are relative to the scenario file's folder.
    """

    robot: str = "allegro"
    cost: str = ""
    trajectory: str = ""
    seed: int = 0
    samples: int = 15
    iterations: int = 1000
    letter_height: float = 0.02
    time_step: float = 1e-3
    kp: float = 400.0
    kd: float = 40.0
    effort_limit: float = 0.7
    start_time: float = 0.2
    settle_time: float = 0.2
    record: bool = True
    ink_period: float = 0.02

    def validate(self) -> None:
        if self.robot != "allegro":
            raise UserError(f"unknown robot {self.robot!r} for the Allegro runner")
        for names, strict in ((("time_step", "kp", "kd", "effort_limit", "ink_period"), True),
                              (("start_time", "settle_time"), False)):
            for name in names:
                v = getattr(self, name)
                if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 if strict else v >= 0)):
                    raise UserError(f"scenario: '{name}' must be {'positive' if strict else 'non-negative'}, got {v!r}")
        if self.ink_period < self.time_step:
            raise UserError(f"scenario: 'ink_period' ({self.ink_period:g} s) must be at least 'time_step' ({self.time_step:g} s)")
        self.decode_settings()  # seed, samples, iterations, letter_height

    def decode_settings(self) -> DecodeSettings:
        """The decode settings of this scenario (raises :class:`UserError` for bad ones)."""
        return DecodeSettings(samples=self.samples, iterations=self.iterations, seed=self.seed,
                              letter_height=self.letter_height)


def load_scenario(path) -> AllegroScenario:
    """Read and validate a scenario YAML file (unknown keys are errors)."""
    from ..simulate import load_typed_scenario

    scenario = load_typed_scenario(path, AllegroScenario)
    scenario.validate()
    return scenario


def default_cost_model(*, progress: bool = False) -> CostModel:
    """The learned cost of LASA ``heee`` (the paper's letter "e"), encoded now on defaults."""
    from ..data import load_lasa
    from ..encode import EncodeSettings, encode

    return encode(load_lasa("heee"), EncodeSettings(), progress=progress)


def decode_allegro(cost: CostModel, settings: DecodeSettings = DecodeSettings(), *, hand=None,
                   progress: bool = False) -> JointTrajectory:
    """Algorithm 2 for the Allegro hand: the 12 writing joints, the default grasp and pen."""
    from .kinematics import writing_hand

    hand = writing_hand() if hand is None else hand
    return decode(
        cost, hand.kappa, q0=hand.q0, active=hand.active, lower=hand.lower, upper=hand.upper,
        plane=hand.plane, joint_names=hand.joint_names,
        settings=settings, progress=progress,
        meta={"robot": "allegro", "p_VP": hand.p_VP.tolist(), "pen_length_m": hand.pen_length,
              "table_height_m": hand.table_height},
    )


def simulate(trajectory: JointTrajectory, *, hand=None, time_step: float = 1e-3, kp: float = 400.0,
             kd: float = 40.0, effort_limit: float = 0.7, start_time: float = 0.2, settle_time: float = 0.2,
             meshcat=None, ink_period: float = 0.02) -> dict:
    """Execute ``trajectory`` in the writing diagram; return logs and metrics (pure: no files).

    Returns:
        dict with ``metrics`` (JSON-able) and ``trace`` (arrays: ``time`` (K,) s, ``q`` (K, 16),
        ``q_desired`` (K, 16), ``pen_tip`` (K, 3) m, ``grasp_distances`` (K, 3) m,
        ``reference`` (T, 3), ``reference_time`` (T,) simulation time of the reference samples).
    """
    from pydrake.systems.analysis import Simulator

    from .diagram import MODEL_NAME, build_writing_diagram
    from .kinematics import writing_hand

    hand = writing_hand() if hand is None else hand
    diagram = build_writing_diagram(
        trajectory=trajectory, hand=hand, time_step=time_step, kp=kp, kd=kd, effort_limit=effort_limit,
        start_time=start_time, meshcat=meshcat, ink_period=ink_period,
    )
    plant = diagram.GetSubsystemByName("plant")
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, trajectory.q[0])
    simulator = Simulator(diagram, context)
    end = start_time + trajectory.duration + settle_time
    if meshcat is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    state_port = diagram.GetOutputPort(f"{MODEL_NAME}.state")
    lo, hi = plant.GetPositionLowerLimits() - LIMIT_MARGIN, plant.GetPositionUpperLimits() + LIMIT_MARGIN

    def check(t, context):
        check_robot_state(t, state_port.Eval(context), lo, hi, robot="hand")

    wall = time.perf_counter()
    advance_checked(simulator, end, period=CHECK_PERIOD, check=check)
    wall = time.perf_counter() - wall
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()

    def log(name):
        return diagram.GetSubsystemByName(name).FindLog(context)

    state, desired, pen, grasp, effort = (
        log(n) for n in ("state_logger", "desired_logger", "pen_logger", "grasp_logger", "actuation_logger")
    )
    n = plant.num_positions()
    times = state.sample_times()
    q = state.data()[:n].T
    pen_tip = pen.data().T
    distances = grasp.data().T
    ref_time = start_time + (trajectory.t - trajectory.t[0])
    executed = np.column_stack([np.interp(ref_time, pen.sample_times(), pen_tip[:, i]) for i in range(3)])
    plane = hand.plane
    letter_height = float(trajectory.meta.get("letter_height_m", DecodeSettings().letter_height))
    executed_metrics = trajectory_metrics(executed, trajectory.reference, np.zeros((len(ref_time), 0, 3)),
                                          q, hand.lower, hand.upper, plane, letter_height=letter_height)
    decoded_metrics = trajectory_metrics(trajectory.pen_tip, trajectory.reference, np.zeros((len(ref_time), 0, 3)),
                                         trajectory.q, hand.lower, hand.upper, plane, letter_height=letter_height)
    d0 = distances[0]
    metrics = {
        "pen_rmse_mm": executed_metrics["pen_rmse_mm"],
        "pen_max_error_mm": executed_metrics["pen_max_error_mm"],
        "decoded_pen_rmse_mm": decoded_metrics["pen_rmse_mm"],
        "pen_rmse_ratio": executed_metrics["pen_rmse_mm"] / max(decoded_metrics["pen_rmse_mm"], 1e-12),
        "letter_height_mm": letter_height * 1e3,
        "plane_error_max_mm": executed_metrics["plane_error_max_mm"],
        "grasp_distance_error_mm": float(np.max(np.abs(distances - d0))) * 1e3,
        "decoded_grasp_distance_error_mm": trajectory.meta.get("metrics", {}).get("grasp_distance_error_mm"),
        "joint_limit_violations": executed_metrics["joint_limit_violations"],
        "decoded_joint_limit_violations": decoded_metrics["joint_limit_violations"],
        "joint_tracking_rmse_rad": float(np.sqrt(np.mean((q - desired.data()[:n].T) ** 2))),
        "max_abs_actuation_nm": float(np.max(np.abs(effort.data()))),
        "simulated_seconds": float(end),
        "wall_seconds": wall,
        "realtime_factor": float(end) / wall if wall > 0 else None,
        "time_step": time_step,
    }
    trace = {
        "time": times, "q": q, "q_desired": desired.data()[:n].T, "pen_tip": pen_tip,
        "pen_time": pen.sample_times(), "grasp_distances": distances, "reference": trajectory.reference,
        "reference_time": ref_time, "executed_at_reference": executed, "actuation": effort.data().T,
    }
    return {"metrics": metrics, "trace": trace, "diagram_dot": diagram.GetGraphvizString(max_depth=1)}


def run_scenario_file(path: Path, out_dir: Path) -> dict:
    """Load the scenario at ``path``, decode if needed, simulate, and write its outputs into ``out_dir``."""
    path = Path(path)
    out_dir = Path(out_dir)
    scenario = load_scenario(path)
    base = path.parent
    from .kinematics import writing_hand

    hand = writing_hand()
    if scenario.trajectory:
        trajectory = JointTrajectory.load(base / scenario.trajectory)
    else:
        cost = CostModel.load(base / scenario.cost) if scenario.cost else default_cost_model(progress=True)
        trajectory = decode_allegro(cost, scenario.decode_settings(), hand=hand, progress=True)
    if list(trajectory.joint_names) != list(hand.joint_names):
        raise UserError("the decoded trajectory's joints do not match the Allegro model")
    # Opened last, without Drake's "listening at" log line (as the KUKA runner does).

    meshcat = quiet_meshcat() if scenario.record else None
    if meshcat is not None:
        # The hand is ~0.2 m across: Meshcat's default camera, metres away, shows a speck.
        p_WStart = np.asarray(trajectory.reference[0], dtype=float)
        meshcat.SetCameraPose(camera_in_world=p_WStart + [0.22, -0.28, 0.18], target_in_world=p_WStart)
    result = simulate(
        trajectory, hand=hand, time_step=scenario.time_step, kp=scenario.kp, kd=scenario.kd,
        effort_limit=scenario.effort_limit, start_time=scenario.start_time, settle_time=scenario.settle_time,
        meshcat=meshcat, ink_period=scenario.ink_period,
    )
    metrics = dict(result["metrics"])
    metrics["decode_seconds"] = trajectory.meta.get("elapsed_seconds")
    metrics["scenario"] = {f.name: getattr(scenario, f.name) for f in fields(scenario)}
    trajectory.save(out_dir / "decoded.npz")
    atomic_savez(out_dir / "trace.npz", **result["trace"])
    atomic_write_text(out_dir / "diagram.dot", result["diagram_dot"])
    if meshcat is not None:
        atomic_write_text(out_dir / "recording.html", meshcat.StaticHtml())
    atomic_write_text(out_dir / "metrics.json", json.dumps(metrics, indent=1) + "\n")
    return metrics
