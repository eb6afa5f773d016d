"""The KUKA on a plant that is not its model (robot.plant, kuka_write_G_real): bad input, the draws,
the joint torque sensors' gravity residual and force, against Drake's own dynamics."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

from cewrite_drake.cli import main
from cewrite_drake.robots.kuka.config import KukaPlant
from cewrite_drake.robots.kuka.model import PEN_TIP_FRAME, Q_SEED, make_controller_plant
from cewrite_drake.robots.kuka.sensing import JointTorqueForce
from cewrite_drake.robots.kuka.station import ExternalTorques, apply_inertias, draw_plant
from cewrite_drake.simulation.runner import run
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
])
def test_bad_plant_errors_give_one_error_line_and_exit_2(tmp_path, capsys, override, message):
    out = tmp_path / "run"
    code, err = _run(capsys, "simulate", "kuka_write_G_real", "--out", str(out), "--set", override)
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
    def holding_torque(ctx):  # inverse dynamics at rest with the plant's force elements (gravity)
        f = MultibodyForces(arm)
        arm.CalcForceElementsContribution(ctx, f)
        return arm.CalcInverseDynamics(ctx, np.zeros(7), f)

    expected = holding_torque(nominal) - holding_torque(true_ctx)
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
