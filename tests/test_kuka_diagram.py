"""Structure and ports of the KUKA writing diagram; a short run."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from cewrite_drake.kuka.diagram import build_kuka_writing_diagram
from cewrite_drake.kuka.scenario import KukaScenario, LetterSource, Perturbation
from test_kuka_systems import make_cost, make_test_scenario


def test_diagram_names_ports_and_short_run():
    scenario, plan = make_test_scenario(
        settle_s=0.05, writing_duration_s=1.0,
        perturbations=[Perturbation(window=[0.02, 0.08], direction="tangent", magnitude_N=1.0)],
    )
    meshcat = Meshcat()
    built = build_kuka_writing_diagram(scenario=scenario, plan=plan, meshcat=meshcat)
    d = built.diagram
    names = {s.get_name() for s in d.GetSystems()}
    assert {"plant", "scene_graph", "reference", "impedance_controller", "pen_force_sensor", "perturbations",
            "pen_trace", "pen_trace_log", "push_log", "ink"} <= names
    outputs = {d.get_output_port(i).get_name(): d.get_output_port(i).size() for i in range(d.num_output_ports())}
    assert outputs == {"iiwa.state": 14, "iiwa.torque": 7, "pen.trace": 7, "pen.push": 3, "pen.f_normal": 1}
    assert d.num_input_ports() == 0
    assert built.friction == 0.3  # pen/paper friction read from the model files
    dot = d.GetGraphvizString(max_depth=1)
    assert "impedance_controller" in dot and "perturbations" in dot
    ctl = d.GetSubsystemByName("impedance_controller")
    assert [ctl.get_input_port(i).get_name() for i in range(ctl.num_input_ports())] == [
        "iiwa.state", "x_ref", "xdot_ref", "xddot_ref", "K", "D", "f_normal"]
    # The regulator's measurement comes from the plant's contact results through the sensor.
    assert "pen_force_sensor" in dot and "f_normal" in dot
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    built.plant.SetPositions(built.plant.GetMyMutableContextFromRoot(ctx), built.iiwa, built.q_start)
    sim.AdvanceTo(0.1)
    tr = d.GetOutputPort("pen.trace").Eval(ctx)
    assert np.all(np.isfinite(tr)) and tr[6] == 1.0
    log = built.push_log.FindLog(ctx)
    pushed = np.linalg.norm(log.data(), axis=0)
    t = log.sample_times()
    assert np.allclose(pushed[(t >= 0.025) & (t < 0.075)], 1.0) and np.all(pushed[t > 0.085] == 0)
    assert meshcat.HasPath("/ink")  # the pen drew on the table


def test_builder_takes_the_scenario_and_plans_it(tmp_path):
    # The one builder takes the scenario: it plans the letter from the scenario's artifact itself,
    # and refuses a plan that is not the scenario's.
    path = tmp_path / "g.npz"
    make_cost().save(path)
    scenario = KukaScenario(letter=LetterSource(artifact=str(path)), settle_s=0.2, writing_duration_s=1.5, pen_force_N=1.5)
    built = build_kuka_writing_diagram(scenario=scenario)
    assert built.plan.t_start == 0.2 and built.plan.t_end == 1.7
    _, expected = make_test_scenario(settle_s=0.2, writing_duration_s=1.5)
    np.testing.assert_allclose(built.plan.p_ref, expected.p_ref)
    ctl = built.diagram.GetSubsystemByName("impedance_controller")
    assert ctl.normal_force_command(1.5, 0.0) == (1.5, 0.0)  # the scenario's pen force is the set point
    with pytest.raises(TypeError):
        build_kuka_writing_diagram(scenario)  # keyword-only
    _, other = make_test_scenario(settle_s=0.5, writing_duration_s=1.5)
    with pytest.raises(ValueError, match="not the scenario's"):
        build_kuka_writing_diagram(scenario=scenario, plan=other)
