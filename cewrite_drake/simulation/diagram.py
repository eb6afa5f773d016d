"""The one builder of the writing diagram, for either robot.

:func:`build_writing_diagram` asks the robot package (dispatched on the type of
``scenario.robot``) for its station (the plant from the scenario's ``MultibodyPlantConfig``,
the models, the driver and sensors) and its controller, wires them port to port by name
(:func:`~cewrite_drake.robots.base.connect_by_name`, as they would meet on a real robot's
bus), then adds what both robots share, reading only the station's ``truth.`` ports and the
controller's outputs: the ``perturbations`` injector
(with a ``RandomSource`` per gaussian push), the loggers (``<name>_log``, Drake's
``VectorLogSink``), and with a Meshcat its visualizer and the ``ink``. Builders build: the plan
(encoding, decoding, gains) is made before, by :func:`cewrite_drake.simulation.runner.plan_scenario`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from pydrake.common import RandomDistribution
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import RandomSource, VectorLogSink

from ..robots.base import SIM, RobotPorts, Station, connect_by_name
from .robots import RobotDriver, driver_for
from .scenario import WritingScenario
from .systems import InkTrace, PerturbationInjector

#: Where Drake's Graphviz text names a system by its id (a process-wide counter): the graph, its
#: clusters and its nodes (``s<id>``, ``s<id>in``, ``s<id>out``, ``s<id>:y0`` in an edge).
_SYSTEM_ID = re.compile(r"(?<![A-Za-z0-9_])(digraph _|cluster|clusters|s)(\d+)(?=diagram\b|subsystems\b|out\b|in\b|\b)")


def graphviz(diagram, max_depth: int = 1) -> str:
    """``diagram``'s Graphviz source (Drake's ``GetGraphvizString``) made the same for the same
    diagram in any process: the system ids (a counter of every system the process ever made)
    renumbered 0, 1, ... in the order the text declares them, and each block of edges (listed in
    the order of their systems' addresses) sorted."""
    text = diagram.GetGraphvizString(max_depth=max_depth)
    order: dict[str, int] = {}
    for m in _SYSTEM_ID.finditer(text):
        order.setdefault(m.group(2), len(order))
    text = _SYSTEM_ID.sub(lambda m: f"{m.group(1)}{order[m.group(2)]}", text)
    lines, out, edges = text.splitlines(), [], []
    for line in lines:
        if "->" in line:
            edges.append(line)
            continue
        out.extend(sorted(edges))
        edges = []
        out.append(line)
    out.extend(sorted(edges))
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


#: The ink dots' radius relative to the letter's height (0.6 mm on the hand's 20 mm letter).
INK_DOT_FRACTION = 0.03


def simulation_seed(scenario: WritingScenario) -> int:
    """The seed of a run's simulated world: the station's per-run draws (a plant or hand that is
    not its model) and, through ``SetRandomContext``, its in-diagram noise (the scenario's
    ``simulation_seed``: ``seeds.simulation``, else ``random_seed``)."""
    return int(scenario.simulation_seed)


@dataclass
class WritingDiagram:
    """The built diagram and the handles the runner needs.

    Attributes:
        diagram: the Diagram; exported outputs ``robot.state``, ``pen.tip`` (3) [m], ``pen.push`` (3) [N].
        station: the robot's :class:`~cewrite_drake.robots.base.Station` (its Diagram is the
            subsystem ``station``); controller: the controller Diagram (subsystem ``controller``),
            or None for the station alone.
        plant, scene_graph: the station's MultibodyPlant (named ``plant``) and its SceneGraph.
        ports: the robot's :class:`~cewrite_drake.robots.base.RobotPorts`.
        loggers: name -> VectorLogSink (``state``, ``pen_tip``, ``push`` and the robot's logs;
            ``<name>_fast`` for the robot's ``log_periods``).
        visualizer: the MeshcatVisualizer, or None.
        info: the robot's facts for its metrics.
        driver: the robot's driver.
    """

    diagram: object
    station: Station
    controller: object
    plant: object
    scene_graph: object
    ports: RobotPorts
    loggers: dict
    visualizer: object | None
    info: dict
    driver: RobotDriver


def build_writing_diagram(scenario: WritingScenario, plan, *, meshcat=None, extend=None,
                          with_controller: bool = True) -> WritingDiagram:
    """Build the writing diagram of a (validated, resolved) ``scenario`` for its ``plan``.

    Args:
        scenario: the run.
        plan: the robot's plan for it (``plan_scenario(scenario)``).
        meshcat: a ``Meshcat`` to visualise in (and draw the ink), or None.
        extend: optional ``extend(builder, station, ports)`` called just before ``Build``, to add
            your own systems (e.g. a disturbance on the station's still free
            ``sim.applied_generalized_force`` input); ``station`` is the station Diagram,
            ``ports`` the robot's :class:`RobotPorts`.
        with_controller: False: the station alone (for ``cewrite station``), its command inputs
            (e.g. ``iiwa.torque``) exported as the diagram's inputs of the same names, for the
            bus to fill; the controller's logs are then absent.
    """
    driver = driver_for(scenario.robot)
    letter = plan.letter
    builder = DiagramBuilder()
    station = driver.make_station(scenario.plant_config, plan, scenario.robot, seed=simulation_seed(scenario))
    builder.AddSystem(station.diagram)
    controller = None
    if with_controller:
        controller = builder.AddSystem(
            driver.make_controller(plan, scenario.robot, delay_step_s=scenario.plant_config.time_step))
        connect_by_name(builder, station.diagram, controller)
    else:
        for i in range(station.diagram.num_input_ports()):
            port = station.diagram.get_input_port(i)
            if not port.get_name().startswith(SIM):
                builder.ExportInput(port, port.get_name())
    plant, scene_graph, info = station.plant, station.scene_graph, station.info
    ports = driver.ports(station, controller)

    pushes = builder.AddNamedSystem(
        "perturbations",
        PerturbationInjector(scenario.perturbations, t=letter.t, tangent=letter.tangent, normal=letter.normal,
                             points=ports.push_points),
    )
    builder.Connect(pushes.GetOutputPort("spatial_forces"), station.diagram.GetInputPort("sim.applied_spatial_force"))
    gaussian = [p for p in scenario.perturbations if p.profile == "gaussian"]
    for i, (p, port) in enumerate(zip(gaussian, pushes.noise_ports())):
        noise = builder.AddNamedSystem(f"push_noise_{i}", RandomSource(RandomDistribution.kGaussian, 1, p.hold_s))
        builder.Connect(noise.get_output_port(), port)

    signals = {"state": ports.state, "pen_tip": ports.pen_tip, "push": pushes.GetOutputPort("force"), **ports.logs}
    loggers = {}
    for name, port in signals.items():
        logger = builder.AddNamedSystem(f"{name}_log", VectorLogSink(port.size(), scenario.log_period_s))
        builder.Connect(port, logger.get_input_port())
        loggers[name] = logger
    for name, period in ports.log_periods.items():  # the fast logs (e.g. the controller's force at its rate)
        logger = builder.AddNamedSystem(f"{name}_fast_log", VectorLogSink(signals[name].size(), float(period)))
        builder.Connect(signals[name], logger.get_input_port())
        loggers[f"{name}_fast"] = logger

    visualizer = None
    if meshcat is not None:
        period = scenario.recording.publish_period_s
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, station.diagram.GetOutputPort("truth.query_object"), meshcat,
            MeshcatVisualizerParams(publish_period=period)
        )
        visualizer.set_name("meshcat_visualizer")
        ink = builder.AddNamedSystem(
            "ink",
            InkTrace(meshcat, plane=letter.plane, period=period, dot_radius=INK_DOT_FRACTION * letter.letter_height_m,
                     pen_length=info.get("pen_length_m") if ports.pen_base is not None else None),
        )
        builder.Connect(ports.pen_tip, ink.pen_tip_port)
        if ink.pen_base_port is not None:
            builder.Connect(ports.pen_base, ink.pen_base_port)

    if extend is not None:
        extend(builder, station.diagram, ports)
    builder.ExportOutput(ports.state, "robot.state")
    builder.ExportOutput(ports.pen_tip, "pen.tip")
    builder.ExportOutput(pushes.GetOutputPort("force"), "pen.push")
    diagram = builder.Build()
    diagram.set_name(f"{driver.name}_writing")
    return WritingDiagram(diagram=diagram, station=station, controller=controller, plant=plant,
                          scene_graph=scene_graph, ports=ports, loggers=loggers, visualizer=visualizer, info=info,
                          driver=driver)
