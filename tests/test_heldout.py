"""Held-out evaluation: each score and estimator against an independent oracle."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import minimize
from scipy.stats import multivariate_normal

from cewrite_drake.errors import UserError
from cewrite_drake.learning.data import load_lasa
from cewrite_drake.learning.encode import heldout_nll
from cewrite_drake.learning.heldout import (
    PerTimeGaussian, cost_model_gaussian, gaussian_log_density, leave_one_out, letter_scale, mean_covariance_model,
    rmse, tangent_normal_model, variance_floor,
)
from cewrite_drake.numerics.frames import local_to_global, tangent_normal

from conftest import cost_model


def _random_spd(rng, T):
    A = rng.normal(size=(T, 2, 2))
    return A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(2)


def _curved_demos(rng, D=7, T=40, tangent_std=0.3, normal_std=0.05):
    """Demos spread about a curve, independently along its tangent and normal."""
    s = np.linspace(0, 1, T)
    curve = np.stack([10 * s, 3 * np.sin(3 * s)], axis=1)
    tangent, normal = tangent_normal(curve)
    return (curve + tangent_std * rng.normal(size=(D, T, 1)) * tangent
            + normal_std * rng.normal(size=(D, T, 1)) * normal)


def test_log_density_matches_scipy(rng):
    T = 25
    mean, cov = rng.normal(size=(T, 2)), _random_spd(rng, T)
    x = rng.normal(size=(T, 2))
    expected = [multivariate_normal(mean[t], cov[t]).logpdf(x[t]) for t in range(T)]
    np.testing.assert_allclose(gaussian_log_density(x, mean, cov), expected, rtol=1e-12, atol=1e-12)
    model = PerTimeGaussian(mean, cov)
    assert model.loglik_per_step(x) == pytest.approx(np.mean(expected), rel=1e-12)
    # Batched: several trajectories at once, the same numbers.
    xs = rng.normal(size=(3, T, 2))
    np.testing.assert_allclose(gaussian_log_density(xs, mean, cov)[1], gaussian_log_density(xs[1], mean, cov))


def test_rmse_is_the_root_mean_squared_point_distance():
    mean = np.zeros((4, 2))
    x = np.array([[3.0, 4.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])  # one point 5 away
    assert rmse(mean, x) == pytest.approx(np.sqrt(25 / 4))
    assert PerTimeGaussian(mean, np.tile(np.eye(2), (4, 1, 1))).rmse(x) == pytest.approx(2.5)


def test_cost_model_is_the_boltzmann_distribution_of_its_cost(rng):
    """exp(-J)/Z of eq. (3): minus the held-out NLL of encode.py, and scipy at covariance (2Q)^-1."""
    T = 30
    s = np.linspace(0, 1, T)
    x_ref = np.stack([20 * s, 5 * np.sin(4 * s)], axis=1)
    q_local = np.exp(rng.normal(size=(T, 2)))
    model = cost_model_gaussian(cost_model(x_ref, q_local))
    demo = x_ref + rng.normal(size=(T, 2))
    Q = local_to_global(q_local, *tangent_normal(x_ref))
    assert model.log_density(demo).sum() == pytest.approx(-heldout_nll(x_ref, Q, demo), rel=1e-10)
    t = 7
    assert model.log_density(demo)[t] == pytest.approx(
        multivariate_normal(x_ref[t], np.linalg.inv(2 * Q[t])).logpdf(demo[t]), rel=1e-10)


def _brute_force_nll(points, mean, cov):
    return -np.sum(multivariate_normal(mean, cov, allow_singular=False).logpdf(points))


def test_tangent_normal_model_is_the_ml_fit_in_the_means_frame(rng):
    """Per time step: scipy's numerical ML over (m, v_tan, v_nor >= floor) with the frame held at
    the closed form's mean, against the closed form."""
    demos = _curved_demos(rng)
    floor = 0.01**2
    model = tangent_normal_model(demos, floor=floor)
    tangent, normal = tangent_normal(demos.mean(axis=0))
    for t in (0, 13, 39):
        R = np.stack([tangent[t], normal[t]], axis=1)
        pts = demos[:, t]

        def nll(p):
            v = floor + np.exp(p[2:])  # v >= floor by construction
            return _brute_force_nll(pts, p[:2], R @ np.diag(v) @ R.T)

        res = minimize(nll, np.r_[pts[0], 0.0, 0.0], method="Nelder-Mead",
                       options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000, "maxfev": 20000})
        m = res.x[:2]
        cov = R @ np.diag(floor + np.exp(res.x[2:])) @ R.T
        np.testing.assert_allclose(model.mean[t], m, atol=1e-5)
        np.testing.assert_allclose(model.cov[t], cov, rtol=1e-3, atol=1e-6)
        assert _brute_force_nll(pts, model.mean[t], model.cov[t]) <= res.fun + 1e-8


def test_floors_are_the_constrained_ml_estimate(rng):
    """Where the demos meet (spread below the floor), clipping is the ML fit among covariances
    S = floor I + L L^T (all eigenvalues >= floor): scipy's numerical ML as the oracle."""
    T, D = 3, 6
    pts = rng.normal(size=(D, T, 2)) * np.array([1.0, 0.004])  # nearly a line: one tiny eigenvalue
    floor = 0.05**2
    model = mean_covariance_model(pts, floor=floor)
    for t in range(T):
        def nll(p):
            L = np.array([[p[2], 0.0], [p[3], p[4]]])
            return _brute_force_nll(pts[:, t], p[:2], floor * np.eye(2) + L @ L.T)

        res = minimize(nll, np.r_[0.0, 0.0, 1.0, 0.0, 0.1], method="BFGS", options={"gtol": 1e-10})
        assert _brute_force_nll(pts[:, t], model.mean[t], model.cov[t]) == pytest.approx(res.fun, abs=1e-6)
        assert np.linalg.eigvalsh(model.cov[t]).min() == pytest.approx(floor)


def test_mean_covariance_model_without_a_binding_floor_is_numpys_biased_covariance(rng):
    demos = rng.normal(size=(9, 5, 2)) @ np.array([[1.0, 0.5], [0.0, 1.0]])
    model = mean_covariance_model(demos, floor=1e-12)
    for t in range(5):
        np.testing.assert_allclose(model.cov[t], np.cov(demos[:, t].T, bias=True), rtol=1e-10)
    np.testing.assert_allclose(model.mean, demos.mean(axis=0))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), rho=st.floats(-0.95, 0.95))
def test_nested_families_rank_on_their_training_data(seed, rho):
    """On the data they were fitted to, the full covariance (the larger family) scores at least the
    diagonal-in-frame one, which scores at least an isotropic Gaussian of the same variance sum."""
    rng = np.random.default_rng(seed)
    cov = np.array([[1.0, rho], [rho, 1.0]]) * 0.2
    s = np.linspace(0, 1, 12)
    curve = np.stack([5 * s, np.sin(2 * s)], axis=1)
    demos = curve + rng.multivariate_normal(np.zeros(2), cov, size=(6, 12))
    floor = 1e-6
    full, diag = mean_covariance_model(demos, floor), tangent_normal_model(demos, floor)
    iso_cov = np.trace(diag.cov, axis1=1, axis2=2)[:, None, None] / 2 * np.eye(2)
    iso = PerTimeGaussian(diag.mean, iso_cov)
    ll = lambda m: sum(m.loglik_per_step(d) for d in demos)  # noqa: E731
    assert ll(full) >= ll(diag) - 1e-9
    assert ll(diag) >= ll(iso) - 1e-9


def test_the_default_floor_is_the_encodings_and_lasa_ends_need_it():
    demos = load_lasa("GShape")
    train, held = leave_one_out(demos, 6)
    assert train.n_demos == 6 and train.indices == (0, 1, 2, 3, 4, 5)
    np.testing.assert_array_equal(held, demos.positions[6])
    s = letter_scale(train.positions)
    flat = train.positions.reshape(-1, 2)
    assert s == pytest.approx(0.5 * np.max(flat.max(0) - flat.min(0)))
    assert variance_floor(train.positions) == pytest.approx((1e-3 * s) ** 2)
    # Every LASA demo ends at the origin: the last step's spread is zero, held at the floor.
    model = tangent_normal_model(train)
    assert np.linalg.eigvalsh(model.cov[-1]).min() == pytest.approx(variance_floor(train.positions))
    assert np.isfinite(model.loglik_per_step(held))


def test_bad_input_is_a_user_error():
    with pytest.raises(UserError, match="positive definite"):
        PerTimeGaussian(np.zeros((3, 2)), np.zeros((3, 2, 2)))
    with pytest.raises(UserError, match="cov \\(T, 2, 2\\)"):
        PerTimeGaussian(np.zeros((3, 2)), np.zeros((4, 2, 2)))
    with pytest.raises(UserError, match="floor"):
        tangent_normal_model(np.zeros((3, 5, 2)), floor=0.0)
    with pytest.raises(UserError, match="out of range"):
        leave_one_out(load_lasa("GShape"), 7)
