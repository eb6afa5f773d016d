"""The KUKA's text plan and its pen-up phase: strokes placed as the layout says, transits whose
height the pen follows in the air without touching the paper, a pen-down under the force
regulator, metrics per stroke and glyph (short runs; the stand-in layout of ``text_helpers``)."""

import numpy as np
import pytest

from cewrite_drake.robots.base import truth_paths
from cewrite_drake.robots.kuka.config import KukaPenUp, KukaRobot
from cewrite_drake.robots.kuka.controller import reference_trajectory
from cewrite_drake.robots.kuka.model import make_controller_plant, start_posture
from cewrite_drake.robots.kuka.plan import SURFACE_Z
from cewrite_drake.robots.kuka.systems import ImpedanceController
from cewrite_drake.robots.kuka.text import DESCENT_DEPTH_M, plan_text
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.metrics import contour_metrics, strokes_contour_metrics
from cewrite_drake.simulation.scenario import Checks, Recording, Timing, WritingScenario
from cewrite_drake.simulation.text import run_text, text_metrics, text_run
from cewrite_drake.learning.letters import LetterSource

from conftest import cost_model
from text_helpers import side_by_side


def arc(T=60, radius=10.0, turn=2.5, start=0.0):
    """A single-stroke cost model: a circular arc (demo units), constant local weights."""
    a = start + np.linspace(0.0, turn, T)
    x = radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    return cost_model(x, np.tile([0.3, 1.0], (T, 1)), meta={"source": "arc"})


#: A fast writer: small strokes written quickly, short transits (a few simulated seconds in all).
FAST = KukaPenUp(writing_speed_m_per_s=0.05, lift_height_m=0.004, transit_speed_m_per_s=0.1, lift_s=0.1,
                 settle_s=0.15)


def robot(**kw) -> KukaRobot:
    section = KukaRobot(tool_model="point_mass", controller_period=0.002, estimator="kalman", pen_up=FAST, **kw)
    section.validate()
    return section


def test_plan_places_strokes_as_the_layout_and_lifts_between_them():
    # A property over generated layouts: every stroke's world reference is the layout's paper
    # points turned onto the table (p_W = center + R (p - c), computed here from the layout's
    # numbers), the strokes alternate with transits that start and end at the strokes' ends,
    # lift to the set height and come down below the paper; the phase is 1 exactly on strokes.
    rng = np.random.default_rng(7)
    R = np.array([[0.0, 1.0], [-1.0, 0.0]])
    section = robot()
    for _ in range(6):
        n = int(rng.integers(2, 4))
        glyphs = [(chr(97 + i), [arc(T=int(rng.integers(30, 80)), radius=float(rng.uniform(5, 20)),
                                     turn=float(rng.uniform(1.0, 4.0)), start=float(rng.uniform(0, 6)))])
                  for i in range(n)]
        layout = side_by_side(glyphs, height_m=float(rng.uniform(0.01, 0.04)), gap_m=float(rng.uniform(0.002, 0.01)))
        plan = plan_text(section, layout, settle_s=0.3)
        assert np.all(np.diff(plan.t) > 0)
        kinds = [s.kind for s in plan.segments]
        assert kinds == ["stroke", "transit"] * (n - 1) + ["stroke"]
        paper = np.concatenate([s.offset_m + s.scale * s.cost.x_ref for s in layout.strokes])
        c = 0.5 * (paper.min(axis=0) + paper.max(axis=0))
        for seg, stroke in zip([s for s in plan.segments if s.kind == "stroke"], layout.strokes):
            sel = (plan.t >= seg.t0 - 1e-12) & (plan.t <= seg.t1 + 1e-12)
            T = len(stroke.cost.x_ref)
            expect = np.asarray(section.center_xy) + (stroke.offset_m + stroke.scale * stroke.cost.x_ref - c) @ R.T
            np.testing.assert_allclose(plan.p_ref[sel][:T], expect, atol=1e-12)
            np.testing.assert_allclose(plan.p_ref[sel][T:], np.repeat(expect[-1:], sel.sum() - T, axis=0), atol=1e-12)
            np.testing.assert_array_equal(plan.phase[sel], 1.0)
            np.testing.assert_array_equal(plan.v_ref[sel][[0, T - 1, -1]], 0.0)
            length = stroke.scale * np.sum(np.linalg.norm(np.diff(stroke.cost.x_ref, axis=0), axis=1))
            dwell = FAST.dwell_s if seg is not plan.segments[-1] else 0.0
            assert seg.t1 - seg.t0 == pytest.approx(length / FAST.writing_speed_m_per_s + dwell, rel=1e-9)
        for seg in (s for s in plan.segments if s.kind == "transit"):
            inside = (plan.t > seg.t0) & (plan.t < seg.t1)
            z = plan.z_ref[inside]
            assert z.max() == pytest.approx(SURFACE_Z + FAST.lift_height_m, abs=1e-9)
            assert SURFACE_Z - DESCENT_DEPTH_M - 1e-12 <= z.min() < SURFACE_Z
            assert np.all(plan.phase[inside] < 1.0)
            assert seg.t0 < seg.t_descent < seg.t_touch < seg.t1
        assert plan.letter.pen_up == tuple((s.t0, s.t1) for s in plan.segments if s.kind == "transit")
        # The controller's reference carries the height and the phase (rows 14-17).
        ref = reference_trajectory(plan)
        for t in rng.uniform(plan.t[0], plan.t[-1], 20):
            np.testing.assert_allclose(ref.value(t)[14:, 0], [np.interp(t, plan.t, a) for a in
                                                              (plan.z_ref, plan.zdot_ref, plan.zddot_ref, plan.phase)],
                                       atol=1e-12)


def test_text_that_leaves_the_table_is_refused():
    from cewrite_drake.errors import UserError

    layout = side_by_side([("a", [arc()]), ("b", [arc()])], height_m=0.3)
    with pytest.raises(UserError, match="does not fit the table|out of the arm's reach"):
        plan_text(robot(), layout, settle_s=0.3, text="ab")


def test_pen_mode_switches_up_on_the_plan_and_down_on_the_touch():
    arm = make_controller_plant()
    c = ImpedanceController(arm, period=0.002, pen_force=2.0, q_nominal=start_posture(arm, [0.6, 0.0]),
                            touch_force=0.5, force_ramp=10.0)
    assert c.pen_mode_step(1.0, 1.0, 2.0, 2.0) == (1.0, 2.0)  # writing: unchanged
    assert c.pen_mode_step(1.0, 0.0, 2.0, 2.0) == (0.0, 2.0)  # the plan lifts: the release starts at the set point
    decay = np.exp(-0.002 / 0.03)
    assert c.pen_mode_step(0.0, 0.0, 2.0, 2.0) == (0.0, pytest.approx(2.0 * decay))  # and decays
    assert c.pen_mode_step(0.0, 0.5, 0.2, 1e-3) == (0.0, pytest.approx(1e-3 * decay))  # descending, not touching yet
    mode, f_set = c.pen_mode_step(0.0, 0.5, 0.6, 2.0)  # the touch: the ramp starts at the force felt
    assert mode == 1.0 and f_set == pytest.approx(0.6 + 10.0 * 0.002)
    for _ in range(200):
        mode, f_set = c.pen_mode_step(mode, 0.5, 0.6, f_set)
    assert (mode, f_set) == (1.0, 2.0)  # ramped to the set point, still down (latched)
    assert c.pen_mode_step(0.0, 1.0, 0.0, 2.0)[0] == 1.0  # the stroke starts: down whatever is felt


def test_strokes_contour_metrics_weights_strokes_by_length():
    s = np.linspace(0, 1, 200)[:, None]
    a = np.hstack([s * 0.01, 0 * s])  # 10 mm
    b = np.hstack([0 * s + 0.02, s * 0.03])  # 30 mm
    assert strokes_contour_metrics([(a, a)], 1e-3) == contour_metrics(a, a, 1e-3)
    both = strokes_contour_metrics([(a, a), (b, b)], 1e-3)
    assert both["contour_rmse_mm"] == pytest.approx(0.0, abs=1e-9) and both["coverage"] == 1.0
    # Only the first stroke inked (the second's "ink" a point at its start): a quarter of the length covered.
    half = strokes_contour_metrics([(a, a), (b[:1], b)], 1e-3)
    assert half["coverage"] == pytest.approx(0.25 + 0.75 * 1.0 / 30.0, abs=2e-3)


def test_text_metrics_measure_ink_in_a_transit():
    # A synthetic trace: the pen on the reference everywhere, in contact during a planned transit
    # while it moves 3 mm in the plane: ink_length_mm is those 3 mm; no contact: 0.
    layout = side_by_side([("a", [arc()]), ("b", [arc(start=1.0)])], height_m=0.02)
    plan = plan_text(robot(), layout, settle_s=0.3)
    letter = plan.letter
    t = np.arange(0.0, plan.t[-1] + 0.2, 0.002)
    tip = np.column_stack([np.interp(t, plan.t, plan.p_ref[:, j]) for j in range(2)] + [np.full(len(t), SURFACE_Z)])
    seg = plan.segments[1]
    air = (t > seg.t0) & (t < seg.t_descent)
    in_contact = letter.pen_down(t).astype(float)
    trace = {"time": t, "pen_tip": tip, "in_contact": in_contact, "contact_force": np.zeros((len(t), 3))}
    m = text_metrics(plan, trace, pen_force_N=2.0, tolerance_m=1e-3)
    assert m["text_transit_ink_length_mm"] == 0.0 and m["text_glyph_contour_rmse_max_mm"] < 0.01
    # (the baselines: the ink's lowest sample against the reference's lowest point, within the
    # 0.1 mm the pen moves between two log samples at 50 mm/s)
    assert m["text_glyph_coverage_min"] == 1.0 and m["text_baseline_spread_mm"] < 0.1
    assert m["text_glyph_box_overlap_mm"] == 0.0
    moving = air & (t > seg.t0 + 0.1)
    idx = np.nonzero(moving)[0][:30]
    tip2 = tip.copy()
    tip2[idx[0]:idx[-1] + 1, :2] = tip[idx[0], :2] + np.outer(np.linspace(0, 1, len(idx)), [0.003, 0.0])
    in_contact[idx] = 1.0
    m = text_metrics(plan, {**trace, "pen_tip": tip2, "in_contact": in_contact}, pen_force_N=2.0, tolerance_m=1e-3)
    assert m["text_transit_ink_length_mm"] == pytest.approx(3.0, rel=1e-6)
    end = np.array([np.interp(seg.t0, plan.t, plan.p_ref[:, j]) for j in range(2)])
    farthest = max(np.linalg.norm(tip2[i, :2] - end) for i in idx)  # (paper and world distances are equal)
    assert m["text_transits"][0]["ink_from_stroke_end_max_mm"] == pytest.approx(1e3 * farthest, rel=1e-6)


def scenario_for(section, *, hold_s=0.3) -> WritingScenario:
    plant_config = WritingScenario().plant_config
    plant_config.time_step = 0.002
    scenario = WritingScenario(letter=LetterSource(shape="GShape"), timing=Timing(0.3, 1.0, hold_s),
                               plant_config=plant_config, log_period_s=0.004, checks=Checks(), recording=Recording(enabled=False), robot=section)
    scenario.validate()
    return scenario


def test_a_two_stroke_text_lifts_travels_and_lands_without_ink_in_the_air():
    # Two 1 cm arcs side by side, written in one run on the LQG controller (encoders, Kalman
    # filter, wrist sensor). Oracles from the simulator's truth: the pen tip's height follows the
    # planned transit within 1 mm in the air, never touches the paper there, touches down before
    # the next stroke and presses there with less than twice the set force; the ink of each
    # stroke on its reference.
    layout = side_by_side([("a", [arc(radius=10.0)]), ("b", [arc(radius=10.0, start=2.0)])], height_m=0.01)
    base = scenario_for(robot())
    result = run_text(base, layout, text="ab")
    plan, trace, m = result.plan, result.trace, result.metrics
    t = trace["time"]
    seg = plan.segments[1]
    z = trace["pen_tip"][:, 2]
    air = (t > seg.t0 + 0.06) & (t < seg.t_descent)
    assert air.sum() > 50
    np.testing.assert_allclose(z[air], np.interp(t[air], plan.t, plan.z_ref), atol=1e-3)
    assert not np.any(trace["in_contact"][air] > 0.5)
    assert z[air].max() - SURFACE_Z > 0.8 * FAST.lift_height_m
    landed = (t >= seg.t1 - 0.02) & (t <= seg.t1 + 0.1)
    assert np.all(trace["in_contact"][landed] > 0.5)
    x = m["text_transits"][0]
    # (the pen leaves the paper within a few ms of the lift's start at the stroke's end point: no
    # more than a micrometre's slip, far below a line's width)
    assert x["ink_length_mm"] < 0.01 and x["touchdown_s"] < FAST.settle_s
    assert x["touchdown_force_ratio"] < 2.0
    assert m["text_glyph_contour_rmse_max_mm"] < 1.0 and m["text_glyph_coverage_min"] > 0.95
    assert [s["char"] for s in m["text_strokes"]] == ["a", "b"] and len(m["text_glyphs"]) == 2
    # The diagram's controller reads only driver ports, pen-up phase included.
    built = build_writing_diagram(*text_run(base, layout, text="ab"))
    assert truth_paths(built.diagram, built.controller, built.station.diagram) == []


def test_the_pen_force_check_lets_the_pen_off_the_paper_only_where_a_lift_is_planned():
    from types import SimpleNamespace

    from cewrite_drake.robots.kuka.checks import kuka_monitors

    section = robot(pen_force_N=8.0)
    plan = plan_text(section, side_by_side([("a", [arc()]), ("b", [arc(start=1.0)])], height_m=0.02), settle_s=0.3)
    (monitor,) = kuka_monitors(SimpleNamespace(logs={"contact_force": None}), plan, section, Checks())
    transit = plan.segments[1]
    t_air = 0.5 * (transit.t0 + transit.t_descent)
    assert monitor.violation(t_air, [0.0, 0.0, 0.0]) is None  # lifted as planned
    assert monitor.violation(t_air, [0.0, 0.0, 20.0]) is not None  # pressed far too hard, even there
    assert monitor.violation(plan.segments[0].t1 - 0.5, [0.0, 0.0, 0.0]) is not None  # off the paper mid-stroke


def test_a_text_plan_records_what_the_clip_changed_in_each_of_its_strokes():
    # Additivity over strokes: the same glyph written twice clips twice as many samples over the
    # same unclipped range as once (a stiffness limit low enough that the clip acts), and a
    # text's record has the letter's keys (so metrics.json reads the same for both).
    section = robot(max_stiffness_N_per_m=300.0)
    once = plan_text(section, side_by_side([("a", [arc()])], height_m=0.02), settle_s=0.3).stiffness_clip
    twice = plan_text(section, side_by_side([("a", [arc()]), ("b", [arc()])], height_m=0.02), settle_s=0.3).stiffness_clip
    assert set(once) == {"negative", "above_max", "negative_damping", "range_N_per_m"}
    assert once["above_max"] > 0
    for key in ("negative", "above_max", "negative_damping"):
        assert twice[key] == 2 * once[key]
    assert twice["range_N_per_m"] == pytest.approx(once["range_N_per_m"])
    assert once["range_N_per_m"][1] > 300.0
