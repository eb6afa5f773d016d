"""A wrench the Allegro controller is told of (``known_wrench``: a study's fourth contact,
benchmarks/allegro_ideal_support.py) enters the pen's balance: the commanded pad forces change by
exactly what balances it (the grasp map of the controller's own contacts), and the hook is given
the controller's estimate and its reference, kappa(q_ref)."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from cewrite_drake.robots.allegro import grasp, systems
from cewrite_drake.robots.allegro.config import AllegroRobot
from cewrite_drake.robots.allegro.kinematics import TRIPOD_TIPS, virtual_frame, writing_hand
from cewrite_drake.robots.allegro.model import RING_JOINTS, hand_plant


def _controller(hand, known_wrench=None):
    # the control's cones (0.5 / 0.8 / 0.9): small wrenches leave every pad inside the target cone
    section = dataclasses.replace(AllegroRobot(), friction_design=0.8, friction_target=0.5, friction_limit=0.9)
    geometry = grasp.tripod_geometry(hand.pen_tip0)
    _, R_V0 = virtual_frame(*hand.fk.tip_positions(hand.q0))
    return systems.ObjectImpedanceController(
        hand_plant(), TRIPOD_TIPS, X_WPen0=RigidTransform(RotationMatrix(geometry.R_WPn), geometry.p_WTip),
        p_VTip=hand.p_VP, R_V0=R_V0, pad_radius=grasp.PAD_RADIUS, pen_mass=grasp.PEN_MASS, com_s=grasp.PEN_COM_S,
        q_ring=RING_JOINTS, period=0.004, section=section, known_wrench=known_wrench)


def test_a_told_wrench_changes_the_pad_forces_by_what_balances_it(rng):
    hand = writing_hand()
    geometry = grasp.tripod_geometry(hand.pen_tip0)
    plain = _controller(hand)
    for _ in range(5):
        q = hand.q0 + rng.normal(size=16) * 0.005
        x = np.concatenate([geometry.p_WTip + rng.normal(size=3) * 2e-4, geometry.R_WPn.reshape(-1)])
        q_ref = q + rng.normal(size=16) * 0.001
        args = (x, q, np.zeros(16), q_ref, np.zeros(16), np.diag([300.0, 300.0]).reshape(-1), np.full(4, 1.0))
        w = np.concatenate([rng.normal(size=3) * 0.1, rng.normal(size=3) * 1e-3])
        seen = []

        def told(tip, R, tip_ref, R_ref, o, w=w, seen=seen):
            seen.append((tip.copy(), R.copy(), tip_ref.copy(), o.copy()))
            return w

        tau0, f0 = plain.command(*args)
        tau1, f1 = _controller(hand, told).command(*args)
        tip, R, tip_ref, o = seen[0]
        np.testing.assert_array_equal(tip, x[:3])
        np.testing.assert_array_equal(R, x[3:].reshape(3, 3))
        np.testing.assert_allclose(tip_ref, hand.kappa.pen(q_ref), atol=1e-12)
        # the contacts the controller balanced on: the estimate's, from the pads at q (Drake's kinematics)
        pads = plain._kinematics.pads(q, np.zeros(16))
        _, _, contacts, _ = systems.rolling_pen_twist(pads[0], pads[2], pads[3], tip, R[:, 2], grasp.PAD_RADIUS)
        G = grasp.grasp_map(contacts, o)
        np.testing.assert_allclose(G @ (f1 - f0).reshape(-1), -w, atol=1e-9)
        assert not np.allclose(tau1, tau0)  # the fingers press differently


def test_no_told_wrench_is_the_controller_as_it_was():
    hand = writing_hand()
    geometry = grasp.tripod_geometry(hand.pen_tip0)
    x = np.concatenate([geometry.p_WTip, geometry.R_WPn.reshape(-1)])
    args = (x, hand.q0, np.zeros(16), hand.q0, np.zeros(16), np.diag([300.0, 300.0]).reshape(-1), np.full(4, 1.0))
    tau0, f0 = _controller(hand).command(*args)
    tau1, f1 = _controller(hand, lambda *a: np.zeros(6)).command(*args)
    np.testing.assert_array_equal(tau0, tau1)
    np.testing.assert_array_equal(f0, f1)
