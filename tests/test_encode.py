from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import spearmanr

from cewrite_drake.numerics.cost import PRECISION_MODELS
from cewrite_drake.numerics.frames import tangent_normal, weights_along
from cewrite_drake.learning.data import Demos, load_lasa, particle_demos
from cewrite_drake.learning.encode import EncodeSettings, EncodingProblem, encode, heldout_nll
from cewrite_drake.errors import UserError


@pytest.fixture(scope="module")
def g_train():
    return load_lasa("GShape").select(range(6))


@pytest.fixture(scope="module")
def g_model(g_train):
    """The paper's model (local-diagonal) on G."""
    return encode(g_train, EncodeSettings(seed=0, precision="local-diagonal"))


@pytest.fixture(scope="module")
def g_default(g_train):
    """The default model (local-full) on G."""
    return encode(g_train, EncodeSettings(seed=0))


def ml_theta(problem):
    """Parameters of the RBF fit of the demos' mean and the ML weights 1 / (2 var) around it."""
    th = problem.initial_theta()
    w = problem.basis_ref.fit(problem.t, problem.mean)
    th[problem.slices["x"]], th[problem.slices["y"]] = w[:, 0], w[:, 1]
    th = problem.constraints.project(th)
    x_ref, _ = problem.unpack(th)
    tangent, normal = tangent_normal(x_ref[0])
    dev = problem.demos - x_ref[0]
    var = np.stack([np.mean(np.sum(dev * tangent, -1) ** 2, 0), np.mean(np.sum(dev * normal, -1) ** 2, 0)], 1)
    log_q = np.clip(-np.log(2 * var + 1e-300), problem.log_q_min, problem.log_q_max)
    wq = problem.basis_w.fit(problem.t, log_q)
    th[problem.slices["tan"]], th[problem.slices["nor"]] = wq[:, 0], wq[:, 1]
    return th


def test_sampled_nll_approaches_the_closed_form_as_k_grows(g_train):
    demos = g_train.positions[:, ::5]  # 200 steps keep the K = 10000 case quick
    closed = EncodingProblem(demos, EncodeSettings(), np.random.default_rng(0))
    theta = ml_theta(closed)
    exact = closed.nll(theta[None])[0]
    errors = []
    for K in (10, 100, 1000, 10000):
        errs = [
            EncodingProblem(demos, EncodeSettings(partition="sampled", partition_samples=K),
                            np.random.default_rng(seed)).nll(theta[None])[0] - exact
            for seed in range(3)
        ]
        errors.append(np.mean(np.abs(errs)))
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    log_z_total = abs(closed.n_demos * np.sum(np.log(np.pi) - 0.5 * closed.unpack(theta[None])[1].sum(-1)))
    assert errors[-1] < 2e-3 * log_z_total, (errors, log_z_total)


def test_sampled_nll_is_bounded_below_even_for_huge_weights(g_train):
    """With the demos in the sample set, log Z_t >= logsumexp over the demos alone - log(K + D)."""
    s = replace(EncodeSettings(partition="sampled", partition_samples=50), min_std_fraction=1e-9)
    problem = EncodingProblem(g_train.positions, s, np.random.default_rng(1))
    theta = ml_theta(problem)
    D, K = problem.n_demos, 50
    bound = -D * np.sum(np.log((K + D) * np.exp(problem._partition_log_density).max(axis=1)))
    for boost in (0.0, 5.0, 10.0, 20.0):
        th = theta.copy()
        th[2 * s.n_basis_ref:] += boost  # scale Q up by e^boost
        nll = problem.nll(th[None])[0]
        assert np.isfinite(nll) and nll >= bound


def test_g_encoding_beats_the_straight_line_and_meets_the_targets(g_model, g_train):
    held_out = load_lasa("GShape").positions[6]
    mean = g_train.positions.mean(axis=0)
    # Far below the straight-line start.
    assert g_model.meta["final_nll"] < 0.6 * g_model.meta["initial_nll"]
    # The reported final NLL is eq. (9) of the returned x_ref and Q on the training demos, with
    # the closed-form log Z_t = log(pi) - log(det Q_t) / 2 (recomputed here from the artifact).
    e = g_train.positions - g_model.x_ref
    nll = np.einsum("dti,tij,dtj->", e, g_model.Q, e) + len(e) * np.sum(np.log(np.pi) - 0.5 * np.log(np.linalg.det(g_model.Q)))
    assert g_model.meta["final_nll"] == pytest.approx(nll, rel=1e-9)
    rmse = lambda x: np.sqrt(np.mean(np.sum((x - held_out) ** 2, axis=1)))  # noqa: E731
    line = mean[0] + g_model.t[:, None] * (mean[-1] - mean[0])
    assert rmse(g_model.x_ref) <= 1.05 * rmse(mean) < 0.5 * rmse(line)
    # q_nor ranks like the demos' normal precision (ends excluded).
    _, normal = tangent_normal(g_model.x_ref)
    var_nor = np.mean(np.sum((g_train.positions - mean) * normal, axis=-1) ** 2, axis=0)
    inner = slice(50, 950)
    assert spearmanr(g_model.q_local[inner, 1], 1 / var_nor[inner]).statistic >= 0.6
    # The learned cost explains the held-out demo better than the start did.
    assert heldout_nll(g_model.x_ref, g_model.Q, held_out) < heldout_nll(line, np.tile(np.eye(2) * 0.01, (1000, 1, 1)), held_out)


def test_endpoints_are_pinned_and_weights_are_the_closed_form_ml(g_model, g_train):
    mean = g_train.positions.mean(axis=0)
    np.testing.assert_allclose(g_model.x_ref[[0, -1]], mean[[0, -1]], atol=1e-9)
    # For a fixed reference the ML weight is 1 / (2 E[e_u^2]) along each axis u of the frame.
    tangent, normal = tangent_normal(g_model.x_ref)
    e = g_train.positions - g_model.x_ref
    ml_nor = 1 / (2 * np.mean(np.sum(e * normal, axis=-1) ** 2, axis=0))
    inner = slice(50, 950)
    assert np.median(np.abs(np.log(g_model.q_local[inner, 1] / ml_nor[inner]))) < 0.3


@pytest.mark.parametrize("precision", PRECISION_MODELS)
def test_synthetic_particle_shows_the_sec_iv_a_pattern(precision):
    demos = particle_demos(np.random.default_rng(0))
    m = encode(demos, EncodeSettings(seed=0, precision=precision))
    q_nor = weights_along(m.Q, *m.frames())[:, 1]  # n^T Q n: q_local[:, 1] for local-diagonal
    steps = np.arange(1000)
    w1 = (steps >= 300) & (steps <= 350)
    w2 = (steps >= 700) & (steps <= 750)
    outside = np.median(q_nor[~(w1 | w2)])
    assert np.median(q_nor[w1]) <= 0.5 * outside
    assert np.median(q_nor[w1]) < np.median(q_nor[w2]) < outside
    # x_ref stays nearly straight: deviation from the line <= 30 % of the demos' spread.
    y = demos.positions[..., 1]
    spread = np.abs(y).max()
    assert np.abs(m.x_ref[:, 1]).max() <= 0.3 * spread


def test_same_seed_same_arrays_and_another_seed_differs(g_train):
    s = EncodeSettings(iterations=15, seed=4)
    a, b = encode(g_train, s), encode(g_train, s)
    for name in ("x_ref", "Q", "q_local", "nll_history"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    c = encode(g_train, replace(s, seed=5))
    assert not np.array_equal(a.x_ref, c.x_ref)


def test_sampled_partition_runs_end_to_end(g_train):
    m = encode(g_train, EncodeSettings(partition="sampled", partition_samples=16, iterations=20))
    assert m.nll_history[-1] < m.nll_history[0]
    m.validate()


def test_cem_ends_no_worse_than_separable_cma_es_at_equal_evaluations():
    """The peer the issue names: pycma's separable CMA-ES on the same NLL and budget (pycma is
    in the test extra: this runs, it is not skipped)."""
    demos = load_lasa("NShape").select(range(6))
    # From the paper's straight line: the default local-full start is already the closed-form optimum.
    s = EncodeSettings(iterations=60, samples=16, start="line")
    cem, cma = encode(demos, s), encode(demos, replace(s, optimizer="cma"))
    assert cem.meta["evaluations"] == cma.meta["evaluations"] + 1 == 60 * 17 + 1
    assert cma.meta["final_nll"] < cma.meta["initial_nll"]
    assert cem.meta["final_nll"] <= cma.meta["final_nll"]


def test_demos_without_spread_encode_at_the_weight_bound():
    """Identical demos: the straight-line start's ML weight is infinite; it takes the upper bound of log q
    instead of failing (math domain error)."""
    t = np.linspace(0, 1, 50)
    for x in (np.zeros((50, 2)), np.stack([10 * t, np.sin(3 * t)], axis=1)):
        demos = Demos(np.stack([x, x, x]), float("nan"), "test")
        m = encode(demos, EncodeSettings(iterations=5))
        assert np.isfinite(m.meta["initial_nll"]) and np.isfinite(m.meta["final_nll"])
        m.validate()


@pytest.mark.parametrize(
    "kw, message",
    [({"iterations": -1}, "iterations"), ({"samples": 1}, "samples"), ({"partition": "mc"}, "partition"),
     ({"optimizer": "adam"}, "optimizer"), ({"smoothing": 0.0}, "smoothing"), ({"seed": -1}, "seed")],
)
def test_bad_settings(kw, message):
    with pytest.raises(UserError, match=message):
        EncodeSettings(**kw)


def test_default_model_weights_are_the_ml_of_the_regularised_covariance_and_meet_the_targets(g_default, g_train):
    """For a fixed reference and angle the ML weights are q_i = 1 / (2 (u_i^T S'_t u_i + (d_t . u_i)^2)),
    S'_t the regularised covariance (EncodingProblem.cov, shrunk toward its diagonal in the demos'
    mean's frame by the diagonal shrinkage chosen by leave-one-demo-out), u_i the model's principal
    axes, d_t the mean's offset from x_ref; the CEM's RBF-smooth weights are within a factor e^0.3
    of them (median over the inner steps)."""
    assert g_default.precision_model == "local-full" and np.any(g_default.phi_local != 0)
    problem = EncodingProblem(g_train.positions, EncodeSettings(), np.random.default_rng(0))
    assert problem.covariance == g_default.meta["covariance"]
    S = problem.cov * problem.scale**2  # demos' units
    d = g_train.positions.mean(axis=0) - g_default.x_ref
    inner = slice(50, 950)
    for u, q in zip(g_default.principal_frames(), g_default.q_local.T):
        ml = 1 / (2 * (np.einsum("ti,tij,tj->t", u, S, u) + np.sum(d * u, axis=1) ** 2))
        assert np.median(np.abs(np.log(q[inner] / ml[inner]))) < 0.3
    # Leave-one-out on demo 6: x_ref stays on the mean (the likelihoods are the benchmark's).
    held_out = load_lasa("GShape").positions[6]
    rmse = lambda x: np.sqrt(np.mean(np.sum((x - held_out) ** 2, axis=1)))  # noqa: E731
    assert rmse(g_default.x_ref) <= 1.05 * rmse(g_train.positions.mean(axis=0))
