"""Glyphs without encoding for tests: strokes of given polylines with smooth weights along them."""

import numpy as np

from cewrite_drake.artifacts import Glyph
from conftest import cost_model

SIDE = 0.1


def curve(p0, p1, bump: float, T: int = 24) -> np.ndarray:
    """(T, 2) a curve from ``p0`` to ``p1`` bulging sideways by ``bump`` (glyph units)."""
    s = np.linspace(0.0, 1.0, T)[:, None]
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    d = p1 - p0
    normal = np.array([-d[1], d[0]]) / max(np.hypot(*d), 1e-12)
    return p0 + s * d + bump * np.sin(np.pi * s) * normal


def glyph(char: str, strokes, *, side: float = SIDE, meta=None) -> Glyph:
    """The Glyph of ``strokes`` ((T, 2) polylines in glyph units, x >= 0): advance = ink's right + ``side``."""
    costs = []
    for x in strokes:
        x = np.asarray(x, dtype=float)
        T = len(x)
        q = np.stack([np.full(T, 0.5), 2.0 + np.sin(np.linspace(0, 3, T))], axis=1)
        costs.append(cost_model(x, q, demos=np.stack([x, x + 0.01]), meta={"source": f"test:{char}"}))
    box = Glyph.ink_box(costs)
    return Glyph(char=char, strokes=costs, bbox=box, advance=float(box[2] + side), meta=dict(meta or {}))


def random_glyph(char: str, rng: np.random.Generator, *, n_strokes: int | None = None) -> Glyph:
    """A glyph of 1-3 random curves in a random box (width 0.2-1.5, from a descender at -0.4 up to 1)."""
    n = int(rng.integers(1, 4)) if n_strokes is None else n_strokes
    width = rng.uniform(0.2, 1.5)
    bottom = rng.choice([0.0, -0.4])
    top = rng.uniform(0.4, 1.0)
    strokes = []
    for _ in range(n):
        p0 = [SIDE + rng.uniform(0, width), rng.uniform(bottom, top)]
        p1 = [SIDE + rng.uniform(0, width), rng.uniform(bottom, top)]
        if np.hypot(p1[0] - p0[0], p1[1] - p0[1]) < 0.05:
            p1 = [p0[0] + 0.1, p0[1]]
        strokes.append(curve(p0, p1, rng.uniform(-0.2, 0.2)))
    x_min = min(x[:, 0].min() for x in strokes)
    return glyph(char, [x + [SIDE - x_min, 0.0] for x in strokes])
