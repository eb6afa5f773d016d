"""Artifacts passed between stages: one ``.npz`` each, no object arrays, validated on load.

Every artifact stores ``kind`` (a string) and ``format_version`` (an integer) so that a file of
another stage or of a different format is refused with a clear message. Files are written
through :mod:`cewrite_drake.files` (a temporary name in the target folder, then a rename), so a
crash never leaves half a file.
"""

from __future__ import annotations

import json
import re
import zipfile
from importlib.resources import files
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UserError
from .files import atomic_open, atomic_write_text, quote, staged_output_dir  # noqa: F401 - the writers, re-exported
from .numerics.cost import PRECISION_MODELS
from .numerics.frames import local_to_global, principal_axes, tangent_normal

COST_MODEL_KIND = "cost_model"
COST_MODEL_VERSION = 1
JOINT_TRAJECTORY_KIND = "joint_trajectory"
JOINT_TRAJECTORY_VERSION = 1


#: Largest total of uncompressed arrays an artifact may hold [bytes] (the zip directory's sizes,
#: checked before any array is read; the shipped artifacts hold 0.1-20 MB).
MAX_ARTIFACT_BYTES = 1 << 30
#: Largest |coordinate| of x_ref and the demos a cost file may hold (larger overflows the frames).
MAX_COORDINATE = 1e100
#: Keys of ``meta`` that are not written to an artifact: wall-clock timings differ from run to
#: run, and the same inputs and seed must give the same bytes (sweeps and caches compare them).
TIMING_META_KEYS = ("elapsed_seconds",)
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
_NPY_MAGIC = b"\x93NUMPY"


def atomic_savez(path, **arrays) -> Path:
    """A compressed ``.npz`` at ``path`` through a temporary file and a rename, byte-identical for
    equal arrays: entries in the given order, every entry dated 1980-01-01 (``np.savez`` stamps
    the clock), no pickles."""
    path = Path(path)
    if path.suffix != ".npz":
        raise UserError(f"output file must end in .npz: {quote(path)}")
    with atomic_open(path, "wb") as f:
        with zipfile.ZipFile(f, mode="w", compression=zipfile.ZIP_DEFLATED) as z:
            for key, value in arrays.items():
                info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_EPOCH)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                with z.open(info, "w", force_zip64=True) as entry:
                    np.lib.format.write_array(entry, np.asanyarray(value), allow_pickle=False)
    return path


def _container(path: Path) -> zipfile.ZipFile:
    """``path`` opened as a zip, or a :class:`UserError` saying what the file is instead."""
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError as e:
        raise UserError(f"{quote(path)}: cannot read ({e.strerror or e})") from None
    if head.startswith(_NPY_MAGIC):
        raise UserError(f"{quote(path)}: a single .npy array, not a .npz artifact (from cewrite encode or decode)")
    if not head.startswith(b"PK"):
        raise UserError(f"{quote(path)}: not a .npz artifact (not a zip file)")
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise UserError(f"{quote(path)}: not a readable .npz artifact ({e})") from None


def _read_entries(path: Path, z: zipfile.ZipFile, limit: int) -> dict[str, np.ndarray]:
    """Every ``.npy`` entry of ``z``, after checking from the zip directory and each array's
    header that no more than ``limit`` bytes will be allocated and no object array is read."""
    infos = z.infolist()
    if any(not i.filename.endswith(".npy") or "/" in i.filename for i in infos):
        raise UserError(f"{quote(path)}: a zip with other files than .npy arrays, not a cewrite artifact")
    total = sum(i.file_size for i in infos)
    if total > limit:
        raise UserError(f"{quote(path)}: its arrays would take {total / 2**20:.0f} MiB, over the "
                        f"{limit / 2**20:.0f} MiB an artifact may hold")
    arrays = {}
    for info in infos:
        key = info.filename[:-4]
        with z.open(info) as f:
            version = np.lib.format.read_magic(f)
            header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                      else np.lib.format.read_array_header_2_0)(f)
        shape, _, dtype = header
        if dtype.hasobject:
            raise UserError(f"{quote(path)}: '{key}' is an object array (pickles are not loaded)")
        if int(np.prod(shape, dtype=np.float64)) * dtype.itemsize > info.file_size:
            raise UserError(f"{quote(path)}: '{key}' claims a shape {shape} larger than its data")
        with z.open(info) as f:
            arrays[key] = np.lib.format.read_array(f, allow_pickle=False)
    return arrays


def read_npz(path, *, kind: str, version: int, limit: int = MAX_ARTIFACT_BYTES) -> dict[str, np.ndarray]:
    """Arrays of an artifact ``path`` of the given ``kind`` and exactly ``version``.

    Checked in order, each failure a one-line :class:`UserError`: the file exists; it is a zip
    (a ``.npy`` or a text file is named as such); it holds only ``.npy`` entries whose sizes in
    the zip directory add up to at most ``limit`` bytes; no object array; ``kind`` is one string
    equal to ``kind``; ``format_version`` is one integer equal to ``version``.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"artifact not found: {quote(path)}")
    try:
        with _container(path) as z:
            arrays = _read_entries(path, z, limit)
    except UserError:
        raise
    except (ValueError, OSError, zipfile.BadZipFile, EOFError, RuntimeError, NotImplementedError) as e:
        raise UserError(f"{quote(path)}: not a readable .npz artifact ({str(e)[:200]})") from None
    for key in ("kind", "format_version"):
        if key not in arrays:
            raise UserError(f"{quote(path)}: not a cewrite artifact (no '{key}')")
    kind_array = arrays["kind"]
    if kind_array.ndim != 0 or kind_array.dtype.kind != "U":
        raise UserError(f"{quote(path)}: 'kind' must be one string")
    found = str(kind_array)
    if found != kind:
        raise UserError(f"{quote(path)}: expected a {kind} artifact, got a {quote(found, 60)} artifact")
    version_array = arrays["format_version"]
    if version_array.ndim != 0 or version_array.dtype.kind not in "iu":
        raise UserError(f"{quote(path)}: 'format_version' must be one integer")
    v = int(version_array)
    if v > version:
        raise UserError(f"{quote(path)}: format version {v} is newer than this cewrite reads ({version}); upgrade cewrite")
    if v != version:
        raise UserError(f"{quote(path)}: format version {v} is not one this cewrite reads (it reads {version})")
    return arrays


def stored_meta(meta: dict) -> str:
    """``meta`` as the JSON an artifact stores: without :data:`TIMING_META_KEYS`, keys sorted."""
    return json.dumps({k: v for k, v in meta.items() if k not in TIMING_META_KEYS}, sort_keys=True)


def read_artifact(path, *, kind: str, version: int, numeric, strings=(), label: str = "artifact"):
    """Validated raw content of an artifact: ``(arrays, meta)``.

    On top of :func:`read_npz`: every key in ``numeric`` and ``strings`` and ``meta`` must be
    present, ``meta`` must be a JSON object, ``numeric`` arrays are converted to float and
    ``strings`` arrays must hold text. Optional keys stay in ``arrays`` as stored.
    Raises :class:`UserError` naming the file and the first problem.
    """
    return checked_arrays(read_npz(path, kind=kind, version=version), path, numeric=numeric, strings=strings,
                          label=label)


def checked_arrays(a: dict, path, *, numeric, strings=(), label: str = "artifact", prefix: str = ""):
    """``(arrays, meta)`` of :func:`read_artifact` from the arrays ``a`` of an artifact ``path``:
    the keys ``prefix + name`` of ``numeric``, ``strings`` and ``meta``, checked and returned
    without the prefix (a glyph holds one cost model's arrays per stroke under ``stroke<k>.``)."""
    missing = [k for k in (*numeric, *strings, "meta") if prefix + k not in a]
    if missing:
        raise UserError(f"{path}: {label} lacks '{prefix}{missing[0]}'")
    a = {k[len(prefix):]: v for k, v in a.items() if k.startswith(prefix)}
    if a["meta"].ndim != 0 or a["meta"].dtype.kind != "U":
        raise UserError(f"{quote(path)}: '{prefix}meta' must be one JSON string")
    try:
        meta = json.loads(str(a["meta"]))
    except json.JSONDecodeError as e:
        raise UserError(f"{path}: '{prefix}meta' is not JSON ({e})") from None
    if not isinstance(meta, dict):
        raise UserError(f"{path}: '{prefix}meta' must be a JSON object")
    for k in strings:
        if a[k].dtype.kind != "U":
            raise UserError(f"{path}: '{prefix}{k}' must be strings")
    for k in numeric:
        if a[k].dtype.kind not in "fiu":
            raise UserError(f"{quote(path)}: {label} '{prefix}{k}' must be numeric (real numbers), got {a[k].dtype}")
    a.update({k: np.asarray(a[k], dtype=float) for k in numeric})
    return a, meta


@dataclass
class CostModel:
    """The encoding artifact: the learned cost (3) of one letter.

    Attributes:
        t: (T,) phase in [0, 1].
        x_ref: (T, 2) reference trajectory, the demos' units (LASA: treated as mm).
        Q: (T, 2, 2) symmetric positive definite weights in the global frame, 1 / units^2.
        q_local: (T, 2) principal weights of Q_t: ``Q_t = R(theta_t + phi_t) diag(q) R(theta_t + phi_t)^T``
            with theta_t the direction of x_ref's tangent and phi_t = ``phi_local``. For the
            paper's ``local-diagonal`` model phi_t = 0 and q_local are the weights along
            (tangent, normal); for ``local-full`` they are the weights along the axes turned by phi_t.
        demos: (D, T, 2) exactly the demonstrations used for training.
        nll_history: (iterations,) NLL (eq. 9, demos' units) of the CEM mean after each iteration.
        meta: JSON-able dict (source, demo indices, seed, settings, package version, elapsed seconds,
            ``precision_model``: one of PRECISION_MODELS; a file without it is ``local-diagonal``, ...).
        snapshot_iterations: (S,) iterations whose samples are kept (may be empty).
        snapshots: (S, n, T, 2) x_ref of n CEM samples at those iterations (Fig. 7).
        snapshot_means: (S, T, 2) x_ref of the CEM mean after those iterations.
        phi_local: (T,) angle (rad) of q_local's first axis from the tangent; None: zeros (and a
            file without it loads with zeros, the paper's model).
    """

    t: np.ndarray
    x_ref: np.ndarray
    Q: np.ndarray
    q_local: np.ndarray
    demos: np.ndarray
    nll_history: np.ndarray
    meta: dict
    snapshot_iterations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    snapshots: np.ndarray | None = None
    snapshot_means: np.ndarray | None = None
    phi_local: np.ndarray | None = None

    def __post_init__(self):
        if self.phi_local is None:
            self.phi_local = np.zeros(len(self.t))
        if self.snapshots is None:
            self.snapshots = np.zeros((0, 0, len(self.t), 2))
        if self.snapshot_means is None:
            self.snapshot_means = np.zeros((0, len(self.t), 2))
        self.validate()

    @property
    def n_steps(self) -> int:
        return len(self.t)

    def frames(self):
        """(tangent, normal), each (T, 2): the local frame of x_ref."""
        return tangent_normal(self.x_ref)

    @property
    def precision_model(self) -> str:
        """``local-diagonal`` (the paper; also every file written before the choice existed) or ``local-full``."""
        meta = self.meta if isinstance(self.meta, dict) else {}
        return meta.get("precision_model", PRECISION_MODELS[0])

    def principal_frames(self):
        """(u1, u2), each (T, 2): the axes of q_local, the local frame turned by phi_local."""
        return principal_axes(*self.frames(), self.phi_local)

    def validate(self, where: str = "cost model") -> None:
        """Raise :class:`UserError` naming the first inconsistency."""
        if np.ndim(self.t) != 1 or len(self.t) < 2:
            raise UserError(f"{where}: 't' has shape {np.shape(self.t)}, expected (T,) with T >= 2")
        T = len(self.t)
        expect = {"x_ref": (T, 2), "Q": (T, 2, 2), "q_local": (T, 2), "phi_local": (T,)}
        for name, shape in expect.items():
            a = np.asarray(getattr(self, name))
            if a.shape != shape:
                raise UserError(f"{where}: '{name}' has shape {a.shape}, expected {shape}")
        demos = np.asarray(self.demos)
        if demos.ndim != 3 or demos.shape[1:] != (T, 2) or demos.shape[0] < 1:
            raise UserError(f"{where}: 'demos' has shape {demos.shape}, expected (D, {T}, 2)")
        if np.ndim(self.nll_history) != 1:
            raise UserError(f"{where}: 'nll_history' has shape {np.shape(self.nll_history)}, expected (iterations,)")
        for name in ("t", "x_ref", "Q", "q_local", "demos", "nll_history", "phi_local"):
            if not np.all(np.isfinite(np.asarray(getattr(self, name), dtype=float))):
                raise UserError(f"{where}: '{name}' holds NaN or inf")
        for name in ("x_ref", "demos"):
            # Finite but astronomically large coordinates overflow the frames' squared speeds
            # (1e155 squared is inf): no trajectory in any unit is that large.
            if np.max(np.abs(np.asarray(getattr(self, name), dtype=float))) > MAX_COORDINATE:
                raise UserError(f"{where}: '{name}' holds values beyond +-{MAX_COORDINATE:g}")
        t = np.asarray(self.t)
        if abs(t[0]) > 1e-9 or abs(t[-1] - 1.0) > 1e-9 or np.any(np.diff(t) <= 0):
            raise UserError(f"{where}: 't' must increase from 0 to 1")
        if np.any(np.asarray(self.q_local) <= 0):
            raise UserError(f"{where}: 'q_local' must be positive")
        Q = np.asarray(self.Q)
        scale = np.max(np.abs(Q))
        if np.max(np.abs(Q - np.swapaxes(Q, 1, 2))) > 1e-9 * scale:
            raise UserError(f"{where}: 'Q' is not symmetric")
        if np.any(np.linalg.eigvalsh(Q) <= 0):
            raise UserError(f"{where}: 'Q' is not positive definite")
        if self.precision_model not in PRECISION_MODELS:
            raise UserError(f"{where}: precision_model must be one of {', '.join(PRECISION_MODELS)}, got {self.precision_model!r}")
        if self.precision_model == "local-diagonal" and np.any(np.asarray(self.phi_local) != 0):
            raise UserError(f"{where}: a local-diagonal model has phi_local = 0")
        rebuilt = local_to_global(self.q_local, *self.principal_frames())
        if np.max(np.abs(rebuilt - Q)) > 1e-6 * scale:
            raise UserError(f"{where}: 'Q' does not match 'q_local' and 'phi_local' in the frame of 'x_ref'")
        if np.ndim(self.snapshot_iterations) != 1:
            raise UserError(
                f"{where}: 'snapshot_iterations' has shape {np.shape(self.snapshot_iterations)}, expected (S,)"
            )
        S = len(self.snapshot_iterations)
        snaps, means = np.asarray(self.snapshots), np.asarray(self.snapshot_means)
        if S and (snaps.ndim != 4 or snaps.shape[0] != S or snaps.shape[2:] != (T, 2)):
            raise UserError(f"{where}: 'snapshots' has shape {snaps.shape}, expected ({S}, n, {T}, 2)")
        if means.size and means.shape != (S, T, 2):
            raise UserError(f"{where}: 'snapshot_means' has shape {means.shape}, expected ({S}, {T}, 2)")
        if not isinstance(self.meta, dict):
            raise UserError(f"{where}: 'meta' must be a JSON object")

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays :meth:`save` stores (without ``kind`` and ``format_version``), in file order."""
        return dict(
            t=self.t, x_ref=self.x_ref, Q=self.Q, q_local=self.q_local, demos=self.demos,
            nll_history=np.asarray(self.nll_history, dtype=float),
            meta=np.array(stored_meta(self.meta)),
            snapshot_iterations=np.asarray(self.snapshot_iterations, dtype=int),
            snapshots=np.asarray(self.snapshots, dtype=float),
            snapshot_means=np.asarray(self.snapshot_means, dtype=float),
            phi_local=np.asarray(self.phi_local, dtype=float),
        )

    def save(self, path) -> Path:
        """Write the artifact atomically to ``path`` (.npz)."""
        return atomic_savez(path, kind=np.array(COST_MODEL_KIND), format_version=np.array(COST_MODEL_VERSION),
                            **self.arrays())

    #: The arrays every cost model holds (the others are optional).
    NUMERIC = ("t", "x_ref", "Q", "q_local", "demos", "nll_history")

    @classmethod
    def load(cls, path) -> "CostModel":
        """Read and validate a cost model written by :meth:`save` (or ``cewrite encode``)."""
        a, meta = read_artifact(path, kind=COST_MODEL_KIND, version=COST_MODEL_VERSION, numeric=cls.NUMERIC,
                                label="cost model")
        return cls.from_arrays(a, meta, path)

    @classmethod
    def from_arrays(cls, a: dict, meta: dict, path, where: str | None = None) -> "CostModel":
        """The cost model of the checked arrays ``a`` and ``meta`` (:func:`checked_arrays`) of the
        file ``path``, validated; errors name ``where`` (default: the file)."""
        numeric = cls.NUMERIC
        T = a["t"].shape[0] if a["t"].ndim == 1 else 0  # a bad 't' is named by validate()
        optional = {
            "snapshot_iterations": (int, np.zeros(0, dtype=int)),
            "snapshots": (float, np.zeros((0, 0, T, 2))),
            "snapshot_means": (float, np.zeros((0, T, 2))),
            "phi_local": (float, np.zeros(T)),  # older files: the paper's model
        }
        for k in optional:
            if k in a and a[k].dtype.kind not in "fiu":
                raise UserError(f"{quote(path)}: cost model '{k}' must be numeric (real numbers), got {a[k].dtype}")
        snaps = {k: np.asarray(a.get(k, empty), dtype=dtype) for k, (dtype, empty) in optional.items()}
        model = cls.__new__(cls)  # fields first, then one validation naming the file
        model.__dict__.update({k: a[k] for k in numeric}, meta=meta, **snaps)
        model.validate(where=str(path) if where is None else where)
        return model

    def transformed(self, scale: float, offset) -> "CostModel":
        """This model in other units, ``x -> scale * x + offset`` (``scale`` > 0, ``offset`` (2,)):
        x_ref, the demos and the snapshots map so, the weights scale by ``1 / scale**2`` (the
        frames of x_ref turn with nothing: phi_local stays). ``nll_history`` and ``meta`` stay
        as they were (the NLL in the units encoded)."""
        k, d = float(scale), np.asarray(offset, dtype=float).reshape(2)
        return CostModel(
            t=self.t.copy(), x_ref=k * self.x_ref + d, Q=self.Q / k**2, q_local=self.q_local / k**2,
            demos=k * self.demos + d, nll_history=np.asarray(self.nll_history, dtype=float).copy(), meta=dict(self.meta),
            snapshot_iterations=np.asarray(self.snapshot_iterations).copy(),
            snapshots=k * np.asarray(self.snapshots, dtype=float) + d,
            snapshot_means=k * np.asarray(self.snapshot_means, dtype=float) + d,
            phi_local=np.asarray(self.phi_local, dtype=float).copy(),
        )


@dataclass
class JointTrajectory:
    """The decoding artifact: joint motion that writes the letter.

    Attributes:
        t: (T,) time (s).
        q: (T, n_q) joint positions (rad), in the model's joint order.
        joint_names: (n_q,) joint names.
        pen_tip: (T, 3) pen tip kappa(q_t) (m), frame W of kappa (the world for the Allegro).
        reference: (T, 3) the scaled x_ref placed in the writing plane (m), same frame.
        contacts: (T, K, 3) contact points (fingertips) (m), or (T, 0, 3).
        cost_history: (iterations, N) cost of every sample of every iteration.
        mean_cost_history: (iterations,) cost of the CEM mean after each iteration.
        meta: JSON-able dict (settings, robot, letter size, timing, metrics).
    """

    t: np.ndarray
    q: np.ndarray
    joint_names: np.ndarray
    pen_tip: np.ndarray
    reference: np.ndarray
    contacts: np.ndarray
    cost_history: np.ndarray
    mean_cost_history: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.validate()

    def validate(self, where: str = "joint trajectory") -> None:
        """Raise :class:`UserError` naming the first inconsistency."""
        t = np.asarray(self.t)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise UserError(f"{where}: 't' must be an increasing (T,) array of finite times")
        T = t.size
        q = np.asarray(self.q)
        if q.ndim != 2 or q.shape[0] != T:
            raise UserError(f"{where}: 'q' has shape {q.shape}, expected ({T}, n_q)")
        names = np.asarray(self.joint_names)
        if names.shape != (q.shape[1],):
            raise UserError(f"{where}: 'joint_names' has shape {names.shape}, expected ({q.shape[1]},)")
        for name, shape in (("pen_tip", (T, 3)), ("reference", (T, 3))):
            if np.asarray(getattr(self, name)).shape != shape:
                raise UserError(f"{where}: '{name}' has shape {np.asarray(getattr(self, name)).shape}, expected {shape}")
        c = np.asarray(self.contacts)
        if c.ndim != 3 or c.shape[0] != T or c.shape[2] != 3:
            raise UserError(f"{where}: 'contacts' has shape {c.shape}, expected ({T}, K, 3)")
        h = np.asarray(self.cost_history)
        if h.ndim != 2:
            raise UserError(f"{where}: 'cost_history' must be (iterations, N), got {h.shape}")
        if np.asarray(self.mean_cost_history).shape != (h.shape[0],):
            raise UserError(f"{where}: 'mean_cost_history' must be ({h.shape[0]},)")
        for name in ("q", "pen_tip", "reference", "contacts", "cost_history", "mean_cost_history"):
            if not np.all(np.isfinite(np.asarray(getattr(self, name), dtype=float))):
                raise UserError(f"{where}: '{name}' holds NaN or inf")
        if not isinstance(self.meta, dict):
            raise UserError(f"{where}: 'meta' must be a JSON object")

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def save(self, path) -> Path:
        """Write atomically to ``path`` (.npz)."""
        return atomic_savez(
            path, kind=np.array(JOINT_TRAJECTORY_KIND), format_version=np.array(JOINT_TRAJECTORY_VERSION),
            t=self.t, q=self.q, joint_names=np.asarray(self.joint_names, dtype=str), pen_tip=self.pen_tip,
            reference=self.reference, contacts=self.contacts, cost_history=self.cost_history,
            mean_cost_history=self.mean_cost_history, meta=np.array(stored_meta(self.meta)),
        )

    @classmethod
    def load(cls, path) -> "JointTrajectory":
        """Read and validate a file written by :meth:`save` (or ``cewrite decode``)."""
        numeric = ("t", "q", "pen_tip", "reference", "contacts", "cost_history", "mean_cost_history")
        a, meta = read_artifact(path, kind=JOINT_TRAJECTORY_KIND, version=JOINT_TRAJECTORY_VERSION,
                                numeric=numeric, strings=("joint_names",), label="joint trajectory")
        arrays = {k: a[k] for k in numeric}
        obj = cls.__new__(cls)
        obj.__dict__.update(arrays, joint_names=a["joint_names"], meta=meta)
        obj.validate(where=str(path))
        return obj


# ----------------------------------------------------------------------------------- glyphs

GLYPH_KIND = "glyph"
GLYPH_VERSION = 1
GLYPH_LIBRARY_KIND = "glyph_library"
GLYPH_LIBRARY_VERSION = 1
#: The file of a glyph library's folder that lists its glyphs (docs/glyphs.md).
LIBRARY_INDEX = "index.json"
#: The package holding the shipped glyph library (the repository's ``glyphs/`` folder).
SHIPPED_GLYPHS_PACKAGE = "cewrite_drake.glyphs"
#: Glyph units: every glyph of every library has its cap height at y = 1 and its baseline at
#: y = 0, so that one number (the cap height on paper) scales a whole text.
CAP_HEIGHT = 1.0
#: The most strokes a glyph file may hold.
MAX_STROKES = 64
_CODE_POINT = re.compile(r"^U\+([0-9A-Fa-f]{4,6})$")


def glyph_file_stem(char: str) -> str:
    """The name (without suffix) of ``char``'s files: ``U+XXXX`` (``U+0057`` for "W"), which every
    file system holds and no two characters share, case-insensitive file systems included."""
    return f"U+{ord(char):04X}"


def char_label(char: str) -> str:
    """A character as an error message names it: ``'W' (U+0057)``, ``'\\t' (U+0009)``."""
    if not (isinstance(char, str) and len(char) == 1):
        return quote(repr(char), 40)
    return f"{char!r} ({glyph_file_stem(char)})"


def char_of_file_stem(stem: str) -> str | None:
    """The character a glyph file's name (without suffix) names, or None: the character itself
    (``W``, ``e``) or its code point ``U+XXXX`` (4 to 6 hex digits, e.g. ``U+002F`` for "/")."""
    m = _CODE_POINT.match(stem)
    if m:
        code = int(m.group(1), 16)
        return chr(code) if code <= 0x10FFFF and not 0xD800 <= code <= 0xDFFF else None
    return stem if len(stem) == 1 else None


def check_glyph_char(char, where: str) -> None:
    """Raise :class:`UserError` unless ``char`` is one printable character that is not white space
    (a space or a line break is laid out, not drawn)."""
    if not isinstance(char, str) or len(char) != 1:
        raise UserError(f"{where}: a glyph is one character, got {quote(repr(char), 40)}")
    if char.isspace() or not char.isprintable():
        raise UserError(f"{where}: {char_label(char)} is white space or not printable; only drawn "
                        "characters have glyphs (spaces and line breaks are laid out)")


@dataclass
class Glyph:
    """A character's strokes: one learned cost model each, in writing order, in one glyph frame.

    Attributes:
        char: the character (one printable, non-space character).
        strokes: S cost models in writing order; every x_ref, demo and weight is in glyph units
            (x right, y up; :data:`CAP_HEIGHT` = 1 is the cap height, y = 0 the baseline), all in
            the same frame, so their relative placement is the glyph's.
        bbox: (4,) ``(x_min, y_min, x_max, y_max)`` of the strokes' x_ref (the ink written),
            glyph units.
        advance: glyph units from this glyph's origin (x = 0 on the baseline) to the next
            one's; the ink lies within ``0 <= x <= advance``.
        meta: JSON-able dict (source file, the band the ink was scaled into, the file-to-glyph
            transform, the encode settings, the package version).
    """

    char: str
    strokes: list
    bbox: np.ndarray
    advance: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.strokes = list(self.strokes)
        self.bbox = np.asarray(self.bbox, dtype=float)
        self.validate()

    @property
    def n_strokes(self) -> int:
        return len(self.strokes)

    @staticmethod
    def ink_box(strokes) -> np.ndarray:
        """(4,) ``(x_min, y_min, x_max, y_max)`` of the x_ref of ``strokes`` (cost models)."""
        points = np.concatenate([np.asarray(s.x_ref, dtype=float) for s in strokes])
        return np.concatenate([points.min(axis=0), points.max(axis=0)])

    def validate(self, where: str = "glyph") -> None:
        """Raise :class:`UserError` naming the first inconsistency."""
        check_glyph_char(self.char, where)
        if not self.strokes or len(self.strokes) > MAX_STROKES:
            raise UserError(f"{where}: a glyph has 1 to {MAX_STROKES} strokes, got {len(self.strokes)}")
        bad = [k for k, s in enumerate(self.strokes) if not isinstance(s, CostModel)]
        if bad:
            raise UserError(f"{where}: stroke {bad[0]} is not a cost model")
        if self.bbox.shape != (4,) or not np.all(np.isfinite(self.bbox)):
            raise UserError(f"{where}: 'bbox' must be 4 finite numbers (x_min, y_min, x_max, y_max), got shape "
                            f"{self.bbox.shape}")
        ink = self.ink_box(self.strokes)
        tol = 1e-9 * max(1.0, float(np.max(np.abs(ink))))
        if np.max(np.abs(ink - self.bbox)) > tol:
            raise UserError(f"{where}: 'bbox' {np.round(self.bbox, 6).tolist()} is not the box of its strokes' x_ref "
                            f"{np.round(ink, 6).tolist()}")
        if not (isinstance(self.advance, (int, float, np.floating, np.integer)) and not isinstance(self.advance, bool)
                and np.isfinite(self.advance)
                and self.advance > 0):
            raise UserError(f"{where}: 'advance' must be a positive finite number, got {self.advance!r}")
        self.advance = float(self.advance)
        if self.bbox[0] < -tol or self.bbox[2] > self.advance + tol:
            raise UserError(f"{where}: the ink (x from {self.bbox[0]:.6g} to {self.bbox[2]:.6g}) must lie within "
                            f"0 <= x <= advance ({self.advance:.6g})")
        if not isinstance(self.meta, dict):
            raise UserError(f"{where}: 'meta' must be a JSON object")

    def save(self, path) -> Path:
        """Write the artifact atomically to ``path`` (.npz): the glyph's fields, then each stroke's
        cost-model arrays under ``stroke<k>.`` (``stroke0.x_ref``, ...)."""
        arrays = dict(kind=np.array(GLYPH_KIND), format_version=np.array(GLYPH_VERSION), char=np.array(self.char),
                      bbox=self.bbox, advance=np.array(self.advance), n_strokes=np.array(self.n_strokes),
                      meta=np.array(stored_meta(self.meta)))
        for k, stroke in enumerate(self.strokes):
            arrays.update({f"stroke{k}.{name}": value for name, value in stroke.arrays().items()})
        return atomic_savez(path, **arrays)

    @classmethod
    def load(cls, path) -> "Glyph":
        """Read and validate a glyph written by :meth:`save` (or ``cewrite glyphs``)."""
        a, meta = read_artifact(path, kind=GLYPH_KIND, version=GLYPH_VERSION, numeric=("bbox", "advance", "n_strokes"),
                                strings=("char",), label="glyph")
        if a["char"].ndim != 0:
            raise UserError(f"{quote(path)}: 'char' must be one string")
        n = a["n_strokes"]
        if n.ndim != 0 or not float(n).is_integer() or not 1 <= int(n) <= MAX_STROKES:
            raise UserError(f"{quote(path)}: 'n_strokes' must be one integer from 1 to {MAX_STROKES}")
        n = int(n)
        if a["advance"].ndim != 0:
            raise UserError(f"{quote(path)}: 'advance' must be one number")
        extra = sorted(k for k in a if k.startswith("stroke") and "." in k and k.split(".", 1)[0] not in
                       {f"stroke{i}" for i in range(n)})
        if extra:
            raise UserError(f"{quote(path)}: holds '{extra[0]}' beyond its {n} stroke{'s' * (n != 1)}")
        strokes = []
        for k in range(n):
            sub, sub_meta = checked_arrays(a, path, numeric=CostModel.NUMERIC, label="glyph", prefix=f"stroke{k}.")
            strokes.append(CostModel.from_arrays(sub, sub_meta, path, where=f"{path} stroke {k}"))
        glyph = cls.__new__(cls)
        glyph.__dict__.update(char=str(a["char"]), strokes=strokes, bbox=a["bbox"], advance=float(a["advance"]), meta=meta)
        glyph.validate(where=str(path))
        return glyph


def library_index_text(glyphs: dict) -> str:
    """The :data:`LIBRARY_INDEX` text of a library of ``glyphs`` (char -> :class:`Glyph`) whose
    files are named by :func:`glyph_file_stem` (the same bytes for the same glyphs)."""
    entries = [{"char": c, "file": f"{glyph_file_stem(c)}.npz", "strokes": g.n_strokes, "advance": g.advance}
               for c, g in sorted(glyphs.items())]
    return json.dumps({"kind": GLYPH_LIBRARY_KIND, "format_version": GLYPH_LIBRARY_VERSION, "cap_height": CAP_HEIGHT,
                       "glyphs": entries}, indent=1) + "\n"


def write_library(glyphs: dict, folder) -> list[Path]:
    """Write the library of ``glyphs`` (char -> :class:`Glyph`) into the existing ``folder``: one
    ``U+XXXX.npz`` per glyph (:func:`glyph_file_stem`) and the :data:`LIBRARY_INDEX`. Returns the
    files written (write into a staged folder: :func:`~cewrite_drake.files.staged_output_dir`)."""
    folder = Path(folder)
    paths = [g.save(folder / f"{glyph_file_stem(c)}.npz") for c, g in sorted(glyphs.items())]
    return [*paths, atomic_write_text(folder / LIBRARY_INDEX, library_index_text(glyphs))]


def load_library(path) -> dict[str, Glyph]:
    """The glyphs of the library folder ``path`` (or of its :data:`LIBRARY_INDEX` file): char ->
    :class:`Glyph`, in the index's order, each file validated and its character checked against
    the index's. Every problem is one :class:`UserError` naming the file (and the character)."""
    path = Path(path)
    folder = path.parent if path.name == LIBRARY_INDEX and path.is_file() else path
    index = folder / LIBRARY_INDEX
    if not folder.is_dir():
        raise UserError(f"glyph library not found: {quote(path)} (a folder from 'cewrite glyphs')")
    if not index.is_file():
        raise UserError(f"{quote(folder)}: not a glyph library (it has no {LIBRARY_INDEX}; make one with 'cewrite glyphs')")
    try:
        data = json.loads(index.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise UserError(f"{quote(index)}: unreadable glyph library index ({quote(e, 120)})") from None
    if not isinstance(data, dict) or data.get("kind") != GLYPH_LIBRARY_KIND:
        raise UserError(f"{quote(index)}: not a glyph library index (no kind {GLYPH_LIBRARY_KIND!r})")
    version = data.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version != GLYPH_LIBRARY_VERSION:
        newer = isinstance(version, int) and not isinstance(version, bool) and version > GLYPH_LIBRARY_VERSION
        raise UserError(f"{quote(index)}: format version {quote(repr(version), 40)} is "
                        f"{'newer than this cewrite reads; upgrade cewrite' if newer else 'not one this cewrite reads'} "
                        f"(it reads {GLYPH_LIBRARY_VERSION})")
    if data.get("cap_height") != CAP_HEIGHT:
        raise UserError(f"{quote(index)}: cap_height must be {CAP_HEIGHT:g} (glyph units), got "
                        f"{quote(repr(data.get('cap_height')), 40)}")
    entries = data.get("glyphs")
    if not isinstance(entries, list) or not entries:
        raise UserError(f"{quote(index)}: 'glyphs' must be a non-empty list of {{char, file}}")
    glyphs: dict[str, Glyph] = {}
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or not isinstance(entry.get("char"), str) or not isinstance(entry.get("file"), str):
            raise UserError(f"{quote(index)}: glyph entry {i} must be an object with 'char' and 'file' strings")
        char, name = entry["char"], entry["file"]
        check_glyph_char(char, f"{index} entry {i}")
        if char in glyphs:
            raise UserError(f"{quote(index)}: the character {char_label(char)} is listed twice")
        if Path(name).name != name or name.startswith(".") or not name.endswith(".npz"):
            raise UserError(f"{quote(index)}: glyph {char_label(char)}: file {quote(name, 80)} must be a .npz file name "
                            "in the library's folder")
        glyph = Glyph.load(folder / name)
        if glyph.char != char:
            raise UserError(f"{quote(folder / name)}: holds the glyph {char_label(glyph.char)}, the index says {char_label(char)}")
        glyphs[char] = glyph
    return glyphs


def shipped_library() -> dict[str, Glyph]:
    """The glyph library that ships with the package (docs/glyphs.md lists it and the command
    that rebuilds it)."""
    return load_library(Path(str(files(SHIPPED_GLYPHS_PACKAGE))))
