"""A laid-out text as one KUKA writing plan: its strokes with their own LQR impedance, pen-up
transits between them.

Numpy on top of :mod:`.plan` (no Drake). The text comes as a layout (``TextLayout``: its
``strokes`` in writing order, each a ``PlacedStroke`` with ``cost`` (a CostModel in glyph units),
``scale`` [m per glyph unit] and ``offset_m`` (2,) [m]: the stroke's points on the paper are
``offset_m + scale * x``, x right, y up; and its ``glyphs``, each with ``char``, ``line`` and
``box`` (x_min, y_min, x_max, y_max) on the paper [m]). The paper is placed on the table as
:func:`.plan.make_plan` places a letter: ``p_W = center_xy + R_WL (p_paper - c)``, c the centre
of the text's box, so the text reads upright from where a reader of the letters sits.

Each stroke is planned by :func:`.plan.make_plan` on its own (its x_ref, its Q_t / scale^2, the
LQR over its own duration: its length at ``pen_up.writing_speed_m_per_s``, the tool model along
it, the stiffness clip); between two strokes a transit (:func:`transit`): lift, travel, lower, the
guarded descent and the settling under the force regulator. A stroke that a lift follows ends
with ``pen_up.dwell_s`` at its end point, pen down (part of the stroke: the pen writes its end
there). The pieces are joined on one time
grid, a :class:`~.plan.WritingPlan` with the pen's height reference and phase.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ...errors import UserError
from ...numerics.lqr import ImpedanceGains
from .config import KukaRobot
from .plan import R_WL, SURFACE_Z, WritingPlan, check_fits, make_plan

#: Samples per second of a transit's reference (its profiles are smooth: 100 Hz is exact enough
#: for the controller's linear interpolation).
TRANSIT_RATE_HZ = 200.0
#: How far below the paper the guarded descent's height reference ends [m] (the force regulator
#: takes over at the touch, long before; should the touch not be felt, the stroke's start does).
DESCENT_DEPTH_M = 0.002


@dataclass(frozen=True)
class Segment:
    """One piece of a text's plan.

    Attributes:
        kind: ``stroke`` (pen down, the learned impedance) or ``transit`` (from the end of a stroke
            to the start of the next: lift, travel, lower, guarded descent, settle).
        t0, t1: its span [s].
        glyph_index, stroke_index, char: the stroke's (a transit: the next stroke's) position in
            the text, its index in its glyph and the glyph's character.
        t_descent: a transit's start of the guarded descent [s] (the pen is planned in the air
            from t0 to t_descent); NaN for a stroke.
        t_touch: a transit's planned touch-down [s] (the descent reaching the paper); NaN for a stroke.
    """

    kind: str
    t0: float
    t1: float
    glyph_index: int
    stroke_index: int
    char: str
    t_descent: float = float("nan")
    t_touch: float = float("nan")


def min_jerk(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The min-jerk profile s(u) = 10 u^3 - 15 u^4 + 6 u^5 at n samples of u in [0, 1] and its first
    and second derivatives in u."""
    u = np.linspace(0.0, 1.0, n)
    return (10 * u**3 - 15 * u**4 + 6 * u**5, 30 * u**2 - 60 * u**3 + 30 * u**4, 60 * u - 180 * u**2 + 120 * u**3)


def transit(p0, p1, t0: float, section: KukaRobot):
    """The reference of a transit from the end ``p0`` (2,) [m] of a stroke at ``t0`` [s] to the
    start ``p1`` (2,) of the next (see the module doc): returns ``(t, p, v, a, z, zdot, zddot,
    phase, t_descent, t_touch)``, arrays over its samples (the first at t0, the last at the next
    stroke's start), world xy [m, m/s, m/s^2] and height [m, m/s, m/s^2].

    Phases: lift (``lift_s``, the height min-jerk from the paper to ``lift_height_m``), travel
    (min-jerk in the plane at most ``transit_speed_m_per_s`` at its peak, at least ``lift_s``
    long), lower (``lift_s``, to ``guard_height_m``), the guarded descent at
    ``descent_speed_m_per_s`` (phase 0.5) to the paper (the planned touch-down) and on to
    :data:`DESCENT_DEPTH_M` below it, ``settle_s`` after the touch-down the stroke starts."""
    pu = section.pen_up
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    d = float(np.linalg.norm(p1 - p0))
    travel_s = max(pu.lift_s, 1.875 * d / pu.transit_speed_m_per_s)  # min-jerk peak speed 1.875 d / T
    h, g = pu.lift_height_m, pu.guard_height_m
    pieces = []  # (duration, p (n, 2), v, a, z (n,), zdot, zddot, phase)

    def smooth(duration, xy0, xy1, z0, z1):
        n = max(3, int(np.ceil(duration * TRANSIT_RATE_HZ)) + 1)
        s, ds, dds = min_jerk(n)
        dxy, dz = xy1 - xy0, z1 - z0
        p = xy0 + s[:, None] * dxy
        v, a = ds[:, None] * dxy / duration, dds[:, None] * dxy / duration**2
        return duration, p, v, a, z0 + s * dz, ds * dz / duration, dds * dz / duration**2, np.zeros(n)

    z_paper = SURFACE_Z
    pieces.append(smooth(pu.lift_s, p0, p0, z_paper, z_paper + h))
    pieces.append(smooth(travel_s, p0, p1, z_paper + h, z_paper + h))
    pieces.append(smooth(pu.lift_s, p1, p1, z_paper + h, z_paper + g))
    # The guarded descent: down at the descent speed to DESCENT_DEPTH_M below the paper, then held.
    v_d = pu.descent_speed_m_per_s
    touch_s = g / v_d
    descent_s = touch_s + pu.settle_s
    n = max(3, int(np.ceil(descent_s * TRANSIT_RATE_HZ)) + 1)
    tau = np.linspace(0.0, descent_s, n)
    z = np.maximum(z_paper + g - v_d * tau, z_paper - DESCENT_DEPTH_M)
    zdot = np.where(z > z_paper - DESCENT_DEPTH_M, -v_d, 0.0)
    pieces.append((descent_s, np.tile(p1, (n, 1)), np.zeros((n, 2)), np.zeros((n, 2)), z, zdot, np.zeros(n),
                   np.full(n, 0.5)))
    ts, cols, start = [], [[] for _ in range(7)], t0
    for k, (duration, *arrays) in enumerate(pieces):
        m = len(arrays[0])
        local = start + np.linspace(0.0, duration, m)
        skip = 0 if k == 0 else 1  # the pieces meet at a shared sample
        ts.append(local[skip:])
        for c, arr in zip(cols, arrays):
            c.append(arr[skip:])
        start += duration
    t = np.concatenate(ts)
    p, v, a, z, zdot, zddot, phase = (np.concatenate(c) for c in cols)
    t_descent = t0 + pu.lift_s + travel_s + pu.lift_s
    return t, p, v, a, z, zdot, zddot, phase, t_descent, t_descent + touch_s


def stroke_length_m(stroke) -> float:
    """A placed stroke's length on the paper [m]."""
    x = np.asarray(stroke.cost.x_ref, dtype=float)
    return float(stroke.scale * np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))


def paper_points(stroke) -> np.ndarray:
    """(T, 2) a placed stroke's reference on the paper [m] (``offset_m + scale * x_ref``)."""
    return np.asarray(stroke.offset_m, dtype=float) + stroke.scale * np.asarray(stroke.cost.x_ref, dtype=float)


def text_center(layout) -> np.ndarray:
    """(2,) the centre of the box of the text's strokes on the paper [m]."""
    pts = np.concatenate([paper_points(s) for s in layout.strokes])
    return 0.5 * (pts.min(axis=0) + pts.max(axis=0))


def paper_to_world(section: KukaRobot, layout, p) -> np.ndarray:
    """Points ``p`` (..., 2) on the paper [m] placed on the table (see the module doc) [m]."""
    c = text_center(layout)
    return np.asarray(section.center_xy, dtype=float) + (np.asarray(p, dtype=float) - c) @ R_WL.T


def plan_text(section: KukaRobot, layout, *, settle_s: float, mass_of=None, text: str = "") -> WritingPlan:
    """One :class:`~.plan.WritingPlan` of the whole ``layout`` (see the module doc), writing from
    ``settle_s`` [s]; ``mass_of`` as in :func:`.plan.make_plan`.

    Raises:
        UserError: an empty layout, a stroke of no length, or a text (its strokes or the transits'
            straight paths) that leaves the table or the arm's reach.
    """
    strokes = list(layout.strokes)
    if not strokes:
        raise UserError("the text has no strokes to write")
    world = [paper_to_world(section, layout, paper_points(s)) for s in strokes]
    for s, w in zip(strokes, world):
        if stroke_length_m(s) <= 0 or float(np.ptp(w[:, 0])) <= 0:
            raise UserError(f"stroke {s.stroke_index} of {s.char!r} has no length or no height on the paper")
    u = np.linspace(0.0, 1.0, 50)[:, None]
    travels = [a[-1] + u * (b[0] - a[-1]) for a, b in zip(world, world[1:])]
    check_fits(np.concatenate(world + travels), where=f"the text {text!r}" if text else "the text")
    speed = section.pen_up.writing_speed_m_per_s
    pieces, segments = [], []
    t = float(settle_s)
    for i, (s, w) in enumerate(zip(strokes, world)):
        if i > 0:
            tt, p, v, a, z, zd, zdd, phase, t_desc, t_touch = transit(world[i - 1][-1], w[0], t, section)
            prev = pieces[-1]
            pieces.append(_transit_piece(tt, p, v, a, z, zd, zdd, phase, prev))
            segments.append(Segment("transit", float(tt[0]), float(tt[-1]), s.glyph_index, s.stroke_index, s.char,
                                    float(t_desc), float(t_touch)))
            t = float(tt[-1])
        duration = stroke_length_m(s) / speed
        x = np.asarray(s.cost.x_ref, dtype=float)
        # make_plan places a letter by its height and box centre: the section that puts this
        # stroke where the layout says (scale = letter_height_m / height of x_ref).
        c_x = 0.5 * (x.min(axis=0) + x.max(axis=0))
        placed = replace(section, letter_height_m=float(s.scale * np.ptp(x[:, 1])),
                         center_xy=paper_to_world(section, layout, np.asarray(s.offset_m) + s.scale * c_x).tolist())
        plan = make_plan(placed, s.cost, settle_s=t, writing_s=duration, mass_of=mass_of)
        pieces.append(_stroke_piece(plan, section.pen_up.dwell_s if i + 1 < len(strokes) else 0.0))
        t_end = float(pieces[-1]["t"][-1])
        segments.append(Segment("stroke", float(plan.t[0]), t_end, s.glyph_index, s.stroke_index, s.char))
        t = t_end
    # The transits' gains: the previous stroke's at the lift, the next one's at the touch-down.
    for k in range(1, len(pieces), 2):
        _blend_gains(pieces[k], pieces[k - 1], pieces[k + 1])
    return _join(pieces, segments, section, text)


def _stroke_piece(plan: WritingPlan, dwell_s: float) -> dict:
    """A stroke's arrays, and ``dwell_s`` [s] at its end point (pen down, at rest, its last gains)."""
    T = len(plan.t)
    piece = dict(t=plan.t, p=plan.p_ref, v=plan.v_ref, a=plan.a_ref, tangent=plan.tangent, normal=plan.normal,
                 Q=plan.Q, q_local=plan.q_local, K=plan.gains.K, D=plan.gains.D, L=plan.gains.L, S=plan.gains.S[:T],
                 mass=plan.tool_mass, z=np.full(T, SURFACE_Z), zd=np.zeros(T), zdd=np.zeros(T), phase=np.ones(T))
    if dwell_s > 0:
        n = max(2, int(np.ceil(dwell_s * TRANSIT_RATE_HZ)))
        extra = plan.t[-1] + np.linspace(0.0, dwell_s, n + 1)[1:]
        for key, value in piece.items():
            held = np.zeros_like(value[-1]) if key in ("v", "a", "zd", "zdd") else value[-1]
            piece[key] = np.concatenate([value, extra if key == "t" else np.repeat(held[None], n, axis=0)])
    piece["source"] = plan.source
    piece["clip"] = plan.stiffness_clip
    return piece


def _transit_piece(t, p, v, a, z, zd, zdd, phase, prev: dict) -> dict:
    """A transit's arrays; its local frame: the direction of travel (the previous stroke's at its
    end for a transit that does not move in the plane)."""
    n = len(t)
    d = p[-1] - p[0]
    tangent = np.tile(d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else prev["tangent"][-1], (n, 1))
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    return dict(t=t, p=p, v=v, a=a, tangent=tangent, normal=normal, z=z, zd=zd, zdd=zdd, phase=phase)


def _blend_gains(piece: dict, prev: dict, nxt: dict) -> None:
    """A transit's weights, gains and tool mass: linear in time from the previous stroke's last
    sample to the next stroke's first (the impedance in the air, where no friction acts)."""
    t = piece["t"]
    u = ((t - t[0]) / (t[-1] - t[0]))
    for key in ("Q", "q_local", "K", "D", "L", "S", "mass"):
        a, b = np.asarray(prev[key][-1], dtype=float), np.asarray(nxt[key][0], dtype=float)
        piece[key] = a[None] + (u.reshape((-1,) + (1,) * a.ndim)) * (b - a)[None]


def _join(pieces, segments, section: KukaRobot, text: str) -> WritingPlan:
    """The pieces on one time grid: a transit's first and last samples are its strokes' last and
    first (dropped: the strokes' own values, pen down, stay there)."""
    def cat(key):
        return np.concatenate([pc[key][1:-1] if k % 2 else pc[key] for k, pc in enumerate(pieces)])

    t = cat("t")
    p_ref, v_ref, a_ref = cat("p"), cat("v"), cat("a")
    K = cat("K")
    S = np.concatenate([cat("S"), pieces[-1]["S"][-1:]])
    gains = ImpedanceGains(t=t, K=K, D=cat("D"), L=cat("L"), S=S)
    sources = sorted({pc["source"] for pc in pieces if "source" in pc})
    # What the clip changed, over the strokes (a transit's gains blend two clipped samples: a
    # convex combination of matrices whose symmetric parts are PSD, so nothing more to clip).
    clips = [pc["clip"] for pc in pieces if pc.get("clip")]
    clip = {key: sum(c[key] for c in clips) for key in ("negative", "above_max", "negative_damping")} if clips else {}
    if clips:
        clip["range_N_per_m"] = [min(c["range_N_per_m"][0] for c in clips), max(c["range_N_per_m"][1] for c in clips)]
    height = float(np.ptp(np.concatenate([pc["p"] for pc in pieces if "source" in pc])[:, 0]))
    return WritingPlan(
        t=t, p_ref=p_ref, v_ref=v_ref, a_ref=a_ref, tangent=cat("tangent"), normal=cat("normal"), Q=cat("Q"),
        q_local=cat("q_local"), gains=gains, surface_z=SURFACE_Z, scale=float("nan"),
        source=f"text {text!r} ({', '.join(sources)})" if text else ", ".join(sources),
        letter_height_m=height, tool_mass=cat("mass"), z_ref=cat("z"), zdot_ref=cat("zd"), zddot_ref=cat("zdd"),
        phase=cat("phase"), segments=tuple(segments), stiffness_clip=clip,
    )


def approach(section: KukaRobot, t_write: float):
    """A single letter's approach from the air (``robot.tare_s`` > 0): ``(t, z, zdot, zddot,
    phase)`` (K,) from 0 to ``t_write`` [s] (the writing's start), the height in the world [m,
    m/s, m/s^2]. The pen is held at ``pen_up.guard_height_m`` above the paper, phase 0 (the
    joint torque sensors tared, :class:`~.sensing.TorqueTare`), until ``tare_s``; then the guarded
    descent at ``pen_up.descent_speed_m_per_s`` (phase 0.5) to :data:`DESCENT_DEPTH_M` below the
    paper, held; phase 1 (pen down) from ``t_write``.

    Raises:
        UserError: the tare, the descent and the force ramp do not fit before the writing
            (:func:`check_approach`).
    """
    check_approach(section, t_write)
    pu = section.pen_up
    g, v_d = pu.guard_height_m, pu.descent_speed_m_per_s
    eps = 1e-4  # the phase's steps (the reference is linear between samples)
    # The descent ends DESCENT_DEPTH_M below the paper, or where it is when the writing starts.
    t_bottom = min(section.tare_s + (g + DESCENT_DEPTH_M) / v_d, t_write - 2 * eps)
    z_bottom = g - v_d * (t_bottom - section.tare_s)
    t = np.array([0.0, section.tare_s, section.tare_s + eps, t_bottom, t_write - eps])
    z = SURFACE_Z + np.array([g, g, g - v_d * eps, z_bottom, z_bottom])
    zdot = np.array([0.0, 0.0, -v_d, -v_d, 0.0])
    phase = np.array([0.0, 0.0, 0.5, 0.5, 0.5])
    return t, z, zdot, np.zeros_like(t), phase


def check_approach(section: KukaRobot, t_write: float) -> None:
    """Raise :class:`UserError` if a single letter's approach (``robot.tare_s`` > 0: the tare, the
    descent from ``pen_up.guard_height_m`` and the force ramp to ``pen_force_N``) does not fit
    before the writing starts at ``t_write`` [s] (``timing.settle_s``)."""
    if section.tare_s <= 0:
        return
    pu = section.pen_up
    g, v_d = pu.guard_height_m, pu.descent_speed_m_per_s
    needed = section.tare_s + g / v_d + (section.pen_force_N - pu.touch_force_N) / pu.force_ramp_N_per_s
    if needed > t_write:
        raise UserError(f"robot.tare_s ({section.tare_s:g} s), the descent from {g:g} m at {v_d:g} m/s and the force "
                        f"ramp take {needed:g} s: more than timing.settle_s ({t_write:g} s)")
