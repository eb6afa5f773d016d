"""benchmarks/sweep_reports.py's scoring of the Allegro Monte Carlo against issue 20's targets,
on generated results rows whose answers are counted by hand."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import sweep_reports  # noqa: E402


def _row(seed, error="", contour=0.5, slip=0.5, d=(1.0, 3.0), f=(0.5, 0.25), k=(1000.0, 400.0)):
    row = {"random_seed": str(seed), "status": "error" if error else "ok", "error": error, "letter_height_m": "0.02",
           "contour_rmse_mm": "" if error else str(contour), "pen_slip_mm": "" if error else str(slip),
           "pen_estimate_error_max_mm": "" if error else "1.0"}
    for i in (0, 1):
        row[f"perturbations[{i}].magnitude_N"] = str(f[i])
        row[f"perturbations[{i}].paired_deviation_along_push_mm"] = "" if error else str(d[i])
        row[f"perturbations[{i}].deviation_along_push_mm"] = "" if error else str(-d[i])  # (not the paired one)
        row[f"perturbations[{i}].stiffness_along_push"] = "" if error else str(k[i])
    return row


def test_every_task_counts_and_a_lost_pen_is_not_held(tmp_path):
    rows = [_row(1, contour=0.4, slip=0.3),                               # ratio (3/0.25)/(1/0.5) = 6
            _row(2, contour=1.2, slip=1.5, d=(2.0, 2.0), f=(0.4, 0.4)),  # ratio 1
            _row(3, contour=0.9, slip=0.9, d=(1.0, 1.0), f=(0.2, 0.4)),  # ratio 0.5
            _row(4, "simulation diverged at t = 1.3 s: the pen dropped: its tip moved 21 mm (check 'pen_dropped')"),
            _row(5, "simulation diverged at t = 2.0 s: the index pad (link_3_tip) lost the pen for more than 0.1 s "
                    "(check 'fingertip_contact')"),
            _row(6, "simulation diverged at t = 5.5 s: the ink covers 41 % of the letter within 2 mm (check 'coverage')"),
            _row(7, "the task ran longer than timeout_s = 3600 s"),
            {**_row(8, "the worker process died (exit code -9)"), "status": "crashed"}]
    s = sweep_reports.allegro_real_monte_carlo(rows, {"n_tasks": 8}, tmp_path)
    # the coverage failure still holds the pen; a timeout or a crash proves nothing of it
    assert (s["tasks"], s["written"], s["held"]) == (8, 3, 4)
    assert s["slip_le_1mm_fraction"] == pytest.approx(2 / 8)
    assert s["contour_le_5pct_fraction"] == pytest.approx(2 / 8)  # 0.4 and 0.9 mm of a 20 mm letter
    assert s["contour_median_mm"] is None  # [0.4, 0.9, 1.2, inf, inf, inf]: the median is infinite
    assert s["push_ratio_median"] == pytest.approx(1.0)
    assert s["learned_stiffness_ratio_median"] == pytest.approx(2.5)
    assert not any(s["targets_met"].values())
    json.dumps(s, allow_nan=False)  # strict JSON: no Infinity
    text = (tmp_path / "sweep_allegro_real_monte_carlo.md").read_text()
    assert "| 4 | diverged at t = 1.3 s: the pen dropped" in text and "| 1 | written | 0.40 | 0.30 |" in text


def test_a_sweep_that_meets_the_targets_says_so(tmp_path):
    rows = [_row(i, contour=0.3 + 0.01 * i, slip=0.5, d=(1.0, 2.5 + 0.1 * i), f=(0.3, 0.3)) for i in range(20)]
    s = sweep_reports.allegro_real_monte_carlo(rows, {"n_tasks": 20}, tmp_path)
    assert s["held_fraction"] == 1.0 and s["contour_median_mm"] == pytest.approx(0.395)
    assert s["push_ratio_median"] == pytest.approx(2.5 + 0.1 * 9.5)
    assert all(s["targets_met"].values())


def test_without_a_paired_control_the_push_ratio_is_not_measured(tmp_path):
    rows = [_row(i) for i in range(3)]
    for r in rows:
        for i in (0, 1):
            r[f"perturbations[{i}].paired_deviation_along_push_mm"] = ""
    s = sweep_reports.allegro_real_monte_carlo(rows, {"n_tasks": 3}, tmp_path)
    assert s["push_ratio_median"] is None and s["push_ratio_tasks"] == 0 and not s["targets_met"]["push_ratio_median"]
    assert "not measured: no task paired with a control" in (tmp_path / "sweep_allegro_real_monte_carlo.md").read_text()
