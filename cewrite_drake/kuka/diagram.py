"""The KUKA writing diagram: one builder function.

Plant: our iiwa14 with a pen (``models/kuka/iiwa14_pen.urdf``) and a table
(``models/kuka/table.sdf``), a discrete MultibodyPlant with point contact between the pen tip and
the writing surface (friction from the model files), and a SceneGraph. Systems (each named):
``reference``, ``impedance_controller``, ``pen_force_sensor`` (the measured normal force fed
back to the controller's force regulator), ``perturbations``, ``pen_trace``, ``pen_trace_log``,
``push_log``, and, with a Meshcat, its visualizer and ``ink``.

:func:`build_kuka_writing_diagram` is the one builder: it takes a :class:`KukaScenario`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from ..errors import UserError
from ..resources import add_package
from .plan import SURFACE_Z, TABLE_XY, WritingPlan, plan_scenario
from .scenario import KukaScenario
from .systems import (
    PEN_BODY, PEN_TIP_FRAME, ImpedanceController, InkDrawer, PenForceSensor, PenTrace, PerturbationInjector,
    R_WPen_desired, ReferenceSource,
)

ARM_URL = "package://cewrite_drake/kuka/iiwa14_pen.urdf"
TABLE_URL = "package://cewrite_drake/kuka/table.sdf"
#: A seed posture with the pen pointing down in front of the robot [rad].
Q_SEED = np.array([0.0, 0.55, 0.0, -1.45, 0.0, 1.15, 0.0])
#: How deep the pen tip starts below the surface [m] (the contact is already made at t = 0).
START_PENETRATION = 1e-4


def add_arm(plant) -> object:
    """Add our iiwa14 + pen to ``plant`` with its base welded at the world origin; returns the model instance."""
    parser = Parser(plant)
    add_package(parser)
    (iiwa,) = parser.AddModels(url=ARM_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", iiwa))
    return iiwa


def make_controller_plant() -> MultibodyPlant:
    """The arm with its pen and nothing else (no table, no contact), finalized: the controller's model."""
    plant = MultibodyPlant(time_step=0.0)
    add_arm(plant)
    plant.Finalize()
    return plant


def solve_pen_pose(plant, p_WP, q_seed=Q_SEED, *, iterations: int = 200, tol: float = 1e-10) -> np.ndarray:
    """Joint positions (7,) putting the pen tip at ``p_WP`` (3,) [m] with the pen pointing down.

    Damped least squares on the 6-D error (orientation axis-angle, position) of the pen tip frame,
    from ``q_seed``, respecting the joint limits. Raises :class:`UserError` if it does not converge.
    """
    ctx = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(PEN_TIP_FRAME)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    q = np.array(q_seed, dtype=float)
    err = np.inf
    for _ in range(iterations):
        plant.SetPositions(ctx, q)
        X_WP = frame.CalcPoseInWorld(ctx)
        aa = R_WPen_desired.multiply(X_WP.rotation().inverse()).ToAngleAxis()
        e = np.concatenate([aa.angle() * aa.axis(), np.asarray(p_WP) - X_WP.translation()])
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        J = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kQDot, frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), e)
        dq += 0.05 * (np.eye(7) - np.linalg.pinv(J) @ J) @ (q_seed - q)
        q = np.clip(q + dq, lo + 1e-3, hi - 1e-3)
    if err > 1e-6:
        raise UserError(f"no arm configuration puts the pen at {np.round(p_WP, 3).tolist()} (error {err:.2e})")
    return q


def pen_paper_friction(plant, scene_graph, pen_body, table_body) -> float:
    """Dynamic friction coefficient Drake uses between the pen tip and the table (from the model files)."""
    from pydrake.multibody.plant import CalcContactFrictionFromSurfaceProperties

    inspector = scene_graph.model_inspector()

    def surface(body):
        (geometry,) = plant.GetCollisionGeometriesForBody(body)
        return inspector.GetProximityProperties(geometry).GetProperty("material", "coulomb_friction")

    return float(CalcContactFrictionFromSurfaceProperties(surface(pen_body), surface(table_body)).dynamic_friction())


@dataclass
class KukaWritingDiagram:
    """The built diagram and the handles ``simulate`` needs."""

    diagram: object
    plan: WritingPlan
    plant: MultibodyPlant
    controller_plant: MultibodyPlant
    iiwa: object
    q_start: np.ndarray
    trace_log: object
    push_log: object
    visualizer: object | None
    friction: float


def build_kuka_writing_diagram(
    *, scenario: KukaScenario, plan: WritingPlan | None = None, meshcat=None,
) -> KukaWritingDiagram:
    """Build the writing diagram of ``scenario`` (artifact paths already resolved).

    Args:
        scenario: the run: letter, gains, pen force and its regulator gains, perturbations, time
            step, controller and log periods, seed.
        plan: the scenario's writing plan if it is already made (``plan_scenario(scenario)``,
            e.g. to report a bad letter before a Meshcat opens); by default it is made here.
            It must belong to ``scenario`` (same writing times).
        meshcat: a ``Meshcat`` to visualise in (and draw the ink), or None.

    Exported ports: ``iiwa.state`` (14), ``iiwa.torque`` (7), ``pen.trace`` (7: p_WP, f_contact, touching),
    ``pen.push`` (3: the applied push [N]), ``pen.f_normal`` (1: the measured normal force [N]).
    """
    if plan is None:
        plan = plan_scenario(scenario)
    elif not (np.isclose(plan.t_start, scenario.settle_s)
              and np.isclose(plan.t_end - plan.t_start, scenario.writing_duration_s)):
        raise ValueError(
            f"the plan (writing {plan.t_start:g}-{plan.t_end:g} s) is not the scenario's "
            f"(settle {scenario.settle_s:g} s, writing {scenario.writing_duration_s:g} s)"
        )
    time_step, log_period = scenario.time_step, scenario.log_period
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(time_step=time_step, contact_model="point", discrete_contact_approximation="lagged")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    plant.set_name("plant")
    iiwa = add_arm(plant)
    parser = Parser(plant)
    add_package(parser)
    (table,) = parser.AddModels(url=TABLE_URL)
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName("__model__", table), RigidTransform([TABLE_XY[0], TABLE_XY[1], 0.0])
    )
    plant.Finalize()
    pen = plant.GetBodyByName(PEN_BODY, iiwa).index()
    friction = pen_paper_friction(plant, scene_graph, plant.GetBodyByName(PEN_BODY, iiwa), plant.GetBodyByName("table_top", table))

    controller_plant = make_controller_plant()
    p_start = np.array([plan.p_ref[0, 0], plan.p_ref[0, 1], SURFACE_Z - START_PENETRATION])
    q_start = solve_pen_pose(controller_plant, p_start)

    reference = builder.AddNamedSystem("reference", ReferenceSource(plan))
    controller = builder.AddNamedSystem(
        "impedance_controller",
        ImpedanceController(
            controller_plant, period=scenario.controller_period, pen_force=scenario.pen_force_N, q_nominal=q_start,
            force_kp=scenario.pen_force_kp, force_ki=scenario.pen_force_ki, force_i_max=scenario.pen_force_i_max_N,
        ),
    )
    pushes = builder.AddNamedSystem(
        "perturbations", PerturbationInjector(plan, list(scenario.perturbations), pen_body_index=pen, seed=scenario.seed)
    )
    sensor = builder.AddNamedSystem("pen_force_sensor", PenForceSensor(pen))
    trace = builder.AddNamedSystem("pen_trace", PenTrace(pen))
    for name in ("x_ref", "xdot_ref", "xddot_ref", "K", "D"):
        builder.Connect(reference.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(plant.get_state_output_port(iiwa), controller.GetInputPort("iiwa.state"))
    builder.Connect(plant.get_contact_results_output_port(), sensor.GetInputPort("contact_results"))
    builder.Connect(sensor.GetOutputPort("f_normal"), controller.GetInputPort("f_normal"))
    builder.Connect(controller.GetOutputPort("iiwa.torque"), plant.get_actuation_input_port(iiwa))
    builder.Connect(pushes.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    builder.Connect(plant.get_body_poses_output_port(), trace.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(), trace.GetInputPort("contact_results"))
    trace_log = LogVectorOutput(trace.GetOutputPort("trace"), builder, log_period)
    trace_log.set_name("pen_trace_log")
    push_log = LogVectorOutput(pushes.GetOutputPort("force"), builder, log_period)
    push_log.set_name("push_log")

    builder.ExportOutput(plant.get_state_output_port(iiwa), "iiwa.state")
    builder.ExportOutput(controller.GetOutputPort("iiwa.torque"), "iiwa.torque")
    builder.ExportOutput(trace.GetOutputPort("trace"), "pen.trace")
    builder.ExportOutput(pushes.GetOutputPort("force"), "pen.push")
    builder.ExportOutput(sensor.GetOutputPort("f_normal"), "pen.f_normal")

    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams())
        ink = builder.AddNamedSystem("ink", InkDrawer(meshcat))
        builder.Connect(trace.GetOutputPort("trace"), ink.GetInputPort("trace"))
    diagram = builder.Build()
    diagram.set_name("kuka_writing")
    return KukaWritingDiagram(
        diagram=diagram, plan=plan, plant=plant, controller_plant=controller_plant, iiwa=iiwa, q_start=q_start,
        trace_log=trace_log, push_log=push_log, visualizer=visualizer, friction=friction,
    )
