import numpy as np
from hypothesis import given, settings, strategies as st

from cewrite_drake.numerics.nullspace import LinearConstraints, nullspace_basis
from cewrite_drake.numerics.rbf import RBFBasis


@given(
    m=st.integers(4, 40),
    times=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=3, unique=True),
    seed=st.integers(0, 2**31 - 1),
)
@settings(max_examples=60, deadline=None)
def test_point_constraints_hold_exactly_for_every_sample(m, times, seed):
    """Eq. (8): omega + R delta passes through the constrained points for any delta."""
    rng = np.random.default_rng(seed)
    basis = RBFBasis(m)
    C = basis.features(times)  # (c, M): x(t_c) = Phi(t_c) omega
    # Points some trajectory of the basis passes through (two nearly equal times with different
    # points would be unreachable for any smooth trajectory).
    b = C @ rng.uniform(-50, 50, m)
    cons = LinearConstraints(C, b)
    samples = cons.sample(rng.standard_normal(m) * 10, rng.uniform(0.01, 5.0, m), 200, rng)
    np.testing.assert_allclose(samples @ C.T, np.broadcast_to(b, (200, len(times))), atol=1e-9)
    # And through the R of eq. (8) directly, with arbitrary delta.
    R = cons.basis()
    omega = cons.project(np.zeros(m))
    delta = rng.standard_normal((50, R.shape[1])) * 100
    np.testing.assert_allclose((omega + delta @ R.T) @ C.T, np.broadcast_to(b, (50, len(times))), atol=1e-8)


def test_basis_is_orthonormal_and_spans_the_nullspace(rng):
    C = rng.standard_normal((3, 9))
    R = nullspace_basis(C)
    assert R.shape == (9, 6)
    np.testing.assert_allclose(R.T @ R, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(C @ R, 0, atol=1e-12)


def test_rank_deficient_constraints_keep_the_right_dimension(rng):
    c = rng.standard_normal(6)
    C = np.vstack([c, 2 * c])  # the same constraint twice
    assert nullspace_basis(C).shape == (6, 5)


def test_project_is_the_nearest_feasible_point(rng):
    C = rng.standard_normal((2, 5))
    b = rng.standard_normal(2)
    cons = LinearConstraints(C, b)
    x = rng.standard_normal(5)
    p = cons.project(x)
    np.testing.assert_allclose(C @ p, b, atol=1e-12)
    # x - p is orthogonal to the nullspace (least-norm correction).
    np.testing.assert_allclose(cons.basis().T @ (x - p), 0, atol=1e-12)
