"""run / cewrite simulate on shortened KUKA scenarios: outputs, metrics, divergence, bad input."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.robots.kuka.config import KukaRobot
from cewrite_drake.robots.kuka.model import make_controller_plant
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.runner import check_robot_state, run
from cewrite_drake.simulation.scenario import Checks, Push, load_scenario, shipped_scenarios

SHORT = """letter:
  artifact: {artifact}
timing: {{settle_s: 0.1, writing_s: 1.0, hold_s: 0.0}}
perturbations:
  - window: [0.5, 0.6]
    direction: normal
    magnitude_N: 2.0
robot: !KukaRobot
  letter_height_m: {height}
"""

#: The metrics both robots report (simulation/metrics.py SCHEMA).
SHARED_KEYS = ("tracking_rmse_mm", "contour_rmse_mm", "sim_seconds", "wall_seconds", "cpu_seconds",
               "realtime_factor", "perturbations")


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_cli_simulate_writes_every_output_with_relative_paths(g_cost_file, tmp_path, monkeypatch):
    folder = tmp_path / "scenarios"
    folder.mkdir()
    (folder / "g.npz").write_bytes(Path(g_cost_file).read_bytes())
    scenario = _write(folder / "short.yaml", SHORT.format(artifact="g.npz", height=0.03))
    monkeypatch.chdir(tmp_path)  # the artifact resolves next to the scenario, not here
    out = tmp_path / "runs" / "short"
    assert main(["simulate", str(scenario), "--out", str(out), "--quiet"]) == 0
    for name in ("metrics.json", "trace.npz", "scenario.yaml", "diagram.dot", "recording.html", "trace.png"):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    for key in (*SHARED_KEYS, "contact_fraction", "pen_force_mean_N"):
        assert key in m, key
    assert m["robot"] == "kuka" and m["sim_seconds"] == pytest.approx(1.1)
    assert m["contact_fraction"] > 0.95
    (w,) = m["perturbations"]
    assert w["window"] == [0.5, 0.6] and w["max_deviation_mm"] > 0 and w["stiffness_normal"] > 0
    with np.load(out / "trace.npz", allow_pickle=False) as z:
        assert {"time", "pen_tip", "reference", "contact_force", "in_contact", "push", "writing"} <= set(z.files)
        assert z["pen_tip"].shape == z["reference"].shape == z["push"].shape == (len(z["time"]), 3)
    # The scenario as run: the artifact resolved next to the scenario file, loadable again.
    ran = load_scenario(out / "scenario.yaml")
    assert ran.letter.artifact == str((folder / "g.npz").resolve())
    assert isinstance(ran.robot, KukaRobot) and ran.robot.letter_height_m == 0.03
    assert "meshcat" in (out / "recording.html").read_text()[:20000].lower()
    assert [p.name for p in (tmp_path / "runs").iterdir()] == ["short"]  # no temporary leftovers


def test_cli_simulates_a_shipped_scenario_by_name_with_overrides(g_cost_file, tmp_path, monkeypatch, capsys):
    # By name, from a folder that holds no scenario; the --set overrides shorten the run, drop the
    # pushes and the recording, and swap the on-the-fly GShape encoding for a cost artifact. A 3 cm
    # letter: a 10 cm G in 0.3 s needs 2.5x the iiwa's rated joint speed (the joint_velocity check).
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "G"
    argv = ["simulate", "kuka_write_G", "--out", "G", "--set", "robot.letter_height_m=0.03",
            "--set", "timing.writing_s=0.3", "--set", "timing.settle_s=0.1", "--set", "timing.hold_s=0.0",
            "--set", "perturbations=[]", "--set", "recording.enabled=false",
            "--set", f"letter.artifact={g_cost_file}", "--set", 'letter.shape=""', "--quiet"]
    from clocks import check_run_clocks, timed

    code, wall, cpu = timed(main, argv)
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    m = json.loads((out / "metrics.json").read_text())
    assert printed == m
    for key in SHARED_KEYS:
        assert key in m, key
    assert m["sim_seconds"] == pytest.approx(0.4) and m["perturbations"] == []
    assert 0 < m["tracking_rmse_mm"] < 5 and 0 < m["contour_ink_to_reference_rmse_mm"] <= m["tracking_rmse_mm"] + 1e-9
    check_run_clocks(m, wall, cpu)
    assert sorted(p.name for p in out.iterdir()) == [".cewrite-output", "diagram.dot", "metrics.json", "scenario.yaml",
                                                      "trace.npz", "trace.png"]  # no recording
    assert load_scenario(out / "scenario.yaml").letter.artifact == str(g_cost_file)


def test_push_moves_the_pen_and_it_recovers(kuka_scenario):
    scenario, plan = kuka_scenario(
        settle_s=0.8, writing_s=0.1, hold_s=0.0,
        perturbations=[Push(window=[0.1, 0.3], direction="fixed", vector=[0, 1, 0], magnitude_N=3.0)],
    )
    r = run(scenario, plan=plan, end_time=0.7)  # the pen stands at the start point: no writing yet
    tr = r.trace
    t = tr["time"]
    dy = tr["pen_tip"][:, 1] - tr["reference"][:, 1]
    k = plan.gains.K[0, 1, 1]
    during = (t > 0.25) & (t < 0.3)
    assert dy[during].mean() > 0.5 * 3.0 / k  # moved along the push (friction holds back part of it)
    # Recovered: back to where static friction (0.3 x 2 N) can hold it against the stiffness.
    assert abs(dy[t > 0.55]).max() < 1.2 * 0.3 * 2.0 / k
    assert np.all(tr["in_contact"][t > 0.05] == 1)


def test_divergence_is_reported_with_the_time(kuka_scenario):
    scenario, plan = kuka_scenario(
        settle_s=0.05, writing_s=1.0, hold_s=0.0, checks=Checks(max_lift_s=0.05),
        perturbations=[Push(window=[0.1, 1.0], direction="fixed", vector=[0, 0, 1], magnitude_N=30.0)],
    )
    with pytest.raises(UserError, match=r"diverged at t = 0\.\d+ s: the pen left the paper"):
        run(scenario, plan=plan)


@pytest.mark.parametrize("phase, window", [("settle", [0.1, 0.4]), ("hold", [1.6, 1.9])])
def test_pen_lift_is_caught_outside_the_writing_time(kuka_scenario, phase, window):
    # The pen is meant to be on the paper the whole run: a 30 N pull up while it waits at the
    # start (settle) or at the end (hold) lifts it off, and the run stops inside that window.
    scenario, plan = kuka_scenario(
        settle_s=0.5, writing_s=1.0, hold_s=0.5, letter_height_m=0.03, checks=Checks(max_lift_s=0.05),
        perturbations=[Push(window=window, direction="fixed", vector=[0, 0, 1], magnitude_N=30.0)],
    )
    with pytest.raises(UserError, match=r"diverged at t = (\d\.\d+) s: the pen left the paper") as e:
        run(scenario, plan=plan)
    m = re.search(r"t = (\d\.\d+) s: .*tip (-?\d+\.\d) mm above it", str(e.value))
    t, height = float(m[1]), float(m[2])
    assert window[0] + scenario.checks.max_lift_s < t <= window[1], str(e.value)
    assert not (0.5 <= t <= 1.5)  # not during the writing time
    assert height > 2.0, str(e.value)


PUSHED = """letter:
  artifact: {artifact}
timing: {{settle_s: 0.5, writing_s: 0.1, hold_s: 0.0}}
checks: {{max_lift_s: 5.0, velocity_limit_scale: 1.0e6, max_depth_m: 10.0}}  # the joint_velocity and pen_depth checks would fire first
perturbations:
  - window: [0.05, 0.5]
    direction: fixed
    vector: [0, 1, 0]
    magnitude_N: {magnitude}
robot: !KukaRobot {{}}
"""


def _cli_fails(capsys, tmp_path, scenario):
    """Run ``cewrite simulate`` on ``scenario``: exit 2, one stderr line, no output folder; return the line."""
    out = tmp_path / "runs" / "out"
    assert main(["simulate", str(scenario), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert not (tmp_path / "runs").exists()  # no partial or temporary folder, nor the parent made for it
    return err


def test_joint_limit_blown_stops_with_the_time(g_cost_file, tmp_path, capsys):
    # A 1 MN push on the pen tip throws the arm through its joint limits within the window.
    scenario = _write(tmp_path / "pushed.yaml", PUSHED.format(artifact=g_cost_file, magnitude="1.0e6"))
    err = _cli_fails(capsys, tmp_path, scenario)
    m = re.search(r"diverged at t = (\d+\.\d{3}) s: joint (\d) at (-?\d+\.\d+) rad is past its limit", err)
    assert m, err
    t, j, q = float(m[1]), int(m[2]), float(m[3])
    checks = Checks()
    assert 0.05 < t <= 0.5  # during the push, at a check time
    assert t == pytest.approx(round(t / checks.period_s) * checks.period_s)
    plant = make_controller_plant()
    lo, hi = plant.GetPositionLowerLimits()[j - 1], plant.GetPositionUpperLimits()[j - 1]
    assert q > hi + checks.limit_margin_rad or q < lo - checks.limit_margin_rad


def test_nan_stops_with_the_time(g_cost_file, tmp_path, capsys):
    # A 1e20 N push makes the controller's torque NaN on the first step of the window;
    # Drake's contact solver refuses it: one line with the time, Drake's first sentence.
    scenario = _write(tmp_path / "pushed.yaml", PUSHED.format(artifact=g_cost_file, magnitude="1.0e20"))
    err = _cli_fails(capsys, tmp_path, scenario)
    m = re.search(r"diverged at t = (\d+\.\d{3}) s: Drake stopped: .*NaN", err)
    assert m, err
    assert 0.05 <= float(m[1]) < 0.1
    assert len(err) < 200  # not Drake's whole paragraph


def test_check_robot_state_on_a_simulated_arm_state(kuka_scenario):
    scenario, plan = kuka_scenario(settle_s=1.0)
    built = build_writing_diagram(scenario, plan)
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    built.plant.SetPositions(built.plant.GetMyMutableContextFromRoot(ctx), built.ports.model, built.ports.q_initial)
    sim.AdvanceTo(0.02)
    x = built.diagram.GetOutputPort("robot.state").Eval(ctx).copy()
    margin = scenario.checks.limit_margin_rad
    lo = built.plant.GetPositionLowerLimits() - margin
    hi = built.plant.GetPositionUpperLimits() + margin
    check_robot_state(0.02, x, lo, hi, robot="kuka")  # the real state is fine
    for i in (3, 10):  # a position, a velocity
        bad = x.copy()
        bad[i] = np.nan
        with pytest.raises(UserError, match=r"^simulation diverged at t = 0\.020 s: the kuka state is NaN"):
            check_robot_state(0.02, bad, lo, hi, robot="kuka")
    bad = x.copy()
    bad[1] = hi[1] - 0.01  # inside the allowed overshoot
    check_robot_state(0.02, bad, lo, hi, robot="kuka")
    bad[1] = hi[1] + 0.01
    with pytest.raises(UserError, match=rf"^simulation diverged at t = 0\.020 s: joint 2 at {bad[1]:.3f} rad is past"):
        check_robot_state(0.02, bad, lo, hi, robot="kuka")
    bad = x.copy()
    bad[5] = lo[5] - 0.2
    with pytest.raises(UserError, match=r"joint 6 at .* past its limit"):
        check_robot_state(0.02, bad, lo, hi, robot="kuka")


_LETTER = "letter: {{artifact: {a}}}\n"
BAD = {
    "unknown key": (_LETTER + "colour: red\nrobot: !KukaRobot {{}}\n", "['colour'] were unknown"),
    "unknown robot key": (_LETTER + "robot: !KukaRobot {{colour: red}}\n", "['colour'] were unknown"),
    "unknown robot tag": (_LETTER + "robot: !PumaRobot {{}}\n", "PumaRobot"),
    "wrong type": (_LETTER + "robot: !KukaRobot {{pen_force_N: strong}}\n", "float: 'strong'"),
    "missing artifact": ("letter: {{artifact: nowhere.npz}}\nrobot: !KukaRobot {{}}\n", "artifact not found"),
    "negative duration": (_LETTER + "timing: {{writing_s: -2}}\nrobot: !KukaRobot {{}}\n", "timing.writing_s"),
    "window outside": (_LETTER + "perturbations: [{{window: [10.5, 12]}}]\nrobot: !KukaRobot {{}}\n",
                       "outside the horizon"),
    "letter too big": (_LETTER + "robot: !KukaRobot {{letter_height_m: 0.6}}\n", "does not fit the table"),
    "letter out of reach": (
        _LETTER + "robot: !KukaRobot {{letter_height_m: 0.05, center_xy: [0.8, 0.28]}}\n", "at [0.8, 0.28] is out of the arm's reach"),
    "missing weights artifact": (
        _LETTER + "robot: !KukaRobot {{weights_from: {{artifact: gone.npz}}}}\n", "artifact not found"),
    "infinite push": (
        _LETTER + "perturbations: [{{window: [1, 2], magnitude_N: .inf}}]\nrobot: !KukaRobot {{}}\n", "must be finite"),
    "nan height": (_LETTER + "robot: !KukaRobot {{letter_height_m: .nan}}\n", "letter_height_m must be finite"),
    "negative window": (_LETTER + "perturbations: [{{window: [-0.5, 1]}}]\nrobot: !KukaRobot {{}}\n",
                        "outside the horizon"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_give_one_line_errors(case, g_cost_file, tmp_path, capsys):
    text, needle = BAD[case]
    scenario = _write(tmp_path / "bad.yaml", text.format(a=g_cost_file))
    out = tmp_path / "out"
    assert main(["simulate", str(scenario), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and needle in err, err
    assert not out.exists() and list(tmp_path.iterdir()) == [scenario]


def test_shipped_scenarios_load_and_have_their_pictures():
    shipped = shipped_scenarios()
    names = sorted(name for name in shipped if name.startswith("kuka_"))
    assert names == ["kuka_write_G", "kuka_write_G_constant_stiffness", "kuka_write_G_lqg", "kuka_write_G_real",
                     "kuka_write_N_with_G_cost",
                     "kuka_write_W_with_G_cost"]
    for name in names:
        s = load_scenario(name)
        assert isinstance(s.robot, KukaRobot) and s.robot.letter_height_m == pytest.approx(0.10)
        assert shipped[name].with_suffix(".svg").is_file()
    g = load_scenario("kuka_write_G")
    assert len(g.perturbations) == 2 and g.robot.pen_force_N >= 1.0
    assert load_scenario("kuka_write_G_constant_stiffness").robot.gains == "constant"
    assert load_scenario("kuka_write_N_with_G_cost").robot.weights_from.shape == "GShape"


def _short_demo_scenario(monkeypatch):
    """Make the demo's kuka_write_G_real run 2.05 s: a 5 cm letter in 1.5 s (the speed of the 10 cm one in 3 s),
    the same two pushes moved into its writing time."""
    import cewrite_drake.simulation.demo as demo

    short = ["timing.settle_s=0.45",  # the tare in the air, the descent and the force ramp: 0.4 s "timing.writing_s=1.5", "timing.hold_s=0.1", "robot.letter_height_m=0.05",
             "perturbations=[{window: [0.8, 0.9], magnitude_N: 4.0}, {window: [1.3, 1.4], magnitude_N: 4.0}]"]
    monkeypatch.setattr(demo, "load_scenario", lambda path, overrides=(): load_scenario(path, [*overrides, *short]))


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:Attempting to set identical")  # the test cost model's flat NLL curve
def test_cli_demo_writes_everything_and_prints_the_recording(g_cost_file, tmp_path, capsys, monkeypatch):
    # The whole demo on a given cost model (--cost skips the G encoding; the particle is still
    # encoded for Fig. 6), its kuka_write_G run shortened, recorded.
    _short_demo_scenario(monkeypatch)
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--cost", str(g_cost_file)]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[-1] == str(out / "kuka_G" / "recording.html")
    html = Path(printed[-1])
    assert html.is_file() and "meshcat" in html.read_text()[:20000].lower()
    for name in ("fig6_particle.png", "fig8_G_ellipses.png", "nll_curve.png", "particle.npz"):
        assert (out / "encoding" / name).is_file(), name
    for name in ("metrics.json", "trace.npz", "trace.png"):
        assert (out / "kuka_G" / name).is_file(), name
    copy = load_scenario(out / "kuka_write_G_real.yaml")
    assert copy.letter.artifact == str(Path(g_cost_file).resolve()) and not copy.letter.shape
    m = json.loads((out / "kuka_G" / "metrics.json").read_text())
    assert m["sim_seconds"] == pytest.approx(copy.end_time) and len(m["perturbations"]) == 2
    assert m["contact_fraction"] > 0.95
    assert "plant" in m  # the main job runs on an arm that is not its model
    assert abs(m["pen_force_mean_N"] - copy.robot.pen_force_N) < 0.2  # the force regulator (issue 19's band)
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]  # staged and renamed: no temporary folder left


def test_failed_demo_leaves_no_output_folder(g_cost_file, tmp_path, capsys, monkeypatch):
    # The demo fails halfway: the encoding figures are written, then the KUKA run stops after
    # writing part of its folder. Nothing is left (no partial or temporary folder), and an
    # older demo folder stays as it was.
    import cewrite_drake.simulation.demo as demo

    def fake_encoding(*, out_dir, **kwargs):
        out_dir.mkdir(parents=True)
        (out_dir / "G.npz").write_bytes(Path(g_cost_file).read_bytes())
        return [out_dir / "G.npz"]

    def failing_run(scenario, out_dir, **kwargs):
        out_dir.mkdir(parents=True)
        (out_dir / "metrics.json").write_text("{}")
        raise UserError("simulation diverged at t = 1.234 s: the pen left the paper")

    monkeypatch.setattr(demo, "write_encoding", fake_encoding)
    monkeypatch.setattr(demo, "simulate_to_folder", failing_run)
    runs = tmp_path / "runs"
    out = runs / "demo"
    assert main(["demo", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == "error: simulation diverged at t = 1.234 s: the pen left the paper\n", err
    assert not runs.exists()  # the parent made for the output goes with it, left empty
    out.mkdir(parents=True)
    (out / "old.txt").write_text("an earlier demo")
    assert main(["demo", "--out", str(out)]) == 2
    assert [p.name for p in runs.iterdir()] == ["demo"] and [p.name for p in out.iterdir()] == ["old.txt"]


@pytest.mark.slow
@pytest.mark.parametrize("case", ["missing artifact", "nan"])
def test_cli_user_errors_are_the_only_stderr_line_in_a_real_process(case, g_cost_file, tmp_path):
    # In a real process Drake's log lines (e.g. Meshcat's "listening at") reach stderr too;
    # pytest captures them in-process, so this runs the installed command.
    text = (BAD["missing artifact"][0].format(a=g_cost_file) if case == "missing artifact"
            else PUSHED.format(artifact=g_cost_file, magnitude="1.0e20"))
    scenario = _write(tmp_path / "s.yaml", text)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "cewrite_drake.cli", "simulate", str(scenario), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith("error: ") and p.stderr.count("\n") == 1, p.stderr
    assert ("artifact not found" if case == "missing artifact" else "diverged at t = 0.0") in p.stderr
    assert not out.exists() and sorted(x.name for x in tmp_path.iterdir()) == ["s.yaml"]


def test_a_plan_of_other_writing_times_is_refused(kuka_scenario):
    scenario, _ = kuka_scenario(0.1, 0.5, 0.0)
    _, other = kuka_scenario(0.1, 0.6, 0.0)
    with pytest.raises(ValueError, match="not the scenario's"):
        run(scenario, plan=other)
