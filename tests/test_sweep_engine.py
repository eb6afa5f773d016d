"""The sweep engine on real Dask clusters: parallelism, an external scheduler, crashes, resume.

Tasks are tiny CPU-bound functions (``sweep_helpers.burn``) that leave a marker file per run, so
each test counts runs and processes independently of the sweep's own records.
"""

import json
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from cewrite_drake.errors import UserError
from cewrite_drake.sweeps.engine import run_sweep
from cewrite_drake.sweeps.spec import load_spec

import sweep_helpers
from sweep_helpers import runs

TESTS = Path(__file__).resolve().parent
# Each test starts a cluster whose workers import pydrake: several seconds each.
pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def workers_import_the_helpers(monkeypatch):
    """Worker processes (spawned) find ``sweep_helpers`` like this test does."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(TESTS), os.environ.get("PYTHONPATH")])))


def spec_file(tmp_path, grid: dict, name="spec.yaml", **fields):
    marks = tmp_path / "marks"
    marks.mkdir(exist_ok=True)
    lines = ["job: python", "function: sweep_helpers:burn"] + [f"{k}: {json.dumps(v)}" for k, v in fields.items()]
    lines += ["grid:", f"  dir: [{json.dumps(str(marks))}]"] + [f"  {k}: {json.dumps(v)}" for k, v in grid.items()]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path, marks


def records(out):
    return {json.loads(p.read_text())["id"]: json.loads(p.read_text()) for p in Path(out).glob("runs/*/metrics.json")}


def by_i(out):
    return {json.loads((p.parent / "params.json").read_text())["i"]: json.loads(p.read_text())
            for p in Path(out).glob("runs/*/metrics.json")}


def busy_span(out):
    """Seconds from the first task's start to the last one's end, the most tasks running at once,
    and the fraction of that span during which that many were running."""
    rs = [r for r in records(out).values() if r["status"] == "ok"]
    intervals = [(r["started"], r["started"] + r["wall_s"]) for r in rs]
    events = sorted([(a, 1) for a, _ in intervals] + [(b, -1) for _, b in intervals])
    running = peak = 0
    at_level = {}  # tasks running -> seconds spent at that level
    for (t, step), (t_next, _) in zip(events, events[1:] + [events[-1]]):
        running += step
        peak = max(peak, running)
        at_level[running] = at_level.get(running, 0.0) + (t_next - t)
    span = max(b for _, b in intervals) - min(a for a, _ in intervals)
    return span, peak, at_level.get(peak, 0.0) / span


def pool_span(tasks: list, workers: int) -> float:
    """Wall seconds a plain process pool of ``workers`` takes for the ``burn`` tasks (started first)."""
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(sweep_helpers.burn, [{**tasks[0], "cpu_s": 0.0}] * workers))  # workers up
        t0 = time.perf_counter()
        list(pool.map(sweep_helpers.burn, tasks))
        return time.perf_counter() - t0


def test_two_workers_run_a_cpu_bound_sweep_in_parallel(tmp_path):
    # What Dask owes us is concurrency: with two workers, two tasks run at once for nearly the whole
    # sweep. That holds whatever else the machine runs (tasks get slower, they still overlap), so it
    # is asserted; the speed-up itself depends on the load and is measured where speed belongs, in
    # benchmarks/bench_sweep.py (reports/sweep_bench.json). The plain process pool beside it is the
    # same moment's peer: the baseline of the overlap below.
    load = os.getloadavg()[0]
    path, marks = spec_file(tmp_path, {"i": list(range(8)), "cpu_s": [0.4]})
    tasks = [{"dir": str(marks), "i": 100 + i, "cpu_s": 0.4} for i in range(8)]
    spans, pool = {}, {}
    for n in (1, 2):
        s = run_sweep(load_spec(path), tmp_path / f"out{n}", workers=n, progress=False)
        assert (s.ok, s.workers) == (8, n)
        spans[n] = busy_span(tmp_path / f"out{n}")
        pool[n] = pool_span(tasks, n)
    assert spans[1][1] == 1 and spans[2][1] == 2  # one at a time, then two at once
    # 8 equal tasks on 2 workers: two run at once except in the scheduling gaps between tasks and
    # at the end if the last pair finishes unevenly (one worker idle while the other runs would give
    # 0 %). The baseline is the plain pool at the same moment: its speed-up s means two at once for
    # about s - 1 of its span; Dask must reach half of that, whatever the machine's load.
    pool_overlap = min(1.0, pool[1] / pool[2] - 1.0)
    assert spans[2][2] >= 0.5 * pool_overlap, f"two tasks ran at once for {spans[2][2]:.0%} of the sweep, a pool {pool_overlap:.0%}"
    assert len({r["metrics"]["pid"] for r in records(tmp_path / "out2").values()}) == 2
    # The embedded cluster unsets Dask's MALLOC_TRIM_THRESHOLD_=65536 (1.42 x slower encoding here).
    assert {r["metrics"]["malloc_trim_threshold"] for r in records(tmp_path / "out2").values()} == {None}
    print(f"2 vs 1 worker: sweep {spans[1][0] / spans[2][0]:.2f} x, process pool {pool[1] / pool[2]:.2f} x, "
          f"2 at once {spans[2][2]:.0%} of the span (1-min load average {load:.1f})")


def test_an_external_scheduler_and_worker_run_the_same_sweep(tmp_path):
    """`dask scheduler` + `dask worker` on 127.0.0.1, started here; only --address changes."""
    path, marks = spec_file(tmp_path, {"i": [0, 1, 2]})
    dask = str(Path(sys.executable).with_name("dask"))
    file = tmp_path / "scheduler.json"
    # The README's recipe for a lab's workers: Dask's default MALLOC_TRIM_THRESHOLD_ unset by a config file.
    config = tmp_path / "dask-config"
    config.mkdir()
    (config / "nanny.yaml").write_text("distributed:\n  nanny:\n    pre-spawn-environ:\n      MALLOC_TRIM_THRESHOLD_: null\n")
    env = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    env["DASK_CONFIG"] = str(config)
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(file)], env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL, start_new_session=True)
    worker = None
    try:
        deadline = time.time() + 60
        while not file.exists() and time.time() < deadline:
            time.sleep(0.2)
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                                   "--host", "127.0.0.1"], env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL, start_new_session=True)
        s = run_sweep(load_spec(path), tmp_path / "out", address=address, progress=False, connect_timeout_s=30)
        assert (s.ok, s.workers) == (3, 1)
        pids = {r["metrics"]["pid"] for r in records(tmp_path / "out").values()}
        assert len(pids) == 1 and os.getpid() not in pids  # all three in the external worker process
        assert {r["metrics"]["malloc_trim_threshold"] for r in records(tmp_path / "out").values()} == {None}
        assert sorted(runs(marks)) == [0, 1, 2]
        with pytest.raises(UserError, match="--workers and --address conflict"):
            run_sweep(load_spec(path), tmp_path / "out2", address=address, workers=2, progress=False)
    finally:
        for p in (worker, scheduler):
            if p is not None:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=30)


def test_a_task_that_kills_its_worker_once_is_retried_and_one_that_always_does_is_crashed(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    cases = [{"i": 0, "kill": "none"}, {"i": 1, "kill": "once"}, {"i": 2, "kill": "always"}, {"i": 3, "kill": "none"}]
    path = tmp_path / "spec.yaml"
    path.write_text("job: python\nfunction: sweep_helpers:burn_case\ngrid:\n"
                    f"  dir: [{json.dumps(str(marks))}]\n  case: {json.dumps(cases)}\n")
    s = run_sweep(load_spec(path), tmp_path / "out", workers=2, retries=1, progress=False)
    assert (s.ok, s.error, s.crashed) == (3, 0, 1)
    rows = {json.loads((p.parent / "params.json").read_text())["case"]["i"]: json.loads(p.read_text())
            for p in (tmp_path / "out").glob("runs/*/metrics.json")}
    assert [rows[i]["status"] for i in range(4)] == ["ok", "ok", "crashed", "ok"]
    assert [rows[i]["attempts"] for i in range(4)] == [1, 2, 2, 1]
    assert "died running this task 2 times" in rows[2]["error"]
    counts = {i: len(p) for i, p in runs(marks).items()}
    assert counts == {0: 1, 1: 2, 2: 2, 3: 1}  # the innocent tasks ran once each


def test_an_interrupted_sweep_resumes_without_recomputing_finished_tasks(tmp_path):
    path, marks = spec_file(tmp_path, {"i": list(range(6)), "cpu_s": [0.3]}, worker_tasks=3)
    out = tmp_path / "out"
    cli = [sys.executable, "-m", "cewrite_drake.cli", "sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]
    # SIGINT's default disposition in the child: a shell's background job (nohup ... &) ignores it,
    # and Python then installs no KeyboardInterrupt handler (this test failed so once).
    p = subprocess.Popen(cli, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.time() + 120
        while len(records(out)) < 2 and time.time() < deadline and p.poll() is None:
            time.sleep(0.1)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130 and "error: interrupted" in err, err
    before = by_i(out)
    assert 2 <= len(before) < 6, "the sweep must be interrupted part way"
    assert (out / "results.csv").read_text().count("\n") == len(before) + 1
    ran_before = {i: len(v) for i, v in runs(marks).items()}
    # The same spec elsewhere would need --resume here:
    with pytest.raises(UserError, match="already holds a sweep; pass --resume"):
        run_sweep(load_spec(path), out, workers=1, progress=False)
    s = run_sweep(load_spec(path), out, workers=1, resume=True, progress=False)
    assert (s.ok, s.skipped) == (6, len(before))
    after = by_i(out)
    for i, record in before.items():
        assert after[i] == record  # not rewritten
        assert len(runs(marks)[i]) == ran_before[i]  # and not run again
    # Workers are recycled every 3 tasks: 4 or more tasks in one sweep ran in more than one process.
    resumed = [after[i]["worker"] for i in after if i not in before]
    if len(resumed) >= 4:
        assert len(set(resumed)) >= 2
    # A different spec cannot resume this folder.
    other, _ = spec_file(tmp_path, {"i": [0, 1]}, name="other.yaml")
    with pytest.raises(UserError, match="holds a sweep of another spec"):
        run_sweep(load_spec(other), out, resume=True, progress=False)
    shutil.rmtree(out)
