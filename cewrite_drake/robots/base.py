"""What every robot package hands to the simulation layer: its plan and the ports of its systems.

A robot package (``robots/kuka``, ``robots/allegro``) turns its scenario section into a plan
before any diagram is built (encoding, decoding and gains happen there), adds its models to
the plant, and after ``Finalize`` adds its controller and pen systems. The simulation layer
only sees the types below, so that pushes, ink, logs, divergence checks and metrics are
written once for both robots. A robot adds its own physical checks as :class:`Monitor` s (the
runner evaluates them beside the shared ones: finite state, joint limits, pen on the paper).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import Demultiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from ..numerics.frames import WritingPlane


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
    """

    t: np.ndarray
    reference: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray
    plane: WritingPlane
    letter_height_m: float
    source: str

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
    """Handles of one robot inside the writing diagram.

    Attributes:
        model: the robot's model instance in the plant.
        state: output port of the robot's plant state [q (rad); v (rad/s)].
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
    """

    model: object
    state: OutputPort
    pen_tip: OutputPort
    q_initial: np.ndarray
    push_points: list
    logs: dict = field(default_factory=dict)
    log_periods: dict = field(default_factory=dict)
    pen_base: OutputPort | None = None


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
