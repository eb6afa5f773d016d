"""Task functions for the sweep tests (the ``python`` job imports them on the workers).

Each run leaves a marker file ``ran-<i>-<pid>-<n>`` in ``params["dir"]``, so a test counts how
often, and in which process, every task ran, independently of the sweep's own records.
"""

import os
import signal
import time
import uuid
from pathlib import Path


def burn(params):
    """Spin the CPU for ``cpu_s`` seconds; ``kill: once`` kills its worker on its first run,
    ``kill: always`` on every run; ``fail: true`` raises."""
    folder = Path(params["dir"])
    (folder / f"ran-{params['i']}-{os.getpid()}-{uuid.uuid4().hex[:6]}").write_text("")
    t0 = time.process_time()
    n = 0
    while time.process_time() - t0 < params.get("cpu_s", 0.05):
        n += 1
    kill = params.get("kill", "none")
    first = folder / f"killed-{params['i']}"
    if kill == "always" or (kill == "once" and not first.exists()):
        first.write_text("")
        os.kill(os.getpid(), signal.SIGKILL)
    if params.get("fail"):
        raise ValueError(f"task {params['i']} fails on purpose")
    return {"loops": n, "pid": os.getpid(), "malloc_trim_threshold": os.environ.get("MALLOC_TRIM_THRESHOLD_")}


def burn_case(params):
    """:func:`burn` with the keys of ``params["case"]`` (one grid key pairing ``i`` and ``kill``)."""
    return burn({**params, **params["case"]})


def runs(folder):
    """i -> list of pids that ran task i."""
    out = {}
    for p in Path(folder).glob("ran-*"):
        _, i, pid, _ = p.name.split("-")
        out.setdefault(int(i), []).append(int(pid))
    return out


def misbehave(params):
    """What a hostile task does, by ``params["kind"]``: returns fine (``ok``), calls
    ``sys.exit(0)``, sleeps past any time limit, returns a set, a 5000-deep dict, metrics whose
    keys flatten alike, or raises KeyboardInterrupt."""
    import sys

    kind = params["kind"]
    if kind == "exits":
        sys.exit(0)
    if kind == "sleeps":
        time.sleep(3600)
    if kind == "returns_set":
        return {"s": {1, 2}}
    if kind == "deep":
        d = cur = {}
        for _ in range(5000):
            cur["a"] = {}
            cur = cur["a"]
        return d
    if kind == "collide":
        return {"a.b": 1, "a": {"b": 2}}
    if kind == "interrupt":
        raise KeyboardInterrupt
    return {"pid": os.getpid()}
