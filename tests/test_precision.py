"""The local-full precision (issue 12): Q_t = R(theta_t + phi_t) diag(q_1, q_2) R^T, learned by
the same CEM, stored in the artifact and used downstream (decoding cost, KUKA gains)."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.ndimage import uniform_filter1d
from scipy.stats import multivariate_normal

from cewrite_drake.artifacts import CostModel
from cewrite_drake.cli import main
from cewrite_drake.errors import UserError
from cewrite_drake.learning.data import Demos, load_lasa
from cewrite_drake.learning.decode import DecodeSettings, DecodingProblem
from cewrite_drake.learning.letters import LetterSource, load_cost
from cewrite_drake.learning.encode import DIAGONAL_SHRINKAGE_CANDIDATES, EncodeSettings, EncodingProblem, encode, heldout_nll
from cewrite_drake.learning.heldout import leave_one_out, local_full_model, tangent_normal_model, variance_floor
from cewrite_drake.numerics.covariance import regularised_covariance, select_diagonal_shrinkage
from cewrite_drake.numerics.cost import local_costs
from cewrite_drake.numerics.frames import WritingPlane, local_to_global, principal_axes, tangent_normal
from cewrite_drake.robots.kuka.config import KukaRobot
from cewrite_drake.robots.kuka.plan import R_WL, _height, make_plan
from cewrite_drake.simulation.scenario import load_scenario, shipped_scenarios


def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def turned_model(base: CostModel, phi) -> CostModel:
    """``base`` with its weights turned by ``phi`` (T,) from the tangent: a local-full model."""
    phi = np.asarray(phi, dtype=float)
    Q = local_to_global(base.q_local, *principal_axes(*tangent_normal(base.x_ref), phi))
    return CostModel(t=base.t, x_ref=base.x_ref, Q=Q, q_local=base.q_local, demos=base.demos,
                     nll_history=base.nll_history, meta={**base.meta, "precision_model": "local-full"}, phi_local=phi)


@pytest.fixture(scope="module")
def g_small():
    return load_lasa("GShape").select(range(6)).positions[:, ::10]  # (6, 100, 2)


def _random_theta(problem, rng):
    theta = problem.initial_theta() + 0.3 * problem.initial_sigma() * rng.standard_normal(problem.n_params)
    return problem.constraints.project(theta)


@pytest.mark.parametrize("precision", ["local-diagonal", "local-full"])
@pytest.mark.parametrize("regularised", [False, True])
def test_the_cem_objective_is_the_brute_force_nll_of_the_demos(g_small, precision, regularised, rng):
    """Oracle: sum over demos of the NLL under exp(-J) / Z with Q_t built from explicit rotation
    matrices R(theta_t + phi_t), theta_t = atan2 of x_ref's tangent, and log det by slogdet; with
    a regularised covariance S'_t, plus D sum_t tr(Q_t (S'_t - S_t)) (S'_t by scipy's filter, shrunk
    toward its diagonal in the demos' mean's frame by explicit projections)."""
    cov = {"covariance_window": 5, "shrinkage": 0.3, "diagonal_shrinkage": 0.6, "variance_inflation": 1.4} \
        if regularised else {"covariance_window": 1, "shrinkage": 0.0, "diagonal_shrinkage": 0.0, "variance_inflation": 1.0}
    problem = EncodingProblem(g_small, EncodeSettings(precision=precision, **cov), rng)
    dev = g_small - g_small.mean(axis=0)
    S = np.einsum("dti,dtj->tij", dev, dev) / len(g_small)
    pooled = uniform_filter1d(S, cov["covariance_window"], axis=0, mode="nearest")
    S_reg = cov["variance_inflation"] * ((1 - cov["shrinkage"]) * pooled + cov["shrinkage"] *
                                         np.trace(pooled, axis1=1, axis2=2)[:, None, None] / 2 * np.eye(2))
    for _ in range(3):
        theta = _random_theta(problem, rng)
        x_ref, q_local, Q, phi = problem.weights(theta)
        tangent, _ = tangent_normal(x_ref)
        heading = np.arctan2(tangent[:, 1], tangent[:, 0])
        Q_loop = np.stack([_rotation(h + p) @ np.diag(q) @ _rotation(h + p).T for h, p, q in zip(heading, phi, q_local)])
        np.testing.assert_allclose(Q, Q_loop, rtol=1e-9, atol=1e-12 * np.abs(Q).max())
        brute = sum(heldout_nll(x_ref, Q_loop, demo) for demo in g_small)
        # Shrunk toward the diagonal in the frame of the demos' mean (a fixed target, any units).
        t_m = np.gradient(g_small.mean(axis=0), axis=0)
        t_m /= np.linalg.norm(t_m, axis=1, keepdims=True)
        n_m = np.stack([-t_m[:, 1], t_m[:, 0]], axis=1)
        D_reg = sum(np.einsum("ti,tij,tj->t", u, S_reg, u)[:, None, None] * u[:, :, None] * u[:, None, :] for u in (t_m, n_m))
        S_used = (1 - cov["diagonal_shrinkage"]) * S_reg + cov["diagonal_shrinkage"] * D_reg
        brute += len(g_small) * np.einsum("tij,tji->", Q_loop, S_used - S)
        assert problem.to_units(problem.nll(theta[None])[0]) == pytest.approx(brute, rel=1e-10)
        assert (np.any(phi != 0) if precision == "local-full" else np.all(phi == 0))


def test_local_full_at_zero_angle_is_exactly_the_paper_model(g_small, rng):
    diag = EncodingProblem(g_small, EncodeSettings(precision="local-diagonal"), rng)
    paper_covariance = {"covariance_window": 1, "shrinkage": 0.0, "diagonal_shrinkage": 0.0, "variance_inflation": 1.0}
    full = EncodingProblem(g_small, EncodeSettings(precision="local-full", **paper_covariance), rng)
    assert full.n_params == diag.n_params + diag.settings.n_basis_weight
    theta = _random_theta(diag, rng)
    theta_full = np.concatenate([theta, np.zeros(diag.settings.n_basis_weight)])
    np.testing.assert_array_equal(full.local_nll(theta_full[None]), diag.local_nll(theta[None]))
    # The angle's weights get their own local credit: the RBF features of the weight basis.
    np.testing.assert_array_equal(full.credit[:, full.slices["phi"]], full.phi_w)


def oblique_demos(rng, D=8, T=200):
    """Demos along +x whose spread at phase t lies along a direction at 30 -> 60 degrees from the
    tangent (std 2 along it, 0.2 across), plus the true angle (T,)."""
    t = np.linspace(0, 1, T)
    angle = np.radians(30 + 30 * t)
    axis, across = np.stack([np.cos(angle), np.sin(angle)], 1), np.stack([-np.sin(angle), np.cos(angle)], 1)
    envelope = np.sin(np.pi * t) ** 0.5  # the demos start and end together
    a = rng.standard_normal((D, 1)) * 2.0 + 0.3 * rng.standard_normal((D, T))
    b = rng.standard_normal((D, 1)) * 0.2 + 0.03 * rng.standard_normal((D, T))
    x = np.stack([100 * t, np.zeros(T)], 1) + envelope[:, None] * (a[..., None] * axis + b[..., None] * across)
    return Demos(x, float("nan"), "test:oblique"), angle


def test_local_full_learns_the_oblique_axis_and_does_not_bend_x_ref(rng):
    demos, angle = oblique_demos(rng)
    # The two models on the same likelihood (the demos' own covariance): only the angle differs.
    s = EncodeSettings(iterations=150, seed=0, covariance_window=1, shrinkage=0.0, diagonal_shrinkage=0.0,
                       variance_inflation=1.0)
    full = encode(demos, replace(s, precision="local-full"))
    diag = encode(demos, replace(s, precision="local-diagonal"))
    assert full.precision_model == "local-full" and diag.precision_model == "local-diagonal"
    inner = slice(30, 170)
    # The first principal axis is the demos' long one (q_1 small) or, equivalently, q_2's axis
    # is it turned by 90 degrees: compare the axis of the smaller weight, modulo pi.
    u1, u2 = full.principal_frames()
    soft = np.where((full.q_local[:, 0] < full.q_local[:, 1])[:, None], u1, u2)
    cos = np.abs(soft[:, 0] * np.cos(angle) + soft[:, 1] * np.sin(angle))
    assert np.median(np.degrees(np.arccos(np.clip(cos[inner], 0, 1)))) < 10.0
    # x_ref stays on the demos' mean (within a tenth of their spread).
    mean = demos.positions.mean(axis=0)
    spread = np.sqrt(np.mean(np.sum((demos.positions - mean)[:, inner] ** 2, axis=-1)))
    assert np.sqrt(np.mean(np.sum((full.x_ref - mean)[inner] ** 2, axis=1))) < 0.1 * spread
    assert full.meta["final_nll"] < diag.meta["final_nll"]


def test_artifact_round_trip_and_old_files_are_the_paper_model(tmp_path, arc_cost):
    base = arc_cost()
    full = turned_model(base, np.linspace(-1.0, 2.0, base.n_steps))
    full.save(tmp_path / "full.npz")
    back = CostModel.load(tmp_path / "full.npz")
    np.testing.assert_array_equal(back.phi_local, full.phi_local)
    np.testing.assert_array_equal(back.Q, full.Q)
    assert back.precision_model == "local-full"
    # A file written before the choice existed: no phi_local, no precision_model.
    base.save(tmp_path / "old.npz")
    with np.load(tmp_path / "old.npz", allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files if k != "phi_local"}
    np.savez(tmp_path / "old.npz", **arrays)
    old = CostModel.load(tmp_path / "old.npz")
    assert old.precision_model == "local-diagonal"
    np.testing.assert_array_equal(old.phi_local, np.zeros(base.n_steps))


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda m: {"meta": {"precision_model": "local-diagonal"}}, "phi_local = 0"),
        (lambda m: {"meta": {"precision_model": "full"}}, "precision_model must be one of"),
        (lambda m: {"phi_local": np.zeros(m.n_steps)}, "does not match"),
        (lambda m: {"phi_local": np.zeros(3)}, "'phi_local' has shape"),
        (lambda m: {"phi_local": np.full(m.n_steps, np.nan)}, "NaN"),
    ],
)
def test_inconsistent_turned_models_are_refused(tmp_path, arc_cost, change, message):
    full = turned_model(arc_cost(), np.full(arc_cost().n_steps, 0.7))
    fields = {k: getattr(full, k) for k in ("t", "x_ref", "Q", "q_local", "demos", "nll_history", "meta", "phi_local")}
    with pytest.raises(UserError, match=message):
        CostModel(**{**fields, **change(full)})


def test_kuka_gains_see_the_turned_weights_of_the_letter_and_of_a_transferred_model(lasa_mean_cost, loop_cost):
    """Oracle: the plan's Q is the model's own Q / s^2 turned into the world by R_WL; weights from
    another model are its q_local, phi_local along the letter's frame (Fig. 14)."""
    letter = lasa_mean_cost()
    full = turned_model(letter, np.linspace(0.2, 1.2, letter.n_steps))
    robot = KukaRobot(tool_model="point_mass")  # Q is what is checked; the mass model only shapes the gains
    plan = make_plan(robot, full, settle_s=0.1, writing_s=2.0)
    np.testing.assert_allclose(plan.Q, np.einsum("ij,tjk,lk->til", R_WL, full.Q, R_WL) / plan.scale**2,
                               rtol=1e-9, atol=1e-12 * np.abs(plan.Q).max())
    donor = turned_model(loop_cost(T=letter.n_steps), np.full(letter.n_steps, 0.4))
    moved = make_plan(robot, letter, weights=donor, settle_s=0.1, writing_s=2.0)
    s_w = robot.letter_height_m / _height(donor.x_ref)
    tangent, normal = tangent_normal(letter.x_ref)
    expect = local_to_global(donor.q_local / s_w**2, *principal_axes(tangent, normal, donor.phi_local))
    np.testing.assert_allclose(moved.Q, np.einsum("ij,tjk,lk->til", R_WL, expect, R_WL), rtol=1e-9,
                               atol=1e-12 * np.abs(moved.Q).max())
    # The turn changes the gains: the stiffness follows Q's axes.
    plain = make_plan(robot, letter, settle_s=0.1, writing_s=2.0)
    assert not np.allclose(plain.gains.K, plan.gains.K)


def test_the_decoding_cost_is_eq3_with_the_turned_weights(loop_cost, rng):
    """Oracle: local_costs with phi_local of the pen tips mapped back into the letter's units."""
    def kappa(q):  # a planar 3-link arm whose end point is the pen
        a = np.cumsum(q, axis=-1)
        return np.stack([0.1 * np.cos(a).sum(-1), 0.1 * np.sin(a).sum(-1), np.zeros(q.shape[:-1])], axis=-1)

    base = loop_cost(T=60)
    cost = turned_model(base, np.linspace(-0.5, 1.5, 60))
    q0 = np.array([0.3, 0.8, 0.5])
    origin = kappa(q0[None, None])[0, 0]
    problem = DecodingProblem(cost, kappa, q0=q0, active=[0, 1, 2], lower=np.full(3, -2.5), upper=np.full(3, 2.5),
                              plane=WritingPlane(origin, np.eye(3)[:, :2]), settings=DecodeSettings(letter_height=0.02))
    beta = problem.initial_beta() + 0.05 * rng.standard_normal((5, problem.n_params))
    terms = problem.terms(beta)
    x = cost.x_ref[0] + (terms["pen"] - origin)[..., :2] / problem.scale
    expect = local_costs(x, cost.x_ref, cost.q_local, phi_local=cost.phi_local)
    np.testing.assert_allclose(terms["letter"], expect, rtol=1e-9, atol=1e-9)
    assert not np.allclose(expect, local_costs(x, cost.x_ref, cost.q_local))  # the turn matters


def test_regularised_covariance_is_a_moving_average_shrunk_toward_isotropic(rng):
    """Oracle: scipy's uniform filter with repeated ends, then the shrinkage formulas (the frame's
    diagonal by explicit 2 x 2 rotations); the paper's settings return the demos' covariance itself."""
    A = rng.standard_normal((40, 2, 2))
    cov = A @ np.swapaxes(A, 1, 2)
    assert regularised_covariance(cov) is cov
    pooled = uniform_filter1d(cov, 7, axis=0, mode="nearest")
    iso = np.trace(pooled, axis1=1, axis2=2)[:, None, None] / 2 * np.eye(2)
    np.testing.assert_allclose(regularised_covariance(cov, window=7, shrinkage=0.3, inflation=1.4),
                               1.4 * (0.7 * pooled + 0.3 * iso), rtol=1e-12)
    # Shrinkage keeps the trace and raises the smallest eigenvalue.
    shrunk = regularised_covariance(cov, shrinkage=0.5)
    np.testing.assert_allclose(np.trace(shrunk, axis1=1, axis2=2), np.trace(cov, axis1=1, axis2=2))
    assert np.all(np.linalg.eigvalsh(shrunk)[:, 0] >= np.linalg.eigvalsh(cov)[:, 0] - 1e-12)
    # Toward the diagonal in a frame turned by psi_t: rotate into the frame, zero the off-diagonal.
    psi = rng.uniform(-np.pi, np.pi, 40)
    frame = (np.stack([np.cos(psi), np.sin(psi)], 1), np.stack([-np.sin(psi), np.cos(psi)], 1))
    R = np.stack([_rotation(p) for p in psi])
    local = np.swapaxes(R, 1, 2) @ pooled @ R
    local[:, 0, 1] = local[:, 1, 0] = 0.0
    np.testing.assert_allclose(regularised_covariance(cov, window=7, diagonal_shrinkage=0.4, frame=frame),
                               0.6 * pooled + 0.4 * R @ local @ np.swapaxes(R, 1, 2), rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="frame"):
        regularised_covariance(cov, diagonal_shrinkage=0.4)


def test_the_diagonal_shrinkage_is_chosen_by_leave_one_demo_out_on_the_training_demos_only(rng):
    """Oracle: a loop over the held-out demo, the candidate models built by local_full_model
    (heldout's closed form with the shrinkage fixed) and scored by scipy's Gaussian; the encoder,
    in its normalised units, records the same choice from the training demos."""
    demos = load_lasa("Sine").positions[:, ::20]  # (7, 50, 2)
    train, _ = leave_one_out(Demos(demos, float("nan"), "test"), 3)
    x = train.positions
    floor = variance_floor(x)
    kw = {"window": 5, "shrinkage": 0.0, "inflation": 1.4}
    chosen, scores = select_diagonal_shrinkage(x, DIAGONAL_SHRINKAGE_CANDIDATES, floor=floor, **kw)
    expect = []
    for beta in DIAGONAL_SHRINKAGE_CANDIDATES:
        s = EncodeSettings(covariance_window=5, shrinkage=0.0, variance_inflation=1.4, diagonal_shrinkage=beta)
        ll = []
        for d in range(len(x)):
            model = local_full_model(np.delete(x, d, axis=0), s)
            ll.append(np.mean([multivariate_normal(model.mean[t], model.cov[t]).logpdf(x[d, t]) for t in range(x.shape[1])]))
        expect.append(np.median(ll))
    np.testing.assert_allclose(scores, expect, rtol=1e-9)
    assert chosen == DIAGONAL_SHRINKAGE_CANDIDATES[int(np.argmax(expect))]
    m = encode(train, EncodeSettings(covariance_window=5, iterations=2))
    sel = m.meta["covariance_selection"]
    assert m.meta["covariance"]["diagonal_shrinkage"] == sel["chosen"] == chosen
    assert sel["candidates"] == list(DIAGONAL_SHRINKAGE_CANDIDATES)
    np.testing.assert_allclose(sel["scores"], scores, rtol=1e-9)
    with pytest.raises(ValueError, match="at least 3 demos"):
        select_diagonal_shrinkage(x[:2], DIAGONAL_SHRINKAGE_CANDIDATES, floor=floor, **kw)
    with pytest.raises(UserError, match="paper's model takes a number"):
        EncodeSettings(precision="local-diagonal", diagonal_shrinkage="leave-one-out")


def test_full_shrinkage_toward_the_frame_is_the_paper_family_estimator():
    """With window 1, inflation 1 and beta = 1 the closed-form local-full model is exactly the
    tangent/normal estimator of the paper's family (an independent implementation in heldout)."""
    train = load_lasa("Angle").select(range(6))
    s = EncodeSettings(covariance_window=1, shrinkage=0.0, variance_inflation=1.0, diagonal_shrinkage=1.0)
    a, b = local_full_model(train, s), tangent_normal_model(train)
    np.testing.assert_allclose(a.mean, b.mean)
    np.testing.assert_allclose(a.cov, b.cov, rtol=1e-9, atol=1e-12 * np.abs(b.cov).max())


def test_the_closed_form_start_is_the_fitted_optimum_and_the_cem_only_improves_it(g_small, rng):
    """The local-full start: x_ref the RBF fit of the mean, and at every step the start's weights
    within the RBF fit's error of the ML weights 1 / (2 lambda_i) of the regularised covariance;
    the CEM's result has a lower NLL than its start; the paper's model keeps the straight line."""
    s = EncodeSettings(covariance_window=5, diagonal_shrinkage=0.5, iterations=30)
    problem = EncodingProblem(g_small, s, rng)
    theta0 = problem.initial_theta()
    x_ref, log_q = problem.unpack(theta0)
    assert np.sqrt(np.mean(np.sum((x_ref[0] - problem.mean) ** 2, axis=1))) < 0.01 * np.abs(problem.mean).max()
    lam = np.linalg.eigvalsh(problem.cov)[:, ::-1]  # major first
    ml = -np.log(2 * np.maximum(lam, np.exp(-problem.log_q_max) / 2))
    assert np.median(np.abs(log_q[0] - ml)) < 0.3
    _, _, Q, _ = problem.weights(theta0)
    u1 = np.linalg.eigh(problem.cov)[1][:, :, 1]
    major = np.einsum("ti,tij,tj->t", u1, Q, u1) * problem.scale**2  # the weight along the major axis
    assert np.median(np.abs(np.log(major / np.exp(ml[:, 0])))) < 0.3
    model = encode(Demos(g_small, float("nan"), "test"), s)
    assert model.meta["final_nll"] < model.meta["initial_nll"] and model.meta["start"] == "closed-form"
    paper = EncodingProblem(g_small, EncodeSettings(precision="local-diagonal"), rng)
    start = paper.unpack(paper.initial_theta())[0][0]
    line = paper.mean[0] + paper.t[:, None] * (paper.mean[-1] - paper.mean[0])
    assert np.sqrt(np.mean(np.sum((start - line) ** 2, axis=1))) < 0.01 * np.abs(line).max()


def test_with_the_demos_mean_as_x_ref_the_nll_is_minimised_by_the_regularised_covariance(g_small, rng):
    """Closed form: at x_ref = the demos' mean the per-step NLL D [tr(Q S) + log pi - log det Q / 2]
    is minimised by Q = (2 S)^-1 with S the regularised covariance: perturbing Q raises it."""
    s = EncodeSettings(precision="local-full", covariance_window=5, shrinkage=0.2, diagonal_shrinkage=0.3,
                       variance_inflation=1.4)
    problem = EncodingProblem(g_small, s, rng)
    S = problem.cov[10:90]
    D = problem.n_demos
    nll = lambda Q: D * (np.einsum("tij,tji->t", Q, S) + np.log(np.pi) - 0.5 * np.linalg.slogdet(Q)[1])  # noqa: E731
    best = np.linalg.inv(2 * S)
    for _ in range(5):
        B = 0.1 * rng.standard_normal((80, 2, 2))
        Q = best + B @ np.swapaxes(B, 1, 2) * np.abs(best).max()
        assert np.all(nll(Q) >= nll(best))
    # That is the data term the CEM sees: the demos' mean has no offset term.
    theta = problem.initial_theta()
    w = problem.basis_ref.fit(problem.t, problem.mean)
    theta[problem.slices["x"]], theta[problem.slices["y"]] = w[:, 0], w[:, 1]
    x_ref, log_q = problem.unpack(theta)
    frames = problem.axes(theta, x_ref)
    data = problem._demo_costs(problem.mean[None], np.exp(log_q), frames)
    Q = local_to_global(np.exp(log_q[0]), frames[0][0], frames[1][0])
    np.testing.assert_allclose(data[0], D * np.einsum("tij,tji->t", Q, problem.cov), rtol=1e-9)


def test_the_cli_flag_picks_the_model_and_refuses_another(tmp_path, capsys):
    out = tmp_path / "paper.npz"
    assert main(["encode", "--shape", "GShape", "--iterations", "3", "--precision", "local-diagonal",
                 "--quiet", "--out", str(out)]) == 0
    assert "(local-diagonal)" in capsys.readouterr().out
    model = CostModel.load(out)
    assert model.precision_model == "local-diagonal" and np.all(model.phi_local == 0)
    assert model.meta["covariance"] == {"window": 1, "shrinkage": 0.0, "diagonal_shrinkage": 0.0, "inflation": 1.0}
    with pytest.raises(SystemExit) as e:
        main(["encode", "--shape", "GShape", "--precision", "full", "--out", str(tmp_path / "x.npz")])
    assert e.value.code == 2 and "local-full" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("precision", ["", "local-diagonal", "local-full"])
def test_a_scenario_letter_encodes_with_its_precision_model(precision):
    # "" is the encoder's default; the shipped KUKA scenarios name the paper's model.
    cost = load_cost(LetterSource(shape="GShape", encode_iterations=2, precision=precision), seed=0)
    assert cost.precision_model == (precision or EncodeSettings().precision)
    assert (cost.phi_local is not None and np.any(cost.phi_local != 0)) == (cost.precision_model == "local-full")


def test_the_shipped_scenarios_reproduce_the_paper_with_its_model():
    # They reproduce the paper's Figs. 11-14 (and reports/kuka_*, allegro_*): the paper's model.
    for name in shipped_scenarios():
        s = load_scenario(name)
        assert not s.letter.shape or s.letter.precision == "local-diagonal", name
        if isinstance(s.robot, KukaRobot):
            assert not s.robot.weights_from.shape or s.robot.weights_from.precision == "local-diagonal", name


def test_an_unknown_letter_precision_is_a_user_error():
    with pytest.raises(UserError, match="letter.precision must be one of"):
        LetterSource(shape="GShape", precision="full").validate("letter")
