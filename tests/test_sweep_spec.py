"""Sweep specs, task expansion, the tasks themselves (run in process) and the results table."""

import csv
import dataclasses
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet
import pytest
from hypothesis import given, settings, strategies as st
from pydrake.common.yaml import yaml_load

from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.learning.data import lasa_shapes, load_lasa
from cewrite_drake.learning.heldout import leave_one_out, mean_covariance_model
from cewrite_drake.simulation.scenario import load_scenario
from cewrite_drake.sweeps import peers
from cewrite_drake.sweeps.results import flatten, read_records, rows, write_record, write_tables
from cewrite_drake.sweeps.spec import draw, grid_points, load_spec, shipped_sweeps
from cewrite_drake.robots.allegro.config import VIRTUAL_REPLAY
from cewrite_drake.simulation.metrics import RECOVERY_S, paired_push_deviations
from cewrite_drake.simulation.runner import run
from cewrite_drake.sweeps.tasks import _yaml_value, execute, expand, make_letter, paired_control

HELPERS = "sweep_helpers:burn"


def write_spec(tmp_path, text, name="spec.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_sweeps_expand_to_the_documented_task_counts():
    # (The 200 Monte Carlo tasks are counted, not built: building checks each task's scenario.)
    mc = load_spec("kuka_push_monte_carlo")
    assert len(grid_points(mc.grid)) * len(draw(mc)) == 200
    assert len(expand(load_spec("kuka_R_tool_grid"))) == 6
    loo = expand(load_spec("lasa_loo"))
    assert {t["params"]["shape"] for t in loo} == set(lasa_shapes())
    assert len({t["id"] for t in loo}) == len(loo)  # ids are unique, and stable:
    assert [t["id"] for t in expand(load_spec("lasa_loo"))] == [t["id"] for t in loo]


def test_random_draws_are_seeded_and_within_their_distributions(tmp_path):
    path = write_spec(tmp_path, f"""
job: python
function: {HELPERS}
grid: {{i: [0, 1]}}
random:
  n: 400
  seed: 3
  keys:
    w: {{uniform: [1.0, 9.0], offset: [0.0, 0.2]}}
    d: {{choice: [normal, tangent]}}
    m: {{normal: [4.0, 1.0]}}
    s: {{integers: [0, 5]}}
""")
    spec = load_spec(path)
    a, b = draw(spec), draw(load_spec(path))
    assert a == b and len(a) == 400
    w = np.array([d["w"] for d in a])
    assert np.all((w[:, 0] >= 1.0) & (w[:, 0] < 9.0)) and np.allclose(w[:, 1] - w[:, 0], 0.2)
    m = np.array([d["m"] for d in a])
    assert abs(m.mean() - 4.0) < 4 * 1.0 / math.sqrt(400) and abs(m.std() - 1.0) < 0.15
    assert {d["d"] for d in a} == {"normal", "tangent"} and {d["s"] for d in a} == set(range(5))
    tasks = expand(spec)
    assert len(tasks) == 2 * 400
    # Common random numbers: each grid point gets the same draws.
    assert [t["params"]["w"] for t in tasks[:400]] == [t["params"]["w"] for t in tasks[400:]]


@settings(max_examples=60, deadline=None)
@given(st.recursive(
    st.none() | st.booleans() | st.integers(-10**9, 10**9) | st.floats(allow_nan=False, width=64)
    | st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), max_size=8),
    lambda children: st.lists(children, max_size=3), max_leaves=6))
def test_yaml_values_read_back_as_the_same_value(value):
    """Drake's YAML reader is the oracle (YAML 1.1 reads '1e-05' as text; ours must not)."""
    back = yaml_load(data="v: " + _yaml_value(value))["v"]
    assert back == value and type(back) is type(value)


def test_indexed_scenario_keys_reach_the_scenario():
    """perturbations[0].window and robot.control_cost_R in the task's scenario, the rest as the base's."""
    spec = load_spec("kuka_push_monte_carlo")
    spec.random.n = 6
    task = expand(spec)[5]
    scenario = load_scenario_text(task["base"]["scenario_yaml"])
    base = load_scenario("kuka_write_G")
    assert scenario.perturbations[0].window == task["params"]["perturbations[0].window"]
    assert scenario.perturbations[0].direction == task["params"]["perturbations[0].direction"]
    assert scenario.perturbations[1].magnitude_N == 0.0 and scenario.perturbations[1].window == [10.9, 10.901]
    assert scenario.robot.control_cost_R == base.robot.control_cost_R
    grid = expand(load_spec("kuka_R_tool_grid"))
    values = {(t["params"]["robot.control_cost_R"], t["params"]["robot.tool_mass_kg"]) for t in grid}
    assert {(load_scenario_text(t["base"]["scenario_yaml"]).robot.control_cost_R,
             load_scenario_text(t["base"]["scenario_yaml"]).robot.tool_mass_kg) for t in grid} == values


def load_scenario_text(text):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "s.yaml"
        p.write_text(text)
        return load_scenario(p)


@pytest.mark.parametrize("text, message", [
    ("job: train\ngrid: {seed: [0]}", "job must be one of"),
    ("job: encode\ngrid: {shape: [GShape]}\ncolour: red", "colour"),
    ("job: encode\ngrid: {shape: [GShape], iterationz: [3]}", "unknown key 'iterationz'"),
    ("job: encode\ngrid: {shape: [GShape], seed: []}", "empty list"),
    ("job: encode", "no parameters"),
    ("job: encode\ngrid: {shape: [Gshape]}", "LASA shapes"),
    ("job: encode\ngrid: {shape: [GShape], iterations: [-1]}", "iterations must be a non-negative integer"),
    ("job: encode\ngrid: {shape: [GShape], heldout: [7]}", "heldout must be"),
    ("job: encode\ngrid: {shape: [GShape, GShape]}", "repeats a value"),
    ("job: python\nfunction: sweep_helpers:burn\nrandom: {n: 3, keys: {x: {uniform: [2, 1]}}}", "need low < high"),
    ("job: python\nfunction: sweep_helpers:burn\nrandom: {n: 3, keys: {x: {normal: [0, -1]}}}", "must be positive"),
    ("job: python\nfunction: sweep_helpers:burn\nrandom: {n: 3, keys: {x: {poisson: [1]}}}", "unknown field 'poisson'"),
    ("job: python\nfunction: sweep_helpers:burn\nrandom: {n: 0, keys: {x: {uniform: [0, 1]}}}", "random.n"),
    ("job: python\nfunction: nosuch.module:f\ngrid: {i: [0]}", "cannot import"),
    ("job: simulate\nbase: kuka_write_G\ngrid: {robot.control_cost_R: [-1.0]}", "control_cost_R"),
    ("job: simulate\nbase: kuka_write_G\ngrid: {'perturbations[5].window': [[1, 2]]}", "has no perturbations[5]"),
    ("job: simulate\nbase: kuka_write_G\ngrid: {robot.colour: [1]}", "colour"),
    ("job: simulate\nbase: kuka_write_G\ngrid: {'perturbations[0]]': [1]}", "is not a key"),
    ("job: python\nfunction: sweep_helpers:burn\ngrid: {i: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]}\n", "more than the limit 5"),
])
def test_bad_specs_give_one_line_and_write_nothing(tmp_path, capsys, text, message):
    path = write_spec(tmp_path, text)
    out = tmp_path / "out"
    extra = ["--max-tasks", "5"] if "limit 5" in message else []
    assert main(["sweep", str(path), "--out", str(out), "--quiet", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_more_tasks_than_the_default_limit_need_max_tasks(tmp_path, capsys):
    path = write_spec(tmp_path, f"job: python\nfunction: {HELPERS}\ngrid: {{i: {list(range(80))}, j: {list(range(80))}}}")
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "6400 tasks, more than the limit 5000 (pass --max-tasks" in capsys.readouterr().err
    assert len(expand(load_spec(path), max_tasks=6400)) == 6400


def test_an_unreachable_address_is_a_clean_error_within_seconds(tmp_path, capsys):
    path = write_spec(tmp_path, f"job: python\nfunction: {HELPERS}\ngrid: {{i: [0]}}")
    t0 = time.perf_counter()
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--address", "tcp://127.0.0.1:9", "--quiet"]) == 2
    # It returns (the 5 s bound is the message's); the wall bound only catches a hang, loose enough
    # for a loaded machine.
    assert time.perf_counter() - t0 < 60
    assert "no Dask scheduler reached (Connection refused)" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_encode_task_scores_ours_and_the_peers_on_the_held_out_demo():
    """One lasa_loo task, short: the metrics are the held-out module's numbers on the same fold."""
    path = shipped_sweeps()["lasa_loo"]
    spec = load_spec(path)
    spec.grid = {"shape": ["GShape"], "heldout": [6], "seed": [0], "iterations": [3]}
    (task,) = expand(spec)
    result = execute(task)
    assert result["status"] == "ok", result["error"]
    m = result["metrics"]
    train, held = leave_one_out(load_lasa("GShape"), 6)
    assert m["mean"]["loglik_per_step"] == pytest.approx(mean_covariance_model(train).loglik_per_step(held))
    assert m["rmse_ratio"] == pytest.approx(m["ours"]["rmse"] / m["mean"]["rmse"])
    assert m["heldout_nll_per_step"] == pytest.approx(-m["ours"]["loglik_per_step"])
    assert m["tangent_normal"]["rmse"] == pytest.approx(m["mean"]["rmse"])  # the same per-time mean
    for name in ("gmr", "promp"):
        assert math.isfinite(m[name]["loglik_per_step"]) and m[name]["rmse"] < 3 * m["mean"]["rmse"]


def test_a_failing_task_is_an_error_row_naming_the_exception(tmp_path):
    path = write_spec(tmp_path, f"job: python\nfunction: {HELPERS}\ngrid: {{i: [0], dir: ['{tmp_path}'], fail: [true]}}")
    (task,) = expand(load_spec(path))
    result = execute(task)
    assert result["status"] == "error"
    assert result["error"].startswith("ValueError: task 0 fails on purpose (at sweep_helpers.py:")


def test_gmr_conditioning_matches_the_gmr_package():
    rng = np.random.default_rng(1)
    X = np.column_stack([np.tile(np.linspace(0, 5, 60), 4), rng.normal(size=(240, 2)) + np.linspace(0, 3, 240)[:, None]])
    gmm = peers.peer_class("gmr")(n_components=3, random_state=0)
    gmm.from_samples(X)
    s = np.array([0.3, 2.0, 4.7])
    mean, cov = peers.gmr_condition(gmm.priors, gmm.means, gmm.covariances, s)
    for k, sk in enumerate(s):
        mvn = gmm.condition([0], [sk]).to_mvn()
        np.testing.assert_allclose(mean[k], mvn.mean, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cov[k], mvn.covariance, rtol=1e-9, atol=1e-9)


def test_promp_per_step_covariance_is_the_packages_trajectory_covariance():
    demos = load_lasa("GShape").positions[:6, ::20]
    model = peers.promp_model(demos, floor=1e-12)
    promp = peers.peer_class("promp")(n_dims=2, n_weights_per_dim=peers.PROMP_WEIGHTS)
    t = np.linspace(0, 1, demos.shape[1])
    promp.imitate(np.tile(t, (6, 1)), demos)
    np.testing.assert_allclose(model.mean, promp.mean_trajectory(t))
    # The diagonal of each step's block is the package's own per-coordinate variance (+ noise).
    np.testing.assert_allclose(np.diagonal(model.cov, axis1=1, axis2=2), promp.var_trajectory(t) + promp.variance,
                               rtol=1e-6)


def test_results_table_flattens_metrics_and_keeps_every_row(tmp_path):
    tasks = [{"id": f"t{i}", "params": {"shape": "G", "window": [1.0, 1.2 + i]}} for i in range(3)]
    metrics = {"ours": {"rmse": 1.5}, "perturbations": [{"deviation_mm": 2.0}], "shape": "x", "curve": [1, 2]}
    for i, task in enumerate(tasks[:2]):
        record = {"id": task["id"], "status": ["ok", "crashed"][i], "error": "", "attempts": 1, "wall_s": 0.5,
                  "cpu_s": 0.4, "worker": "w", "metrics": metrics if i == 0 else {}}
        write_record(tmp_path, task, record, {"cost.npz": b"abc"} if i == 0 else {})
    records = read_records(tmp_path)
    assert set(records) == {"t0", "t1"} and (tmp_path / "runs" / "t0" / "cost.npz").read_bytes() == b"abc"
    paths = write_tables(tmp_path, tasks, records)
    table = list(csv.DictReader(open(paths[0])))
    assert [r["id"] for r in table] == ["t0", "t1"] and [r["status"] for r in table] == ["ok", "crashed"]
    assert table[0]["ours.rmse"] == "1.5" and table[0]["perturbations[0].deviation_mm"] == "2.0"
    assert table[0]["metric.shape"] == "x" and table[0]["shape"] == "G"  # a metric named like a parameter
    assert json.loads(table[0]["window"]) == [1.0, 1.2] and json.loads(table[0]["curve"]) == [1, 2]
    assert flatten({"a": {"b": [{"c": 1}]}}) == {"a.b[0].c": 1}
    columns, _ = rows(tasks, records)
    assert columns[:7] == ["id", "status", "error", "attempts", "wall_s", "cpu_s", "worker"]
    if len(paths) == 2:  # pyarrow installed
        t = pyarrow.parquet.read_table(paths[1]).to_pylist()
        assert [r["id"] for r in t] == ["t0", "t1"] and t[0]["ours.rmse"] == 1.5


def test_a_missing_spec_and_a_bad_yaml_are_one_line(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert "no sweep spec file or shipped sweep named" in capsys.readouterr().err
    bad = write_spec(tmp_path, "job: [encode")
    with pytest.raises(UserError, match="not valid YAML"):
        load_spec(bad)


@pytest.mark.slow
def test_simulate_tasks_run_the_scenario_with_the_swept_push_and_report_divergence():
    """Short KUKA runs through the simulate job: the metrics report the push window that was
    swept; G written in 0.5 s lifts the pen, an error row naming the simulated time (in 1 s the
    default local-full cost of 3 CEM iterations keeps it on the paper; the paper's model did not).
    That cost is so compliant at R = 0.02 that the ink covers only 19 % of the letter within 2 mm:
    ``checks.min_coverage`` is lowered to 10 % for this test of the job's plumbing."""
    spec = load_spec("kuka_R_tool_grid")
    spec.grid = {"timing.writing_s": [4.0, 0.5], "letter.encode_iterations": [3], "robot.control_cost_R": [0.02],
                 "checks.min_coverage": [0.1], "perturbations[0].window": [[0.8, 1.0]], "perturbations[1].window": [[1.4, 1.5]]}
    ok, fast = expand(spec)
    result = execute(ok)
    assert result["status"] == "ok", result["error"]
    m = result["metrics"]
    assert [p["window"] for p in m["perturbations"]] == [[0.8, 1.0], [1.4, 1.5]]
    assert m["sim_seconds"] == pytest.approx(5.0)
    assert m["perturbations"][0]["push_deviation_mm"] > 0.1  # a 4 N push moves the pen
    result = execute(fast)
    assert result["status"] == "error" and result["error"].startswith("simulation diverged at t = ")


@pytest.mark.slow
def test_decode_task_decodes_a_shape_on_the_allegro(tmp_path):
    path = write_spec(tmp_path, "job: decode\nartifacts: true\ngrid: {robot: [allegro], shape: [heee], "
                                "encode_iterations: [3], iterations: [2], seed: [0]}")
    (task,) = expand(load_spec(path))
    result = execute(task)
    assert result["status"] == "ok", result["error"]
    assert result["metrics"]["final_cost"] <= result["metrics"]["initial_cost"] * 1.5
    assert math.isfinite(result["metrics"]["pen_rmse_mm"]) and "decoded.npz" in result["files"]


def test_the_output_folder_rules_hold_for_a_sweep(tmp_path, capsys, monkeypatch):
    """Not the working folder, nor the folder that holds the spec, nor someone's other files."""
    path = write_spec(tmp_path, f"job: python\nfunction: {HELPERS}\ngrid: {{i: [0]}}")
    monkeypatch.chdir(tmp_path)
    for out, message in ((".", "is the working folder"), (str(tmp_path.parent), "is the working folder or holds it")):
        assert main(["sweep", str(path), "--out", out, "--quiet"]) == 2
        assert message in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(["sweep", str(path), "--out", str(other), "--quiet"]) == 2
    assert "exists and is not a sweep folder" in capsys.readouterr().err
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    nested = tmp_path / "specs" / "s.yaml"
    nested.parent.mkdir()
    nested.write_text(path.read_text())
    assert main(["sweep", str(nested), "--out", str(nested.parent), "--quiet"]) == 2
    assert "holds the input" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["kuka", "allegro"])
def test_a_shared_letter_gives_the_metrics_of_encoding_and_decoding_in_each_task(tmp_path, robot):
    """Tasks that vary only simulation keys share one letter (make_letter once, its files sent to
    each task): the same metrics as a task that encodes (and decodes) the letter itself."""
    if robot == "kuka":
        base = "kuka_write_G"
        grid = {"timing.writing_s": [1.0], "perturbations": [[]], "letter.encode_iterations": [20],
                "seeds.simulation": [0, 1]}
    else:
        base = "allegro_write_e"
        grid = {"timing.writing_s": [0.3], "perturbations": [[]], "letter.encode_iterations": [20],
                "robot.iterations": [5], **{o.split("=")[0]: [yaml_load(data="v: " + o.split("=", 1)[1])["v"]]
                                             for o in VIRTUAL_REPLAY}, "seeds.simulation": [0, 1],
                "checks.min_coverage": [0]}  # (5 iterations decode no letter: only the sharing is tested)
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(f"job: simulate\nbase: {base}\ngrid: {json.dumps(grid)}\n")
    tasks = expand(load_spec(spec_path))
    assert len(tasks) == 2 and tasks[0]["base"]["letter_key"] == tasks[1]["base"]["letter_key"] is not None
    files = make_letter(tasks[0]["base"]["scenario_yaml"])
    assert set(files) == ({"letter.npz"} if robot == "kuka" else {"letter.npz", "trajectory.npz"})
    alone = execute(tasks[0])
    shared = execute({**tasks[0], "base": {**tasks[0]["base"], "letter_files": files}})
    assert alone["status"] == shared["status"] == "ok", (alone["error"], shared["error"])
    clocks = {"wall_seconds", "cpu_seconds", "realtime_factor", "realtime_factor_cpu", "decode_seconds"}
    a = {k: v for k, v in alone["metrics"].items() if k not in clocks}
    b = {k: v for k, v in shared["metrics"].items() if k not in clocks}
    assert a == b
    if robot == "allegro":  # decoded in the task, or loaded: the schema's null
        assert alone["metrics"]["decode_seconds"] > 0 and shared["metrics"]["decode_seconds"] is None


@pytest.mark.parametrize("text, words", [
    ("job: encode\npaired_control: true\ngrid: {shape: [heee]}", "paired_control"),
    ("job: simulate\nbase: kuka_write_G\nartifacts: true\npaired_control: true\ngrid: {random_seed: [0]}", "without artifacts"),
])
def test_paired_control_is_refused_where_it_cannot_run(tmp_path, text, words):
    with pytest.raises(UserError, match=words):
        load_spec(write_spec(tmp_path, text))


def test_the_paired_deviation_is_the_largest_displacement_from_the_control_along_the_push():
    """Generated traces: a control, and the pushed run the control plus a bump along the push's
    direction (and a larger one across it, which must not count) inside one window."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 2.0, 0.004)
    control = {"time": t, "pen_tip": rng.normal(size=(len(t), 3)) * 1e-3}
    u = np.array([0.6, 0.8, 0.0])
    across = np.array([-0.8, 0.6, 0.0])
    bump = np.where((t >= 1.0) & (t < 1.5), np.sin(np.pi * (t - 1.0) / 0.5), 0.0)
    push = np.outer((t >= 1.0) & (t < 1.1), 0.3 * u)
    pushed = {"time": t[:-10], "pen_tip": (control["pen_tip"] + np.outer(bump, 7e-4 * u + 2e-3 * across))[:-10],
              "push": push[:-10]}
    (d,) = paired_push_deviations(pushed, control, [[1.0, 1.1]])
    sel = (t[:-10] >= 1.0) & (t[:-10] <= 1.1 + RECOVERY_S)
    assert d["paired_deviation_along_push_mm"] == pytest.approx(0.7 * bump[:-10][sel].max(), rel=1e-12)
    (late,) = paired_push_deviations(pushed, control, [[5.0, 5.1]])  # a push not in the traces
    assert math.isnan(late["paired_deviation_along_push_mm"])


def test_the_control_of_a_pushed_run_is_the_same_run_until_the_push():
    """allegro_write_e (the ideal hand) with one 0.4 N push at 0.4 s, 0.9 s of it: the control
    (the same scenario without the push, on the same plan) is bit for bit the pushed run before
    the push, so its noise and hand are the same; the push then moves the pen along it by what
    a tip stiffness of 100-2000 N/m allows (the design's is ~900 N/m there, the pads in series)."""
    s = load_scenario("allegro_write_e", ["recording.enabled=false", "letter.encode_iterations=20", "robot.iterations=60",
                                          "perturbations=[{window: [0.4, 0.5], direction: normal, magnitude_N: 0.4}]",
                                          "checks.min_coverage=0"])
    result = run(s, end_time=0.9)
    before = result.trace["time"] < 0.4
    tip_before = result.trace["pen_tip"][before].copy()
    assert paired_control(result) == {"paired_control_error": ""}
    dev = result.metrics["perturbations"][0]["paired_deviation_along_push_mm"]
    assert 0.4 / 2000 * 1e3 < dev < 0.4 / 100 * 1e3, dev
    control = run(dataclasses.replace(s, perturbations=[]), plan=result.plan, end_time=0.9)
    assert np.array_equal(control.trace["pen_tip"][before], tip_before)
