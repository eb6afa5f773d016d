"""LASA shapes that read as characters, as glyph demo files (``demo,stroke,x,y``).

Which shape is which character, and how its demos are turned into the character's strokes:

* ``W`` WShape, ``C`` CShape, ``G`` GShape, ``J`` JShape, ``L`` LShape, ``N`` NShape, ``P`` PShape,
  ``S`` Sshape, ``Z`` Zshape: the demos as recorded (each is drawn upright, in writing order).
* ``e``: GShape mirrored top to bottom and run backwards: from the centre out to the right, up
  and round anticlockwise, out at the bottom right (LASA's ``heee`` reads as no "e" in any of
  its 8 rotations and mirrorings).
* ``T``: two strokes of LASA ``Line``: each demo's chord turned onto the stem (top to bottom),
  then onto the bar (left to right), the progress along and the deviation across it kept in
  units of the mean chord.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cewrite_drake.learning.data import load_lasa

#: The characters of the shipped library (``glyphs/``; ``python benchmarks/build_glyphs.py``).
SHIPPED = "WeTCLS"
#: Ten single-stroke glyphs (the parallel encoding benchmark).
BENCH_TEN = "WeCGJLNPSZ"
_AS_RECORDED = {"W": "WShape", "C": "CShape", "G": "GShape", "J": "JShape", "L": "LShape", "N": "NShape",
                "P": "PShape", "S": "Sshape", "Z": "Zshape"}


def along(x: np.ndarray, p0, p1) -> np.ndarray:
    """(D, T, 2) demos ``x`` of a straight stroke moved onto the segment ``p0`` -> ``p1``: each
    demo's own chord onto the segment, the progress along and the deviation across it in units
    of the demos' mean chord length."""
    start, end = x[:, :1, :], x[:, -1:, :]
    chord = end - start
    length = np.linalg.norm(chord, axis=2, keepdims=True)
    u = chord / length
    n = np.concatenate([-u[..., 1:], u[..., :1]], axis=2)
    rel = x - start
    scale = length.mean()
    s, d = (rel * u).sum(axis=2, keepdims=True) / scale, (rel * n).sum(axis=2, keepdims=True) / scale
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    step = p1 - p0
    return p0 + s * step + d * np.array([-step[1], step[0]])


def strokes_of(char: str) -> list[np.ndarray]:
    """The strokes of ``char``, each (7, 1000, 2) in LASA units (about mm)."""
    if char in _AS_RECORDED:
        return [load_lasa(_AS_RECORDED[char]).positions]
    if char == "e":
        return [(load_lasa("GShape").positions * [1.0, -1.0])[:, ::-1]]
    if char == "T":
        line = load_lasa("Line").positions
        return [along(line, [0.0, 40.0], [0.0, 0.0]), along(line, [-18.0, 40.0], [18.0, 40.0])]
    raise KeyError(f"no LASA glyph for {char!r}")


def write_glyph_file(path: Path, strokes: list[np.ndarray]) -> Path:
    """``strokes`` as a ``demo,stroke,x,y`` file (every float as Python writes it back exactly)."""
    rows = ["demo,stroke,x,y"]
    for d in range(strokes[0].shape[0]):
        for k, s in enumerate(strokes):
            rows.extend(f"{d},{k},{float(x)!r},{float(y)!r}" for x, y in s[d])
    path.write_text("\n".join(rows) + "\n")
    return path


def write_glyph_folder(folder: Path, chars: str) -> Path:
    """A folder of one demo file per character of ``chars`` (``W.csv``, ``e.csv``, ...)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for c in chars:
        write_glyph_file(folder / f"{c}.csv", strokes_of(c))
    return folder
