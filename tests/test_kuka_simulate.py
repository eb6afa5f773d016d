"""simulate / cewrite simulate on shortened scenarios: outputs, metrics, divergence, bad input."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.kuka.diagram import build_kuka_writing_diagram, make_controller_plant
from cewrite_drake.kuka.scenario import KukaScenario, LetterSource, Perturbation
from cewrite_drake.kuka.simulate import CHECK_PERIOD, LIMIT_MARGIN, check_arm_state, simulate
from test_kuka_systems import make_cost, make_test_scenario

SHORT = """robot: kuka
letter:
  artifact: {artifact}
letter_height_m: {height}
writing_duration_s: 1.0
settle_s: 0.1
hold_s: 0.0
perturbations:
  - window: [0.5, 0.6]
    direction: normal
    magnitude_N: 2.0
"""


@pytest.fixture(scope="module")
def artifact(tmp_path_factory):
    path = tmp_path_factory.mktemp("cost") / "g.npz"
    make_cost().save(path)
    return path


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_cli_simulate_writes_every_output_with_relative_paths(artifact, tmp_path, monkeypatch):
    folder = tmp_path / "scenarios"
    folder.mkdir()
    (folder / "g.npz").write_bytes(Path(artifact).read_bytes())
    scenario = _write(folder / "short.yaml", SHORT.format(artifact="g.npz", height=0.03))
    monkeypatch.chdir(tmp_path)  # the artifact resolves next to the scenario, not here
    out = tmp_path / "runs" / "short"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 0
    for name in ("metrics.json", "trace.npz", "recording.html", "trace.png"):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    for key in ("tracking_rmse_mm", "perturbations", "contact_fraction", "realtime_factor", "sim_seconds", "wall_seconds"):
        assert key in m
    assert m["sim_seconds"] == pytest.approx(1.1)
    assert m["contact_fraction"] > 0.95
    (w,) = m["perturbations"]
    assert w["window"] == [0.5, 0.6] and w["max_deviation_mm"] > 0 and w["stiffness_normal"] > 0
    with np.load(out / "trace.npz", allow_pickle=False) as z:
        assert {"time", "pen_tip", "reference", "contact_force", "applied_force"} <= set(z.files)
        assert z["pen_tip"].shape == (len(z["time"]), 3)
    assert "meshcat" in (out / "recording.html").read_text()[:20000].lower()
    assert [p.name for p in (tmp_path / "runs").iterdir()] == ["short"]  # no temporary leftovers


def test_push_moves_the_pen_and_it_recovers(artifact):
    s = KukaScenario(
        letter=LetterSource(artifact=str(artifact)), settle_s=0.8, writing_duration_s=0.1, hold_s=0.0,
        perturbations=[Perturbation(window=[0.1, 0.3], direction="fixed", vector=[0, 1, 0], magnitude_N=3.0)],
    )
    r = simulate(scenario=s, end_time=0.7)  # the pen stands at the start point: no writing yet
    dy = r.p_WP[:, 1] - r.p_ref[:, 1]
    k = r.plan.gains.K[0, 1, 1]
    during = (r.t > 0.25) & (r.t < 0.3)
    assert dy[during].mean() > 0.5 * 3.0 / k  # moved along the push (friction holds back part of it)
    # Recovered: back to where static friction (0.3 x 2 N) can hold it against the stiffness.
    assert abs(dy[r.t > 0.55]).max() < 1.2 * 0.3 * 2.0 / k
    assert np.all(r.in_contact[r.t > 0.05] == 1)


def test_same_seed_same_trace(artifact):
    s = KukaScenario(
        letter=LetterSource(artifact=str(artifact)), settle_s=0.05, writing_duration_s=0.1, hold_s=0.0,
        perturbations=[Perturbation(window=[0.05, 0.15], direction="normal", magnitude_N=2.0, profile="gaussian")],
    )
    a, b = simulate(scenario=s), simulate(scenario=s)
    np.testing.assert_array_equal(a.p_WP, b.p_WP)
    np.testing.assert_array_equal(a.push, b.push)


def test_divergence_is_reported_with_the_time(artifact):
    s = KukaScenario(
        letter=LetterSource(artifact=str(artifact)), settle_s=0.05, writing_duration_s=1.0, hold_s=0.0,
        max_lift_s=0.05,
        perturbations=[Perturbation(window=[0.1, 1.0], direction="fixed", vector=[0, 0, 1], magnitude_N=30.0)],
    )
    with pytest.raises(UserError, match=r"diverged at t = 0\.\d+ s: the pen left the paper"):
        simulate(scenario=s)


@pytest.mark.parametrize("phase, window", [("settle", [0.1, 0.4]), ("hold", [1.6, 1.9])])
def test_pen_lift_is_caught_outside_the_writing_time(artifact, phase, window):
    # The pen is meant to be on the paper the whole run: a 30 N pull up while it waits at the
    # start (settle) or at the end (hold) lifts it off, and the run stops inside that window.
    s = KukaScenario(
        letter=LetterSource(artifact=str(artifact)), letter_height_m=0.03, settle_s=0.5, writing_duration_s=1.0,
        hold_s=0.5, max_lift_s=0.05,
        perturbations=[Perturbation(window=window, direction="fixed", vector=[0, 0, 1], magnitude_N=30.0)],
    )
    with pytest.raises(UserError, match=r"diverged at t = (\d\.\d+) s: the pen left the paper") as e:
        simulate(scenario=s)
    m = re.search(r"t = (\d\.\d+) s: .*tip (-?\d+\.\d) mm above it", str(e.value))
    t, height = float(m[1]), float(m[2])
    assert window[0] + s.max_lift_s < t <= window[1], str(e.value)
    assert not (0.5 <= t <= 1.5)  # not during the writing time
    assert height > 2.0, str(e.value)


PUSHED = """robot: kuka
letter:
  artifact: {artifact}
settle_s: 0.5
writing_duration_s: 0.1
hold_s: 0.0
max_lift_s: 5.0
perturbations:
  - window: [0.05, 0.5]
    direction: fixed
    vector: [0, 1, 0]
    magnitude_N: {magnitude}
"""


def _cli_fails(capsys, tmp_path, scenario):
    """Run ``cewrite simulate`` on ``scenario``: exit 2, one stderr line, no output folder; return the line."""
    out = tmp_path / "runs" / "out"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert not out.exists() and list((tmp_path / "runs").iterdir()) == []  # no partial or temporary folder
    return err


def test_joint_limit_blown_stops_with_the_time(artifact, tmp_path, capsys):
    # A 1 MN push on the pen tip throws the arm through its joint limits within the window.
    scenario = _write(tmp_path / "pushed.yaml", PUSHED.format(artifact=artifact, magnitude="1.0e6"))
    err = _cli_fails(capsys, tmp_path, scenario)
    m = re.search(r"diverged at t = (\d+\.\d{3}) s: joint (\d) at (-?\d+\.\d+) rad is past its limit", err)
    assert m, err
    t, j, q = float(m[1]), int(m[2]), float(m[3])
    assert 0.05 < t <= 0.5  # during the push, at a check time
    assert t == pytest.approx(round(t / CHECK_PERIOD) * CHECK_PERIOD)
    limit = make_controller_plant().GetPositionUpperLimits()[j - 1]
    assert abs(q) > limit + LIMIT_MARGIN


def test_nan_stops_with_the_time(artifact, tmp_path, capsys):
    # A 1e20 N push makes the controller's torque NaN on the first step of the window;
    # Drake's contact solver refuses it: one line with the time, Drake's first sentence.
    scenario = _write(tmp_path / "pushed.yaml", PUSHED.format(artifact=artifact, magnitude="1.0e20"))
    err = _cli_fails(capsys, tmp_path, scenario)
    m = re.search(r"diverged at t = (\d+\.\d{3}) s: Drake stopped: .*NaN", err)
    assert m, err
    assert 0.05 <= float(m[1]) < 0.1
    assert len(err) < 200  # not Drake's whole paragraph


def test_check_arm_state_on_a_simulated_state():
    scenario, plan = make_test_scenario(settle_s=1.0)
    built = build_kuka_writing_diagram(scenario=scenario, plan=plan)
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    built.plant.SetPositions(built.plant.GetMyMutableContextFromRoot(ctx), built.iiwa, built.q_start)
    sim.AdvanceTo(0.02)
    x = built.diagram.GetOutputPort("iiwa.state").Eval(ctx).copy()
    lo = built.plant.GetPositionLowerLimits() - LIMIT_MARGIN
    hi = built.plant.GetPositionUpperLimits() + LIMIT_MARGIN
    check_arm_state(0.02, x, lo, hi)  # the real state is fine
    for i in (3, 10):  # a position, a velocity
        bad = x.copy()
        bad[i] = np.nan
        with pytest.raises(UserError, match=r"^simulation diverged at t = 0\.020 s: the arm state is NaN"):
            check_arm_state(0.02, bad, lo, hi)
    bad = x.copy()
    bad[1] = hi[1] - 0.01  # inside the allowed overshoot
    check_arm_state(0.02, bad, lo, hi)
    bad[1] = hi[1] + 0.01
    with pytest.raises(UserError, match=rf"^simulation diverged at t = 0\.020 s: joint 2 at {bad[1]:.3f} rad is past"):
        check_arm_state(0.02, bad, lo, hi)
    bad = x.copy()
    bad[5] = lo[5] - 0.2
    with pytest.raises(UserError, match=r"joint 6 at .* past its limit"):
        check_arm_state(0.02, bad, lo, hi)


BAD = {
    "unknown key": ("robot: kuka\nletter: {{artifact: {a}}}\ncolour: red\n", "unknown"),
    "wrong type": ("robot: kuka\nletter: {{artifact: {a}}}\npen_force_N: strong\n", "float"),
    "missing artifact": ("robot: kuka\nletter: {{artifact: nowhere.npz}}\n", "artifact not found"),
    "negative duration": ("robot: kuka\nletter: {{artifact: {a}}}\nwriting_duration_s: -2\n", "writing_duration_s"),
    "window outside": ("robot: kuka\nletter: {{artifact: {a}}}\nperturbations: [{{window: [10.5, 12]}}]\n", "outside the horizon"),
    "letter too big": ("robot: kuka\nletter: {{artifact: {a}}}\nletter_height_m: 0.6\n", "does not fit the table"),
    "letter out of reach": (
        "robot: kuka\nletter: {{artifact: {a}}}\nletter_height_m: 0.05\ncenter_xy: [0.8, 0.28]\n", "out of the arm's reach"),
    "missing weights artifact": (
        "robot: kuka\nletter: {{artifact: {a}}}\nweights_from: {{artifact: gone.npz}}\n", "artifact not found"),
    "infinite push": (
        "robot: kuka\nletter: {{artifact: {a}}}\nperturbations: [{{window: [1, 2], magnitude_N: .inf}}]\n", "must be finite"),
    "nan height": ("robot: kuka\nletter: {{artifact: {a}}}\nletter_height_m: .nan\n", "letter_height_m must be finite"),
    "negative window": ("robot: kuka\nletter: {{artifact: {a}}}\nperturbations: [{{window: [-0.5, 1]}}]\n", "outside the horizon"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_give_one_line_errors(case, artifact, tmp_path, capsys):
    text, needle = BAD[case]
    scenario = _write(tmp_path / "bad.yaml", text.format(a=artifact))
    out = tmp_path / "out"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and needle in err, err
    assert not out.exists() and list(tmp_path.iterdir()) == [scenario]


def test_shipped_scenarios_load_and_have_their_pictures():
    from cewrite_drake.kuka.scenario import load_scenario
    from cewrite_drake.resources import DIAGRAMS_DIR

    names = sorted(p.name for p in DIAGRAMS_DIR.glob("kuka_*.yaml"))
    assert names == ["kuka_write_G.yaml", "kuka_write_G_constant_stiffness.yaml",
                     "kuka_write_N_with_G_cost.yaml", "kuka_write_W_with_G_cost.yaml"]
    for name in names:
        s = load_scenario(DIAGRAMS_DIR / name)
        assert s.robot == "kuka" and s.letter_height_m == pytest.approx(0.10)
        assert (DIAGRAMS_DIR / name).with_suffix(".svg").is_file()
    g = load_scenario(DIAGRAMS_DIR / "kuka_write_G.yaml")
    assert len(g.perturbations) == 2 and g.pen_force_N >= 1.0
    assert load_scenario(DIAGRAMS_DIR / "kuka_write_G_constant_stiffness.yaml").gains == "constant"
    assert load_scenario(DIAGRAMS_DIR / "kuka_write_N_with_G_cost.yaml").weights_from.shape == "GShape"


@pytest.mark.filterwarnings("ignore:Attempting to set identical")  # the test cost model's flat NLL curve
def test_cli_demo_writes_everything_and_prints_the_recording(artifact, tmp_path, capsys):
    # The whole demo on a given cost model (--cost skips the G encoding; the particle is still
    # encoded for Fig. 6): the full 11 s kuka_write_G run with its two pushes, recorded.
    from cewrite_drake.kuka.scenario import load_scenario

    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--cost", str(artifact)]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[-1] == str(out / "kuka_G" / "recording.html")
    html = Path(printed[-1])
    assert html.is_file() and "meshcat" in html.read_text()[:20000].lower()
    for name in ("fig6_particle.png", "fig8_G_ellipses.png", "nll_curve.png", "particle.npz"):
        assert (out / "encoding" / name).is_file(), name
    for name in ("metrics.json", "trace.npz", "trace.png"):
        assert (out / "kuka_G" / name).is_file(), name
    copy = load_scenario(out / "kuka_write_G.yaml")
    assert copy.letter.artifact == str(Path(artifact).resolve()) and not copy.letter.shape
    m = json.loads((out / "kuka_G" / "metrics.json").read_text())
    assert m["sim_seconds"] == pytest.approx(copy.end_time) and len(m["perturbations"]) == 2
    assert m["contact_fraction"] > 0.95
    assert abs(m["pen_force_mean_N"] - copy.pen_force_N) < 0.02 * copy.pen_force_N  # the force regulator
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]  # staged and renamed: no temporary folder left


def test_failed_demo_leaves_no_output_folder(artifact, tmp_path, capsys, monkeypatch):
    # The demo fails halfway: the encoding figures are written, then the KUKA run stops after
    # writing part of its folder. Nothing is left (no partial or temporary folder), and an
    # older demo folder stays as it was.
    import cewrite_drake.kuka.simulate as kuka_simulate
    import cewrite_drake.report as report

    def fake_encoding(*, out_dir, **kwargs):
        out_dir.mkdir(parents=True)
        (out_dir / "G.npz").write_bytes(Path(artifact).read_bytes())
        return [out_dir / "G.npz"]

    def failing_run(path, out_dir):
        out_dir.mkdir(parents=True)
        (out_dir / "metrics.json").write_text("{}")
        raise UserError("simulation diverged at t = 1.234 s: the pen left the paper")

    monkeypatch.setattr(report, "write_encoding_report", fake_encoding)
    monkeypatch.setattr(kuka_simulate, "run_scenario_file", failing_run)
    runs = tmp_path / "runs"
    out = runs / "demo"
    assert main(["demo", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == "error: simulation diverged at t = 1.234 s: the pen left the paper\n", err
    assert not out.exists() and list(runs.iterdir()) == []
    out.mkdir()
    (out / "old.txt").write_text("an earlier demo")
    assert main(["demo", "--out", str(out)]) == 2
    assert [p.name for p in runs.iterdir()] == ["demo"] and [p.name for p in out.iterdir()] == ["old.txt"]


@pytest.mark.parametrize("case", ["missing artifact", "nan"])
def test_cli_user_errors_are_the_only_stderr_line_in_a_real_process(case, artifact, tmp_path):
    # In a real process Drake's log lines (e.g. Meshcat's "listening at") reach stderr too;
    # pytest captures them in-process, so this runs the installed command.
    import subprocess
    import sys

    text = (BAD["missing artifact"][0].format(a=artifact) if case == "missing artifact"
            else PUSHED.format(artifact=artifact, magnitude="1.0e20"))
    scenario = _write(tmp_path / "s.yaml", text)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "cewrite_drake.cli", "simulate", str(scenario), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith("error: ") and p.stderr.count("\n") == 1, p.stderr
    assert ("artifact not found" if case == "missing artifact" else "diverged at t = 0.0") in p.stderr
    assert not out.exists() and sorted(x.name for x in tmp_path.iterdir()) == ["s.yaml"]
