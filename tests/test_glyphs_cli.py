"""``cewrite glyphs``: bad input is one error line and exit 2 with nothing written; the output contract."""

import numpy as np
import pytest

from cewrite_drake.artifacts import LIBRARY_INDEX, load_library, shipped_library
from cewrite_drake.cli import main
from cewrite_drake.files import MARKER, read_manifest
from conftest import one_error_line, snapshot

FAST = ["--iterations", "2", "--samples", "4", "--quiet"]


def _write(path, strokes):
    rows = ["demo,stroke,x,y"]
    for d in range(strokes[0].shape[0]):
        for k, s in enumerate(strokes):
            rows += [f"{d},{k},{x!r},{y!r}" for x, y in s[d].tolist()]
    path.write_text("\n".join(rows) + "\n")
    return path


def _folder(root, rng):
    src = root / "src"
    src.mkdir()
    t = np.linspace(0, 1, 20)[:, None]
    wave = np.stack([np.hstack([t, 0.3 * np.sin(6 * t)]) + 0.01 * rng.normal(size=(20, 2)) for _ in range(3)])
    stem = np.stack([np.hstack([0 * t + 0.01 * d, 1 - t]) for d in range(3)])
    bar = np.stack([np.hstack([t - 0.5, 1 + 0 * t + 0.01 * d]) for d in range(3)])
    _write(src / "W.csv", [wave])
    _write(src / "T.csv", [stem, bar])
    _write(src / "U+0065.csv", [wave[:, ::-1]])
    return src


def test_glyphs_writes_a_library(tmp_path, rng, capsys):
    src = _folder(tmp_path, rng)
    out = tmp_path / "lib"
    assert main(["glyphs", "--from", str(src), "--out", str(out), "--workers", "1", *FAST]) == 0
    printed = capsys.readouterr().out
    assert "wrote 3 glyphs (4 strokes, encoded in this process)" in printed
    lib = load_library(out)
    assert sorted(lib) == ["T", "W", "e"] and lib["T"].n_strokes == 2
    assert read_manifest(out)["kind"] == "glyphs"
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, LIBRARY_INDEX, "U+0054.npz", "U+0057.npz",
                                                            "U+0065.npz"])
    first = snapshot(out)
    # The same inputs and seed: the same bytes; the folder is replaced (its manifest vouches for it).
    assert main(["glyphs", "--from", str(src), "--out", str(out), "--workers", "1", *FAST]) == 0
    assert snapshot(out) == first


@pytest.mark.slow
def test_two_workers_give_the_same_bytes(tmp_path, rng):
    src = _folder(tmp_path, rng)
    assert main(["glyphs", "--from", str(src), "--out", str(tmp_path / "one"), "--workers", "1", *FAST]) == 0
    assert main(["glyphs", "--from", str(src), "--out", str(tmp_path / "two"), "--workers", "2", *FAST]) == 0
    assert snapshot(tmp_path / "one") == snapshot(tmp_path / "two")


def _interleaved(src):
    text = (src / "T.csv").read_text().splitlines()
    (src / "T.csv").write_text("\n".join(text[:5] + text[25:30] + text[5:25] + text[30:]) + "\n")
    return "T.csv:11: demo 0 stroke 0 comes back after another stroke"


def _one_demo(src):
    lines = (src / "T.csv").read_text().splitlines()
    (src / "T.csv").write_text("\n".join(l for l in lines if not l.startswith(("1,1,", "2,1,"))) + "\n")
    return "T.csv: stroke 1 has 1 demo (demo 0)"


@pytest.mark.parametrize("make, extra, message", [
    (lambda src: "no such", ["--from", "{root}/nope"], "not a folder of glyph demo files"),
    (lambda src: (src / "WW.csv").write_text("") or "named by its one character", [], None),
    (lambda src: (src / "notes.txt").write_text("") or "not a glyph demo file", [], None),
    (_interleaved, [], None),
    (_one_demo, [], None),
    (lambda src: "is inside --from", ["--out", "{root}/src/lib"], None),
    (lambda src: "--workers must be from 1", ["--workers", "0"], None),
    (lambda src: "iterations must be a non-negative integer", ["--iterations", "-1"], None),
    (lambda src: (src / "U+0057.csv").write_text("") or "are both the glyph 'W' (U+0057)", [], None),
])
def test_bad_input_is_one_line_and_nothing_written(tmp_path, rng, capsys, make, extra, message):
    src = _folder(tmp_path, rng)
    expected = make(src) if message is None else message
    before = snapshot(tmp_path)
    argv = ["glyphs", "--from", str(src), "--out", str(tmp_path / "lib"), *FAST]
    argv += [a.format(root=tmp_path) for a in extra]
    assert main(argv) == 2
    err = one_error_line(capsys)
    assert expected in err, err
    assert snapshot(tmp_path) == before


def test_a_foreign_out_folder_needs_force(tmp_path, rng, capsys):
    src = _folder(tmp_path, rng)
    out = tmp_path / "lib"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    assert main(["glyphs", "--from", str(src), "--out", str(out), *FAST]) == 2
    assert "is not a cewrite output" in one_error_line(capsys) and (out / "mine.txt").exists()
    assert main(["glyphs", "--from", str(src), "--out", str(out), "--force", *FAST]) == 0
    assert not (out / "mine.txt").exists() and sorted(load_library(out)) == ["T", "W", "e"]


def test_shipped_library():
    lib = shipped_library()
    assert {"W", "e", "T"} <= set(lib) and lib["T"].n_strokes == 2
    # One cap height: capitals span 0..1, "e" sits at the x-height, all on the baseline.
    for c, g in lib.items():
        assert g.bbox[1] == pytest.approx(0.0, abs=1e-12)
        assert g.bbox[3] == pytest.approx(0.6 if c == "e" else 1.0, abs=1e-12)
