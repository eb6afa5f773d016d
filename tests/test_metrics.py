"""The contour metrics (two-sided contour RMSE, coverage) against closed forms and properties,
and the runs they stop: a pen that stood still is no writing (issue 21, item 1)."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cewrite_drake.cli import main
from cewrite_drake.errors import DivergenceError
from cewrite_drake.simulation.metrics import (
    ARC_SAMPLES_MIN,
    SCHEMA,
    MetricError,
    contour_metrics,
    polyline_length,
    resample_by_arc_length,
)
from cewrite_drake.simulation.runner import run
from cewrite_drake.simulation.scenario import Checks

TOL = 0.002  # [m]


def _line(n, length=0.1, offset=0.0):
    s = np.linspace(0.0, length, n)
    return np.stack([s, np.full(n, offset)], axis=1)


def test_the_same_curve_has_no_contour_error_and_full_coverage():
    ref = _line(50)
    m = contour_metrics(ref, ref, TOL)
    assert m["contour_rmse_mm"] == pytest.approx(0.0, abs=1e-9) and m["coverage"] == 1.0


def test_a_parallel_offset_is_its_distance_both_ways():
    # Closed form: every point of either line is d from the other (the ink spans the reference).
    d = 0.0013
    m = contour_metrics(_line(40, offset=d), _line(7), TOL)
    for key in ("contour_rmse_mm", "contour_ink_to_reference_rmse_mm", "contour_reference_to_ink_rmse_mm"):
        assert m[key] == pytest.approx(1e3 * d, rel=1e-9), key
    assert m["coverage"] == 1.0
    assert contour_metrics(_line(40, offset=1.5 * TOL), _line(7), TOL)["coverage"] == 0.0


def test_a_pen_that_stands_at_the_start_covers_only_its_tolerance():
    # The probe in closed form: ink one point at the start of a straight reference of
    # length L. Ink to reference 0; reference to ink: the distance s along the line, RMS over
    # s uniform in [0, L] = L / sqrt(3); coverage = tol / L.
    L = 0.332
    m = contour_metrics(np.zeros((300, 2)), _line(100, L), TOL)
    assert m["contour_ink_to_reference_rmse_mm"] == pytest.approx(0.0, abs=1e-12)
    assert m["contour_reference_to_ink_rmse_mm"] == pytest.approx(1e3 * L / np.sqrt(3), rel=1e-4)
    assert m["contour_rmse_mm"] == pytest.approx(1e3 * L / np.sqrt(6), rel=1e-4)
    assert m["coverage"] == pytest.approx(TOL / L, abs=2.0 / ARC_SAMPLES_MIN)


def test_half_a_letter_written_exactly_covers_half():
    ref = _line(101, 0.2)
    m = contour_metrics(ref[:51], ref, TOL)
    assert m["contour_ink_to_reference_rmse_mm"] == pytest.approx(0.0, abs=1e-9)
    assert m["coverage"] == pytest.approx(0.5 + TOL / 0.2, abs=2.0 / ARC_SAMPLES_MIN)


def test_arc_length_resampling_is_uniform():
    curve = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]])  # length 4, a corner
    pts = resample_by_arc_length(curve, 8)
    assert polyline_length(curve) == 4.0
    np.testing.assert_allclose(pts[:2], [[0.25, 0.0], [0.75, 0.0]])
    np.testing.assert_allclose(pts[2:], np.stack([np.ones(6), np.arange(6) * 0.5 + 0.25], axis=1))


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 60), st.floats(0.0, 0.01), st.floats(0.0, 0.05), st.integers(0, 2**32 - 1))
def test_properties_over_generated_runs(n, noise, lag, seed):
    # A reference r(t) and a pen p(t) = r(t - lag) + noise at the same times: the ink-to-reference
    # RMS is never above the timed (tracking) RMS, coverage is a fraction, the two-sided value
    # lies between the directed ones.
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    def r(t):
        return 0.05 * np.stack([np.cos(4 * t) + t, np.sin(3 * t)], axis=1)

    ref = r(t)
    pen = r(np.clip(t - lag, 0, 1)) + noise * rng.standard_normal((n, 2))
    m = contour_metrics(pen, ref, TOL)
    tracking = 1e3 * np.sqrt(np.mean(np.sum((pen - ref) ** 2, axis=1)))
    assert m["contour_ink_to_reference_rmse_mm"] <= tracking + 1e-9
    assert 0.0 <= m["coverage"] <= 1.0
    lo, hi = sorted((m["contour_ink_to_reference_rmse_mm"], m["contour_reference_to_ink_rmse_mm"]))
    assert lo - 1e-12 <= m["contour_rmse_mm"] <= hi + 1e-12


def test_every_contour_key_is_in_the_schema():
    for key in contour_metrics(_line(3), _line(3), TOL):
        assert key in SCHEMA and SCHEMA[key].split(":")[0] in ("mm", "-"), key


# ----------------------------------------------------------------------------- runs


def test_a_pen_that_does_not_move_stops_with_the_coverage_check(kuka_scenario):
    # The probe, short: R = 1e6 leaves the arm with almost no stiffness: the pen stands
    # at the start, tracking is large, the old one-sided contour small. The run stops, named.
    scenario, plan = kuka_scenario(settle_s=0.2, writing_s=0.6, hold_s=0.0, control_cost_R=1e6)
    with pytest.raises(DivergenceError, match=r"the ink covers (\d+\.\d) % of the letter") as e:
        run(scenario, plan=plan)
    assert e.value.check == "coverage" and e.value.t == pytest.approx(0.8)
    # The same run with the check off: its metrics say why.
    loose, _ = kuka_scenario(settle_s=0.2, writing_s=0.6, hold_s=0.0, control_cost_R=1e6, checks=Checks(min_coverage=0))
    m = run(loose, plan=plan).metrics
    assert m["coverage"] < 0.5 and m["contour_reference_to_ink_rmse_mm"] > m["contour_ink_to_reference_rmse_mm"]


def test_a_written_letter_passes_with_a_high_coverage(kuka_scenario):
    scenario, plan = kuka_scenario(settle_s=0.2, writing_s=0.6, hold_s=0.0)
    m = run(scenario, plan=plan).metrics
    assert m["coverage"] > 0.9 and np.isfinite(m["contour_rmse_mm"])


def test_no_log_sample_in_the_writing_is_an_error_not_nulls(kuka_scenario):
    scenario, plan = kuka_scenario(settle_s=0.2, writing_s=0.6, hold_s=0.3)
    scenario.log_period_s = 0.85  # samples at 0 and 0.85 s, none in [0.2, 0.8] (past validate: the metrics' own guard)
    with pytest.raises(MetricError, match="no log sample lies in the writing time"):
        run(scenario, plan=plan)


def test_the_cli_refuses_the_probe_in_one_line(g_cost_file, tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["simulate", "kuka_write_G", "--out", str(out), "--quiet", "--set", f"letter={{artifact: {g_cost_file}}}",
                 "--set", "timing.settle_s=0.2", "--set", "timing.writing_s=0.6", "--set", "timing.hold_s=0",
                 "--set", "robot.control_cost_R=1e6", "--set", "perturbations=[]", "--set", "recording.enabled=false"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "check 'coverage'" in err, err
    assert not out.exists()
    code = main(["simulate", "kuka_write_G", "--out", str(out), "--quiet", "--set", f"letter={{artifact: {g_cost_file}}}",
                 "--set", "timing.settle_s=0.2", "--set", "timing.writing_s=0.6", "--set", "timing.hold_s=0",
                 "--set", "perturbations=[]", "--set", "recording.enabled=false"])
    assert code == 0, capsys.readouterr().err
    m = json.loads((out / "metrics.json").read_text())
    assert m["coverage"] > 0.9 and m["coverage_tolerance_mm"] == 2.0


def test_diagram_dot_is_the_same_bytes_for_the_same_run(kuka_scenario, tmp_path):
    # Drake's text names systems by a process-wide counter and lists edges by address: two
    # identical runs in one process gave different diagram.dot files (issue 21, item 7).
    from cewrite_drake.simulation.diagram import build_writing_diagram, graphviz

    scenario, plan = kuka_scenario(settle_s=0.2, writing_s=0.6, hold_s=0.0)
    a, b = (graphviz(build_writing_diagram(scenario, plan).diagram) for _ in range(2))
    raw = [build_writing_diagram(scenario, plan).diagram.GetGraphvizString(max_depth=1) for _ in range(2)]
    assert raw[0] != raw[1] and a == b
    assert a.count("->") == raw[0].count("->") and len(a.splitlines()) == len(raw[0].splitlines())
    assert a.startswith("digraph _0 {") and "s1 [shape=none" in a
