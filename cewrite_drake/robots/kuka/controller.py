"""The KUKA's writing controller: a Diagram that reads only what an iiwa's driver (and its wrist
force/torque sensor) gives, and commands the joint torque beyond gravity.

:func:`make_controller` builds the Diagram (named ``controller``):

* ``reference``: Drake's ``TrajectorySource`` of x_ref, xdot_ref, xddot_ref, K_t, D_t, the pen's
  height reference (z, zdot, zddot) and its phase (the plan; a letter: on the paper, phase 1);
* ``state_estimator``: what the impedance acts on, from the status ports:
  ``perfect`` and ``finite_difference`` take ``iiwa.position_measured`` and the driver's
  ``iiwa.velocity_estimated`` as they are (the station makes them ideal for ``perfect``);
  ``filtered_difference`` low-passes that velocity at ``estimator_bandwidth_hz`` (first order);
  ``kalman`` filters the positions with the arm's dynamics (:func:`.sensing.kalman_estimator`);
* ``impedance_controller``: :class:`.systems.ImpedanceController` on its own contact-free model
  of the arm, with the pen-force regulator on ``wrist_ft.force``, the joint friction of
  ``robot.friction_model`` compensated (:func:`friction_compensation`) and, with
  ``robot.disturbance_compensation`` g > 0, the filter's disturbance estimate d (the Kalman
  posterior's third block, ``disturbance_estimate``) cancelled, tau -= g M d;

Input ports (station ports of the same names): ``iiwa.position_measured`` (7) [rad],
``iiwa.velocity_estimated`` (7) [rad/s], and for the pen-force regulator either ``wrist_ft.force``
(3) [N] (``force_sensor: wrist``) or ``iiwa.torque_external`` (7) [N m] (``joint_torque``: the
force through the pen tip's Jacobian, :class:`.sensing.JointTorqueForce`, low-passed).
Output ports: ``iiwa.torque`` (7) [N m] (the station's command input), and for the logs
``impedance_force`` (2) [N] (the LQR's u), ``state_estimate`` (14) (the estimate of the last tick;
for ``perfect`` the status itself).

The controller knows the plan, its own model of the arm and the scenario's settings; it is
never given the plant, its state or its contact results (``tests/test_stations.py`` walks the
diagram to check it).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, MatrixGain, Multiplexer
from pydrake.trajectories import PiecewisePolynomial

from ..base import add_trajectory_source
from .config import KukaRobot
from .model import PEN_TIP_FRAME, make_controller_plant, model_context, start_posture
from .plan import WritingPlan
from .sensing import (
    JointTorqueForce, TorqueTare, _hold, delay_predictor_gain, joint_kalman_design, kalman_estimator, past_inputs,
)
from .systems import ImpedanceController
from .text import approach

#: The status ports the controller reads (named as the station exports them).
STATUS_INPUTS = ("iiwa.position_measured", "iiwa.velocity_estimated")
#: The optional sensor it reads for the pen-force regulator.
WRIST_INPUT = "wrist_ft.force"
#: The joint torque sensors' port it reads with ``force_sensor: joint_torque``.
TORQUE_INPUT = "iiwa.torque_external"
#: The command it outputs.
COMMAND_OUTPUT = "iiwa.torque"


#: The reference's rows: x_ref, xdot_ref, xddot_ref, K, D, z_ref (height, rate, acceleration), pen_phase.
REFERENCE_SIZES = (2, 2, 2, 4, 4, 3, 1)


def reference_trajectory(plan: WritingPlan, section: KukaRobot | None = None) -> PiecewisePolynomial:
    """x_ref (2) [m], xdot_ref (2) [m/s], xddot_ref (2) [m/s^2], K (4), D (4) (row-major 2x2,
    N/m and N s/m), z_ref (3) the pen's height reference [m, m/s, m/s^2] and the pen phase (1)
    stacked (18 rows), linear between the plan's samples and held outside them. A plan without
    a pen-up phase: the height of its surface, phase 1 throughout; with ``section.tare_s`` > 0
    the approach from the air before it (:func:`.text.approach`; the other rows held at the
    plan's first sample)."""
    T = len(plan.t)
    t = plan.t
    if plan.phase is None:
        height = np.column_stack([np.full(T, plan.surface_z), np.zeros(T), np.zeros(T), np.ones(T)])
    else:
        height = np.column_stack([plan.z_ref, plan.zdot_ref, plan.zddot_ref, plan.phase])
    rows = np.hstack([plan.p_ref, plan.v_ref, plan.a_ref, plan.gains.K.reshape(T, 4), plan.gains.D.reshape(T, 4), height])
    if plan.phase is None and section is not None and section.tare_s > 0:
        t_a, *air = approach(section, float(plan.t[0]))
        before = np.hstack([np.repeat(rows[:1, :14], len(t_a), axis=0), np.column_stack(air)])
        t, rows = np.concatenate([t_a, t]), np.vstack([before, rows])
    return PiecewisePolynomial.FirstOrderHold(t, rows.T)


def friction_compensation(section: KukaRobot) -> dict:
    """The :class:`.systems.ImpedanceController` arguments of ``section.friction_model``: the joint
    friction the controller compensates, from its own nominal values (never the plant's draw):
    ``joint_viscous`` (None: the model files' damping), ``joint_coulomb`` (None: none) and
    ``coulomb_velocity`` [rad/s]."""
    model = section.friction_model
    return {"joint_viscous": model.viscous_N_m_s_per_rad or None, "joint_coulomb": model.coulomb_N_m or None,
            "coulomb_velocity": model.coulomb_velocity_rad_per_s}


def make_controller(plan: WritingPlan, section: KukaRobot, *, delay_step_s: float = 0.0) -> object:
    """The controller Diagram of a KUKA scenario (see the module doc).

    Args:
        plan: the letter and its gains.
        section: the robot section (period, force regulator, estimator, sensor levels its filter
            is designed for, the model's mass error).
        delay_step_s: the plant's step [s] (unused: the controller is not told the plant's
            actuation delay; kept for the robots' common signature).
    """
    n = 7
    period = section.controller_period
    arm = make_controller_plant()
    q_start = start_posture(arm, plan.p_ref[0], section.start_height_m)
    builder = DiagramBuilder()
    reference = add_trajectory_source(builder, "reference", reference_trajectory(plan, section), REFERENCE_SIZES)
    pen_up = section.pen_up
    controller = builder.AddNamedSystem("impedance_controller", ImpedanceController(
        arm, period=period, pen_force=section.pen_force_N, q_nominal=q_start,
        d_z_accel=section.pen_down_damping_per_s, force_kp=section.pen_force_kp, force_ki=section.pen_force_ki, force_i_max=section.pen_force_i_max_N,
        model_context=model_context(arm, section.model_mass_error), k_z_up=pen_up.k_z_per_s2,
        d_z_up=pen_up.d_z_per_s, touch_force=pen_up.touch_force_N, force_ramp=pen_up.force_ramp_N_per_s,
        release_tau=pen_up.release_s, disturbance_gain=section.disturbance_compensation, **friction_compensation(section)))
    for name, port in zip(("x_ref", "xdot_ref", "xddot_ref", "K", "D", "z_ref", "pen_phase"), reference, strict=True):
        builder.Connect(port, controller.GetInputPort(name))
    if section.force_sensor == "wrist":
        builder.ExportInput(controller.GetInputPort("f_W"), WRIST_INPUT)

    sensors = section.sensors
    if section.estimator == "kalman":
        design = joint_kalman_design(period, noise_std=sensors.encoder_noise_rad, step=sensors.encoder_step_rad,
                                     bandwidth_hz=section.estimator_bandwidth_hz)
        predict = section.predictor_delay_s > 0
        observe = section.disturbance_compensation > 0
        estimator = builder.AddSystem(kalman_estimator(n, design, q_initial=q_start, posterior=predict or observe))
        builder.ExportInput(estimator.GetInputPort("q_measured"), STATUS_INPUTS[0])
        estimate, logged = estimator.GetOutputPort("state_estimate"), estimator.GetOutputPort("last_estimate")
        accel = controller.GetOutputPort("model_acceleration")
        if predict:
            # The Smith-predictor state prediction: the past model accelerations in a shift
            # register (Drake's discrete LinearSystem, newest first, the newest fed through), the
            # filter's model input the one that acted over its last step, and the impedance acting
            # on the estimate propagated over the nominal delay (a MatrixGain).
            G, taps, filter_tap = delay_predictor_gain(n, period, section.predictor_delay_s)
            m = n * taps
            register = builder.AddNamedSystem("past_accelerations", past_inputs(n, taps, period))
            builder.Connect(accel, register.get_input_port())
            pick = builder.AddNamedSystem("filter_acceleration", MatrixGain(np.eye(m)[(filter_tap - 1) * n:filter_tap * n]))
            builder.Connect(register.get_output_port(), pick.get_input_port())
            builder.Connect(pick.get_output_port(), estimator.GetInputPort("model_acceleration"))
            stack = builder.AddNamedSystem("predictor_inputs", Multiplexer([3 * n, m]))
            builder.Connect(estimator.GetOutputPort("posterior"), stack.get_input_port(0))
            builder.Connect(register.get_output_port(), stack.get_input_port(1))
            predictor = builder.AddNamedSystem("state_predictor", MatrixGain(G))
            builder.Connect(stack.get_output_port(), predictor.get_input_port())
            acted_on = predictor.get_output_port()
        else:
            # The filter predicts with the acceleration of the last command, or of the command of
            # ``estimator_delay_s`` before it (a design latency, whole ticks: discrete holds x_{k+1} = u_k);
            # it is not told the plant's delay.
            for i in range(int(round(section.estimator_delay_s / period))):
                hold = builder.AddNamedSystem(f"assumed_latency_{i}", _hold(n, period, np.zeros(n)))
                builder.Connect(accel, hold.get_input_port())
                accel = hold.get_output_port()
            builder.Connect(accel, estimator.GetInputPort("model_acceleration"))
            acted_on = estimate
        if observe:  # the disturbance observer: the posterior's d (n) to the controller
            pick_d = builder.AddNamedSystem("disturbance_estimate", MatrixGain(np.eye(3 * n)[2 * n:]))
            builder.Connect(estimator.GetOutputPort("posterior"), pick_d.get_input_port())
            builder.Connect(pick_d.get_output_port(), controller.GetInputPort("disturbance"))
    else:
        status = builder.AddNamedSystem("state_estimator", Multiplexer([n, n]))
        builder.ExportInput(status.get_input_port(0), STATUS_INPUTS[0])
        if section.estimator == "filtered_difference":
            # The driver's backward difference through a first-order low-pass at the Kalman
            # filter's bandwidth (the push study's baseline): y_k = a y_{k-1} + (1 - a) v_k,
            # Drake's discrete LinearSystem whose state is the last output.
            a = float(np.exp(-2.0 * np.pi * section.estimator_bandwidth_hz * period))
            lowpass = builder.AddNamedSystem("velocity_lowpass", LinearSystem(
                a * np.eye(n), (1.0 - a) * np.eye(n), a * np.eye(n), (1.0 - a) * np.eye(n), period))
            builder.ExportInput(lowpass.get_input_port(), STATUS_INPUTS[1])
            builder.Connect(lowpass.get_output_port(), status.get_input_port(1))
        else:
            builder.ExportInput(status.get_input_port(1), STATUS_INPUTS[1])
        estimate = logged = acted_on = status.get_output_port()
        if section.estimator in ("finite_difference", "filtered_difference"):  # the logs: the estimate of the last tick
            hold = builder.AddNamedSystem("last_tick", _hold(2 * n, period, np.concatenate([q_start, np.zeros(n)])))
            builder.Connect(estimate, hold.get_input_port())
            logged = hold.get_output_port()
    builder.Connect(acted_on, controller.GetInputPort("iiwa.state"))
    if section.force_sensor == "joint_torque":
        # The pen force from the iiwa's joint torque sensors, tared while the plan has the pen in
        # the air (the gravity error as link mass errors, :class:`.sensing.TorqueTare`), through the pen tip's Jacobian at the estimate, low-passed at the wrist
        # sensor's cutoff (Drake's discrete LinearSystem).
        tare = builder.AddNamedSystem("torque_tare", TorqueTare(arm, period=period))
        builder.ExportInput(tare.GetInputPort("torque_external"), TORQUE_INPUT)
        builder.Connect(estimate, tare.GetInputPort("iiwa.state"))
        builder.Connect(reference[6], tare.GetInputPort("pen_phase"))
        tip_force = builder.AddNamedSystem("joint_torque_force", JointTorqueForce(
            arm, PEN_TIP_FRAME, isolation_N_m=section.contact_isolation_N_m, period=period))
        builder.Connect(estimate, tip_force.GetInputPort("iiwa.state"))
        builder.Connect(tare.get_output_port(), tip_force.GetInputPort("iiwa.torque_external"))
        a = float(np.exp(-2.0 * np.pi * sensors.ft_cutoff_hz * period))
        lowpass = LinearSystem(a * np.eye(3), (1.0 - a) * np.eye(3), np.eye(3), np.zeros((3, 3)), period)
        lowpass.configure_default_state([0.0, 0.0, section.pen_force_N if section.start_height_m == 0 else 0.0])
        lowpass = builder.AddNamedSystem("force_lowpass", lowpass)
        builder.Connect(tip_force.GetOutputPort("f_W"), lowpass.get_input_port())
        builder.Connect(lowpass.get_output_port(), controller.GetInputPort("f_W"))
        builder.ExportOutput(lowpass.get_output_port(), "pen_force_estimate")
    builder.ExportOutput(controller.GetOutputPort("iiwa.torque"), COMMAND_OUTPUT)
    builder.ExportOutput(controller.GetOutputPort("impedance_force"), "impedance_force")
    builder.ExportOutput(logged, "state_estimate")
    diagram = builder.Build()
    diagram.set_name("controller")
    return diagram
