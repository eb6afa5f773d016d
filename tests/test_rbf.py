import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cewrite_drake.numerics.rbf import RBFBasis


@given(st.integers(2, 60), st.floats(0.3, 3.0))
@settings(max_examples=40, deadline=None)
def test_features_are_a_partition_of_unity(m, width):
    t = np.linspace(0, 1, 257)
    phi = RBFBasis(m, width).features(t)
    assert phi.shape == (257, m)
    assert np.all(phi >= 0)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, atol=1e-12)


def test_features_match_eq6_directly():
    basis = RBFBasis(7, 0.8)
    t = np.array([0.0, 0.13, 0.5, 0.99])
    c = np.linspace(0, 1, 7)
    alpha = 1.0 / (2 * (0.8 / 6) ** 2)
    for i, ti in enumerate(t):
        g = np.exp(-alpha * (ti - c) ** 2)
        np.testing.assert_allclose(basis.features(t)[i], g / g.sum(), rtol=1e-12)


def test_fit_reproduces_a_function_in_the_span():
    basis = RBFBasis(12)
    t = np.linspace(0, 1, 300)
    w = np.random.default_rng(0).standard_normal((12, 2))
    np.testing.assert_allclose(basis.fit(t, basis.features(t) @ w), w, atol=1e-8)


def test_bad_basis_is_refused():
    with pytest.raises(ValueError):
        RBFBasis(1)
    with pytest.raises(ValueError):
        RBFBasis(5, 0.0)
