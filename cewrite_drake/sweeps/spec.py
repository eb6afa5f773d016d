"""The sweep spec: one YAML file that names a job, its base and the parameters to vary.

::

    job: encode                  # encode | decode | simulate | python
    base: default                # encode: 'default' or a YAML file of EncodeSettings fields;
                                 # simulate: a scenario (shipped name or file); decode: 'default',
                                 # or a cost model .npz; python: unused
    function: ""                 # python only: 'package.module:function', f(params) -> metrics dict
    peers: [mean, tangent_normal, gmr, promp]   # encode with 'heldout': models scored on the same fold
    artifacts: false             # keep each task's files (cost.npz, simulate outputs) in runs/<id>/
    paired_control: false        # simulate: also run each task without its pushes, and measure them from it
    worker_tasks: 50             # restart each worker after this many tasks (default: 50 for simulate
                                 # and decode, whose diagrams leak ~1 MB each; never for encode, python)
    timeout_s: 3600              # a task still running after this many seconds is stopped (its worker
                                 # restarted) and recorded as an error; 0: no limit
    grid:                        # cartesian product of these lists
      shape: all                 # every LASA shape ('all' alone or inside a list)
      heldout: [0, 1, 2, 3, 4, 5, 6]
      seed: [0]
    random:                      # n draws, crossed with every grid point (the same draws for each)
      n: 20
      seed: 0
      keys:
        perturbations[0].window: {uniform: [1.0, 9.0], offset: [0.0, 0.2]}   # one draw u -> [u, u + 0.2]
        perturbations[0].direction: {choice: [normal, tangent]}
        perturbations[0].magnitude_N: {normal: [4.0, 1.0]}                     # mean, std
        random_seed: {integers: [0, 1000]}                                     # [low, high)

Paths in a spec (``base``) resolve from the spec's folder, as a scenario's paths from its file.
The fixed part of the spec (everything but the values under ``grid`` and ``random.keys``) is
loaded with Drake's ``yaml_load_typed`` into :class:`SweepSpec` (unknown keys and wrong types are
errors). The grid's values and the distributions' values are any YAML values: each one is checked
by the job's own typed schema (the scenario's, :class:`EncodeSettings`, ...) when the tasks are
expanded, on the driver, before anything runs (:mod:`.tasks`).
"""

# (No "from __future__ import annotations": yaml_load_typed reads the dataclass field types.)

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed

from ..errors import UserError
from ..files import quote
from ..yamltext import read_yaml_text

#: The package holding the shipped sweep specs (the repository's ``sweeps/``).
SWEEP_PACKAGE = "cewrite_drake.sweep_specs"
JOBS = ("encode", "decode", "simulate", "python")
DISTRIBUTIONS = ("uniform", "normal", "choice", "integers")
#: Tasks after which a worker process is restarted, per job, unless the spec says (simulate and
#: decode build Drake diagrams, each of which keeps ~1 MB; a restart costs a few seconds).
WORKER_TASKS = {"encode": 0, "decode": 50, "simulate": 50, "python": 0}
#: Without ``--max-tasks``, a spec that expands to more tasks than this is refused (a typo in a
#: grid can multiply a sweep by 1000).
DEFAULT_MAX_TASKS = 5000
#: A task's default time limit [s] (``timeout_s``).
DEFAULT_TIMEOUT_S = 3600.0
_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*)*$")


@dataclass
class RandomDraws:
    """``n`` seeded draws of the keys' distributions (``keys`` is filled from the raw YAML)."""

    n: int = 0
    seed: int = 0


@dataclass
class SweepSpec:
    """A sweep (see the module docstring for the YAML).

    Attributes:
        job: ``encode`` | ``decode`` | ``simulate`` | ``python``.
        base: what every task starts from (per job, see the module docstring).
        function: the python job's ``module:function``.
        peers: the encode job's peer models on a held-out demo (:data:`.tasks.PEERS`).
        artifacts: keep each task's files in ``runs/<id>/``.
        paired_control: simulate only: each task with pushes also runs without them (its control:
            the same hand, plan and sensors' noise) and reports per push the pen's deviation along
            it from the control (``paired_deviation_along_push_mm``), in which the letter's own
            tracking error cancels.
        worker_tasks: each worker process is restarted after this many tasks (0: never), between
            two tasks (see :mod:`.engine`); -1: the job's default (:data:`WORKER_TASKS`).
        timeout_s: a task running longer [s] is stopped (its worker process killed and replaced)
            and recorded as an ``error``; 0: no limit.
        random: the random draws' count and seed.
        grid: key -> list of values (raw YAML values).
        distributions: key -> distribution mapping (raw YAML), from ``random.keys``.
        source: the spec file, and its text (``text``), for the output folder's record.
    """

    job: str = ""
    base: str = "default"
    function: str = ""
    peers: list[str] = field(default_factory=list)
    artifacts: bool = False
    paired_control: bool = False
    worker_tasks: int = -1
    timeout_s: float = DEFAULT_TIMEOUT_S
    random: RandomDraws = field(default_factory=RandomDraws)
    grid: dict = field(default_factory=dict)
    distributions: dict = field(default_factory=dict)
    source: str = ""
    text: str = ""

    @property
    def recycle_after(self) -> int:
        """Tasks after which a worker is restarted (0: never)."""
        return WORKER_TASKS.get(self.job, 0) if self.worker_tasks < 0 else self.worker_tasks

    @property
    def digest(self) -> str:
        """A short hash of the spec's text alone (the resume key adds every file it names:
        :func:`~.tasks.sweep_digest`)."""
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    def path(self, name) -> Path:
        """``name`` (a path in the spec) as a path: relative ones from the spec's folder."""
        path = Path(name)
        return path if path.is_absolute() or not self.source else Path(self.source).parent / path


def _first_line(e: Exception) -> str:
    lines = str(e).strip().splitlines()
    return lines[0] if lines else type(e).__name__


def shipped_sweeps() -> dict[str, Path]:
    """Name -> file of every sweep spec that ships with the package."""
    folder = Path(str(files(SWEEP_PACKAGE)))
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def load_spec(name_or_path) -> SweepSpec:
    """Read and check a sweep spec, a file or a shipped sweep's name (raises :class:`UserError`
    with one line naming the problem)."""
    path = Path(name_or_path)
    if not path.is_file():
        shipped = shipped_sweeps()
        if str(name_or_path) not in shipped:
            raise UserError(f"no sweep spec file or shipped sweep named {quote(repr(str(name_or_path)))}; "
                            f"shipped: {', '.join(shipped)}")
        path = shipped[str(name_or_path)]
    where = str(path)
    text = read_yaml_text(path, where)  # bounded before it is read; a key given twice is refused
    try:
        tree = yaml_load(data=text)
    except Exception as e:  # noqa: BLE001 - the user's file
        raise UserError(f"{where}: not valid YAML ({_first_line(e)})") from None
    if not isinstance(tree, dict):
        raise UserError(f"{where}: a sweep spec is a YAML mapping")
    grid = tree.pop("grid", {}) or {}
    random = tree.get("random")
    distributions = {}
    if isinstance(random, dict):
        random = dict(random)
        distributions = random.pop("keys", {}) or {}
        tree["random"] = random
    try:
        spec = yaml_load_typed(schema=SweepSpec, data=yaml_dump(tree))
    except Exception as e:  # noqa: BLE001 - unknown keys, wrong types
        raise UserError(f"{where}: {_first_line(e)}") from None
    spec.grid, spec.distributions, spec.source, spec.text = grid, distributions, str(path.resolve()), text
    check_spec(spec, where)
    return spec


def check_spec(spec: SweepSpec, where: str) -> None:
    """Raise :class:`UserError` for a bad job, key, grid or distribution."""
    if spec.job not in JOBS:
        raise UserError(f"{where}: job must be one of {', '.join(JOBS)}, got {spec.job!r}")
    if not isinstance(spec.grid, dict):
        raise UserError(f"{where}: grid must be a mapping of keys to lists")
    if not isinstance(spec.distributions, dict):
        raise UserError(f"{where}: random.keys must be a mapping of keys to distributions")
    if not spec.grid and not spec.distributions:
        raise UserError(f"{where}: the sweep has no parameters: give a 'grid' or 'random.keys'")
    for key, values in spec.grid.items():
        _check_key(key, where)
        if isinstance(values, list) and not values:
            raise UserError(f"{where}: grid key {key!r} has an empty list")
    if spec.distributions and spec.random.n < 1:
        raise UserError(f"{where}: random.n must be a positive number of draws, got {spec.random.n}")
    if spec.random.n and not spec.distributions:
        raise UserError(f"{where}: random.n is {spec.random.n} but random.keys is empty")
    if spec.random.seed < 0:
        raise UserError(f"{where}: random.seed must be a non-negative integer")
    for key, dist in spec.distributions.items():
        _check_key(key, where)
        if key in spec.grid:
            raise UserError(f"{where}: key {key!r} is both in the grid and drawn at random")
        _check_distribution(key, dist, where)
    if spec.paired_control and (spec.job != "simulate" or spec.artifacts):
        raise UserError(f"{where}: paired_control is for a simulate job without artifacts")
    if spec.worker_tasks < -1:
        raise UserError(f"{where}: worker_tasks must be a non-negative number of tasks, got {spec.worker_tasks}")
    if not (math.isfinite(spec.timeout_s) and spec.timeout_s >= 0):
        raise UserError(f"{where}: timeout_s must be a non-negative number of seconds (0: no limit), got {spec.timeout_s}")


def _check_key(key, where):
    if not isinstance(key, str) or not _KEY.match(key):
        raise UserError(f"{where}: {key!r} is not a key such as 'seed', 'robot.control_cost_R' or 'perturbations[0].window'")


def _numbers(value, n, what):
    if not (isinstance(value, list) and len(value) == n
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise UserError(f"{what} must be a list of {n} finite numbers, got {value!r}")
    return [float(v) for v in value]


def _check_distribution(key, dist, where):
    what = f"{where}: random.keys.{key}"
    if not isinstance(dist, dict):
        raise UserError(f"{what} must be a mapping such as {{uniform: [0, 1]}}")
    kinds = [k for k in dist if k in DISTRIBUTIONS]
    unknown = [k for k in dist if k not in DISTRIBUTIONS and k != "offset"]
    if unknown:
        raise UserError(f"{what}: unknown field {unknown[0]!r}; use one of {', '.join(DISTRIBUTIONS)} (and 'offset')")
    if len(kinds) != 1:
        raise UserError(f"{what} needs exactly one of {', '.join(DISTRIBUTIONS)}")
    kind = kinds[0]
    value = dist[kind]
    if kind == "uniform":
        low, high = _numbers(value, 2, f"{what}.uniform")
        if not low < high:
            raise UserError(f"{what}.uniform: need low < high, got [{low:g}, {high:g}]")
    elif kind == "normal":
        _, std = _numbers(value, 2, f"{what}.normal ([mean, std])")
        if not std > 0:
            raise UserError(f"{what}.normal: the standard deviation must be positive, got {std:g}")
    elif kind == "integers":
        if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
            raise UserError(f"{what}.integers must be [low, high) integers, got {value!r}")
        if not value[0] < value[1]:
            raise UserError(f"{what}.integers: need low < high, got {value}")
    else:
        if not (isinstance(value, list) and value):
            raise UserError(f"{what}.choice must be a non-empty list")
    if "offset" in dist:
        if kind == "choice":
            raise UserError(f"{what}: 'offset' applies to numeric draws only")
        offset = dist["offset"]
        if not (isinstance(offset, list) and offset):
            raise UserError(f"{what}.offset must be a non-empty list of numbers")
        _numbers(offset, len(offset), f"{what}.offset")


def draw(spec: SweepSpec) -> list[dict]:
    """The ``random.n`` draws, each a key -> value dict (the same seed gives the same draws)."""
    if not spec.distributions:
        return [{}]
    rng = np.random.default_rng(spec.random.seed)
    draws = []
    for _ in range(spec.random.n):
        values = {}
        for key in sorted(spec.distributions):  # a fixed order: the draws do not depend on the file's
            dist = spec.distributions[key]
            if "uniform" in dist:
                v = float(rng.uniform(*dist["uniform"]))
            elif "normal" in dist:
                v = float(rng.normal(*dist["normal"]))
            elif "integers" in dist:
                v = int(rng.integers(*dist["integers"]))
            else:
                v = dist["choice"][int(rng.integers(len(dist["choice"])))]
            if "offset" in dist:
                v = [v + float(o) for o in dist["offset"]]
            values[key] = v
        draws.append(values)
    return draws


def grid_lists(grid: dict, expand=None) -> dict[str, list]:
    """Each grid key's list of values (a scalar is a list of one), in file order.

    ``expand(key, values)`` may rewrite a key's list first (``shape: all`` -> every shape).
    """
    lists = {}
    for key in grid:
        values = grid[key] if isinstance(grid[key], list) else [grid[key]]
        lists[key] = expand(key, values) if expand else values
    return lists


def grid_size(lists: dict[str, list]) -> int:
    """How many points the product of ``lists`` has (counted, not built)."""
    return math.prod(len(v) for v in lists.values())


def grid_points(grid: dict, expand=None, *, lists: dict | None = None) -> list[dict]:
    """The cartesian product of the grid's lists (:func:`grid_lists`), in file order."""
    lists = grid_lists(grid, expand) if lists is None else lists
    keys = list(lists)
    return [dict(zip(keys, combo)) for combo in itertools.product(*lists.values())]


def canonical(params: dict) -> str:
    """The parameters' canonical JSON (sorted keys; floats by ``repr``: distinct floats differ)."""
    return json.dumps(params, sort_keys=True, default=str)


def params_hash(params: dict, digits: int = 8) -> str:
    """``digits`` hex digits of the parameters' canonical JSON's SHA-256."""
    return hashlib.sha256(canonical(params).encode()).hexdigest()[:digits]


def _label(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "-".join(_label(v) for v in value)
    return str(value)


def task_id(label: dict, params: dict, digits: int = 8) -> str:
    """A readable id from ``label`` (the grid's values, a draw's index) plus ``digits`` hex digits
    of the hash of all ``params``, safe as a folder name, e.g. ``shape=GShape_heldout=6_seed=0-1a2b3c4d``."""
    parts = [f"{key.split('.')[-1]}={_label(value)}" for key, value in label.items()]
    readable = re.sub(r"[^A-Za-z0-9._=+-]+", "_", "_".join(parts))[:80].strip("_") or "task"
    return f"{readable}-{params_hash(params, digits)}"
