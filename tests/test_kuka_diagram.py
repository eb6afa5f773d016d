"""Structure and ports of the KUKA writing diagram; a short run."""

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from cewrite_drake.kuka.diagram import build_kuka_writing_diagram
from cewrite_drake.kuka.scenario import Perturbation
from test_kuka_systems import make_test_plan


def test_diagram_names_ports_and_short_run():
    plan = make_test_plan(settle_s=0.05, writing_duration_s=1.0)
    meshcat = Meshcat()
    built = build_kuka_writing_diagram(
        plan=plan, perturbations=[Perturbation(window=[0.02, 0.08], direction="tangent", magnitude_N=1.0)],
        meshcat=meshcat,
    )
    d = built.diagram
    names = {s.get_name() for s in d.GetSystems()}
    assert {"plant", "scene_graph", "reference", "impedance_controller", "perturbations", "pen_trace",
            "pen_trace_log", "push_log", "ink"} <= names
    outputs = {d.get_output_port(i).get_name(): d.get_output_port(i).size() for i in range(d.num_output_ports())}
    assert outputs == {"iiwa.state": 14, "iiwa.torque": 7, "pen.trace": 7, "pen.push": 3}
    assert d.num_input_ports() == 0
    assert built.friction == 0.3  # pen/paper friction read from the model files
    dot = d.GetGraphvizString(max_depth=1)
    assert "impedance_controller" in dot and "perturbations" in dot
    ctl = d.GetSubsystemByName("impedance_controller")
    assert [ctl.get_input_port(i).get_name() for i in range(ctl.num_input_ports())] == [
        "iiwa.state", "x_ref", "xdot_ref", "xddot_ref", "K", "D"]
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
