"""The KUKA in the writing diagram: its models, its controller and its pen, added to a plant.

Models: our iiwa14 with a pen (``models/kuka/iiwa14_pen.urdf``) and a table
(``models/kuka/table.sdf``); the pen tip and the writing surface have collision geometry
(friction from the model files). :func:`add_models` adds them before the plant is finalized;
:func:`add_systems` adds, after it, the named systems ``reference`` (Drake's
``TrajectorySource`` of x_ref, xdot_ref, xddot_ref, K_t, D_t), ``impedance_controller``,
``pen_force_sensor`` (the measured normal force fed back to the controller's force regulator)
and ``pen_trace``, and returns their ports for the simulation layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CalcContactFrictionFromSurfaceProperties, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.trajectories import PiecewisePolynomial

from ...errors import UserError
from ..base import RobotPorts, add_trajectory_source
from ..models import add_welded_model
from .config import KukaRobot
from .plan import SURFACE_Z, TABLE_XY, WritingPlan
from .systems import PEN_BODY, PEN_TIP_FRAME, ImpedanceController, PenForceSensor, PenTrace, R_WPen_desired, p_PenTip

ARM_URL = "package://cewrite_drake/kuka/iiwa14_pen.urdf"
TABLE_URL = "package://cewrite_drake/kuka/table.sdf"
#: A seed posture with the pen pointing down in front of the robot [rad].
Q_SEED = np.array([0.0, 0.55, 0.0, -1.45, 0.0, 1.15, 0.0])
#: How deep the pen tip starts below the surface [m] (the contact is already made at t = 0).
START_PENETRATION = 1e-4


def add_arm(plant) -> object:
    """Add our iiwa14 + pen to ``plant`` with its base welded at the world origin; returns the model instance."""
    return add_welded_model(plant, ARM_URL, "iiwa_link_0")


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
    inspector = scene_graph.model_inspector()

    def surface(body):
        (geometry,) = plant.GetCollisionGeometriesForBody(body)
        return inspector.GetProximityProperties(geometry).GetProperty("material", "coulomb_friction")

    return float(CalcContactFrictionFromSurfaceProperties(surface(pen_body), surface(table_body)).dynamic_friction())


@dataclass
class KukaModels:
    """The model instances :func:`add_models` added."""

    iiwa: object
    table: object


def add_models(plant, plan: WritingPlan | None = None) -> KukaModels:
    """Add the arm with its pen and the table (its frame at ``TABLE_XY``) to an unfinalized ``plant``
    (the same for every plan)."""
    iiwa = add_arm(plant)
    table = add_welded_model(plant, TABLE_URL, "__model__", RigidTransform([TABLE_XY[0], TABLE_XY[1], 0.0]))
    return KukaModels(iiwa=iiwa, table=table)


def reference_trajectory(plan: WritingPlan) -> PiecewisePolynomial:
    """x_ref (2) [m], xdot_ref (2) [m/s], xddot_ref (2) [m/s^2], K (4), D (4) (row-major 2x2,
    N/m and N s/m) stacked (14 rows), linear between the plan's samples and held outside them."""
    T = len(plan.t)
    rows = np.hstack([plan.p_ref, plan.v_ref, plan.a_ref, plan.gains.K.reshape(T, 4), plan.gains.D.reshape(T, 4)])
    return PiecewisePolynomial.FirstOrderHold(plan.t, rows.T)


def add_systems(builder, plant, scene_graph, models: KukaModels, plan: WritingPlan, section: KukaRobot):
    """Add the reference, the impedance controller, the force sensor and the pen trace to a
    diagram whose ``plant`` (finalized) holds :func:`add_models`' models.

    Returns ``(ports, info)``: the :class:`~cewrite_drake.robots.base.RobotPorts` (logs:
    ``contact_force`` (3) [N], ``in_contact`` (1), ``f_normal`` (1) the sensor's reading [N])
    and a dict of facts for the metrics (``friction_coefficient``).
    """
    iiwa = models.iiwa
    pen_body = plant.GetBodyByName(PEN_BODY, iiwa)
    pen = pen_body.index()
    friction = pen_paper_friction(plant, scene_graph, pen_body, plant.GetBodyByName("table_top", models.table))
    controller_plant = make_controller_plant()
    p_start = np.array([plan.p_ref[0, 0], plan.p_ref[0, 1], SURFACE_Z - START_PENETRATION])
    q_start = solve_pen_pose(controller_plant, p_start)

    reference = add_trajectory_source(builder, "reference", reference_trajectory(plan), (2, 2, 2, 4, 4))
    controller = builder.AddNamedSystem(
        "impedance_controller",
        ImpedanceController(
            controller_plant, period=section.controller_period, pen_force=section.pen_force_N, q_nominal=q_start,
            force_kp=section.pen_force_kp, force_ki=section.pen_force_ki, force_i_max=section.pen_force_i_max_N,
        ),
    )
    sensor = builder.AddNamedSystem("pen_force_sensor", PenForceSensor(pen))
    trace = builder.AddNamedSystem("pen_trace", PenTrace(pen))
    for name, port in zip(("x_ref", "xdot_ref", "xddot_ref", "K", "D"), reference):
        builder.Connect(port, controller.GetInputPort(name))
    builder.Connect(plant.get_state_output_port(iiwa), controller.GetInputPort("iiwa.state"))
    builder.Connect(plant.get_contact_results_output_port(), sensor.GetInputPort("contact_results"))
    builder.Connect(sensor.GetOutputPort("f_normal"), controller.GetInputPort("f_normal"))
    builder.Connect(controller.GetOutputPort("iiwa.torque"), plant.get_actuation_input_port(iiwa))
    builder.Connect(plant.get_body_poses_output_port(), trace.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(), trace.GetInputPort("contact_results"))
    ports = RobotPorts(
        model=iiwa, state=plant.get_state_output_port(iiwa), pen_tip=trace.pen_tip_port, q_initial=q_start,
        push_points=[(pen, p_PenTip)],
        logs={"contact_force": trace.contact_force_port, "in_contact": trace.in_contact_port,
              "f_normal": sensor.GetOutputPort("f_normal"), "torque": controller.GetOutputPort("iiwa.torque")},
    )
    return ports, {"friction_coefficient": friction}
