"""The Allegro controller's opt-in force-design keys (issue 20, item 3): each off by default (the
shipped scenarios are unchanged) and each checked against an oracle here: the rigid twist, the
grasp map's own sums, the one-share split it generalises, a bound it must keep."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cewrite_drake.errors import UserError
from cewrite_drake.robots.allegro import grasp
from cewrite_drake.robots.allegro.config import AllegroRobot
from cewrite_drake.robots.allegro.systems import distribute, rolling_pen_twist

REAL_CONES = dict(friction_target=0.3, friction_design=0.4, friction_limit=0.45)


def _split(geometry, force, moment, paper_N=0.7):
    """base, force task, moment task, internal (each (3, 3)) and G of the nominal grasp, as the controller makes them."""
    o = geometry.pad_centres.mean(axis=0)
    G = grasp.grasp_map(geometry.contacts, o)
    G_pinv = np.linalg.pinv(G)
    base = -(G_pinv @ grasp.pen_wrench(geometry, o, paper_force_N=paper_N)).reshape(3, 3)
    f_sq = grasp.squeeze_forces(geometry.normals, 1.5).reshape(-1)
    internal = (f_sq - G_pinv @ (G @ f_sq)).reshape(3, 3)
    return base, (G_pinv[:, :3] @ force).reshape(3, 3), (G_pinv[:, 3:] @ moment).reshape(3, 3), internal, G


def test_rolling_twist_weighted_normals_are_exact_for_rigid_motion_and_blind_to_indentation(rng):
    """Any normal weight recovers a rigid motion of the pads with the pen exactly (the equations
    are consistent, so weighting rows does not move their solution); pads pressing into the
    barrel along their normals (no pen motion) move the estimate with the weight 1 and by the
    weight's share of that with a small one (the tangential rows see no motion)."""
    g = grasp.tripod_geometry()
    for _ in range(5):
        v, w = rng.normal(size=3) * 0.01, rng.normal(size=3)
        v_pads = v + np.cross(w, g.pad_centres - g.p_WTip)
        for weight in (1.0, 0.2, 1e-3):
            v_tip, w_est, _, _ = rolling_pen_twist(g.pad_centres, np.tile(w, (3, 1)), v_pads, g.p_WTip, g.axis,
                                                   grasp.PAD_RADIUS, weight)
            np.testing.assert_allclose(v_tip, v, atol=1e-10)
            np.testing.assert_allclose(w_est, w, atol=1e-7)
    rates = np.array([2e-3, 0.0, -5e-3])  # m/s into the barrel, unequal (pads of unequal modulus)
    v_pads = -rates[:, None] * g.normals
    full = rolling_pen_twist(g.pad_centres, np.zeros((3, 3)), v_pads, g.p_WTip, g.axis, grasp.PAD_RADIUS)
    small = rolling_pen_twist(g.pad_centres, np.zeros((3, 3)), v_pads, g.p_WTip, g.axis, grasp.PAD_RADIUS, 1e-3)
    assert np.linalg.norm(full[0]) > 1e-3  # the indentation reads as mm/s of pen motion
    assert np.linalg.norm(small[0]) < 1e-2 * np.linalg.norm(full[0])


def test_moment_after_force_transmits_the_whole_force_when_the_moment_is_beyond_the_cones():
    """A moment no cone holds (0.2 N m) with a force the grasp can hold (0.5 N): one share
    scales both down; served after the force, the pads transmit all of the force (the grasp
    map's force rows of the result: weight, paper and the task's force) and stay in the design
    cone. A moment and force that fit the target cone give the one-share result exactly."""
    g = grasp.tripod_geometry()
    section = dataclasses.replace(AllegroRobot(pen="physical"), **REAL_CONES)
    force, moment = np.array([0.5, 0.0, 0.0]), np.array([0.0, 0.2, 0.0])
    base, task_f, task_m, internal, G = _split(g, force, moment)
    basis = grasp.internal_force_basis(g.contacts)
    one = distribute(base, task_f + task_m, internal, g.normals, G, section, basis=basis)
    two = distribute(base, task_f, internal, g.normals, G, section, basis=basis, moment=task_m)
    w_ext = grasp.pen_wrench(g, g.pad_centres.mean(axis=0), paper_force_N=0.7)
    transmitted = G @ two.reshape(-1) + w_ext
    np.testing.assert_allclose(transmitted[:3], force, atol=1e-4)
    assert np.all(grasp.friction_ratio(two, g.normals) <= section.friction_design + 1e-4)
    assert np.linalg.norm((G @ one.reshape(-1) + w_ext)[:3]) < 0.5 * np.linalg.norm(force)
    small_f, small_m = np.array([0.02, 0.0, 0.0]), np.array([0.0, 1e-4, 0.0])
    base, task_f, task_m, internal, G = _split(g, small_f, small_m)
    np.testing.assert_allclose(distribute(base, task_f, internal, g.normals, G, section, basis=basis, moment=task_m),
                               distribute(base, task_f + task_m, internal, g.normals, G, section, basis=basis),
                               atol=1e-12)


@pytest.mark.parametrize("key, value", [("rolling_normal_weight", 0.0), ("rolling_normal_weight", 1.5),
                                        ("rotation_error_limit_rad", -0.1), ("task_force_limit_N", -1.0),
                                        ("joint_friction_feedforward_Nm", -0.01),
                                        ("lift_stiffness_N_per_m", float("nan"))])
def test_force_design_keys_out_of_range_are_refused_naming_the_key(key, value):
    section = dataclasses.replace(AllegroRobot(pen="physical"), **{key: value})
    with pytest.raises(UserError, match=key):
        section.validate()


def test_force_design_keys_default_off():
    """The defaults are today's controller: weight 1, one share, no limits, no feedforward."""
    s = AllegroRobot()
    assert (s.rolling_normal_weight, s.moment_after_force, s.rotation_error_limit_rad, s.task_force_limit_N,
            s.joint_friction_feedforward_Nm, s.lift_stiffness_N_per_m) == (1.0, False, 0.0, 0.0, 0.0, 0.0)
