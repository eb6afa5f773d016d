"""LeafSystems of the KUKA writing diagram, each against an independent oracle (short horizons)."""

import dataclasses

import numpy as np
import pytest
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import AddMultibodyPlant, ExternallyAppliedSpatialForce, MultibodyPlantConfig
from pydrake.multibody.tree import BodyIndex, MultibodyForces
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cewrite_drake.numerics.frames import WritingPlane
from cewrite_drake.robots.kuka.plan import SURFACE_Z, TABLE_XY
from cewrite_drake.robots.kuka.model import add_arm, make_controller_plant, solve_pen_pose
from cewrite_drake.robots.kuka.systems import (
    PEN_TIP_FRAME, ImpedanceController, PenTrace, p_PenTip,
)
from cewrite_drake.robots.kuka.config import KukaSensors
from cewrite_drake.robots.base import find_subsystem
from cewrite_drake.robots.kuka.station import add_torque_only_driver
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.runner import run
from cewrite_drake.simulation.scenario import Push
from cewrite_drake.simulation.systems import InkTrace, PerturbationInjector


def _eval(diagram, context, system_name, port_name):
    """The value of output port ``port_name`` of the subsystem ``system_name`` in the diagram's ``context``."""
    system = find_subsystem(diagram, system_name)
    return system.GetOutputPort(port_name).Eval(system.GetMyContextFromRoot(context)).copy()


def _input(diagram, context, system_name, port_name):
    """The value the subsystem ``system_name`` sees at its input port ``port_name``."""
    system = find_subsystem(diagram, system_name)
    return system.GetInputPort(port_name).Eval(system.GetMyContextFromRoot(context)).copy()


def test_reference_trajectory_source_interpolates_and_holds(kuka_scenario):
    # The controller's reference inputs in the built diagram (Drake's TrajectorySource through the
    # demultiplexer) against the plan's samples: linear between them, held outside, and the
    # velocity and acceleration zero before and after writing (the plan starts and ends at rest).
    scenario, plan = kuka_scenario(settle_s=0.5, writing_s=4.0)
    assert plan.letter.t_start == 0.5 and plan.letter.t_end == 4.5
    np.testing.assert_array_equal(plan.v_ref[[0, -1]], 0.0)
    np.testing.assert_array_equal(plan.a_ref[[0, -1]], 0.0)
    d = build_writing_diagram(scenario, plan).diagram
    ctx = d.CreateDefaultContext()

    def at(t, name):
        ctx.SetTime(t)
        return _input(d, ctx, "impedance_controller", name)

    for t in (0.0, 0.5, 0.5 + 0.3 * (plan.t[1] - plan.t[0]), 1.2345, 3.3, 4.5, 6.0):
        np.testing.assert_allclose(at(t, "x_ref"), [np.interp(t, plan.t, plan.p_ref[:, j]) for j in range(2)],
                                   atol=1e-12)
        for name, gain in (("K", plan.gains.K), ("D", plan.gains.D)):
            expect = [np.interp(t, plan.t, gain[:, i, j]) for i in range(2) for j in range(2)]
            np.testing.assert_allclose(at(t, name), expect, rtol=1e-12, atol=1e-9)
        for name, ref in (("xdot_ref", plan.v_ref), ("xddot_ref", plan.a_ref)):
            value = at(t, name)
            if t <= 0.5 or t >= 4.5:
                np.testing.assert_array_equal(value, 0.0)
            else:
                np.testing.assert_allclose(value, [np.interp(t, plan.t, ref[:, j]) for j in range(2)], atol=1e-12)
    # The velocity is the derivative of the position (finite differences of the output).
    t, h = 2.0, 1e-4
    xp, xm = at(t + h, "x_ref"), at(t - h, "x_ref")
    np.testing.assert_allclose((xp - xm) / (2 * h), at(t, "xdot_ref"), rtol=0.05, atol=1e-4)


def test_ik_puts_the_pen_where_asked():
    plant = make_controller_plant()
    target = np.array([0.55, 0.05, SURFACE_Z])
    q = solve_pen_pose(plant, target)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    X = plant.GetFrameByName(PEN_TIP_FRAME).CalcPoseInWorld(ctx)
    np.testing.assert_allclose(X.translation(), target, atol=1e-7)
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0, 0, -1], atol=1e-7)  # pen points down


def test_controller_torque_at_rest_is_inverse_dynamics_of_the_pen_force():
    plant = make_controller_plant()
    q = solve_pen_pose(plant, [0.6, 0.0, SURFACE_Z])
    ctl = ImpedanceController(plant, period=1e-3, pen_force=2.0, q_nominal=q)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    X = plant.GetFrameByName(PEN_TIP_FRAME).CalcPoseInWorld(ctx)
    tau = ctl.torque(np.concatenate([q, np.zeros(7)]), X.translation()[:2], np.zeros(2), np.zeros(2),
                     np.array([800.0, 0, 0, 800]), np.array([50.0, 0, 0, 50]), 2.0)
    # Oracle: inverse dynamics with zero acceleration and the table's reaction (+2 N up at the tip):
    # the motors must hold gravity and press the tip down with 2 N. The command is the torque
    # beyond gravity: the driver adds its compensation -tau_g (torque-only mode).
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(ctx, forces)  # gravity (a force element), damping (v = 0)
    pen = plant.GetBodyByName("pen")
    X_WB = plant.EvalBodyPoseInWorld(ctx, pen)
    p_BoP_W = X_WB.rotation().multiply(p_PenTip)
    F_Bo_W = SpatialForce(np.zeros(3), [0, 0, 2.0]).Shift(-p_BoP_W)
    pen.AddInForce(ctx, np.zeros(3), F_Bo_W, plant.world_frame(), forces)
    expected = plant.CalcInverseDynamics(ctx, np.zeros(7), forces)
    np.testing.assert_allclose(tau - plant.CalcGravityGeneralizedForces(ctx), expected, atol=1e-8)


def _forward_acceleration(plant, ctx, x, tau, f_W, generalized=None):
    """Drake's vdot (7,) of the controller plant at the state x under the command tau with the
    driver's gravity compensation, the force f_W (3,) [N] at the pen tip and an optional
    generalized force (7,) [N m] (``ctx`` may carry parameters, e.g. joint damping)."""
    plant.SetPositionsAndVelocities(ctx, x)
    plant.get_actuation_input_port().FixValue(ctx, tau - plant.CalcGravityGeneralizedForces(ctx))
    if generalized is not None:
        plant.get_applied_generalized_force_input_port().FixValue(ctx, generalized)
    push = ExternallyAppliedSpatialForce()
    push.body_index = plant.GetBodyByName("pen").index()
    push.p_BoBq_B = p_PenTip
    push.F_Bq_W = SpatialForce(np.zeros(3), f_W)
    plant.get_applied_spatial_force_input_port().FixValue(ctx, [push])
    return plant.EvalTimeDerivatives(ctx).get_generalized_velocity().CopyToVector()


def test_model_acceleration_is_drakes_forward_dynamics_under_the_torque_and_the_force():
    # Oracle: Drake's continuous forward dynamics of the controller plant (gravity, Coriolis, joint
    # damping) under the commanded torque with the driver's gravity compensation and the measured
    # force applied at the pen tip.
    plant = make_controller_plant()
    rng = np.random.default_rng(4)
    q0 = solve_pen_pose(plant, [0.6, 0.0, SURFACE_Z])
    ctl = ImpedanceController(plant, period=2e-3, pen_force=2.0, q_nominal=q0)
    for _ in range(3):
        x = np.concatenate([q0 + 0.05 * rng.normal(size=7), 0.2 * rng.normal(size=7)])
        f_W = rng.normal(size=3)
        tau, _, a = ctl.command(x, [0.6, 0.01], [0.02, 0.0], [0.1, -0.1], [900.0, 50, 50, 700], [40.0, 2, 2, 30],
                                2.0, f_W=f_W)
        vdot = _forward_acceleration(plant, plant.CreateDefaultContext(), x, tau, f_W)
        np.testing.assert_allclose(a, vdot, rtol=1e-9, atol=1e-9 * np.abs(vdot).max())


def test_friction_compensation_is_the_closed_form_and_the_model_acceleration_of_that_arm():
    # Oracle 1, closed form: the command with the friction model differs from the one without by
    # (b - b_files) v + tau_c tanh(v / v_c), joint by joint.
    # Oracle 2: the model acceleration is Drake's forward dynamics of an arm whose joint damping
    # is b (a Context parameter) and whose Coulomb friction -tau_c tanh(v / v_c) acts as a
    # generalized force: the arm the controller believes it drives.
    plant = make_controller_plant()
    rng = np.random.default_rng(7)
    q0 = solve_pen_pose(plant, [0.6, 0.0, SURFACE_Z])
    b = np.array([0.7, 0.7, 0.42, 0.42, 0.21, 0.14, 0.14])
    c = np.array([0.8, 0.8, 0.5, 0.5, 0.3, 0.2, 0.2])
    v_c = 0.03
    plain = ImpedanceController(plant, period=2e-3, pen_force=2.0, q_nominal=q0)
    ctl = ImpedanceController(plant, period=2e-3, pen_force=2.0, q_nominal=q0, joint_viscous=b, joint_coulomb=c,
                              coulomb_velocity=v_c)
    b_files = np.array([plant.get_joint(plant.GetJointByName(f"iiwa_joint_{i}").index()).default_damping()
                        for i in range(1, 8)])
    for scale in (0.01, 0.3):  # inside the tanh's linear range and out at speed
        x = np.concatenate([q0 + 0.05 * rng.normal(size=7), scale * rng.normal(size=7)])
        v = x[7:]
        args = (x, [0.6, 0.01], [0.02, 0.0], [0.1, -0.1], [900.0, 50, 50, 700], [40.0, 2, 2, 30], 2.0)
        f_W = rng.normal(size=3)
        tau, _, a = ctl.command(*args, f_W=f_W)
        tau0, _, _ = plain.command(*args, f_W=f_W)
        expected = (b - b_files) * v + c * np.tanh(v / v_c)
        np.testing.assert_allclose(tau - tau0, expected, rtol=1e-9, atol=1e-12)
        ctx = plant.CreateDefaultContext()
        for i, b_i in enumerate(b):
            plant.GetJointByName(f"iiwa_joint_{i + 1}").SetDampingVector(ctx, [b_i])
        vdot = _forward_acceleration(plant, ctx, x, tau, f_W, generalized=-c * np.tanh(v / v_c))
        np.testing.assert_allclose(a, vdot, rtol=1e-9, atol=1e-9 * np.abs(vdot).max())
    with pytest.raises(ValueError):
        ImpedanceController(plant, period=2e-3, pen_force=2.0, q_nominal=q0, joint_coulomb=c[:3])


def test_disturbance_compensation_cancels_the_disturbance_in_drakes_forward_dynamics():
    # Oracle: Drake's forward dynamics of the controller plant under the command with the
    # cancellation of d_hat, with the disturbance torque M d_hat acting on the arm (what the filter
    # estimated is there): the arm accelerates as the command without any disturbance says, and
    # the model acceleration reported is that one minus g d_hat (what the filter's model adds d to).
    plant = make_controller_plant()
    rng = np.random.default_rng(11)
    q0 = solve_pen_pose(plant, [0.6, 0.0, SURFACE_Z])
    ctl = ImpedanceController(plant, period=2e-3, pen_force=2.0, q_nominal=q0, disturbance_gain=1.0)
    half = ImpedanceController(plant, period=2e-3, pen_force=2.0, q_nominal=q0, disturbance_gain=0.5)
    assert ctl.HasInputPort("disturbance") and not ImpedanceController(
        plant, period=2e-3, pen_force=2.0, q_nominal=q0).HasInputPort("disturbance")
    x = np.concatenate([q0 + 0.05 * rng.normal(size=7), 0.2 * rng.normal(size=7)])
    d_hat = rng.normal(size=7)
    args = (x, [0.6, 0.01], [0.02, 0.0], [0.1, -0.1], [900.0, 50, 50, 700], [40.0, 2, 2, 30], 2.0)
    tau, _, a = ctl.command(*args, disturbance=d_hat)
    _, _, a_free = ctl.command(*args)
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, x)
    plant.get_actuation_input_port().FixValue(ctx, tau - plant.CalcGravityGeneralizedForces(ctx))
    plant.get_applied_generalized_force_input_port().FixValue(ctx, plant.CalcMassMatrix(ctx) @ d_hat)
    vdot = plant.EvalTimeDerivatives(ctx).get_generalized_velocity().CopyToVector()
    np.testing.assert_allclose(vdot, a_free, rtol=1e-9, atol=1e-9 * np.abs(vdot).max())
    np.testing.assert_allclose(a, a_free - d_hat, rtol=1e-9, atol=1e-12)
    _, _, a_half = half.command(*args, disturbance=d_hat)
    np.testing.assert_allclose(a_half, a_free - 0.5 * d_hat, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError):
        ImpedanceController(plant, period=2e-3, pen_force=2.0, q_nominal=q0, disturbance_gain=1.5)


def _free_arm_loop(plan, K: float, push: Push | None, end: float):
    """Arm + pen without table: the controller holds the plan's start point 5 cm above the table
    height; optional push on the pen tip. Returns (p0, t, pen tip (N, 3), in contact (N,))."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    iiwa = add_arm(plant)
    plant.Finalize()
    cplant = make_controller_plant()
    p0 = np.array([plan.p_ref[0, 0], plan.p_ref[0, 1], 0.15])
    q0 = solve_pen_pose(cplant, p0)
    ctl = builder.AddNamedSystem("impedance_controller", ImpedanceController(cplant, period=1e-3, pen_force=0.0, q_nominal=q0))
    sources = {
        "x_ref": p0[:2], "xdot_ref": np.zeros(2), "xddot_ref": np.zeros(2),
        "K": np.array([K, 0, 0, K]), "D": np.full(4, 2 * np.sqrt(K * 3.0)) * [1, 0, 0, 1],
    }
    for name, value in sources.items():
        src = builder.AddNamedSystem(name, ConstantVectorSource(value))
        builder.Connect(src.get_output_port(), ctl.GetInputPort(name))
    builder.Connect(plant.get_state_output_port(iiwa), ctl.GetInputPort("iiwa.state"))
    command, _ = add_torque_only_driver(builder, plant, iiwa, cplant)  # the driver adds -tau_g
    builder.Connect(ctl.GetOutputPort("iiwa.torque"), command.get_input_port())
    pen = plant.GetBodyByName("pen").index()
    no_force = builder.AddNamedSystem("wrist_force", ConstantVectorSource(np.zeros(3)))  # no table
    builder.Connect(no_force.get_output_port(), ctl.GetInputPort("f_W"))
    letter = plan.letter
    pushes = builder.AddNamedSystem(
        "perturbations", PerturbationInjector([push] if push else [], t=letter.t, tangent=letter.tangent,
                                              normal=letter.normal, points=[(pen, p_PenTip)])
    )
    builder.Connect(pushes.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    trace = builder.AddNamedSystem("pen_trace", PenTrace(pen))
    builder.Connect(plant.get_body_poses_output_port(), trace.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(), trace.GetInputPort("contact_results"))
    tip_log = LogVectorOutput(trace.GetOutputPort("pen_tip"), builder, 0.005)
    contact_log = LogVectorOutput(trace.GetOutputPort("in_contact"), builder, 0.005)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), iiwa, q0)
    sim.AdvanceTo(end)
    tip = tip_log.FindLog(ctx)
    return p0, tip.sample_times(), tip.data().T, contact_log.FindLog(ctx).data()[0]


def test_controller_holds_a_pose_under_gravity(kuka_scenario):
    _, plan = kuka_scenario(settle_s=5.0, writing_s=1.0)
    p0, t, tip, in_contact = _free_arm_loop(plan, 1000.0, None, 0.4)
    drift = np.linalg.norm(tip - p0, axis=1)
    assert drift.max() < 2e-4, drift.max()  # < 0.2 mm: gravity compensated, pen held
    assert np.all(in_contact == 0)  # no table, no contact


def test_push_moves_the_pen_by_F_over_K_and_it_recovers(kuka_scenario):
    _, plan = kuka_scenario(settle_s=5.0, writing_s=1.0)
    K, F = 1000.0, 4.0
    push = Push(window=[0.05, 0.65], direction="fixed", vector=[0, 1, 0], magnitude_N=F)
    p0, t, tip, _ = _free_arm_loop(plan, K, push, 1.2)
    dy = tip[:, 1] - p0[1]
    held = (t > 0.5) & (t < 0.64)
    np.testing.assert_allclose(dy[held], F / K, rtol=0.05)  # static stiffness is the LQR stiffness
    assert abs(dy[-1]) < 0.1 * F / K  # recovered after the push


def test_perturbation_directions_windows_and_application_points(kuka_scenario):
    _, plan = kuka_scenario()
    letter = plan.letter
    pushes = [
        Push(window=[1.0, 1.5], direction="normal", magnitude_N=3.0),
        Push(window=[2.0, 2.5], direction="tangent", magnitude_N=2.0),
        Push(window=[3.0, 3.5], direction="fixed", vector=[0, 0, 2], magnitude_N=1.0),
        Push(window=[4.0, 4.5], direction="fixed", vector=[1, 0, 0], magnitude_N=5.0, profile="gaussian", hold_s=0.05),
    ]
    # Two application points (any body indices: the injector does not touch a plant).
    points = [(BodyIndex(10), np.array([0.0, 0.0, 0.1])), (BodyIndex(11), np.zeros(3))]
    inj = PerturbationInjector(pushes, t=letter.t, tangent=letter.tangent, normal=letter.normal, points=points)
    (noise,) = inj.noise_ports()
    ctx = inj.CreateDefaultContext()
    noise.FixValue(ctx, [0.7])  # the unit Gaussian of the gaussian push (RandomSource in the diagram)

    def force(t):
        ctx.SetTime(t)
        return inj.GetOutputPort("force").Eval(ctx).copy()

    i = int(np.searchsorted(plan.t, 1.2))
    np.testing.assert_allclose(force(1.2), 3.0 * np.append(plan.normal[i], 0.0))
    i = int(np.searchsorted(plan.t, 2.2))
    np.testing.assert_allclose(force(2.2), 2.0 * np.append(plan.tangent[i], 0.0))
    np.testing.assert_allclose(force(3.2), [0, 0, 1.0])
    np.testing.assert_allclose(force(4.2), [5.0 * 0.7, 0, 0])
    for t in (0.5, 1.5, 2.7, 3.6, 4.5, 5.0):
        np.testing.assert_array_equal(force(t), 0.0)
    # The spatial forces: split equally among the points, none outside the windows.
    ctx.SetTime(3.2)
    forces = inj.GetOutputPort("spatial_forces").Eval(ctx)
    assert [int(f.body_index) for f in forces] == [10, 11]
    for f, (_, p_BQ) in zip(forces, points):
        np.testing.assert_array_equal(f.p_BoBq_B, p_BQ)
        np.testing.assert_allclose(f.F_Bq_W.translational(), [0, 0, 0.5])
        np.testing.assert_array_equal(f.F_Bq_W.rotational(), 0.0)
    ctx.SetTime(3.6)
    assert inj.GetOutputPort("spatial_forces").Eval(ctx) == []


def test_gaussian_push_is_seeded_by_the_scenario(kuka_scenario):
    # The gaussian push's draws come from Drake's RandomSource, seeded through SetRandomContext
    # from the scenario's random_seed: the same seed gives the same pushes (and pen), another
    # seed other pushes; held for hold_s, a new draw each hold, N(0, magnitude^2).
    # (Pushed while the pen rests at the start point: the test is about the draws, not the writing.)
    push = Push(window=[0.05, 0.15], direction="normal", magnitude_N=2.0, profile="gaussian", hold_s=0.01)
    scenario, plan = kuka_scenario(settle_s=0.2, writing_s=0.1, hold_s=0.0, perturbations=[push])
    a, b = run(scenario, plan=plan, end_time=0.2), run(scenario, plan=plan, end_time=0.2)
    other = run(dataclasses.replace(scenario, random_seed=1), plan=plan, end_time=0.2)
    np.testing.assert_array_equal(a.trace["push"], b.trace["push"])
    np.testing.assert_array_equal(a.trace["pen_tip"], b.trace["pen_tip"])
    t = a.trace["time"]
    inside = (t >= 0.05 + 1e-9) & (t < 0.15 - 1e-9)
    assert np.all(np.linalg.norm(a.trace["push"][~((t >= 0.05 - 1e-9) & (t < 0.15 + 1e-9))], axis=1) == 0)
    assert not np.allclose(a.trace["push"][inside], other.trace["push"][inside])
    # The push is along the local normal (in the plane), with one signed magnitude per hold period.
    f = a.trace["push"][inside]
    np.testing.assert_array_equal(f[:, 2], 0.0)
    signed = np.einsum("ni,ni->n", f, np.asarray([plan.letter.normal[min(np.searchsorted(plan.t, s), len(plan.t) - 1)]
                                                  for s in t[inside]]))
    np.testing.assert_allclose(np.abs(signed), np.linalg.norm(f, axis=1), rtol=1e-9)
    per_hold = {}  # a log sample at k * hold_s is published before that time's new draw
    for s, v in zip(t[inside], signed):
        per_hold.setdefault(int(np.ceil(s / 0.01 - 1e-9)), set()).add(round(float(v), 9))
    assert all(len(v) == 1 for v in per_hold.values()), per_hold  # held between draws
    draws = [next(iter(v)) for v in per_hold.values()]
    assert len(per_hold) >= 9 and len(set(draws)) == len(draws)  # a new draw every hold
    assert np.all(np.abs(draws) < 5 * 2.0)


def test_pen_trace_and_force_sensor_report_contact_and_drake_kinematics(kuka_scenario):
    scenario, plan = kuka_scenario(settle_s=1.0, sensors=KukaSensors(ft_noise_N=0.0, ft_bias_N=0.0))
    built = build_writing_diagram(scenario, plan)
    d = built.diagram
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    pc = built.plant.GetMyMutableContextFromRoot(ctx)
    built.plant.SetPositions(pc, built.ports.model, built.ports.q_initial)
    sim.AdvanceTo(0.3)
    tip = d.GetOutputPort("pen.tip").Eval(ctx)
    f = _eval(d, ctx, "pen_trace", "contact_force")
    X = built.plant.GetFrameByName(PEN_TIP_FRAME).CalcPoseInWorld(pc)
    np.testing.assert_allclose(tip, X.translation(), atol=1e-12)
    assert _eval(d, ctx, "pen_trace", "in_contact")[0] == 1.0  # touching
    assert f[2] == pytest.approx(2.0, rel=0.15)  # the table pushes back with the pen force
    assert abs(tip[2] - SURFACE_Z) < 1e-3
    # Contact force = sum over Drake's own contact results.
    results = built.plant.get_contact_results_output_port().Eval(pc)
    total = sum(results.point_pair_contact_info(i).contact_force() for i in range(results.num_point_pair_contacts()))
    assert abs(abs(total[2]) - f[2]) < 1e-9
    # The wrist sensor (noise and bias off): the weld's reaction force with the pen's weight
    # compensated is the contact force of Drake's contact results (the pen at rest: its inertial
    # force is below a millinewton), and its low-passed reading is what the regulator reads.
    f_wrist = _eval(d, ctx, "wrist_sensor", "f_W")
    np.testing.assert_allclose(f_wrist, f, atol=2e-3)
    assert _input(d, ctx, "impedance_controller", "f_W")[2] == pytest.approx(f[2], rel=0.02)
    # Lifted pen (tip 5 mm above the paper, at rest): the next step has no contact, no force.
    # (Drake's discrete plant reports the contact of its last step, as a sensor would.)
    q_up = solve_pen_pose(make_controller_plant(), [plan.p_ref[0, 0], plan.p_ref[0, 1], SURFACE_Z + 0.005])
    built.plant.SetPositions(pc, built.ports.model, q_up)
    built.plant.SetVelocities(pc, built.ports.model, np.zeros(7))
    sim.AdvanceTo(0.3 + 1e-3)
    assert _eval(d, ctx, "pen_trace", "in_contact")[0] == 0.0
    np.testing.assert_array_equal(_eval(d, ctx, "pen_trace", "contact_force"), 0.0)
    assert abs(_eval(d, ctx, "wrist_sensor", "f_W")[2]) < 0.05  # only the lifted pen's inertia


def test_force_regulator_pi_step_clamp_and_freeze():
    plant = make_controller_plant()
    q = solve_pen_pose(plant, [0.6, 0.0, SURFACE_Z])
    ctl = ImpedanceController(plant, period=1e-3, pen_force=2.0, q_nominal=q, force_kp=1.5, force_ki=40.0, force_i_max=0.1)
    f, i = ctl.normal_force_command(1.5, 0.02)  # pressing 0.5 N too lightly
    assert i == pytest.approx(0.02 + 40.0 * 1e-3 * 0.5)
    assert f == pytest.approx(2.0 + 1.5 * 0.5 + i)
    assert ctl.normal_force_command(2.0, 0.03) == pytest.approx((2.03, 0.03))  # no error: feedforward + integral
    assert ctl.normal_force_command(0.0, 0.05)[1] == 0.05  # lifted: the integral is frozen
    assert ctl.normal_force_command(-1e3, 0.0)[1] == 0.0
    assert ctl.normal_force_command(100.0, 0.0)[1] == -0.1  # clamped (anti-windup)
    assert ctl.normal_force_command(-100.0, 0.09)[1] == 0.09  # negative reading: not touching
    off = ImpedanceController(plant, period=1e-3, pen_force=2.0, q_nominal=q, force_kp=0.0, force_ki=0.0)
    assert off.normal_force_command(1.0, 0.0) == (2.0, 0.0)  # kp = ki = 0: the old feedforward


@pytest.mark.slow
def test_force_regulator_holds_the_set_force_while_writing(kuka_scenario):
    # Closed loop on the test letter, 5 cm, written fast (1.5 s): the regulator holds its sensor's
    # mean reading at the 2 N set force within 1 %; with an unbiased sensor the true contact force
    # (Drake's) is then within 1 % too, and with a biased one it is off by the bias the regulator
    # cannot see (the sensor's reading is on target, the truth is not).
    errors = {}
    for name, bias in {"unbiased": 0.0, "biased": 0.3}.items():
        scenario, plan = kuka_scenario(settle_s=0.3, writing_s=1.5, hold_s=0.0, letter_height_m=0.05,
                                       sensors=KukaSensors(ft_bias_N=bias), random_seed=3)
        r = run(scenario, plan=plan)
        w = r.trace["writing"]
        fz = r.trace["contact_force"][w, 2]
        errors[name] = fz.mean() - 2.0
        assert r.metrics["pen_force_mean_N"] == pytest.approx(fz.mean())
        assert r.metrics["pen_force_sensor_mean_N"] == pytest.approx(2.0, rel=0.01)
        assert r.metrics["contact_fraction"] == 1.0 and r.metrics["pen_force_min_N"] > 0.5
    assert abs(errors["unbiased"]) < 0.01 * 2.0, errors
    assert abs(errors["biased"]) > 5 * abs(errors["unbiased"]), errors


def test_controller_plant_context_follows_the_state_input_of_each_context():
    # The controller plant's context lives in the system's Context (a cache entry): a changed
    # state input in one context, or another context, must never see a stale plant state.
    plant = make_controller_plant()
    q = solve_pen_pose(plant, [0.6, 0.0, SURFACE_Z])
    ctl = ImpedanceController(plant, period=1e-3, pen_force=2.0, q_nominal=q)
    ref = dict(x_ref=[0.61, 0.01], xdot_ref=[0.02, 0.0], xddot_ref=[0.0, 0.1], K=[900.0, 0, 0, 700], D=[40.0, 0, 0, 30])
    contexts = [ctl.CreateDefaultContext(), ctl.CreateDefaultContext()]
    for c in contexts:
        for name, value in ref.items():
            ctl.GetInputPort(name).FixValue(c, np.asarray(value, dtype=float))
        ctl.GetInputPort("f_W").FixValue(c, [0.0, 0.0, 1.5])  # 0.5 N short of the set force
    rng = np.random.default_rng(0)
    states = [np.concatenate([q + rng.uniform(-0.1, 0.1, 7), rng.uniform(-0.3, 0.3, 7)]) for _ in range(4)]
    for k, x in enumerate(states):  # alternate contexts, change the input every time
        c = contexts[k % 2]
        ctl.GetInputPort("iiwa.state").FixValue(c, x)
        update = ctl.EvalUniquePeriodicDiscreteUpdate(c)
        tau = update.get_vector(0).CopyToVector()
        f_cmd, integral = ctl.normal_force_command(1.5, 0.0)  # one PI step from the context's zero integral
        expected = ctl.torque(x, *(np.asarray(ref[n], dtype=float) for n in ("x_ref", "xdot_ref", "xddot_ref", "K", "D")), f_cmd)
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-9)
        assert update.get_vector(1).GetAtIndex(0) == pytest.approx(integral) and integral > 0


def test_ink_trace_draws_only_while_the_pen_is_on_the_paper():
    from pydrake.geometry import Meshcat
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    # A pen tip moving along x: pressed 0.1 mm into the paper for t < 0.2 s, 1.5 mm above it
    # (within the 2 mm tolerance) until 0.3 s, lifted 5 mm after that.
    plane = WritingPlane(np.array([TABLE_XY[0], TABLE_XY[1], SURFACE_Z]), np.eye(3)[:, :2])
    times = np.arange(0.0, 0.401, 0.01)
    tip = np.zeros((3, len(times)))
    tip[0] = 0.5 + 0.1 * times
    tip[2] = SURFACE_Z + np.where(times < 0.2 - 1e-9, -1e-4, np.where(times < 0.3 - 1e-9, 1.5e-3, 5e-3))
    meshcat = Meshcat()
    builder = DiagramBuilder()
    src = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, tip)))
    ink = builder.AddSystem(InkTrace(meshcat, plane=plane, period=0.05, tolerance=0.002))
    builder.Connect(src.get_output_port(), ink.pen_tip_port)
    assert ink.pen_base_port is None and ink.num_input_ports() == 1  # no pen_length: no pen drawn
    diagram = builder.Build()
    assert diagram.CreateDefaultContext().num_abstract_states() == 1  # the current piece's samples
    sim = Simulator(diagram)
    sim.AdvanceTo(0.4)
    # A sample every 0.05 s, a ribbon of the samples on the paper every 0.1 s (pieces 1, 2, 3 at
    # 0.1, 0.2, 0.3 s; the last with the two samples of 0.2 and 0.25 s before the lift); none after.
    drawn = [k for k in range(0, 6) if meshcat.HasPath(f"/drake/ink/ribbons/{k:05d}_0")]
    assert drawn == [1, 2, 3]
    vertices, faces = ink.ribbon(np.array([[0.0, 0.0, SURFACE_Z], [0.01, 0.0, SURFACE_Z], [0.02, 0.0, SURFACE_Z]]))
    assert vertices.shape == (3, 6) and faces.shape == (3, 4)
    np.testing.assert_allclose(np.abs(vertices[1]), 0.0006)  # half the ink's width across the path, on the paper
    assert not meshcat.HasPath("/drake/ink/pen")
