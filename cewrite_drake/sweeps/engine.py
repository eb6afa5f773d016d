"""The sweep engine: Dask distributed, on this machine or on a lab cluster, with one code path.

Embedded (default): a ``LocalCluster`` of process workers, one thread each, as many as cores
(``--workers N``), listening on 127.0.0.1 only. ``--address tcp://HOST:PORT``: an existing
``dask scheduler`` and its ``dask worker`` processes instead; everything else is the same.

Measured pitfalls, and what is done about them:

* Dask starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which made encoding 1.44 x slower
  here: the embedded cluster unsets it (``distributed.nanny.pre-spawn-environ``). External
  workers take their own config: start them with
  ``DASK_DISTRIBUTED__NANNY__PRE_SPAWN_ENVIRON__MALLOC_TRIM_THRESHOLD_=`` unset likewise (see the README).
* Every Drake diagram build with Python LeafSystems keeps ~1 MB that is never freed, so worker
  processes are recycled: after ``worker_tasks`` tasks (spec; by default 50 for the jobs that build diagrams) a worker is restarted by its nanny
  (``Client.restart_workers``) between two tasks, when it holds none. (Dask's own worker
  ``lifetime`` was tried first: its graceful close reschedules the running task, so tasks were
  computed twice, and one sweep of 12 tasks on 1 worker hung after the fourth restart.)
* A future that is kept after its result is collected holds the result on a worker, and a lost
  worker's finished results would then be recomputed: each future is released as soon as its
  result is written.
* Attempts are counted here, not by the scheduler: the driver keeps as many tasks in flight as
  there are worker threads (so a worker holds only the task it runs), and the embedded scheduler
  fails a task at its first lost worker (``allowed-failures: 0``), so a dead worker is blamed on
  the one task it was running; the driver resubmits it up to ``--retries`` times, then records it
  as ``crashed`` while the other tasks go on. (Submitting every task at once, a killed worker
  took the tasks queued on it down with it: 5 of 12 tasks ``crashed`` where 4 should have.) No engine names a task's arguments in its errors: the driver keeps a key -> task map.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
import uuid
from concurrent.futures import CancelledError
from dataclasses import dataclass
from pathlib import Path

import dask
from distributed import Client, KilledWorker, LocalCluster, as_completed
from tqdm import tqdm

from ..files import MARKER, atomic_write_text, check_output_folder
from ..errors import UserError
from .results import SWEEP_FILE, read_records, write_record, write_tables
from .spec import SweepSpec
from .tasks import execute, expand

#: Seconds between rewrites of results.csv while results arrive (each run's metrics.json is written at once).
TABLE_PERIOD_S = 2.0


@dataclass
class SweepSummary:
    """What a sweep did: counts by status, the finished tasks it skipped, its time and workers."""

    n_tasks: int
    ok: int
    error: int
    crashed: int
    skipped: int
    remaining: int
    wall_s: float
    task_cpu_s: float
    workers: int
    out_dir: Path

    def line(self) -> str:
        resumed = f", {self.skipped} finished before (skipped)" if self.skipped else ""
        if self.remaining:
            resumed += f", {self.remaining} not run yet (--resume runs them)"
        return (f"sweep: {self.n_tasks} tasks: {self.ok} ok, {self.error} error, {self.crashed} crashed{resumed}; "
                f"{self.wall_s:.1f} s wall, {self.task_cpu_s:.1f} task CPU s on {self.workers} workers; "
                f"wrote {self.out_dir / 'results.csv'}")


def local_config(retries_counted_by_driver: bool = True) -> dict:
    """The Dask config of the embedded cluster (see the module docstring)."""
    return {
        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
        "distributed.scheduler.worker-saturation": 1.0,
        "distributed.scheduler.allowed-failures": 0 if retries_counted_by_driver else 3,
    }


def check_out_dir(out_dir: Path, spec: SweepSpec, resume: bool) -> None:
    """Refuse an output folder that is a file, another sweep's, or someone's other files.

    The project's output rules first (not the root, home, working folder or a parent of them, nor
    a folder holding the spec); a sweep never removes anything, so instead of a marker check a
    non-empty folder must be this spec's sweep, resumed.
    """
    check_output_folder(out_dir, inputs=[spec.source], force=True)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"--out {out_dir} is an existing file")
    if not out_dir.exists() or not any(out_dir.iterdir()):
        return
    marker = out_dir / SWEEP_FILE
    if not marker.is_file():
        raise UserError(f"--out {out_dir} exists and is not a sweep folder; choose another folder")
    if not resume:
        raise UserError(f"--out {out_dir} already holds a sweep; pass --resume to continue it, or choose another folder")
    try:
        digest = json.loads(marker.read_text()).get("spec_digest")
    except (OSError, json.JSONDecodeError, AttributeError):
        raise UserError(f"{marker}: unreadable; not a sweep folder this cewrite wrote") from None
    if digest != spec.digest:
        raise UserError(f"--out {out_dir} holds a sweep of another spec (hash {digest}, this one {spec.digest}); "
                        f"resume it with its own spec or choose another folder")


@contextlib.contextmanager
def quiet_dask_logs():
    """Dask logs every lost worker and failed task; the sweep reports them in its rows instead."""
    names = ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.worker", "distributed.core")
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


@contextlib.contextmanager
def dask_client(*, workers: int | None, address: str | None, connect_timeout_s: float):
    """A connected ``Client``: to ``address``, or to a new embedded ``LocalCluster``."""
    if address:
        try:
            client = Client(address, timeout=connect_timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as e:
            raise UserError(f"--address {address}: no Dask scheduler reached within {connect_timeout_s:g} s ({e})") from None
        try:
            try:
                client.wait_for_workers(1, timeout=max(connect_timeout_s, 10.0))
            except TimeoutError:
                raise UserError(f"--address {address}: the scheduler has no workers") from None
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise UserError(f"--workers must be at least 1, got {n}")
    with dask.config.set(local_config()):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               # (its HTTP server too: on 127.0.0.1, any free port)
                               dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL)
        try:
            client = Client(cluster, set_as_default=False)
            try:
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


def _crashed(task: dict, attempts: int) -> dict:
    return {"id": task["id"], "status": "crashed", "metrics": {}, "files": {}, "wall_s": None, "cpu_s": None,
            "worker": "", "started": None,
            "error": f"the worker process died running this task {attempts} times (KilledWorker)"}


def run_sweep(spec: SweepSpec, out_dir, *, workers: int | None = None, address: str | None = None,
              resume: bool = False, retries: int = 2, max_tasks: int | None = None, limit: int | None = None,
              progress: bool = True, connect_timeout_s: float = 5.0) -> SweepSummary:
    """Run every task of ``spec`` not finished in ``out_dir`` and write the results there.

    Args:
        spec: the sweep (:func:`~.spec.load_spec`).
        out_dir: the output folder (new, empty, or this spec's with ``resume``).
        workers: embedded cluster's worker processes (default: as many as cores).
        address: an existing scheduler's address instead of the embedded cluster.
        resume: skip the tasks whose ``ok`` or ``error`` record is in ``out_dir`` (``crashed`` ones run again).
        retries: how many times a task whose worker died is run again before it is ``crashed``.
        max_tasks: the largest task count allowed (default :data:`~.spec.DEFAULT_MAX_TASKS`).
        limit: run only the first ``limit`` unfinished tasks (a sample now, the rest with ``resume``).
        progress: a progress bar on stderr.
        connect_timeout_s: how long to wait for ``address``.

    Raises:
        UserError: bad spec, output folder or address; nothing is written then.
    """
    out_dir = Path(out_dir)
    if retries < 0:
        raise UserError(f"--retries must be non-negative, got {retries}")
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be at least 1, got {workers}")
    if limit is not None and limit < 1:
        raise UserError(f"--limit must be at least 1, got {limit}")
    if workers is not None and address:
        raise UserError("--workers and --address conflict: an external cluster has its own workers")
    tasks = expand(spec, max_tasks=max_tasks)
    check_out_dir(out_dir, spec, resume)
    records = read_records(out_dir) if out_dir.exists() else {}
    ids = {t["id"] for t in tasks}
    records = {k: v for k, v in records.items() if k in ids}
    finished = {k for k, v in records.items() if v["status"] in ("ok", "error")}
    pending = [t for t in tasks if t["id"] not in finished][:limit]
    start = time.perf_counter()
    token = uuid.uuid4().hex[:8]  # keys unique on a shared scheduler
    with quiet_dask_logs(), dask_client(workers=workers, address=address,
                                        connect_timeout_s=connect_timeout_s) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        # Only now, with the spec checked and the engine reached, is anything written.
        atomic_write_text(out_dir / MARKER, "cewrite sweep\n")
        atomic_write_text(out_dir / SWEEP_FILE, json.dumps({
            "spec": spec.source, "spec_digest": spec.digest, "spec_text": spec.text, "job": spec.job,
            "n_tasks": len(tasks), "engine": address or f"LocalCluster({n_workers} workers)",
        }, indent=1) + "\n")
        inflight: dict[str, tuple[dict, int]] = {}
        queue = as_completed(loop=client.loop)
        waiting = list(reversed(pending))  # next task last: pop() in task order

        def submit(task, attempt):
            key = f"cewrite_sweep-{token}-{task['id']}-{attempt}"
            inflight[key] = (task, attempt)
            queue.add(client.submit(execute, task, key=key, pure=False))

        def top_up():
            # As many tasks in flight as there are worker threads, so that a worker holds only the
            # task it runs and a lost worker is blamed on that task alone (and the scheduler
            # does not hold thousands of tasks).
            capacity = max(1, sum(client.nthreads().values()))
            while waiting and len(inflight) < capacity:
                submit(waiting.pop(), 1)

        done_by: dict[str, int] = {}

        def recycle(worker):
            # Between two tasks: this worker's task is done and no other was sent to it (top_up
            # runs after this), so the restart interrupts nothing.
            if not worker or not spec.recycle_after:
                return
            done_by[worker] = done_by.get(worker, 0) + 1
            if done_by[worker] >= spec.recycle_after:
                client.restart_workers([worker], timeout=120, raise_for_error=False)
                done_by.pop(worker)

        top_up()
        bar = tqdm(total=len(pending), desc=f"sweep {spec.job}", disable=not progress, leave=False)
        last_table = 0.0
        try:
            for future in queue:
                task, attempt = inflight.pop(future.key)
                try:
                    result = future.result()
                except KilledWorker:
                    if attempt <= retries:
                        submit(task, attempt + 1)
                        top_up()
                        continue
                    result = _crashed(task, attempt)
                except CancelledError:
                    result = {**_crashed(task, attempt), "error": "the task was cancelled by the cluster"}
                finally:
                    future.release()  # a lost worker must not recompute a result already written
                files = result.pop("files", {})
                result["attempts"] = attempt
                recycle(result.pop("dask_worker", ""))
                write_record(out_dir, task, result, files)
                records[task["id"]] = result
                top_up()
                bar.update(1)
                bar.set_postfix_str(" ".join(f"{s} {sum(r['status'] == s for r in records.values())}"
                                             for s in ("ok", "error", "crashed")))
                if time.perf_counter() - last_table > TABLE_PERIOD_S:
                    write_tables(out_dir, tasks, records)
                    last_table = time.perf_counter()
        finally:
            bar.close()
            write_tables(out_dir, tasks, records)
    statuses = [records[t["id"]]["status"] for t in tasks if t["id"] in records]
    return SweepSummary(
        n_tasks=len(tasks), ok=statuses.count("ok"), error=statuses.count("error"), crashed=statuses.count("crashed"),
        skipped=len(finished), remaining=len(tasks) - len(statuses), wall_s=time.perf_counter() - start,
        task_cpu_s=sum(records[t["id"]].get("cpu_s") or 0.0 for t in pending if t["id"] in records),
        workers=n_workers, out_dir=out_dir,
    )
