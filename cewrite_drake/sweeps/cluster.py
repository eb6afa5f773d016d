"""The embedded Dask cluster and the driver's loop that the sweep engine and ``cewrite glyphs`` share.

What is done about Dask's pitfalls, and why, is the module doc of :mod:`.engine`. This module
imports Dask and the standard library only (no Drake), so that a command that only maps a
function over plain tasks (:func:`map_tasks`) starts in a second, and its workers import
nothing but the task's own module.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import re
import socket
import struct
import time
import traceback
import uuid
from concurrent.futures import CancelledError
from pathlib import Path

import dask
from distributed import Client, KilledWorker, LocalCluster, get_worker
from tqdm import tqdm

from ..errors import UserError
from ..files import quote


def local_config(retries_counted_by_driver: bool = True) -> dict:
    """The Dask config of the embedded cluster (see the module docstring)."""
    return {
        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
        "distributed.scheduler.worker-saturation": 1.0,
        "distributed.scheduler.allowed-failures": 0 if retries_counted_by_driver else 3,
    }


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
def dask_client(*, workers: int | None, address: str | None, connect_timeout_s: float, fork: bool = False):
    """``(client, cluster)``: connected to ``address`` (cluster None), or to a new embedded ``LocalCluster``.

    ``fork``: its worker processes are forked from this one, with its modules already imported
    (spawned ones start a new interpreter and import them again: seconds), and run without Dask's
    statistical profiler (a thread that samples the task's stack every 10 ms, taking the GIL: an
    encoding took more CPU time on a worker with it than in a plain process)."""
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
    forked = {"distributed.worker.multiprocessing-method": "fork", "distributed.worker.profile.enabled": False}
    config = {**local_config(), **(forked if fork else {})}
    with dask.config.set(config):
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


class TaskRunner:
    """The driver's loop (one thread): as many tasks in flight as worker threads, each result
    handed on as it arrives, the watchdog's look at time limits and workers every :data:`POLL_S`
    (the module doc of :mod:`.engine` says why each of these is so).

    Args:
        pool: the workers (:class:`Pool`).
        token: makes the task keys unique on a shared scheduler.
        retries: how many times a task whose worker died is run again before it is ``crashed``.
        recycle_after: a worker is restarted after this many tasks (0: never).
        timeout_s: a task running longer [s] is an ``error`` and its worker is killed (0: no limit).
        fn, prefix: the function run on a task dict, and its keys' prefix.
    """

    def __init__(self, pool: Pool, token: str, retries: int, *, recycle_after: int = 0, timeout_s: float = 0.0,
                 fn=None, prefix: str = "cewrite_task"):
        self.pool, self.client, self.token, self.retries = pool, pool.client, token, retries
        self.recycle_after, self.timeout_s = recycle_after, timeout_s
        self.inflight: dict[str, tuple[dict, int, object]] = {}
        self.started: dict[str, float] = {}
        self.done: queue.Queue = queue.Queue()
        self.done_by: dict[str, int] = {}
        self.no_workers_since = None
        self.fn, self.prefix = fn, prefix

    def submit(self, task, attempt):
        key = f"{self.prefix}-{self.token}-{task['id']}-{attempt}"
        future = self.client.submit(self.fn, task, key=key, pure=False)
        self.inflight[key] = (task, attempt, future)
        future.add_done_callback(self.done.put)

    def recycle(self, worker):
        # Between two tasks: this worker's task is done and no other was sent to it (top_up
        # runs after this), so the restart interrupts nothing.
        if not worker or not self.recycle_after:
            return
        self.done_by[worker] = self.done_by.get(worker, 0) + 1
        if self.done_by[worker] >= self.recycle_after:
            self.pool.recycle(worker)
            self.done_by.pop(worker)

    def watch(self, on_result) -> bool:
        """Time limits and workers; False once the cluster has had no worker too long."""
        now = time.monotonic()
        if self.timeout_s > 0 and self.inflight:
            try:
                processing = self.client.processing()
            except Exception:  # noqa: BLE001 - a scheduler that is restarting: next time
                processing = {}
            for address, keys in processing.items():
                for key in keys:
                    if key not in self.inflight:
                        continue
                    t0 = self.started.setdefault(key, now)
                    if now - t0 > self.timeout_s:
                        task, attempt, future = self.inflight.pop(key)
                        future.release()
                        self.pool.kill(address)
                        on_result(task, {**_error(task, f"the task ran longer than timeout_s ({self.timeout_s:g} s); "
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



def _first_line(text: str) -> str:
    lines = str(text).strip().splitlines()
    return lines[0] if lines else ""


def exception_line(e: BaseException) -> str:
    """One line for an exception of a task: ``sys.exit(code)``, a :class:`UserError`'s message, or
    the type, the first line and where it was raised."""
    if isinstance(e, SystemExit):
        return f"the task called sys.exit({e.code!r})"
    if isinstance(e, UserError):
        return _first_line(e)
    tb = traceback.extract_tb(e.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(e).__name__}: {_first_line(e)}{where}"


def dask_worker_address() -> str:
    """The Dask address of the worker running this (the engine recycles workers by it), or ""."""
    try:
        return get_worker().address
    except ValueError:  # not on a Dask worker (called directly)
        return ""


def map_tasks(fn, tasks: list[dict], *, workers: int, retries: int = 2, progress: bool = False,
              desc: str = "tasks") -> dict[str, dict]:
    """``fn(task)`` for every task (a plain dict with a unique ``"id"``) on an embedded cluster of
    ``workers`` one-thread processes, with a sweep's care for its workers (as many tasks in flight
    as workers, a task whose worker died run again up to ``retries`` times, then the engine's
    ``crashed`` record): the results by id, in no particular order.

    ``fn`` is a module-level function; it returns a dict with ``"status"`` (``ok``/``error``),
    ``"error"`` and ``"dask_worker"`` (:func:`dask_worker_address`), and never raises for its
    task's own errors. The workers are forked from this process (``fork`` of :func:`dask_client`):
    call it before this process starts threads of its own. Nothing is written: the caller writes
    the results.
    """
    if not 1 <= workers <= _machine_workers():
        raise UserError(f"--workers must be from 1 to {_machine_workers()} (this machine's cores), got {workers}")
    results: dict[str, dict] = {}
    with quiet_dask_logs(), dask_client(workers=workers, address=None, connect_timeout_s=5.0,
                                        fork=True) as (client, cluster):
        pool = Pool(client, cluster, workers)
        bar = tqdm(total=len(tasks), desc=desc, disable=not progress, leave=False)
        driver = TaskRunner(pool, uuid.uuid4().hex[:8], retries, fn=fn, prefix="cewrite_map")

        def on_result(task, result):
            results[task["id"]] = result
            bar.update(1)

        try:
            driver.run_queue(list(tasks), on_result)
        finally:
            bar.close()
    return results
