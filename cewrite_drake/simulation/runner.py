"""The one runner: ``run(scenario) -> SimulationResult`` for either robot (no files).

:func:`plan_scenario` makes the robot's plan (encoding, decoding, gains) before anything is
built; :func:`run` builds the diagram, seeds its Context from the scenario's seed (Drake's
``SetRandomContext``), advances it in chunks while watching for divergence (NaN, joints past
their limits, the pen off the paper too long, a Drake solver failure: each stops the run with
the simulated time) and returns the logs and the metrics.
"""

from __future__ import annotations

import dataclasses
import time
import zipfile
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from ..errors import DivergenceError, UserError
from ..files import quote
from ..learning.encode import EncodeSettings
from ..learning.letters import LetterSource
from ..numerics.threads import one_blas_thread
from ..robots.base import Monitor
from .diagram import WritingDiagram, build_writing_diagram, graphviz, simulation_seed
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
        diagram_dot: the diagram's Graphviz source (:func:`~.diagram.graphviz`: the same bytes for the same diagram).
    """

    scenario: WritingScenario
    plan: object
    trace: dict
    metrics: dict
    diagram_dot: str = ""


#: Most events of one kind a run may take (plant steps, controller updates, log samples, checks,
#: recorded frames): 1e6 plant steps are 1000 s simulated at 1 ms, about 6 minutes of wall time.
#: ``cewrite simulate --max-steps`` raises it.
DEFAULT_MAX_STEPS = 1_000_000


def run_size(scenario: WritingScenario) -> dict[str, tuple[float, str]]:
    """How many events of each kind ``scenario`` takes: name -> (count, the setting that sets it):
    the periodic ones, the gaussian pushes' draws, and the on-the-fly encodings' and decoding's
    evaluations (iterations x samples)."""
    end = scenario.end_time
    sizes = {
        "plant steps": (end / scenario.plant_config.time_step, f"plant_config.time_step {scenario.plant_config.time_step:g} s"),
        "log samples": (end / scenario.log_period_s, f"log_period_s {scenario.log_period_s:g} s"),
        "checks": (end / scenario.checks.period_s, f"checks.period_s {scenario.checks.period_s:g} s"),
    }
    if scenario.recording.enabled:
        sizes["recorded frames"] = (end / scenario.recording.publish_period_s,
                                    f"recording.publish_period_s {scenario.recording.publish_period_s:g} s")
    period = getattr(scenario.robot, "controller_period", None)
    if period:
        sizes["controller updates"] = (end / period, f"robot.controller_period {period:g} s")
    draws = [(i, (p.window[1] - p.window[0]) / p.hold_s) for i, p in enumerate(scenario.perturbations)
             if p.profile == "gaussian"]
    if draws:
        i, n = max(draws, key=lambda d: d[1])
        sizes["push draws"] = (sum(n for _, n in draws), f"perturbations[{i}].hold_s {scenario.perturbations[i].hold_s:g} s")
    letters = [("letter", scenario.letter)] + [(f"robot.{f.name}", getattr(scenario.robot, f.name))
                                               for f in dataclasses.fields(scenario.robot)
                                               if isinstance(getattr(scenario.robot, f.name), LetterSource)]
    for name, src in letters:
        if src.shape and not src.artifact:
            iterations = src.encode_iterations or EncodeSettings().iterations
            sizes[f"encoding evaluations ({name})"] = (iterations * EncodeSettings().samples,
                                                       f"{name}.encode_iterations {iterations}")
    robot = scenario.robot
    if hasattr(robot, "decode_settings") and not getattr(robot, "trajectory", ""):
        sizes["decoding evaluations"] = (robot.iterations * robot.samples,
                                         f"robot.iterations {robot.iterations} x robot.samples {robot.samples}")
    return sizes


def check_bounds(scenario: WritingScenario, *, max_steps: int = DEFAULT_MAX_STEPS) -> None:
    """Raise :class:`UserError` before any work if ``scenario`` would take more than ``max_steps``
    events of one kind (:func:`run_size`), naming the count, the settings and the flag."""
    for name, (count, setting) in run_size(scenario).items():
        if count > max_steps:
            raise UserError(
                f"the run needs {count:.3g} {name} ({scenario.end_time:g} s simulated, {setting}), over the limit "
                f"of {max_steps:.3g}; shorten the run, or raise the limit with --max-steps"
            )
    for what, path, samples in plan_inputs(scenario):
        if samples > MAX_PLAN_SAMPLES:
            raise UserError(f"{what} {quote(path)} has {samples} samples, more than the {MAX_PLAN_SAMPLES} a plan takes "
                            "(the LASA letters have 1000; the plan's gains and inverse kinematics grow with them): "
                            "resample it")


#: The most samples of a letter's cost model or a decoded trajectory a plan takes (a cost model
#: of 1e5 samples took 58 s and 1.3 GB to plan a 2 s run).
MAX_PLAN_SAMPLES = 20_000


def plan_inputs(scenario: WritingScenario) -> list[tuple[str, str, int]]:
    """``(what, path, samples)`` of the files the plan reads (cost models, a decoded trajectory),
    their sample counts read from the arrays' headers (a missing or bad file: 0, refused later
    by its loader)."""
    robot = scenario.robot
    files = [("the cost model", scenario.letter.artifact, "x_ref")]
    files += [(f"robot.{f.name}'s cost model", getattr(robot, f.name).artifact, "x_ref")
              for f in dataclasses.fields(robot) if isinstance(getattr(robot, f.name), LetterSource)]
    files.append(("the decoded trajectory", getattr(robot, "trajectory", ""), "q"))
    return [(what, path, npz_rows(path, key)) for what, path, key in files if path]


def npz_rows(path, key: str) -> int:
    """The first dimension of array ``key`` in the ``.npz`` file ``path`` from its header (0 if unreadable)."""
    try:
        with zipfile.ZipFile(path) as z, z.open(f"{key}.npy") as f:
            major, _ = np.lib.format.read_magic(f)
            read = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
            shape, _, _ = read(f)
        return int(shape[0]) if shape else 0
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, IndexError):
        return 0


def plan_scenario(scenario: WritingScenario, *, progress: bool = False):
    """The robot's plan of ``scenario``: its letter encoded (with its encoding seed, every letter
    of the scenario: :meth:`~.scenario.WritingScenario.seeded_letters`) or loaded, decoded (with
    the decoding seed) or placed, its gains."""
    t = scenario.timing
    seeded = scenario.seeded_letters()
    return driver_for(scenario.robot).plan(seeded.robot, seeded.letter, seed=scenario.decoding_seed,
                                           settle_s=t.settle_s, writing_s=t.writing_s, progress=progress)


def check_robot_state(t: float, x, lo, hi, *, robot: str = "robot") -> None:
    """Raise :class:`DivergenceError` naming the simulated time if a robot state has diverged
    (the ``finite_state`` and ``joint_limits`` checks on one state).

    Args:
        t: simulated time [s] of the state.
        x: (n_q + n_v,) robot state q [rad], v [rad/s].
        lo, hi: (n_q,) joint limits [rad], already widened by the allowed overshoot.
        robot: what the message calls the robot.
    """
    for name, detail in (("finite_state", _not_finite(x, robot)), ("joint_limits", _past_limits(x, lo, hi))):
        if detail is not None:
            raise DivergenceError(t, name, detail)


def _not_finite(x, robot: str) -> str | None:
    return None if np.all(np.isfinite(x)) else f"the {robot} state is NaN or infinite"


def _past_limits(x, lo, hi) -> str | None:
    """Which joint of the positions in ``x`` (n_q first) is outside [lo, hi] [rad], or None."""
    q = np.asarray(x, dtype=float)[: len(lo)]
    if not (np.any(q < lo) or np.any(q > hi)):
        return None
    j = int(np.argmax(np.maximum(lo - q, q - hi)))
    return f"joint {j + 1} at {q[j]:.3f} rad is past its limit"


def _too_fast(x, n_q: int, v_max) -> str | None:
    """Which joint of the velocities in ``x`` (after the n_q positions) is faster than ``v_max`` [rad/s], or None."""
    v = np.abs(np.asarray(x, dtype=float)[n_q:])
    if not np.any(v > v_max):
        return None
    j = int(np.argmax(v / v_max))
    return f"joint {j + 1} moves at {v[j]:.3g} rad/s, past its velocity limit ({v_max[j]:.3g} rad/s)"


def first_sentence(e: Exception) -> str:
    """The first sentence of an exception's first line (Drake's solver messages run on for a paragraph)."""
    line = (str(e).strip().splitlines() or [type(e).__name__])[0]
    head, dot, _ = line.partition(". ")
    return head + "." if dot else line


#: The longest sleep of the pacing [s]: a signal (Ctrl-C, SIGTERM) is handled within it.
PACE_SLICE_S = 0.05


def pace(wall0: float, t: float, rate: float) -> None:
    """Sleep until the wall clock reaches ``wall0 + t / rate`` [s] (``rate`` 0: return), in slices
    of at most :data:`PACE_SLICE_S`, so that Python handles a signal meanwhile (Drake's own pacing
    sleeps in C++, where SIGINT and SIGTERM waited for the end of the run)."""
    if rate <= 0:
        return
    target = wall0 + t / rate
    while (left := target - time.perf_counter()) > 0:
        time.sleep(min(left, PACE_SLICE_S))


def advance_checked(simulator, t_final: float, *, period: float, check, rate: float = 0.0) -> None:
    """Advance ``simulator`` to ``t_final`` [s] in ``period`` chunks, calling ``check(t, context)``
    after each and pacing the chunks at ``rate`` x real time (:func:`pace`; 0: as fast as
    possible); raise :class:`DivergenceError` (check ``drake``) with the simulated time if Drake
    stops (e.g. its contact solver meets NaN: the run diverged). ``check`` raises its own."""
    context = simulator.get_context()
    t = t0 = context.get_time()
    wall0 = time.perf_counter()
    while t < t_final - 1e-12:
        t = min(t + period, t_final)
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as e:
            raise DivergenceError(context.get_time(), "drake", f"Drake stopped: {first_sentence(e)}") from None
        check(context.get_time(), context)
        pace(wall0, t - t0, rate)


def monitor_check(monitors, t_start: float = 0.0):
    """The ``check(t, root_context)`` of :func:`advance_checked` that evaluates ``monitors``
    (:class:`~cewrite_drake.robots.base.Monitor`, in order) and raises a :class:`DivergenceError`
    for the first that fires: violated at ``t`` and not held since ``t - window_s`` or earlier.
    The only bookkeeping is each monitor's last time it held (from ``t_start`` [s])."""
    monitors = list(monitors)
    last_held = [float(t_start)] * len(monitors)
    systems = [[port.get_system() for port in m.ports] for m in monitors]

    def check(t, root_context):
        for i, (m, owners) in enumerate(zip(monitors, systems)):
            values = [port.Eval(s.GetMyContextFromRoot(root_context)) for port, s in zip(m.ports, owners)]
            detail = m.violation(t, *values)
            if detail is None:
                last_held[i] = t
            elif t - last_held[i] > m.window_s + 1e-9:  # (t is a sum of periods: no rounding-early firing)
                raise DivergenceError(t, m.name, detail)

    return check


def shared_monitors(scenario: WritingScenario, built: WritingDiagram, plan) -> list[Monitor]:
    """The checks of every run, for either robot (named as in :class:`~.scenario.Checks`):

    * ``finite_state``: the robot's state is finite;
    * ``joint_limits``: its joints within their position limits + ``checks.limit_margin_rad``;
    * ``joint_velocity``: its joints slower than ``checks.velocity_limit_scale`` x the model's
      velocity limits (an unstable controller shows here before the joints reach a limit);
    * ``pen_depth``: the pen tip not deeper than ``checks.max_depth_m`` below the paper;
    * ``pen_lift``: the tip not higher than ``checks.lift_height_m`` above the paper for more
      than ``checks.max_lift_s`` outside the plan's pen-up intervals (a letter's pen is meant to
      touch the paper the whole run: it starts on it, writes in one stroke and stays at the end
      point; a text's lifts between its strokes are planned, and the pen must be down again by
      the next stroke's start).
    """
    checks = scenario.checks
    plant, model = built.plant, built.ports.model
    lo, hi = _limits(plant, model)
    lo, hi = lo - checks.limit_margin_rad, hi + checks.limit_margin_rad
    v_max = checks.velocity_limit_scale * plant.GetVelocitiesFromArray(model, plant.GetVelocityUpperLimits())
    n_q = len(lo)
    plane = plan.letter.plane
    # The plane's normal is a cross product per access: take it once, not at every check.
    origin, normal = plane.origin, plane.normal
    robot = built.driver.name
    state, pen = built.ports.state, built.ports.pen_tip

    def height(p_WP) -> float:
        return float((np.asarray(p_WP) - origin) @ normal)

    def depth(t, p_WP):
        h = height(p_WP)
        if h >= -checks.max_depth_m:
            return None
        return f"the pen tip is {-1000 * h:.1f} mm below the paper (limit {1000 * checks.max_depth_m:g} mm)"

    pen_up = plan.letter.pen_up

    def lift(t, p_WP):
        h = height(p_WP)
        if h < checks.lift_height_m or any(t0 <= t <= t1 for t0, t1 in pen_up):
            return None
        return f"the pen left the paper for more than {checks.max_lift_s:g} s (tip {1000 * h:.1f} mm above it)"

    return [
        Monitor("finite_state", state, lambda t, x: _not_finite(x, robot)),
        Monitor("joint_limits", state, lambda t, x: _past_limits(x, lo, hi)),
        Monitor("joint_velocity", state, lambda t, x: _too_fast(x, n_q, v_max)),
        Monitor("pen_depth", pen, depth),
        Monitor("pen_lift", pen, lift, window_s=checks.max_lift_s),
    ]


def divergence_check(scenario: WritingScenario, built: WritingDiagram, plan):
    """The ``check(t, context)`` of a run: the :func:`shared_monitors` and then the robot's own
    (its driver's ``monitors``), each firing with its name and the simulated time."""
    own = built.driver.monitors(built.ports, plan, scenario.robot, scenario.checks)
    return monitor_check([*shared_monitors(scenario, built, plan), *own])


def run(scenario: WritingScenario, *, plan=None, meshcat=None, end_time: float | None = None,
        on_built=None, extend=None, progress: bool = False, max_steps: int = DEFAULT_MAX_STEPS) -> SimulationResult:
    """Simulate ``scenario`` (validated and resolved, see :func:`~.scenario.load_scenario`) and measure it.

    Args:
        scenario: the run.
        plan: its plan if already made (default: :func:`plan_scenario` here); it must be this
            scenario's (same writing times), else ``ValueError``.
        meshcat: a ``Meshcat`` to draw in, or None.
        end_time: stop early at this simulated time [s] (default: the scenario's end).
        on_built: optional ``f(built)`` called with the :class:`WritingDiagram` before simulating.
        extend: optional ``extend(builder, station, ports)`` to add your own systems
            (see :func:`~.diagram.build_writing_diagram`).
        progress: progress bars while encoding or decoding.
        max_steps: the most events of one kind the run may take (:func:`check_bounds`, checked first).

    Raises:
        UserError: if the run is larger than ``max_steps``.
        DivergenceError: if a check fires or Drake stops (with the check and the simulated time).
    """
    check_bounds(scenario, max_steps=max_steps)
    if scenario.robot.interface != "in_process":
        raise UserError(f"robot.interface={scenario.robot.interface}: the controller runs against a station over "
                        "the bus (cewrite_drake.simulation.bus.run_controller; 'cewrite simulate' does so)")
    if plan is None:
        plan = plan_scenario(scenario, progress=progress)
    check_plan(scenario, plan)
    built = build_writing_diagram(scenario, plan, meshcat=meshcat, extend=extend)
    if on_built is not None:
        on_built(built)
    simulator = start_simulator(built, scenario)
    context = simulator.get_mutable_context()
    t_final = scenario.end_time if end_time is None else min(float(end_time), scenario.end_time)
    check = divergence_check(scenario, built, plan)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    # One BLAS thread: the controllers' small products are slower with a thread pool, more so
    # on a loaded machine.
    with one_blas_thread():
        advance_checked(simulator, t_final, period=scenario.checks.period_s, check=check,
                        rate=scenario.simulator_config.target_realtime_rate)
    return measure(built, scenario, plan, context, wall=time.perf_counter() - wall0, cpu=time.process_time() - cpu0)


def check_plan(scenario: WritingScenario, plan) -> None:
    """Raise ``ValueError`` unless ``plan`` is ``scenario``'s (the same writing times)."""
    t = scenario.timing
    if not (abs(plan.letter.t_start - t.settle_s) < 1e-9 and abs(plan.letter.t_end - t.settle_s - t.writing_s) < 1e-9):
        raise ValueError(
            f"the plan (writing {plan.letter.t_start:g}-{plan.letter.t_end:g} s) is not the scenario's "
            f"(settle {t.settle_s:g} s, writing {t.writing_s:g} s)"
        )


def start_simulator(built: WritingDiagram, scenario: WritingScenario, inputs=None) -> Simulator:
    """A Simulator of ``built`` with the scenario's ``simulator_config`` but its pacing (the caller
    paces, in slices that leave signals handled: :func:`pace`), its Context seeded from the
    simulation seed (:attr:`~.scenario.WritingScenario.simulation_seed`, Drake's
    ``SetRandomContext``), the robot at its initial positions, the diagram's input ports named in
    ``inputs`` (name -> value) fixed, initialized."""
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    simulator.set_target_realtime_rate(0.0)
    context = simulator.get_mutable_context()
    for name, value in (inputs or {}).items():
        built.diagram.GetInputPort(name).FixValue(context, value)
    built.diagram.SetRandomContext(context, RandomGenerator(simulation_seed(scenario)))
    if built.station.set_parameters is not None:  # e.g. the true inertias of a plant that is not its model
        built.station.set_parameters(context)
    built.plant.SetPositions(built.plant.GetMyMutableContextFromRoot(context), built.ports.model, built.ports.q_initial)
    simulator.Initialize()
    return simulator


def measure(built: WritingDiagram, scenario: WritingScenario, plan, context, *, wall: float, cpu: float,
            extra: dict | None = None) -> SimulationResult:
    """The :class:`SimulationResult` of a finished run: its logs and metrics (``extra`` merged
    into the metrics, e.g. the bus's counts), ``wall`` and ``cpu`` the seconds it took."""
    trace = collect_trace(built, context, plan)
    lower, upper = _limits(built.plant, built.ports.model)
    metrics = {"robot": built.driver.name}
    metrics.update(shared_metrics(
        trace, plan.letter, scenario.perturbations, lower=lower, upper=upper, sim_seconds=context.get_time(),
        wall_seconds=wall, cpu_seconds=cpu, coverage_tolerance_m=scenario.checks.coverage_tolerance_m,
    ))
    check_coverage(metrics, plan.letter, scenario.checks, context.get_time())
    for window, p in zip(metrics["perturbations"], scenario.perturbations):
        window.update(built.driver.window_metrics(plan, 0.5 * (p.window[0] + p.window[1])))
    metrics.update(built.driver.metrics(plan, scenario.robot, trace, {**built.info, **metrics}))
    metrics.update(extra or {})
    return SimulationResult(scenario=scenario, plan=plan, trace=trace, metrics=metrics,
                            diagram_dot=graphviz(built.diagram))


def check_coverage(metrics: dict, letter, checks, t: float) -> None:
    """Raise :class:`DivergenceError` (check ``coverage``) at the simulated time ``t`` [s] if the
    run reached the end of the writing and its ink covers less than ``checks.min_coverage`` of
    the reference (``metrics["coverage"]``, within ``checks.coverage_tolerance_m``): a pen that
    stood still or wrote a part of the letter, however well, did not write it."""
    coverage = metrics.get("coverage")
    if t < letter.t_end - 1e-9 or coverage is None or not coverage < checks.min_coverage:
        return
    raise DivergenceError(t, "coverage", (
        f"the ink covers {100 * coverage:.1f} % of the letter within {1e3 * checks.coverage_tolerance_m:g} mm, "
        f"below checks.min_coverage {100 * checks.min_coverage:g} % (tracking RMSE "
        f"{metrics['tracking_rmse_mm']:.3g} mm, contour RMSE {metrics['contour_rmse_mm']:.3g} mm)"))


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
    trace["writing"] = letter.pen_down(t)
    return trace
