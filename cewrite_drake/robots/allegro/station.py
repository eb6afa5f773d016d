"""The Allegro hand in the writing diagram: its models, its controllers and its pen.

:func:`add_models` adds the hand and the writing table, whose paper is where the pen tip of the
grasp touches it, and for ``pen: physical`` the pen body, before the plant is finalized.
:func:`add_systems` adds, after it, the physical pen's systems (:func:`add_physical_systems`) or
for ``pen: virtual`` the named systems ``trajectory`` (Drake's ``TrajectorySource`` of the decoded q(t), a cubic
spline with zero end velocities, and its first two derivatives), ``pd_control`` (Drake's
``InverseDynamicsController``: joint PD with gains kp [1/s^2] and kd [1/s], mass-matrix scaled,
gravity compensated, the spline's acceleration as feedforward), ``effort_limit`` (a
``Saturation`` at the Allegro's torque bound) and ``pen`` (:class:`~.systems.VirtualFramePen`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.primitives import Demultiplexer, DiscreteDerivative, Multiplexer, RandomSource, Saturation
from pydrake.trajectories import PiecewisePolynomial

from ..base import RobotPorts, add_trajectory_source
from .config import AllegroRobot
from .decoding import AllegroPlan
from .grasp import PAD_RADIUS, PEN_COM_S, PEN_LENGTH, PEN_MASS, tripod_geometry
from .kinematics import TRIPOD_TIPS, virtual_frame
from .model import PEN_BODY, RING_JOINTS, add_hand, add_pen, add_table, hand_plant
from .systems import (GraspContacts, ObjectImpedanceController, ObjectImpedanceGains, PadSlip, PenCamera,
                      PhysicalPen, VirtualFramePen)


@dataclass
class AllegroModels:
    """The model instances :func:`add_models` added (``pen`` None for the virtual pen)."""

    hand: object
    table: object
    pen: object | None = None


def add_models(plant, plan: AllegroPlan) -> AllegroModels:
    """Add the hand and the table (paper at the grasp's pen tip) to an unfinalized ``plant``, and
    for the physical pen the pen, a free body resting in the grasp; returns the model instances."""
    hand = plan.hand
    models = AllegroModels(hand=add_hand(plant),
                           table=add_table(plant, X_WT=RigidTransform([*hand.pen_tip0[:2], hand.table_height])))
    if plan.pen == "physical":
        geometry = tripod_geometry(hand.pen_tip0, radius=plan.pen_radius_m)
        models.pen = add_pen(plant, radius=plan.pen_radius_m,
                             X_WPen=RigidTransform(RotationMatrix(geometry.R_WPn), geometry.p_WTip))
    return models


def joint_trajectory(plan: AllegroPlan) -> PiecewisePolynomial:
    """q(t) (n_q rows) on the simulation clock: a cubic spline with zero end velocities through the
    decoded samples (``CubicWithContinuousSecondDerivatives``), held outside the writing time."""
    q = np.asarray(plan.trajectory.q, dtype=float)
    zero = np.zeros(q.shape[1])
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(plan.t, q.T, zero, zero)


def add_systems(builder, plant, scene_graph, models: AllegroModels, plan: AllegroPlan, section: AllegroRobot):
    """Add the robot's systems: :func:`add_physical_systems` or :func:`add_virtual_systems`."""
    if plan.pen == "physical":
        return add_physical_systems(builder, plant, scene_graph, models, plan, section)
    return add_virtual_systems(builder, plant, scene_graph, models, plan, section)


def add_virtual_systems(builder, plant, scene_graph, models: AllegroModels, plan: AllegroPlan, section: AllegroRobot):
    """Add the trajectory source, the PD controller, the torque limit and the virtual pen.

    Returns ``(ports, info)``: the :class:`~cewrite_drake.robots.base.RobotPorts` (logs:
    ``desired_state`` (2 n_q) [rad, rad/s], ``actuation`` (n_q) [N m], ``grasp_distances`` (3) [m]) and the
    facts ``{"pen_length_m": |p_VP|}`` (to draw the virtual pen).
    """
    model = models.hand
    n = plant.num_positions(model)
    # [q; qdot; qddot] from one source: the first 2 n are the desired state, the rest the feedforward.
    desired, a_ref = add_trajectory_source(builder, "trajectory", joint_trajectory(plan), (2 * n, n),
                                           derivative_order=2)
    control = builder.AddNamedSystem(
        "pd_control",
        InverseDynamicsController(plant, np.full(n, section.kp), np.zeros(n), np.full(n, section.kd), True),
    )
    limit = builder.AddNamedSystem(
        "effort_limit", Saturation(np.full(n, -section.effort_limit), np.full(n, section.effort_limit))
    )
    pen = builder.AddNamedSystem("pen", VirtualFramePen(plan.hand.kappa))
    state = plant.get_state_output_port(model)
    builder.Connect(state, control.get_input_port_estimated_state())
    builder.Connect(desired, control.get_input_port_desired_state())
    builder.Connect(a_ref, control.get_input_port_desired_acceleration())
    builder.Connect(control.GetOutputPort("actuation"), limit.get_input_port())
    builder.Connect(limit.get_output_port(), plant.get_actuation_input_port(model))
    builder.Connect(state, pen.state_port)
    # A push on the (virtual) pen reaches the hand through the three fingertips that hold it.
    push_points = []
    for tip in TRIPOD_TIPS:
        frame = plant.GetFrameByName(tip, model)
        push_points.append((frame.body().index(), frame.GetFixedPoseInBodyFrame().translation()))
    ports = RobotPorts(
        model=model, state=state, pen_tip=pen.pen_tip_port, q_initial=np.asarray(plan.trajectory.q[0], dtype=float),
        push_points=push_points, pen_base=pen.pen_base_port,
        logs={"desired_state": desired, "actuation": limit.get_output_port(), "grasp_distances": pen.grasp_port},
    )
    return ports, {"pen_length_m": plan.hand.pen_length}


def _geometries(plant, body):
    return plant.GetCollisionGeometriesForBody(body)


def add_physical_systems(builder, plant, scene_graph, models: AllegroModels, plan: AllegroPlan, section: AllegroRobot):
    """Add the physical pen's systems: ``trajectory`` (the decoded q_ref, qdot_ref), ``gains``
    (K_t, D_t, Drake's ``TrajectorySource``, linear between samples), ``encoders`` (the hand's
    measured joint positions; the plant's velocities are not read), ``velocity_estimate`` (Drake's
    ``DiscreteDerivative`` of the positions at the plant's step), ``object_impedance``
    (:class:`~.systems.ObjectImpedanceController`), ``effort_limit``, ``pen`` (the pen body's tip and
    its pose in the grasp), ``virtual_pen`` (kappa(q), the decoder's pen, for comparison),
    ``grasp_contacts`` (the pads' and the paper's forces on the pen) and ``pad_slip`` (how far the
    pen has slid over each pad).

    Returns ``(ports, info)``: logs ``desired_state`` (32) [q_ref; qdot_ref], ``actuation`` (16) [N m] after the limit,
    ``pad_forces`` (9) commanded [N], ``contact_forces`` (4) [N], ``pen_in_grasp`` (6),
    ``kappa_tip`` (3) [m], ``grasp_distances`` (3) [m], ``pad_slip`` (12) [m]; info: the pen's length, the tool mass.
    """
    hand = plan.hand
    model = models.hand
    n = plant.num_positions(model)
    controller_plant = hand_plant()
    q_ref, v_ref = add_trajectory_source(builder, "trajectory", joint_trajectory(plan), (n, n), derivative_order=1)
    T = len(plan.t)
    gains = PiecewisePolynomial.FirstOrderHold(plan.t, np.hstack([plan.gains.K.reshape(T, 4), plan.gains.D.reshape(T, 4)]).T)
    K, D = add_trajectory_source(builder, "gains", gains, (4, 4))
    state = plant.get_state_output_port(model)
    encoders = builder.AddNamedSystem("encoders", Demultiplexer(output_ports_sizes=[n, n]))
    builder.Connect(state, encoders.get_input_port())
    q_meas = encoders.get_output_port(0)
    velocity = builder.AddNamedSystem("velocity_estimate", DiscreteDerivative(n, plant.time_step(), True))
    builder.Connect(q_meas, velocity.get_input_port())
    geometry = tripod_geometry(hand.pen_tip0, radius=plan.pen_radius_m)
    _, R_V0 = virtual_frame(*hand.fk.tip_positions(hand.q0))
    controller = builder.AddNamedSystem("object_impedance", ObjectImpedanceController(
        controller_plant, TRIPOD_TIPS, X_WPen0=RigidTransform(RotationMatrix(geometry.R_WPn), geometry.p_WTip),
        p_VTip=hand.p_VP, R_V0=R_V0, pad_radius=PAD_RADIUS, pen_mass=PEN_MASS, com_s=PEN_COM_S, q_ring=RING_JOINTS,
        period=plant.time_step(),
        camera_time_constant=section.camera_time_constant_s if section.camera_rate_hz > 0 else 0.0,
        gains=ObjectImpedanceGains(
            pen_force=section.pen_force_N, squeeze=section.squeeze_N, friction=section.friction_design,
            friction_limit=section.friction_limit, friction_target=section.friction_target,
            max_pad_force=section.max_pad_force_N,
            k_rot=section.rotation_stiffness, d_rot=section.rotation_damping, d_normal=section.normal_damping,
            k_posture=section.posture_kp, d_posture=section.posture_kd),
    ))
    for name, port in (("q", q_meas), ("v", velocity.get_output_port()), ("q_ref", q_ref), ("v_ref", v_ref),
                       ("K", K), ("D", D)):
        builder.Connect(port, controller.GetInputPort(name))
    pen_body = plant.GetBodyByName(PEN_BODY, models.pen)
    if section.camera_rate_hz > 0:
        camera = builder.AddNamedSystem("pen_camera", PenCamera(
            pen_body.index(), rate=section.camera_rate_hz, noise_m=section.camera_noise_m,
            X_WPen0=RigidTransform(RotationMatrix(geometry.R_WPn), geometry.p_WTip)))
        noise = builder.AddNamedSystem("pen_camera_noise", RandomSource(RandomDistribution.kGaussian, 6,
                                                                        1.0 / section.camera_rate_hz))
        builder.Connect(noise.get_output_port(), camera.noise_port)
        builder.Connect(plant.get_body_poses_output_port(), camera.GetInputPort("body_poses"))
        builder.Connect(camera.reading_port, controller.GetInputPort("pen_camera"))
    limit = builder.AddNamedSystem(
        "effort_limit", Saturation(np.full(n, -section.effort_limit), np.full(n, section.effort_limit))
    )
    builder.Connect(controller.actuation_port, limit.get_input_port())
    builder.Connect(limit.get_output_port(), plant.get_actuation_input_port(model))
    pen = builder.AddNamedSystem("pen", PhysicalPen(pen_body.index(), hand.fk, n))
    builder.Connect(plant.get_body_poses_output_port(), pen.GetInputPort("body_poses"))
    builder.Connect(state, pen.state_port)
    virtual = builder.AddNamedSystem("virtual_pen", VirtualFramePen(hand.kappa))
    builder.Connect(state, virtual.state_port)
    pads = [plant.GetBodyByName(tip, model) for tip in TRIPOD_TIPS]
    paper = plant.GetBodyByName("table_top", models.table)
    contacts = builder.AddNamedSystem("grasp_contacts", GraspContacts(
        _geometries(plant, pen_body), pen_body.index(), [(_geometries(plant, b), b.index()) for b in pads + [paper]]))
    builder.Connect(plant.get_contact_results_output_port(), contacts.GetInputPort("contact_results"))
    slip = builder.AddNamedSystem("pad_slip", PadSlip(pen_body.index(), [b.index() for b in pads],
                                                      pen_radius=plan.pen_radius_m, period=plant.time_step()))
    builder.Connect(plant.get_body_poses_output_port(), slip.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(), slip.GetInputPort("body_spatial_velocities"))
    desired = builder.AddNamedSystem("desired_state", Multiplexer(input_sizes=[n, n]))
    builder.Connect(q_ref, desired.get_input_port(0))
    builder.Connect(v_ref, desired.get_input_port(1))
    ports = RobotPorts(
        model=model, state=state, pen_tip=pen.pen_tip_port, q_initial=np.asarray(plan.trajectory.q[0], dtype=float),
        push_points=[(pen_body.index(), np.zeros(3))],  # at the writing point, as the KUKA's
        logs={"desired_state": desired.get_output_port(), "actuation": limit.get_output_port(), "pad_forces": controller.pad_forces_port,
              "contact_forces": contacts.forces_port, "pen_in_grasp": pen.pen_in_grasp_port,
              "kappa_tip": virtual.pen_tip_port, "grasp_distances": virtual.grasp_port,
              "pen_estimate": controller.pen_estimate_port, "pad_slip": slip.slip_port},
    )
    return ports, {"pen_length_m": PEN_LENGTH, "tool_mass_kg": plan.tool_mass_kg}
