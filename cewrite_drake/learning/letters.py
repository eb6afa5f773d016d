"""Where a letter's learned cost comes from: a cost-model file, or a LASA shape encoded now.

A :class:`LetterSource` is the part of a scenario that names a letter; :func:`load_cost` turns
it into a :class:`~cewrite_drake.artifacts.CostModel` (seeded, so the same source and seed give
the same model).
"""

# (No "from __future__ import annotations": yaml_load_typed reads the dataclass field types.)

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from ..artifacts import CostModel
from ..errors import UserError
from ..files import quote
from ..numerics.cost import PRECISION_MODELS
from .data import load_lasa
from .encode import EncodeSettings, encode

#: The largest seed a scenario takes (Drake's ``RandomGenerator`` is a 32-bit Mersenne twister:
#: 2^32 + 1 would silently be seed 1; every seed has this one bound).
MAX_SEED = 2**32 - 1


@dataclass
class LetterSource:
    """A letter's cost model: an artifact file, or a LASA shape encoded on the fly.

    Attributes:
        artifact: path of a ``cewrite encode`` .npz (relative to the scenario file), or "".
        shape: LASA shape name (e.g. ``GShape``) encoded with default settings when no artifact.
        encode_iterations: CEM iterations of the on-the-fly encoding (0: the encoder's default).
        precision: precision model of the on-the-fly encoding: ``local-diagonal`` (the paper's),
            ``local-full``, or "" for the encoder's default (``EncodeSettings.precision``).
        seed: the on-the-fly encoding's seed (0 to :data:`MAX_SEED`); -1: the seed its user gives
            (a scenario's ``random_seed``).
    """

    artifact: str = ""
    shape: str = ""
    encode_iterations: int = 0
    precision: str = ""
    seed: int = -1

    @property
    def given(self) -> bool:
        return bool(self.artifact or self.shape)

    def validate(self, where: str) -> None:
        """Raise :class:`UserError` if both sources are given or the iteration count is bad."""
        if self.artifact and self.shape:
            raise UserError(f"{where}: give 'artifact' or 'shape', not both")
        if not isinstance(self.encode_iterations, int) or self.encode_iterations < 0:
            raise UserError(f"{where}.encode_iterations must be a non-negative integer")
        if not isinstance(self.seed, int) or not -1 <= self.seed <= MAX_SEED:
            raise UserError(f"{where}.seed must be -1 or an integer from 0 to {MAX_SEED}, got {quote(self.seed)}")
        if self.precision and self.precision not in PRECISION_MODELS:
            raise UserError(f"{where}.precision must be one of {', '.join(PRECISION_MODELS)} (or empty), got {quote(self.precision)}")

    def resolved(self, base_dir) -> "LetterSource":
        """A copy whose relative artifact path is taken from ``base_dir``."""
        if self.artifact and not Path(self.artifact).is_absolute():
            return dataclasses.replace(self, artifact=str((Path(base_dir) / self.artifact).resolve()))
        return self


def load_cost(src: LetterSource, seed: int, *, progress: bool = False) -> CostModel:
    """The cost model of ``src``: its artifact, or its LASA shape encoded now with ``src.seed``
    (``seed`` if that is -1)."""
    if src.artifact:
        return CostModel.load(src.artifact)
    if not src.shape:
        raise UserError("a letter needs an 'artifact' path or a 'shape' name")
    kwargs = {"seed": seed if src.seed < 0 else src.seed}
    if src.encode_iterations:
        kwargs["iterations"] = src.encode_iterations
    if src.precision:
        kwargs["precision"] = src.precision
    return encode(load_lasa(src.shape), EncodeSettings(**kwargs), progress=progress)
