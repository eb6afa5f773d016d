"""What a grasp of the pen can carry (issue 20, item 3): grasp.wrench_capacity / grasp_capacity
against closed forms and against an independent search (studies.push_capacity: bisection on the
feasibility of the controller's cone program), the controller's program's share against the
capacity, candidate contact geometries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cewrite_drake.robots.allegro import grasp
from cewrite_drake.studies import push_capacity


def _ring(k=3, s=0.04):
    """k contacts evenly round the barrel at one height s [m] (a symmetric grasp with closed forms)."""
    return grasp.tripod_geometry(contact_s=(s,) * k, contact_phi=tuple(2 * np.pi * i / k for i in range(k)))


@pytest.mark.parametrize("k", [3, 4])
def test_capacity_along_and_about_the_axis_of_a_symmetric_ring_is_k_mu_n_max(k):
    """k pads evenly round the barrel, no weight, no paper: every pad can press ``max_normal`` and
    spend all of its friction along the axis (force k mu N) or round it (moment k mu N r); the
    pads' normal forces cancel by symmetry. Across the pen, a force is the pads' unequal
    pressing plus friction, bounded by k N (1 + mu) (every pad at its largest force)."""
    g = _ring(k)
    mu, n_max = 0.4, 5.0
    z = g.axis
    along = grasp.grasp_capacity(g, np.r_[z, 0, 0, 0], friction=mu, max_normal=n_max, paper_force_N=0.0, mass=0.0)
    spin = grasp.grasp_capacity(g, np.r_[0, 0, 0, z], friction=mu, max_normal=n_max, paper_force_N=0.0, mass=0.0)
    assert along == pytest.approx(k * mu * n_max, rel=1e-6)
    assert spin == pytest.approx(k * mu * n_max * grasp.PEN_RADIUS, rel=1e-6)
    across = grasp.grasp_capacity(g, np.r_[g.R_WPn[:, 0], 0, 0, 0], friction=mu, max_normal=n_max,
                                  paper_force_N=0.0, mass=0.0)
    assert 0.5 * n_max < across <= k * n_max * math.hypot(1.0, mu) + 1e-6


def test_push_capacity_matches_the_bisection_on_the_cone_programs_feasibility():
    """A push on the tip: the pads must carry minus its wrench; the maximised share equals the
    largest push for which studies.push_capacity's bisection finds any forces in the cones."""
    g = grasp.tripod_geometry()
    o = g.contacts.mean(axis=0)
    for d in ([-1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, 0.6, 0.8]):
        d = np.asarray(d) / np.linalg.norm(d)
        for mu in (1.0, 0.4):
            cap = grasp.grasp_capacity(g, -grasp.tip_push_wrench(g, o, d), friction=mu, max_normal=5.0,
                                       paper_force_N=0.7)
            assert cap == pytest.approx(push_capacity(g, d, paper_force_N=0.7, friction=mu, max_normal=5.0), abs=1e-6)


def test_the_controllers_program_reports_at_most_the_capacity_and_reaches_it_when_the_share_weighs_more():
    """ConeProgram trades the task's share against the internal force's size: its share is never
    above the capacity, is below it by a margin with the controller's weight 1e3 on a moment across
    the pen, and equals it (to 1e-3) with a weight that dominates."""
    g = grasp.tripod_geometry()
    o = g.pad_centres.mean(axis=0)
    G = grasp.grasp_map(g.contacts, o)
    G_pinv = np.linalg.pinv(G)
    base = -(G_pinv @ grasp.pen_wrench(g, o, paper_force_N=0.7)).reshape(3, 3)
    f_sq = grasp.squeeze_forces(g.normals, 1.5).reshape(-1)
    internal = (f_sq - G_pinv @ (G @ f_sq)).reshape(3, 3)
    basis = grasp.internal_force_basis(g.contacts)
    w = np.r_[0, 0, 0, g.R_WPn[:, 0]]  # 1 N m across the pen: beyond any share 1
    task = (G_pinv @ w).reshape(3, 3)
    cap = grasp.wrench_capacity(base + internal, g.normals, basis, task, 0.4, 5.0)
    program = grasp.ConeProgram(3, 3)
    shipped = program.solve(base + internal, g.normals, basis, 0.4, 5.0, task=task)[1]
    dominant = program.solve(base + internal, g.normals, basis, 0.4, 5.0, task=task, share_weight=1e7)[1]
    assert shipped <= cap + 1e-6
    assert shipped < 0.8 * cap
    assert dominant == pytest.approx(cap, rel=1e-3)


def test_the_tripod_needs_the_paper_a_fourth_contact_on_top_does_not():
    """Without the paper's reaction the shipped tripod carries almost no moment that lifts the tip
    (its index pad, on top, is pressed by the paper's moment only: the internal squeeze presses it
    0.13 N of 1.5); a fourth contact on the barrel's upper side 90 mm up carries ten times more."""
    g = grasp.tripod_geometry()
    lift = np.r_[0, 0, 0, -g.R_WPn[:, 1]]
    on_paper = grasp.grasp_capacity(g, lift, friction=0.4, max_normal=5.0, paper_force_N=0.7, squeeze_N=1.5)
    lifted = grasp.grasp_capacity(g, lift, friction=0.4, max_normal=5.0, paper_force_N=0.0, squeeze_N=1.5)
    assert lifted < 0.2 * on_paper
    four = grasp.tripod_geometry(contact_s=(*grasp.CONTACT_S, 0.09), contact_phi=(*grasp.CONTACT_PHI, 0.0))
    assert grasp.grasp_capacity(four, lift, friction=0.4, max_normal=5.0, paper_force_N=0.0) > 10 * lifted


def test_candidate_geometry_places_pads_on_the_barrel():
    """tripod_geometry with the shipped contacts is the default; with others each pad centre lies
    the pen's radius plus the pad's, less the preload, from the axis at its height."""
    g0 = grasp.tripod_geometry()
    g1 = grasp.tripod_geometry(contact_s=grasp.CONTACT_S, contact_phi=grasp.CONTACT_PHI)
    np.testing.assert_array_equal(g0.pad_centres, g1.pad_centres)
    s, phi = (0.05, 0.03, 0.04, 0.1), (2.0, 0.0, -2.0, 0.3)
    g = grasp.tripod_geometry(contact_s=s, contact_phi=phi)
    r = g.pad_centres - g.p_WTip
    along = r @ g.axis
    np.testing.assert_allclose(along, s, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(r - np.outer(along, g.axis), axis=1),
                               grasp.PEN_RADIUS + grasp.PAD_RADIUS - grasp.PAD_PRELOAD, atol=1e-12)
    with pytest.raises(ValueError):
        grasp.tripod_geometry(contact_s=(0.03, 0.04), contact_phi=(0.0,))
