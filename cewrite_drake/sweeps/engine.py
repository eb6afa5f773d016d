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
* Dask's nanny restart (``Client.restart_workers``) timed out now and then (1 of 4 restarts
  here, 120 s each) and left the worker gone: with ``worker_tasks: 1`` the embedded cluster ran
  out of workers and the sweep waited forever. A worker is recycled by ending its process (its
  nanny starts a new one in 1.5-3 s), and a watchdog adds a worker to the embedded cluster when
  one has been missing for :data:`WORKER_START_S`; a cluster with no worker for
  :data:`NO_WORKER_LIMIT_S` ends the sweep, its unfinished tasks ``crashed``.
* A task running longer than the spec's ``timeout_s`` is recorded as an ``error`` and its
  worker process killed (the nanny starts a new one); a task's ``SystemExit`` is its ``error``.
* ``--address``: checked to be ``tcp://HOST:PORT`` or ``tls://HOST:PORT``; before Dask's client
  connects, the address must answer within the connect timeout with a frame of Dask's protocol
  (a silent listener made the client wait for minutes, random bytes became "out of memory").
* The output folder is locked for the whole sweep (:func:`~cewrite_drake.files.output_lock`): a
  second sweep on the same ``--out`` is refused while the first runs.
* A simulate sweep encodes and decodes each distinct letter once (:func:`~.tasks.make_letter`,
  on the cluster, before the tasks that share it), not once per task.

The embedded cluster, the worker pool and the driver's loop (:class:`~.cluster.TaskRunner`) are
in :mod:`.cluster`, without Drake, shared with ``cewrite glyphs`` (:func:`~.cluster.map_tasks`);
this module adds the sweep: its folder, its records and tables, its shared letters.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from ..errors import UserError
from ..files import MARKER, atomic_write_text, check_output_folder, marker_text, output_lock, remove_temporaries
from .cluster import (  # noqa: F401 - POLL_S, ..., parse_address, probe_scheduler: the engine's, re-exported
    ADDRESS, MAX_HANDSHAKE_BYTES, NO_WORKER_LIMIT_S, POLL_S, WORKER_START_S, Pool, TaskRunner, _crashed, _error,
    _machine_workers, dask_client, dask_worker_address, exception_line, local_config, parse_address, probe_scheduler,
    quiet_dask_logs,
)
from .results import SWEEP_FILE, read_records, write_record, write_tables
from .spec import SweepSpec
from .tasks import execute, expand, make_letter, sweep_digest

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


def check_out_dir(out_dir: Path, spec: SweepSpec, resume: bool, digest: str) -> None:
    """Refuse an output folder that is a file, another sweep's, or someone's other files.

    The project's output rules first (not the root, home, working folder or a parent of them, nor
    a folder holding the spec); a sweep never removes anything, so instead of a manifest check a
    non-empty folder must be this sweep's (the same ``digest``: :func:`~.tasks.sweep_digest`), resumed.
    """
    check_output_folder(out_dir, inputs=[spec.source], force=True, sweep=True)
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
        record = json.loads(marker.read_text())
        previous = record.get("sweep_digest") or record.get("spec_digest")
    except (OSError, json.JSONDecodeError, AttributeError):
        raise UserError(f"{marker}: unreadable; not a sweep folder this cewrite wrote") from None
    if previous != digest:
        raise UserError(f"--out {out_dir} holds a sweep of another spec, or of other files it names (hash {previous}, "
                        f"this one {digest}); resume it with its own spec and files, or choose another folder")


def run_sweep(spec: SweepSpec, out_dir, *, workers: int | None = None, address: str | None = None,
              resume: bool = False, retries: int = 2, max_tasks: int | None = None, limit: int | None = None,
              progress: bool = True, connect_timeout_s: float = 5.0) -> SweepSummary:
    """Run every task of ``spec`` not finished in ``out_dir`` and write the results there.

    Args:
        spec: the sweep (:func:`~.spec.load_spec`).
        out_dir: the output folder (new, empty, or this spec's with ``resume``).
        workers: embedded cluster's worker processes (default: as many as cores; at most that).
        address: an existing scheduler's address instead of the embedded cluster.
        resume: skip the tasks whose ``ok`` or ``error`` record is in ``out_dir`` (``crashed`` ones run again).
        retries: how many times a task whose worker died is run again before it is ``crashed``.
        max_tasks: the largest task count allowed (default :data:`~.spec.DEFAULT_MAX_TASKS`).
        limit: run only the first ``limit`` unfinished tasks (a sample now, the rest with ``resume``).
        progress: a progress bar on stderr.
        connect_timeout_s: how long to wait for ``address``.

    Raises:
        UserError: bad spec, output folder or address, or ``out_dir`` being written by another
            sweep; nothing is written then.
    """
    out_dir = Path(out_dir)
    if retries < 0 or retries > 100:
        raise UserError(f"--retries must be from 0 to 100, got {retries}")
    if workers is not None and not 1 <= workers <= _machine_workers():
        raise UserError(f"--workers must be from 1 to {_machine_workers()} (this machine's cores), got {workers}; "
                        "more workers than cores only slow every task")
    if limit is not None and limit < 1:
        raise UserError(f"--limit must be at least 1, got {limit}")
    if max_tasks is not None and max_tasks < 1:
        raise UserError(f"--max-tasks must be at least 1, got {max_tasks}")
    if workers is not None and address:
        raise UserError("--workers and --address conflict: an external cluster has its own workers")
    if address:
        parse_address(address)
    tasks = expand(spec, max_tasks=max_tasks)
    digest = sweep_digest(spec, tasks)
    check_out_dir(out_dir, spec, resume, digest)  # (first without the lock: a refused --out takes none)
    with output_lock(Path(os.path.realpath(out_dir)), shown=out_dir):
        check_out_dir(out_dir, spec, resume, digest)  # again, now that no one else writes it
        if out_dir.exists():
            remove_temporaries(out_dir)  # what a killed sweep was writing
        return _run_locked(spec, out_dir, tasks, digest, workers=workers, address=address, retries=retries,
                           limit=limit, progress=progress, connect_timeout_s=connect_timeout_s)


def _run_locked(spec, out_dir, tasks, digest, *, workers, address, retries, limit, progress,
                connect_timeout_s) -> SweepSummary:
    records = read_records(out_dir) if out_dir.exists() else {}
    ids = {t["id"] for t in tasks}
    records = {k: v for k, v in records.items() if k in ids}
    finished = {k for k, v in records.items() if v["status"] in ("ok", "error")}
    pending = [t for t in tasks if t["id"] not in finished][:limit]
    start = time.perf_counter()
    token = uuid.uuid4().hex[:8]  # keys unique on a shared scheduler
    with quiet_dask_logs(), dask_client(workers=workers, address=address,
                                        connect_timeout_s=connect_timeout_s) as (client, cluster):
        pool = Pool(client, cluster, workers or os.cpu_count() or 1)
        n_workers = len(client.scheduler_info().get("workers", {}))
        # Only now, with the spec checked and the engine reached, is anything written.
        atomic_write_text(out_dir / MARKER, marker_text("sweep"))
        atomic_write_text(out_dir / SWEEP_FILE, json.dumps({
            "spec": spec.source, "spec_digest": spec.digest, "sweep_digest": digest, "spec_text": spec.text,
            "job": spec.job, "n_tasks": len(tasks), "inputs": sorted({p for t in tasks for p in t.get("inputs", [])}),
            "engine": address or f"LocalCluster({n_workers} workers)",
        }, indent=1) + "\n")
        bar = tqdm(total=len(pending), desc=f"sweep {spec.job}", disable=not progress, leave=False)
        driver = _Driver(spec, out_dir, tasks, records, pool, token, retries, bar)
        try:
            pending = driver.share_letters(pending)
            driver.run(pending)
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


class _Driver(TaskRunner):
    """A sweep's :class:`TaskRunner`: each result written as it arrives (``runs/<id>/``, and
    results.csv every :data:`TABLE_PERIOD_S`), the shared letters made first."""

    def __init__(self, spec, out_dir, tasks, records, pool: Pool, token, retries, bar):
        super().__init__(pool, token, retries, recycle_after=spec.recycle_after, timeout_s=spec.timeout_s,
                         fn=execute, prefix="cewrite_sweep")
        self.spec, self.out_dir, self.tasks, self.records, self.bar = spec, out_dir, tasks, records, bar
        self.last_table = 0.0

    def record(self, task, result) -> None:
        files = result.pop("files", {})
        result.pop("dask_worker", None)
        write_record(self.out_dir, task, result, files)
        self.records[task["id"]] = result
        self.bar.update(1)
        self.bar.set_postfix_str(" ".join(f"{s} {sum(r['status'] == s for r in self.records.values())}"
                                          for s in ("ok", "error", "crashed")))
        if time.perf_counter() - self.last_table > TABLE_PERIOD_S:
            write_tables(self.out_dir, self.tasks, self.records)
            self.last_table = time.perf_counter()

    def run(self, pending: list) -> None:
        self.fn, self.prefix = execute, "cewrite_sweep"
        self.run_queue(pending, self.record)

    def share_letters(self, pending: list) -> list:
        """Make each distinct letter of the pending simulate tasks once (:func:`~.tasks.make_letter`,
        on the cluster) and attach its files to the tasks that share it; a letter that fails makes
        those tasks' records (``error`` or ``crashed``, with its error) and they are not run.
        Returns the tasks still to run."""
        groups: dict[str, list] = {}
        for task in pending:
            if task["job"] == "simulate" and task["base"].get("letter_key") is not None:
                groups.setdefault(task["base"]["letter_key"], []).append(task)
        if not groups:
            return pending
        preps = [{"id": f"letter-{i}", "key": key, "scenario_yaml": members[0]["base"]["scenario_yaml"]}
                 for i, (key, members) in enumerate(groups.items())]
        made: dict[str, dict] = {}
        self.fn, self.prefix = execute_letter, "cewrite_letter"
        self.run_queue(preps, lambda prep, result: made.__setitem__(prep["key"], result))
        out = []
        for task in pending:
            key = task["base"].get("letter_key") if task["job"] == "simulate" else None
            result = made.get(key) if key is not None else None
            if result is None:
                out.append(task)
            elif result["status"] == "ok":
                task["base"] = {**task["base"], "letter_files": result["files"]}
                out.append(task)
            elif result["status"] == "error":
                self.record(task, _error(task, f"making its letter: {result['error']}"))
            else:
                self.record(task, _crashed(task, 1, f"making its letter: {result['error']}"))
        return out


def execute_letter(prep: dict) -> dict:
    """Make one shared letter on a worker (:func:`~.tasks.make_letter`); never raises for its own
    errors: ``{"status", "error", "files", "dask_worker"}``."""
    result = {"status": "ok", "error": "", "files": {}, "dask_worker": dask_worker_address()}
    try:
        result["files"] = make_letter(prep["scenario_yaml"])
    except KeyboardInterrupt:
        result.update(status="crashed", error="interrupted (KeyboardInterrupt)")
    except BaseException as e:  # noqa: BLE001 - any failure (a UserError too) is the letter's error, not the driver's
        result.update(status="error", error=exception_line(e))
    return result

