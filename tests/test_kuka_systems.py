"""LeafSystems of the KUKA writing diagram, each against an independent oracle (short horizons)."""

import dataclasses

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from cewrite_drake.artifacts import CostModel
from cewrite_drake.core.frames import local_to_global, tangent_normal
from cewrite_drake.data import load_lasa
from cewrite_drake.kuka.diagram import add_arm, make_controller_plant, solve_pen_pose
from cewrite_drake.kuka.plan import SURFACE_Z, make_plan
from cewrite_drake.kuka.scenario import KukaScenario, LetterSource, Perturbation
from cewrite_drake.kuka.systems import (
    ImpedanceController, PEN_TIP_FRAME, PenForceSensor, PenTrace, PerturbationInjector, ReferenceSource,
    _rotation_error, p_PenTip,
)


def make_cost(shape: str = "GShape") -> CostModel:
    """A cost model without encoding: the demos' mean as x_ref and a weight pattern along it."""
    demos = load_lasa(shape).positions
    x_ref = demos.mean(axis=0)
    T = len(x_ref)
    s = np.linspace(0, 1, T)
    q_local = np.stack([0.05 + 0.2 * s, 0.05 + 0.5 * np.sin(np.pi * s) ** 2], axis=1)
    tangent, normal = tangent_normal(x_ref)
    return CostModel(
        t=s, x_ref=x_ref, Q=local_to_global(q_local, tangent, normal), q_local=q_local, demos=demos,
        nll_history=np.zeros(1), meta={"source": f"test:{shape}"},
    )


def make_test_scenario(**changes):
    """A scenario and its plan on the test cost model (no artifact file: the plan is made here)."""
    scenario = KukaScenario(letter=LetterSource(artifact="unused.npz"), **changes)
    return scenario, make_plan(scenario, make_cost())


def make_test_plan(**changes):
    return make_test_scenario(**changes)[1]


def test_reference_source_interpolates_and_holds():
    plan = make_test_plan(settle_s=0.5, writing_duration_s=4.0)
    ref = ReferenceSource(plan)
    ctx = ref.CreateDefaultContext()
    for t in (0.0, 0.5, 1.2345, 3.3, 4.5, 6.0):
        ctx.SetTime(t)
        x = ref.GetOutputPort("x_ref").Eval(ctx)
        expect = [np.interp(t, plan.t, plan.p_ref[:, j]) for j in range(2)]
        np.testing.assert_allclose(x, expect, atol=1e-12)
        K = ref.GetOutputPort("K").Eval(ctx).reshape(2, 2)
        np.testing.assert_allclose(K[0, 0], np.interp(t, plan.t, plan.gains.K[:, 0, 0]), rtol=1e-12)
        v = ref.GetOutputPort("xdot_ref").Eval(ctx)
        if t <= 0.5 or t >= 4.5:
            np.testing.assert_array_equal(v, 0.0)
        else:
            np.testing.assert_allclose(v, [np.interp(t, plan.t, plan.v_ref[:, j]) for j in range(2)], atol=1e-12)
    # The velocity is the derivative of the position (finite differences of the output).
    t, h = 2.0, 1e-4
    ctx.SetTime(t + h)
    xp = ref.GetOutputPort("x_ref").Eval(ctx).copy()
    ctx.SetTime(t - h)
    xm = ref.GetOutputPort("x_ref").Eval(ctx).copy()
    ctx.SetTime(t)
    np.testing.assert_allclose((xp - xm) / (2 * h), ref.GetOutputPort("xdot_ref").Eval(ctx), rtol=0.05, atol=1e-4)


def test_rotation_error_is_drakes_axis_angle():
    from pydrake.math import RollPitchYaw, RotationMatrix

    rng = np.random.default_rng(3)
    for _ in range(200):
        R = RotationMatrix(RollPitchYaw(rng.uniform(-1.5, 1.5, 3)))
        aa = R.ToAngleAxis()
        np.testing.assert_allclose(_rotation_error(R.matrix()), aa.angle() * aa.axis(), atol=1e-9)
    from pydrake.common.eigen_geometry import AngleAxis

    for axis in ([1, 0, 0], [0, 1, 0], [1, 2, -2]):  # half turns: the axis is read off R + I
        axis = np.asarray(axis, float) / np.linalg.norm(axis)
        R = RotationMatrix(AngleAxis(np.pi, axis)).matrix()
        e = _rotation_error(R)
        assert np.linalg.norm(e) == pytest.approx(np.pi)
        np.testing.assert_allclose(RotationMatrix(AngleAxis(np.pi, e / np.pi)).matrix(), R, atol=1e-9)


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
    # the motors must hold gravity and press the tip down with 2 N.
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(ctx, forces)  # gravity (a force element), damping (v = 0)
    pen = plant.GetBodyByName("pen")
    from pydrake.multibody.math import SpatialForce

    X_WB = plant.EvalBodyPoseInWorld(ctx, pen)
    p_BoP_W = X_WB.rotation().multiply(p_PenTip)
    F_Bo_W = SpatialForce(np.zeros(3), [0, 0, 2.0]).Shift(-p_BoP_W)
    pen.AddInForce(ctx, np.zeros(3), F_Bo_W, plant.world_frame(), forces)
    expected = plant.CalcInverseDynamics(ctx, np.zeros(7), forces)
    np.testing.assert_allclose(tau, expected, atol=1e-8)


def _free_arm_loop(K: float, push: Perturbation | None, end: float):
    """Arm + pen without table: the controller holds the start point; optional push on the tip."""
    plan = make_test_plan(settle_s=5.0, writing_duration_s=1.0)  # reference holds the start point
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
    builder.Connect(ctl.GetOutputPort("iiwa.torque"), plant.get_actuation_input_port(iiwa))
    sensor = builder.AddNamedSystem("pen_force_sensor", PenForceSensor(plant.GetBodyByName("pen").index()))
    builder.Connect(plant.get_contact_results_output_port(), sensor.GetInputPort("contact_results"))
    builder.Connect(sensor.GetOutputPort("f_normal"), ctl.GetInputPort("f_normal"))
    pushes = builder.AddNamedSystem(
        "perturbations", PerturbationInjector(plan, [push] if push else [], pen_body_index=plant.GetBodyByName("pen").index(), seed=0)
    )
    builder.Connect(pushes.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    trace = builder.AddNamedSystem("pen_trace", PenTrace(plant.GetBodyByName("pen").index()))
    builder.Connect(plant.get_body_poses_output_port(), trace.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(), trace.GetInputPort("contact_results"))
    log = LogVectorOutput(trace.GetOutputPort("trace"), builder, 0.005)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), iiwa, q0)
    sim.AdvanceTo(end)
    data = log.FindLog(ctx)
    return p0, data.sample_times(), data.data().T


def test_controller_holds_a_pose_under_gravity():
    p0, t, tr = _free_arm_loop(1000.0, None, 0.4)
    drift = np.linalg.norm(tr[:, :3] - p0, axis=1)
    assert drift.max() < 2e-4, drift.max()  # < 0.2 mm: gravity compensated, pen held
    assert np.all(tr[:, 6] == 0)  # no table, no contact


def test_push_moves_the_pen_by_F_over_K_and_it_recovers():
    K, F = 1000.0, 4.0
    push = Perturbation(window=[0.05, 0.65], direction="fixed", vector=[0, 1, 0], magnitude_N=F)
    p0, t, tr = _free_arm_loop(K, push, 1.2)
    dy = tr[:, 1] - p0[1]
    held = (t > 0.5) & (t < 0.64)
    np.testing.assert_allclose(dy[held], F / K, rtol=0.05)  # static stiffness is the LQR stiffness
    assert abs(dy[-1]) < 0.1 * F / K  # recovered after the push


def test_perturbation_directions_windows_and_seeds():
    plan = make_test_plan()
    pen = 10  # any index: force_at does not touch the plant
    pushes = [
        Perturbation(window=[1.0, 1.5], direction="normal", magnitude_N=3.0),
        Perturbation(window=[2.0, 2.5], direction="tangent", magnitude_N=2.0),
        Perturbation(window=[3.0, 3.5], direction="fixed", vector=[0, 0, 2], magnitude_N=1.0),
        Perturbation(window=[4.0, 4.5], direction="fixed", vector=[1, 0, 0], magnitude_N=5.0, profile="gaussian", hold_s=0.05),
    ]
    inj = PerturbationInjector(plan, pushes, pen_body_index=pen, seed=7)
    i = int(np.searchsorted(plan.t, 1.2))
    np.testing.assert_allclose(inj.force_at(1.2), 3.0 * np.append(plan.normal[i], 0.0))
    i = int(np.searchsorted(plan.t, 2.2))
    np.testing.assert_allclose(inj.force_at(2.2), 2.0 * np.append(plan.tangent[i], 0.0))
    np.testing.assert_allclose(inj.force_at(3.2), [0, 0, 1.0])
    for t in (0.5, 1.5, 2.7, 3.6, 5.0):
        np.testing.assert_array_equal(inj.force_at(t), 0.0)
    g = np.array([inj.force_at(4.0 + 0.05 * k + 0.01)[0] for k in range(10)])
    again = PerturbationInjector(plan, pushes, pen_body_index=pen, seed=7)
    other = PerturbationInjector(plan, pushes, pen_body_index=pen, seed=8)
    np.testing.assert_array_equal(g, [again.force_at(4.0 + 0.05 * k + 0.01)[0] for k in range(10)])
    assert not np.allclose(g, [other.force_at(4.0 + 0.05 * k + 0.01)[0] for k in range(10)])
    assert len(set(np.round(g, 9))) == 10 and np.all(np.abs(g) < 5.0 * 5)


def test_pen_trace_and_force_sensor_report_contact_and_drake_kinematics():
    scenario, plan = make_test_scenario(settle_s=1.0)
    from cewrite_drake.kuka.diagram import build_kuka_writing_diagram

    built = build_kuka_writing_diagram(scenario=scenario, plan=plan)
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    pc = built.plant.GetMyMutableContextFromRoot(ctx)
    built.plant.SetPositions(pc, built.iiwa, built.q_start)
    sim.AdvanceTo(0.3)
    tr = built.diagram.GetOutputPort("pen.trace").Eval(ctx)
    X = built.plant.GetFrameByName(PEN_TIP_FRAME).CalcPoseInWorld(pc)
    np.testing.assert_allclose(tr[:3], X.translation(), atol=1e-12)
    assert tr[6] == 1.0  # touching
    assert tr[5] == pytest.approx(2.0, rel=0.15)  # the table pushes back with the pen force
    assert abs(tr[2] - SURFACE_Z) < 1e-3
    # Contact force = sum over Drake's own contact results.
    results = built.plant.get_contact_results_output_port().Eval(pc)
    total = sum(results.point_pair_contact_info(i).contact_force() for i in range(results.num_point_pair_contacts()))
    assert abs(abs(total[2]) - tr[5]) < 1e-9
    # The force sensor: the normal force on the flat table is the vertical force on the pen.
    f_n = built.diagram.GetOutputPort("pen.f_normal").Eval(ctx)[0]
    assert f_n == pytest.approx(tr[5], rel=1e-9) and f_n > 0
    # Lifted pen (tip 5 mm above the paper, at rest): the next step has no contact, no force.
    # (Drake's discrete plant reports the contact of its last step, as a sensor would.)
    q_up = solve_pen_pose(built.controller_plant, [plan.p_ref[0, 0], plan.p_ref[0, 1], SURFACE_Z + 0.005])
    built.plant.SetPositions(pc, built.iiwa, q_up)
    built.plant.SetVelocities(pc, built.iiwa, np.zeros(7))
    sim.AdvanceTo(0.3 + 1e-3)
    assert built.diagram.GetOutputPort("pen.trace").Eval(ctx)[6] == 0.0
    assert built.diagram.GetOutputPort("pen.f_normal").Eval(ctx)[0] == 0.0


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


def test_force_regulator_holds_the_set_force_while_writing(tmp_path):
    # Closed loop on the test letter, 10 cm, written fast (3 s): the mean normal force over the
    # writing time matches the 2 N set force within 1 %; the feedforward alone (kp = ki = 0, the
    # controller before the regulator) misses it by several times more.
    from cewrite_drake.kuka.simulate import simulate

    path = tmp_path / "g.npz"
    make_cost().save(path)
    base = KukaScenario(letter=LetterSource(artifact=str(path)), settle_s=0.3, writing_duration_s=3.0, hold_s=0.0)
    errors = {}
    for name, gains in {"pi": {}, "feedforward": {"pen_force_kp": 0.0, "pen_force_ki": 0.0}}.items():
        r = simulate(scenario=dataclasses.replace(base, **gains))
        errors[name] = abs(r.f_contact[r.writing, 2].mean() - 2.0)
        assert r.metrics["pen_force_mean_N"] == pytest.approx(r.f_contact[r.writing, 2].mean())
        assert r.metrics["contact_fraction"] == 1.0
    assert errors["pi"] < 0.01 * 2.0, errors  # within 1 % of the set force
    assert errors["feedforward"] > 3 * errors["pi"], errors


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
        ctl.GetInputPort("f_normal").FixValue(c, [1.5])  # 0.5 N short of the set force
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
    assert not hasattr(ctl, "_plant_context")


def test_ink_drawer_draws_only_while_the_pen_touches():
    from pydrake.geometry import Meshcat
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from cewrite_drake.kuka.systems import InkDrawer

    # A pen tip moving along x, touching the paper for t < 0.2 s, lifted afterwards.
    times = np.arange(0.0, 0.401, 0.01)
    trace = np.zeros((7, len(times)))
    trace[0] = 0.5 + 0.1 * times
    trace[2] = SURFACE_Z
    trace[6] = times < 0.2 - 1e-9
    meshcat = Meshcat()
    builder = DiagramBuilder()
    src = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, trace)))
    ink = builder.AddSystem(InkDrawer(meshcat, period=0.05))
    builder.Connect(src.get_output_port(), ink.GetInputPort("trace"))
    sim = Simulator(builder.Build())
    sim.AdvanceTo(0.4)
    drawn = [ms for ms in range(0, 401, 50) if meshcat.HasPath(f"/ink/{ms:07d}")]
    # A segment at t joins the samples at t - 0.05 and t: both must touch (t - 0.05 >= 0, t < 0.2).
    assert drawn == [50, 100, 150]
