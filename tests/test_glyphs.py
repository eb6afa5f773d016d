"""Multi-stroke demo files, the glyph artifact and the glyph library (no encoding here but one short one)."""

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cewrite_drake.artifacts import (
    CAP_HEIGHT, LIBRARY_INDEX, CostModel, Glyph, atomic_savez, char_of_file_stem, glyph_file_stem,
    library_index_text, load_library,
)
from cewrite_drake.errors import UserError
from cewrite_drake.learning.data import MIN_SAMPLES, load_demo_file, load_strokes
from cewrite_drake.learning.encode import EncodeSettings
from cewrite_drake.learning.glyphs import (
    DESCENDER, SIDE_BEARING, X_HEIGHT, build_glyph, glyph_band, glyph_files, glyph_frame,
)
from glyph_helpers import curve, glyph


def _csv(path, rows, header="demo,stroke,x,y"):
    path.write_text("\n".join([header, *(",".join(map(repr, r)) for r in rows)]) + "\n")
    return path


def _rows(strokes):
    """Rows of ``strokes`` (list over strokes of (D, T, 2) arrays), demo after demo, strokes in order."""
    D = strokes[0].shape[0]
    return [(d, k, float(x), float(y)) for d in range(D) for k, s in enumerate(strokes) for x, y in s[d]]


def _stroke(rng, D=3, T=12, shift=(0.0, 0.0)):
    base = np.cumsum(rng.normal(size=(T, 2)), axis=0) + shift
    return base + 0.1 * rng.normal(size=(D, T, 2))


# ----------------------------------------------------------------------------------- reader


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n_strokes=st.integers(1, 4), D=st.integers(2, 5))
def test_multi_stroke_round_trip(tmp_path_factory, seed, n_strokes, D):
    """What is written (repr floats) is read back exactly, stroke by stroke, demos by id."""
    rng = np.random.default_rng(seed)
    strokes = [_stroke(rng, D=D, T=int(rng.integers(MIN_SAMPLES, 30))) for _ in range(n_strokes)]
    path = _csv(tmp_path_factory.mktemp("rt") / "g.csv", _rows(strokes))
    read = load_strokes(path)
    assert read.n_strokes == n_strokes
    for s, expected in zip(read.strokes, strokes):
        np.testing.assert_array_equal(s.positions, expected)
        assert s.indices == tuple(range(D))


def test_one_stroke_formats_agree(tmp_path, rng):
    x = _stroke(rng)
    old = tmp_path / "old.csv"
    old.write_text("demo,x,y\n" + "".join(f"{d},{a!r},{b!r}\n" for d in range(3) for a, b in x[d].tolist()))
    new = _csv(tmp_path / "new.csv", _rows([x]))
    np.testing.assert_array_equal(load_demo_file(old).positions, x)
    np.testing.assert_array_equal(load_demo_file(new).positions, x)
    np.testing.assert_array_equal(load_strokes(old).strokes[0].positions, x)
    np.save(tmp_path / "x.npy", x)
    np.testing.assert_array_equal(load_strokes(tmp_path / "x.npy").strokes[0].positions, x)


def test_strokes_of_different_lengths_are_resampled_per_stroke(tmp_path, rng):
    a, b = _stroke(rng, T=12), _stroke(rng, T=20)
    rows = _rows([a, b])
    rows = [r for r in rows if not (r[0] == 1 and r[1] == 1 and r[2] == b[1, -1, 0])]  # demo 1's stroke 1: 19 samples
    read = load_strokes(_csv(tmp_path / "g.csv", rows))
    assert read.strokes[0].n_samples == 12 and read.strokes[1].n_samples == 20
    # Demo 1 of stroke 1 is resampled from 19 to 20 samples: its ends stay.
    np.testing.assert_array_equal(read.strokes[1].positions[1, [0, -1]], b[1, [0, -2]])


def _bad(tmp_path, rng, case):
    a, b = _stroke(rng), _stroke(rng)
    rows = _rows([a, b])
    if case == "interleaved strokes":  # demo 0: stroke 0, stroke 1, stroke 0 again
        rows = rows[:30] + rows[5:6] + rows[30:]
    elif case == "interleaved demos":  # demo 1's rows, then demo 0 comes back
        rows = [r for r in rows if r[0] != 0 or r[1] == 0] + [r for r in rows if r[0] == 0 and r[1] == 1]
    elif case == "stroke out of order":
        rows = [(d, 1 - k, x, y) for d, k, x, y in rows]
    elif case == "one demo in a stroke":
        rows = rows[:24] + [(0, 2, 0.0, float(i)) for i in range(12)] + rows[24:]  # demo 0 alone has a stroke 2
    elif case == "missing stroke":
        rows = [r for r in rows if not (r[0] == 2 and r[1] == 1)]
    elif case == "short stroke":
        rows = [r for r in rows if not (r[0] == 1 and r[1] == 1)] + [(1, 1, 0.0, float(i)) for i in range(3)]
        rows = sorted(rows, key=lambda r: (r[0], r[1]))
    elif case == "negative id":
        rows = [(-1 if d == 0 else d, k, x, y) for d, k, x, y in rows]
    elif case == "not numbers":
        rows = rows[:3] + [("zero", 0, 1.0, 2.0)] + rows[3:]
    elif case == "columns":
        rows = rows[:3] + [(0, 0, 1.0)] + rows[3:]
    elif case == "still stroke":
        rows = [(d, k, 1.0, 2.0) if k == 1 else (d, k, x, y) for d, k, x, y in rows]
    return _csv(tmp_path / "bad.csv", rows)


@pytest.mark.parametrize("case, message", [
    ("interleaved strokes", "demo 0 stroke 0 comes back after another stroke"),
    ("interleaved demos", "demo 0 comes back after demo 2"),
    ("stroke out of order", "has stroke 1 where stroke 0 belongs"),
    ("one demo in a stroke", "stroke 2 has 1 demo (demo 0); every stroke needs at least 2"),
    ("missing stroke", "demo 2 has no stroke 1"),
    ("short stroke", "demo 1 stroke 1 has 3 samples, fewer than 10"),
    ("negative id", "demo and stroke are integers from 0"),
    ("not numbers", "not numbers"),
    ("columns", "expected 4 columns"),
    ("still stroke", "stroke 1: the demonstrations do not move"),
])
def test_bad_multi_stroke_files(tmp_path, rng, case, message):
    path = _bad(tmp_path, rng, case)
    with pytest.raises(UserError) as e:
        load_strokes(path)
    assert message in str(e.value) and str(path) in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_encode_refuses_several_strokes(tmp_path, rng):
    path = _csv(tmp_path / "T.csv", _rows([_stroke(rng), _stroke(rng)]))
    with pytest.raises(UserError, match="holds 2 strokes"):
        load_demo_file(path)


def test_cli_encode_of_a_bad_stroke_file_is_one_error_line(tmp_path, rng, capsys):
    from cewrite_drake.cli import main

    path = _bad(tmp_path, rng, "one demo in a stroke")
    out = tmp_path / "c.npz"
    assert main(["encode", "--demo-file", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "stroke 2" in err and str(path) in err
    assert not out.exists()


# ----------------------------------------------------------------------------------- names and bands


@pytest.mark.parametrize("stem, char", [("W", "W"), ("e", "e"), ("U+002F", "/"), ("U+0077", "w"), ("u+00e9", None),
                                        ("U+00e9", "é"), ("U+1F600", "\U0001F600"), ("WW", None), ("U+D800", None),
                                        ("U+110000", None), ("", None)])
def test_file_name_rule(stem, char):
    assert char_of_file_stem(stem) == char
    if char is not None:
        assert char_of_file_stem(glyph_file_stem(char)) == char


def test_bands():
    assert glyph_band("W") == (0.0, CAP_HEIGHT) and glyph_band("7") == (0.0, CAP_HEIGHT)
    assert glyph_band("e") == (0.0, X_HEIGHT) and glyph_band("g") == (DESCENDER, X_HEIGHT)
    assert glyph_band("l") == (0.0, 1.0)


def test_glyph_frame_maps_the_mean_box_into_the_band(tmp_path, rng):
    a, b = _stroke(rng, shift=(5, 5)), _stroke(rng, shift=(-3, 0))
    strokes = load_strokes(_csv(tmp_path / "g.csv", _rows([a, b])))
    scale, offset = glyph_frame("g", strokes)
    means = np.concatenate([a.mean(axis=0), b.mean(axis=0)]) * scale + offset
    np.testing.assert_allclose(means.min(axis=0), [SIDE_BEARING, DESCENDER], atol=1e-12)
    assert means[:, 1].max() == pytest.approx(X_HEIGHT)


def test_glyph_too_wide_for_its_band(tmp_path):
    t = np.linspace(0, 1, 20)
    x = np.stack([np.stack([100 * t, 0.01 * np.sin(6 * t) + 0.001 * d], axis=1) for d in range(3)])
    path = _csv(tmp_path / "U+002D.csv", _rows([x]))
    with pytest.raises(UserError, match="wider than 4"):
        glyph_frame("-", load_strokes(path))


def test_glyph_files(tmp_path, rng):
    for name in ("W.csv", "U+002F.csv", ".hidden.csv", "e.npy"):
        (tmp_path / name).write_text("")
    assert glyph_files(tmp_path) == {"/": tmp_path / "U+002F.csv", "W": tmp_path / "W.csv", "e": tmp_path / "e.npy"}
    (tmp_path / "U+0057.csv").write_text("")
    with pytest.raises(UserError, match="are both the glyph 'W'"):
        glyph_files(tmp_path)
    for bad, message in (("notes.txt", "not a glyph demo file"), ("WW.csv", "named by its one character"),
                         ("U+0020.csv", "white space")):
        folder = tmp_path / bad.replace(".", "_")
        folder.mkdir()
        (folder / bad).write_text("")
        with pytest.raises(UserError, match=message):
            glyph_files(folder)
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="holds no glyph demo file"):
        glyph_files(tmp_path / "empty")


def test_build_glyph_of_two_strokes(tmp_path, rng):
    """A short encoding of a 2-stroke glyph: one frame, the box in the band, the order kept."""
    t = np.linspace(0, 1, 40)[:, None]
    stem = np.stack([np.hstack([0 * t + 0.02 * d, 10 - 10 * t]) for d in range(4)])    # down
    bar = np.stack([np.hstack([-4 + 8 * t, 10 + 0 * t + 0.02 * d]) for d in range(4)])  # across the top
    g = build_glyph("T", _csv(tmp_path / "T.csv", _rows([stem, bar])), EncodeSettings(iterations=3, samples=8))
    assert g.n_strokes == 2
    np.testing.assert_allclose(g.bbox[[0, 1, 3]], [SIDE_BEARING, 0.0, CAP_HEIGHT], atol=1e-12)
    assert g.advance == pytest.approx(g.bbox[2] + SIDE_BEARING)
    # The stem starts at the top in the middle of the bar, the bar is at the top: placement kept.
    s0, s1 = g.strokes[0].x_ref, g.strokes[1].x_ref
    assert s0[0, 1] > 0.95 and s0[-1, 1] < 0.05 and abs(s1[:, 1].mean() - 1.0) < 0.05
    assert abs(s0[:, 0].mean() - s1[:, 0].mean()) < 0.05 and s1[0, 0] < s1[-1, 0]


# ----------------------------------------------------------------------------------- artifact


def _W():
    return glyph("W", [curve([0.1, 1.0], [0.5, 0.0], 0.05), curve([0.5, 0.0], [0.9, 1.0], -0.05)], meta={"a": 1})


def test_glyph_round_trip(tmp_path):
    g = _W()
    path = g.save(tmp_path / "W.npz")
    back = Glyph.load(path)
    assert back.char == "W" and back.n_strokes == 2 and back.meta == {"a": 1} and back.advance == g.advance
    np.testing.assert_array_equal(back.bbox, g.bbox)
    for a, b in zip(back.strokes, g.strokes):
        for name in ("t", "x_ref", "Q", "q_local", "demos", "phi_local"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert g.save(tmp_path / "again.npz").read_bytes() == path.read_bytes()


def test_cost_model_transformed(arc_cost):
    c = arc_cost()
    moved = c.transformed(0.5, [3.0, -1.0])
    np.testing.assert_allclose(moved.x_ref, 0.5 * c.x_ref + [3.0, -1.0])
    np.testing.assert_allclose(moved.Q, c.Q * 4.0)
    # The cost of a deviation is the same in both units: (d/2)^T (4 Q) (d/2) = d^T Q d.
    d = np.array([0.3, -0.7])
    assert d @ c.Q[5] @ d == pytest.approx((0.5 * d) @ moved.Q[5] @ (0.5 * d))


@pytest.mark.parametrize("change, message", [
    (lambda a: a.update(format_version=np.array(2)), "format version 2 is newer"),
    (lambda a: a.update(kind=np.array("cost_model")), "expected a glyph artifact, got a cost_model artifact"),
    (lambda a: a.update(char=np.array("WW")), "a glyph is one character"),
    (lambda a: a.update(char=np.array(" ")), "white space"),
    (lambda a: a.update(bbox=np.array([0.1, 0.0, 0.9, 2.0])), "is not the box of its strokes"),
    (lambda a: a.update(advance=np.array(0.5)), "must lie within 0 <= x <= advance"),
    (lambda a: a.update(n_strokes=np.array(3)), "lacks 'stroke2.t'"),
    (lambda a: a.update(n_strokes=np.array(1)), "holds 'stroke1.Q' beyond its 1 stroke"),
    (lambda a: a.update({"stroke1.Q": a["stroke1.Q"] * -1}), "stroke 1: 'Q' is not positive definite"),
    (lambda a: a.pop("stroke0.x_ref"), "lacks 'stroke0.x_ref'"),
    (lambda a: a.update({"stroke0.meta": np.array("[1]")}), "'stroke0.meta' must be a JSON object"),
])
def test_glyph_validated_on_load(tmp_path, change, message):
    path = _W().save(tmp_path / "W.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    atomic_savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(UserError) as e:
        Glyph.load(tmp_path / "bad.npz")
    assert message in str(e.value) and "bad.npz" in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_a_cost_model_is_not_a_glyph(tmp_path, arc_cost):
    arc_cost().save(tmp_path / "c.npz")
    with pytest.raises(UserError, match="expected a glyph artifact"):
        Glyph.load(tmp_path / "c.npz")
    with pytest.raises(UserError, match="expected a cost_model artifact"):
        CostModel.load(_W().save(tmp_path / "W.npz"))


# ----------------------------------------------------------------------------------- library


def _library(folder):
    glyphs = {"W": _W(), "e": glyph("e", [curve([0.1, 0.3], [0.6, 0.3], 0.2)])}
    folder.mkdir()
    for c, g in glyphs.items():
        g.save(folder / f"{glyph_file_stem(c)}.npz")
    (folder / LIBRARY_INDEX).write_text(library_index_text(glyphs))
    return glyphs


def test_library_round_trip(tmp_path):
    glyphs = _library(tmp_path / "lib")
    lib = load_library(tmp_path / "lib")
    assert list(lib) == ["W", "e"] and all(lib[c].advance == glyphs[c].advance for c in lib)
    assert list(load_library(tmp_path / "lib" / LIBRARY_INDEX)) == ["W", "e"]


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(format_version=2), "format version 2 is newer"),
    (lambda d: d.update(kind="sweep"), "not a glyph library index"),
    (lambda d: d.update(cap_height=2.0), "cap_height must be 1"),
    (lambda d: d.update(glyphs=[]), "'glyphs' must be a non-empty list"),
    (lambda d: d["glyphs"].append(dict(d["glyphs"][0])), "is listed twice"),
    (lambda d: d["glyphs"][0].update(file="../W.npz"), "must be a .npz file name"),
    (lambda d: d["glyphs"][0].update(char="M"), "holds the glyph 'W' (U+0057), the index says 'M' (U+004D)"),
    (lambda d: d["glyphs"][1].update(file="missing.npz"), "artifact not found"),
])
def test_bad_library(tmp_path, change, message):
    _library(tmp_path / "lib")
    index = tmp_path / "lib" / LIBRARY_INDEX
    data = json.loads(index.read_text())
    change(data)
    index.write_text(json.dumps(data))
    with pytest.raises(UserError) as e:
        load_library(tmp_path / "lib")
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_not_a_library(tmp_path):
    with pytest.raises(UserError, match="glyph library not found"):
        load_library(tmp_path / "nope")
    with pytest.raises(UserError, match="has no index.json"):
        load_library(tmp_path)
    (tmp_path / LIBRARY_INDEX).write_text("{")
    with pytest.raises(UserError, match="unreadable glyph library index"):
        load_library(tmp_path)
