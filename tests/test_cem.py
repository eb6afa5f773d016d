import numpy as np
import pytest

from cewrite_drake.numerics.cem import CrossEntropyMethod, minimize, soft_weights
from cewrite_drake.numerics.nullspace import LinearConstraints


def rotated_quadratic(P, condition, seed):
    rng = np.random.default_rng(seed)
    Qr, _ = np.linalg.qr(rng.standard_normal((P, P)))
    H = Qr @ np.diag(np.logspace(0, np.log10(condition), P)) @ Qr.T
    x_star = rng.uniform(-2, 2, P)
    return (lambda X: np.einsum("ni,ij,nj->n", X - x_star, H, X - x_star)), x_star


def rosenbrock(X):
    return np.sum(100 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1 - X[:, :-1]) ** 2, axis=1)


def test_minimises_a_rotated_ill_conditioned_quadratic():
    f, x_star = rotated_quadratic(10, 1e3, seed=3)
    r = minimize(f, np.zeros(10), 1.0, iterations=400, rng=np.random.default_rng(0),
                 n_samples=40, covariance="full", smoothing=0.5)
    assert r.fun < 1e-10
    np.testing.assert_allclose(r.x, x_star, atol=1e-5)


@pytest.mark.parametrize("dim", [2, 5])
def test_minimises_rosenbrock(dim):
    r = minimize(rosenbrock, -np.ones(dim), 0.5, iterations=2000, rng=np.random.default_rng(1),
                 n_samples=40, covariance="full", smoothing=0.5)
    np.testing.assert_allclose(r.x, np.ones(dim), atol=1e-4)


def test_local_credit_solves_a_separable_problem_in_high_dimension():
    """200 independent 1-D quadratics: with per-parameter costs each is solved on its own."""
    P = 200
    target = np.linspace(-3, 3, P)
    local = lambda X: (X - target) ** 2  # noqa: E731
    fun = lambda X: (local(X).sum(axis=1), local(X))  # noqa: E731
    r = minimize(fun, np.zeros(P), 1.0, iterations=150, rng=np.random.default_rng(0), n_samples=16, smoothing=0.5)
    np.testing.assert_allclose(r.x, target, atol=1e-3)
    # The same budget with one scalar weight per sample does much worse.
    r_scalar = minimize(lambda X: local(X).sum(axis=1), np.zeros(P), 1.0, iterations=150,
                        rng=np.random.default_rng(0), n_samples=16, smoothing=0.5, step_size_control=False)
    assert r_scalar.fun > 100 * r.fun


def test_projector_keeps_constraints_for_samples_and_mean():
    C = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -1.0]])
    cons = LinearConstraints(C, [1.0, 0.5])
    opt = CrossEntropyMethod(mean=cons.project(np.zeros(4)), sigma=1.0, rng=np.random.default_rng(0),
                             n_samples=20, projector=cons.projector())
    f = lambda X: np.sum((X - [3, -1, 2, 2]) ** 2, axis=1)  # noqa: E731
    for _ in range(30):
        X = opt.ask()
        np.testing.assert_allclose(cons.residual(X), 0, atol=1e-12)
        opt.tell(X, f(X))
        np.testing.assert_allclose(cons.residual(opt.mean), 0, atol=1e-12)


def test_soft_weights_order_and_normalisation():
    w = soft_weights(np.array([3.0, 1.0, 2.0, np.nan]), temperature=10.0)
    assert w[3] == 0.0
    np.testing.assert_allclose(w.sum(), 1.0)
    assert w[1] > w[2] > w[0]
    np.testing.assert_allclose(w[0] / w[1], np.exp(-10.0))
    np.testing.assert_allclose(soft_weights(np.ones(4), 10.0), 0.25)
    with pytest.raises(FloatingPointError):
        soft_weights(np.array([np.inf, np.nan]), 1.0)


def test_covariance_floor_is_respected():
    f = lambda X: np.sum(X**2, axis=1)  # noqa: E731
    r = minimize(f, np.ones(3), 1.0, iterations=300, rng=np.random.default_rng(0), n_samples=10,
                 sigma_floor=0.01, step_size_control=False)
    assert np.all(r.std >= 0.01 - 1e-15)


def test_same_seed_same_result_and_one_call_per_iteration():
    calls = []

    def f(X):
        calls.append(len(X))
        return np.sum((X - 1) ** 2, axis=1)

    a = minimize(f, np.zeros(4), 1.0, iterations=20, rng=np.random.default_rng(7), n_samples=8)
    b = minimize(f, np.zeros(4), 1.0, iterations=20, rng=np.random.default_rng(7), n_samples=8)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history, b.history)
    # 20 vectorised population calls (mean + 8 samples) and one final evaluation, for each run.
    assert calls[:21] == [9] * 20 + [1]
    assert a.evaluations == 20 * 9 + 1


def test_bad_options_are_refused():
    with pytest.raises(ValueError):
        CrossEntropyMethod(mean=np.zeros(2), sigma=1.0, rng=np.random.default_rng(0), n_samples=1)
    with pytest.raises(ValueError):
        CrossEntropyMethod(mean=np.zeros(2), sigma=-1.0, rng=np.random.default_rng(0))
    with pytest.raises(ValueError):
        CrossEntropyMethod(mean=np.zeros(2), sigma=1.0, rng=np.random.default_rng(0), smoothing=0.0)
    opt = CrossEntropyMethod(mean=np.zeros(2), sigma=1.0, rng=np.random.default_rng(0))
    with pytest.raises(ValueError):
        opt.tell(np.zeros((64, 2)), np.zeros(64))  # no ask() before
