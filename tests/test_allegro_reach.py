"""Where the hand can touch the pen's barrel (issue 20, item 3, a fourth contact): the barrel
coordinates against the grasp's own construction and Drake's kinematics, the decoded pen against
kappa, the nearest reach against closed forms and a grid search on Drake's ring finger."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cewrite_drake.robots.allegro import grasp
from cewrite_drake.robots.allegro.kinematics import TRIPOD_TIPS, writing_hand
from cewrite_drake.robots.allegro.model import DEFAULT_GRASP, RING_JOINTS, hand_plant
from cewrite_drake.robots.allegro.reach import barrel_coordinates, closest_reach, decoded_pen_poses


@pytest.fixture(scope="module")
def drake_hand():
    plant = hand_plant()
    return plant, plant.CreateDefaultContext()


def _points(plant, context, q, frames):
    plant.SetPositions(context, np.asarray(q, dtype=float))
    return np.array([plant.GetFrameByName(f).CalcPoseInWorld(context).translation() for f in frames])


def test_barrel_coordinates_give_back_the_heights_distance_and_angles_a_grasp_was_built_from(rng):
    """tripod_geometry puts each pad centre ``contact_s`` up the axis, ``radius + PAD_RADIUS -
    preload`` from it, ``contact_phi`` round it: the coordinates of those centres are those
    numbers, for generated pens (tip, inclination, radius) and contacts."""
    for _ in range(20):
        s = rng.uniform(0.0, 0.14, 4)
        phi = rng.uniform(-np.pi + 1e-3, np.pi - 1e-3, 4)
        radius = rng.uniform(0.003, 0.006)
        g = grasp.tripod_geometry(rng.normal(size=3) * 0.05, inclination_deg=rng.uniform(20, 90), radius=radius,
                                  contact_s=tuple(s), contact_phi=tuple(phi))
        sdp = barrel_coordinates(g.pad_centres, g.p_WTip, g.R_WPn)
        np.testing.assert_allclose(sdp[:, 0], s, atol=1e-12)
        np.testing.assert_allclose(sdp[:, 1], radius + grasp.PAD_RADIUS - grasp.PAD_PRELOAD, atol=1e-12)
        np.testing.assert_allclose(sdp[:, 2], phi, atol=1e-9)


def test_drakes_pads_at_the_grasp_sit_where_the_grasp_geometry_says(drake_hand):
    """Drake's kinematics of the three pads at DEFAULT_GRASP, in the barrel's coordinates: the
    grasp's CONTACT_S, the pad distance and CONTACT_PHI (to 1 um)."""
    plant, context = drake_hand
    g = grasp.tripod_geometry()
    sdp = barrel_coordinates(_points(plant, context, DEFAULT_GRASP, TRIPOD_TIPS), g.p_WTip, g.R_WPn)
    np.testing.assert_allclose(sdp[:, 0], grasp.CONTACT_S, atol=1e-6)
    np.testing.assert_allclose(sdp[:, 1], grasp.PEN_RADIUS + grasp.PAD_RADIUS - grasp.PAD_PRELOAD, atol=1e-6)
    np.testing.assert_allclose(sdp[:, 2], grasp.CONTACT_PHI, atol=1e-5)


def test_the_decoded_pen_is_kappas_tip_and_moves_rigidly_with_its_pads(rng, drake_hand):
    """decoded_pen_poses against the decoder's kappa (a compiled program of its own) at joint
    angles near the grasp, the grasp's pose at the grasp, and a rigid motion of the three pads
    carrying the pen with it (property over generated motions)."""
    plant, context = drake_hand
    hand = writing_hand()
    g = grasp.tripod_geometry()
    q0 = np.asarray(DEFAULT_GRASP, dtype=float)
    Q = q0 + np.zeros((6, 16))
    Q[1:, list(hand.active)] += rng.uniform(-0.1, 0.1, (5, len(hand.active)))
    tips0 = _points(plant, context, q0, TRIPOD_TIPS)
    tips = np.array([_points(plant, context, q, TRIPOD_TIPS) for q in Q])
    p, R = decoded_pen_poses(tips, tips0, g.p_WTip, g.R_WPn)
    np.testing.assert_allclose(p, hand.kappa.pen(Q), atol=1e-9)
    np.testing.assert_allclose(p[0], g.p_WTip, atol=1e-9)
    np.testing.assert_allclose(R[0], g.R_WPn, atol=1e-9)
    for _ in range(5):
        X = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        X *= np.sign(np.linalg.det(X))  # a rotation
        t = rng.normal(size=3) * 0.02
        p_m, R_m = decoded_pen_poses((tips0 @ X.T + t)[None], tips0, g.p_WTip, g.R_WPn)
        np.testing.assert_allclose(p_m[0], X @ g.p_WTip + t, atol=1e-12)
        np.testing.assert_allclose(R_m[0], X @ g.R_WPn, atol=1e-12)


def _circle(x):
    """A point on a circle of radius 30 mm about (50, 0, 90) mm plus 20 mm to the pen's left:
    nearest the axis (d = 20 sqrt 2 mm, s = 90 mm, phi = 45 deg) at x = pi."""
    return np.array([0.05 + 0.03 * np.cos(x[0]), 0.02, 0.09 + 0.03 * np.sin(x[0])])


def test_closest_reach_finds_the_closed_form_nearest_point_and_stops_at_a_joint_limit():
    R, tip = np.eye(3), np.zeros(3)
    (s, d, phi), x = closest_reach(_circle, [2.0], [4.0], tip, R, 0.09, [[3.0], [2.5]])
    assert (s, d, phi) == pytest.approx((0.09, 0.02 * np.sqrt(2.0), 0.25 * np.pi), abs=1e-7)
    assert x[0] == pytest.approx(np.pi, abs=1e-5)
    # a circle across the axis 90 mm up, nearest at x = pi: beyond the joint's limit the nearest
    # reachable point is at the limit
    across = lambda x: np.array([0.05 + 0.03 * np.cos(x[0]), 0.03 * np.sin(x[0]), 0.09])  # noqa: E731
    (s, d, _), x = closest_reach(across, [0.0], [2.5], tip, R, 0.09, [[1.0]])
    assert x[0] == pytest.approx(2.5, abs=1e-6)
    assert d == pytest.approx(float(np.hypot(0.05 + 0.03 * np.cos(2.5), 0.03 * np.sin(2.5))), abs=1e-9)


def test_the_ring_fingertips_reach_is_no_farther_than_a_grid_search_on_drakes_kinematics(drake_hand):
    """The ring fingertip's nearest approach to the pen's axis ~90 mm up at the grasp, against a
    grid over its four joints (Drake's kinematics): no grid point within 3 mm of that height
    comes nearer; the result (about 22 mm from the axis, 6 mm beyond a 12 mm pad's touch) is
    re-evaluated by Drake at the joints found."""
    plant, context = drake_hand
    g = grasp.tripod_geometry()
    ring = np.array(RING_JOINTS)
    lower, upper = plant.GetPositionLowerLimits()[ring], plant.GetPositionUpperLimits()[ring]
    q0 = np.asarray(DEFAULT_GRASP, dtype=float)

    def position(x):
        q = q0.copy()
        q[ring] = x
        return _points(plant, context, q, ["link_11_tip"])[0]

    (s, d, _), x = closest_reach(position, lower, upper, g.p_WTip, g.R_WPn, 0.09,
                                 [(0.0, 1.0, 1.0, 1.0), (0.4, 0.9, 1.2, 0.6)])
    assert np.all(x >= lower - 1e-12) and np.all(x <= upper + 1e-12)
    assert barrel_coordinates(position(x), g.p_WTip, g.R_WPn)[0, 1] == pytest.approx(d, abs=1e-12)
    grid = [np.linspace(lo, hi, 7) for lo, hi in zip(lower, upper)]
    near = [barrel_coordinates(position(np.array(c)), g.p_WTip, g.R_WPn)[0] for c in itertools.product(*grid)]
    near = np.array([r[1] for r in near if abs(r[0] - 0.09) < 0.003])
    assert near.size > 0
    assert d <= near.min() + 1e-6
    assert abs(s - 0.09) < 0.003
    assert d > grasp.PEN_RADIUS + grasp.PAD_RADIUS  # a 12 mm pad there does not touch the barrel
