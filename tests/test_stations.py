"""Stations and controllers apart: the port contract, the driver's gravity compensation, the
walk that finds a controller reading the simulator's truth."""

import numpy as np
import pytest
from pydrake.manipulation import IiwaDriver, SimIiwaDriver
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, PassThrough

from cewrite_drake.robots.base import TRUTH, connect_by_name, truth_paths
from cewrite_drake.robots.kuka.controller import make_controller
from cewrite_drake.robots.kuka.model import PEN_TIP_FRAME, make_controller_plant, p_PenTip
from cewrite_drake.robots.kuka.station import make_station
from cewrite_drake.simulation.diagram import build_writing_diagram

#: What a real iiwa's driver gives (lcmt_iiwa_status through Drake's IiwaStatusReceiver).
IIWA_STATUS = ("position_commanded", "position_measured", "velocity_estimated", "torque_commanded",
               "torque_measured", "torque_external")


def _ports(system, kind):
    n = system.num_output_ports() if kind == "out" else system.num_input_ports()
    get = system.get_output_port if kind == "out" else system.get_input_port
    return {get(i).get_name(): get(i).size() if get(i).get_data_type().name == "kVectorValued" else None
            for i in range(n)}


@pytest.mark.parametrize("estimator", ["perfect", "finite_difference", "filtered_difference", "kalman"])
def test_kuka_station_exports_the_iiwa_status_and_the_controller_reads_nothing_else(kuka_scenario, estimator):
    scenario, plan = kuka_scenario(settle_s=0.05, writing_s=0.5, estimator=estimator)
    built = build_writing_diagram(scenario, plan)
    station, controller = built.station.diagram, built.controller
    outputs = _ports(station, "out")
    for name in IIWA_STATUS:
        assert outputs[f"iiwa.{name}"] == 7
    assert outputs["wrist_ft.force"] == 3
    assert _ports(station, "in") == {"iiwa.torque": 7, "sim.applied_spatial_force": None,
                                     "sim.applied_generalized_force": 7}
    others = [n for n in outputs if not n.startswith(("iiwa.", "wrist_ft.", TRUTH))]
    assert others == []  # everything a real robot does not give is under truth.
    inputs = set(_ports(controller, "in"))
    assert inputs <= {"iiwa.position_measured", "iiwa.velocity_estimated", "wrist_ft.force"}
    assert "iiwa.position_measured" in inputs and "wrist_ft.force" in inputs
    assert truth_paths(built.diagram, controller, station) == []
    # The controller holds no plant of the simulation: no MultibodyPlant among its systems.
    assert not any(isinstance(s, MultibodyPlant) for s in controller.GetSystems())


def test_the_walk_finds_truth_through_systems_in_between(kuka_scenario):
    # A controller whose encoder input is wired, through a pass-through, to the plant's true
    # state is caught, with the path it takes; wired straight to the station's driver port it is not.
    scenario, plan = kuka_scenario(settle_s=0.05, writing_s=0.5)
    for source, expected in (("truth.state", 1), ("iiwa.position_measured", 0)):
        builder = DiagramBuilder()
        s = builder.AddSystem(make_station(scenario.plant_config, plan, scenario.robot).diagram)
        c = builder.AddSystem(make_controller(plan, scenario.robot))
        size = s.GetOutputPort(source).size()
        middle = builder.AddNamedSystem("middle", PassThrough(size))
        builder.Connect(s.GetOutputPort(source), middle.get_input_port())
        tap = builder.AddNamedSystem("tap", PassThrough(7))
        if size == 14:
            split = builder.AddNamedSystem("split", Demultiplexer([7, 7]))
            builder.Connect(middle.get_output_port(), split.get_input_port())
            builder.Connect(split.get_output_port(0), tap.get_input_port())
        else:
            builder.Connect(middle.get_output_port(), tap.get_input_port())
        builder.Connect(tap.get_output_port(), c.GetInputPort("iiwa.position_measured"))
        for name in ("iiwa.velocity_estimated", "wrist_ft.force"):
            builder.Connect(s.GetOutputPort(name), c.GetInputPort(name))
        builder.Connect(c.GetOutputPort("iiwa.torque"), s.GetInputPort("iiwa.torque"))
        paths = truth_paths(builder.Build(), c, s)
        assert len(paths) == expected
        if expected:
            assert paths[0].startswith("controller.iiwa.position_measured <- tap.") and paths[0].endswith(
                "station.truth.state")


def test_connect_by_name_refuses_a_controller_input_the_station_lacks(kuka_scenario):
    scenario, plan = kuka_scenario(settle_s=0.05, writing_s=0.5)
    station = make_station(scenario.plant_config, plan, scenario.robot)
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    cheat = DiagramBuilder()
    p = cheat.AddSystem(PassThrough(14))
    cheat.ExportInput(p.get_input_port(), "truth.state")
    cheat.ExportOutput(p.get_output_port(), "iiwa.torque_guess")
    cheater = builder.AddSystem(cheat.Build())
    with pytest.raises(ValueError, match="truth.state"):
        connect_by_name(builder, station.diagram, cheater)


def test_station_gravity_compensation_is_drakes_sim_iiwa_driver_torque_only(kuka_scenario):
    # Oracle: Drake's SimIiwaDriver in torque_only mode outputs -tau_g for a zero command; the
    # station's measured torque for a zero command is the same at the same posture, and the arm
    # then barely moves (the table holds the pen; gravity is cancelled once, not twice).
    scenario, plan = kuka_scenario(settle_s=0.05, writing_s=0.5)
    station = make_station(scenario.plant_config, plan, scenario.robot)
    builder = DiagramBuilder()
    s = builder.AddSystem(station.diagram)
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(7)))
    builder.Connect(zero.get_output_port(), s.GetInputPort("iiwa.torque"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    station.plant.SetPositions(station.plant.GetMyMutableContextFromRoot(ctx), station.model, station.q_initial)
    measured = s.GetOutputPort("iiwa.torque_measured").Eval(s.GetMyContextFromRoot(ctx))

    arm = make_controller_plant()
    config = IiwaDriver()
    config.control_mode = "torque_only"
    drake_builder = DiagramBuilder()
    driver = drake_builder.AddSystem(SimIiwaDriver(config, arm))
    drake_builder.ExportInput(driver.GetInputPort("state"), "state")
    for name in ("position", "torque"):
        if driver.HasInputPort(name):
            drake_builder.ExportInput(driver.GetInputPort(name), name)
    if driver.HasInputPort("generalized_contact_forces"):
        drake_builder.ExportInput(driver.GetInputPort("generalized_contact_forces"), "contact")
    drake = drake_builder.Build()
    dctx = drake.CreateDefaultContext()
    drake.GetInputPort("state").FixValue(dctx, np.concatenate([station.q_initial, np.zeros(7)]))
    drake.GetInputPort("torque").FixValue(dctx, np.zeros(7))
    if drake.HasInputPort("position"):
        drake.GetInputPort("position").FixValue(dctx, station.q_initial)
    if drake.HasInputPort("contact"):
        drake.GetInputPort("contact").FixValue(dctx, np.zeros(7))
    expected = driver.GetOutputPort("actuation").Eval(driver.GetMyContextFromRoot(dctx))
    np.testing.assert_allclose(measured, expected, rtol=1e-9, atol=1e-9)
    assert abs(measured[1]) > 10  # gravity at the shoulder is tens of N m: the check is not 0 == 0
    sim.AdvanceTo(0.2)
    q = station.plant.GetPositions(station.plant.GetMyContextFromRoot(ctx), station.model)
    assert np.max(np.abs(q - station.q_initial)) < 2e-3


def test_the_command_is_the_torque_beyond_gravity(kuka_scenario):
    # The applied torque is the command plus the driver's compensation: a command of +1 N m on
    # joint 7 shows in torque_measured as exactly +1 over the zero command's.
    scenario, plan = kuka_scenario(settle_s=0.05, writing_s=0.5)
    station = make_station(scenario.plant_config, plan, scenario.robot)
    s = station.diagram
    ctx = s.CreateDefaultContext()
    station.plant.SetPositions(station.plant.GetMyMutableContextFromRoot(ctx), station.model, station.q_initial)
    s.GetInputPort("iiwa.torque").FixValue(ctx, np.zeros(7))
    base = s.GetOutputPort("iiwa.torque_measured").Eval(ctx).copy()
    command = np.zeros(7)
    command[6] = 1.0
    s.GetInputPort("iiwa.torque").FixValue(ctx, command)
    np.testing.assert_allclose(s.GetOutputPort("iiwa.torque_measured").Eval(ctx) - base, command, atol=1e-12)
    np.testing.assert_array_equal(s.GetOutputPort("iiwa.torque_commanded").Eval(ctx), command)


def _station_pen_up(kuka_scenario):
    """The KUKA station's (station, context, plant context) with the pen 0.05 rad of joint 2 off the
    table (no contact torque) and no command."""
    scenario, plan = kuka_scenario(settle_s=0.05, writing_s=0.5)
    station = make_station(scenario.plant_config, plan, scenario.robot)
    ctx = station.diagram.CreateDefaultContext()
    pc = station.plant.GetMyMutableContextFromRoot(ctx)
    q_up = station.q_initial.copy()
    q_up[1] -= 0.05
    station.plant.SetPositions(pc, station.model, q_up)
    station.diagram.GetInputPort("iiwa.torque").FixValue(ctx, np.zeros(7))
    return station, ctx, pc


def _tip_push(station, f):
    """A push of ``f`` (3,) [N] in W at the station's pen tip (its one push point)."""
    (body, p_BQ), = station.push_points
    np.testing.assert_allclose(p_BQ, p_PenTip)
    push = ExternallyAppliedSpatialForce()
    push.body_index, push.p_BoBq_B = body, p_BQ
    push.F_Bq_W = SpatialForce(np.zeros(3), np.asarray(f, dtype=float))
    return push


def _jacobian(plant, pc, frame):
    W = plant.world_frame()
    return plant.CalcJacobianTranslationalVelocity(pc, JacobianWrtVariable.kV, frame, np.zeros(3), W, W)


def test_torque_external_is_the_jacobian_transpose_of_a_push(kuka_scenario):
    # Oracle: J_P^T f from Drake's own Jacobian of the pen tip at the same posture.
    station, ctx, pc = _station_pen_up(kuka_scenario)
    s, plant = station.diagram, station.plant
    f = np.array([3.0, -2.0, 1.0])
    s.GetInputPort("sim.applied_spatial_force").FixValue(ctx, [_tip_push(station, f)])
    J = _jacobian(plant, pc, plant.GetFrameByName(PEN_TIP_FRAME))
    np.testing.assert_allclose(s.GetOutputPort("iiwa.torque_external").Eval(ctx), J.T @ f, atol=1e-9)


def test_torque_external_sees_a_push_on_the_elbow_applied_as_joint_torques(kuka_scenario):
    # A push on the elbow given as generalized forces (sim.applied_generalized_force) acts on the
    # joints as J_E^T f, which a real arm's joint torque sensors read; the oracle is Drake's
    # Jacobian of iiwa_link_4's origin, with a pen-tip push beside it (the two add).
    station, ctx, pc = _station_pen_up(kuka_scenario)
    s, plant = station.diagram, station.plant
    tau_elbow = _jacobian(plant, pc, plant.GetBodyByName("iiwa_link_4").body_frame()).T @ np.array([0.0, 10.0, -4.0])
    s.GetInputPort("sim.applied_generalized_force").FixValue(ctx, tau_elbow)
    np.testing.assert_allclose(s.GetOutputPort("iiwa.torque_external").Eval(ctx), tau_elbow, atol=1e-9)
    f = np.array([1.0, 2.0, 0.5])
    s.GetInputPort("sim.applied_spatial_force").FixValue(ctx, [_tip_push(station, f)])
    J_P = _jacobian(plant, pc, plant.GetFrameByName(PEN_TIP_FRAME))
    np.testing.assert_allclose(s.GetOutputPort("iiwa.torque_external").Eval(ctx), tau_elbow + J_P.T @ f, atol=1e-9)
