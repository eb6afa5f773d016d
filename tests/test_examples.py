"""The examples/ scripts run on a short horizon and do what their docstrings say.

Each script is imported from its file (examples/ is not a package) and its ``main`` is called
with ``--short``; the properties are checked on the files it wrote, loaded back.
"""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cewrite_drake.artifacts import CostModel, JointTrajectory
from cewrite_drake.learning.data import load_demo_file

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

pytestmark = pytest.mark.slow


def load_example(name: str):
    """The module of ``examples/<name>.py``."""
    spec = importlib.util.spec_from_file_location(f"examples_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses and pickling look modules up by name
    spec.loader.exec_module(module)
    return module


def read_metrics(folder: Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())


def finite(*values) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def test_encode_and_write(tmp_path, capsys):
    out = tmp_path / "out"
    assert load_example("encode_and_write").main(["--short", "--out", str(out)]) == 0
    printed = capsys.readouterr().out

    demos = load_demo_file(out / "demos.csv")
    assert demos.positions.shape == (5, 200, 2)
    # Five different copies of one letter: they differ, by a few mm on a 100 mm letter.
    spread = np.max(np.std(demos.positions, axis=0))
    assert 0.5 < spread < 10.0
    cost = CostModel.load(out / "S.npz")
    assert cost.x_ref.shape == (200, 2)
    assert len(cost.nll_history) == 20  # --short's iterations
    assert cost.nll_history[-1] < cost.nll_history[0]

    m = read_metrics(out / "run")
    assert m["robot"] == "kuka" and str(out / "demos.csv") in m["source"]
    assert finite(m["tracking_rmse_mm"], m["contour_rmse_mm"])
    assert 0 < m["contour_ink_to_reference_rmse_mm"] <= m["tracking_rmse_mm"] < 10.0 and m["coverage"] > 0.8
    assert m["sim_seconds"] == pytest.approx(0.6)
    for name in ("trace.npz", "trace.png", "scenario.yaml", "diagram.dot"):
        assert (out / "run" / name).is_file(), name
    assert str((out / "S.npz").resolve()) in (out / "run" / "scenario.yaml").read_text()
    assert f"tracking_rmse_mm: {m['tracking_rmse_mm']:.3f}" in printed
    assert f"contour_rmse_mm: {m['contour_rmse_mm']:.3f}" in printed


def test_custom_disturbance_tremor_makes_the_tracking_worse(tmp_path, capsys):
    module = load_example("custom_disturbance")
    out = tmp_path / "out"
    assert module.main(["--short", "--out", str(out)]) == 0
    printed = capsys.readouterr().out

    calm, shaken = read_metrics(out / "undisturbed"), read_metrics(out / "tremor")
    assert finite(calm["tracking_rmse_mm"], shaken["tracking_rmse_mm"])
    assert shaken["tracking_rmse_mm"] > 1.05 * calm["tracking_rmse_mm"]
    assert calm["sim_seconds"] == shaken["sim_seconds"] == pytest.approx(0.6)  # neither diverged
    assert "tremor" in (out / "tremor" / "diagram.dot").read_text()
    assert "tremor" not in (out / "undisturbed" / "diagram.dot").read_text()
    for m in (calm, shaken):
        assert f"tracking_rmse_mm: {m['tracking_rmse_mm']:.3f}" in printed

    # The Tremor on its own: its output is a function of time alone, tau(t) = A sin(2 pi f t) [N m].
    tremor = module.Tremor(7, 1.0, 8.0)
    context = tremor.CreateDefaultContext()
    context.SetTime(1.0 / 32.0)  # a quarter period: the peak
    np.testing.assert_allclose(tremor.get_output_port().Eval(context), np.ones(7))


def test_custom_disturbance_refuses_a_bad_frequency(tmp_path, capsys):
    out = tmp_path / "out"
    assert load_example("custom_disturbance").main(["--short", "--out", str(out), "--frequency", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "frequency" in err[0]
    assert not out.exists()


def test_decode_and_replay(tmp_path, capsys):
    out = tmp_path / "out"
    assert load_example("decode_and_replay").main(["--short", "--out", str(out)]) == 0
    printed = capsys.readouterr().out

    CostModel.load(out / "e.npz")
    trajectory = JointTrajectory.load(out / "e_allegro.npz")
    assert trajectory.q.shape[1] == len(trajectory.joint_names) == 16
    assert trajectory.cost_history.shape[0] == 50  # --short's iterations
    assert np.ptp(trajectory.q, axis=0).max() > 1e-2  # the fingers move (the grasp alone writes nothing)

    m = read_metrics(out / "replay")
    decoded, executed = m["decoded_tracking_rmse_mm"], m["tracking_rmse_mm"]
    assert m["robot"] == "allegro" and finite(decoded, executed)
    assert 0.5 * decoded < executed < 2.0 * decoded
    # The writing lasted the trajectory's own duration (after the 0.1 s settle, no hold).
    assert m["sim_seconds"] == pytest.approx(0.1 + trajectory.duration)
    replayed = JointTrajectory.load(out / "replay" / "decoded.npz")
    np.testing.assert_array_equal(replayed.q, trajectory.q)
    assert m["decode_seconds"] is None  # the scenario loaded the file: it decoded nothing itself
    assert f"decoded tracking_rmse_mm: {decoded:.3f}" in printed
    assert f"executed tracking_rmse_mm: {executed:.3f}" in printed


def test_a_script_runs_from_the_command_line_and_a_user_error_is_one_line(tmp_path):
    missing = tmp_path / "missing.npz"
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "decode_and_replay.py"), "--short", "--cost", str(missing),
         "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"error: artifact not found: {missing}"]
    assert proc.stdout == "" and not (tmp_path / "out").exists()


def test_write_a_word(tmp_path, capsys):
    # Demonstrations (a two-stroke "T") -> a glyph library -> the text in one run: the library
    # loads back with the glyph's two strokes, the run wrote both strokes with one pen lift between.
    from cewrite_drake.artifacts import load_library

    out = tmp_path / "out"
    assert load_example("write_a_word").main(["--short", "--out", str(out)]) == 0
    assert "T: contour RMSE" in capsys.readouterr().out
    library = load_library(out / "glyphs")
    assert list(library) == ["T"] and library["T"].n_strokes == 2
    m = read_metrics(out / "run")
    assert m["text"] == "T" and len(m["text_strokes"]) == 2 and len(m["text_transits"]) == 1
    assert m["text_transit_ink_length_mm"] < 0.01 and m["text_glyph_coverage_min"] > 0.95
