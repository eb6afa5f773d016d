"""``cewrite write``: a text written in one run through the command line (a short text of small
glyphs), its outputs under the output contract, and its bad input refused with one line, exit
status 2 and nothing written (oracle: a snapshot of the folder before and after)."""

import json

import numpy as np
import pytest

from cewrite_drake.artifacts import library_index_text, shipped_library
from cewrite_drake.cli import main
from cewrite_drake.files import MARKER
from cewrite_drake.learning.layout import layout_text
from cewrite_drake.robots.kuka.config import KukaRobot
from cewrite_drake.robots.kuka.text import plan_text
from cewrite_drake.simulation.metrics import SCHEMA
from conftest import one_error_line, snapshot
from glyph_helpers import curve, glyph, random_glyph

#: Small strokes written fast, short transits: a text of two glyphs in about 2 s simulated.
FAST = ["--set", "robot.pen_up.writing_speed_m_per_s=0.05", "--set", "robot.pen_up.lift_s=0.1",
        "--set", "robot.pen_up.settle_s=0.15", "--set", "robot.pen_up.lift_height_m=0.004"]


def small_library(folder):
    """A library of "a" (one stroke) and "b" (two strokes) in glyph units (cap height 1)."""
    glyphs = {"a": glyph("a", [curve([0.1, 0.0], [0.5, 0.6], 0.15)]),
              "b": glyph("b", [curve([0.1, 0.0], [0.1, 1.0], 0.05), curve([0.1, 0.5], [0.5, 0.1], 0.2)])}
    folder.mkdir()
    for g in glyphs.values():
        g.save(folder / f"U+{ord(g.char):04X}.npz")
    (folder / "index.json").write_text(library_index_text(glyphs))
    return folder


@pytest.fixture
def lib(workdir):
    return small_library(workdir / "lib")


def test_write_a_short_text_in_one_run(workdir, lib, capsys):
    assert main(["write", "ab", "--glyphs", "lib", "--height-m", "0.01", "--scenario", "s.yaml", "--out", "runs/ab",
                 *FAST]) == 0
    out = workdir / "runs" / "ab"
    files = snapshot(out)
    assert MARKER in files and {"metrics.json", "trace.npz", "scenario.yaml", "diagram.dot", "trace.png"} <= set(files)
    m = json.loads((out / "metrics.json").read_text())
    assert m == json.loads(capsys.readouterr().out)
    assert set(m) <= set(SCHEMA)
    assert m["text"] == "ab" and [s["char"] for s in m["text_strokes"]] == ["a", "b", "b"]
    assert [g["char"] for g in m["text_glyphs"]] == ["a", "b"] and len(m["text_transits"]) == 2
    assert m["text_transit_ink_length_mm"] < 0.01 and m["text_touchdown_force_ratio_max"] < 2.0
    assert m["text_glyph_coverage_min"] > 0.95 and m["text_glyph_box_overlap_mm"] == 0.0
    trace = np.load(out / "trace.npz")
    assert trace["writing"].sum() < len(trace["time"])  # the transits are no writing time


@pytest.mark.parametrize("argv, message", [
    (["write", "aX"], "X"),  # a character with no glyph
    (["write", ""], "empty"),
    (["write", "ab", "--height-m", "2"], "wider than a line"),  # a text too large for the paper
    (["write", "ab", "--height-m", "0.3", "--width-m", "5"], "out of the arm's reach"),  # or for the arm
    (["write", "ab", "--robot", "allegro"], "does not write texts"),
    (["write", "ab", "--robot", "nao"], "is no robot"),
    (["write", "ab", "--height-m", "-1"], "--height-m"),
    (["write", "ab", "--scenario", "allegro_write_e"], "allegro, not the kuka"),
    (["write", "ab", "--set", "robot.pen_up.guard_height_m=0.01"], "guard_height_m"),
])
def test_bad_input_is_one_line_and_writes_nothing(workdir, lib, capsys, argv, message):
    argv = argv + ([] if "--scenario" in argv else ["--scenario", "s.yaml"])
    before = snapshot(workdir)
    assert main([*argv, "--glyphs", "lib", "--out", "runs/bad"]) == 2
    assert message in one_error_line(capsys)
    assert snapshot(workdir) == before


def test_a_push_after_the_text_is_refused_with_the_fix(workdir, lib, capsys):
    before = snapshot(workdir)
    assert main(["write", "a", "--glyphs", "lib", "--height-m", "0.01", "--scenario", "kuka_write_G_lqg",
                 "--out", "runs/a"]) == 2
    assert "perturbations=[]" in one_error_line(capsys)
    assert snapshot(workdir) == before


def test_plans_of_generated_texts_keep_their_strokes_and_lifts():
    # A property over layouts of random multi-stroke glyphs (the glyph layout itself): one stroke
    # segment per placed stroke in writing order, a transit between each two, strictly increasing
    # times, the pen planned down exactly on the strokes (the letter's pen-up intervals are the
    # transits), every stroke's reference at its layout points.
    rng = np.random.default_rng(3)
    section = KukaRobot(tool_model="point_mass")
    for _ in range(4):
        chars = "".join(rng.choice(list("abcd"), size=int(rng.integers(1, 4))))
        library = {c: random_glyph(c, rng) for c in "abcd"}
        layout = layout_text(chars, library, height_m=0.02, width_m=0.3)
        plan = plan_text(section, layout, settle_s=0.2, text=chars)
        strokes = [s for s in plan.segments if s.kind == "stroke"]
        assert [(s.glyph_index, s.stroke_index) for s in strokes] == [(p.glyph_index, p.stroke_index)
                                                                        for p in layout.strokes]
        assert len(plan.segments) == 2 * len(strokes) - 1 and np.all(np.diff(plan.t) > 0)
        down = plan.letter.pen_down(plan.t)
        on_strokes = np.zeros(len(plan.t), bool)
        for s in strokes:
            on_strokes |= (plan.t >= s.t0) & (plan.t <= s.t1)
        np.testing.assert_array_equal(down, on_strokes)
        np.testing.assert_array_equal(plan.phase[on_strokes], 1.0)
        assert np.all(plan.phase[~on_strokes] < 1.0)


def test_the_shipped_glyphs_are_the_default_and_a_missing_one_is_named(workdir, capsys):
    before = snapshot(workdir)
    assert main(["write", "We?", "--scenario", "s.yaml", "--out", "runs/x"]) == 2
    assert "?" in one_error_line(capsys)
    assert snapshot(workdir) == before
    layout = layout_text("We", shipped_library(), height_m=0.05, width_m=0.3)
    plan = plan_text(KukaRobot(tool_model="point_mass"), layout, settle_s=0.5, text="We")
    assert [s.char for s in plan.segments] == ["W", "e", "e"] and plan.segments[1].kind == "transit"
