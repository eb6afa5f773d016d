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
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import queue
import re
import socket
import struct
import time
import uuid
from concurrent.futures import CancelledError
from dataclasses import dataclass
from pathlib import Path

import dask
from distributed import Client, KilledWorker, LocalCluster
from tqdm import tqdm

from ..errors import UserError
from ..files import MARKER, atomic_write_text, check_output_folder, marker_text, output_lock, quote, remove_temporaries
from .results import SWEEP_FILE, read_records, write_record, write_tables
from .spec import SweepSpec
from .tasks import dask_worker_address, exception_line, execute, expand, make_letter, sweep_digest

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


@contextlib.contextmanager
def quiet_dask_logs():
    """Dask logs every lost worker and failed task; the sweep reports them in its rows instead."""
    names = ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.worker", "distributed.core",
             "distributed.deploy.spec")
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


#: ``--address``: a scheme Dask's TCP comm speaks, a host, a port.
ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]{0,251}[A-Za-z0-9])?):(\d{1,5})$")
#: The largest first message a Dask scheduler's handshake may be [bytes] (a few hundred in fact).
MAX_HANDSHAKE_BYTES = 1 << 20


def parse_address(address: str) -> tuple[str, str, int]:
    """``(scheme, host, port)`` of ``--address``, or :class:`UserError` naming the form it needs."""
    m = ADDRESS.match(address or "")
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise UserError(f"--address {quote(repr(address), 100)} is not a Dask scheduler's address such as "
                        "tcp://10.0.0.5:8786 (tcp:// or tls://, a host, a port 1-65535)")
    return m.group(1), m.group(2).strip("[]"), int(m.group(3))


def probe_scheduler(address: str, timeout_s: float) -> None:
    """Raise :class:`UserError` unless something at ``address`` (tcp://) answers within
    ``timeout_s`` with a well-formed first frame of Dask's TCP protocol (the scheduler's
    handshake: an 8-byte length, then that many bytes holding a frame count and the frames'
    lengths). Nothing is allocated from what the peer claims beyond :data:`MAX_HANDSHAKE_BYTES`."""
    scheme, host, port = parse_address(address)
    if scheme != "tcp":
        return  # (TLS: the client's own timeout)
    where = f"--address {quote(address, 100)}"
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            deadline = time.monotonic() + timeout_s

            def read(n):
                data = b""
                while len(data) < n:
                    sock.settimeout(max(0.01, deadline - time.monotonic()))
                    chunk = sock.recv(n - len(data))
                    if not chunk:
                        raise UserError(f"{where}: the peer closed the connection; it is no Dask scheduler")
                    data += chunk
                return data

            (size,) = struct.unpack("<Q", read(8))
            if not 16 <= size <= MAX_HANDSHAKE_BYTES:
                raise UserError(f"{where}: the peer's first message claims {size} bytes; it is no Dask scheduler")
            body = read(size)
            (n_frames,) = struct.unpack_from("<Q", body)
            if not 1 <= n_frames <= 64 or 8 * (1 + n_frames) > size:
                raise UserError(f"{where}: the peer does not speak Dask's protocol; it is no Dask scheduler")
            lengths = struct.unpack_from(f"<{n_frames}Q", body, 8)
            if 8 * (1 + n_frames) + sum(lengths) != size:
                raise UserError(f"{where}: the peer does not speak Dask's protocol; it is no Dask scheduler")
    except socket.timeout:
        raise UserError(f"{where}: no Dask scheduler answered within {timeout_s:g} s") from None
    except OSError as e:
        raise UserError(f"{where}: no Dask scheduler reached ({e.strerror or e})") from None


@contextlib.contextmanager
def dask_client(*, workers: int | None, address: str | None, connect_timeout_s: float):
    """``(client, cluster)``: connected to ``address`` (cluster None), or to a new embedded ``LocalCluster``."""
    if address:
        probe_scheduler(address, connect_timeout_s)
        try:
            client = Client(address, timeout=connect_timeout_s, set_as_default=False)
        except Exception as e:  # noqa: BLE001 - whatever the peer made Dask raise: one line
            raise UserError(f"--address {quote(address, 100)}: no Dask scheduler reached within "
                            f"{connect_timeout_s:g} s ({type(e).__name__}: {quote(e, 200)})") from None
        try:
            try:
                client.wait_for_workers(1, timeout=max(connect_timeout_s, 10.0))
            except Exception:  # noqa: BLE001 - a timeout (of either kind Dask raises)
                raise UserError(f"--address {quote(address, 100)}: the scheduler has no workers") from None
            yield client, None
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    with dask.config.set(local_config()):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               # (its HTTP server too: on 127.0.0.1, any free port)
                               dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL)
        try:
            client = Client(cluster, set_as_default=False)
            try:
                yield client, cluster
            finally:
                client.close()
        finally:
            cluster.close()


#: Seconds between the driver's looks at its cluster (timeouts, lost workers) while it waits.
POLL_S = 0.5
#: A cluster without any worker for this long [s] ends the sweep (its unfinished tasks ``crashed``).
NO_WORKER_LIMIT_S = 120.0
#: How long a recycled or healed embedded worker may take to start before the watchdog asks again [s].
WORKER_START_S = 30.0


def _exit_now():  # (run on a worker by Client.run: a task past its time limit dies with its process)
    os._exit(1)


class Pool:
    """The driver's handle on its workers: their count, recycling, healing and killing (see the
    module doc). ``cluster`` is the embedded ``LocalCluster``, None for ``--address``."""

    def __init__(self, client, cluster, n: int):
        self.client, self.cluster, self.n = client, cluster, n
        self.healed_at = 0.0
        self.short_since = None

    def workers(self) -> dict:
        return dict(self.client.scheduler_info().get("workers", {}))

    def capacity(self) -> int:
        return sum(int(w.get("nthreads", 1)) for w in self.workers().values())

    def recycle(self, address: str) -> None:
        """Replace the worker at ``address`` (it holds no task) by a fresh process: the process
        ends at once and its nanny starts a new one (1.5-3 s here; Dask's graceful restart timed
        out in 1 of 4 tries, and a graceful retire of the last worker never returned)."""
        self.kill(address)
        deadline = time.monotonic() + 5.0  # until the scheduler knows (no task is sent to the dying process)
        while address in self.workers() and time.monotonic() < deadline:
            time.sleep(0.02)
        self.healed_at = time.monotonic()

    def heal(self) -> None:
        """The embedded cluster back to ``n`` workers when one has been missing for
        :data:`WORKER_START_S` (a nanny that failed to start its worker): a new worker is added
        for each missing one (SpecCluster starts the new specs; a late one is extra capacity)."""
        if self.cluster is None:
            return
        now = time.monotonic()
        missing = self.n - len(self.workers())
        if missing <= 0:
            self.short_since = None
            return
        self.short_since = self.short_since or now
        if now - self.short_since > WORKER_START_S and now - self.healed_at > WORKER_START_S:
            self.cluster.scale(len(self.cluster.worker_spec) + missing)
            self.healed_at = now

    def kill(self, address: str) -> None:
        """End the worker process at ``address`` at once (recycled, or running a task past its
        time limit); its nanny starts a new one."""
        with contextlib.suppress(Exception):  # (the reply never comes: the connection closes)
            self.client.run(_exit_now, workers=[address])


def _crashed(task: dict, attempts: int, error: str | None = None) -> dict:
    return {"id": task["id"], "status": "crashed", "metrics": {}, "files": {}, "wall_s": None, "cpu_s": None,
            "worker": "", "started": None,
            "error": error or f"the worker process died running this task {attempts} times (KilledWorker)"}


def _error(task: dict, error: str, wall_s=None) -> dict:
    return {"id": task["id"], "status": "error", "metrics": {}, "files": {}, "wall_s": wall_s, "cpu_s": None,
            "worker": "", "started": None, "error": error}


def _machine_workers() -> int:
    return os.cpu_count() or 1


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


class _Driver:
    """The driver's loop (one thread): as many tasks in flight as worker threads, each result
    written as it arrives, the watchdog's look at time limits and workers every :data:`POLL_S`."""

    def __init__(self, spec, out_dir, tasks, records, pool: Pool, token, retries, bar):
        self.spec, self.out_dir, self.tasks, self.records = spec, out_dir, tasks, records
        self.pool, self.client, self.token, self.retries, self.bar = pool, pool.client, token, retries, bar
        self.inflight: dict[str, tuple[dict, int, object]] = {}
        self.started: dict[str, float] = {}
        self.done: queue.Queue = queue.Queue()
        self.done_by: dict[str, int] = {}
        self.last_table = 0.0
        self.no_workers_since = None
        self.fn, self.prefix = execute, "cewrite_sweep"

    def submit(self, task, attempt):
        key = f"{self.prefix}-{self.token}-{task['id']}-{attempt}"
        future = self.client.submit(self.fn, task, key=key, pure=False)
        self.inflight[key] = (task, attempt, future)
        future.add_done_callback(self.done.put)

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

    def recycle(self, worker):
        # Between two tasks: this worker's task is done and no other was sent to it (top_up
        # runs after this), so the restart interrupts nothing.
        if not worker or not self.spec.recycle_after:
            return
        self.done_by[worker] = self.done_by.get(worker, 0) + 1
        if self.done_by[worker] >= self.spec.recycle_after:
            self.pool.recycle(worker)
            self.done_by.pop(worker)

    def watch(self, on_result) -> bool:
        """Time limits and workers; False once the cluster has had no worker too long."""
        now = time.monotonic()
        if self.spec.timeout_s > 0 and self.inflight:
            try:
                processing = self.client.processing()
            except Exception:  # noqa: BLE001 - a scheduler that is restarting: next time
                processing = {}
            for address, keys in processing.items():
                for key in keys:
                    if key not in self.inflight:
                        continue
                    t0 = self.started.setdefault(key, now)
                    if now - t0 > self.spec.timeout_s:
                        task, attempt, future = self.inflight.pop(key)
                        future.release()
                        self.pool.kill(address)
                        on_result(task, {**_error(task, f"the task ran longer than timeout_s ({self.spec.timeout_s:g} s); "
                                                        "it was stopped (its worker process killed)", wall_s=now - t0),
                                         "attempts": attempt})
        self.pool.heal()
        if self.pool.workers():
            self.no_workers_since = None
            return True
        self.no_workers_since = self.no_workers_since or now
        return now - self.no_workers_since < NO_WORKER_LIMIT_S

    def next_done(self):
        """The next finished future still in flight, or None after :data:`POLL_S`."""
        deadline = time.monotonic() + POLL_S
        while (left := deadline - time.monotonic()) > 0:
            try:
                future = self.done.get(timeout=left)
            except queue.Empty:
                return None
            if future.key in self.inflight:
                return future
        return None

    def result_of(self, future, task, attempt):
        """The result dict of a finished future, or None if the task was submitted again."""
        try:
            return future.result()
        except KilledWorker:
            if attempt <= self.retries:
                self.submit(task, attempt + 1)
                return None
            return _crashed(task, attempt)
        except CancelledError:
            return _crashed(task, attempt, "the task was cancelled by the cluster")
        except Exception as e:  # noqa: BLE001 - the task's function never raises: the cluster's own error
            return _crashed(task, attempt, f"the cluster failed the task ({type(e).__name__}: {quote(e, 200)})")
        finally:
            future.release()  # a lost worker must not recompute a result already written

    def run_queue(self, waiting: list, on_result) -> None:
        """Run ``waiting`` (tasks, in order) with ``on_result(task, result)`` for each."""
        waiting = list(reversed(waiting))  # next task last: pop() in task order

        def top_up():
            # As many tasks in flight as there are worker threads, so that a worker holds only the
            # task it runs and a lost worker is blamed on that task alone (and the scheduler
            # does not hold thousands of tasks).
            capacity = max(1, self.pool.capacity())
            while waiting and len(self.inflight) < capacity:
                self.submit(waiting.pop(), 1)

        top_up()
        watched = time.monotonic()
        while self.inflight or waiting:
            future = self.next_done()
            if future is not None:
                task, attempt, _ = self.inflight.pop(future.key)
                self.started.pop(future.key, None)
                result = self.result_of(future, task, attempt)
                if result is not None:
                    result["attempts"] = attempt
                    self.recycle(result.get("dask_worker", ""))
                    on_result(task, result)
            if future is not None and time.monotonic() - watched < POLL_S:
                top_up()
                continue
            watched = time.monotonic()  # (at least every POLL_S, also while results keep arriving)
            if not self.watch(on_result):
                message = f"the cluster had no worker for {NO_WORKER_LIMIT_S:g} s"
                for task, attempt, fut in list(self.inflight.values()):
                    fut.release()
                    on_result(task, _crashed(task, attempt, message))
                self.inflight.clear()
                while waiting:
                    task = waiting.pop()
                    on_result(task, _crashed(task, 0, message))
                return
            top_up()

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


def map_tasks(fn, tasks: list[dict], *, workers: int, retries: int = 2, progress: bool = False,
              desc: str = "tasks") -> dict[str, dict]:
    """``fn(task)`` for every task (a plain dict with a unique ``"id"``) on an embedded cluster of
    ``workers`` one-thread processes, with a sweep's care for its workers (as many tasks in flight
    as workers, a task whose worker died run again up to ``retries`` times, then the engine's
    ``crashed`` record): the results by id, in no particular order.

    ``fn`` is a module-level function the workers import; it returns a dict with ``"status"``
    (``ok``/``error``), ``"error"`` and ``"dask_worker"`` (:func:`~.tasks.dask_worker_address`),
    and never raises for its task's own errors. Nothing is written: the caller writes the results.
    """
    if not 1 <= workers <= _machine_workers():
        raise UserError(f"--workers must be from 1 to {_machine_workers()} (this machine's cores), got {workers}")
    results: dict[str, dict] = {}
    with quiet_dask_logs(), dask_client(workers=workers, address=None, connect_timeout_s=5.0) as (client, cluster):
        pool = Pool(client, cluster, workers)
        bar = tqdm(total=len(tasks), desc=desc, disable=not progress, leave=False)
        spec = SweepSpec(job="python", worker_tasks=0, timeout_s=0.0)  # no recycling, no time limit
        driver = _Driver(spec, None, tasks, {}, pool, uuid.uuid4().hex[:8], retries, bar)
        driver.fn, driver.prefix = fn, "cewrite_map"

        def on_result(task, result):
            results[task["id"]] = result
            bar.update(1)

        try:
            driver.run_queue(list(tasks), on_result)
        finally:
            bar.close()
    return results
