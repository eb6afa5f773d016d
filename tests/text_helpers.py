"""Texts for the tests of the KUKA's text plan: a stand-in layout shaped as the glyph layout's
``TextLayout`` (its ``strokes``: ``char``, ``glyph_index``, ``stroke_index``, ``cost``, ``scale``,
``offset_m``; its ``glyphs``: ``char``, ``glyph_index``, ``line``, ``box_m``), built from single-stroke cost models
side by side, so that the plan is tested on layouts the tests generate themselves."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Placed:
    char: str
    glyph_index: int
    stroke_index: int
    cost: object
    scale: float
    offset_m: np.ndarray


@dataclass(frozen=True)
class Box:
    char: str
    glyph_index: int
    line: int
    box_m: tuple


@dataclass(frozen=True)
class Layout:
    strokes: list
    glyphs: list


def side_by_side(glyphs, *, height_m: float, gap_m: float = 0.005) -> Layout:
    """``glyphs`` a list of (char, [CostModel, ...]) (each glyph's strokes in one frame) placed on
    one line: each glyph scaled so that its strokes' box is ``height_m`` tall, its box's bottom on
    the baseline y = 0, ``gap_m`` between the boxes [m]."""
    strokes, boxes, x = [], [], 0.0
    for g, (char, costs) in enumerate(glyphs):
        pts = np.concatenate([np.asarray(c.x_ref, dtype=float) for c in costs])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        scale = height_m / (hi[1] - lo[1])
        offset = np.array([x, 0.0]) - scale * lo
        for k, c in enumerate(costs):
            strokes.append(Placed(char, g, k, c, float(scale), offset))
        width = scale * (hi[0] - lo[0])
        boxes.append(Box(char, g, 0, (x, 0.0, x + width, height_m)))
        x += width + gap_m
    return Layout(strokes, boxes)
