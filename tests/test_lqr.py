"""finite_horizon_lqr against Drake's regulators and closed forms (no diagram)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from pydrake.systems.controllers import (
    DiscreteTimeLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
)
from pydrake.systems.primitives import LinearSystem

from cewrite_drake.errors import UserError
from cewrite_drake.numerics.estimation import (
    joint_filter_model, measurement_variance, process_noise_for_bandwidth, white_jerk_covariance,
)
from cewrite_drake.numerics.lqr import (
    clip_stiffness, constant_gains_like, double_integrator, finite_horizon_kalman, finite_horizon_lqr, impedance_gains,
    point_mass_model, stiffness_outside, tool_cost,
)


def _problem(dt=0.01, mass=3.0):
    A, B = double_integrator(dt, mass)
    Q = np.diag([2e4, 5e4, 1e-4, 1e-4])
    R = 1e-2 * np.eye(2)
    return A, B, Q, R


def test_long_constant_horizon_converges_to_drake_dare():
    A, B, Q, R = _problem()
    L, S = finite_horizon_lqr(A, B, np.broadcast_to(Q, (2000, 4, 4)), R, Q)
    K, S_inf = DiscreteTimeLinearQuadraticRegulator(A, B, Q, R)
    np.testing.assert_allclose(L[0], -K, rtol=1e-8)
    np.testing.assert_allclose(S[0], S_inf, rtol=1e-8)


def test_matches_drake_finite_horizon_on_discrete_linear_system():
    dt = 0.01
    A, B, Q, R = _problem(dt)
    Qf = np.diag([1e3, 2e3, 1.0, 1.0])
    system = LinearSystem(A, B, np.eye(4), np.zeros((4, 2)), dt)
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, np.zeros(2))
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.Qf = Qf
    T = 50
    result = FiniteHorizonLinearQuadraticRegulator(system, context, 0.0, T * dt, Q, R, options)
    L, S = finite_horizon_lqr(A, B, np.broadcast_to(Q, (T, 4, 4)), R, Qf)
    for k in (0, 10, T - 1):
        np.testing.assert_allclose(L[k], -result.K.value(k * dt), rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(S[k], result.S.value(k * dt), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(S[T], Qf)


def test_gain_is_the_corrected_eq14_and_minimises_the_cost():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3)) * 0.5 + np.eye(3)
    B = rng.normal(size=(3, 2))
    T = 6
    Q = np.stack([np.diag(rng.uniform(0.5, 2, 3)) for _ in range(T)])
    R = np.diag([0.3, 0.7])
    Qf = np.eye(3)
    L, S = finite_horizon_lqr(A, B, Q, R, Qf)
    # Paper form with the missing A_t: -R^-1 B^T (B R^-1 B^T + S^-1)^-1 A.
    Rinv = np.linalg.inv(R)
    for t in range(T):
        paper = -Rinv @ B.T @ np.linalg.inv(B @ Rinv @ B.T + np.linalg.inv(S[t + 1])) @ A
        np.testing.assert_allclose(L[t], paper, rtol=1e-9, atol=1e-12)
    # x0^T S_0 x0 is the optimal cost; perturbing the policy costs more.
    x0 = rng.normal(size=3)

    def cost(gains):
        x, c = x0, 0.0
        for t in range(T):
            u = gains[t] @ x
            c += x @ Q[t] @ x + u @ R @ u
            x = A @ x + B @ u
        return c + x @ Qf @ x

    assert cost(L) == pytest.approx(x0 @ S[0] @ x0, rel=1e-10)
    assert cost(L + 0.01 * rng.normal(size=L.shape)) > cost(L)


def test_time_varying_stacks_and_spd():
    rng = np.random.default_rng(2)
    T = 40
    A = np.stack([double_integrator(0.01 + 0.001 * k, 2.0)[0] for k in range(T)])
    B = np.stack([double_integrator(0.01 + 0.001 * k, 2.0)[1] for k in range(T)])
    Q = tool_cost(np.stack([np.diag(rng.uniform(1e3, 1e5, 2)) for _ in range(T)]))
    L, S = finite_horizon_lqr(A, B, Q, 1e-2 * np.eye(2), Q[-1])
    assert L.shape == (T, 2, 4) and S.shape == (T + 1, 4, 4)
    np.testing.assert_allclose(S, np.swapaxes(S, 1, 2), atol=1e-9 * np.abs(S).max())
    assert np.all(np.linalg.eigvalsh(S) > 0)
    # The last step alone, by hand.
    G = 1e-2 * np.eye(2) + B[-1].T @ Q[-1] @ B[-1]
    np.testing.assert_allclose(L[-1], -np.linalg.solve(G, B[-1].T @ Q[-1] @ A[-1]))


def test_stiffness_grows_where_Q_grows():
    T = 400
    q = np.where(np.arange(T) < T // 2, 1e3, 1e5)  # weak then strong weight along x
    Q = np.zeros((T, 2, 2))
    Q[:, 0, 0] = q
    Q[:, 1, 1] = 1e4
    g = impedance_gains(Q, duration=4.0, mass=3.0, R=1e-2)
    k = g.K[:, 0, 0]
    assert k[T // 2 + 50] > 3 * k[T // 4]
    # Inside each constant stretch the stiffness is that of the infinite-horizon regulator.
    A, B = double_integrator(4.0 / (T - 1), 3.0)
    K_weak, _ = DiscreteTimeLinearQuadraticRegulator(A, B, tool_cost(Q[:1])[0], 1e-2 * np.eye(2))
    assert k[20] == pytest.approx(K_weak[0, 0], rel=1e-3)
    # The position block is symmetric positive definite everywhere.
    assert np.all(np.linalg.eigvalsh(0.5 * (g.K + np.swapaxes(g.K, 1, 2))) > 0)


def test_constant_gains_have_the_same_mean_stiffness():
    T = 300
    Q = np.zeros((T, 2, 2))
    Q[:, 0, 0] = np.linspace(1e3, 1e5, T)
    Q[:, 1, 1] = 3e4
    g = impedance_gains(Q, duration=3.0, mass=3.0, R=1e-2)
    c = constant_gains_like(g, mass=3.0, R=1e-2)
    target = np.mean(np.trace(g.K, axis1=1, axis2=2)) / 2
    np.testing.assert_allclose(c.K[0], target * np.eye(2), rtol=1e-6, atol=1e-6 * target)
    assert np.all(c.K == c.K[0]) and c.D[0, 0, 0] > 0


def test_bad_inputs():
    A, B, Q, R = _problem()
    with pytest.raises(ValueError):
        finite_horizon_lqr(A, B, Q, R, Q)  # Q not a stack
    with pytest.raises(ValueError):
        finite_horizon_lqr(A[:3], B, np.broadcast_to(Q, (5, 4, 4)), R, Q)
    with pytest.raises(UserError):
        impedance_gains(np.broadcast_to(np.eye(2), (10, 2, 2)), duration=-1.0, mass=1.0, R=1.0)
    with pytest.raises(UserError):
        impedance_gains(np.broadcast_to(np.eye(2), (10, 2, 2)), duration=1.0, mass=1.0, R=0.0)


# ----------------------------------------------------------------------------- tool model, clip, Kalman


def test_point_mass_model_with_a_mass_matrix_is_the_exact_zoh_of_M_pddot_u():
    # Oracle: Drake's own discretisation is not needed: the zero-order hold of M pddot = u is
    # exact for a double integrator; check against the matrix exponential of the augmented system.
    from scipy.linalg import expm

    rng = np.random.default_rng(0)
    X = rng.normal(size=(2, 2))
    Mm = X @ X.T + 0.3 * np.eye(2)
    dt = 0.004
    A, B = point_mass_model(dt, Mm)
    Ac = np.zeros((6, 6))
    Ac[:2, 2:4] = np.eye(2)
    Ac[2:4, 4:] = np.linalg.inv(Mm)
    E = expm(Ac * dt)
    np.testing.assert_allclose(A, E[:4, :4], atol=1e-12)
    np.testing.assert_allclose(B, E[:4, 4:], atol=1e-12)
    # A scalar mass gives the double integrator.
    A2, B2 = point_mass_model(dt, 3.0 * np.eye(2))
    np.testing.assert_allclose(B2, double_integrator(dt, 3.0)[1])
    A3, B3 = point_mass_model(dt, np.stack([Mm, 2 * Mm]))
    assert A3.shape == (2, 4, 4) and B3.shape == (2, 4, 2)
    np.testing.assert_allclose(B3[1], 0.5 * B3[0])


def test_time_varying_mass_gains_equal_the_riccati_of_the_refined_model():
    # impedance_gains with substeps and a (T, 2, 2) mass = finite_horizon_lqr on the model refined
    # by hand (Q and M linear between samples), sampled back at the letter's samples.
    rng = np.random.default_rng(1)
    T, sub, duration = 12, 4, 1.1
    Q = np.stack([np.diag(rng.uniform(1e3, 1e5, 2)) for _ in range(T)])
    Mm = np.stack([np.diag(rng.uniform(0.3, 0.6, 2)) for _ in range(T)])
    g = impedance_gains(Q, duration=duration, mass=Mm, R=1e-2, substeps=sub)
    s = np.linspace(0, T - 1, (T - 1) * sub + 1)
    lin = lambda X: np.stack([[np.interp(s, np.arange(T), X[:, i, j]) for j in range(2)] for i in range(2)]).transpose(2, 0, 1)  # noqa: E731
    dt = duration / ((T - 1) * sub)
    A, B = zip(*(point_mass_model(dt, m) for m in lin(Mm)))
    Qbar = tool_cost(lin(Q))
    L, _ = finite_horizon_lqr(np.array(A), np.array(B), Qbar, 1e-2 * np.eye(2), Qbar[-1])
    np.testing.assert_allclose(g.K, -L[::sub, :, :2], rtol=1e-10)
    np.testing.assert_allclose(g.D, -L[::sub, :, 2:], rtol=1e-10)


def test_lighter_tool_keeps_the_stiffness_and_lowers_the_damping_as_the_continuous_lqr_says():
    # Continuous LQR of m pddot = u with cost q p^2 + w pdot^2 + r u^2: k = sqrt(q / r),
    # c = sqrt(2 m k + w / r). A fine discrete design approaches it for 3 kg and for 0.4 kg.
    T, q, r, w = 201, 1e4, 1e-2, 1e-4
    for m in (3.0, 0.4):
        g = impedance_gains(np.broadcast_to(q * np.eye(2), (T, 2, 2)), duration=2.0, mass=m, R=r, velocity_weight=w,
                            substeps=40)  # 0.25 ms steps: the discrete design is within O(omega dt) of it
        k, c = np.sqrt(q / r), np.sqrt(2 * m * np.sqrt(q / r) + w / r)
        assert g.K[T // 2, 0, 0] == pytest.approx(k, rel=0.01)
        assert g.D[T // 2, 0, 0] == pytest.approx(c, rel=0.01)


def test_clip_stiffness_caps_the_eigenvalues_and_keeps_the_damping_ratio():
    rng = np.random.default_rng(2)
    T = 30
    Q = np.stack([np.diag(rng.uniform(1e3, 1e6, 2)) for _ in range(T)])
    g = impedance_gains(Q, duration=1.0, mass=0.4, R=1e-2)
    c = clip_stiffness(g, 3000.0)
    w_before = np.linalg.eigvalsh(g.K)
    w_after = np.linalg.eigvalsh(0.5 * (c.K + np.swapaxes(c.K, 1, 2)))
    assert w_after.max() <= 3000.0 * (1 + 1e-12)
    keep = w_before.max(axis=1) <= 3000.0
    np.testing.assert_array_equal(c.K[keep], g.K[keep])
    np.testing.assert_array_equal(c.D[keep], g.D[keep])
    # Along each clipped eigenvector u: the ratio (u^T D u) / sqrt(u^T K u) is unchanged.
    for t in np.nonzero(~keep)[0]:
        w, V = np.linalg.eigh(0.5 * (g.K[t] + g.K[t].T))
        for u in V.T:
            before = u @ g.D[t] @ u / np.sqrt(u @ g.K[t] @ u)
            after = u @ c.D[t] @ u / np.sqrt(u @ c.K[t] @ u)
            assert after == pytest.approx(before, rel=1e-6)
    assert clip_stiffness(g, 1e9) is g


def _psd_2x2(M, tol):
    """Closed form (no eigen-solver): a symmetric 2 x 2 [[a, b], [b, c]] is positive semi-definite
    iff a >= 0, c >= 0 and a c >= b^2; per sample, with a tolerance ``tol`` on the entries."""
    a, b, c = M[:, 0, 0], 0.5 * (M[:, 0, 1] + M[:, 1, 0]), M[:, 1, 1]
    return (a >= -tol) & (c >= -tol) & (a * c - b * b >= -tol * (np.abs(a) + np.abs(c) + tol))


def _rotations(angles):
    c, s = np.cos(angles), np.sin(angles)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def _spd(rng, T, lo, hi, turning):
    """(T, 2, 2) symmetric positive definite matrices, eigenvalues log-uniform in [lo, hi], axes
    turning by up to ``turning`` rad over the samples."""
    w = np.exp(rng.uniform(np.log(lo), np.log(hi), (T, 2)))
    Rm = _rotations(rng.uniform(0, np.pi) + turning * np.linspace(0, 1, T) * rng.uniform(-1, 1))
    return np.einsum("tij,tj,tkj->tik", Rm, w, Rm)


def _check_clipped(raw, c, k_max):
    """Every sample of ``c`` passive and inside [0, k_max]; samples ``raw`` had inside are kept."""
    tol = 1e-9 * k_max
    assert np.all(_psd_2x2(c.K, tol)), "a stiffness with a negative eigenvalue"
    assert np.all(_psd_2x2(k_max * np.eye(2) - c.K, tol)), "a stiffness above k_max"
    d_scale = 1e-9 * (1 + np.abs(c.D).max())
    assert np.all(_psd_2x2(c.D, d_scale)), "a damping with a negative eigenvalue"
    np.testing.assert_array_equal(c.L, -np.concatenate([c.K, c.D], axis=2))
    inside = _psd_2x2(raw.K, 0.0) & _psd_2x2(k_max * np.eye(2) - raw.K, 0.0) & _psd_2x2(raw.D, 0.0)
    np.testing.assert_array_equal(c.K[inside], raw.K[inside])
    np.testing.assert_array_equal(c.D[inside], raw.D[inside])
    return inside


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), T=st.integers(2, 25), substeps=st.integers(1, 3),
       q_hi=st.floats(1e3, 1e10), anisotropy=st.floats(1.0, 1e4), m_ratio=st.floats(1.0, 10.0),
       log_R=st.floats(-5, 1), k_max=st.floats(50.0, 1e5), log_dt=st.floats(-4, -2))
def test_every_clipped_stiffness_is_in_0_kmax_and_every_damping_psd(seed, T, substeps, q_hi, anisotropy, m_ratio,
                                                                   log_R, k_max, log_dt):
    """Issue 21: a plan's stiffness had an eigenvalue of -218 N/m. Over generated tool models (an
    anisotropic mass, turning) and weights (anisotropic, turning), the clipped gains pass a closed
    form PSD test of K_t, k_max I - K_t and D_t at every sample, and keep the samples that did."""
    rng = np.random.default_rng(seed)
    Q = _spd(rng, T, q_hi / anisotropy, q_hi, np.pi)
    mass = _spd(rng, T, 0.3, 0.3 * m_ratio, 1.0)
    duration = 10.0**log_dt * (T - 1) * substeps  # LQR steps of 0.1-10 ms (about 1 in 10 cases has a negative one)
    raw = impedance_gains(Q, duration=duration, mass=mass, R=10.0**log_R, substeps=substeps)
    c = clip_stiffness(raw, k_max)
    inside = _check_clipped(raw, c, k_max)
    counts = stiffness_outside(raw, k_max)
    assert counts["negative"] + counts["above_max"] + counts["negative_damping"] >= int(np.sum(~inside)) > 0 or (
        c is raw and inside.all())


def test_the_one_step_gain_of_an_anisotropic_tool_had_a_negative_stiffness_and_is_clipped():
    # The last sample of a KUKA Zshape plan (apparent mass and Q_t at its end): the one-step Riccati
    # gain G^-1 B^T Q of an anisotropic mass is not symmetric and its symmetric part indefinite.
    M = np.array([[0.371, 0.1205], [0.1205, 0.482]])
    Q = np.array([[1.48e8, -4.9e6], [-4.9e6, 7.5e5]])
    raw = impedance_gains(np.broadcast_to(Q, (20, 2, 2)), duration=0.019, mass=np.broadcast_to(M, (20, 2, 2)), R=0.01)
    counts = stiffness_outside(raw, 5000.0)
    assert counts["negative"] >= 1 and counts["range_N_per_m"][0] < -100  # the input is the bad case
    assert not _psd_2x2(raw.K, 0.0).all()  # seen by the closed form too
    c = clip_stiffness(raw, 5000.0)
    _check_clipped(raw, c, 5000.0)
    # The direction whose raw stiffness was negative now has none; the stiff one is at the limit.
    w = np.linalg.eigvalsh(c.K[-1])
    assert w[0] == pytest.approx(0.0, abs=1e-9) and w[1] == pytest.approx(5000.0)


def test_a_kuka_plan_records_what_its_clip_changed_and_applies_no_negative_stiffness(loop_cost):
    from conftest import cost_model

    from cewrite_drake.robots.kuka.config import KukaRobot
    from cewrite_drake.robots.kuka.plan import design_substeps, make_plan

    T, M = 120, np.array([[0.371, 0.1205], [0.1205, 0.482]])
    x_ref = loop_cost(T=T).x_ref
    section = KukaRobot()  # apparent_mass: the mass comes from mass_of
    records = {}
    for name, q in {"anisotropic": [4e3, 2.0], "isotropic": [2.0, 2.0]}.items():
        plan = make_plan(section, cost_model(x_ref, np.tile(q, (T, 1))), settle_s=0.5, writing_s=2.0,
                         mass_of=lambda p: np.broadcast_to(M, (len(p), 2, 2)))
        raw = impedance_gains(plan.Q, duration=2.0, mass=plan.tool_mass, R=section.control_cost_R,
                              substeps=design_substeps(section, 2.0, T))
        k_max = section.max_stiffness_N_per_m
        assert plan.stiffness_clip["negative"] == int(np.sum(~_psd_2x2(raw.K, 0.0)))
        assert plan.stiffness_clip["above_max"] == int(np.sum(~_psd_2x2(k_max * np.eye(2) - raw.K, 0.0)))
        _check_clipped(raw, plan.gains, k_max)
        records[name] = plan.stiffness_clip
    assert records["anisotropic"]["negative"] >= 1 and records["anisotropic"]["range_N_per_m"][0] < 0
    assert records["isotropic"]["negative"] == 0


def _joint_filter(dt=0.002, bandwidth=25.0, sigma=2e-5):
    A, _, C = joint_filter_model(dt)
    r = measurement_variance(sigma, 0.0)
    return A, C, process_noise_for_bandwidth(dt, bandwidth, r), np.array([[r]])


def test_kalman_converges_to_drakes_steady_state_filter():
    from pydrake.systems.estimators import DiscreteTimeSteadyStateKalmanFilter

    A, C, W, V = _joint_filter()
    G, P_prior, P_post = finite_horizon_kalman(A, C, W, V, np.eye(3), steps=3000)
    L_drake = DiscreteTimeSteadyStateKalmanFilter(A, C, W, V)  # predictor form: A P C^T (C P C^T + V)^-1
    np.testing.assert_allclose(A @ G[-1], L_drake, rtol=1e-6)
    # Its prior covariance solves the DARE of the dual problem: Drake's DARE on (A^T, C^T).
    from pydrake.math import DiscreteAlgebraicRiccatiEquation

    np.testing.assert_allclose(P_prior[-1], DiscreteAlgebraicRiccatiEquation(A.T, C.T, W, V), rtol=1e-6)
    # A random MIMO system too.
    rng = np.random.default_rng(3)
    A = 0.9 * np.linalg.qr(rng.normal(size=(4, 4)))[0]
    C = rng.normal(size=(2, 4))
    X = rng.normal(size=(4, 4))
    W, V = X @ X.T * 0.01, np.diag([0.1, 0.2])
    G, P_prior, _ = finite_horizon_kalman(A, C, W, V, np.eye(4), steps=2000)
    np.testing.assert_allclose(A @ G[-1], DiscreteTimeSteadyStateKalmanFilter(A, C, W, V), rtol=1e-6)


def test_kalman_is_the_dual_riccati_of_the_lqr():
    # P_{k+1|k} of the filter with (A_k, C_k, W_k, V_k) is the cost-to-go of the LQR with
    # (A^T, C^T, Q = W, R = V) run backwards: finite_horizon_lqr on the time-reversed sequence.
    rng = np.random.default_rng(4)
    N, n, p = 25, 3, 1
    A = np.stack([np.eye(n) + 0.1 * rng.normal(size=(n, n)) for _ in range(N)])
    C = rng.normal(size=(N, p, n))
    W = np.stack([np.diag(rng.uniform(0.01, 0.1, n)) for _ in range(N)])
    V = np.array([[0.05]])
    P0 = np.diag([1.0, 2.0, 0.5])
    G, P_prior, _ = finite_horizon_kalman(A, C, W, V, P0)
    # The dual: S_k = Q_k + A_k^T S_{k+1} A_k - ... with the roles reversed in time. The filter's
    # prediction P_{k+1|k} = A_k P_{k|k} A_k^T + W_k and P_{k|k} = P - P C^T (C P C^T + V)^-1 C P.
    # The LQR step on (A^T, C^T) with S = P_{k|k-1}: S' = A S A^T + W - A S C^T (V + C S C^T)^-1 C S A^T.
    for k in range(N):
        Pk = P_prior[k]
        S = C[k] @ Pk @ C[k].T + V
        expected = A[k] @ (Pk - Pk @ C[k].T @ np.linalg.solve(S, C[k] @ Pk)) @ A[k].T + W[k]
        np.testing.assert_allclose(P_prior[k + 1], expected, rtol=1e-10)
    # The same through finite_horizon_lqr: one step from S_{T} = P_k, Q = W, (A^T, C^T).
    for k in (0, 7, 19):
        _, S_l = finite_horizon_lqr(A[k].T[None], C[k].T[None], np.zeros((1, n, n)), V, P_prior[k])
        np.testing.assert_allclose(A[k] @ (P_prior[k] - P_prior[k] @ C[k].T @ np.linalg.solve(
            C[k] @ P_prior[k] @ C[k].T + V, C[k] @ P_prior[k])) @ A[k].T, S_l[0], rtol=1e-9)


def test_kalman_estimate_equals_the_batch_least_squares_estimate():
    # Independent loop: for a linear Gaussian model the filtered estimate xhat_{N-1|N-1} is the
    # last state of the MAP trajectory (weighted least squares over all states, solved at once).
    rng = np.random.default_rng(5)
    dt = 0.01
    A, B, C = joint_filter_model(dt)
    N = 40
    W = white_jerk_covariance(dt, 50.0) + 1e-12 * np.eye(3)
    V = np.array([[1e-4]])
    P0 = np.diag([1e-2, 1e-1, 1.0])
    m0 = np.array([0.1, 0.0, 0.0])
    u = rng.normal(size=N)
    y = rng.normal(size=N) * 0.01 + np.cumsum(np.cumsum(u)) * dt * dt
    G, P_prior, P_post = finite_horizon_kalman(A, C, W, V, P0, steps=N)
    x = m0.copy()
    for k in range(N):
        x = x + G[k, :, 0] * (y[k] - C[0] @ x)
        post = x
        x = A @ x + B * u[k]
    # Batch: minimise |x0 - m0|^2_P0^-1 + sum |x_{k+1} - A x_k - B u_k|^2_W^-1 + sum |y_k - C x_k|^2_V^-1.
    n = 3
    rows, rhs = [], []

    def block(k):
        return slice(n * k, n * (k + 1))

    def add(blocks, r, info):
        """One weighted residual r - sum_k J_k x_k with information matrix ``info``."""
        J = np.zeros((len(r), n * N))
        for k, Jk in blocks:
            J[:, block(k)] = Jk
        Lc = np.linalg.cholesky(info)
        rows.append(Lc.T @ J)
        rhs.append(Lc.T @ r)

    add([(0, np.eye(n))], m0, np.linalg.inv(P0))
    for k in range(N - 1):
        add([(k + 1, np.eye(n)), (k, -A)], B * u[k], np.linalg.inv(W))
    for k in range(N):
        add([(k, C)], np.array([y[k]]), np.linalg.inv(V))
    X, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    np.testing.assert_allclose(post, X[block(N - 1)], rtol=1e-6, atol=1e-9)
    # And the posterior covariance is the marginal of the batch information matrix's inverse.
    H = np.vstack(rows)
    cov = np.linalg.inv(H.T @ H)
    np.testing.assert_allclose(P_post[-1], cov[block(N - 1), block(N - 1)], rtol=1e-5)


def test_bandwidth_sets_the_steady_state_filter_poles():
    # The white-jerk intensity omega^6 r dt puts the filter's closed-loop poles (A - A G C) near
    # the bandwidth: their continuous magnitudes within a factor 1.5 of 2 pi f, for 12-50 Hz.
    for f in (12.0, 25.0, 50.0):
        A, C, W, V = _joint_filter(dt=0.001, bandwidth=f)
        G, _, _ = finite_horizon_kalman(A, C, W, V, np.eye(3), steps=5000)
        z = np.linalg.eigvals(A - A @ G[-1] @ C)
        s = np.abs(np.log(z.astype(complex))) / 0.001
        assert np.all((s > 2 * np.pi * f / 1.5) & (s < 2 * np.pi * f * 1.5)), (f, s / (2 * np.pi))


def test_kalman_rejects_bad_shapes():
    with pytest.raises(ValueError, match="steps"):
        finite_horizon_kalman(np.eye(2), np.eye(2), np.eye(2), np.eye(2), np.eye(2))
    with pytest.raises(ValueError, match="x0_cov"):
        finite_horizon_kalman(np.eye(2), np.eye(2), np.eye(2), np.eye(2), np.eye(3), steps=3)
