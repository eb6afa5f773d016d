"""The Allegro hand in the one writing diagram and runner: a short decoded letter, its ports and
systems, pushes, same seed same trace, the CLI (a scenario file, the shipped scenario by name), bad input.

Oracles: Drake's ``CalcPointsPositions`` (through :class:`PlantPenKinematics`) for the pen the
diagram computes, SceneGraph's signed distance for where the paper is, the decoded samples for
the trajectory source.
"""

import base64
import json
import re
import subprocess
import sys

import numpy as np
import pytest

from cewrite_drake.artifacts import JointTrajectory
from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.learning.decode import DecodeSettings
from cewrite_drake.plots.allegro import write_report
from cewrite_drake.robots.allegro.config import VIRTUAL_REPLAY, AllegroRobot
from cewrite_drake.robots.allegro.decoding import decode_allegro
from cewrite_drake.robots.allegro.kinematics import TRIPOD_TIPS, writing_hand
from cewrite_drake.robots.allegro.model import DEFAULT_GRASP, hand_plant
from cewrite_drake.robots.base import find_subsystem, truth_paths
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.metrics import SCHEMA
from cewrite_drake.simulation.runner import check_robot_state, plan_scenario, run
from cewrite_drake.studies import PlantPenKinematics
from cewrite_drake.simulation.scenario import (
    Checks, Push, Recording, Timing, WritingScenario, load_scenario, shipped_scenarios,
)

ALLEGRO_KEYS = ("decoded_tracking_rmse_mm", "tracking_rmse_ratio", "grasp_distance_error_mm",
                "decoded_grasp_distance_error_mm", "decoded_joint_limit_violations", "joint_tracking_rmse_rad",
                "max_abs_actuation_Nm", "decode_seconds")
SHARED_KEYS = ("tracking_rmse_mm", "contour_rmse_mm", "sim_seconds", "wall_seconds", "cpu_seconds", "realtime_factor",
               "perturbations")
TRACE_KEYS = {"time", "state", "pen_tip", "reference", "push", "writing", "desired_state", "actuation",
              "grasp_distances"}


@pytest.fixture(scope="module")
def hand():
    return writing_hand()


@pytest.fixture(scope="module")
def short_trajectory(hand, loop_cost):
    """A quickly decoded 0.59 s letter (T = 60, 10 ms apart, 10 mm high): a real decoded motion, not a hand-made one."""
    cost = loop_cost(T=60)
    assert cost.meta["dt"] == 0.01
    return decode_allegro(cost, DecodeSettings(iterations=25, letter_height=0.01), hand=hand)


@pytest.fixture(scope="module")
def trajectory_file(short_trajectory, tmp_path_factory):
    return short_trajectory.save(tmp_path_factory.mktemp("decoded") / "e.npz")


@pytest.fixture(scope="module")
def scenario(trajectory_file, short_trajectory):
    """Factory: ``scenario(settle_s=0.05, hold_s=0.05, **fields) -> WritingScenario`` (validated) that
    executes the short trajectory in its own duration, no recording."""

    def make(settle_s=0.05, hold_s=0.05, **fields):
        fields.setdefault("recording", Recording(enabled=False))
        s = WritingScenario(timing=Timing(settle_s, short_trajectory.duration, hold_s),
                            robot=AllegroRobot(trajectory=str(trajectory_file)), **fields)
        s.validate()
        return s

    return make


def write_scenario(folder, text, trajectory=None):
    """A scenario file in ``folder`` (and the decoded trajectory next to it as ``e.npz``)."""
    folder.mkdir(parents=True, exist_ok=True)
    if trajectory is not None:
        trajectory.save(folder / "e.npz")
    path = folder / "s.yaml"
    path.write_text(text)
    return path


def short_yaml(trajectory, extra=""):
    """The new scenario format for the short trajectory, relative path, no recording unless ``extra`` says so."""
    return ("robot: !AllegroRobot {trajectory: e.npz}\n"
            f"timing: {{settle_s: 0.05, writing_s: {trajectory.duration!r}, hold_s: 0.05}}\n" + extra)


def recorded_ink(html: str) -> set:
    """(names of the ink's ribbons, whether the pen is drawn) in a Meshcat recording (its commands are base64 msgpack)."""
    commands = b"".join(base64.b64decode(m) for m in re.findall(r"base64,([A-Za-z0-9+/=]+)", html))
    return set(re.findall(rb"/drake/ink/ribbons/\d{5}_\d+", commands)), b"/drake/ink/pen" in commands


# ----------------------------------------------------------------------------- plan and diagram


def test_the_plan_places_the_decoded_samples_on_the_scenario_clock(scenario, short_trajectory):
    traj = short_trajectory
    plan = plan_scenario(scenario(settle_s=0.1))
    np.testing.assert_allclose(plan.t, 0.1 + traj.t - traj.t[0], atol=1e-12)
    np.testing.assert_array_equal(plan.trajectory.q, traj.q)
    np.testing.assert_array_equal(plan.letter.reference, traj.reference)
    # The letter's height is the decoded one (10 mm), not the section's default (20 mm); loaded, not decoded.
    assert plan.letter.letter_height_m == pytest.approx(0.01, rel=1e-12) and AllegroRobot().letter_height_m == 0.02
    assert plan.decode_seconds is None
    # Another writing time keeps each sample's phase.
    slow = scenario(settle_s=0.1)
    slow.timing.writing_s = 2 * traj.duration
    np.testing.assert_allclose(plan_scenario(slow).t, 0.1 + 2 * (traj.t - traj.t[0]), atol=1e-12)


def test_trajectory_source_interpolates_and_holds(scenario, short_trajectory):
    traj = short_trajectory
    s = scenario(settle_s=0.1, hold_s=0.1)
    plan = plan_scenario(s)
    diagram = build_writing_diagram(s, plan).diagram
    context = diagram.CreateDefaultContext()
    split = find_subsystem(diagram, "trajectory_split")
    sub = split.GetMyContextFromRoot(context)

    def at(t):
        context.SetTime(t)
        return split.get_output_port(0).Eval(sub), split.get_output_port(1).Eval(sub)

    for i in (0, 17, len(traj.t) - 1):
        x, _ = at(plan.t[i])
        np.testing.assert_allclose(x[:16], traj.q[i], atol=1e-12)
    for t in (plan.t[0], plan.t[-1]):  # the spline's end velocities are zero
        np.testing.assert_allclose(at(t)[0][16:], 0.0, atol=1e-12)
    assert np.abs(at(plan.t[17])[0][16:]).max() > 0.01  # it does move in between
    for t, i in ((0.0, 0), (0.05, 0), (plan.t[-1] + 0.05, -1), (10.0, -1)):  # before and after: hold, at rest
        x, a = at(t)
        np.testing.assert_allclose(x[:16], traj.q[i], atol=1e-12)
        np.testing.assert_array_equal(x[16:], 0.0)
        np.testing.assert_array_equal(a, 0.0)


def test_diagram_names_ports_and_the_pen_against_drake(scenario, hand, rng):
    s = scenario()
    plan = plan_scenario(s)
    built = build_writing_diagram(s, plan)
    diagram, plant = built.diagram, built.plant
    outputs = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert outputs == {"robot.state", "pen.tip", "pen.push"}
    names = {system.get_name() for system in diagram.GetSystems()}
    assert {"station", "controller", "perturbations"} <= names
    station, controller = built.station.diagram, built.controller
    assert {"plant", "scene_graph", "effort_limit", "encoders", "velocity_estimate", "pen"} <= {
        system.get_name() for system in station.GetSystems()}
    assert {"trajectory", "trajectory_split", "pd_control"} <= {system.get_name() for system in controller.GetSystems()}
    # The controller reads the hand's status ports only (the port contract; docs/ports.md).
    assert {controller.get_input_port(i).get_name() for i in range(controller.num_input_ports())} == {
        "allegro.position_measured", "allegro.velocity_estimated"}
    assert truth_paths(diagram, controller, station) == []
    assert set(built.loggers) == TRACE_KEYS - {"time", "reference", "writing"}
    assert {f"{name}_log" for name in built.loggers} <= names
    # Pushes on the virtual pen act on the three fingertips that hold it.
    assert sorted(plant.get_body(b).name() for b, _ in built.ports.push_points) == sorted(TRIPOD_TIPS)

    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    pen = find_subsystem(diagram, "pen")
    pen_context = pen.GetMyContextFromRoot(context)
    plant.SetPositions(plant_context, np.asarray(DEFAULT_GRASP))
    np.testing.assert_allclose(diagram.GetOutputPort("pen.tip").Eval(context), hand.pen_tip0, atol=1e-12)
    assert pen.grasp_port.Eval(pen_context).min() > 0.015
    # The paper's top face is where the grasp's pen tip is (SceneGraph's signed distance).
    query = built.scene_graph.get_query_output_port().Eval(built.scene_graph.GetMyContextFromRoot(context))
    near = query.ComputeSignedDistanceToPoint(hand.pen_tip0, 0.01)
    assert [query.inspector().GetName(d.id_G) for d in near] == ["writing_table::top"]
    assert abs(near[0].distance) < 1e-9 and np.allclose(near[0].grad_W, [0, 0, 1])
    # Anywhere in the joint range the diagram's pen is Drake's (fingertips by CalcPointsPositions).
    reference = PlantPenKinematics(hand_plant(), hand.p_VP)
    for q in rng.uniform(hand.lower, hand.upper, size=(5, 16)):
        plant.SetPositions(plant_context, q)
        np.testing.assert_allclose(diagram.GetOutputPort("pen.tip").Eval(context), reference.pen(q), atol=1e-9)
        tips = reference.tip_positions(q)
        np.testing.assert_allclose(pen.pen_base_port.Eval(pen_context), tips.mean(axis=0), atol=1e-9)
        d = [np.linalg.norm(tips[a] - tips[b]) for a, b in ((0, 1), (0, 2), (1, 2))]
        np.testing.assert_allclose(pen.grasp_port.Eval(pen_context), d, atol=1e-9)


# ----------------------------------------------------------------------------- runs


def test_short_run_tracks_the_decoded_pen(scenario, short_trajectory, hand):
    s = scenario()
    result = run(s)
    m, trace = result.metrics, result.trace
    assert m["robot"] == "allegro" and set(m) <= set(SCHEMA) and all(k in m for k in ALLEGRO_KEYS + SHARED_KEYS)
    assert m["sim_seconds"] == pytest.approx(s.end_time)
    assert m["joint_limit_violations"] == 0 and m["decoded_joint_limit_violations"] == 0
    assert m["max_abs_actuation_Nm"] <= s.robot.effort_limit + 1e-12
    assert m["joint_tracking_rmse_rad"] < 5e-3
    assert m["decode_seconds"] is None  # loaded, not decoded
    # The executed pen (from the simulated plant state) tracks the reference about as well as the
    # decoded one (kappa of the decoded q): small against the 10 mm letter, ratio near 1.
    decoded = short_trajectory.meta["metrics"]
    assert m["decoded_tracking_rmse_mm"] == pytest.approx(decoded["pen_rmse_mm"], rel=1e-12)
    assert m["tracking_rmse_mm"] < 0.25 * 10.0
    assert m["tracking_rmse_mm"] <= m["decoded_tracking_rmse_mm"] + 0.2
    assert abs(m["tracking_rmse_ratio"] - 1) < 0.1
    assert m["contour_ink_to_reference_rmse_mm"] <= m["tracking_rmse_mm"]  # the nearest point is never farther than the timed one
    assert m["grasp_distance_error_mm"] < decoded["grasp_distance_error_mm"] + 0.2
    # The documented arrays, on one clock.
    assert set(trace) == TRACE_KEYS
    N = len(trace["time"])
    shapes = {"state": (N, 32), "pen_tip": (N, 3), "reference": (N, 3), "push": (N, 3), "writing": (N,),
              "desired_state": (N, 32), "actuation": (N, 16), "grasp_distances": (N, 3)}
    assert {k: trace[k].shape for k in shapes} == shapes
    assert trace["writing"].dtype == bool
    t0, t1 = s.timing.settle_s, s.timing.settle_s + s.timing.writing_s
    np.testing.assert_array_equal(trace["writing"], (trace["time"] >= t0 - 1e-12) & (trace["time"] <= t1 + 1e-12))
    np.testing.assert_array_equal(trace["push"], 0.0)
    # The logged pen is Drake's pen of the logged state.
    reference = PlantPenKinematics(hand_plant(), hand.p_VP)
    for i in (0, N // 2, N - 1):
        np.testing.assert_allclose(trace["pen_tip"][i], reference.pen(trace["state"][i, :16]), atol=1e-9)


def test_same_seed_same_trace_bytes_and_another_seed_differs(scenario):
    pushes = [Push(window=[0.1, 0.5], direction="normal", magnitude_N=0.2, profile="gaussian", hold_s=0.02)]
    a, b, c = (run(scenario(perturbations=pushes, random_seed=seed)).trace for seed in (3, 3, 4))
    assert set(a) == TRACE_KEYS
    for name in a:
        assert a[name].tobytes() == b[name].tobytes(), name
    assert np.abs(a["push"]).max() > 0.01  # the gaussian push did act
    assert not np.array_equal(a["push"], c["push"]) and not np.array_equal(a["pen_tip"], c["pen_tip"])


@pytest.mark.parametrize("vector", [[1, 0, 0], [0, -1, 0], [0, 0, 1]])
def test_a_push_moves_the_grasp_along_it_and_it_recovers(scenario, hand, vector):
    """0.2 N on the standing pen (0.4 s before the letter starts) for 0.1 s, against the unpushed run."""
    window = [0.05, 0.15]
    still = run(scenario(settle_s=0.4), end_time=0.4).trace
    pushed = run(scenario(settle_s=0.4, perturbations=[Push(window=window, direction="fixed", vector=vector,
                                                             magnitude_N=0.2)]), end_time=0.4).trace
    t = pushed["time"]
    inside = (t >= window[0]) & (t < window[1])
    np.testing.assert_array_equal(pushed["push"][inside], np.broadcast_to(0.2 * np.asarray(vector), (inside.sum(), 3)))
    np.testing.assert_array_equal(pushed["push"][~inside], 0.0)

    def centroid(trace):  # the fingertips' centroid, where the push acts
        return hand.fk.tip_positions(trace["state"][:, :16]).mean(axis=1)

    d = (centroid(pushed) - centroid(still)) * 1e3  # mm
    late = (t > 0.1) & (t <= 0.15)
    moved = d[late].mean(axis=0)
    assert moved @ vector > 1.0 and moved @ vector > 0.9 * np.linalg.norm(moved), moved
    assert np.abs(d[t > 0.35]).max() < 0.25 * np.linalg.norm(moved)  # recovered within 0.2 s


@pytest.mark.parametrize("magnitude, message", [(1000.0, "past its velocity limit (70 rad/s) (check 'joint_velocity')"),
                                                (1e20, "Drake stopped")])
def test_a_run_that_diverges_stops_with_the_simulated_time(scenario, magnitude, message):
    s = scenario(perturbations=[Push(window=[0.05, 0.5], direction="fixed", vector=[0, 0, 1], magnitude_N=magnitude)],
                 checks=Checks(max_lift_s=0.05))
    with pytest.raises(UserError, match=r"^simulation diverged at t = (\d\.\d{3}) s: ") as e:
        run(s)
    assert message in str(e.value)
    t = float(re.search(r"t = (\d\.\d{3}) s", str(e.value))[1])
    assert 0.05 <= t <= 0.5


def test_hand_divergence_check_names_the_time_and_the_joint():
    """The check the runner applies every ``checks.period_s`` to the simulated hand state."""
    lo, hi = -np.ones(16), np.ones(16)
    check_robot_state(0.5, np.zeros(32), lo, hi, robot="allegro")
    x = np.zeros(32)
    x[20] = np.nan
    with pytest.raises(UserError, match=r"^simulation diverged at t = 0\.500 s: the allegro state is NaN"):
        check_robot_state(0.5, x, lo, hi, robot="allegro")
    x = np.zeros(32)
    x[3] = 1.2
    with pytest.raises(UserError, match=r"joint 4 at 1\.200 rad is past its limit"):
        check_robot_state(0.5, x, lo, hi, robot="allegro")


# ----------------------------------------------------------------------------- the CLI


@pytest.mark.slow
def test_cli_run_writes_metrics_trace_recording_and_the_report_draws_from_them(short_trajectory, tmp_path,
                                                                              monkeypatch):
    path = write_scenario(tmp_path / "scenarios", short_yaml(short_trajectory, "recording: {enabled: true}\n"),
                          short_trajectory)
    monkeypatch.chdir(tmp_path)  # e.npz resolves next to the scenario, not here
    out = tmp_path / "runs" / "e"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [".cewrite-output", "metrics.json", "trace.npz", "scenario.yaml", "diagram.dot", "trace.png", "decoded.npz",
         "recording.html"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert all(k in metrics for k in SHARED_KEYS + ALLEGRO_KEYS)
    assert metrics["sim_seconds"] == pytest.approx(0.1 + short_trajectory.duration)
    with np.load(out / "trace.npz", allow_pickle=False) as trace:
        assert set(trace.files) == TRACE_KEYS and trace["pen_tip"].shape == (len(trace["time"]), 3)
    np.testing.assert_array_equal(JointTrajectory.load(out / "decoded.npz").q, short_trajectory.q)
    again = load_scenario(out / "scenario.yaml")  # the scenario as run, its path resolved
    assert again.robot.trajectory == str(tmp_path / "scenarios" / "e.npz")
    # The recording draws the pen and drops ink at (nearly) every publish time of the run.
    ribbons, pen = recorded_ink((out / "recording.html").read_text())
    # one ribbon per 0.1 s of ink (not an object per dot): the pen is on the paper all along
    assert pen and 0.8 * metrics["sim_seconds"] / 0.1 - 1 <= len(ribbons) <= metrics["sim_seconds"] / 0.1 + 1
    # The report (Figs. 11 and 12) draws from exactly these outputs.
    paths = write_report(out, tmp_path / "figures")
    assert [p.name for p in paths] == ["allegro_fig11_cost.png", "allegro_fig12_pen_path.png",
                                       "allegro_fig12_snapshots.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(p.name for p in paths)  # no temporaries
    assert [p.name for p in (tmp_path / "runs").iterdir()] == ["e"]


def test_the_shipped_scenario_runs_by_name_from_another_folder_with_a_tiny_decode(loop_cost, tmp_path, monkeypatch,
                                                                                capsys):
    cost = loop_cost(T=60).save(tmp_path / "small.npz")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    argv = ["simulate", "allegro_write_e", "--out", "run", "--set", "robot.iterations=5",
            "--set", f"letter.artifact={cost}", "--set", 'letter.shape=""', "--set", "timing.writing_s=0.3",
            "--set", "recording.enabled=false", "--quiet",
            "--set", "checks.min_coverage=0"]  # 5 iterations decode no letter (coverage 25 %): the folders are tested
    argv += [a for o in VIRTUAL_REPLAY for a in ("--set", o)]  # the fast replay (the shipped pen is physical)
    from clocks import check_run_clocks, timed

    code, wall, cpu = timed(main, argv)
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    out = elsewhere / "run"
    metrics = json.loads((out / "metrics.json").read_text())
    assert printed == metrics
    assert all(k in metrics for k in SHARED_KEYS) and metrics["robot"] == "allegro"
    assert metrics["perturbations"] == [] and metrics["source"] == "synthetic"
    assert metrics["sim_seconds"] == pytest.approx(0.2 + 0.3 + 0.2)
    check_run_clocks(metrics, wall, cpu)
    assert metrics["decode_seconds"] > 0  # decoded now, with the overridden settings
    decoded = JointTrajectory.load(out / "decoded.npz")
    assert decoded.cost_history.shape == (5, 15) and decoded.meta["cost_source"] == "synthetic"
    assert not (out / "recording.html").exists()
    assert sorted(p.name for p in elsewhere.iterdir()) == ["run"]


def test_shipped_scenario_loads_by_name():
    assert "allegro_write_e" in shipped_scenarios()
    s = load_scenario("allegro_write_e")
    assert isinstance(s.robot, AllegroRobot) and s.robot_name == "allegro"
    assert (s.robot.samples, s.robot.iterations, s.robot.letter_height_m) == (15, 1000, 0.02)
    assert s.letter.shape == "heee" and s.robot.trajectory == ""
    # The shipped hand holds a real pen (issue 10, item 7); the virtual replay is an override away.
    assert s.robot.pen == "physical" and s.plant_config.contact_model == "hydroelastic_with_fallback"
    assert len(s.perturbations) == 2
    # 2 ms steps (the plant's and the controller's), logs on a multiple of them; the SOCP force split on.
    assert (s.plant_config.time_step, s.log_period_s, s.robot.friction_target) == (0.002, 0.004, 0.5)
    replay = load_scenario("allegro_write_e", list(VIRTUAL_REPLAY))
    assert replay.robot.pen == "virtual" and replay.perturbations == []


ROBOT = "robot: !AllegroRobot {{trajectory: e.npz, {}}}\n"
BAD = {
    "negative kp": (ROBOT.format("kp: -1"), "robot.kp must be positive"),
    "nan kd": (ROBOT.format("kd: .nan"), "robot.kd must be positive"),
    "zero effort limit": (ROBOT.format("effort_limit: 0"), "robot.effort_limit"),
    "one sample": (ROBOT.format("samples: 1"), "robot.samples"),
    "negative iterations": (ROBOT.format("iterations: -5"), "robot.iterations"),
    "zero letter height": (ROBOT.format("letter_height_m: 0"), "robot.letter_height_m"),
    "nan letter height": (ROBOT.format("letter_height_m: .nan"), "robot.letter_height_m"),
    "wrong type": (ROBOT.format("kp: strong"), "'strong'"),
    "target cone wider than the design cone": (ROBOT.format("friction_target: 0.9"), "robot.friction_target"),
    "zero pad force bound": (ROBOT.format("max_pad_force_N: 0"), "robot.max_pad_force_N must be positive"),
    "unknown robot key": (ROBOT.format("no_such_key: 1"), "no_such_key"),
    "old ink_period key": (ROBOT.format("ink_period: 0.02"), "ink_period"),
    "unknown tag": ("robot: !Allegro {trajectory: e.npz}\n", "Allegro"),
    "negative seed": (ROBOT.format("kp: 1") + "random_seed: -1\n", "random_seed"),
    "negative settle": (ROBOT.format("kp: 1") + "timing: {settle_s: -0.1}\n", "timing.settle_s"),
    "publish below the step": (ROBOT.format("kp: 1") + "recording: {publish_period_s: 0.0001}\n",
                               "publish_period_s"),
    "no letter, no trajectory": ("robot: !AllegroRobot {}\n", "letter needs"),
    "missing trajectory": ("robot: !AllegroRobot {trajectory: nope.npz}\n", "nope.npz"),
    "garbage trajectory": ("robot: !AllegroRobot {trajectory: garbage.npz}\n", "garbage.npz"),
    "a cost model as trajectory": ("robot: !AllegroRobot {trajectory: cost.npz}\n", "joint_trajectory"),
    "another robot's joints": ("robot: !AllegroRobot {trajectory: other.npz}\n", "joints do not match"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_are_one_error_line_exit_2_and_write_nothing(case, tmp_path, short_trajectory, loop_cost,
                                                                   capsys):
    text, message = BAD[case]
    folder = tmp_path / "in"
    path = write_scenario(folder, text, short_trajectory)
    (folder / "garbage.npz").write_bytes(b"garbage")
    loop_cost(T=20).save(folder / "cost.npz")
    other = dict(np.load(folder / "e.npz", allow_pickle=False))
    other["joint_names"] = np.array([f"iiwa_joint_{i}" for i in range(16)])
    with open(folder / "other.npz", "wb") as f:
        np.savez(f, **other)
    before = sorted(p.name for p in folder.iterdir())
    out = tmp_path / "run"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 2
    captured = capsys.readouterr()
    err = captured.err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    assert message in err, err
    assert captured.out == ""
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["in"]  # no partial or staged folder
    assert sorted(p.name for p in folder.iterdir()) == before


def test_the_old_format_robot_allegro_is_a_user_error(tmp_path):
    path = write_scenario(tmp_path, "letter: {shape: heee}\nrobot: allegro\n")
    with pytest.raises(UserError, match="'robot' must be a tagged section"):
        load_scenario(path)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["bad seed", "short run"])
def test_stderr_of_a_real_process_is_the_error_line_alone(case, short_trajectory, tmp_path):
    # Drake's log lines (Meshcat's "listening at") reach stderr only in a real process.
    extra = "recording: {enabled: true}\n" + ("random_seed: -1\n" if case == "bad seed" else "")
    path = write_scenario(tmp_path, short_yaml(short_trajectory, extra), short_trajectory)
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "cewrite_drake.cli", "simulate", str(path), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    if case == "bad seed":
        assert p.returncode == 2, p.stderr
        assert p.stderr == f"error: {path}: random_seed must be an integer from 0 to 4294967295 (2^32 - 1: Drake's RandomGenerator), got -1\n", p.stderr
        assert sorted(x.name for x in tmp_path.iterdir()) == ["e.npz", "s.yaml"]
    else:
        assert p.returncode == 0 and p.stderr == "", p.stderr
        assert (out / "recording.html").is_file()


def test_the_virtual_pen_hand_moves_in_free_space_over_its_table(scenario):
    """The virtual replay's hand never touches its table (SceneGraph filters every hand-table
    pair; the thumb's pad reached the paper from ~4 s of the "e" and lagged its joints: 1.79 mm of
    fingertip distance change), while the hand's own pairs are as the plant left them."""
    s = scenario()
    built = build_writing_diagram(s, plan_scenario(s))
    plant, inspector = built.plant, built.scene_graph.model_inspector()
    hand, table = (plant.GetModelInstanceByName(name) for name in ("allegro", "writing_table"))

    def geometries(model):
        return [g for i in plant.GetBodyIndices(model) for g in plant.GetCollisionGeometriesForBody(plant.get_body(i))]

    pairs = [(a, b) for a in geometries(hand) for b in geometries(table)]
    assert s.robot.pen == "virtual" and len(pairs) >= 3  # (the three pads collide; the table is one box)
    assert all(inspector.CollisionFiltered(a, b) for a, b in pairs)
    tips = [plant.GetCollisionGeometriesForBody(plant.GetBodyByName(t))[0] for t in TRIPOD_TIPS]
    assert not inspector.CollisionFiltered(tips[0], tips[1])


def test_a_trajectory_is_refused_for_another_letter_by_name_or_by_shape_and_taken_for_its_own(short_trajectory, hand,
                                                                                              loop_cost, arc_cost):
    from cewrite_drake.robots.allegro.decoding import check_decoded_for

    own = loop_cost(T=60)  # the cost short_trajectory was decoded from (source "synthetic")
    check_decoded_for(short_trajectory, "synthetic", where="e.npz", cost=own, hand=hand)  # its own letter: taken
    check_decoded_for(short_trajectory, None, where="e.npz")  # a letter without a name: nothing to compare
    with pytest.raises(UserError, match="was decoded for the letter synthetic, the scenario's letter is lasa:heee"):
        check_decoded_for(short_trajectory, "lasa:heee", where="e.npz")
    other = arc_cost(T=60)  # another letter of the same length, no name
    with pytest.raises(UserError, match=r"not the scenario's letter \(unnamed\).*differs from the letter's x_ref by"):
        check_decoded_for(short_trajectory, None, where="e.npz", cost=other, hand=hand)
    with pytest.raises(UserError, match="the letter's cost has 20 samples, the trajectory 60"):
        check_decoded_for(short_trajectory, None, where="e.npz", cost=loop_cost(T=20), hand=hand)


def test_the_virtual_pen_refuses_a_trajectory_of_another_letter_without_encoding(tmp_path, short_trajectory, capsys):
    path = write_scenario(tmp_path / "in", "letter: {shape: heee}\n" + short_yaml(short_trajectory), short_trajectory)
    out = tmp_path / "run"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "decoded for the letter synthetic, the scenario's letter is lasa:heee" in err, err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["in"]
