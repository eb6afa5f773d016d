"""simulate / cewrite simulate on shortened scenarios: outputs, metrics, divergence, bad input."""

import json
from pathlib import Path

import numpy as np
import pytest

from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.kuka.scenario import KukaScenario, LetterSource, Perturbation
from cewrite_drake.kuka.simulate import simulate
from test_kuka_systems import make_cost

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


BAD = {
    "unknown key": ("robot: kuka\nletter: {{artifact: {a}}}\ncolour: red\n", "unknown"),
    "wrong type": ("robot: kuka\nletter: {{artifact: {a}}}\npen_force_N: strong\n", "float"),
    "missing artifact": ("robot: kuka\nletter: {{artifact: nowhere.npz}}\n", "artifact not found"),
    "negative duration": ("robot: kuka\nletter: {{artifact: {a}}}\nwriting_duration_s: -2\n", "writing_duration_s"),
    "window outside": ("robot: kuka\nletter: {{artifact: {a}}}\nperturbations: [{{window: [10.5, 12]}}]\n", "outside the horizon"),
    "letter too big": ("robot: kuka\nletter: {{artifact: {a}}}\nletter_height_m: 0.6\n", "does not fit the table"),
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
