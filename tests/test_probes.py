"""The hostile-user probes of issue 21, one parametrised test per class: each probe that once
lied, lost data, hung, blew up or printed a traceback, and what it must do now.

Classes (the ``class`` of each probe id, and of ``benchmarks/probe_report.py``'s table):
``metric`` (a metric that lies), ``data-loss``, ``sweep-silent`` (a sweep that is silently
wrong), ``hang``, ``bound`` (work no bound counted), ``traceback`` (one ``error:`` line due),
``silent`` (another silently wrong run). Oracles: the exit status, the one stderr line, a
snapshot of the file system before and after, the rows a sweep wrote. Processes only where a
signal or a cluster is the probe, each under a timeout that cannot hang the suite.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cewrite_drake import files
from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.sweeps.results import FIXED_COLUMNS, flatten, rows
from cewrite_drake.sweeps.spec import load_spec
from cewrite_drake.sweeps.tasks import expand, sweep_digest
from conftest import SHORT, one_error_line, snapshot

TESTS = Path(__file__).resolve().parent


def _sim(*sets, scenario="s.yaml", out="runs/o"):
    argv = ["simulate", scenario, "--out", out, "--quiet"]
    for s in sets:
        argv += ["--set", s]
    return argv


# ----------------------------------------------------------------------------- one line, nothing written

LINE_PROBES = {
    # class/probe: (argv maker, what the line must say)
    "traceback/unknown contact model": (lambda w: _sim("plant_config.contact_model=bogus"), "Unknown contact_model"),
    "traceback/unknown integration scheme": (lambda w: _sim("simulator_config.integration_scheme=bogus"),
                                             "integration_scheme must be one of"),
    "traceback/negative max step": (lambda w: _sim("simulator_config.max_step_size=-1"),
                                    "max_step_size must be a finite positive"),
    "traceback/robot null": (lambda w: _sim("robot=null"), "'robot' is null"),
    "traceback/writing 1e-300 s": (lambda w: _sim("timing.writing_s=1e-300"), "must hold at least two log samples"),
    "traceback/seed 2^64": (lambda w: _sim(f"random_seed={2**64}"), "random_seed must be an integer from 0 to 4294967295"),
    "silent/seed 2^32 + 1": (lambda w: _sim(f"random_seed={2**32 + 1}"), "random_seed must be an integer from 0 to"),
    "silent/checks every 100 s": (lambda w: _sim("checks.period_s=100"), "checks.period_s (100 s) must be at most"),
    "silent/log every 100 s": (lambda w: _sim("log_period_s=100"), "must hold at least two log samples"),
    "silent/duplicate key in --set": (lambda w: _sim("timing={settle_s: 0.05, settle_s: 1}"), "appears twice"),
    "silent/duplicate robot key": (lambda w: _sim(scenario=_write(w, "dup.yaml", SHORT.format(cost="cost.npz")
                                                                    + "robot: !AllegroRobot {}\n")),
                                   "the key 'robot' appears twice"),
    "bound/realtime rate 1e-6": (lambda w: _sim("simulator_config.target_realtime_rate=1e-6"),
                                 "target_realtime_rate must be 0"),
    "bound/gaussian push hold 1e-9 s": (lambda w: _sim("perturbations=[{window: [0.05, 0.25], profile: gaussian, "
                                                       "hold_s: 1e-9}]"), "push draws"),
    "bound/encode 1e9 iterations": (lambda w: _sim("letter={shape: GShape, encode_iterations: 1000000000}"),
                                    "encoding evaluations"),
    "bound/50 MB scenario": (lambda w: _sim(scenario=_big(w, "big.yaml")), "more than the 1000000 a YAML input"),
    "bound/cost model of 1e5 samples": (lambda w: _sim(f"letter={{artifact: {_long_cost(w)}}}"),
                                        "100000 samples, more than the 20000"),
    "silent/demos that do not move": (lambda w: ["encode", "--demo-file", _flat_demos(w), "--out", "f.npz", "--quiet"],
                                      "the demonstrations do not move"),
    "silent/letter 1e308 m tall": (lambda w: ["decode", "--cost", "cost.npz", "--letter-height", "1e308", "--out",
                                              "e.npz", "--quiet"], "letter_height"),
    "metric/an Allegro letter 10 m tall": (lambda w: ["simulate", "allegro_write_e", "--out", "runs/o", "--quiet",
                                                      "--set", "robot.letter_height_m=10"],
                                           "letter_height must be a finite number in (0, 1]"),
    "silent/an Allegro trajectory decoded for G run as heee": (
        lambda w: ["simulate", "allegro_write_e", "--out", "runs/o", "--quiet",
                   "--set", f"robot.trajectory={_decoded(w, 'GShape', source='lasa:GShape')}"],
        "was decoded for the letter lasa:GShape, the scenario's letter is lasa:heee"),
    "silent/an unnamed trajectory of heee under G's cost": (
        lambda w: ["simulate", "allegro_write_e", "--out", "runs/o", "--quiet", "--set", "letter.artifact=cost.npz",
                   "--set", 'letter.shape=""', "--set", f"robot.trajectory={_decoded(w, 'heee', source=None)}"],
        "(unnamed) it was decoded for is not the scenario's letter test:GShape"),
    "bound/10000 workers": (lambda w: ["sweep", _spec(w, "grid: {i: [0, 1]}"), "--out", "sw", "--workers", "10000"],
                            "--workers must be from 1 to"),
    "bound/grid of 1e9 tasks": (lambda w: ["sweep", _spec(w, "grid:\n" + "".join(f"  k{i}: {list(range(10))}\n"
                                                                              for i in range(9))), "--out", "sw"],
                                "the sweep has 1000000000 tasks"),
    "bound/random.n 1e9": (lambda w: ["sweep", _spec(w, "random: {n: 1000000000, seed: 0, keys: {x: {uniform: [0, 1]}}}"),
                                      "--out", "sw"], "random.n is 1000000000"),
    "bound/50 MB sweep spec": (lambda w: ["sweep", _big(w, "big_spec.yaml"), "--out", "sw"], "more than the 1000000"),
    "silent/duplicate key in a sweep spec": (lambda w: ["sweep", _spec(w, "grid: {i: [0]}\ngrid: {i: [1]}"), "--out", "sw"],
                                             "the key 'grid' appears twice"),
    "traceback/address notaurl": (lambda w: ["sweep", _spec(w, "grid: {i: [0]}"), "--out", "sw", "--address", "notaurl"],
                                  "is not a Dask scheduler's address"),
    "traceback/address inproc://": (lambda w: ["sweep", _spec(w, "grid: {i: [0]}"), "--out", "sw", "--address", "inproc://"],
                                    "is not a Dask scheduler's address"),
    "sweep-silent/module exits on import": (lambda w: ["sweep", _spec(w, "grid: {i: [0]}", function=_exiting_module(w)),
                                                       "--out", "sw"], "called sys.exit(0)"),
}


def _write(folder: Path, name: str, text: str) -> str:
    (folder / name).write_text(text)
    return name


def _big(folder: Path, name: str) -> str:
    with open(folder / name, "wb") as f:
        f.truncate(50_000_000)  # (sparse: no 50 MB written)
    return name


def _long_cost(folder: Path) -> str:
    from conftest import cost_model

    t = np.linspace(0, 1, 100_000)
    cost_model(np.stack([np.cos(3 * t), np.sin(3 * t)], axis=1) * 20, np.ones((len(t), 2))).save(folder / "long.npz")
    return str(folder / "long.npz")


def _decoded(folder: Path, shape: str, *, source) -> str:
    """A trajectory decoded (one CEM iteration: a real decoded motion, in 0.1 s) for the mean of
    ``shape``'s demos, its meta naming the letter ``source`` (None: a file that names none)."""
    from conftest import _lasa_mean_cost

    from cewrite_drake.learning.decode import DecodeSettings
    from cewrite_drake.robots.allegro.decoding import decode_allegro

    cost = _lasa_mean_cost(shape)
    cost.meta["source"] = source
    path = folder / f"{shape}_decoded.npz"
    decode_allegro(cost, DecodeSettings(iterations=1, samples=2, letter_height=0.02)).save(path)
    return str(path)


def _flat_demos(folder: Path) -> str:
    rows_ = ["demo,x,y"] + [f"{d},1.0,2.0" for d in range(3) for _ in range(50)]
    return _write(folder, "flat.csv", "\n".join(rows_) + "\n")


def _spec(folder: Path, body: str, function: str = "sweep_helpers:burn") -> str:
    return _write(folder, "spec.yaml", f"job: python\nfunction: {function}\n{body}\n")


def _exiting_module(folder: Path) -> str:
    (folder / "exits_on_import.py").write_text("import sys\nsys.exit(0)\n")
    sys.path.insert(0, str(folder))
    return "exits_on_import:f"


@pytest.mark.parametrize("probe", sorted(LINE_PROBES))
def test_a_bad_value_is_one_error_line_before_any_work(workdir, capsys, probe):
    make, message = LINE_PROBES[probe]
    argv = make(workdir)
    before = {k: v for k, v in snapshot(workdir).items() if not k.endswith(".pyc") and "__pycache__" not in k}
    t0 = time.perf_counter()
    try:
        code = main(argv)
    finally:
        sys.path[:] = [p for p in sys.path if p != str(workdir)]
    assert code == 2, capsys.readouterr()
    assert message in one_error_line(capsys)
    assert time.perf_counter() - t0 < 30  # refused up front, not after the work (generous: a loaded machine)
    after = {k: v for k, v in snapshot(workdir).items() if not k.endswith(".pyc") and "__pycache__" not in k}
    assert after == before  # nothing written


# ----------------------------------------------------------------------------- --address: a peer that is no scheduler


def _listener(kind: str):
    """A TCP listener on 127.0.0.1 that is not Dask: ``silent`` (accepts, says nothing),
    ``garbage`` (random bytes), ``huge`` (a frame header claiming 2^62 bytes). Returns (port, stop)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.2)
    stop = threading.Event()
    conns = []

    def serve():
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            conns.append(conn)
            try:
                if kind == "garbage":
                    conn.sendall(np.random.default_rng(0).bytes(4096))
                elif kind == "huge":
                    conn.sendall((2**62).to_bytes(8, "little") * 4)
            except OSError:
                pass
        for c in conns:
            c.close()
        server.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return server.getsockname()[1], lambda: (stop.set(), thread.join(5))


@pytest.mark.parametrize("kind, message", [("silent", "no Dask scheduler answered within 5 s"),
                                           ("garbage", "it is no Dask scheduler"), ("huge", "claims 4611686018427387904 bytes")])
def test_hang_an_address_that_is_no_dask_scheduler_is_one_line_in_seconds(workdir, capsys, kind, message):
    port, stop = _listener(kind)
    try:
        t0 = time.perf_counter()
        code = main(["sweep", _spec(workdir, "grid: {i: [0]}"), "--out", "sw", "--address", f"tcp://127.0.0.1:{port}",
                     "--quiet"])
        wall = time.perf_counter() - t0
    finally:
        stop()
    assert code == 2 and message in one_error_line(capsys)
    assert wall < 30 and not (workdir / "sw").exists()


# ----------------------------------------------------------------------------- data loss


def test_data_loss_a_sweep_folder_is_never_replaced_by_another_command(workdir, capsys):
    sweep = workdir / "sk"
    sweep.mkdir()
    (sweep / files.MARKER).write_text(files.marker_text("sweep"))
    (sweep / "sweep.json").write_text("{}")
    (sweep / "results.csv").write_text("id,status\n")
    before = snapshot(sweep)
    for extra in ([], ["--force"]):
        assert main(_sim(out="sk") + extra) == 2
        assert "is a sweep's folder" in one_error_line(capsys)
    assert snapshot(sweep) == before


def test_data_loss_files_a_user_added_to_a_run_folder_stay(workdir, capsys):
    assert main(_sim(out="runs/o")) == 0
    capsys.readouterr()
    (workdir / "runs" / "o" / "notes.txt").write_text("mine")
    (workdir / "runs" / "o" / "mydata").mkdir()
    assert main(_sim(out="runs/o")) == 2
    line = one_error_line(capsys)
    assert "mydata/" in line and "notes.txt" in line
    assert (workdir / "runs" / "o" / "notes.txt").read_text() == "mine"
    # An output file changed in place is no longer the program's either.
    (workdir / "runs" / "o" / "notes.txt").unlink()
    (workdir / "runs" / "o" / "mydata").rmdir()
    metrics = workdir / "runs" / "o" / "metrics.json"
    metrics.write_text(metrics.read_text().replace("{", "{ ", 1))
    assert main(_sim(out="runs/o")) == 2 and "metrics.json" in one_error_line(capsys)


def test_data_loss_a_second_writer_is_refused_while_the_first_holds_the_lock(workdir, capsys):
    target = workdir / "runs" / "o"
    with files.output_lock(target):
        assert main(_sim(out="runs/o")) == 2
        assert "is being written by another cewrite (process " in one_error_line(capsys)
        spec = _spec(workdir, "grid: {i: [0]}")
        with files.output_lock(workdir / "sw"):
            assert main(["sweep", spec, "--out", "sw", "--quiet"]) == 2
            assert "is being written by another cewrite" in one_error_line(capsys)
    assert not (workdir / "runs").exists()  # the folder made for the lock goes with it, left empty
    assert main(_sim(out="runs/o")) == 0  # released: the next writer runs
    assert sorted(os.listdir(workdir / "runs")) == ["o"]


def test_data_loss_a_stale_lock_and_a_killed_writers_staging_are_cleaned_up(workdir, capsys):
    runs = workdir / "runs"
    runs.mkdir()
    (runs / ".o.cewrite-lock").write_text('{"pid": 999999, "host": "gone", "started": 0}')  # no process holds it
    (runs / ".o.cewrite-stage.abc123").mkdir()
    (runs / ".o.cewrite-stage.abc123" / "trace.npz").write_bytes(b"half")
    (runs / ".o.cewrite-old.def456").mkdir()
    (runs / ".other.cewrite-stage.x").mkdir()  # another target's: not ours to touch
    assert main(_sim(out="runs/o")) == 0
    assert sorted(os.listdir(runs)) == [".other.cewrite-stage.x", "o"]


def test_data_loss_sigkill_leaves_nothing_the_next_run_does_not_clean_up(workdir):
    long = _write(workdir, "long.yaml", SHORT.format(cost="cost.npz").replace("writing_s: 0.2", "writing_s: 30.0"))
    p = subprocess.Popen([sys.executable, "-m", "cewrite_drake.cli", "simulate", long, "--out", "runs/o", "--quiet"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=workdir)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not any(".cewrite-stage." in n for n in
                                                  (os.listdir(workdir / "runs") if (workdir / "runs").exists() else [])):
            time.sleep(0.05)
        time.sleep(0.3)
        p.kill()
        p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    left = sorted(os.listdir(workdir / "runs"))
    assert any(".cewrite-stage." in n for n in left) and ".o.cewrite-lock" in left  # what the kill left
    assert main(_sim(out="runs/o")) == 0
    assert sorted(os.listdir(workdir / "runs")) == ["o"]


# ----------------------------------------------------------------------------- sweeps, silently wrong


def test_sweep_silent_a_simulate_base_resolves_from_the_specs_folder(workdir, tmp_path_factory, monkeypatch):
    specs = tmp_path_factory.mktemp("specs")
    (specs / "cost.npz").write_bytes((workdir / "cost.npz").read_bytes())
    (specs / "base.yaml").write_text(SHORT.format(cost="cost.npz"))
    (specs / "spec.yaml").write_text("job: simulate\nbase: base.yaml\ngrid: {random_seed: [0, 1]}\n")
    # The working folder holds another base.yaml (2 s of writing): the spec's must win.
    (workdir / "base.yaml").write_text(SHORT.format(cost="cost.npz").replace("writing_s: 0.2", "writing_s: 2.0"))
    tasks = expand(load_spec(specs / "spec.yaml"))
    assert all("writing_s: 0.2" in t["base"]["scenario_yaml"] for t in tasks)
    assert str(specs / "base.yaml") in tasks[0]["inputs"]


def test_sweep_silent_the_resume_key_holds_every_file_the_spec_names(workdir, capsys):
    (workdir / "spec.yaml").write_text("job: simulate\nbase: s.yaml\ngrid: {random_seed: [0, 1]}\n")
    spec = load_spec(workdir / "spec.yaml")
    first = sweep_digest(spec, expand(spec))
    (workdir / "s.yaml").write_text(SHORT.format(cost="cost.npz").replace("writing_s: 0.2", "writing_s: 0.4"))
    assert sweep_digest(spec, expand(spec)) != first  # the same spec text, another scenario
    cost = workdir / "cost.npz"
    (workdir / "s.yaml").write_text(SHORT.format(cost="cost.npz"))
    assert sweep_digest(spec, expand(spec)) == first
    data = bytearray(cost.read_bytes())
    from conftest import _arc_cost

    _arc_cost().save(cost)  # another cost model under the same name
    assert sweep_digest(spec, expand(spec)) != first
    cost.write_bytes(bytes(data))
    # A folder of that sweep, resumed with a changed base, is refused (no cluster is started).
    from cewrite_drake.sweeps.engine import check_out_dir

    out = workdir / "sw"
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps({"sweep_digest": first}))
    check_out_dir(out, spec, True, first)
    with pytest.raises(UserError, match="holds a sweep of another spec, or of other files it names"):
        check_out_dir(out, spec, True, sweep_digest(spec, expand(spec)) + "x")


def test_sweep_silent_reserved_columns_lossless_flattening_and_distinct_ids():
    tasks = [{"id": "t0", "params": {"status": "mine", "id": 7}}]
    records = {"t0": {"id": "t0", "status": "ok", "error": "", "attempts": 1,
                      "metrics": {"a.b": 1, "a": {"b": 2}, "status": 3}}}
    columns, table = rows(tasks, records)
    assert table[0]["status"] == "ok" and table[0]["id"] == "t0"  # the fixed columns stay the sweep's
    assert table[0]["param.status"] == "mine" and table[0]["param.id"] == 7 and table[0]["metric.status"] == 3
    assert table[0]['["a.b"]'] == 1 and table[0]["a.b"] == 2  # no value lost
    assert flatten({"a.b": 1, "a": {"b": 2}}) == {'["a.b"]': 1, "a.b": 2}


def test_sweep_silent_distinct_floats_are_distinct_tasks(tmp_path):
    path = tmp_path / "spec.yaml"
    path.write_text("job: python\nfunction: sweep_helpers:burn\ngrid:\n  x: [0.1000029271, 0.1000099102]\n")
    ids = [t["id"] for t in expand(load_spec(path))]
    assert len(set(ids)) == 2
    path.write_text("job: python\nfunction: sweep_helpers:burn\ngrid:\n  x: [0.1, 0.1]\n")
    with pytest.raises(UserError, match="a grid list repeats a value"):
        expand(load_spec(path))


_KEYS = st.sampled_from(["a", "b", "status", "id", "x.y", "seed"])
_VALUES = st.one_of(st.integers(-3, 3), st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False),
                    st.sampled_from(["p", "q", "all"]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(grid=st.dictionaries(_KEYS, st.lists(_VALUES, min_size=1, max_size=4), min_size=1, max_size=3),
       n=st.integers(0, 3))
def test_sweep_specs_expand_to_distinct_tasks_whose_rows_keep_every_value(tmp_path, grid, n):
    lines = ["job: python", "function: sweep_helpers:burn", "grid:"]
    lines += [f"  {k}: {json.dumps(v)}" for k, v in grid.items()]
    if n:
        lines.append(f"random: {{n: {n}, seed: 0, keys: {{r: {{uniform: [0, 1]}}}}}}")
    path = tmp_path / "spec.yaml"
    path.write_text("\n".join(lines) + "\n")
    try:
        spec = load_spec(path)
    except UserError as e:
        assert "not a key" in str(e) and "x.y" in grid  # 'x.y' is a key path whose part is no field here: valid
        return
    distinct = {k: {json.dumps(v) for v in vs} for k, vs in grid.items()}
    repeated = any(len(distinct[k]) < len(vs) for k, vs in grid.items())
    try:
        tasks = expand(spec)
    except UserError as e:
        assert repeated and "repeats a value" in str(e)
        return
    assert not repeated
    expected = int(np.prod([len(v) for v in grid.values()])) * max(n, 1)
    assert len(tasks) == expected
    assert len({t["id"] for t in tasks}) == expected  # distinct values, distinct ids
    assert [t["id"] for t in expand(load_spec(path))] == [t["id"] for t in tasks]  # stable
    records = {t["id"]: {"id": t["id"], "status": "ok", "error": "", "attempts": 1, "metrics": {"m": i}}
               for i, t in enumerate(tasks)}
    columns, table = rows(tasks, records)
    assert len(set(columns)) == len(columns)
    for t, row in zip(tasks, table):
        assert row["id"] == t["id"] and row["status"] == "ok"  # never overwritten by a parameter
        for k, v in t["params"].items():
            assert row[f"param.{k}" if k in FIXED_COLUMNS else k] == v


# ----------------------------------------------------------------------------- silent: gains


def test_silent_a_negative_stiffness_is_raised_to_zero_and_recorded():
    """The probe's "[-218, 5000] N/m": Zshape on the KUKA (its last, one-step Riccati gains of the
    anisotropic apparent mass). The applied K_t pass a closed-form PSD test at every sample; the
    plan records the samples the clip raised (what ``metrics.json``'s ``stiffness_clip`` shows)."""
    from cewrite_drake.simulation.runner import plan_scenario
    from cewrite_drake.simulation.scenario import load_scenario

    plan = plan_scenario(load_scenario("kuka_write_G", ["letter.shape=Zshape", "perturbations=[]"]))
    clip = plan.stiffness_clip
    assert clip["negative"] >= 1 and clip["range_N_per_m"][0] < -100  # the input still has the bad sample
    K = plan.gains.K
    a, b, c = K[:, 0, 0], 0.5 * (K[:, 0, 1] + K[:, 1, 0]), K[:, 1, 1]
    tol = 1e-9 * plan.gains.K.max()
    assert np.all(a >= -tol) and np.all(c >= -tol) and np.all(a * c - b * b >= -tol * (a + c + tol))


# ----------------------------------------------------------------------------- hangs (processes, under timeouts)


@pytest.mark.slow
def test_hang_hostile_tasks_on_a_recycled_worker_end_as_rows(tmp_path):
    """One embedded worker recycled after every task (this hung after 4-6 tasks), tasks that
    exit, sleep past the time limit, return a set or a 5000-deep dict, or collide in their keys."""
    kinds = ["ok", "exits", "sleeps", "returns_set", "deep", "collide", "ok", "ok"]
    path = tmp_path / "spec.yaml"
    path.write_text("job: python\nfunction: sweep_helpers:misbehave\nworker_tasks: 1\ntimeout_s: 15\n"
                    f"grid:\n  kind: {json.dumps(sorted(set(kinds)))}\n  n: [0, 1]\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(TESTS), os.environ.get("PYTHONPATH")]))}
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "cewrite_drake.cli", "sweep", str(path), "--out", str(tmp_path / "o"),
                        "--workers", "1", "--quiet"], capture_output=True, text=True, timeout=400, env=env)
    wall = time.perf_counter() - t0
    assert r.returncode == 1, r.stderr  # some tasks are errors: exit 1, not a hang, not a traceback
    import csv

    table = {(row["kind"], row["n"]): row for row in csv.DictReader(open(tmp_path / "o" / "results.csv"))}
    assert len(table) == 12
    for n in ("0", "1"):
        assert table[("ok", n)]["status"] == "ok" and table[("collide", n)]["status"] == "ok"
        assert table[("collide", n)]['["a.b"]'] == "1" and table[("collide", n)]["a.b"] == "2"
        assert table[("exits", n)]["error"] == "the task called sys.exit(0)"
        assert table[("sleeps", n)]["error"].startswith("the task ran longer than timeout_s (15 s)")
        assert "not JSON" in table[("returns_set", n)]["error"]
        assert "nest deeper than 32 levels" in table[("deep", n)]["error"]
    assert len({table[("ok", n)]["worker"] for n in ("0", "1")}) == 2  # recycled: another process
    assert wall < 360  # (the limit is 15 s: a fresh worker importing its task on a machine at load 10 took > 4 s)


@pytest.mark.slow
def test_hang_a_paced_run_answers_sigterm_at_once_and_leaves_nothing(workdir):
    slow = _write(workdir, "slow.yaml", SHORT.format(cost="cost.npz")
                  + "simulator_config: {target_realtime_rate: 0.02}\n")  # 0.25 s simulated in 12.5 s
    p = subprocess.Popen([sys.executable, "-m", "cewrite_drake.cli", "simulate", slow, "--out", "runs/o", "--quiet"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=workdir)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not any(".cewrite-stage." in n for n in
                                                  (os.listdir(workdir / "runs") if (workdir / "runs").exists() else [])):
            time.sleep(0.05)
        time.sleep(1.5)  # into the paced run (its plan takes about a second)
        t0 = time.perf_counter()
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
        answered = time.perf_counter() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 143 and err == "error: terminated\n", err
    assert answered < 5  # Drake's own pacing held SIGTERM for > 30 s
    assert not (workdir / "runs").exists()  # no staged folder, and the folder made for the lock gone
