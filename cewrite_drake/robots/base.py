"""What every robot package hands to the simulation layer: its plan, its station, its controller.

A robot package (``robots/kuka``, ``robots/allegro``) turns its scenario section into a plan
before any diagram is built (encoding, decoding and gains happen there). It then makes two
Diagrams that meet only at named ports, as a real robot and its controller do:

* a **station** (:class:`Station`): the plant, the scene graph, the models, the robot's driver
  and its sensors. Its exported ports follow the port contract (``docs/ports.md``):
  the driver's status ports, named as Drake's drivers name them (``iiwa.position_measured``,
  ``iiwa.velocity_estimated``, ...), the command input (``iiwa.torque``), optional sensors of
  their own (``wrist_ft.force``, ``pen_tracker.pose``), and the simulator's truth under the one
  prefix :data:`TRUTH` (plant state, pen tip, contact forces, scene queries), with the
  simulator's own inputs (pushes, your disturbances) under :data:`SIM`;
* a **controller** Diagram whose inputs are only station ports outside :data:`TRUTH`, named
  alike, and whose outputs include the command.

:func:`connect_by_name` wires them in one process; over LCM the same names meet through the
driver's messages. The simulation layer only sees the types below, so that pushes, ink, logs,
divergence checks and metrics are written once for both robots. A robot adds its own physical
checks as :class:`Monitor` s (the runner evaluates them beside the shared ones: finite state,
joint limits, pen on the paper).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import Demultiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from ..numerics.frames import WritingPlane


#: The prefix of a station's output ports that only a simulator has (never read by a controller).
TRUTH = "truth."
#: The prefix of a station's input ports that only a simulator has (pushes, your disturbances).
SIM = "sim."


@dataclass(frozen=True)
class LetterPlan:
    """The letter as the robot will write it, in the world frame W.

    Attributes:
        t: (T,) simulated time [s] of each reference sample; writing runs from t[0] to t[-1].
        reference: (T, 3) reference pen tip p_WR [m], on the writing plane.
        tangent, normal: (T, 3) unit in-plane directions of the reference's local frame in W.
        plane: the writing plane (paper surface) in W.
        letter_height_m: the letter's height on the paper [m].
        source: a short description of the letter (and of its weights).
        pen_up: the planned pen-up intervals ``((t0, t1), ...)`` [s] inside [t[0], t[-1]]: from a
            lift to the start of the next stroke (a text's transits); () for a single stroke.
    """

    t: np.ndarray
    reference: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray
    plane: WritingPlane
    letter_height_m: float
    source: str
    pen_up: tuple = ()

    def pen_down(self, t) -> np.ndarray:
        """(N,) bool: the times ``t`` (N,) [s] at which the plan writes: inside [t_start, t_end]
        and in no planned pen-up interval (a transit starts with its lift and ends with the next
        stroke's first sample, which writes)."""
        t = np.asarray(t, dtype=float)
        mask = (t >= self.t_start) & (t <= self.t_end)
        for t0, t1 in self.pen_up:
            mask &= ~((t > t0) & (t < t1))
        return mask

    def strokes(self) -> list[tuple[float, float]]:
        """The pen-down intervals ``[(t0, t1), ...]`` [s] between the pen-up ones, in order."""
        edges = [self.t_start] + [v for interval in self.pen_up for v in interval] + [self.t_end]
        return [(float(edges[i]), float(edges[i + 1])) for i in range(0, len(edges), 2)]

    @property
    def t_start(self) -> float:
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        return float(self.t[-1])


@dataclass(frozen=True)
class Monitor:
    """One named physical check of a run, evaluated by the runner every ``checks.period_s``.

    At each check time t the runner evaluates each of ``ports`` in its own system's context and
    calls ``violation(t, *values)``; a message (str) means the check is violated now, None that
    it holds. The check fires (the run stops with a :class:`~cewrite_drake.errors.DivergenceError`
    naming ``name`` and t) once it has been violated at every check for longer than
    ``window_s`` since it last held (0: at the first violation).

    Attributes:
        name: the check's name, e.g. ``pen_depth`` (in the error message and ``DivergenceError.check``).
        ports: an output port of any system in the diagram, or a tuple of them.
        violation: ``violation(t [s], *values) -> str | None``: what is wrong, in a few words with
            the value, its limit and units, e.g. ``"the pen tip is 7.2 mm below the paper (limit 5 mm)"``.
        window_s: how long the violation may last before the check fires [s].
    """

    name: str
    ports: OutputPort | tuple
    violation: Callable
    window_s: float = 0.0

    def __post_init__(self):
        if not isinstance(self.ports, tuple):
            object.__setattr__(self, "ports", (self.ports,))


def no_monitors(ports, plan, section, checks) -> list:
    """A robot with no checks of its own (the runner's shared checks still apply)."""
    return []


@dataclass
class RobotPorts:
    """Handles of one robot inside the writing diagram, for logs, metrics and checks (the simulator's
    truth among them: no controller reads these).

    Attributes:
        model: the robot's model instance in the plant.
        state: output port of the robot's plant state [q (rad); v (rad/s)] (the station's ``truth.state``).
        pen_tip: output port (3) of the pen tip p_WP [m] (the simulated truth, for logs and metrics).
        q_initial: (n_q,) positions the simulation starts from [rad].
        push_points: where a push on the pen is applied: (body index, p_BQ (3,) [m]) pairs; the
            push force is split equally among them.
        logs: further signals to log, name -> output port (each becomes a ``trace.npz`` array).
        log_periods: name -> log period [s] for signals (of ``logs``, or ``pen_tip``) logged
            faster than the scenario's ``log_period_s`` as well; such a signal is logged a
            second time, as the arrays ``<name>_fast`` and ``<name>_fast_time``.
        pen_base: output port (3) of a point on the pen's axis away from the tip [m], for drawing
            a pen that has no geometry; None if the pen is a body of the plant.
        plant: the station's MultibodyPlant (its limits, for the checks).
    """

    model: object
    state: OutputPort
    pen_tip: OutputPort
    q_initial: np.ndarray
    push_points: list
    logs: dict = field(default_factory=dict)
    log_periods: dict = field(default_factory=dict)
    pen_base: OutputPort | None = None
    plant: object = None


@dataclass
class Station:
    """A simulated robot as its driver presents it (see the module doc for the port contract).

    Attributes:
        diagram: the station Diagram (named ``station``).
        plant, scene_graph: its MultibodyPlant (named ``plant``) and SceneGraph, inside ``diagram``
            (for the runner's initial state and the checks' limits; never for a controller).
        model: the robot's model instance in the plant.
        q_initial: (n_q,) positions the simulation starts from [rad].
        push_points: where a push on the pen is applied: (body index, p_BQ (3,) [m]) pairs.
        info: facts for the metrics (e.g. ``friction_coefficient``, ``plant_time_step``).
        set_parameters: ``set_parameters(root_context)`` writes the station's drawn parameters
            (e.g. a plant that is not its model) into a seeded root Context; None: nothing to write.
    """

    diagram: Diagram
    plant: object
    scene_graph: object
    model: object
    q_initial: np.ndarray
    push_points: list
    info: dict = field(default_factory=dict)
    set_parameters: Callable | None = None


def connect_by_name(builder: DiagramBuilder, station: Diagram, controller: Diagram) -> None:
    """Wire ``controller`` to ``station`` in one diagram, port to port of the same name: every
    controller input from the station output so named, every station input that a controller
    output names from that output.

    Raises:
        ValueError: a controller input that names a :data:`TRUTH` port, or that the station lacks.
    """
    for i in range(controller.num_input_ports()):
        name = controller.get_input_port(i).get_name()
        if name.startswith(TRUTH) or not station.HasOutputPort(name):
            raise ValueError(f"the controller's input {name!r} is no driver or sensor port of the station")
        builder.Connect(station.GetOutputPort(name), controller.get_input_port(i))
    for i in range(controller.num_output_ports()):
        name = controller.get_output_port(i).get_name()
        if station.HasInputPort(name):
            builder.Connect(controller.get_output_port(i), station.GetInputPort(name))


def find_subsystem(diagram: Diagram, name: str):
    """The subsystem called ``name`` anywhere inside ``diagram`` (depth first: the station's and
    the controller's systems too), e.g. ``find_subsystem(built.diagram, "impedance_controller")``.

    Raises:
        KeyError: no system of that name.
    """
    for system in diagram.GetSystems():
        if system.get_name() == name:
            return system
        if isinstance(system, Diagram):
            try:
                return find_subsystem(system, name)
            except KeyError:
                pass
    raise KeyError(f"no system named {name!r} in {diagram.get_name()!r}")


def truth_paths(diagram: Diagram, controller, station) -> list[str]:
    """How the ``controller``'s inputs depend on the ``station``'s :data:`TRUTH` outputs inside
    ``diagram``: one ``"<controller input> <- ... <- <station output>"`` line per path (none: the
    controller reads only driver and sensor ports).

    Walks the diagram's connections upstream from every controller input, through every other
    system (any input of a system in between counts, whether it feeds through or is filtered
    into state), until it reaches the station, the controller itself or an unconnected input.
    """
    upstream = diagram.connection_map()  # (system, input index) -> (system, output index)
    found = []

    def walk(system, index, path, seen):
        source = upstream.get((system, index))
        if source is None:
            return
        other, out = source
        name = other.get_output_port(out).get_name()
        if other is station:
            if name.startswith(TRUTH):
                found.append(" <- ".join(path + [f"station.{name}"]))
            return
        if other is controller or other in seen:
            return
        for i in range(other.num_input_ports()):
            walk(other, other.get_input_port(i).get_index(),
                 path + [f"{other.get_name()}.{other.get_input_port(i).get_name()}"], seen | {other})

    for i in range(controller.num_input_ports()):
        port = controller.get_input_port(i)
        walk(controller, port.get_index(), [f"controller.{port.get_name()}"], frozenset())
    return found


def add_trajectory_source(builder: DiagramBuilder, name: str, trajectory: PiecewisePolynomial, sizes,
                          *, derivative_order: int = 0) -> list[OutputPort]:
    """Drake's ``TrajectorySource`` of ``trajectory`` split by a ``Demultiplexer`` into ports of ``sizes``.

    With ``derivative_order`` k the source outputs the value and its first k derivatives
    stacked, held (value) and zero (derivatives) outside the trajectory's time span; ``sizes``
    must add up to ``rows * (k + 1)``. Returns the demultiplexer's output ports in order.
    """
    source = builder.AddNamedSystem(
        name, TrajectorySource(trajectory, output_derivative_order=derivative_order, zero_derivatives_beyond_limits=True)
    )
    split = builder.AddNamedSystem(f"{name}_split", Demultiplexer(output_ports_sizes=[int(s) for s in sizes]))
    builder.Connect(source.get_output_port(), split.get_input_port())
    return [split.get_output_port(i) for i in range(len(sizes))]
