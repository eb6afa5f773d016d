"""Can this hand give the pen a fourth contact? (issue 20, item 3); prints one JSON object.

    python benchmarks/allegro_fourth_contact.py --trajectory runs/e_allegro.npz

The tripod holds the pen only while the paper pushes its tip; a fourth contact on the barrel's
upper side 70-110 mm up carries 10-100x the moment that lifts the tip
(``benchmarks/allegro_grasp_capacity.py``, ``fourth``). This measures whether the hand has one:

``ring_at_grasp``: the ring fingertip's (``link_11_tip``) nearest approach to the pen's axis at
the grasp (:data:`~cewrite_drake.robots.allegro.model.DEFAULT_GRASP`, the other fingers there),
its four joints within their limits (:func:`~cewrite_drake.robots.allegro.reach.closest_reach`,
Drake's kinematics), near 50-110 mm up the axis: ``d`` [mm] from the axis and ``phi`` [deg]
round it from the upper side; ``pad_radius_needed_mm`` = d - the pen's radius + the preload (the
others' pads are 12 mm). ``ring_along_letter``: the same against the decoded pen every
``--every`` samples of the trajectory (the pen rigid in its pads' virtual frame, the writing
fingers at the decoded q). ``pen_in_hand``: how the decoded pen moves relative to the hand over the
letter: its axis's angle to the grasp's [deg], and the distance of the palm's origin and of a
point on the middle finger's proximal link (``link_5``, 10 mm along it: it crosses over the
barrel's upper side ~120 mm up at the grasp) from the axis [mm] (a support fixed there would
have to stay on the barrel). ``capacity``: the grasp's capacity (the share maximised,
:func:`~cewrite_drake.robots.allegro.grasp.grasp_capacity`, design cone 0.4, pads <= 5 N, the
1.5 N squeeze) in the pen's frame with a fourth contact where the ring reaches, where the palm
is, and on the upper side, on the paper (0.7 N) and off it (0); -Mpy lifts the tip.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from _provenance import provenance
from allegro_grasp_capacity import pen_frame_capacity
from cewrite_drake.robots.allegro import grasp
from cewrite_drake.robots.allegro.kinematics import TRIPOD_TIPS
from cewrite_drake.robots.allegro.model import DEFAULT_GRASP, RING_JOINTS, hand_plant
from cewrite_drake.robots.allegro.reach import barrel_coordinates, closest_reach, decoded_pen_poses

RING_TIP = "link_11_tip"
HEIGHTS = (0.05, 0.07, 0.09, 0.11)  # m up the axis: where a fourth contact would help (70-110 mm)
STARTS = ((0.0, 1.0, 1.0, 1.0), (0.3, 0.5, 0.5, 0.5), (0.4, 1.2, 0.3, 0.3), (-0.3, 0.5, 1.2, 0.2), (0.4, 0.9, 1.2, 0.6))


class Hand:
    """Drake's kinematics of the hand (one plant, one context)."""

    def __init__(self):
        self.plant = hand_plant()
        self.context = self.plant.CreateDefaultContext()
        self.lower = self.plant.GetPositionLowerLimits()
        self.upper = self.plant.GetPositionUpperLimits()

    def points(self, q, frames_and_points) -> np.ndarray:
        self.plant.SetPositions(self.context, np.asarray(q, dtype=float))
        return np.array([self.plant.GetFrameByName(f).CalcPoseInWorld(self.context).multiply(np.asarray(p, dtype=float))
                         for f, p in frames_and_points])

    def tips(self, q) -> np.ndarray:
        return self.points(q, [(t, np.zeros(3)) for t in TRIPOD_TIPS])


def ring_reach(hand: Hand, q, p_WTip, R_WPn, heights=HEIGHTS) -> list[dict]:
    ring = np.array(RING_JOINTS)

    def position(x):
        qq = np.array(q, dtype=float)
        qq[ring] = x
        return hand.points(qq, [(RING_TIP, np.zeros(3))])[0]

    rows = []
    for s in heights:
        (s_at, d, phi), x = closest_reach(position, hand.lower[ring], hand.upper[ring], p_WTip, R_WPn, s, STARTS)
        at_limit = [int(j) for j, v in zip(ring, x) if min(v - hand.lower[j], hand.upper[j] - v) < 1e-3]
        rows.append({"s_target_mm": round(1e3 * s, 1), "s_mm": round(1e3 * s_at, 1), "d_mm": round(1e3 * d, 2),
                     "phi_deg": round(float(np.degrees(phi)), 1),
                     "pad_radius_needed_mm": round(1e3 * (d - grasp.PEN_RADIUS + grasp.PAD_PRELOAD), 2),
                     "ring_joints_rad": [round(float(v), 3) for v in x], "joints_at_a_limit": at_limit})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trajectory", required=True, help="a decoded Allegro trajectory (cewrite decode --out)")
    parser.add_argument("--every", type=int, default=100, help="samples of the trajectory between checks")
    args = parser.parse_args()
    hand = Hand()
    q0 = np.asarray(DEFAULT_GRASP, dtype=float)
    g = grasp.tripod_geometry()
    at_grasp = ring_reach(hand, q0, g.p_WTip, g.R_WPn)

    Q = np.asarray(np.load(args.trajectory)["q"], dtype=float)
    tips0 = hand.tips(q0)
    tips = np.array([hand.tips(q) for q in Q])
    p_WTip, R = decoded_pen_poses(tips, tips0, g.p_WTip, g.R_WPn)
    tilt = np.degrees(np.arccos(np.clip(R[:, :, 2] @ g.axis, -1.0, 1.0)))
    supports = {"palm_link origin": ("palm_link", (0.0, 0.0, 0.0)), "link_5 10 mm along": ("link_5", (0.0, 0.0, 0.01))}
    moving = {}
    for name, fp in supports.items():
        sdp = np.array([barrel_coordinates(hand.points(q, [fp]), p_WTip[k], R[k])[0] for k, q in enumerate(Q)])
        moving[name] = {"at_grasp": {"s_mm": round(1e3 * sdp[0, 0], 1), "d_mm": round(1e3 * sdp[0, 1], 1),
                                     "phi_deg": round(float(np.degrees(sdp[0, 2])), 1)},
                        "d_mm_min_median_max": [round(1e3 * v, 1) for v in np.percentile(sdp[:, 1], [0, 50, 100])]}
    along = []
    for k in range(0, len(Q), args.every):
        best = min(ring_reach(hand, Q[k], p_WTip[k], R[k], heights=(0.035, 0.06, 0.09)), key=lambda r: r["d_mm"])
        along.append({"sample": k, **{key: best[key] for key in ("s_mm", "d_mm", "phi_deg", "pad_radius_needed_mm")}})

    def fourth(s, phi_deg):
        g4 = grasp.tripod_geometry(contact_s=(*grasp.CONTACT_S, s), contact_phi=(*grasp.CONTACT_PHI, np.deg2rad(phi_deg)))
        return {f"paper_{p:g}": pen_frame_capacity(g4, paper_N=p) for p in (0.7, 0.0)}

    ring_rows = [r for r in at_grasp if r["s_target_mm"] >= 70]
    capacity = {"tripod": {f"paper_{p:g}": pen_frame_capacity(g, paper_N=p) for p in (0.7, 0.0)}}
    for r in ring_rows:
        capacity[f"ring, {r['s_mm']:g} mm up at {r['phi_deg']:g} deg"] = fourth(1e-3 * r["s_mm"], r["phi_deg"])
    capacity["directly below, 90 mm up (180 deg)"] = fourth(0.09, 180.0)
    palm = moving["palm_link origin"]["at_grasp"]
    capacity[f"palm, {palm['s_mm']:g} mm up at {palm['phi_deg']:g} deg"] = fourth(1e-3 * palm["s_mm"], palm["phi_deg"])
    capacity["upper side, 90 mm up (0 deg)"] = fourth(0.09, 0.0)
    print(json.dumps({"provenance": provenance(), "units": "mm, deg; capacity N, N m", "trajectory": args.trajectory,
                      "ring_at_grasp": at_grasp, "ring_along_letter": along,
                      "pen_in_hand": {"axis_angle_to_grasp_deg_median_max": [round(float(np.median(tilt)), 1),
                                                                             round(float(tilt.max()), 1)],
                                      "tip_range_mm": [round(1e3 * v, 1) for v in np.ptp(p_WTip, axis=0)],
                                      "supports": moving},
                      "capacity": capacity}, indent=1))


if __name__ == "__main__":
    main()
