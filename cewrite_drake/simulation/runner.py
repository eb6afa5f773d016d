"""The one runner: ``run(scenario) -> SimulationResult`` for either robot (no files).

:func:`plan_scenario` makes the robot's plan (encoding, decoding, gains) before anything is
built; :func:`run` builds the diagram, seeds its Context from the scenario's seed (Drake's
``SetRandomContext``), advances it in chunks while watching for divergence (NaN, joints past
their limits, the pen off the paper too long, a Drake solver failure: each stops the run with
the simulated time) and returns the logs and the metrics.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from threadpoolctl import threadpool_limits

from ..errors import UserError
from .diagram import WritingDiagram, build_writing_diagram
from .metrics import reference_at, shared_metrics
from .robots import driver_for
from .scenario import WritingScenario


@dataclass
class SimulationResult:
    """Logs and metrics of one run.

    Attributes:
        scenario: the scenario that ran.
        plan: the robot's plan (``plan.letter`` the reference on the paper).
        trace: arrays over the N log samples: ``time`` (N,) [s], ``state`` (N, n_q + n_v)
            [rad, rad/s], ``pen_tip`` (N, 3) p_WP [m], ``reference`` (N, 3) the reference at
            the same times [m], ``push`` (N, 3) the push on the pen [N], ``writing`` (N,) bool,
            plus the robot's own logs (KUKA: ``contact_force`` (N, 3) [N], ``in_contact`` (N,),
            ``f_W`` (N, 3) the wrist sensor [N], ``torque`` (N, 7) [N m], ``impedance_force``
            (N, 2) [N], ``state_estimate`` (N, 14), and at the controller's rate
            ``impedance_force_fast``, ``pen_tip_fast`` with their ``*_fast_time``; Allegro: ``desired_state``
            (N, 32), ``actuation`` (N, 16) [N m], ``grasp_distances`` (N, 3) [m]).
        metrics: the JSON-able metrics (:data:`cewrite_drake.simulation.metrics.SCHEMA`).
        diagram_dot: the diagram's Graphviz source.
    """

    scenario: WritingScenario
    plan: object
    trace: dict
    metrics: dict
    diagram_dot: str = ""


def plan_scenario(scenario: WritingScenario, *, progress: bool = False):
    """The robot's plan of ``scenario``: its letter encoded or loaded, decoded or placed, its gains."""
    t = scenario.timing
    return driver_for(scenario.robot).plan(scenario.robot, scenario.letter, seed=scenario.random_seed,
                                           settle_s=t.settle_s, writing_s=t.writing_s, progress=progress)


def check_robot_state(t: float, x, lo, hi, *, robot: str = "robot") -> None:
    """Raise :class:`UserError` naming the simulated time if a robot state has diverged.

    Args:
        t: simulated time [s] of the state.
        x: (n_q + n_v,) robot state q [rad], v [rad/s].
        lo, hi: (n_q,) joint limits [rad], already widened by the allowed overshoot.
        robot: what the message calls the robot.
    """
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise UserError(f"simulation diverged at t = {t:.3f} s: the {robot} state is NaN or infinite")
    q = x[: len(lo)]
    if np.any(q < lo) or np.any(q > hi):
        j = int(np.argmax(np.maximum(lo - q, q - hi)))
        raise UserError(f"simulation diverged at t = {t:.3f} s: joint {j + 1} at {q[j]:.3f} rad is past its limit")


def _first_sentence(e: Exception) -> str:
    """The first sentence of an exception's first line (Drake's solver messages run on for a paragraph)."""
    line = (str(e).strip().splitlines() or [type(e).__name__])[0]
    head, dot, _ = line.partition(". ")
    return head + "." if dot else line


def advance_checked(simulator, t_final: float, *, period: float, check) -> None:
    """Advance ``simulator`` to ``t_final`` [s] in ``period`` chunks, calling ``check(t, context)``
    after each; raise :class:`UserError` with the simulated time if Drake stops (e.g. its contact
    solver meets NaN: the run diverged). ``check`` raises its own :class:`UserError`."""
    context = simulator.get_context()
    t = context.get_time()
    while t < t_final - 1e-12:
        t = min(t + period, t_final)
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as e:
            raise UserError(
                f"simulation diverged at t = {context.get_time():.3f} s: Drake stopped: {_first_sentence(e)}"
            ) from None
        check(context.get_time(), context)


def divergence_check(scenario: WritingScenario, built: WritingDiagram, plan):
    """The ``check(t, context)`` of a run: a finite robot state within its joint limits (+ the
    margin), and the pen on the paper. The pen is meant to touch the paper the whole run (it starts
    on it, writes in one stroke and stays at the end point), so the tip higher than
    ``checks.lift_height_m`` above it for more than ``checks.max_lift_s`` at any time diverges."""
    checks = scenario.checks
    lo, hi = _limits(built.plant, built.ports.model)
    lo, hi = lo - checks.limit_margin_rad, hi + checks.limit_margin_rad
    plane = plan.letter.plane
    state_port = built.diagram.GetOutputPort("robot.state")
    pen_port = built.diagram.GetOutputPort("pen.tip")
    robot = built.driver.name
    last_touch = [0.0]

    def check(t, context):
        check_robot_state(t, state_port.Eval(context), lo, hi, robot=robot)
        height = float((pen_port.Eval(context) - plane.origin) @ plane.normal)
        if height < checks.lift_height_m:
            last_touch[0] = t
        elif t - last_touch[0] > checks.max_lift_s:
            raise UserError(
                f"simulation diverged at t = {t:.3f} s: the pen left the paper for more than "
                f"{checks.max_lift_s:g} s (tip {1000 * height:.1f} mm above it)"
            )

    return check


def run(scenario: WritingScenario, *, plan=None, meshcat=None, end_time: float | None = None,
        on_built=None, extend=None, progress: bool = False) -> SimulationResult:
    """Simulate ``scenario`` (validated and resolved, see :func:`~.scenario.load_scenario`) and measure it.

    Args:
        scenario: the run.
        plan: its plan if already made (default: :func:`plan_scenario` here); it must be this
            scenario's (same writing times), else ``ValueError``.
        meshcat: a ``Meshcat`` to draw in, or None.
        end_time: stop early at this simulated time [s] (default: the scenario's end).
        on_built: optional ``f(built)`` called with the :class:`WritingDiagram` before simulating.
        extend: optional ``extend(builder, plant, ports)`` to add your own systems
            (see :func:`~.diagram.build_writing_diagram`).
        progress: progress bars while encoding or decoding.

    Raises:
        UserError: if the simulation diverges (with the simulated time).
    """
    if plan is None:
        plan = plan_scenario(scenario, progress=progress)
    t = scenario.timing
    if not (abs(plan.letter.t_start - t.settle_s) < 1e-9 and abs(plan.letter.t_end - t.settle_s - t.writing_s) < 1e-9):
        raise ValueError(
            f"the plan (writing {plan.letter.t_start:g}-{plan.letter.t_end:g} s) is not the scenario's "
            f"(settle {t.settle_s:g} s, writing {t.writing_s:g} s)"
        )
    built = build_writing_diagram(scenario, plan, meshcat=meshcat, extend=extend)
    if on_built is not None:
        on_built(built)
    diagram, plant = built.diagram, built.plant
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), built.ports.model, built.ports.q_initial)
    simulator.Initialize()
    t_final = scenario.end_time if end_time is None else min(float(end_time), scenario.end_time)
    check = divergence_check(scenario, built, plan)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    # One BLAS thread: the controllers' small products are slower with a thread pool, more so
    # on a loaded machine.
    with threadpool_limits(limits=1, user_api="blas"):
        advance_checked(simulator, t_final, period=scenario.checks.period_s, check=check)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    trace = collect_trace(built, context, plan)
    lower, upper = _limits(plant, built.ports.model)
    metrics = {"robot": built.driver.name}
    metrics.update(shared_metrics(
        trace, plan.letter, scenario.perturbations, lower=lower, upper=upper, sim_seconds=context.get_time(),
        wall_seconds=wall, cpu_seconds=cpu,
    ))
    for window, p in zip(metrics["perturbations"], scenario.perturbations):
        window.update(built.driver.window_metrics(plan, 0.5 * (p.window[0] + p.window[1])))
    metrics.update(built.driver.metrics(plan, scenario.robot, trace, {**built.info, **metrics}))
    return SimulationResult(scenario=scenario, plan=plan, trace=trace, metrics=metrics,
                            diagram_dot=diagram.GetGraphvizString(max_depth=1))


def _limits(plant, model):
    """(lower, upper) position limits (n_q,) [rad] of ``model``'s joints."""
    lo = plant.GetPositionsFromArray(model, plant.GetPositionLowerLimits())
    hi = plant.GetPositionsFromArray(model, plant.GetPositionUpperLimits())
    return lo, hi


def collect_trace(built: WritingDiagram, context, plan) -> dict:
    """The logged signals as arrays (see :class:`SimulationResult`)."""
    trace = {}
    for name, logger in built.loggers.items():
        log = logger.FindLog(context)
        if name.endswith("_fast"):
            trace[f"{name}_time"] = log.sample_times().copy()
        else:
            trace.setdefault("time", log.sample_times().copy())
        data = log.data().T.copy()
        trace[name] = data[:, 0] if data.shape[1] == 1 else data
    letter = plan.letter
    t = trace["time"]
    trace["reference"] = reference_at(letter, t)
    trace["writing"] = (t >= letter.t_start) & (t <= letter.t_end)
    return trace
