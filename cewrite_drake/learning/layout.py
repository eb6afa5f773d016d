"""A text laid out on paper from a glyph library: baselines, advance widths, spacing, line breaks.

The paper frame P: x right, y up, metres; its origin at the start of the first line's baseline;
lines go down (line k's baseline at y = -k * line pitch). A glyph's frame is its glyph units
(:class:`~cewrite_drake.artifacts.Glyph`: cap height 1, baseline y = 0, origin at x = 0) scaled
by ``scale = height_m / CAP_HEIGHT`` [m per glyph unit] and moved to its origin on its line: a
point ``x`` of a stroke is ``offset_m + scale * x`` on the paper, its weights ``Q / scale**2``
[1/m^2]. Glyphs follow each other by their advance plus ``letter_spacing``; a space is
``word_spacing`` wide; a line breaks at a space before a word that would end past ``width_m``,
and at every ``"\\n"``. Everything is in numpy; nothing here knows a robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..artifacts import CAP_HEIGHT, CostModel, Glyph, char_label
from ..errors import UserError
from ..files import quote
from ..numerics.fields import check_fields, non_negative, positive

#: Spacing defaults, in cap heights: the width of a space, the extra gap between two glyphs of a
#: word (their side bearings already part them), the distance from one baseline to the next.
WORD_SPACING = 0.5
LETTER_SPACING = 0.0
LINE_SPACING = 1.6
#: Slack of the fitting checks [m]: a line that ends this much past the width still fits.
FIT_TOLERANCE_M = 1e-12


@dataclass(frozen=True)
class PlacedStroke:
    """One stroke of a laid-out text, in writing order.

    Attributes:
        char: its glyph's character.
        glyph_index: the position of that character in the text.
        stroke_index: the stroke's index in its glyph (writing order).
        cost: the stroke's learned cost model, glyph units.
        scale: metres per glyph unit (the same for every stroke of a text).
        offset_m: (2,) the glyph's origin on the paper [m]: a point ``x`` of ``cost`` (glyph
            units) is ``offset_m + scale * x`` in the paper frame.
    """

    char: str
    glyph_index: int
    stroke_index: int
    cost: CostModel
    scale: float
    offset_m: np.ndarray

    def to_paper(self, x) -> np.ndarray:
        """(..., 2) glyph-unit points ``x`` in the paper frame [m]."""
        return self.offset_m + self.scale * np.asarray(x, dtype=float)

    def to_glyph(self, p_P) -> np.ndarray:
        """(..., 2) paper points [m] in glyph units (the inverse of :meth:`to_paper`)."""
        return (np.asarray(p_P, dtype=float) - self.offset_m) / self.scale

    @property
    def x_ref_m(self) -> np.ndarray:
        """(T, 2) the stroke's reference in the paper frame [m]."""
        return self.to_paper(self.cost.x_ref)

    @property
    def Q_m(self) -> np.ndarray:
        """(T, 2, 2) the stroke's weights in the paper frame [1/m^2]."""
        return self.cost.Q / self.scale**2


@dataclass(frozen=True)
class PlacedGlyph:
    """One drawn character of a laid-out text.

    Attributes:
        char: the character; glyph_index: its position in the text; line: its line (0: first).
        origin_m: (2,) its origin on the paper [m] (on its line's baseline).
        box_m: (4,) ``(x_min, y_min, x_max, y_max)`` of its ink on the paper [m].
        advance_m: its advance on the paper [m].
        strokes: the indices of its strokes in :attr:`TextLayout.strokes`.
    """

    char: str
    glyph_index: int
    line: int
    origin_m: np.ndarray
    box_m: np.ndarray
    advance_m: float
    strokes: tuple[int, ...]


@dataclass(frozen=True)
class TextLayout:
    """A text on paper (module doc for the frame).

    Attributes:
        text: the text laid out.
        height_m: the cap height on paper [m]; scale: metres per glyph unit.
        width_m: the widest a line may be [m].
        line_pitch_m: the distance from one baseline to the next [m].
        n_lines: how many lines (a blank line counts).
        strokes: every stroke, in writing order (glyph after glyph, each glyph's strokes in order).
        glyphs: every drawn character, in text order.
    """

    text: str
    height_m: float
    width_m: float
    scale: float
    line_pitch_m: float
    n_lines: int
    strokes: list
    glyphs: list

    def baseline_y_m(self, line: int) -> float:
        """The y of line ``line``'s baseline on the paper [m]."""
        return -line * self.line_pitch_m

    @property
    def box_m(self) -> np.ndarray:
        """(4,) the box of all the ink [m]."""
        boxes = np.array([g.box_m for g in self.glyphs])
        return np.concatenate([boxes[:, :2].min(axis=0), boxes[:, 2:].max(axis=0)])


def _check_options(height_m, width_m, max_height_m, word_spacing, letter_spacing, line_spacing) -> None:
    values = {"height_m": height_m, "width_m": width_m, "word_spacing": word_spacing,
              "letter_spacing": letter_spacing, "line_spacing": line_spacing, "max_height_m": max_height_m}
    check_fields(None, {"height_m": positive(), "width_m": positive(), "word_spacing": non_negative(),
                        "letter_spacing": non_negative(), "line_spacing": positive(),
                        "max_height_m": positive(optional=True)}, values=values)


def _lines(text: str) -> list[list[tuple[int, str]]]:
    """The text's paragraphs (split at ``"\\n"``; a ``"\\r"`` right before one is dropped), each a
    list of ``(index in text, character)``."""
    paragraphs, current = [], []
    for i, c in enumerate(text):
        if c == "\n":
            paragraphs.append(current)
            current = []
        elif not (c == "\r" and text[i + 1 : i + 2] == "\n"):
            current.append((i, c))
    paragraphs.append(current)
    return paragraphs


def _words(paragraph) -> list[tuple[int, list[tuple[int, str]]]]:
    """``(spaces before it, its characters)`` of every word of a paragraph."""
    words, spaces, current = [], 0, []
    for i, c in paragraph:
        if c == " ":
            if current:
                words.append((spaces, current))
                current, spaces = [], 0
            spaces += 1
        else:
            current.append((i, c))
    if current:
        words.append((spaces, current))
    return words


def layout_text(text: str, library: dict, *, height_m: float, width_m: float, max_height_m: float | None = None,
                word_spacing: float = WORD_SPACING, letter_spacing: float = LETTER_SPACING,
                line_spacing: float = LINE_SPACING) -> TextLayout:
    """Lay ``text`` out with the glyphs of ``library`` (char -> :class:`Glyph`).

    Args:
        text: the text; ``" "`` is a space, ``"\\n"`` a line break; every other character needs
            a glyph.
        library: char -> Glyph (:func:`~cewrite_drake.artifacts.load_library`).
        height_m: the cap height on paper [m] (the library's glyph units are cap heights).
        width_m: the longest a line may be [m]; a line breaks at a space before the word that
            would end past it.
        max_height_m: the tallest the text's ink may be [m] (None: no limit).
        word_spacing, letter_spacing, line_spacing: in cap heights (module constants).

    Raises:
        UserError: one line: an empty text, a character with no glyph, a word wider than
            ``width_m``, a text taller than ``max_height_m``, lines that would overlap, a bad option.
    """
    _check_options(height_m, width_m, max_height_m, word_spacing, letter_spacing, line_spacing)
    if not isinstance(text, str) or not text.strip():
        raise UserError("the text is empty: there is nothing to write")
    paragraphs = _lines(text)
    missing = [c for p in paragraphs for _, c in p if c != " " and c not in library]
    if missing:
        have = quote(" ".join(sorted(library)), 120) or "none"
        raise UserError(f"no glyph for {char_label(missing[0])} in the library (it has {have})")
    bad = [c for c, g in library.items() if not isinstance(g, Glyph) or g.char != c]
    if bad:
        raise UserError(f"the library's entry {char_label(bad[0])} is not that character's Glyph")
    scale = height_m / CAP_HEIGHT
    pitch = line_spacing * height_m
    placed: list[tuple[int, list[tuple[int, str, float]]]] = []  # (line, [(index, char, x_origin [m])])
    line = 0
    for paragraph in paragraphs:
        row, x_end = [], 0.0
        for spaces, word in _words(paragraph):
            start = x_end + spaces * word_spacing * height_m
            letters, x = [], start
            for n, (i, c) in enumerate(word):
                x += letter_spacing * height_m if n else 0.0
                letters.append((i, c, x))
                x += library[c].advance * scale
            width = x - start
            if width > width_m + FIT_TOLERANCE_M:
                raise UserError(f"the word {quote(repr(''.join(c for _, c in word)), 60)} is {width * 1e3:.1f} mm wide "
                                f"at a cap height of {height_m * 1e3:.3g} mm, wider than a line ({width_m * 1e3:.1f} mm)")
            if x > width_m + FIT_TOLERANCE_M:  # to the start of a line, without the spaces before it
                if row:
                    placed.append((line, row))
                    line += 1
                    row = []
                letters, x = [(i, c, gx - start) for i, c, gx in letters], width
            row.extend(letters)
            x_end = x
        placed.append((line, row))
        line += 1
    n_lines = line
    used = {c for _, row in placed for _, c, _ in row}
    boxes = np.array([library[c].bbox for c in used])
    ink_height = (boxes[:, 3].max() - boxes[:, 1].min()) * scale
    if n_lines > 1 and pitch < ink_height - FIT_TOLERANCE_M:
        raise UserError(f"line_spacing {line_spacing:g} cap heights is less than the height of the glyphs' ink "
                        f"({ink_height / height_m:.3g} cap heights): the lines would overlap")
    strokes, glyphs = [], []
    for line, row in placed:
        y = -line * pitch
        for i, c, x in row:
            g = library[c]
            origin = np.array([x, y])
            first = len(strokes)
            strokes.extend(PlacedStroke(char=c, glyph_index=i, stroke_index=k, cost=cost, scale=scale,
                                        offset_m=origin.copy()) for k, cost in enumerate(g.strokes))
            glyphs.append(PlacedGlyph(char=c, glyph_index=i, line=line, origin_m=origin,
                                      box_m=np.concatenate([origin, origin]) + scale * g.bbox,
                                      advance_m=g.advance * scale, strokes=tuple(range(first, len(strokes)))))
    layout = TextLayout(text=text, height_m=float(height_m), width_m=float(width_m), scale=scale, line_pitch_m=pitch,
                        n_lines=n_lines, strokes=strokes, glyphs=glyphs)
    if max_height_m is not None:
        box = layout.box_m
        if box[3] - box[1] > max_height_m + FIT_TOLERANCE_M:
            raise UserError(f"the text takes {n_lines} line{'s' * (n_lines != 1)}, {(box[3] - box[1]) * 1e3:.1f} mm tall "
                            f"at a cap height of {height_m * 1e3:.3g} mm, taller than the {max_height_m * 1e3:.1f} mm "
                            "the paper holds")
    return layout
