"""The Allegro hand in the writing diagram: its models, its controller and its virtual pen.

:func:`add_models` adds the hand (fingers down) and the writing table, whose paper is where the
pen tip of the grasp touches it, before the plant is finalized. :func:`add_systems` adds, after
it, the named systems ``trajectory`` (Drake's ``TrajectorySource`` of the decoded q(t), a cubic
spline with zero end velocities, and its first two derivatives), ``pd_control`` (Drake's
``InverseDynamicsController``: joint PD with gains kp [1/s^2] and kd [1/s], mass-matrix scaled,
gravity compensated, the spline's acceleration as feedforward), ``effort_limit`` (a
``Saturation`` at the Allegro's torque bound) and ``pen`` (:class:`~.systems.VirtualFramePen`).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.primitives import Saturation
from pydrake.trajectories import PiecewisePolynomial

from ..base import RobotPorts, add_trajectory_source
from .config import AllegroRobot
from .decoding import AllegroPlan
from .kinematics import TRIPOD_TIPS
from .model import add_hand, add_table
from .systems import VirtualFramePen


def add_models(plant, plan: AllegroPlan):
    """Add the hand and the table (paper at the grasp's pen tip) to an unfinalized ``plant``; returns the hand's model instance."""
    hand = plan.hand
    model = add_hand(plant)
    add_table(plant, X_WT=RigidTransform([*hand.pen_tip0[:2], hand.table_height]))
    return model


def joint_trajectory(plan: AllegroPlan) -> PiecewisePolynomial:
    """q(t) (n_q rows) on the simulation clock: a cubic spline with zero end velocities through the
    decoded samples (``CubicWithContinuousSecondDerivatives``), held outside the writing time."""
    q = np.asarray(plan.trajectory.q, dtype=float)
    zero = np.zeros(q.shape[1])
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(plan.t, q.T, zero, zero)


def add_systems(builder, plant, scene_graph, model, plan: AllegroPlan, section: AllegroRobot):
    """Add the trajectory source, the PD controller, the torque limit and the virtual pen.

    Returns ``(ports, info)``: the :class:`~cewrite_drake.robots.base.RobotPorts` (logs:
    ``desired_state`` (2 n_q) [rad, rad/s], ``actuation`` (n_q) [N m], ``grasp_distances`` (3) [m]) and the
    facts ``{"pen_length_m": |p_VP|}`` (to draw the virtual pen).
    """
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
