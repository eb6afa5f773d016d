"""A text written in one run: its plan, its scenario, its metrics per stroke and per glyph.

:func:`text_run` makes the scenario of a text from a base scenario (its robot, plant, sensing,
pushes, checks, recording; the writing time the text's plan), and plans it with the robot's
``plan_text`` (the KUKA's :func:`cewrite_drake.robots.kuka.design.plan_kuka_text`; a robot without
one refuses texts). :func:`text_metrics` measures the finished run from its trace, the simulator's
truth (keys and units in :data:`.metrics.SCHEMA`): each stroke's and each glyph's two-sided contour
and coverage, the ink the pen left while a transit was planned, the force after each pen-down, the
glyphs' written baselines and boxes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import UserError
from ..files import quote
from .metrics import in_plane, polyline_length, stroke_pairs, strokes_contour_metrics
from .outputs import simulate_to_folder
from .robots import driver_for
from .runner import DEFAULT_MAX_STEPS, SimulationResult, run
from .scenario import WritingScenario

#: Seconds after a stroke's start within which the force after its pen-down counts.
TOUCHDOWN_WINDOW_S = 0.2


def text_run(base: WritingScenario, layout, *, text: str):
    """``(scenario, plan)``: the text ``layout`` planned for ``base``'s robot, and ``base`` with its
    writing time the plan's (re-validated: a push outside the text's run is refused here).

    Raises:
        UserError: a robot that does not write texts, a text that does not fit, a push window
            outside the run.
    """
    driver = driver_for(base.robot)
    if driver.plan_text is None:
        raise UserError(f"the {driver.name} does not write texts (cewrite write --robot kuka)")
    plan = driver.plan_text(base.robot, layout, settle_s=base.timing.settle_s, text=text)
    letter = plan.letter
    timing = dataclasses.replace(base.timing, writing_s=float(letter.t_end - letter.t_start))
    scenario = dataclasses.replace(base, timing=timing)
    for i, push in enumerate(scenario.perturbations):
        if push.window[1] > scenario.end_time:
            raise UserError(f"the text {quote(text)} is written by {scenario.end_time:g} s, before the scenario's "
                            f"perturbations[{i}] (window {push.window}) ends: give --set perturbations=[] or a "
                            "scenario whose pushes fall within the text's run")
    scenario.validate(f"the text {quote(text)} on the scenario")
    return scenario, plan


def _in_process(base: WritingScenario) -> None:
    if base.robot.interface != "in_process":
        raise UserError(f"robot.interface={base.robot.interface}: a text is written in one process (its metrics "
                        "read the simulator's truth); use robot.interface=in_process")


def _metrics_of(scenario: WritingScenario, layout, text: str):
    def add(result: SimulationResult) -> dict:
        out = text_metrics(result.plan, result.trace, pen_force_N=float(getattr(scenario.robot, "pen_force_N", 0.0)),
                           tolerance_m=scenario.checks.coverage_tolerance_m, layout=layout)
        return {"text": text, **out}
    return add


def run_text(base: WritingScenario, layout, *, text: str = "", meshcat=None, end_time: float | None = None,
             max_steps: int = DEFAULT_MAX_STEPS) -> SimulationResult:
    """Write the laid-out text ``layout`` in one run of ``base``'s writing diagram (see
    :func:`text_run`); the result's metrics carry :func:`text_metrics` too."""
    _in_process(base)
    scenario, plan = text_run(base, layout, text=text)
    result = run(scenario, plan=plan, meshcat=meshcat, end_time=end_time, max_steps=max_steps)
    result.metrics.update(_metrics_of(scenario, layout, text)(result))
    return result


def write_text_to_folder(base: WritingScenario, layout, out_dir, *, text: str = "", inputs=(), force: bool = False,
                         max_steps: int = DEFAULT_MAX_STEPS, end_time: float | None = None) -> dict:
    """Plan the text (every user error before any file), write it in one run and write the run's
    outputs into ``out_dir`` as :func:`~.outputs.simulate_to_folder` does; returns the metrics."""
    _in_process(base)
    scenario, plan = text_run(base, layout, text=text)
    return simulate_to_folder(scenario, out_dir, plan=plan, add_metrics=_metrics_of(scenario, layout, text),
                              inputs=inputs, force=force, max_steps=max_steps, end_time=end_time)


def _ink_length(p, sel) -> float:
    """Path length [m] of the in-plane points ``p`` (N, 2) over consecutive samples both in ``sel``."""
    both = sel[1:] & sel[:-1]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)[both]))


def text_metrics(plan, trace: dict, *, pen_force_N: float, tolerance_m: float, layout=None) -> dict:
    """The text's metrics (see :data:`.metrics.SCHEMA`, ``text_*``) of a finished run: ``plan`` with
    its ``segments`` (strokes and transits), ``trace`` its logs (``time``, ``pen_tip``,
    ``contact_force``, ``in_contact``), ``pen_force_N`` the set point [N], ``tolerance_m`` the
    coverage tolerance [m], ``layout`` (optional) for the glyphs' lines (else all on line 0)."""
    letter = plan.letter
    t = trace["time"]
    t_reached = float(t[-1]) if len(t) else 0.0
    p = in_plane(letter, trace["pen_tip"])
    contact = np.asarray(trace["in_contact"]) > 0.5
    f_n = np.asarray(trace["contact_force"])[:, 2]
    strokes, transits = [], []
    segs = list(plan.segments)

    def end_of(t_end):  # the reference on the paper at a stroke's end [m]
        return in_plane(letter, np.array([[np.interp(t_end, letter.t, letter.reference[:, j]) for j in range(3)]]))[0]

    for k, seg in enumerate(segs):
        if seg.kind == "stroke":
            pairs = stroke_pairs(letter, t, trace["pen_tip"], t_reached, spans=[(seg.t0, seg.t1)])
            entry = {"char": seg.char, "glyph_index": seg.glyph_index, "stroke_index": seg.stroke_index,
                     "window": [seg.t0, seg.t1]}
            if pairs:
                entry.update(strokes_contour_metrics(pairs, tolerance_m))
            strokes.append(entry)
            continue
        air = (t > seg.t0) & (t < seg.t_descent)
        down = (t >= seg.t_descent) & (t <= min(seg.t1 + TOUCHDOWN_WINDOW_S, segs[k + 1].t1 if k + 1 < len(segs) else seg.t1))
        touched = np.nonzero(down & contact)[0]
        peak = float(f_n[down].max()) if down.any() else float("nan")
        transits.append({
            "window": [seg.t0, seg.t1], "to_char": seg.char, "to_glyph_index": seg.glyph_index,
            "to_stroke_index": seg.stroke_index,
            "ink_length_mm": 1e3 * _ink_length(p, air & contact),
            "contact_s": float(np.sum(air & contact) * (t[1] - t[0])) if len(t) > 1 else 0.0,
            "ink_from_stroke_end_max_mm": 1e3 * float(np.max(np.linalg.norm(p[air & contact] - end_of(seg.t0), axis=1)))
            if np.any(air & contact) else 0.0,
            "max_height_mm": 1e3 * float(((trace["pen_tip"][air] - letter.plane.origin) @ letter.plane.normal).max())
            if air.any() else float("nan"),
            "touchdown_s": float(t[touched[0]] - seg.t_touch) if len(touched) else float("nan"),
            "touchdown_force_peak_N": peak,
            "touchdown_force_ratio": peak / pen_force_N if pen_force_N > 0 else float("nan"),
            "touchdown_slide_mm": 1e3 * _ink_length(p, down & contact & (t <= seg.t1)),
        })
    glyphs = []
    lines = {}
    lines_of = {int(pg.glyph_index): int(pg.line) for pg in getattr(layout, "glyphs", ())}
    for g in sorted({s.glyph_index for s in segs if s.kind == "stroke"}):
        spans = [(s.t0, s.t1) for s in segs if s.kind == "stroke" and s.glyph_index == g]
        char = next(s.char for s in segs if s.kind == "stroke" and s.glyph_index == g)
        line = lines_of.get(g, 0)
        pairs = stroke_pairs(letter, t, trace["pen_tip"], t_reached, spans=spans)
        entry = {"char": char, "glyph_index": g, "line": line}
        if pairs:
            entry.update(strokes_contour_metrics(pairs, tolerance_m))
            ink = np.concatenate([a for a, _ in pairs])
            ref = np.concatenate([b for _, b in pairs])
            entry["ink_box_mm"] = (1e3 * np.r_[ink.min(axis=0), ink.max(axis=0)]).tolist()
            entry["reference_box_mm"] = (1e3 * np.r_[ref.min(axis=0), ref.max(axis=0)]).tolist()
            entry["baseline_offset_mm"] = 1e3 * float(ink[:, 1].min() - ref[:, 1].min())
            entry["ink_length_mm"] = 1e3 * sum(polyline_length(a) for a, _ in pairs)
            lines.setdefault(line, []).append(entry)
        glyphs.append(entry)
    spread, overlap = 0.0, 0.0
    for entries in lines.values():
        offsets = [e["baseline_offset_mm"] for e in entries]
        spread = max(spread, float(np.ptp(offsets)))
        for i in range(len(entries)):
            for j in range(i + 1, len(entries)):
                a, b = entries[i]["ink_box_mm"], entries[j]["ink_box_mm"]
                wx, wy = min(a[2], b[2]) - max(a[0], b[0]), min(a[3], b[3]) - max(a[1], b[1])
                if wy > 0:
                    overlap = max(overlap, wx)
    measured = [g for g in glyphs if "contour_rmse_mm" in g]
    summary = {
        "text_glyph_contour_rmse_max_mm": max((g["contour_rmse_mm"] for g in measured), default=float("nan")),
        "text_glyph_coverage_min": min((g["coverage"] for g in measured), default=float("nan")),
        "text_transit_ink_length_mm": float(sum(x["ink_length_mm"] for x in transits)),
        "text_touchdown_force_ratio_max": max((x["touchdown_force_ratio"] for x in transits), default=float("nan")),
        "text_baseline_spread_mm": spread,
        "text_glyph_box_overlap_mm": max(overlap, 0.0),
    }
    return {**summary, "text_strokes": strokes, "text_glyphs": glyphs, "text_transits": transits}
