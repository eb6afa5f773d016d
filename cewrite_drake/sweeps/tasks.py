"""Tasks: a spec expanded into plain dicts, and the function a worker runs on one of them.

A task is ``{"id", "job", "params", "base", "options"}`` of plain Python values (no pydrake
object crosses a process): ``params`` are the swept keys and their values, ``base`` what the job
starts from, already resolved on the driver (the scenario as YAML text, a cost model's bytes, the
encode settings), so that a worker on another machine needs no file of the driver's. Every task
is checked on the driver while the spec is expanded (its scenario built, its settings
constructed), so a bad value is one ``error:`` line before anything runs.

:func:`execute` returns ``{"id", "status", "error", "metrics", "files", "wall_s", "cpu_s",
"worker", "started"}``: status ``ok`` or ``error`` (the exception's first line; an error is
deterministic for a seeded task and is not retried). ``crashed`` is the engine's: the worker
process died running the task more times than allowed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import os
import socket
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed, yaml_load, yaml_load_typed

from ..artifacts import CostModel
from ..errors import DivergenceError, UserError
from ..files import file_digest
from ..learning.data import lasa_shapes, load_lasa
from ..learning.decode import DecodeSettings
from ..learning.encode import EncodeSettings, encode
from ..learning.heldout import cost_model_gaussian, leave_one_out, mean_covariance_model, tangent_normal_model
from ..learning.letters import LetterSource, load_cost
from ..numerics.threads import one_blas_thread
from ..simulation.metrics import RECOVERY_S, json_safe, paired_push_deviations
from ..simulation.outputs import scenario_inputs, simulate_to_folder
from ..simulation.robots import DRIVERS, driver_for, driver_named
from ..simulation.runner import check_bounds, run
from ..simulation.scenario import Recording, load_scenario, scenario_path
from . import peers as peer_models
from .cluster import dask_worker_address, exception_line
from .results import metric_columns
from .spec import DEFAULT_MAX_TASKS, SweepSpec, canonical, draw, grid_lists, grid_points, grid_size, task_id

#: Peer models of the encode job on a held-out demo: name -> f(training demos (D, T, 2), seed).
PEERS = {
    "mean": lambda demos, seed: mean_covariance_model(demos),
    "tangent_normal": lambda demos, seed: tangent_normal_model(demos),
    "gmr": lambda demos, seed: peer_models.gmr_model(demos, seed=seed),
    "promp": lambda demos, seed: peer_models.promp_model(demos),
}
def _first_line(text: str) -> str:
    lines = str(text).strip().splitlines()
    return lines[0] if lines else ""


def _typed_settings(cls, values: dict, where: str):
    """``cls(**values)`` with unknown keys and wrong types as one-line user errors."""
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - fields)
    if unknown:
        raise UserError(f"{where}: unknown key {unknown[0]!r}")
    try:
        return cls(**values)
    except TypeError as e:  # a string where a number belongs: the comparisons in __post_init__
        raise UserError(f"{where}: a value has the wrong type ({_first_line(e)})") from None


def _read_files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _expand_shapes(key, values, shapes):
    """``shape: all`` (alone or in a list) -> every LASA shape, in the dataset's order."""
    return list(shapes) if key == "shape" and "all" in values else values


# --------------------------------------------------------------------------------- jobs


class EncodeJob:
    """Algorithm 1 on a LASA shape; with ``heldout``, ours and the spec's peers scored on that demo.

    Keys: ``shape`` (a LASA name, or ``all``), ``heldout`` (a demo index, or null: train on all
    seven), and any :class:`EncodeSettings` field (``seed``, ``iterations``, ...). Metrics:
    ``final_nll``, ``initial_nll``; with a held-out demo, per model ``<model>.loglik_per_step``
    and ``<model>.rmse``, ``rmse_ratio`` (ours over the plain mean) and ``heldout_nll_per_step``
    (ours). Artifact: ``cost.npz``.
    """

    own_keys = ("shape", "heldout")

    def prepare(self, spec: SweepSpec, where: str) -> dict:
        unknown = [p for p in spec.peers if p not in PEERS]
        if unknown:
            raise UserError(f"{where}: unknown peer {unknown[0]!r}; valid: {', '.join(PEERS)}")
        missing = [p for p in spec.peers if p in peer_models.PEER_CLASSES and not peer_models.installed(p)]
        if missing:
            raise UserError(f"{where}: the {missing[0]} peer needs its package: pip install 'cewrite-drake[bench]'")
        if spec.base in ("", "default"):
            settings = {}
        else:
            path = spec.path(spec.base)
            if not path.is_file():
                raise UserError(f"{where}: base {spec.base!r}: no such encode-settings file")
            try:
                settings = asdict(yaml_load_typed(schema=EncodeSettings, filename=str(path)))
            except UserError as e:
                raise UserError(f"{path}: {e}") from None
            except Exception as e:  # noqa: BLE001 - unknown keys, wrong types: the user's YAML
                raise UserError(f"{path}: {_first_line(e)}") from None
        return {"settings": settings, "shapes": lasa_shapes(), "inputs": [] if spec.base in ("", "default") else [path]}

    def expand(self, key, values, prepared):
        return _expand_shapes(key, values, prepared["shapes"])

    def build(self, params: dict, prepared: dict, where: str) -> dict:
        shape = params.get("shape")
        if shape not in prepared["shapes"]:
            raise UserError(f"{where}: the encode job needs 'shape', one of the LASA shapes or 'all', got {shape!r}")
        heldout = params.get("heldout")
        if heldout is not None and not (isinstance(heldout, int) and 0 <= heldout < load_lasa(shape).n_demos):
            raise UserError(f"{where}: heldout must be a demo index of {shape} (0..6) or null, got {heldout!r}")
        values = {**prepared["settings"], **{k: v for k, v in params.items() if k not in self.own_keys}}
        return {"settings": asdict(_typed_settings(EncodeSettings, values, where))}

    def run(self, params, base, options):
        settings = EncodeSettings(**base["settings"])
        demos = load_lasa(params["shape"])
        heldout = params.get("heldout")
        train, held = (demos, None) if heldout is None else leave_one_out(demos, heldout)
        model = encode(train, settings)
        metrics = {"final_nll": model.meta["final_nll"], "initial_nll": model.meta["initial_nll"],
                   "encode_s": model.meta["elapsed_seconds"]}
        if held is not None:
            scores = {"ours": cost_model_gaussian(model).scores(held)}
            for name in options.get("peers", ()):
                t0 = time.perf_counter()
                scores[name] = {**PEERS[name](train.positions, settings.seed).scores(held),
                                "fit_s": time.perf_counter() - t0}
            metrics.update(scores)
            metrics["heldout_nll_per_step"] = -scores["ours"]["loglik_per_step"]
            if "mean" in scores:
                metrics["rmse_ratio"] = scores["ours"]["rmse"] / scores["mean"]["rmse"]
        files = {}
        if options.get("artifacts"):
            with tempfile.TemporaryDirectory() as tmp:
                files["cost.npz"] = model.save(Path(tmp) / "cost.npz").read_bytes()
        return metrics, files


def _yaml_value(value) -> str:
    """``value`` as YAML flow text that reads back as the same types (a float stays a float:
    YAML 1.1 reads ``1e-05`` as a string, so exponents get a mantissa with a dot)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        if text in ("nan", "inf", "-inf"):
            return {"nan": ".nan", "inf": ".inf", "-inf": "-.inf"}[text]
        if "e" in text and "." not in text.split("e")[0]:
            mantissa, exponent = text.split("e")
            text = f"{mantissa}.0e{exponent}"
        return text
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_yaml_value(str(k))}: {_yaml_value(v)}" for k, v in value.items()) + "}"
    raise UserError(f"cannot write {value!r} as a YAML value")


def _parse_key(key: str) -> list:
    """``"perturbations[0].window"`` -> ``["perturbations", 0, "window"]``."""
    parts = []
    for name in key.split("."):
        head, *indices = name.replace("]", "").split("[")
        parts.append(head)
        parts.extend(int(i) for i in indices)
    return parts


def scenario_overrides(tree: dict, params: dict, where: str) -> list[str]:
    """``key=value`` overrides of :func:`load_scenario` for swept keys, some with list indices.

    A key without an index is one override. A key with an index (``perturbations[0].window``)
    changes the list it indexes: the list is copied from the base scenario's ``tree``, every
    swept element set, and the whole list given as one override of the mapping path before it.
    """
    plain, lists = [], {}
    for key, value in params.items():
        parts = _parse_key(key)
        first = next((i for i, p in enumerate(parts) if isinstance(p, int)), None)
        if first is None:
            plain.append(f"{key}={_yaml_value(value)}")
            continue
        prefix = ".".join(parts[:first])
        if prefix not in lists:
            node = tree
            for p in parts[:first]:
                node = node.get(p) if isinstance(node, dict) else None
            if not isinstance(node, list):
                raise UserError(f"{where}: {key}: the base scenario's {prefix!r} is not a list")
            lists[prefix] = yaml_load(data="v: " + _yaml_value(node))["v"]  # a deep copy
        node = lists[prefix]
        rest = parts[first:]
        def name(n):
            return prefix + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in rest[:n])

        for i, p in enumerate(rest[:-1]):
            try:
                node = node[p]
            except (IndexError, KeyError, TypeError):
                raise UserError(f"{where}: {key}: the base scenario has no {name(i + 1)}") from None
        if isinstance(rest[-1], int) and not (isinstance(node, list) and 0 <= rest[-1] < len(node)):
            raise UserError(f"{where}: {key}: the base scenario has no {name(len(rest))}")
        if isinstance(rest[-1], str) and not isinstance(node, dict):
            raise UserError(f"{where}: {key}: {name(len(rest) - 1)} is not a mapping")
        node[rest[-1]] = value
    return plain + [f"{prefix}={_yaml_value(v)}" for prefix, v in lists.items()]


class SimulateJob:
    """A writing scenario run (the ``cewrite simulate`` runner); keys are scenario keys.

    Keys: any scenario field path, with list indices (``robot.control_cost_R``,
    ``perturbations[0].window``, ``random_seed``). Metrics: the run's ``metrics.json``
    (:data:`cewrite_drake.simulation.metrics.SCHEMA`). A diverged run is an ``error`` naming the
    simulated time. Artifacts: the ``cewrite simulate`` output folder (recording included when
    the scenario records); without artifacts, nothing is recorded.
    """

    own_keys = ()

    def prepare(self, spec, where):
        # A file beside the spec first (a relative base resolves from the spec's folder, wherever
        # the sweep is started), else a shipped scenario's name.
        beside = spec.path(spec.base)
        path = beside if beside.is_file() else scenario_path(spec.base)
        base = load_scenario(path)
        return {"path": path, "tree": yaml_load(data=yaml_dump_typed(base)), "inputs": [path]}

    def expand(self, key, values, prepared):
        return values

    def build(self, params, prepared, where):
        overrides = scenario_overrides(prepared["tree"], params, where)
        try:
            scenario = load_scenario(prepared["path"], overrides)
        except UserError as e:
            raise UserError(f"{where}: {e}") from None
        check_bounds(scenario)
        return {"scenario_yaml": yaml_dump_typed(scenario), "inputs": scenario_inputs(scenario),
                "letter_key": letter_key(scenario)}

    def run(self, params, base, options):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "scenario.yaml"
            path.write_text(base["scenario_yaml"])
            scenario = load_scenario(path)
            if base.get("letter_files"):  # the letter made once for the sweep (:func:`make_letter`)
                scenario = with_letter_files(scenario, base["letter_files"], Path(tmp))
            if options.get("artifacts"):
                out = Path(tmp) / "out"
                metrics = simulate_to_folder(scenario, out)
                return metrics, _read_files(out)
            scenario = dataclasses.replace(scenario, recording=Recording(enabled=False))
            result = run(scenario)
            if options.get("paired_control") and scenario.perturbations:
                result.metrics.update(paired_control(result))
            return json_safe(result.metrics), {}


def paired_control(result) -> dict:
    """The control of a pushed run ``result``: its scenario without the pushes, on the same plan
    (the same hand, sensors' noise and letter); per push ``paired_deviation_along_push_mm`` into
    ``result.metrics["perturbations"]`` (NaN if the control stopped before the last push's
    recovery), and ``paired_control_error`` (empty, or why the control stopped)."""
    windows = [p.window for p in result.scenario.perturbations]
    # The control is needed only to the last push's recovery (a shorter run, and a control that
    # fails later does not void the pushes it covered).
    end = min(result.scenario.end_time, max(t1 for _, t1 in windows) + RECOVERY_S + result.scenario.log_period_s)
    try:
        control = run(dataclasses.replace(result.scenario, perturbations=[]), plan=result.plan, end_time=end).trace
    except DivergenceError as e:
        deviations, error = [{"paired_deviation_along_push_mm": float("nan")} for _ in windows], str(e)
    else:
        deviations, error = paired_push_deviations(result.trace, control, windows), ""
    for m, d in zip(result.metrics["perturbations"], deviations):
        m.update(d)
    return {"paired_control_error": error}


class DecodeJob:
    """Algorithm 2 on a robot (``cewrite decode``).

    Base: ``default`` (each task names a LASA ``shape``, encoded with the task's ``seed``) or a
    cost model .npz (its bytes travel with the task). Keys: ``robot``, ``shape``,
    ``encode_iterations`` and any :class:`DecodeSettings` field. Metrics: the decoder's
    (``pen_rmse_mm``, ...), ``initial_cost``, ``final_cost``, ``decode_s``. Artifact: ``decoded.npz``.
    """

    own_keys = ("robot", "shape", "encode_iterations")

    def prepare(self, spec, where):
        if spec.base in ("", "default"):
            return {"cost": None, "shapes": lasa_shapes(), "inputs": []}
        path = spec.path(spec.base)
        CostModel.load(path)  # a bad file is refused now, not on every worker
        return {"cost": path.read_bytes(), "shapes": lasa_shapes(), "inputs": [path]}

    def expand(self, key, values, prepared):
        return _expand_shapes(key, values, prepared["shapes"])

    def build(self, params, prepared, where):
        decoders = [d.name for d in DRIVERS if d.decode is not None]
        robot = params.get("robot", decoders[0])
        if robot not in decoders:
            raise UserError(f"{where}: unknown robot {robot!r} for decoding; valid: {', '.join(decoders)}")
        if prepared["cost"] is None and params.get("shape") not in prepared["shapes"]:
            raise UserError(f"{where}: with base 'default' every decode task needs a LASA 'shape', got {params.get('shape')!r}")
        if prepared["cost"] is not None and "shape" in params:
            raise UserError(f"{where}: 'shape' conflicts with the base cost model {where}")
        letter = LetterSource(shape=params.get("shape", ""), encode_iterations=params.get("encode_iterations", 0))
        letter.validate(where)
        values = {k: v for k, v in params.items() if k not in self.own_keys}
        settings = asdict(_typed_settings(DecodeSettings, values, where))
        return {"robot": robot, "settings": settings, "cost": prepared["cost"],
                "letter": {"shape": letter.shape, "encode_iterations": letter.encode_iterations}}

    def run(self, params, base, options):
        settings = DecodeSettings(**base["settings"])
        with tempfile.TemporaryDirectory() as tmp:
            if base["cost"] is not None:
                path = Path(tmp) / "cost.npz"
                path.write_bytes(base["cost"])
                cost = CostModel.load(path)
            else:
                cost = load_cost(LetterSource(**base["letter"]), settings.seed)
            result = driver_named(base["robot"]).decode(cost, settings, progress=False)
            metrics = {**result.meta["metrics"], "initial_cost": result.meta["initial_cost"],
                       "final_cost": result.meta["final_cost"], "decode_s": result.meta["elapsed_seconds"]}
            files = {"decoded.npz": result.save(Path(tmp) / "decoded.npz").read_bytes()} if options.get("artifacts") else {}
        return metrics, files


def _import_function(name: str, where: str):
    module, _, attr = name.partition(":")
    if not module or not attr:
        raise UserError(f"{where}: function must be 'package.module:function', got {name!r}")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except SystemExit as e:  # a module that exits when imported: nothing to run, and no exit 0
        raise UserError(f"{where}: importing {name!r} called sys.exit({e.code!r})") from None
    except Exception as e:  # noqa: BLE001 - ImportError, AttributeError, or whatever its import raised
        raise UserError(f"{where}: cannot import {name!r} ({type(e).__name__}: {_first_line(e)})") from None
    if not callable(fn):
        raise UserError(f"{where}: {name!r} is not callable")
    return fn


class PythonJob:
    """Your own function: ``function: package.module:name`` is called as ``f(params)`` on the
    worker (the module must import there) and returns a JSON-able dict of metrics."""

    own_keys = ()

    def prepare(self, spec, where):
        _import_function(spec.function, where)
        return {"function": spec.function, "inputs": []}

    def expand(self, key, values, prepared):
        return values

    def build(self, params, prepared, where):
        return {"function": prepared["function"]}

    def run(self, params, base, options):
        metrics = _import_function(base["function"], "python job")(dict(params))
        if not isinstance(metrics, dict):
            raise UserError(f"{base['function']} returned {type(metrics).__name__}, not a dict of metrics")
        return metrics, {}


JOB_TYPES = {"encode": EncodeJob(), "decode": DecodeJob(), "simulate": SimulateJob(), "python": PythonJob()}


# ------------------------------------------------------------------------------ expanding


def expand(spec: SweepSpec, *, max_tasks: int | None = None) -> list[dict]:
    """Every task of ``spec``, checked (raises :class:`UserError` on the first bad one).

    Order: the grid's product in file order, each point crossed with the random draws. More
    than ``max_tasks`` (default :data:`DEFAULT_MAX_TASKS`) is refused from the lists' lengths and
    ``random.n``, before any task (or draw) is built. Each task's ``inputs`` are the files its
    base reads (for :func:`sweep_digest`); a simulate task's ``letter_key`` says which letter it
    shares with others (:func:`letter_key`).
    """
    where = spec.source or "sweep spec"
    job = JOB_TYPES[spec.job]
    if spec.peers and spec.job != "encode":
        raise UserError(f"{where}: peers belong to the encode job")
    if spec.function and spec.job != "python":
        raise UserError(f"{where}: function belongs to the python job")
    limit = DEFAULT_MAX_TASKS if max_tasks is None else int(max_tasks)
    hint = "" if max_tasks is not None else " (pass --max-tasks to allow more)"
    n_draws = spec.random.n if spec.distributions else 1
    if n_draws > limit:
        raise UserError(f"{where}: random.n is {n_draws}, more than the limit of {limit} tasks{hint}")
    prepared = job.prepare(spec, where)
    lists = grid_lists(spec.grid, lambda k, v: job.expand(k, v, prepared)) if spec.grid else {}
    count = grid_size(lists) * n_draws
    if count > limit:
        raise UserError(f"{where}: the sweep has {count} tasks, more than the limit {limit}{hint}")
    points = grid_points(spec.grid, lists=lists) if spec.grid else [{}]
    draws = draw(spec)
    options = {"artifacts": bool(spec.artifacts), "peers": list(spec.peers), "paired_control": bool(spec.paired_control)}
    # The readable part of an id names what varies (a key with one value is the same for all).
    varying = [k for k in spec.grid if len({canonical({"v": p[k]}) for p in points}) > 1]
    labelled, by_params = [], {}
    for point in points:
        for k, values in enumerate(draws):
            params = {**point, **values}
            key = canonical(params)
            if key in by_params:
                raise UserError(f"{where}: two tasks have the same parameters ({by_params[key]}); a grid list "
                                "repeats a value")
            label = {**({"draw": k} if spec.distributions else {}), **{name: point[name] for name in varying}}
            by_params[key] = task_id(label, params)
            labelled.append((label, params))
    ids = [task_id(label, params) for label, params in labelled]
    if len(set(ids)) < len(ids):  # 8 hex digits of two distinct parameter sets met: more digits for all
        ids = [task_id(label, params, digits=32) for label, params in labelled]
    tasks = []
    for tid, (_, params) in zip(ids, labelled):
        base = job.build(params, prepared, f"{where}: task {tid}")
        inputs = [str(p) for p in [*prepared.get("inputs", []), *base.pop("inputs", [])]]
        tasks.append({"id": tid, "job": spec.job, "params": params, "base": base, "options": options,
                      "inputs": sorted(set(inputs))})
    return tasks


def sweep_digest(spec: SweepSpec, tasks: list[dict]) -> str:
    """The resume key of a sweep: a hash of the spec's text, of every task's base (a simulate
    task's scenario as resolved, an encode task's settings) and of the content of every file the
    tasks read (the base scenario, its cost models and trajectories, an encode settings or cost
    model file): a resumed sweep must be the same sweep, wherever it is started from."""
    h = hashlib.sha256(spec.text.encode())
    files = sorted({p for t in tasks for p in t.get("inputs", [])})
    for path in files:
        h.update(path.encode())
        try:
            h.update(file_digest(path).encode())
        except OSError:
            h.update(b"missing")
    for task in tasks:
        h.update(canonical({"id": task["id"], "base": {k: v for k, v in task["base"].items()
                                                       if not isinstance(v, bytes)}}).encode())
        for v in task["base"].values():
            if isinstance(v, bytes):
                h.update(hashlib.sha256(v).digest())
    return h.hexdigest()[:16]


# ------------------------------------------------------------------------------ shared letters


def letter_key(scenario) -> str | None:
    """What a simulate task's plan makes before it simulates and other tasks may share: its
    letters' on-the-fly encodings (each :class:`LetterSource` with a ``shape``, its seed resolved)
    and a decoding (a robot that decodes, without a ``trajectory``: its decode settings with the
    decoding seed). None if the plan loads everything from files. Equal keys: equal artifacts."""
    seeded = scenario.seeded_letters()
    robot = seeded.robot
    letters = {"letter": asdict(seeded.letter)}
    letters.update({f"robot.{f.name}": asdict(getattr(robot, f.name)) for f in dataclasses.fields(robot)
                    if isinstance(getattr(robot, f.name), LetterSource)})
    encodes = {k: v for k, v in letters.items() if v["shape"] and not v["artifact"]}
    decode = None
    if hasattr(robot, "decode_settings") and not getattr(robot, "trajectory", ""):
        decode = {"robot": type(robot).__name__, **asdict(robot.decode_settings(seed=scenario.decoding_seed))}
    if not encodes and decode is None:
        return None
    return canonical({"encodes": encodes, "letter": letters["letter"], "decode": decode})


def make_letter(scenario_yaml: str) -> dict[str, bytes]:
    """The artifacts of a simulate task's :func:`letter_key`, made once for all tasks that share
    it (on a worker): ``letter.npz`` and ``robot.<field>.npz`` (cost models), ``trajectory.npz``
    (the decoded joints). The plan of each task then loads them (:func:`with_letter_files`): the
    same models as encoding or decoding there, with the same seeds."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenario.yaml"
        path.write_text(scenario_yaml)
        scenario = load_scenario(path).seeded_letters()
        robot = scenario.robot
        out = {}
        with one_blas_thread():
            costs = {"letter": scenario.letter}
            costs.update({f"robot.{f.name}": getattr(robot, f.name) for f in dataclasses.fields(robot)
                          if isinstance(getattr(robot, f.name), LetterSource)})
            models = {}
            for name, src in costs.items():
                if src.shape and not src.artifact:
                    models[name] = load_cost(src, src.seed)
                    out[f"{name}.npz"] = models[name].save(Path(tmp) / f"{name}.npz").read_bytes()
            if hasattr(robot, "decode_settings") and not getattr(robot, "trajectory", ""):
                cost = models.get("letter") or load_cost(scenario.letter, scenario.encoding_seed)
                trajectory = driver_for(robot).decode(cost, robot.decode_settings(seed=scenario.decoding_seed))
                out["trajectory.npz"] = trajectory.save(Path(tmp) / "trajectory.npz").read_bytes()
    return out


def with_letter_files(scenario, files: dict[str, bytes], folder: Path):
    """``scenario`` with the artifacts of :func:`make_letter` written into ``folder`` and named
    instead of their on-the-fly encoding or decoding."""
    paths = {}
    for name, data in files.items():
        paths[name] = folder / f"shared-{name}"
        paths[name].write_bytes(data)
    letter, robot = scenario.letter, scenario.robot
    if "letter.npz" in paths:
        letter = LetterSource(artifact=str(paths["letter.npz"]))
    changes = {f.name: LetterSource(artifact=str(paths[f"robot.{f.name}.npz"]))
               for f in dataclasses.fields(robot) if f"robot.{f.name}.npz" in paths}
    if "trajectory.npz" in paths:
        changes["trajectory"] = str(paths["trajectory.npz"])
    return dataclasses.replace(scenario, letter=letter, robot=dataclasses.replace(robot, **changes))


# ------------------------------------------------------------------------------ executing


def execute(task: dict) -> dict:
    """Run one task (on a worker); never raises for the task's own errors."""
    started = time.time()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    metrics, files, status, error = {}, {}, "ok", ""
    try:
        # One BLAS thread per worker: the jobs' products are small (see encode.py).
        with one_blas_thread():
            metrics, files = JOB_TYPES[task["job"]].run(task["params"], task["base"], task["options"])
        metrics = checked_metrics(task, metrics)
    except UserError as e:
        status, error, metrics, files = "error", _first_line(e), {}, {}
    except KeyboardInterrupt:  # (an interrupt of the worker: not the task's result; --resume runs it again)
        status, error, metrics, files = "crashed", "the task was interrupted (KeyboardInterrupt)", {}, {}
    except BaseException as e:  # noqa: BLE001 - any failure of a task (SystemExit too) is its row, not raised
        status, error, metrics, files = "error", exception_line(e), {}, {}
    return {
        "id": task["id"], "status": status, "error": error, "metrics": metrics, "files": files,
        "wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0,
        "worker": f"{socket.gethostname()}:{os.getpid()}", "started": started, "dask_worker": dask_worker_address(),
    }


#: The deepest nesting and the largest JSON text [characters] of a task's metrics.
MAX_METRICS_DEPTH, MAX_METRICS_CHARS = 32, 10_000_000


def _depth(value) -> int:
    """How deep ``value``'s dicts and lists nest (iteratively: a 5000-deep dict is no recursion)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list, tuple)):
            deepest = max(deepest, d)
            if d > MAX_METRICS_DEPTH:
                return d
            stack.extend((x, d + 1) for x in (v.values() if isinstance(v, dict) else v))
    return deepest


def checked_metrics(task: dict, metrics) -> dict:
    """``metrics`` as JSON-able values (NaN as null), or a :class:`UserError` naming why not: not a
    dict, nested deeper than :data:`MAX_METRICS_DEPTH`, a value JSON has no form for (a set, an
    object), larger than :data:`MAX_METRICS_CHARS`, or two values that would share a column."""
    if not isinstance(metrics, dict):
        raise UserError(f"the task returned {type(metrics).__name__}, not a dict of metrics")
    if _depth(metrics) > MAX_METRICS_DEPTH:
        raise UserError(f"the task's metrics nest deeper than {MAX_METRICS_DEPTH} levels")
    safe = json_safe(metrics)
    try:
        text = json.dumps(safe, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise UserError(f"the task's metrics are not JSON ({_first_line(e)})") from None
    if len(text) > MAX_METRICS_CHARS:
        raise UserError(f"the task's metrics are {len(text)} characters of JSON, more than {MAX_METRICS_CHARS}")
    try:
        metric_columns(task["params"], safe)
    except ValueError as e:
        raise UserError(f"the task's metrics: {e}") from None
    return json.loads(text)

