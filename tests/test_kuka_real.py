"""The KUKA on a plant that is not its model (robot.plant, kuka_write_G_real): bad input, the draws,
the joint torque sensors' gravity residual and force, against Drake's own dynamics."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces
from pydrake.systems.analysis import Simulator

from cewrite_drake.cli import main
from cewrite_drake.robots.kuka.config import KukaPlant
from cewrite_drake.robots.kuka.model import PEN_TIP_FRAME, Q_SEED, SURFACE_Z, make_controller_plant, solve_pen_pose
from cewrite_drake.robots.kuka.sensing import JointTorqueForce, TorqueTare, delay_predictor_gain, past_inputs
from cewrite_drake.robots.kuka.station import ExternalTorques, apply_inertias, draw_plant
from cewrite_drake.robots.kuka.text import approach
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.runner import plan_scenario, run
from cewrite_drake.simulation.scenario import load_scenario


def _run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr().err


@pytest.mark.parametrize("override, message", [
    ("robot.plant.link_mass_error=1.0", "link_mass_error"),
    ("robot.plant.coulomb_N_m=[0.5,-0.1,0,0,0,0,0]", "non-negative"),
    ("robot.plant.coulomb_N_m=[0.5,0.5]", "7 joints"),
    ("robot.plant.actuation_jitter_s=0.003", "larger than the actuation delay"),
    ("robot.plant.sensing_jitter_s=0.002", "larger than the sensing delay"),
    ("robot.plant.sensing_delay_s=0.5", "absurd"),
    ("robot.force_sensor=elbow", "force_sensor"),
    ("robot.plant.seed=-2", "seed"),
    ("robot.estimator_delay_s=0.003", "whole number of controller periods"),
    ("robot.actuation_delay_s=-0.001", "non-negative"),
    ("robot.predictor_delay_s=-0.001", "non-negative"),
    ("robot.predictor_delay_s=0.2", "over 50 controller periods"),
    ("robot.predictor_delay_s=0.004 robot.estimator_delay_s=0.002", "leave estimator_delay_s at 0"),
    ("robot.friction_model.coulomb_N_m=[0.5,0.5]", "7 joints"),
    ("robot.friction_model.viscous_N_m_s_per_rad=[0.5,-0.1,0,0,0,0,0]", "non-negative"),
    ("robot.friction_model.coulomb_velocity_rad_per_s=0", "coulomb_velocity_rad_per_s"),
    ("robot.disturbance_compensation=1.5", "disturbance_compensation"),
    ("robot.disturbance_compensation=0.5 robot.estimator=perfect", "needs estimator: kalman"),
])
def test_bad_plant_errors_give_one_error_line_and_exit_2(tmp_path, capsys, override, message):
    out = tmp_path / "run"
    sets = [a for o in override.split() for a in ("--set", o)]
    code, err = _run(capsys, "simulate", "kuka_write_G_real", "--out", str(out), *sets)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err
    assert not out.exists()


def test_the_shipped_real_scenario_turns_every_error_on():
    s = load_scenario("kuka_write_G_real")
    p = s.robot.plant
    assert not p.is_model and p.link_mass_error > 0 and p.link_inertia_error > 0 and p.pen_mass_error > 0
    assert len(p.coulomb_N_m) == 7 and len(p.viscous_N_m_s_per_rad) == 7 and p.friction_error > 0
    assert s.robot.actuation_delay_s > 0 and p.actuation_jitter_s > 0 and p.sensing_delay_s > 0
    assert load_scenario("kuka_write_G_lqg").robot.plant.is_model
    # The controller's friction model is its own nominal one: the levels the plant's draws scatter
    # around, its viscous part below every draw (1 - friction_error of the nominal), no draw.
    fm = s.robot.friction_model
    assert fm.coulomb_N_m == p.coulomb_N_m
    assert np.all(np.asarray(fm.viscous_N_m_s_per_rad) <= (1 - p.friction_error) * np.asarray(p.viscous_N_m_s_per_rad) + 1e-12)
    assert s.robot.predictor_delay_s == pytest.approx(s.robot.actuation_delay_s + p.sensing_delay_s)  # the nominal loop delay


def test_draws_are_seeded_bounded_and_independent_per_purpose():
    arm = make_controller_plant()
    model = arm.GetModelInstanceByName("iiwa14")
    errors = KukaPlant(link_mass_error=0.1, link_inertia_error=0.1, pen_mass_error=0.3,
                       coulomb_N_m=[1.0] * 7, friction_error=0.3)
    a, b, c = draw_plant(errors, arm, model, 0), draw_plant(errors, arm, model, 0), draw_plant(errors, arm, model, 1)
    assert np.array_equal(a.mass_factors, b.mass_factors) and not np.array_equal(a.mass_factors, c.mass_factors)
    assert np.all(np.abs(a.mass_factors[:-1] - 1) <= 0.1) and abs(a.mass_factors[-1] - 1) <= 0.3
    assert np.all(np.abs(a.coulomb - 1) <= 0.3)
    # Turning friction on does not change the inertia draws (each purpose its own stream).
    d = draw_plant(KukaPlant(link_mass_error=0.1, link_inertia_error=0.1, pen_mass_error=0.3), arm, model, 0)
    assert np.array_equal(a.mass_factors, d.mass_factors)


def test_torque_external_adds_the_gravity_the_model_misses():
    arm = make_controller_plant()
    model = arm.GetModelInstanceByName("iiwa14")
    truth = draw_plant(KukaPlant(link_mass_error=0.1, link_inertia_error=0.1, pen_mass_error=0.3), arm, model, 3)
    true_ctx = arm.CreateDefaultContext()
    apply_inertias(truth, arm, model, true_ctx)
    ext = ExternalTorques(arm, {}, true_context=true_ctx)
    context = ext.CreateDefaultContext()
    ext.GetInputPort("state").FixValue(context, np.r_[Q_SEED, np.zeros(7)])
    ext.GetInputPort("contact").FixValue(context, np.zeros(7))
    # Oracle: Drake's inverse dynamics at rest of the true and the nominal arm (the gravity torques).
    arm.SetPositions(true_ctx, Q_SEED)
    nominal = arm.CreateDefaultContext()
    arm.SetPositions(nominal, Q_SEED)
    expected = _holding_torque(arm, nominal) - _holding_torque(arm, true_ctx)
    assert np.allclose(ext.get_output_port().Eval(context), expected, atol=1e-9)
    assert np.abs(expected).max() > 0.1  # the draw matters


def test_joint_torque_force_recovers_a_tip_force():
    arm = make_controller_plant()
    est = JointTorqueForce(arm, PEN_TIP_FRAME)
    context = est.CreateDefaultContext()
    ctx = arm.CreateDefaultContext()
    arm.SetPositions(ctx, Q_SEED)
    W = arm.world_frame()
    J = arm.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, arm.GetFrameByName(PEN_TIP_FRAME), np.zeros(3), W, W)
    f = np.array([0.3, -0.2, 2.0])
    est.GetInputPort("iiwa.state").FixValue(context, np.r_[Q_SEED, np.zeros(7)])
    est.GetInputPort("iiwa.torque_external").FixValue(context, J.T @ np.r_[np.zeros(3), f])
    assert np.allclose(est.GetOutputPort("f_W").Eval(context), f, atol=1e-9)


def test_a_short_real_run_reports_its_drawn_plant(tmp_path):
    s = load_scenario("kuka_write_G_real", ["recording.enabled=false"])
    m = run(s, end_time=0.8).metrics
    plant = m["plant"]
    assert plant["seed"] == s.random_seed and len(plant["bodies"]) == 8 and len(plant["coulomb_N_m"]) == 7
    assert [b["body"] for b in plant["bodies"]][-1] == "pen"
    assert plant["actuation_jitter_s"] == s.robot.plant.actuation_jitter_s
    assert m["contact_fraction"] > 0.9


def test_the_friction_feedforward_leaves_an_arm_with_no_coulomb_friction_writing():
    # The controller feeds forward its nominal Coulomb torque tau_c tanh(v / v_c) (0.2-0.8 N m):
    # on joints with none it is a negative damping of up to tau_c / v_c = 40 N m s/rad near rest,
    # bounded by tau_c. The arm must still write (the shipped plant draws 0.7-1.3x the nominal;
    # measured on the whole letter: none, 0.1x, 0.25x and 0.5x all complete, contour 0.57-0.61 mm).
    s = load_scenario("kuka_write_G_real", ["recording.enabled=false", "robot.plant.coulomb_N_m=[]"])
    m = run(s, end_time=1.2).metrics
    assert m["contact_fraction"] > 0.9
    assert m["tracking_max_error_mm"] < 5.0


def test_the_plant_seed_fixes_the_robot_and_leaves_the_noise_to_random_seed():
    from cewrite_drake.robots.kuka.station import make_station
    from cewrite_drake.simulation.runner import plan_scenario

    s = load_scenario("kuka_write_G_real", ["robot.plant.seed=5", "letter.encode_iterations=2"])
    plan = plan_scenario(s)
    a = make_station(s.plant_config, plan, s.robot, seed=1).info["plant"]
    b = make_station(s.plant_config, plan, s.robot, seed=2).info["plant"]
    assert a == b and a["seed"] == 5
    s2 = load_scenario("kuka_write_G_real", ["letter.encode_iterations=2"])
    c = make_station(s2.plant_config, plan, s2.robot, seed=1).info["plant"]
    d = make_station(s2.plant_config, plan, s2.robot, seed=2).info["plant"]
    assert c != d and (c["seed"], d["seed"]) == (1, 2)


def _holding_torque(arm, ctx):
    """Drake's inverse dynamics at rest with the plant's force elements: the gravity torques."""
    f = MultibodyForces(arm)
    arm.CalcForceElementsContribution(ctx, f)
    return arm.CalcInverseDynamics(ctx, np.zeros(7), f)


def test_the_tare_in_the_air_identifies_the_gravity_the_model_misses_and_follows_the_posture():
    arm = make_controller_plant()
    model = arm.GetModelInstanceByName("iiwa14")
    truth = draw_plant(KukaPlant(link_mass_error=0.1, link_inertia_error=0.1, pen_mass_error=0.3), arm, model, 2)
    true_ctx, nominal = arm.CreateDefaultContext(), arm.CreateDefaultContext()
    apply_inertias(truth, arm, model, true_ctx)

    def gravity_error(q):  # the oracle: what the model misses, from Drake's inverse dynamics of both arms
        arm.SetPositions(true_ctx, q)
        arm.SetPositions(nominal, q)
        return _holding_torque(arm, nominal) - _holding_torque(arm, true_ctx)

    def tip_force(q, tau):
        ctx = arm.CreateDefaultContext()
        arm.SetPositions(ctx, q)
        W = arm.world_frame()
        J = arm.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, arm.GetFrameByName(PEN_TIP_FRAME),
                                            np.zeros(3), W, W)
        return np.linalg.solve(J @ J.T, J @ tau)[3:]

    q_air = solve_pen_pose(arm, np.array([0.55, 0.04, SURFACE_Z + 0.001]))  # the tare, above one corner
    q_down = solve_pen_pose(arm, np.array([0.65, -0.04, SURFACE_Z]))       # writing at the opposite one
    tare = TorqueTare(arm, period=0.002)
    sim = Simulator(tare)
    ctx = sim.get_mutable_context()
    ports = [tare.GetInputPort(p) for p in ("iiwa.state", "torque_external", "pen_phase")]
    for port, value in zip(ports, (np.r_[q_air, np.zeros(7)], gravity_error(q_air), [0.0])):
        port.FixValue(ctx, value)
    sim.AdvanceTo(0.3)
    assert np.allclose(tare.get_output_port().Eval(ctx), 0.0, atol=1e-6)  # in the air: nothing external
    f_contact = np.array([0.1, -0.05, 2.0])
    ctx_down = arm.CreateDefaultContext()
    arm.SetPositions(ctx_down, q_down)
    W = arm.world_frame()
    J = arm.CalcJacobianSpatialVelocity(ctx_down, JacobianWrtVariable.kV, arm.GetFrameByName(PEN_TIP_FRAME),
                                        np.zeros(3), W, W)
    for port, value in zip(ports, (np.r_[q_down, np.zeros(7)], gravity_error(q_down) + J.T @ np.r_[np.zeros(3), f_contact],
                                   [1.0])):
        port.FixValue(ctx, value)
    sim.AdvanceTo(0.4)
    tared = tip_force(q_down, tare.get_output_port().Eval(ctx))
    assert np.allclose(tared, f_contact, atol=0.01), tared
    # The controls: untared, the gravity error reads as pen force; a constant tare (the reading in
    # the air subtracted as it is) misses how it changes with the posture.
    untared = tip_force(q_down, gravity_error(q_down))
    constant = tip_force(q_down, gravity_error(q_down) - gravity_error(q_air))
    assert abs(untared[2]) > 1.0 and abs(constant[2]) > 0.1, (untared, constant)


def test_a_short_run_with_the_tare_reads_the_true_pen_force_from_the_joint_torques():
    s = load_scenario("kuka_write_G_real", ["recording.enabled=false", "random_seed=2", "robot.force_sensor=joint_torque",
                                            "robot.tare_s=0.15", "robot.pen_up.descent_speed_m_per_s=0.01"])
    trace = run(s, end_time=1.5).trace
    t = trace["time"]
    air, down = t < 0.15, (t > 0.6) & (t < 1.5)
    assert np.all(trace["in_contact"][air] == 0)  # the tare is in the air
    truth, estimate = trace["contact_force"][down, 2], trace["pen_force_estimate"][down, 2]
    # Against the simulator's contact force (which the controller never reads); seed 2's gravity
    # error reads as 4 N at the tip untared.
    assert abs(estimate.mean() - truth.mean()) < 0.1, (estimate.mean(), truth.mean())
    assert abs(truth.mean() - 2.0) < 0.2


def test_an_approach_that_does_not_fit_before_the_writing_is_one_error_line(tmp_path, capsys):
    out = tmp_path / "run"
    code, err = _run(capsys, "simulate", "kuka_write_G_real", "--out", str(out), "--set", "timing.settle_s=0.3")
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and "tare_s" in err and "settle_s" in err, err
    assert not out.exists()


def test_the_approach_holds_in_the_air_for_the_tare_then_descends_at_its_speed():
    robot = load_scenario("kuka_write_G_real").robot
    pu = robot.pen_up
    t, z, zdot, _, phase = approach(robot, 0.5)
    air = t <= robot.tare_s
    assert np.all(phase[air] == 0) and np.allclose(z[air], SURFACE_Z + pu.guard_height_m)
    assert np.all(phase[~air] == 0.5) and z[-1] < SURFACE_Z and t[-1] < 0.5
    # The planned touch-down (z at the paper) at tare_s + guard height / descent speed.
    t_touch = np.interp(0.0, (z - SURFACE_Z)[::-1][:-1], t[::-1][:-1])
    assert abs(t_touch - (robot.tare_s + pu.guard_height_m / pu.descent_speed_m_per_s)) < 1e-9
    assert robot.start_height_m == pu.guard_height_m


@pytest.mark.parametrize("delay", [0.0, 0.0005, 0.002, 0.003, 0.005, 0.006])
def test_the_delay_predictor_integrates_the_unseen_commands_exactly(delay):
    # The oracle: a fine Euler integration of q'' = a(t) + d over the window [0, delay], with the
    # command of p ticks before acting on [delay - p h, delay - (p - 1) h] (the newest last).
    n, h = 2, 0.002
    G, taps, filter_tap = delay_predictor_gain(n, h, delay)
    assert filter_tap == 1 + round(delay / h) and taps >= filter_tap
    rng = np.random.default_rng(3)
    q, v, d = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    a = rng.normal(size=(taps, n))
    steps = 20000
    dt = delay / steps if delay > 0 else 0.0
    qq, vv = q.copy(), v.copy()
    for i in range(steps if delay > 0 else 0):
        s = (i + 0.5) * dt
        p = int(np.floor((delay - s) / h)) + 1  # the tap acting at window time s
        vv = vv + dt * (a[p - 1] + d)
        qq = qq + dt * vv - 0.5 * dt * dt * (a[p - 1] + d)
    predicted = G @ np.concatenate([q, v, d, a.ravel()])
    assert np.allclose(predicted, np.concatenate([qq, vv]), atol=1e-6), (predicted, qq, vv)


def test_the_predictor_runs_in_the_controller_and_only_when_asked():
    s = load_scenario("kuka_write_G_real", ["recording.enabled=false", "robot.predictor_delay_s=0.003"])
    plan = plan_scenario(s)
    names = {sys.get_name() for sys in build_writing_diagram(s, plan).controller.GetSystems()}
    assert {"past_accelerations", "state_predictor", "filter_acceleration"} <= names
    plain = load_scenario("kuka_write_G_real", ["recording.enabled=false", "robot.predictor_delay_s=0"])
    assert "state_predictor" not in {sys.get_name() for sys in build_writing_diagram(plain, plan).controller.GetSystems()}
    r = run(s, plan=plan, end_time=0.6)
    assert r.metrics["contact_fraction"] > 0.9


def test_the_disturbance_observer_is_wired_only_when_asked():
    plan = None
    for g, wired in ((0.5, True), (0.0, False)):
        s = load_scenario("kuka_write_G_real", ["recording.enabled=false", f"robot.disturbance_compensation={g}"])
        plan = plan or plan_scenario(s)
        controller = build_writing_diagram(s, plan).controller
        names = {sys.get_name() for sys in controller.GetSystems()}
        assert ("disturbance_estimate" in names) == wired
        impedance = next(sys for sys in controller.GetSystems() if sys.get_name() == "impedance_controller")
        assert impedance.HasInputPort("disturbance") == wired


def test_the_past_inputs_register_gives_the_newest_first():
    n, taps, h = 2, 3, 0.002
    reg = past_inputs(n, taps, h)
    ctx = reg.CreateDefaultContext()
    seen = []
    for k in range(5):  # the input at tick k is (k, -k)
        u = np.array([float(k), -float(k)])
        reg.get_input_port().FixValue(ctx, u)
        seen.append(reg.get_output_port().Eval(ctx).copy())
        ctx.SetDiscreteState(reg.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value())
    last = seen[-1].reshape(taps, n)
    assert np.array_equal(last[:, 0], [4.0, 3.0, 2.0]) and np.array_equal(last[:, 1], [-4.0, -3.0, -2.0])
    assert np.array_equal(seen[0].reshape(taps, n)[1:], np.zeros((taps - 1, n)))  # zeros before the start
