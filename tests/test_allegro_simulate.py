"""The Allegro writing diagram: a short run, its ports and systems, the scenario runner, bad input."""

import json

import numpy as np
import pytest

from cewrite_drake.allegro.diagram import DEFAULT_GRASP, build_writing_diagram
from cewrite_drake.allegro.kinematics import writing_hand
from cewrite_drake.allegro.simulate import decode_allegro, load_scenario, simulate
from cewrite_drake.allegro.systems import JointTrajectorySource
from cewrite_drake.cli import main
from cewrite_drake.decode import DecodeSettings, JointTrajectory
from cewrite_drake.errors import UserError

from test_decode import synthetic_cost


@pytest.fixture(scope="module")
def hand():
    return writing_hand()


@pytest.fixture(scope="module")
def short_trajectory(hand):
    """A quickly decoded 0.6 s letter (T = 60): a real decoded motion, not a hand-made one."""
    cost = synthetic_cost(T=60)
    cost.meta["dt"] = 0.01
    return decode_allegro(cost, DecodeSettings(iterations=25, letter_height=0.01), hand=hand)


def test_trajectory_source_interpolates_and_holds(short_trajectory):
    traj = short_trajectory
    source = JointTrajectorySource(traj.t, traj.q, start_time=0.1)
    context = source.CreateDefaultContext()
    for i in (0, 17, len(traj.t) - 1):
        context.SetTime(0.1 + traj.t[i] - traj.t[0])
        x = source.state_port.Eval(context)
        np.testing.assert_allclose(x[:16], traj.q[i], atol=1e-12)
    context.SetTime(0.0)  # before the start: hold the grasp at rest
    x = source.state_port.Eval(context)
    np.testing.assert_allclose(x[:16], traj.q[0], atol=1e-12)
    np.testing.assert_array_equal(x[16:], 0.0)
    np.testing.assert_array_equal(source.acceleration_port.Eval(context), 0.0)


def test_diagram_names_and_exported_ports(short_trajectory, hand):
    diagram = build_writing_diagram(trajectory=short_trajectory, hand=hand)
    outputs = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert outputs == {"allegro.state", "allegro.desired_state", "allegro.actuation", "pen.tip", "pen.base",
                       "pen.grasp_distances"}
    names = {s.get_name() for s in diagram.GetSystems()}
    assert {"plant", "scene_graph", "trajectory", "pd_control", "effort_limit", "pen"} <= names
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), np.asarray(DEFAULT_GRASP))
    np.testing.assert_allclose(diagram.GetOutputPort("pen.tip").Eval(context), hand.pen_tip0, atol=1e-12)
    assert diagram.GetOutputPort("pen.grasp_distances").Eval(context).min() > 0.015


def test_short_diagram_run_tracks_the_decoded_pen(short_trajectory, hand):
    result = simulate(short_trajectory, hand=hand, start_time=0.05, settle_time=0.05)
    m = result["metrics"]
    assert m["joint_limit_violations"] == 0
    assert m["max_abs_actuation_nm"] <= 0.7 + 1e-12
    assert m["joint_tracking_rmse_rad"] < 5e-3
    # PD tracking adds little to the decoded trajectory's own error (independent check: the
    # executed pen comes from the simulated plant state, the decoded one from kappa).
    assert m["pen_rmse_mm"] <= m["decoded_pen_rmse_mm"] + 0.2
    assert m["grasp_distance_error_mm"] < m["decoded_grasp_distance_error_mm"] + 0.2
    trace = result["trace"]
    assert trace["q"].shape[1] == 16 and trace["pen_tip"].shape[1] == 3
    assert "pd_control" in result["diagram_dot"]


def test_scenario_run_writes_metrics_trace_and_recording(short_trajectory, tmp_path):
    short_trajectory.save(tmp_path / "e.npz")
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("robot: allegro\ntrajectory: e.npz\nstart_time: 0.05\nsettle_time: 0.05\n")
    out = tmp_path / "run"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("pen_rmse_mm", "decoded_pen_rmse_mm", "grasp_distance_error_mm", "joint_limit_violations",
                "realtime_factor"):
        assert key in metrics
    assert (out / "recording.html").stat().st_size > 10_000
    assert "ink" in (out / "recording.html").read_text()
    with np.load(out / "trace.npz", allow_pickle=False) as trace:
        assert trace["pen_tip"].shape[1] == 3
    np.testing.assert_array_equal(JointTrajectory.load(out / "decoded.npz").q, short_trajectory.q)
    # The report (Figs. 11 and 12) draws from exactly these outputs.
    from cewrite_drake.allegro.report import write_report

    paths = write_report(out, tmp_path / "figures")
    assert [p.name for p in paths] == ["allegro_fig11_cost.png", "allegro_fig12_pen_path.png", "allegro_fig12_snapshots.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(p.name for p in paths)  # no temporaries


@pytest.mark.parametrize("text, message", [
    ("robot: allegro\nkp: -1\n", "kp"),
    ("robot: allegro\nsamples: 0\n", "samples"),
    ("robot: allegro\niterations: -5\n", "iterations"),
    ("robot: allegro\nseed: -1\n", "seed"),
    ("robot: allegro\nletter_height: 0\n", "letter_height"),
    ("robot: allegro\nletter_height: .nan\n", "letter_height"),
    ("robot: allegro\nsettle_time: -0.1\n", "settle_time"),
    ("robot: allegro\nink_period: 0\n", "ink_period"),
    ("robot: allegro\nno_such_key: 1\n", "no_such_key"),
])
def test_bad_scenarios_are_user_errors(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(UserError, match=message):
        load_scenario(path)


def test_scenario_with_a_bad_trajectory_file_fails_cleanly(tmp_path, capsys):
    (tmp_path / "e.npz").write_bytes(b"garbage")
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("robot: allegro\ntrajectory: e.npz\n")
    out = tmp_path / "run"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize("case", ["bad seed", "short run"])
def test_stderr_of_a_real_process_is_the_error_line_alone(case, short_trajectory, tmp_path):
    # Drake's log lines (Meshcat's "listening at") reach stderr only in a real process.
    import subprocess
    import sys

    short_trajectory.save(tmp_path / "e.npz")
    scenario = tmp_path / "s.yaml"
    scenario.write_text("robot: allegro\ntrajectory: e.npz\nstart_time: 0.05\nsettle_time: 0.05\n"
                        + ("seed: -1\n" if case == "bad seed" else ""))
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "cewrite_drake.cli", "simulate", str(scenario), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    if case == "bad seed":
        assert p.returncode == 2 and p.stderr == "error: seed must be a non-negative integer, got -1\n", p.stderr
        assert sorted(x.name for x in tmp_path.iterdir()) == ["e.npz", "s.yaml"]
    else:
        assert p.returncode == 0 and p.stderr == "", p.stderr
        assert (out / "recording.html").is_file()


def test_shipped_scenario_loads():
    from cewrite_drake.resources import DIAGRAMS_DIR

    scenario = load_scenario(DIAGRAMS_DIR / "allegro_write_e.yaml")
    assert scenario.robot == "allegro" and scenario.samples == 15 and scenario.iterations == 1000


def test_hand_divergence_check_names_the_time_and_the_joint():
    """The check the Allegro runner applies every 10 ms to the simulated hand state."""
    import numpy as np
    import pytest

    from cewrite_drake.errors import UserError
    from cewrite_drake.simulate import check_robot_state

    lo, hi = -np.ones(16), np.ones(16)
    check_robot_state(0.5, np.zeros(32), lo, hi, robot="hand")
    x = np.zeros(32)
    x[20] = np.nan
    with pytest.raises(UserError, match=r"^simulation diverged at t = 0\.500 s: the hand state is NaN"):
        check_robot_state(0.5, x, lo, hi, robot="hand")
    x = np.zeros(32)
    x[3] = 1.2
    with pytest.raises(UserError, match=r"joint 4 at 1\.200 rad is past its limit"):
        check_robot_state(0.5, x, lo, hi, robot="hand")


def test_ink_period_shorter_than_the_time_step_is_refused(tmp_path):
    import pytest

    from cewrite_drake.allegro.simulate import AllegroScenario
    from cewrite_drake.errors import UserError

    with pytest.raises(UserError, match="ink_period"):
        AllegroScenario(ink_period=1e-9).validate()
