"""Structure and ports of the KUKA writing diagram; a short run."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from cewrite_drake.robots.base import find_subsystem
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.scenario import Push


def test_diagram_names_ports_and_short_run(kuka_scenario):
    scenario, plan = kuka_scenario(
        settle_s=0.05, writing_s=1.0,
        perturbations=[Push(window=[0.02, 0.08], direction="tangent", magnitude_N=1.0)],
    )
    meshcat = Meshcat()
    built = build_writing_diagram(scenario, plan, meshcat=meshcat)
    d = built.diagram
    names = {s.get_name() for s in d.GetSystems()}
    assert {"station", "controller", "perturbations", "state_log", "pen_tip_log", "push_log", "contact_force_log",
            "in_contact_log", "f_W_log", "torque_log", "impedance_force_fast_log", "ink", "meshcat_visualizer"} <= names
    station_names = {s.get_name() for s in built.station.diagram.GetSystems()}
    assert {"plant", "scene_graph", "command", "gravity_compensation", "actuation", "ideal_encoders", "wrist_sensor",
            "wrist_lowpass", "ft_noise", "ft_bias", "external_torques", "pen_trace"} <= station_names
    assert {"reference", "reference_split", "impedance_controller", "state_estimator"} == {
        s.get_name() for s in built.controller.GetSystems()}  # perfect: the status ports multiplexed
    outputs = {d.get_output_port(i).get_name(): d.get_output_port(i).size() for i in range(d.num_output_ports())}
    assert outputs == {"robot.state": 14, "pen.tip": 3, "pen.push": 3}
    assert d.num_input_ports() == 0
    assert built.info["friction_coefficient"] == 0.3  # pen/paper friction read from the model files
    ctl = find_subsystem(d, "impedance_controller")
    assert [ctl.get_input_port(i).get_name() for i in range(ctl.num_input_ports())] == [
        "iiwa.state", "x_ref", "xdot_ref", "xddot_ref", "K", "D", "f_W", "z_ref", "pen_phase"]
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    built.plant.SetPositions(built.plant.GetMyMutableContextFromRoot(ctx), built.ports.model, built.ports.q_initial)
    sim.AdvanceTo(0.1)
    # The regulator's measurement is the wrist sensor's low-passed reading.
    lowpass = find_subsystem(d, "wrist_lowpass")
    f_W = lowpass.get_output_port().Eval(lowpass.GetMyContextFromRoot(ctx))
    assert f_W[2] > 0 and np.array_equal(ctl.GetInputPort("f_W").Eval(ctl.GetMyContextFromRoot(ctx)), f_W)
    # The reading is the sensor's state (its last tick's): no feedthrough from this instant's command.
    assert not lowpass.HasAnyDirectFeedthrough()
    trace = find_subsystem(d, "pen_trace")
    assert np.all(np.isfinite(d.GetOutputPort("pen.tip").Eval(ctx)))
    assert trace.GetOutputPort("in_contact").Eval(trace.GetMyContextFromRoot(ctx))[0] == 1.0
    log = built.loggers["push"].FindLog(ctx)
    pushed = np.linalg.norm(log.data(), axis=0)
    t = log.sample_times()
    assert np.allclose(pushed[(t >= 0.025) & (t < 0.075)], 1.0) and np.all(pushed[t > 0.085] == 0)
    sim.AdvanceTo(0.125)  # the ink's first piece (0.1 s of it, one ribbon) is drawn at 0.1 s
    assert meshcat.HasPath("/drake/ink/ribbons/00001_0") and not meshcat.HasPath("/drake/ink/ribbons/00002_0")


def test_plan_of_the_scenario_and_its_set_force(kuka_scenario, lasa_mean_cost):
    # The scenario's plan is planned from its artifact: writing from settle_s for writing_s, the
    # letter placed as make_plan places the same cost model; the builder uses the scenario's pen
    # force as the regulator's set point.
    scenario, plan = kuka_scenario(settle_s=0.2, writing_s=1.5, pen_force_N=1.5)
    assert plan.letter.t_start == 0.2 and plan.letter.t_end == pytest.approx(1.7)
    # Placed by the rule written out here (not make_plan again): scaled to the letter height, centred
    # on center_xy, the letter's up along the world's x, its right along the world's -y.
    x = lasa_mean_cost().x_ref
    s, c = scenario.robot.letter_height_m / np.ptp(x[:, 1]), 0.5 * (x.min(axis=0) + x.max(axis=0))
    expected = np.asarray(scenario.robot.center_xy) + s * np.stack([x[:, 1] - c[1], c[0] - x[:, 0]], axis=1)
    np.testing.assert_allclose(plan.p_ref, expected, atol=1e-12)
    # A stiffness in every direction (u^T K_t u > 0), on the plan's time grid.
    K = plan.gains.K
    assert np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, 1, 2))).min() > 0 and len(K) == len(plan.p_ref)
    ctl = find_subsystem(build_writing_diagram(scenario, plan).diagram, "impedance_controller")
    assert ctl.normal_force_command(1.5, 0.0) == (1.5, 0.0)  # the scenario's pen force is the set point
