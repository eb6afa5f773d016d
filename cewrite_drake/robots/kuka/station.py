"""The KUKA in the writing diagram: its models, its controller and its pen, added to a plant.

Models: our iiwa14 with a pen (``models/kuka/iiwa14_pen.urdf``) and a table
(``models/kuka/table.sdf``); the pen tip and the writing surface have collision geometry
(friction from the model files). :func:`add_models` adds them before the plant is finalized;
:func:`add_systems` adds, after it, the named systems ``reference`` (Drake's
``TrajectorySource`` of x_ref, xdot_ref, xddot_ref, K_t, D_t), ``impedance_controller``,
the sensors (joint encoders, a wrist force/torque sensor), the state estimator and ``pen_trace``,
and returns their ports for the simulation layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CalcContactFrictionFromSurfaceProperties, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable
from pydrake.systems.primitives import DiscreteTimeDelay, LinearSystem, RandomSource
from pydrake.trajectories import PiecewisePolynomial

from ...errors import UserError
from ..base import RobotPorts, add_trajectory_source
from ..models import add_welded_model
from .config import KukaRobot
from .plan import SURFACE_Z, TABLE_XY, WritingPlan
from .sensing import JointEncoders, WristForceSensor, finite_difference_estimator, joint_kalman_design, kalman_estimator
from .systems import PEN_BODY, PEN_TIP_FRAME, ImpedanceController, PenTrace, R_WPen_desired, p_PenTip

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


#: Sampling interval of the F/T bias source [s]: longer than any run, so one draw per run.
BIAS_HOLD_S = 1e9


def pen_weld(plant, pen_body):
    """The weld joint that holds the pen (the pen its child body)."""
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        if joint.child_body().index() == pen_body.index():
            return joint
    raise ValueError("the pen is held by no joint")


def model_context(controller_plant, mass_error: float):
    """A context of the controller plant whose link masses are (1 + ``mass_error``) times the model's."""
    context = controller_plant.CreateDefaultContext()
    if mass_error:
        for i in range(1, controller_plant.num_bodies()):  # every body but the world
            body = controller_plant.get_body(BodyIndex(i))
            if body.default_mass() > 0:
                body.SetMass(context, body.default_mass() * (1.0 + mass_error))
    return context


def add_systems(builder, plant, scene_graph, models: KukaModels, plan: WritingPlan, section: KukaRobot):
    """Add the reference, the sensors, the estimator, the impedance controller and the pen trace
    to a diagram whose ``plant`` (finalized) holds :func:`add_models`' models.

    Named systems: ``reference`` (Drake's ``TrajectorySource``), ``joint_encoders`` (with its
    ``encoder_noise`` ``RandomSource``), ``wrist_sensor`` (``ft_noise``, ``ft_bias`` sources) and
    its low-pass ``wrist_lowpass`` (Drake's discrete ``LinearSystem``; ``wrist_last_reading`` its
    last tick's output, for the logs), ``state_estimator``
    (finite_difference / kalman, a Diagram of Drake's C++ systems; ``perfect`` wires the plant's
    state), ``impedance_controller``, ``actuation_delay`` (Drake's ``DiscreteTimeDelay``, with a
    delay; with the Kalman filter also ``model_acceleration_delay``), ``pen_trace``.

    Returns ``(ports, info)``: the :class:`~cewrite_drake.robots.base.RobotPorts` (logs:
    ``contact_force`` (3) [N], ``in_contact`` (1), ``f_W`` (3) the wrist sensor's reading of the last tick [N],
    ``torque`` (7) [N m], ``impedance_force`` (2) [N], ``state_estimate`` (14)) and a dict of facts
    for the metrics (``friction_coefficient``, ``controller_period``, ``plant_time_step``).
    The logged ``state_estimate`` is the estimator's ``last_estimate`` (the one of its last tick).

    Raises:
        UserError: an actuation delay that is not a multiple of the plant's step.
    """
    iiwa = models.iiwa
    n = plant.num_positions(iiwa)
    pen_body = plant.GetBodyByName(PEN_BODY, iiwa)
    pen = pen_body.index()
    friction = pen_paper_friction(plant, scene_graph, pen_body, plant.GetBodyByName("table_top", models.table))
    controller_plant = make_controller_plant()
    context_model = model_context(controller_plant, section.model_mass_error)
    p_start = np.array([plan.p_ref[0, 0], plan.p_ref[0, 1], SURFACE_Z - START_PENETRATION])
    q_start = solve_pen_pose(controller_plant, p_start)
    period = section.controller_period
    sensors = section.sensors

    reference = add_trajectory_source(builder, "reference", reference_trajectory(plan), (2, 2, 2, 4, 4))
    controller = builder.AddNamedSystem(
        "impedance_controller",
        ImpedanceController(
            controller_plant, period=period, pen_force=section.pen_force_N, q_nominal=q_start,
            force_kp=section.pen_force_kp, force_ki=section.pen_force_ki, force_i_max=section.pen_force_i_max_N,
            model_context=context_model,
        ),
    )
    for name, port in zip(("x_ref", "xdot_ref", "xddot_ref", "K", "D"), reference):
        builder.Connect(port, controller.GetInputPort(name))

    # Encoders: positions only, seeded noise (Drake's RandomSource), quantised.
    encoders = builder.AddNamedSystem(
        "joint_encoders", JointEncoders(n, noise_std=sensors.encoder_noise_rad, step=sensors.encoder_step_rad))
    encoder_noise = builder.AddNamedSystem("encoder_noise", RandomSource(RandomDistribution.kGaussian, n, period))
    builder.Connect(plant.get_state_output_port(iiwa), encoders.GetInputPort("state"))
    builder.Connect(encoder_noise.get_output_port(), encoders.GetInputPort("noise"))

    # Wrist F/T sensor: the weld's reaction force, noise, a per-run bias, a first-order low-pass
    # y_k = a y_{k-1} + (1 - a) u_k that includes this tick's sample (its state y_{k-1} starts at
    # the set force: the pen starts pressed on the paper). The logs read its twin without the
    # feedthrough, whose output is the reading of the last tick (the sensor runs at ticks only).
    weld = pen_weld(plant, pen_body)
    wrist = builder.AddNamedSystem("wrist_sensor", WristForceSensor(
        weld.index(), pen, weld.frame_on_child().GetFixedPoseInBodyFrame(),
        pen_mass=pen_body.default_mass(), gravity_W=plant.gravity_field().gravity_vector(),
        noise_std=sensors.ft_noise_N, bias_std=sensors.ft_bias_N))
    ft_noise = builder.AddNamedSystem("ft_noise", RandomSource(RandomDistribution.kGaussian, 3, period))
    ft_bias = builder.AddNamedSystem("ft_bias", RandomSource(RandomDistribution.kGaussian, 3, BIAS_HOLD_S))
    a = float(np.exp(-2.0 * np.pi * sensors.ft_cutoff_hz * period))
    lowpass, last_reading = (
        LinearSystem(a * np.eye(3), (1.0 - a) * np.eye(3), C * np.eye(3), D * np.eye(3), period)
        for C, D in ((a, 1.0 - a), (1.0, 0.0)))
    for system in (lowpass, last_reading):
        system.configure_default_state([0.0, 0.0, section.pen_force_N])
    lowpass = builder.AddNamedSystem("wrist_lowpass", lowpass)
    last_reading = builder.AddNamedSystem("wrist_last_reading", last_reading)
    builder.Connect(plant.get_reaction_forces_output_port(), wrist.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_body_poses_output_port(), wrist.GetInputPort("body_poses"))
    builder.Connect(ft_noise.get_output_port(), wrist.GetInputPort("noise"))
    builder.Connect(ft_bias.get_output_port(), wrist.GetInputPort("bias"))
    builder.Connect(wrist.GetOutputPort("f_W"), lowpass.get_input_port())
    builder.Connect(wrist.GetOutputPort("f_W"), last_reading.get_input_port())
    f_W = lowpass.get_output_port()
    builder.Connect(f_W, controller.GetInputPort("f_W"))

    # The applied torque: the controller's, after the actuation delay (and the model acceleration
    # the Kalman filter predicts with, after the same delay: the one of the torque applied).
    torque = controller.GetOutputPort("iiwa.torque")
    accel = controller.GetOutputPort("model_acceleration")
    if section.actuation_delay_s > 0:
        h = plant.time_step()
        steps = int(round(section.actuation_delay_s / h))
        if section.actuation_delay_s >= plan.t[-1]:
            raise UserError(f"robot.actuation_delay_s ({section.actuation_delay_s:g} s) is longer than the run "
                            f"until the end of the writing ({plan.t[-1]:g} s)")
        if steps < 1 or abs(steps * h - section.actuation_delay_s) > 1e-9:
            raise UserError(f"robot.actuation_delay_s ({section.actuation_delay_s:g} s) must be a multiple of "
                            f"the plant's time step ({h:g} s)")
        delay = builder.AddNamedSystem("actuation_delay", DiscreteTimeDelay(h, steps, n))
        builder.Connect(torque, delay.get_input_port())
        torque = delay.get_output_port()
        if section.estimator == "kalman":
            accel_delay = builder.AddNamedSystem("model_acceleration_delay", DiscreteTimeDelay(h, steps, n))
            builder.Connect(accel, accel_delay.get_input_port())
            accel = accel_delay.get_output_port()
    builder.Connect(torque, plant.get_actuation_input_port(iiwa))

    # What the controller acts on.
    if section.estimator == "perfect":
        estimate = plant.get_state_output_port(iiwa)
    else:
        if section.estimator == "finite_difference":
            estimator = finite_difference_estimator(n, period=period, q_initial=q_start)
        else:
            design = joint_kalman_design(period, noise_std=sensors.encoder_noise_rad, step=sensors.encoder_step_rad,
                                         bandwidth_hz=section.estimator_bandwidth_hz)
            estimator = kalman_estimator(n, design, q_initial=q_start)
        estimator = builder.AddSystem(estimator)
        builder.Connect(encoders.GetOutputPort("q_measured"), estimator.GetInputPort("q_measured"))
        if section.estimator == "kalman":
            builder.Connect(accel, estimator.GetInputPort("model_acceleration"))
        estimate = estimator.GetOutputPort("state_estimate")
    builder.Connect(estimate, controller.GetInputPort("iiwa.state"))
    logged_estimate = estimate if section.estimator == "perfect" else estimator.GetOutputPort("last_estimate")

    trace = builder.AddNamedSystem("pen_trace", PenTrace(pen))
    builder.Connect(plant.get_body_poses_output_port(), trace.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(), trace.GetInputPort("contact_results"))
    ports = RobotPorts(
        model=iiwa, state=plant.get_state_output_port(iiwa), pen_tip=trace.pen_tip_port, q_initial=q_start,
        push_points=[(pen, p_PenTip)],
        logs={"contact_force": trace.contact_force_port, "in_contact": trace.in_contact_port,
              "f_W": last_reading.get_output_port(), "torque": controller.GetOutputPort("iiwa.torque"),
              "impedance_force": controller.GetOutputPort("impedance_force"), "state_estimate": logged_estimate},
        log_periods={"impedance_force": period},
    )
    info = {"friction_coefficient": friction, "controller_period": period, "plant_time_step": plant.time_step()}
    return ports, info
