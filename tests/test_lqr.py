"""finite_horizon_lqr against Drake's regulators and closed forms (no diagram)."""

import numpy as np
import pytest
from pydrake.systems.controllers import (
    DiscreteTimeLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
)
from pydrake.systems.primitives import LinearSystem

from cewrite_drake.errors import UserError
from cewrite_drake.numerics.lqr import constant_gains_like, double_integrator, finite_horizon_lqr, impedance_gains, tool_cost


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
