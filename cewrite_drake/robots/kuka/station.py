"""The KUKA station: the simulated iiwa14 with its pen on a table, as its driver presents it.

:func:`make_station` builds a Diagram (named ``station``) that holds the plant, the scene graph,
our models (``models/kuka``), the robot's driver and its sensors, and exports exactly what a
real iiwa's driver gives (``lcmt_iiwa_status``, Drake's ``IiwaStatusReceiver`` names), plus the
simulator's truth under ``truth.`` (the port contract, ``docs/ports.md``):

========================== ===== ==============================================================
port                        size  meaning
========================== ===== ==============================================================
``iiwa.torque`` (input)       7   the command [N m] beyond gravity (torque-only mode)
``iiwa.position_commanded``   7   in torque-only mode the measured position [rad], as the driver
``iiwa.position_measured``    7   the joint encoders [rad] (noise, quantisation)
``iiwa.velocity_estimated``   7   the driver's backward difference of the encoders [rad/s]
``iiwa.torque_commanded``     7   the command as received [N m]
``iiwa.torque_measured``      7   the joint torque the motors apply, gravity compensation included [N m]
``iiwa.torque_external``      7   joint torques of the contact and the pushes on the arm [N m]
                                  (spatial pushes and ``sim.applied_generalized_force`` alike)
``wrist_ft.force``            3   the wrist force/torque sensor (an add-on, not stock on an iiwa):
                                  the environment's force on the pen in W [N], low-passed, the
                                  reading of its last tick
``sim.applied_spatial_force``     the plant's input: pushes (simulation only)
``sim.applied_generalized_force`` 7   the plant's input: your disturbances (simulation only)
``truth.state``              14   the plant's [q; v]
``truth.pen_tip``             3   p_WP [m]
``truth.contact_force``       3   the table's force on the pen [N]
``truth.in_contact``          1   1 while the pen touches anything
``truth.body_poses``, ``truth.contact_results``, ``truth.query_object``: the plant's and scene graph's
========================== ===== ==============================================================

The driver is in torque-only mode, as a real iiwa under FRI with ``drake-iiwa-driver
--torque_only`` and Drake's ``SimIiwaDriver``: the applied torque is the command plus the
driver's gravity compensation ``-tau_g(q)`` from its own model of the arm and pen (Drake's
``InverseDynamics`` in gravity-compensation mode), after the actuation delay if one is set.
The status is valid at the driver's period (``robot.controller_period``); a controller reads it
at its ticks.

With ``estimator: perfect`` (the control of the estimator studies) the station's encoders are
ideal: ``position_measured`` and ``velocity_estimated`` are the plant's exact state, a
simulator idealisation that says so in the scenario, not a controller reading truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, ExternallyAppliedSpatialForce
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder, LeafSystem, ValueProducer
from pydrake.systems.primitives import Adder, Demultiplexer, DiscreteTimeDelay, LinearSystem, PassThrough, RandomSource

from ...errors import UserError
from ..base import Station
from ..models import add_welded_model
from ..plant_errors import (
    DelayWithJitter, JointFriction, error_generator, scale_body_inertias, stable_smoothing_velocity, uniform_factors,
)
from .config import NUM_JOINTS, KukaPlant, KukaRobot
from .model import (PEN_BODY, TABLE_URL, add_arm, make_controller_plant, mass_bodies, pen_paper_friction,
                    start_posture)
from .plan import TABLE_XY, WritingPlan
from ..sensors import JointEncoders
from .sensing import WristForceSensor
from .systems import PenTrace, p_PenTip

#: Sampling interval of the F/T bias source [s]: longer than any run, so one draw per run.
BIAS_HOLD_S = 1e9


@dataclass
class KukaModels:
    """The model instances :func:`add_models` added."""

    iiwa: object
    table: object


def add_models(plant) -> KukaModels:
    """Add the arm with its pen and the table (its frame at ``TABLE_XY``) to an unfinalized ``plant``."""
    iiwa = add_arm(plant)
    table = add_welded_model(plant, TABLE_URL, "__model__", RigidTransform([TABLE_XY[0], TABLE_XY[1], 0.0]))
    return KukaModels(iiwa=iiwa, table=table)


def pen_weld(plant, pen_body):
    """The weld joint that holds the pen (the pen its child body)."""
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        if joint.child_body().index() == pen_body.index():
            return joint
    raise ValueError("the pen is held by no joint")


def delay_steps(delay_s: float, time_step: float, until_s: float) -> int:
    """The actuation delay ``delay_s`` [s] in plant steps of ``time_step`` [s] (0: none).

    Raises:
        UserError: a delay longer than the run until ``until_s`` [s], or not a multiple of the step.
    """
    if delay_s <= 0:
        return 0
    if delay_s >= until_s:
        raise UserError(f"robot.actuation_delay_s ({delay_s:g} s) is longer than the run "
                        f"until the end of the writing ({until_s:g} s)")
    steps = int(round(delay_s / time_step))
    if steps < 1 or abs(steps * time_step - delay_s) > 1e-9:
        raise UserError(f"robot.actuation_delay_s ({delay_s:g} s) must be a multiple of "
                        f"the plant's time step ({time_step:g} s)")
    return steps


class ExternalTorques(LeafSystem):
    """The joint torques [N m] the environment applies on the arm: the plant's generalized contact
    forces plus ``J_Bq^T f`` of every applied spatial force (the pushes), at the plant's state.

    A real iiwa estimates this from its joint torque sensors and its own model (its load data):
    what the model does not explain reads as external. With ``true_context`` (a context of the
    arm model with the plant's true inertias) the output adds that part of it the writing can
    see, the gravity the model misses, ``tau_g,true(q) - tau_g,model(q)`` (the arm moves slowly:
    inertial errors are left out; the joints' friction sits before the torque sensors and is not
    seen), and ``noise_std`` times the ``noise`` input (unit white noise per joint).

    Input ports: ``state`` (14) [q; v]; ``contact`` (7) [N m] the plant's generalized contact
    forces on the arm; ``applied_spatial_force`` (abstract, optional) the pushes;
    ``applied_generalized_force`` (7, optional) [N m] the joint torques of disturbances applied
    as generalized forces (e.g. a push on the elbow: a real arm's torque sensors see it too);
    ``noise`` (7, optional) unit white noise.
    Output port: ``torque_external`` (7) [N m].
    Cache entries: contexts of the arm model (and of the true arm) at the state's positions.
    """

    def __init__(self, arm_model, body_of, *, true_context=None, noise_std: float = 0.0):
        super().__init__()
        self._plant = arm_model
        self._body_of = dict(body_of)  # station plant BodyIndex -> the arm model's body
        self._W = arm_model.world_frame()
        self._noise_std = float(noise_std)
        n = arm_model.num_positions()
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._contact_port = self.DeclareVectorInputPort("contact", n)
        self._forces_port = self.DeclareAbstractInputPort(
            "applied_spatial_force", AbstractValue.Make([ExternallyAppliedSpatialForce()]))
        self._generalized_port = self.DeclareVectorInputPort("applied_generalized_force", n)
        self._noise_port = self.DeclareVectorInputPort("noise", n)
        ticket = {self.input_port_ticket(self._state_port.get_index())}
        self._context_entry = self.DeclareCacheEntry(
            description="arm model context at the state",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(arm_model.CreateDefaultContext()),
                                         calc=self._CalcContext),
            prerequisites_of_calc=ticket,
        )
        self._error_entry = None
        if true_context is not None:
            # tau_g is linear in the masses with the centres of mass fixed (the plant errors keep
            # them): the gravity the model misses is the gravity of a context of the arm model whose
            # masses are the true minus the model's (one call, not two), never simulated.
            error_context = arm_model.CreateDefaultContext()
            for body in mass_bodies(arm_model):
                body.SetMass(error_context, body.get_mass(true_context) - body.default_mass())
            self._error_entry = self.DeclareCacheEntry(
                description="the arm model's context at the state, its masses the true minus the model's",
                value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(error_context.Clone()),
                                             calc=self._CalcContext),
                prerequisites_of_calc=ticket,
            )
        self.DeclareVectorOutputPort("torque_external", n, self.CalcTorque)

    def _CalcContext(self, context, value):
        self._plant.SetPositions(value.get_mutable_value(), self._state_port.Eval(context)[: self._plant.num_positions()])

    def CalcTorque(self, context, output):
        tau = np.array(self._contact_port.Eval(context))
        if self._error_entry is not None:  # the gravity the driver's model misses reads as an external torque
            tau += self._plant.CalcGravityGeneralizedForces(self._error_entry.Eval(context))
        if self._generalized_port.HasValue(context):
            tau += self._generalized_port.Eval(context)
        if self._noise_std and self._noise_port.HasValue(context):
            tau += self._noise_std * np.asarray(self._noise_port.Eval(context))
        if self._forces_port.HasValue(context):
            forces = self._forces_port.Eval(context)
            if forces:
                ctx = self._context_entry.Eval(context)
                for f in forces:
                    body = self._body_of.get(f.body_index)
                    if body is None:
                        continue
                    J = self._plant.CalcJacobianSpatialVelocity(
                        ctx, JacobianWrtVariable.kV, body.body_frame(), f.p_BoBq_B, self._W, self._W)
                    tau += J.T @ f.F_Bq_W.get_coeffs()
        output.SetFromVector(tau)


def add_torque_only_driver(builder, plant, iiwa, arm_model, *, delay_steps: int = 0, delay_s: float = 0.0,
                           jitter_s: float = 0.0, friction=None):
    """The driver's actuation in torque-only mode: ``command`` (a ``PassThrough`` whose input is the
    command beyond gravity), after ``delay_steps`` plant steps if any (Drake's
    ``DiscreteTimeDelay``) or, with a ``jitter_s`` > 0, after ``delay_s`` +- ``jitter_s``
    (:class:`~cewrite_drake.robots.plant_errors.DelayWithJitter` at the plant's step, its jitter a
    ``RandomSource``), plus the gravity compensation ``-tau_g(q)`` of ``arm_model`` (Drake's
    ``InverseDynamics`` in gravity-compensation mode, at the plant's state), plus the joints'
    ``friction`` (a :class:`~cewrite_drake.robots.plant_errors.JointFriction`, or None), into the
    plant's actuation input.

    Returns ``(command, actuation)``: the ``PassThrough`` system and the ``Adder`` whose output is
    the motor torque applied [N m] (friction excluded: what a joint torque sensor after the gears
    reads minus the external torques).
    """
    n = plant.num_actuated_dofs(iiwa)
    h = plant.time_step()
    command = builder.AddNamedSystem("command", PassThrough(n))
    applied = command.get_output_port()
    if jitter_s > 0:
        delay = builder.AddNamedSystem("actuation_delay", DelayWithJitter(n, h, delay_s, jitter_s))
        jitter = builder.AddNamedSystem("actuation_jitter", RandomSource(RandomDistribution.kUniform, 1, h))
        builder.Connect(applied, delay.GetInputPort("u"))
        builder.Connect(jitter.get_output_port(), delay.GetInputPort("noise"))
        applied = delay.GetOutputPort("y")
    elif delay_steps:
        delay = builder.AddNamedSystem("actuation_delay", DiscreteTimeDelay(h, delay_steps, n))
        builder.Connect(applied, delay.get_input_port())
        applied = delay.get_output_port()
    gravity = builder.AddNamedSystem(
        "gravity_compensation", InverseDynamics(arm_model, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    builder.Connect(plant.get_state_output_port(iiwa), gravity.get_input_port_estimated_state())
    actuation = builder.AddNamedSystem("actuation", Adder(2, n))
    builder.Connect(applied, actuation.get_input_port(0))
    builder.Connect(gravity.get_output_port_generalized_force(), actuation.get_input_port(1))
    if friction is None:
        builder.Connect(actuation.get_output_port(), plant.get_actuation_input_port(iiwa))
    else:
        friction = builder.AddNamedSystem("joint_friction", friction)
        builder.Connect(plant.get_state_output_port(iiwa), friction.GetInputPort("state"))
        total = builder.AddNamedSystem("actuation_with_friction", Adder(2, n))
        builder.Connect(actuation.get_output_port(), total.get_input_port(0))
        builder.Connect(friction.GetOutputPort("friction_torque"), total.get_input_port(1))
        builder.Connect(total.get_output_port(), plant.get_actuation_input_port(iiwa))
    return command, actuation


@dataclass
class TruePlant:
    """The plant errors of one run, drawn from its seed (:func:`draw_plant`).

    Attributes:
        link_bodies: names of the links (and the pen) whose inertias are scaled.
        mass_factors, inertia_factors: (m,) their factors.
        coulomb: (7,) [N m]; viscous: (7,) [N m s/rad] (the plant's joint damping).
    """

    link_bodies: list
    mass_factors: np.ndarray
    inertia_factors: np.ndarray
    coulomb: np.ndarray
    viscous: np.ndarray


def draw_plant(errors: KukaPlant, plant, iiwa, seed: int) -> TruePlant:
    """Draw the true plant of a run from ``seed`` (each purpose its own numpy stream,
    :func:`~cewrite_drake.robots.plant_errors.error_generator`): per link a mass and an inertia
    factor, the pen's factor (mass and inertia alike), per joint the friction factors."""
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(iiwa)
              if plant.get_body(i).default_mass() > 0 and i != plant.GetBodyByName("iiwa_link_0", iiwa).index()]
    links = [b for b in bodies if b.name() != PEN_BODY]
    fm = uniform_factors(error_generator(seed, "kuka.link_mass"), len(links), errors.link_mass_error)
    fi = uniform_factors(error_generator(seed, "kuka.link_inertia"), len(links), errors.link_inertia_error)
    f_pen = uniform_factors(error_generator(seed, "kuka.pen_mass"), 1, errors.pen_mass_error)
    rng = error_generator(seed, "kuka.friction")
    f_c = uniform_factors(rng, NUM_JOINTS, errors.friction_error)
    f_b = uniform_factors(rng, NUM_JOINTS, errors.friction_error)
    coulomb = f_c * np.asarray(errors.coulomb_N_m, dtype=float) if errors.coulomb_N_m else np.zeros(NUM_JOINTS)
    nominal_b = np.array([plant.get_joint(j).default_damping() for j in plant.GetJointIndices(iiwa)
                          if plant.get_joint(j).num_velocities() == 1])
    viscous = f_b * np.asarray(errors.viscous_N_m_s_per_rad, dtype=float) if errors.viscous_N_m_s_per_rad else nominal_b
    names = [b.name() for b in links] + [PEN_BODY]
    return TruePlant(link_bodies=names, mass_factors=np.r_[fm, f_pen], inertia_factors=np.r_[fi, f_pen],
                     coulomb=coulomb, viscous=viscous)


def apply_inertias(true_plant: TruePlant, plant, model, context) -> list[dict]:
    """Write ``true_plant``'s inertias into ``context`` of ``plant`` (the station's or an arm model)."""
    bodies = [plant.GetBodyByName(name, model) for name in true_plant.link_bodies]
    return scale_body_inertias(plant, context, bodies, true_plant.mass_factors, true_plant.inertia_factors)


def make_station(plant_config, plan: WritingPlan, section: KukaRobot, *, seed: int = 0) -> Station:
    """The KUKA station of a scenario (its ``plant_config``, the plan's start, the robot section's
    driver period, delay, sensors and plant errors, drawn from ``seed``: the scenario's
    simulation seed); see the module doc for its ports.

    The plant errors (``section.plant``): the true joint damping is the plant's default; the
    friction a :class:`~cewrite_drake.robots.plant_errors.JointFriction` on the actuation; the
    true inertias are Context parameters the runner writes with ``Station.set_parameters``
    after seeding the Context. ``info["plant"]`` reports the drawn values.

    Raises:
        UserError: an actuation delay that is not a multiple of the plant's step (without a
            jitter), or longer than the run.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    models = add_models(plant)
    iiwa, n = models.iiwa, NUM_JOINTS
    errors = section.plant
    plant_seed = errors.seed if errors.seed >= 0 else int(seed)
    truth = None if errors.is_model else draw_plant(errors, plant, iiwa, plant_seed)
    if truth is not None:
        joints = [plant.get_joint(j) for j in plant.GetJointIndices(iiwa) if plant.get_joint(j).num_velocities() == 1]
        for joint, b in zip(joints, truth.viscous, strict=True):
            joint.set_default_damping_vector([float(b)])
    plant.Finalize()
    pen_body = plant.GetBodyByName(PEN_BODY, iiwa)
    pen = pen_body.index()
    mu = pen_paper_friction(plant, scene_graph, pen_body, plant.GetBodyByName("table_top", models.table))
    # The driver's own model of the arm and its tool (the load data a KUKA cabinet is given).
    arm_model = make_controller_plant()
    q_start = start_posture(arm_model, plan.p_ref[0], section.start_height_m)
    period = section.controller_period
    sensors = section.sensors
    state = plant.get_state_output_port(iiwa)

    # The driver, torque-only: the command, after the actuation delay, plus gravity compensation,
    # plus the joints' friction.
    h = plant.time_step()
    friction = None
    if truth is not None and np.any(truth.coulomb > 0):
        ctx = arm_model.CreateDefaultContext()
        arm_model.SetPositions(ctx, q_start)
        v_s = stable_smoothing_velocity(truth.coulomb, np.diag(arm_model.CalcMassMatrix(ctx)), h)
        friction = JointFriction(truth.coulomb, v_s)
    jitter = errors.actuation_jitter_s
    if jitter > 0 and section.actuation_delay_s >= plan.t[-1]:
        delay_steps(section.actuation_delay_s, h, plan.t[-1])  # raises: longer than the run
    command, actuation = add_torque_only_driver(
        builder, plant, iiwa, arm_model,
        delay_steps=0 if jitter > 0 else delay_steps(section.actuation_delay_s, h, plan.t[-1]),
        delay_s=section.actuation_delay_s, jitter_s=jitter, friction=friction)
    builder.ExportInput(command.get_input_port(), "iiwa.torque")

    # What the sensors see: the plant's state after the sensing delay (if any).
    sensed = state
    if errors.sensing_delay_s > 0 and section.estimator != "perfect":
        if errors.sensing_delay_s >= plan.t[-1]:
            raise UserError(f"robot.plant.sensing_delay_s ({errors.sensing_delay_s:g} s) is longer than the run "
                            f"until the end of the writing ({plan.t[-1]:g} s)")
        lag = builder.AddNamedSystem("sensing_delay", DelayWithJitter(
            2 * n, h, errors.sensing_delay_s, errors.sensing_jitter_s, initial=np.r_[q_start, np.zeros(n)]))
        builder.Connect(state, lag.GetInputPort("u"))
        if errors.sensing_jitter_s > 0:
            lag_jitter = builder.AddNamedSystem("sensing_jitter", RandomSource(RandomDistribution.kUniform, 1, h))
            builder.Connect(lag_jitter.get_output_port(), lag.GetInputPort("noise"))
        sensed = lag.GetOutputPort("y")

    # Encoders and the driver's velocity (ideal for the perfect-state control).
    if section.estimator == "perfect":
        split = builder.AddNamedSystem("ideal_encoders", Demultiplexer(output_ports_sizes=[n, n]))
        builder.Connect(state, split.get_input_port())
        q_meas, v_est = split.get_output_port(0), split.get_output_port(1)
    else:
        encoders = builder.AddNamedSystem(
            "joint_encoders", JointEncoders(n, noise_rad=sensors.encoder_noise_rad, step_rad=sensors.encoder_step_rad))
        encoder_noise = builder.AddNamedSystem("encoder_noise", RandomSource(RandomDistribution.kGaussian, n, period))
        builder.Connect(sensed, encoders.GetInputPort("state"))
        builder.Connect(encoder_noise.get_output_port(), encoders.GetInputPort("noise"))
        q_meas = encoders.GetOutputPort("q_measured")
        # v_k = (q_k - q_{k-1}) / period: Drake's discrete LinearSystem whose state is the last
        # reading (from q_start, so the first velocity is no jump), the reading fed through.
        I, Z = np.eye(n), np.zeros((n, n))
        difference = LinearSystem(Z, I, -I / period, I / period, period)
        difference.configure_default_state(q_start)
        difference = builder.AddNamedSystem("velocity_difference", difference)
        builder.Connect(q_meas, difference.get_input_port())
        v_est = difference.get_output_port()
    builder.ExportOutput(q_meas, "iiwa.position_commanded")
    builder.ExportOutput(q_meas, "iiwa.position_measured")
    builder.ExportOutput(v_est, "iiwa.velocity_estimated")
    builder.ExportOutput(command.get_output_port(), "iiwa.torque_commanded")
    builder.ExportOutput(actuation.get_output_port(), "iiwa.torque_measured")
    true_context = None
    if truth is not None:
        true_context = arm_model.CreateDefaultContext()
        apply_inertias(truth, arm_model, arm_model.GetModelInstanceByName("iiwa14"), true_context)
    external = builder.AddNamedSystem("external_torques", ExternalTorques(
        arm_model, {plant.GetBodyByName(arm_model.get_body(b).name(), iiwa).index(): arm_model.get_body(b)
                    for b in arm_model.GetBodyIndices(arm_model.GetModelInstanceByName("iiwa14"))},
        true_context=true_context, noise_std=sensors.torque_noise_N_m))
    builder.Connect(sensed, external.GetInputPort("state"))
    if sensors.torque_noise_N_m > 0:
        torque_noise = builder.AddNamedSystem("torque_noise", RandomSource(RandomDistribution.kGaussian, n, period))
        builder.Connect(torque_noise.get_output_port(), external.GetInputPort("noise"))
    builder.Connect(plant.get_generalized_contact_forces_output_port(iiwa), external.GetInputPort("contact"))
    builder.ExportInput(plant.get_applied_spatial_force_input_port(), "sim.applied_spatial_force")
    builder.ConnectInput("sim.applied_spatial_force", external.GetInputPort("applied_spatial_force"))
    builder.ExportInput(plant.get_applied_generalized_force_input_port(), "sim.applied_generalized_force")
    builder.ConnectInput("sim.applied_generalized_force", external.GetInputPort("applied_generalized_force"))
    builder.ExportOutput(external.get_output_port(), "iiwa.torque_external")

    # Wrist F/T sensor: the weld's reaction force, noise, a per-run bias, a first-order low-pass
    # y_k = a y_{k-1} + (1 - a) u_k sampled at each tick (Drake's discrete LinearSystem; its state
    # starts at the set force: the pen starts pressed on the paper). The sensor delivers the
    # reading of its last tick (one period of latency, as a sampled sensor does): the reading is
    # state, so it depends on no command of the same instant (the reaction force does), and the
    # controller sees the same reading in one process or over the bus.
    weld = pen_weld(plant, pen_body)
    # The sensor is tared with the pen hanging before the run: it removes the true pen's weight
    # (a pen mass error changes the arm's dynamics and the driver's gravity model, not this reading).
    pen_mass = pen_body.default_mass() * (float(truth.mass_factors[-1]) if truth is not None else 1.0)
    wrist = builder.AddNamedSystem("wrist_sensor", WristForceSensor(
        weld.index(), pen, weld.frame_on_child().GetFixedPoseInBodyFrame(),
        pen_mass=pen_mass, gravity_W=plant.gravity_field().gravity_vector(),
        noise_std=sensors.ft_noise_N, bias_std=sensors.ft_bias_N))
    ft_noise = builder.AddNamedSystem("ft_noise", RandomSource(RandomDistribution.kGaussian, 3, period))
    ft_bias = builder.AddNamedSystem("ft_bias", RandomSource(RandomDistribution.kGaussian, 3, BIAS_HOLD_S))
    a = float(np.exp(-2.0 * np.pi * sensors.ft_cutoff_hz * period))
    lowpass = LinearSystem(a * np.eye(3), (1.0 - a) * np.eye(3), np.eye(3), np.zeros((3, 3)), period)
    lowpass.configure_default_state([0.0, 0.0, section.pen_force_N])
    lowpass = builder.AddNamedSystem("wrist_lowpass", lowpass)
    builder.Connect(plant.get_reaction_forces_output_port(), wrist.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_body_poses_output_port(), wrist.GetInputPort("body_poses"))
    builder.Connect(ft_noise.get_output_port(), wrist.GetInputPort("noise"))
    builder.Connect(ft_bias.get_output_port(), wrist.GetInputPort("bias"))
    builder.Connect(wrist.GetOutputPort("f_W"), lowpass.get_input_port())
    builder.ExportOutput(lowpass.get_output_port(), "wrist_ft.force")

    # The simulator's truth: for logs, metrics, checks, ink and the visualizer only.
    trace = builder.AddNamedSystem("pen_trace", PenTrace(pen))
    builder.Connect(plant.get_body_poses_output_port(), trace.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(), trace.GetInputPort("contact_results"))
    builder.ExportOutput(state, "truth.state")
    builder.ExportOutput(trace.pen_tip_port, "truth.pen_tip")
    builder.ExportOutput(trace.contact_force_port, "truth.contact_force")
    builder.ExportOutput(trace.in_contact_port, "truth.in_contact")
    builder.ExportOutput(plant.get_body_poses_output_port(), "truth.body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "truth.contact_results")
    builder.ExportOutput(scene_graph.get_query_output_port(), "truth.query_object")
    diagram = builder.Build()
    diagram.set_name("station")
    # (arm_model stays alive with the systems that use it: pydrake keeps a system's plant.)
    info = {"friction_coefficient": mu, "controller_period": period, "plant_time_step": plant.time_step()}
    set_parameters = None
    if truth is not None:
        bodies = [{"body": b, "mass_factor": float(fm), "inertia_factor": float(fi)}
                  for b, fm, fi in zip(truth.link_bodies, truth.mass_factors, truth.inertia_factors)]
        info["plant"] = {"seed": plant_seed, "bodies": bodies, "coulomb_N_m": truth.coulomb.tolist(),
                         "viscous_N_m_s_per_rad": truth.viscous.tolist(),
                         "actuation_delay_s": section.actuation_delay_s, "actuation_jitter_s": jitter,
                         "sensing_delay_s": errors.sensing_delay_s, "sensing_jitter_s": errors.sensing_jitter_s}

        def set_parameters(root_context):
            apply_inertias(truth, plant, iiwa, plant.GetMyMutableContextFromRoot(root_context))

    return Station(diagram=diagram, plant=plant, scene_graph=scene_graph, model=iiwa, q_initial=q_start,
                   push_points=[(pen, p_PenTip)], info=info, set_parameters=set_parameters)
