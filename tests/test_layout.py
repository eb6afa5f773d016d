"""The text layout against independent oracles: properties over generated texts and libraries."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from cewrite_drake.errors import UserError
from cewrite_drake.learning.layout import layout_text
from glyph_helpers import SIDE, curve, glyph, random_glyph

ALPHABET = "AbgWe"


def _library(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    return {c: random_glyph(c, rng) for c in ALPHABET}


def _words_of(text):
    return [w for line in text.split("\n") for w in line.split(" ") if w]


def _word_width(word, library, height_m, letter_spacing=0.0):
    # Oracle: the sum of the advances and the gaps, in metres.
    return height_m * (sum(library[c].advance for c in word) + letter_spacing * (len(word) - 1))


texts = st.text(alphabet=ALPHABET + "  \n", min_size=1, max_size=40).filter(lambda t: t.strip())


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=texts, seed=st.integers(0, 2**16), height_m=st.floats(0.005, 0.1), width_cap=st.floats(1.5, 30.0),
       letter_spacing=st.floats(0.0, 0.5), word_spacing=st.floats(0.0, 1.0))
def test_layout_properties(text, seed, height_m, width_cap, letter_spacing, word_spacing):
    library = _library(seed)
    width_m = width_cap * height_m
    widest = max(_word_width(w, library, height_m, letter_spacing) for w in _words_of(text))
    try:
        layout = layout_text(text, library, height_m=height_m, width_m=width_m, letter_spacing=letter_spacing,
                             word_spacing=word_spacing, line_spacing=1.5)
    except UserError as e:
        assert widest > width_m, e  # the only refusal of these texts: a word wider than a line
        assert "wider than a line" in str(e)
        return
    assert widest <= width_m * (1 + 1e-12)
    tol = 1e-12 * max(1.0, width_m)
    # Writing order: every drawn character once, in text order, its strokes 0..S-1 in order.
    drawn = [(i, c) for i, c in enumerate(text) if c not in " \n"]
    assert [(g.glyph_index, g.char) for g in layout.glyphs] == drawn
    order = [(s.glyph_index, s.stroke_index) for s in layout.strokes]
    assert order == [(i, k) for i, c in drawn for k in range(library[c].n_strokes)]
    assert all(text[s.glyph_index] == s.char for s in layout.strokes)
    lines = {}
    for g in layout.glyphs:
        # The box from the placed strokes' own points (not from the glyph's bbox).
        points = np.concatenate([layout.strokes[k].x_ref_m for k in g.strokes])
        np.testing.assert_allclose(g.box_m, [*points.min(axis=0), *points.max(axis=0)], atol=1e-12)
        # Every line within the width (and right of the margin).
        assert g.box_m[0] >= -tol and g.box_m[2] <= width_m + tol
        lines.setdefault(g.line, []).append(g)
    # Baselines aligned: one y per line, a line pitch apart, going down.
    for line, members in lines.items():
        ys = {float(g.origin_m[1]) for g in members}
        assert len(ys) == 1
        assert ys.pop() == pytest.approx(-line * 1.5 * height_m, abs=1e-15)
        xs = [g.origin_m[0] for g in members]
        assert xs == sorted(xs)
    assert layout.n_lines >= text.count("\n") + 1
    # Glyph boxes never overlap (interiors), across lines too.
    boxes = np.array([g.box_m for g in layout.glyphs])
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            A, B = boxes[a], boxes[b]
            overlap_x = min(A[2], B[2]) - max(A[0], B[0])
            overlap_y = min(A[3], B[3]) - max(A[1], B[1])
            assert overlap_x <= tol or overlap_y <= tol, (layout.glyphs[a], layout.glyphs[b])
    # The transform round-trips; the weights scale by 1 / scale^2.
    for s in layout.strokes:
        np.testing.assert_allclose(s.to_glyph(s.x_ref_m), s.cost.x_ref, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.Q_m * s.scale**2, s.cost.Q, rtol=1e-12)
        assert s.scale == pytest.approx(height_m)


@settings(max_examples=60, deadline=None)
@given(words=st.lists(st.text(alphabet=ALPHABET, min_size=1, max_size=5), min_size=1, max_size=12),
       seed=st.integers(0, 2**16), width_cap=st.floats(4.0, 20.0))
def test_line_breaks_are_greedy(words, seed, width_cap):
    """A line breaks only where the next word would not fit on it (oracle: the widths added up)."""
    library = _library(seed)
    height_m = 0.01
    width_m = width_cap * height_m
    text = " ".join(words)
    if max(_word_width(w, library, height_m) for w in words) > width_m:
        return
    layout = layout_text(text, library, height_m=height_m, width_m=width_m, word_spacing=0.5)
    # The words of each line, from the layout's glyphs.
    starts = [0]
    for w in words:
        starts.append(starts[-1] + len(w) + 1)
    line_of_word = [next(g.line for g in layout.glyphs if g.glyph_index == s) for s in starts[:-1]]
    assert line_of_word == sorted(line_of_word)
    for k in range(1, len(words)):
        if line_of_word[k] != line_of_word[k - 1]:
            # The previous line's end plus a space plus this word: past the width.
            line = [j for j in range(k) if line_of_word[j] == line_of_word[k - 1]]
            end = sum(_word_width(words[j], library, height_m) for j in line) + 0.5 * height_m * (len(line) - 1)
            assert end + 0.5 * height_m + _word_width(words[k], library, height_m) > width_m - 1e-12


def test_we_closed_form():
    """Two glyphs side by side: origins, boxes and stroke offsets by hand."""
    W = glyph("W", [curve([0.1, 1.0], [0.5, 0.0], 0.0), curve([0.5, 0.0], [0.9, 1.0], 0.0)])
    e = glyph("e", [curve([0.1, 0.3], [0.6, 0.3], 0.2)])
    h = 0.05
    layout = layout_text("We", {"W": W, "e": e}, height_m=h, width_m=1.0)
    assert [g.char for g in layout.glyphs] == ["W", "e"]
    np.testing.assert_allclose(layout.glyphs[0].origin_m, [0.0, 0.0])
    np.testing.assert_allclose(layout.glyphs[1].origin_m, [W.advance * h, 0.0])
    np.testing.assert_allclose(layout.glyphs[0].box_m, [0.1 * h, 0.0, 0.9 * h, h], atol=1e-15)
    assert [(s.char, s.stroke_index) for s in layout.strokes] == [("W", 0), ("W", 1), ("e", 0)]
    np.testing.assert_allclose(layout.strokes[2].x_ref_m[0], [(W.advance + 0.1) * h, 0.3 * h])
    assert W.advance == pytest.approx(0.9 + SIDE)
    assert layout.n_lines == 1


def test_line_break_and_space():
    W = glyph("W", [curve([0.1, 0.0], [0.9, 1.0], 0.1)])
    h = 0.02
    layout = layout_text("WW W\nW", {"W": W}, height_m=h, width_m=2.0 * W.advance * h + 1e-9, word_spacing=0.5)
    assert [(g.glyph_index, g.line) for g in layout.glyphs] == [(0, 0), (1, 0), (3, 1), (5, 2)]
    np.testing.assert_allclose([g.origin_m for g in layout.glyphs],
                               [[0, 0], [W.advance * h, 0], [0, -1.6 * h], [0, -3.2 * h]], atol=1e-15)
    blank = layout_text("W\n\nW", {"W": W}, height_m=h, width_m=1.0)
    assert [g.line for g in blank.glyphs] == [0, 2] and blank.n_lines == 3


@pytest.mark.parametrize("text, kwargs, message", [
    ("", {}, "the text is empty"),
    (" \n ", {}, "the text is empty"),
    ("Wx", {}, "no glyph for 'x' (U+0078)"),
    ("W\tW", {}, "no glyph for '\\t' (U+0009)"),
    ("WWWWWWWWWW", {"width_m": 0.05}, "the word 'WWWWWWWWWW' is"),
    ("W W W W", {"width_m": 0.03, "max_height_m": 0.05}, "taller than the 50.0 mm the paper holds"),
    ("W\nW", {"line_spacing": 0.5}, "the lines would overlap"),
    ("W", {"height_m": 0.0}, "height_m must be a positive"),
    ("W", {"width_m": float("nan")}, "width_m must be a positive"),
    ("W", {"letter_spacing": -0.1}, "letter_spacing must be a non-negative"),
])
def test_bad_input(text, kwargs, message):
    W = glyph("W", [curve([0.1, 0.0], [0.9, 1.0], 0.1)])
    options = {"height_m": 0.02, "width_m": 0.5, **kwargs}
    with pytest.raises(UserError) as e:
        layout_text(text, {"W": W}, **options)
    assert message in str(e.value) and "\n" not in str(e.value)
