"""The Allegro's writing controller: a Diagram that reads only what the hand's driver and the pen
tracker give, and commands the joint torques.

:func:`make_controller` builds the Diagram (named ``controller``):

* ``pen: physical``: ``trajectory`` (the decoded q_ref, qdot_ref, Drake's ``TrajectorySource`` of
  a cubic spline with zero end velocities), ``gains`` (K_t, D_t, linear between samples) and
  ``object_impedance`` (:class:`~.systems.ObjectImpedanceController` on its own model of the hand,
  the camera's reading fused if the scenario has one);
* ``pen: virtual``: ``trajectory`` ([q; qdot; qddot]) and ``pd_control`` (Drake's
  ``InverseDynamicsController`` on its own model of the hand: joint PD with gains kp [1/s^2] and
  kd [1/s], mass-matrix scaled, gravity compensated, the spline's acceleration as feedforward).

Input ports (station ports of the same names): ``allegro.position_measured`` (16) [rad],
``allegro.velocity_estimated`` (16) [rad/s] (not with the physical pen's ``velocity_filter_hz``
> 0: it then differentiates and filters the encoders itself), and with the physical pen and a
camera ``pen_tracker.pose`` (7: the newest frame's capture time [s], tip [m], unit axis).
Output ports: ``allegro.torque`` (16) [N m] (the station's command input); ``desired_state``
(32) [q_ref; qdot_ref]; physical pen: ``pad_forces`` (9) [N], ``pen_estimate`` (6).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer
from pydrake.trajectories import PiecewisePolynomial

from ..base import add_trajectory_source
from .config import AllegroRobot
from .decoding import AllegroPlan
from .grasp import PAD_RADIUS, PEN_COM_S, PEN_MASS, tripod_geometry
from .kinematics import TRIPOD_TIPS, virtual_frame
from .model import RING_JOINTS, hand_plant
from .systems import ObjectImpedanceController

STATUS_INPUTS = ("allegro.position_measured", "allegro.velocity_estimated")
TRACKER_INPUT = "pen_tracker.pose"
COMMAND_OUTPUT = "allegro.torque"


def joint_trajectory(plan: AllegroPlan) -> PiecewisePolynomial:
    """q(t) (n_q rows) on the simulation clock: a cubic spline with zero end velocities through the
    decoded samples (``CubicWithContinuousSecondDerivatives``), held outside the writing time."""
    q = np.asarray(plan.trajectory.q, dtype=float)
    zero = np.zeros(q.shape[1])
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(plan.t, q.T, zero, zero)


def make_controller(plan: AllegroPlan, section: AllegroRobot, *, delay_step_s: float) -> object:
    """The controller Diagram of an Allegro scenario (see the module doc); it runs at the plant's
    step ``delay_step_s`` [s] (the hand's status period here)."""
    model = hand_plant()
    n = model.num_positions()
    builder = DiagramBuilder()
    if plan.pen == "physical":
        _physical(builder, model, n, plan, section, period=delay_step_s)
    else:
        _virtual(builder, model, n, plan, section)
    diagram = builder.Build()
    diagram.set_name("controller")
    return diagram


def _virtual(builder, model, n, plan, section):
    # [q; qdot; qddot] from one source: the first 2 n are the desired state, the rest the feedforward.
    desired, a_ref = add_trajectory_source(builder, "trajectory", joint_trajectory(plan), (2 * n, n),
                                           derivative_order=2)
    control = builder.AddNamedSystem(
        "pd_control", InverseDynamicsController(model, np.full(n, section.kp), np.zeros(n), np.full(n, section.kd), True))
    status = builder.AddNamedSystem("status", Multiplexer([n, n]))
    for i, name in enumerate(STATUS_INPUTS):
        builder.ExportInput(status.get_input_port(i), name)
    builder.Connect(status.get_output_port(), control.get_input_port_estimated_state())
    builder.Connect(desired, control.get_input_port_desired_state())
    builder.Connect(a_ref, control.get_input_port_desired_acceleration())
    builder.ExportOutput(control.GetOutputPort("actuation"), COMMAND_OUTPUT)
    builder.ExportOutput(desired, "desired_state")


def _physical(builder, model, n, plan, section, *, period):
    hand = plan.hand
    q_ref, v_ref = add_trajectory_source(builder, "trajectory", joint_trajectory(plan), (n, n), derivative_order=1)
    T = len(plan.t)
    gains = PiecewisePolynomial.FirstOrderHold(plan.t, np.hstack([plan.gains.K.reshape(T, 4), plan.gains.D.reshape(T, 4)]).T)
    K, D = add_trajectory_source(builder, "gains", gains, (4, 4))
    geometry = tripod_geometry(hand.pen_tip0, radius=plan.pen_radius_m)
    _, R_V0 = virtual_frame(*hand.fk.tip_positions(hand.q0))
    controller = builder.AddNamedSystem("object_impedance", ObjectImpedanceController(
        model, TRIPOD_TIPS, X_WPen0=RigidTransform(RotationMatrix(geometry.R_WPn), geometry.p_WTip),
        p_VTip=hand.p_VP, R_V0=R_V0, pad_radius=PAD_RADIUS, pen_mass=PEN_MASS, com_s=PEN_COM_S, q_ring=RING_JOINTS,
        period=period, section=section))
    builder.ExportInput(controller.GetInputPort("q"), STATUS_INPUTS[0])
    if controller.HasInputPort("v"):  # else it estimates the velocities itself (velocity_filter_hz)
        builder.ExportInput(controller.GetInputPort("v"), STATUS_INPUTS[1])
    for name, port in (("q_ref", q_ref), ("v_ref", v_ref), ("K", K), ("D", D)):
        builder.Connect(port, controller.GetInputPort(name))
    if controller.HasInputPort("pen_camera"):
        builder.ExportInput(controller.GetInputPort("pen_camera"), TRACKER_INPUT)
    desired = builder.AddNamedSystem("desired_state", Multiplexer(input_sizes=[n, n]))
    builder.Connect(q_ref, desired.get_input_port(0))
    builder.Connect(v_ref, desired.get_input_port(1))
    builder.ExportOutput(controller.actuation_port, COMMAND_OUTPUT)
    builder.ExportOutput(desired.get_output_port(), "desired_state")
    builder.ExportOutput(controller.pad_forces_port, "pad_forces")
    builder.ExportOutput(controller.pen_estimate_port, "pen_estimate")
