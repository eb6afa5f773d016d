"""The Allegro station: the simulated right hand over its writing table, as its driver presents it.

:func:`make_station` builds a Diagram (named ``station``) with the plant, the scene graph, the
hand and the table (whose paper is where the grasp's pen tip touches it), for ``pen: physical``
the pen body, the hand's driver and its sensors. It exports what a real Allegro's driver gives
(``lcmt_allegro_status``), the pen tracker as a sensor of its own, and the simulator's truth
under ``truth.`` (the port contract, ``docs/ports.md``):

============================== ===== ==========================================================
port                            size  meaning
============================== ===== ==========================================================
``allegro.torque`` (input)       16   the joint torque command [N m]
``allegro.position_measured``    16   the joint encoders [rad] (with ``encoder_noise_rad`` / ``encoder_resolution_rad``: noisy, in steps)
``allegro.velocity_estimated``   16   the driver's difference of the encoders at the plant's step [rad/s]
``allegro.torque_commanded``     16   the command after the hand's torque limit [N m]
``pen_tracker.pose``              7   (physical pen, camera on) the newest delivered frame: its capture time [s] (-1: none yet), the tracked tip [m] and unit axis
``sim.applied_spatial_force``         the plant's input: pushes (simulation only)
``sim.applied_generalized_force`` 16  the plant's input: your disturbances (simulation only)
``truth.state``                  32   the plant's [q; v] of the hand
``truth.pen_tip``                 3   the pen's writing point [m] (the pen body's, or kappa(q) for the virtual pen)
``truth.pen_base``                3   (virtual pen) a point up its axis, to draw it [m]
``truth.grasp_distances``         3   the fingertips' pairwise distances [m]
``truth.kappa_tip``               3   (physical) the decoder's pen kappa(q) at the true q [m]
``truth.pen_in_grasp``            6   (physical) the pen tip and axis in the pads' virtual frame
``truth.contact_forces``          4   (physical) the pads' and the paper's normal forces on the pen [N]
``truth.pad_slip``               12   (physical) how far the pen slid over each pad [m]
``truth.body_poses``, ``truth.contact_results``, ``truth.query_object``: the plant's and scene graph's
============================== ===== ==========================================================

The hand's torque interface has no gravity compensation of its own (the Allegro's CAN torque
command is the motor torque): the controller compensates gravity from its model. The driver
clips the command at the hand's torque bound (``effort_limit``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.geometry import CollisionFilterDeclaration
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (Adder, Demultiplexer, DiscreteDerivative, Gain, Multiplexer, RandomSource,
                                        Saturation)

from ..base import Station
from ..plant_errors import JointFriction, stable_smoothing_velocity
from ..sensors import JointEncoders
from .config import AllegroRobot
from .decoding import AllegroPlan
from .grasp import PEN_LENGTH, tripod_geometry
from .kinematics import TRIPOD_TIPS
from .hand_errors import HandErrors, PenTracker, draw_hand_errors
from .model import PEN_BODY, add_hand, add_pen, add_table, set_contact
from .systems import GraspContacts, PadSlip, PhysicalPen, VirtualFramePen


@dataclass
class AllegroModels:
    """The model instances :func:`add_models` added (``pen`` None for the virtual pen)."""

    hand: object
    table: object
    pen: object | None = None


def pen_spawn_pose(plan: AllegroPlan, offset_m: float = 0.0) -> RigidTransform:
    """X_WPen of the grasp the plan is made for (the pen's tip at the grasp's tip, its axis
    tilted), moved ``offset_m`` [m] up its axis."""
    geometry = tripod_geometry(plan.hand.pen_tip0, radius=plan.pen_radius_m)
    return RigidTransform(RotationMatrix(geometry.R_WPn), geometry.p_WTip + offset_m * geometry.axis)


def add_models(plant, plan: AllegroPlan, errors: HandErrors | None = None) -> AllegroModels:
    """Add the hand and the table (paper at the grasp's pen tip) to an unfinalized ``plant``, and
    for the physical pen the pen, a free body resting in the grasp (the true pen of ``errors``:
    its radius, mass and place up its axis; None: the nominal one); returns the model instances."""
    hand = plan.hand
    models = AllegroModels(hand=add_hand(plant),
                           table=add_table(plant, X_WT=RigidTransform([*hand.pen_tip0[:2], hand.table_height])))
    if plan.pen == "physical":
        if errors is None:
            models.pen = add_pen(plant, radius=plan.pen_radius_m, X_WPen=pen_spawn_pose(plan))
        else:
            models.pen = add_pen(plant, radius=errors.pen_radius_m, mass=errors.pen_mass_kg,
                                 X_WPen=pen_spawn_pose(plan, errors.pen_spawn_offset_m))
    return models


def _geometries(plant, body):
    return plant.GetCollisionGeometriesForBody(body)


def make_station(plant_config, plan: AllegroPlan, section: AllegroRobot, *, seed: int = 0) -> Station:
    """The Allegro station of a scenario (see the module doc for its ports); ``seed``: the
    scenario's simulation seed, from which the true hand is drawn (:func:`~.hand_errors.draw_hand_errors`)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    errors = draw_hand_errors(section, seed, len(plan.hand.joint_names))
    models = add_models(plant, plan, errors)
    hand, model = plan.hand, models.hand
    if plan.pen == "physical":
        pen_body = plant.GetBodyByName(PEN_BODY, models.pen)
        # Drake combines two friction coefficients as 2 a b / (a + b): the barrel gets the largest
        # drawn, b, and each pad a = m b / (2 b - m), so that each pad-barrel pair has its drawn m.
        b = max(errors.pad_friction)
        pad_mesh, barrel_mesh = (v if v > 0 else None for v in (section.pad_mesh_m, section.barrel_mesh_m))
        for tip, m, modulus in zip(TRIPOD_TIPS, errors.pad_friction, errors.pad_modulus_Pa):
            set_contact(scene_graph, plant, plant.GetBodyByName(tip, model), friction=m * b / (2.0 * b - m),
                        modulus_Pa=modulus, mesh_m=pad_mesh)
        set_contact(scene_graph, plant, pen_body, friction=b, named="barrel", mesh_m=barrel_mesh)
    else:
        # The virtual pen replays the decoded joints in free space: its paper is where the ink is
        # drawn, not a body the hand may touch (the thumb's pad reaches the table from ~4 s of the
        # "e" and, pressed against it, lags its joints by up to 0.018 rad: 1.79 mm of fingertip
        # distance change against the decoded 0.23 mm).
        hand_bodies = [plant.get_body(i) for i in plant.GetBodyIndices(models.hand)]
        table_bodies = [plant.get_body(i) for i in plant.GetBodyIndices(models.table)]
        scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeBetween(
            plant.CollectRegisteredGeometries(hand_bodies), plant.CollectRegisteredGeometries(table_bodies)))
    plant.Finalize()
    n = plant.num_positions(model)
    state = plant.get_state_output_port(model)

    # The driver: the torque bound, the motors (gain error, joint friction), the encoders.
    limit = builder.AddNamedSystem(
        "effort_limit", Saturation(np.full(n, -section.effort_limit), np.full(n, section.effort_limit)))
    builder.ExportInput(limit.get_input_port(), "allegro.torque")
    motors = builder.AddNamedSystem("motor_gain", Gain(np.asarray(errors.torque_gain)))
    builder.Connect(limit.get_output_port(), motors.get_input_port())
    if max(errors.joint_coulomb_Nm) > 0:
        M = plant.CalcMassMatrix(plant.CreateDefaultContext())
        M_jj = plant.GetVelocitiesFromArray(model, np.diag(M))
        coulomb = np.asarray(errors.joint_coulomb_Nm)
        friction = builder.AddNamedSystem("joint_friction", JointFriction(
            coulomb, stable_smoothing_velocity(coulomb, M_jj, plant.time_step())))
        builder.Connect(state, friction.GetInputPort("state"))
        applied = builder.AddNamedSystem("applied_torque", Adder(2, n))
        builder.Connect(motors.get_output_port(), applied.get_input_port(0))
        builder.Connect(friction.GetOutputPort("friction_torque"), applied.get_input_port(1))
        builder.Connect(applied.get_output_port(), plant.get_actuation_input_port(model))
    else:
        builder.Connect(motors.get_output_port(), plant.get_actuation_input_port(model))
    if section.encoder_noise_rad > 0 or section.encoder_resolution_rad > 0:
        encoders = builder.AddNamedSystem("encoders", JointEncoders(
            n, noise_rad=section.encoder_noise_rad, step_rad=section.encoder_resolution_rad))
        builder.Connect(state, encoders.state_port)
        noise = builder.AddNamedSystem("encoder_noise", RandomSource(RandomDistribution.kGaussian, n, plant.time_step()))
        builder.Connect(noise.get_output_port(), encoders.noise_port)
        q_meas = encoders.position_port
    else:
        encoders = builder.AddNamedSystem("encoders", Demultiplexer(output_ports_sizes=[n, n]))
        builder.Connect(state, encoders.get_input_port())
        q_meas = encoders.get_output_port(0)
    # The driver's difference of the encoders (the hand reports no velocity sensor).
    velocity = builder.AddNamedSystem("velocity_estimate", DiscreteDerivative(n, plant.time_step(), True))
    builder.Connect(q_meas, velocity.get_input_port())
    builder.ExportOutput(q_meas, "allegro.position_measured")
    builder.ExportOutput(velocity.get_output_port(), "allegro.velocity_estimated")
    builder.ExportOutput(limit.get_output_port(), "allegro.torque_commanded")
    builder.ExportInput(plant.get_applied_spatial_force_input_port(), "sim.applied_spatial_force")
    builder.ExportInput(plant.get_applied_generalized_force_input_port(), "sim.applied_generalized_force")

    if plan.pen == "physical":
        if section.camera_rate_hz > 0:
            camera = builder.AddNamedSystem("pen_tracker", PenTracker(
                pen_body.index(), rate=section.camera_rate_hz, noise_m=section.camera_noise_m,
                latency=section.camera_latency_s, dropout=section.camera_dropout, period=plant.time_step()))
            gaussian = builder.AddNamedSystem("pen_tracker_noise", RandomSource(RandomDistribution.kGaussian, 6,
                                                                                plant.time_step()))
            uniform = builder.AddNamedSystem("pen_tracker_draws", RandomSource(RandomDistribution.kUniform, 2,
                                                                               plant.time_step()))
            draws = builder.AddNamedSystem("pen_tracker_noise_mux", Multiplexer([6, 2]))
            builder.Connect(gaussian.get_output_port(), draws.get_input_port(0))
            builder.Connect(uniform.get_output_port(), draws.get_input_port(1))
            builder.Connect(draws.get_output_port(), camera.noise_port)
            builder.Connect(plant.get_body_poses_output_port(), camera.GetInputPort("body_poses"))
            builder.ExportOutput(camera.frame_port, "pen_tracker.pose")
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
        builder.ExportOutput(pen.pen_tip_port, "truth.pen_tip")
        builder.ExportOutput(virtual.pen_tip_port, "truth.kappa_tip")
        builder.ExportOutput(virtual.grasp_port, "truth.grasp_distances")
        builder.ExportOutput(pen.pen_in_grasp_port, "truth.pen_in_grasp")
        builder.ExportOutput(contacts.forces_port, "truth.contact_forces")
        builder.ExportOutput(slip.slip_port, "truth.pad_slip")
        push_points = [(pen_body.index(), np.zeros(3))]  # at the writing point, as the KUKA's
        info = {"pen_length_m": PEN_LENGTH, "tool_mass_kg": plan.tool_mass_kg, "hand_errors": errors.as_dict()}
    else:
        pen = builder.AddNamedSystem("pen", VirtualFramePen(hand.kappa))
        builder.Connect(state, pen.state_port)
        builder.ExportOutput(pen.pen_tip_port, "truth.pen_tip")
        builder.ExportOutput(pen.pen_base_port, "truth.pen_base")
        builder.ExportOutput(pen.grasp_port, "truth.grasp_distances")
        # A push on the (virtual) pen reaches the hand through the three fingertips that hold it.
        push_points = []
        for tip in TRIPOD_TIPS:
            frame = plant.GetFrameByName(tip, model)
            push_points.append((frame.body().index(), frame.GetFixedPoseInBodyFrame().translation()))
        info = {"pen_length_m": hand.pen_length}
    builder.ExportOutput(state, "truth.state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "truth.body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "truth.contact_results")
    builder.ExportOutput(scene_graph.get_query_output_port(), "truth.query_object")
    diagram = builder.Build()
    diagram.set_name("station")
    info["plant_time_step"] = plant.time_step()
    return Station(diagram=diagram, plant=plant, scene_graph=scene_graph, model=model,
                   q_initial=np.asarray(plan.trajectory.q[0], dtype=float), push_points=push_points, info=info)
