"""The sweep's output folder, written by the driver only (a cluster needs no shared file system).

::

    DIR/sweep.json          the spec's text and hash, the task count (a resumed sweep must match)
    DIR/results.csv         one row per finished task (pandas.read_csv)
    DIR/results.parquet     the same, when pyarrow is installed
    DIR/runs/<id>/params.json    the task's swept parameters
    DIR/runs/<id>/metrics.json   status, error, attempts, wall_s, cpu_s, worker, started, metrics
    DIR/runs/<id>/<files>        the task's artifacts, when the spec asks for them

Every file is written through a temporary file and a rename, as each result arrives, so an
interrupted sweep leaves only whole files; ``runs/<id>/metrics.json`` is the record a resumed
sweep reads back.

Columns of ``results.csv``: ``id, status, error, attempts, wall_s, cpu_s, worker``, then the
parameters (their keys, e.g. ``shape``, ``perturbations[0].window``), then the metrics flattened
with dots (``ours.loglik_per_step``, ``perturbations[0].deviation_mm``; a metric named like a
parameter gets the prefix ``metric.``, a parameter named like a fixed column ``param.``; a key with a dot or a bracket in it is quoted, ``["a.b"]``,
so no two values share a column). Lists of numbers are written as JSON text.
"""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

from ..files import atomic_open, atomic_write_text
from ..errors import UserError

try:  # optional: results.parquet
    import pyarrow
    import pyarrow.parquet
except ImportError:  # pragma: no cover - depends on the install
    pyarrow = None

STATUS = ("ok", "error", "crashed")
FIXED_COLUMNS = ("id", "status", "error", "attempts", "wall_s", "cpu_s", "worker")
SWEEP_FILE = "sweep.json"


_PLAIN_KEY = re.compile(r"^[A-Za-z0-9_+-][A-Za-z0-9_+ -]*$")


def _segment(key) -> str:
    """A dict key as a column name segment: as it is if plain, else ``["..."]`` (JSON-quoted), so
    that ``{"a.b": 1}`` and ``{"a": {"b": 2}}`` give two columns, ``["a.b"]`` and ``a.b``."""
    key = str(key)
    return key if _PLAIN_KEY.match(key) and key.strip() == key else f"[{json.dumps(key)}]"


def flatten(value, prefix: str = "") -> dict:
    """Nested dicts -> dotted keys; lists of dicts -> ``key[i].sub``; other lists -> JSON text.

    Lossless: a key that is not plain (a dot, a bracket, a quote, ...) is written ``["..."]``,
    and two values that would still get one column raise ``ValueError``."""
    out = {}

    def put(name, v):
        if name in out:
            raise ValueError(f"two metrics flatten to the column {name!r}")
        out[name] = v

    if isinstance(value, dict):
        for k, v in value.items():
            seg = _segment(k)
            name = (f"{prefix}{seg}" if seg.startswith("[") else f"{prefix}.{seg}") if prefix else seg
            for kk, vv in flatten(v, name).items():
                put(kk, vv)
    elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        for i, v in enumerate(value):
            for kk, vv in flatten(v, f"{prefix}[{i}]").items():
                put(kk, vv)
    elif isinstance(value, (list, tuple)):
        put(prefix, json.dumps(value))
    else:
        put(prefix, value)
    return out


def param_columns(params: dict) -> dict:
    """The swept parameters' columns: each key as it is (a key path such as
    ``perturbations[0].window``), its value flattened under it; a key named like a fixed column
    (``status``, ``id``, ...) gets the prefix ``param.``: the fixed columns are never overwritten."""
    out = {}
    for key, value in params.items():
        name = f"param.{key}" if str(key) in FIXED_COLUMNS else str(key)
        out.update(flatten(value, name))
    return out


def metric_columns(params: dict, metrics: dict) -> dict:
    """``metrics`` flattened to their columns beside ``params``'s: a metric named like a parameter
    or a fixed column gets the prefix ``metric.``; raises ``ValueError`` if two values would share
    a column."""
    names = param_columns(params)
    out = {}
    for k, v in flatten(metrics).items():
        name = f"metric.{k}" if k in names or k in FIXED_COLUMNS else k
        if name in out:
            raise ValueError(f"two metrics would share the column {name!r}")
        out[name] = v
    return out


def run_dir(out_dir, task_id: str) -> Path:
    return Path(out_dir) / "runs" / task_id


def write_record(out_dir, task: dict, record: dict, files: dict) -> None:
    """``runs/<id>/``: params.json, the artifacts, then metrics.json last (it marks the task done)."""
    folder = run_dir(out_dir, task["id"])
    atomic_write_text(folder / "params.json", json.dumps(task["params"], indent=1) + "\n")
    for name, data in files.items():
        target = (folder / name).resolve()
        if folder.resolve() not in target.parents:
            raise UserError(f"task {task['id']}: artifact name {name!r} leaves its folder")
        with atomic_open(target, "wb") as f:
            f.write(data)
    atomic_write_text(folder / "metrics.json", json.dumps(record, indent=1) + "\n")


def read_records(out_dir) -> dict[str, dict]:
    """id -> record of every task with a readable ``runs/<id>/metrics.json``."""
    records = {}
    for path in sorted((Path(out_dir) / "runs").glob("*/metrics.json")):
        try:
            record = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue  # (not written by the atomic writer: ignored, the task runs again)
        if isinstance(record, dict) and record.get("status") in STATUS and record.get("id") == path.parent.name:
            records[record["id"]] = record
    return records


def rows(tasks: list[dict], records: dict[str, dict]) -> tuple[list[str], list[dict]]:
    """(columns, one row per task that has a record, in task order)."""
    param_cols, metric_cols, out = [], [], []
    for task in tasks:
        record = records.get(task["id"])
        if record is None:
            continue
        params = param_columns(task["params"])
        try:
            metrics = metric_columns(task["params"], record.get("metrics", {}))
        except ValueError:  # (checked on the worker: only a record written by another version)
            metrics = {}
        for k in params:
            if k not in param_cols:
                param_cols.append(k)
        for k in metrics:
            if k not in metric_cols:
                metric_cols.append(k)
        out.append({**{c: record.get(c) for c in FIXED_COLUMNS}, **params, **metrics})
    return [*FIXED_COLUMNS, *param_cols, *metric_cols], out


def write_tables(out_dir, tasks: list[dict], records: dict[str, dict]) -> list[Path]:
    """``results.csv`` (and ``results.parquet`` with pyarrow), atomically."""
    columns, table = rows(tasks, records)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="raise", lineterminator="\n")
    writer.writeheader()
    for row in table:
        writer.writerow({c: ("" if row.get(c) is None else row.get(c)) for c in columns})
    paths = [atomic_write_text(Path(out_dir) / "results.csv", buf.getvalue())]
    if pyarrow is not None and table:
        # One type per column: numbers stay numbers, anything mixed becomes text.
        data = {}
        for c in columns:
            values = [row.get(c) for row in table]
            kinds = {type(v) for v in values if v is not None}
            if kinds <= {int, float} or kinds <= {bool} or kinds <= {str}:
                data[c] = values
            else:
                data[c] = [None if v is None else json.dumps(v) if not isinstance(v, str) else v for v in values]
        with atomic_open(Path(out_dir) / "results.parquet", "wb") as f:
            pyarrow.parquet.write_table(pyarrow.table(data), f)
        paths.append(Path(out_dir) / "results.parquet")
    return paths
