"""Time-varying finite-horizon LQR (paper eqs. 10-14), pure numpy: no Drake import.

The learned weights Q_t of an encoding become the gains of a Cartesian impedance: the pen point
on the writing plane is a discrete double integrator (eq. 10), the cost is
``sum_t xbar_t^T Qbar_t xbar_t + u_t^T R u_t`` with ``xbar = x - x_ref`` and the Riccati
recursion (eqs. 11-13) gives ``u_t = L_t xbar_t``.

Eq. (14) of the paper drops a factor A_t; the gain used here is the standard one
``L_t = -(R + B_t^T S_{t+1} B_t)^{-1} B_t^T S_{t+1} A_t`` (eq. 14 as printed drops A_t; see reports/method.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UserError

#: Velocity weight of the tool cost, relative units (the paper's 1e-4).
DEFAULT_VELOCITY_WEIGHT = 1e-4


def _stack(M, T: int, shape: tuple[int, int], name: str) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    if M.shape == shape:
        return np.broadcast_to(M, (T,) + shape)
    if M.shape == (T,) + shape:
        return M
    raise ValueError(f"{name} has shape {M.shape}, expected {shape} or {(T,) + shape}")


def finite_horizon_lqr(A, B, Q, R, Q_final):
    """Backward Riccati recursion of a discrete time-varying LQR.

    Minimises ``sum_{t<T} (x_t^T Q_t x_t + u_t^T R u_t) + x_T^T Q_final x_T`` subject to
    ``x_{t+1} = A_t x_t + B_t u_t``.

    Args:
        A: (n, n) or (T, n, n) dynamics.
        B: (n, m) or (T, n, m) input matrices.
        Q: (T, n, n) symmetric positive semi-definite state weights.
        R: (m, m) symmetric positive definite input weight.
        Q_final: (n, n) terminal weight.

    Returns:
        (L, S): L (T, m, n) with the optimal ``u_t = L_t x_t``; S (T + 1, n, n) the cost-to-go
        matrices with ``S_T = Q_final``.
    """
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 3 or Q.shape[1] != Q.shape[2]:
        raise ValueError(f"Q must have shape (T, n, n), got {Q.shape}")
    T, n, _ = Q.shape
    B = np.asarray(B, dtype=float)
    m = B.shape[-1]
    A = _stack(A, T, (n, n), "A")
    B = _stack(B, T, (n, m), "B")
    R = np.asarray(R, dtype=float)
    Q_final = np.asarray(Q_final, dtype=float)
    if R.shape != (m, m) or Q_final.shape != (n, n):
        raise ValueError(f"R must be ({m}, {m}) and Q_final ({n}, {n}), got {R.shape}, {Q_final.shape}")
    L = np.empty((T, m, n))
    S = np.empty((T + 1, n, n))
    S[T] = Q_final
    AT = np.ascontiguousarray(np.swapaxes(A, 1, 2))
    BT = np.ascontiguousarray(np.swapaxes(B, 1, 2))
    for t in range(T - 1, -1, -1):
        Sn = S[t + 1]
        SA = Sn @ A[t]
        SB = Sn @ B[t]
        Lt = _solve_small(-(R + BT[t] @ SB), BT[t] @ SA)
        L[t] = Lt
        S[t] = Q[t] + AT[t] @ (SA + SB @ Lt)  # = Q + A^T S A - A^T S B G^-1 B^T S A
    # Round-off asymmetry stays at machine precision over the horizon; symmetrise once.
    S = 0.5 * (S + np.swapaxes(S, 1, 2))
    return L, S


def _solve_small(G, Y):
    """G^-1 Y for a small invertible G (closed form for 1x1 and 2x2: the
    recursion is dominated by call overheads, not flops)."""
    if G.shape == (1, 1):
        return Y / G[0, 0]
    if G.shape == (2, 2):
        a, b, c, d = G[0, 0], G[0, 1], G[1, 0], G[1, 1]
        det = a * d - b * c
        return np.array([[d, -b], [-c, a]]) @ Y / det
    return np.linalg.solve(G, Y)


def double_integrator(dt: float, mass: float, dim: int = 2):
    """The tool model (eq. 10): a point mass ``mass`` [kg] driven by a force, sampled every ``dt`` [s].

    State ``(p, pdot)`` (2 dim,) in m and m/s, input a force (dim,) in N, zero-order hold.

    Returns:
        (A (2dim, 2dim), B (2dim, dim)).
    """
    if dt <= 0 or mass <= 0:
        raise ValueError(f"need dt > 0 and mass > 0, got dt={dt}, mass={mass}")
    I = np.eye(dim)
    Z = np.zeros((dim, dim))
    A = np.block([[I, dt * I], [Z, I]])
    B = np.vstack([0.5 * dt * dt / mass * I, dt / mass * I])
    return A, B


@dataclass(frozen=True)
class ImpedanceGains:
    """Time-varying Cartesian gains from the LQR of the tool model.

    Attributes:
        t: (T,) time [s] of each gain sample from the start of writing.
        K: (T, 2, 2) stiffness [N/m] (the position block of -L_t).
        D: (T, 2, 2) damping [N s/m] (the velocity block of -L_t).
        L: (T, 2, 4) the LQR gains, ``u = L (x - x_ref, xdot - xdot_ref)``.
        S: (T + 1, 4, 4) cost-to-go matrices.
    """

    t: np.ndarray
    K: np.ndarray
    D: np.ndarray
    L: np.ndarray
    S: np.ndarray


def tool_cost(Q_m, velocity_weight: float = DEFAULT_VELOCITY_WEIGHT) -> np.ndarray:
    """Qbar_t = blockdiag(Q_t, velocity_weight I) (T, 4, 4) from Q_t (T, 2, 2) in 1/m^2."""
    Q_m = np.asarray(Q_m, dtype=float)
    T = Q_m.shape[0]
    Qbar = np.zeros((T, 4, 4))
    Qbar[:, :2, :2] = Q_m
    Qbar[:, 2:, 2:] = velocity_weight * np.eye(2)
    return Qbar


def impedance_gains(
    Q_m, *, duration: float, mass: float, R: float, velocity_weight: float = DEFAULT_VELOCITY_WEIGHT
) -> ImpedanceGains:
    """Gains of the tool model for weights ``Q_m`` (T, 2, 2) [1/m^2] spread over ``duration`` [s].

    The T samples of Q_t are mapped uniformly onto [0, duration], so the LQR step is
    ``duration / (T - 1)``; the input weight is ``R * I`` [1/N^2] and the terminal weight Qbar_T.
    """
    Q_m = np.asarray(Q_m, dtype=float)
    T = Q_m.shape[0]
    if duration <= 0 or T < 2:
        raise UserError(f"need a positive writing duration and at least 2 samples, got {duration} s, {T}")
    if R <= 0:
        raise UserError(f"control_cost_R must be positive, got {R}")
    dt = duration / (T - 1)
    A, B = double_integrator(dt, mass)
    Qbar = tool_cost(Q_m, velocity_weight)
    L, S = finite_horizon_lqr(A, B, Qbar, R * np.eye(2), Qbar[-1])
    return ImpedanceGains(t=np.linspace(0.0, duration, T), K=-L[:, :, :2], D=-L[:, :, 2:], L=L, S=S)


def constant_gains_like(
    gains: ImpedanceGains, *, mass: float, R: float, velocity_weight: float = DEFAULT_VELOCITY_WEIGHT
) -> ImpedanceGains:
    """Constant isotropic gains whose stiffness equals the mean stiffness of ``gains``.

    The mean stiffness is the mean over time of trace(K_t) / 2. The constant gains are the LQR
    gains of a constant isotropic weight q I (found by bisection on log q), so their damping is
    the one the same tool model and R would give; the recursion runs over the same horizon
    and its stiffness is matched at mid-horizon.
    """
    T = gains.K.shape[0]
    duration = float(gains.t[-1])
    target = float(np.mean(np.trace(gains.K, axis1=1, axis2=2)) / 2)

    def run(logq):
        Q = np.broadcast_to(np.exp(logq) * np.eye(2), (T, 2, 2))
        return impedance_gains(Q, duration=duration, mass=mass, R=R, velocity_weight=velocity_weight)

    lo, hi = -10.0, 40.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if run(mid).K[T // 2, 0, 0] < target:
            lo = mid
        else:
            hi = mid
    g = run(0.5 * (lo + hi))
    k = g.K[T // 2]
    d = g.D[T // 2]
    K = np.broadcast_to(k, g.K.shape).copy()
    D = np.broadcast_to(d, g.D.shape).copy()
    L = -np.concatenate([K, D], axis=2)
    return ImpedanceGains(t=gains.t, K=K, D=D, L=L, S=g.S)
