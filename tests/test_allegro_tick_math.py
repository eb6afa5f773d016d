"""The controller's per-tick arithmetic written out in floats (issue 20, item 4) against
independent oracles: numpy's least squares, scipy's rotations, numpy's cross products and the
batched code paths, over generated cases."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from cewrite_drake.robots.allegro import grasp
from cewrite_drake.robots.allegro.kinematics import virtual_frame
from cewrite_drake.robots.allegro.systems import _exp_so3, _orthonormal, rolling_pen_twist


def test_rolling_pen_twist_is_the_least_squares_of_the_nine_contact_equations(rng):
    """The closed form (translation eliminated, Cramer's rule) equals numpy's lstsq of
    ``v_Tip + w x (c_i - p_WTip) = v_i + w_i x (c_i - p_i)`` (9 x 6), and the contacts lie on
    the barrel's surface towards each pad."""
    for _ in range(200):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        tip = rng.normal(size=3) * 0.01
        pads = tip + rng.uniform(0.02, 0.05, size=(3, 1)) * axis + rng.normal(size=(3, 3)) * 0.015
        w_pads, v_pads = rng.normal(size=(3, 3)), rng.normal(size=(3, 3)) * 0.1
        v_tip, w, contacts, normals = rolling_pen_twist(pads, w_pads, v_pads, tip, axis, 0.012)
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(normals @ axis, 0.0, atol=1e-12)
        np.testing.assert_allclose(contacts, pads - 0.012 * normals, atol=1e-15)
        A = np.vstack([np.hstack([np.eye(3), -grasp.skew(c - tip)]) for c in contacts])
        b = np.concatenate([v + np.cross(wi, c - p) for v, wi, c, p in zip(v_pads, w_pads, contacts, pads)])
        x = np.linalg.lstsq(A, b, rcond=None)[0]
        scale = 1.0 + np.abs(x).max()
        np.testing.assert_allclose(v_tip, x[:3], atol=1e-9 * scale)
        np.testing.assert_allclose(w, x[3:], atol=1e-9 * scale)


def test_exp_so3_is_scipys_rotation_vector_and_orthonormal_keeps_the_axis(rng):
    for size in (0.0, 1e-13, 1e-7, 1e-3, 0.3, 3.0):
        for _ in range(20):
            w = rng.normal(size=3)
            w = size * w / np.linalg.norm(w)
            np.testing.assert_allclose(_exp_so3(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-14)
    for _ in range(100):
        R0 = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        R = _orthonormal(R0 + rng.normal(size=(3, 3)) * 1e-6)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) > 0
        z = (R0 + 0.0)[:, 2]
        assert np.linalg.norm(np.cross(R[:, 2], z)) < 1e-5
        np.testing.assert_allclose(_orthonormal(R0), R0, atol=1e-14)  # a rotation stays itself


def test_grasp_map_bases_and_the_single_virtual_frame_agree_with_their_definitions(rng):
    for _ in range(100):
        c, o = rng.normal(size=(3, 3)), rng.normal(size=3)
        f = rng.normal(size=9)
        G = grasp.grasp_map(c, o)
        forces = f.reshape(3, 3)
        np.testing.assert_allclose(G @ f, np.concatenate([forces.sum(axis=0), np.cross(c - o, forces).sum(axis=0)]),
                                   atol=1e-12)
        B = grasp.internal_force_basis(c)
        np.testing.assert_allclose(G @ B, 0.0, atol=1e-12)  # internal forces: no net wrench
        assert np.linalg.matrix_rank(B) == 3
        n = rng.normal(size=(3, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        T = grasp.tangent_bases(n)
        for Ti, ni in zip(T, n):
            np.testing.assert_allclose(np.vstack([Ti, ni]) @ np.vstack([Ti, ni]).T, np.eye(3), atol=1e-12)
        one = virtual_frame(*c)
        batch = virtual_frame(c[None, 0], c[None, 1], c[None, 2])  # the batched path is the oracle
        np.testing.assert_allclose(one[0], batch[0][0], atol=1e-15)
        np.testing.assert_allclose(one[1], batch[1][0], atol=1e-15)


def test_friction_ratio_of_one_force_set_is_the_stacked_paths(rng):
    """One (3, 3) force set (the floats) against the same set inside a stack (numpy), pulling pads included."""
    for _ in range(200):
        n = rng.normal(size=(3, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        f = rng.normal(size=(3, 3))
        one, stacked = grasp.friction_ratio(f, n), grasp.friction_ratio(f[None], n)[0]
        assert np.array_equal(np.isinf(one), np.isinf(stacked))
        np.testing.assert_allclose(one[np.isfinite(one)], stacked[np.isfinite(stacked)], rtol=1e-12)
