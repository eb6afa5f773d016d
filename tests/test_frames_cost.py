import numpy as np
from hypothesis import given, settings, strategies as st
from scipy import integrate

from cewrite_drake.numerics.cost import local_costs, log_partition_closed_form, trajectory_cost
from cewrite_drake.numerics.frames import local_to_global, principal_axes, tangent_normal, weights_along


def test_frames_of_a_circle_are_orthonormal_and_follow_the_motion():
    s = np.linspace(0, 2 * np.pi, 400)
    x = np.stack([np.cos(s), np.sin(s)], axis=1)
    tangent, normal = tangent_normal(x)
    np.testing.assert_allclose(np.linalg.norm(tangent, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(tangent * normal, axis=1), 0.0, atol=1e-12)
    # Counter-clockwise motion: tangent (-sin, cos), normal points to the centre.
    np.testing.assert_allclose(tangent[5:-5], np.stack([-np.sin(s), np.cos(s)], 1)[5:-5], atol=1e-3)
    np.testing.assert_allclose(normal[5:-5], -x[5:-5], atol=1e-3)
    # det [tangent, normal] = +1: a rotation.
    np.testing.assert_allclose(tangent[:, 0] * normal[:, 1] - tangent[:, 1] * normal[:, 0], 1.0)


def test_standstill_takes_the_nearest_defined_tangent():
    x = np.zeros((20, 2))
    x[5:15, 0] = np.arange(10.0)  # at rest, moves along +x, at rest again
    x[15:, 0] = 9.0
    x[:5, 0] = 0.0
    tangent, _ = tangent_normal(x)
    np.testing.assert_allclose(tangent, np.tile([1.0, 0.0], (20, 1)))
    # A trajectory that never moves gets the x axis rather than NaN.
    np.testing.assert_allclose(tangent_normal(np.ones((10, 2)))[0], np.tile([1.0, 0.0], (10, 1)))


@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=30, deadline=None)
def test_cost_equals_a_direct_loop(seed):
    """Eq. (3): C_t = (x_t - x_ref_t)^T Q_t (x_t - x_ref_t), Q_t = R_t diag(q) R_t^T."""
    rng = np.random.default_rng(seed)
    T = 30
    x_ref = np.cumsum(rng.standard_normal((T, 2)), axis=0)
    x = x_ref + rng.standard_normal((T, 2))
    q = rng.uniform(0.1, 10, (T, 2))
    tangent, normal = tangent_normal(x_ref)
    expected = []
    for k in range(T):
        R = np.column_stack([tangent[k], normal[k]])
        Q = R @ np.diag(q[k]) @ R.T
        e = x[k] - x_ref[k]
        expected.append(e @ Q @ e)
    np.testing.assert_allclose(local_costs(x, x_ref, q), expected, rtol=1e-10)
    np.testing.assert_allclose(trajectory_cost(x, x_ref, q), np.sum(expected), rtol=1e-10)
    Q = local_to_global(q, tangent, normal)
    np.testing.assert_allclose(Q, np.swapaxes(Q, 1, 2))
    np.testing.assert_allclose(np.linalg.eigvalsh(Q), np.sort(q, axis=1), rtol=1e-10)


def test_closed_form_log_partition_equals_a_numerical_integral():
    angle = 0.7
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    for q in ([0.5, 3.0], [2.0, 2.0], [0.05, 0.8]):
        Q = R @ np.diag(q) @ R.T
        c = np.array([1.0, -2.0])
        half = 12.0 / np.sqrt(min(q))
        value, err = integrate.dblquad(
            lambda y, x: np.exp(-(np.array([x, y]) - c) @ Q @ (np.array([x, y]) - c)),
            c[0] - half, c[0] + half, c[1] - half, c[1] + half, epsabs=1e-12, epsrel=1e-10,
        )
        np.testing.assert_allclose(log_partition_closed_form(np.log(q)), np.log(value), rtol=1e-7, atol=1e-9)


def _rotation(angle):
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=30, deadline=None)
def test_turned_cost_equals_the_rotation_of_the_tangent_angle_plus_phi(seed):
    """local-full: Q_t = R(theta_t + phi_t) diag(q) R(theta_t + phi_t)^T, theta_t = atan2 of the
    tangent, built here from explicit rotation matrices; phi = 0 is the paper's cost."""
    rng = np.random.default_rng(seed)
    T = 25
    x_ref = np.cumsum(rng.standard_normal((T, 2)), axis=0)
    x = x_ref + rng.standard_normal((T, 2))
    q = rng.uniform(0.1, 10, (T, 2))
    phi = rng.uniform(-4, 4, T)
    tangent, normal = tangent_normal(x_ref)
    theta = np.arctan2(tangent[:, 1], tangent[:, 0])
    Qs = np.stack([_rotation(theta[k] + phi[k]) @ np.diag(q[k]) @ _rotation(theta[k] + phi[k]).T for k in range(T)])
    e = x - x_ref
    np.testing.assert_allclose(local_costs(x, x_ref, q, phi_local=phi), np.einsum("ti,tij,tj->t", e, Qs, e), rtol=1e-10)
    np.testing.assert_allclose(local_to_global(q, *principal_axes(tangent, normal, phi)), Qs, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(local_costs(x, x_ref, q, phi_local=np.zeros(T)), local_costs(x, x_ref, q))
    u1, u2 = principal_axes(tangent, normal, phi)
    # [u1, u2] is a rotation (det +1), and turning by pi/2 swaps the axes: u1 -> normal.
    np.testing.assert_allclose(u1[:, 0] * u2[:, 1] - u1[:, 1] * u2[:, 0], 1.0)
    np.testing.assert_allclose(principal_axes(tangent, normal, np.full(T, np.pi / 2))[0], normal, atol=1e-12)


def test_weights_along_the_frame_are_q_local_for_the_paper_model_and_rotate_for_a_turned_one():
    s = np.linspace(0, 2, 60)
    x_ref = np.stack([np.cos(s), np.sin(s)], axis=1)
    tangent, normal = tangent_normal(x_ref)
    q = np.stack([np.full(60, 0.5), np.full(60, 4.0)], axis=1)
    np.testing.assert_allclose(weights_along(local_to_global(q, tangent, normal), tangent, normal), q)
    # At 45 degrees both directions see the mean of the principal weights.
    Q = local_to_global(q, *principal_axes(tangent, normal, np.full(60, np.pi / 4)))
    np.testing.assert_allclose(weights_along(Q, tangent, normal), np.full((60, 2), 2.25))
