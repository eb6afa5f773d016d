"""Glyphs from demonstrations: a folder of demo files, one per character, each stroke learned on its own.

A glyph file is named by its character (``W.csv``, ``e.csv``) or, for a character a file name
cannot hold or a case-insensitive file system would confuse, by its code point (``U+002F.csv``
for "/", ``U+0077.csv`` for "w"); :func:`~cewrite_drake.artifacts.char_of_file_stem`. Its
strokes (:func:`~.data.load_strokes`) are placed in one glyph frame by one scale and offset of
the whole file (their relative placement is kept): the box of the strokes' mean trajectories is
scaled, aspect kept, so that its height spans the character's band (:func:`glyph_band`: capitals
and digits from the baseline to the cap height 1, "e" to the x-height, "g" from the descender
to the x-height, ...) and moved so that it starts :data:`SIDE_BEARING` right of the glyph's
origin. Each stroke is then encoded with Algorithm 1 on its own (:func:`encode_stroke`, the
settings of ``cewrite encode``), and the learned strokes are put exactly into that box by one
more scale and offset of all of them (x_ref, not the demos' mean, is what is written).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from .. import __version__
from ..artifacts import CAP_HEIGHT, CostModel, Glyph, char_label, char_of_file_stem, check_glyph_char
from ..errors import UserError
from ..files import quote
from .data import Demos, StrokeDemos, load_strokes
from .encode import EncodeSettings, encode

#: The glyph units' vertical metrics (the cap height is :data:`~cewrite_drake.artifacts.CAP_HEIGHT`
#: = 1): the top of "a c e m n o r s u v w x z", the top of "b d f h k l t", the bottom of "g j p q y",
#: the top of the dots of "i j".
X_HEIGHT = 0.6
ASCENDER = 1.0
DESCENDER = -0.4
DOT_HEIGHT = 0.85
#: Glyph units between the origin and the ink, and between the ink and the advance.
SIDE_BEARING = 0.1
#: The widest glyph [glyph units]: a file whose ink scaled into its band would be wider is
#: refused (a flat stroke, a dash, scaled to a cap height).
MAX_WIDTH = 4.0
#: The file types of a glyph folder.
GLYPH_SUFFIXES = (".csv", ".npy")


def glyph_band(char: str) -> tuple[float, float]:
    """``(bottom, top)`` in glyph units between which the ink of ``char`` is scaled: the ASCII
    lowercase letters by their shape (x-height, ascender, descender, dot), everything else
    (capitals, digits, other characters) from the baseline to the cap height."""
    if char in "gpqy":
        return DESCENDER, X_HEIGHT
    if char == "j":
        return DESCENDER, DOT_HEIGHT
    if char == "i":
        return 0.0, DOT_HEIGHT
    if char in "bdfhklt":
        return 0.0, ASCENDER
    if "a" <= char <= "z":
        return 0.0, X_HEIGHT
    return 0.0, CAP_HEIGHT


def glyph_files(folder) -> dict[str, Path]:
    """Character -> demo file of every glyph file in ``folder`` (sorted by character); files
    whose names start with "." are skipped, anything else that is not a ``.csv``/``.npy`` glyph
    file named by its character is a :class:`UserError` naming it."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"--from {quote(folder)}: not a folder of glyph demo files")
    found: dict[str, Path] = {}
    for path in sorted(folder.iterdir()):
        if path.name.startswith("."):
            continue
        if path.is_dir() or path.suffix.lower() not in GLYPH_SUFFIXES:
            raise UserError(f"{quote(path)}: not a glyph demo file (a .csv or .npy file named by its character, "
                            "e.g. W.csv, or by its code point, e.g. U+002F.csv)")
        char = char_of_file_stem(path.stem)
        if char is None:
            raise UserError(f"{quote(path)}: a glyph file is named by its one character (W.csv) or its code point "
                            f"(U+002F.csv), not {quote(path.stem, 40)!r}")
        check_glyph_char(char, quote(path))
        if char in found:
            raise UserError(f"{quote(path)} and {quote(found[char])} are both the glyph {char_label(char)}; keep one")
        found[char] = path
    if not found:
        raise UserError(f"--from {quote(folder)}: holds no glyph demo file (W.csv, e.csv, U+002F.csv, ...)")
    return dict(sorted(found.items()))


def glyph_frame(char: str, strokes: StrokeDemos) -> tuple[float, np.ndarray]:
    """``(scale, offset)``: the file units of ``strokes`` to glyph units, ``x_glyph = scale * x +
    offset`` (module doc), from the box of the strokes' per-phase mean over demos. Raises
    :class:`UserError` naming the file if the result would be wider than :data:`MAX_WIDTH`."""
    means = np.concatenate([s.positions.mean(axis=0) for s in strokes.strokes])
    low, high = means.min(axis=0), means.max(axis=0)
    width, height = high - low
    bottom, top = glyph_band(char)
    where = strokes.source.removeprefix("file:")
    if not height > 1e-12 * max(1.0, float(np.max(np.abs(means)))) or width * (top - bottom) / height > MAX_WIDTH:
        raise UserError(f"{where}: the glyph {char_label(char)} is {width:.3g} wide and {height:.3g} tall in its units; "
                        f"scaled to the height of its band ({top - bottom:g}) it would be wider than {MAX_WIDTH:g}")
    scale = (top - bottom) / height
    return scale, np.array([SIDE_BEARING, bottom]) - scale * low


def glyph_demos(char: str, strokes: StrokeDemos) -> tuple[list[Demos], dict]:
    """The strokes' demos in glyph units (:func:`glyph_frame`) and the transform as meta."""
    scale, offset = glyph_frame(char, strokes)
    moved = [Demos(scale * s.positions + offset, s.dt, s.source, s.indices) for s in strokes.strokes]
    return moved, {"file_to_glyph": {"scale": scale, "offset": offset.tolist()}}


def encode_stroke(demos: Demos, settings: EncodeSettings) -> CostModel:
    """Algorithm 1 on one stroke's demos (glyph units), exactly as ``cewrite encode`` runs it."""
    return encode(demos, settings)


def assemble_glyph(char: str, strokes: list[CostModel], *, source: str = "", settings: EncodeSettings | None = None,
                   meta: dict | None = None) -> Glyph:
    """The :class:`Glyph` of learned strokes (glyph units, one frame): all of them scaled and
    moved together so that their x_ref's box spans ``char``'s band (:func:`glyph_band`) from x =
    :data:`SIDE_BEARING`; advance = the box's right edge + :data:`SIDE_BEARING`."""
    bottom, top = glyph_band(char)
    box = Glyph.ink_box(strokes)
    height = box[3] - box[1]
    if not height > 0:
        raise UserError(f"{source or char}: the learned strokes of {char_label(char)} have no height")
    k = (top - bottom) / height
    offset = np.array([SIDE_BEARING, bottom]) - k * box[:2]
    placed = [s.transformed(k, offset) for s in strokes]
    box = Glyph.ink_box(placed)
    info = {"source": source, "band": [bottom, top], "side_bearing": SIDE_BEARING, "learned_to_band": k,
            "cewrite_version": __version__, **(meta or {})}
    if settings is not None:
        info["settings"] = asdict(settings)
    return Glyph(char=char, strokes=placed, bbox=box, advance=float(box[2] + SIDE_BEARING), meta=info)


def build_glyph(char: str, path, settings: EncodeSettings = EncodeSettings()) -> Glyph:
    """The glyph of the demo file ``path`` (one process, stroke after stroke): the reference
    that :func:`~cewrite_drake.sweeps.glyphs.encode_glyphs` parallelises."""
    strokes = load_strokes(path)
    demos, meta = glyph_demos(char, strokes)
    return assemble_glyph(char, [encode_stroke(d, settings) for d in demos], source=strokes.source,
                          settings=settings, meta=meta)


def stroke_samples(strokes: StrokeDemos) -> int:
    """The most samples of any stroke (what the encoder's memory grows with)."""
    return max(s.n_samples for s in strokes.strokes)
