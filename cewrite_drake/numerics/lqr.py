"""Time-varying finite-horizon LQR (paper eqs. 10-14), pure numpy: no Drake import.

The learned weights Q_t of an encoding become the gains of a Cartesian impedance: the pen point
on the writing plane is a discrete double integrator (eq. 10), the cost is
``sum_t xbar_t^T Qbar_t xbar_t + u_t^T R u_t`` with ``xbar = x - x_ref`` and the Riccati
recursion (eqs. 11-13) gives ``u_t = L_t xbar_t``.

Eq. (14) of the paper drops a factor A_t; the gain used here is the standard one
``L_t = -(R + B_t^T S_{t+1} B_t)^{-1} B_t^T S_{t+1} A_t`` (eq. 14 as printed drops A_t; see docs/method.md).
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


def point_mass_model(dt: float, mass_matrix):
    """The tool model (eq. 10) with a mass matrix: ``M pddot = u`` sampled every ``dt`` [s] (zero-order hold).

    Args:
        dt: sample period [s].
        mass_matrix: (d, d) symmetric positive definite mass [kg] (e.g. the apparent mass of
            the pen tip), or (T, d, d) one per sample.

    Returns:
        (A (2d, 2d) or (T, 2d, 2d), B (2d, d) or (T, 2d, d)), state (p, pdot) in m, m/s.
    """
    Mm = np.asarray(mass_matrix, dtype=float)
    if dt <= 0 or not np.all(np.isfinite(Mm)):
        raise ValueError(f"need dt > 0 and a finite mass matrix, got dt={dt}")
    Minv = np.linalg.inv(Mm)
    d = Mm.shape[-1]
    I = np.eye(d)
    Z = np.zeros((d, d))
    A = np.block([[I, dt * I], [Z, I]])
    B = np.concatenate([0.5 * dt * dt * Minv, dt * Minv], axis=-2)
    if Mm.ndim == 3:
        A = np.broadcast_to(A, (len(Mm),) + A.shape)
    return A, B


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


def _refine(X, substeps: int) -> np.ndarray:
    """(T, ...) samples -> ((T - 1) * substeps + 1, ...), linear between samples."""
    X = np.asarray(X, dtype=float)
    if substeps == 1:
        return X
    T = X.shape[0]
    s = np.linspace(0.0, T - 1.0, (T - 1) * substeps + 1)
    flat = X.reshape(T, -1)
    return np.stack([np.interp(s, np.arange(T), flat[:, j]) for j in range(flat.shape[1])], axis=1).reshape(
        (len(s),) + X.shape[1:])


def tool_mass_matrices(mass, T: int) -> np.ndarray:
    """(T, 2, 2) mass matrices [kg] from a scalar point mass or a (T, 2, 2) array (checked)."""
    m = np.asarray(mass, dtype=float)
    if m.ndim == 0:
        if not (np.isfinite(m) and m > 0):
            raise UserError(f"the tool mass must be positive and finite, got {float(m)}")
        return np.broadcast_to(float(m) * np.eye(2), (T, 2, 2))
    if m.shape != (T, 2, 2) or not np.all(np.isfinite(m)) or np.any(np.linalg.eigvalsh(0.5 * (m + np.swapaxes(m, 1, 2))) <= 0):
        raise UserError(f"the tool mass must be (T, 2, 2) = ({T}, 2, 2) positive definite matrices, got shape {m.shape}")
    return m


def impedance_gains(
    Q_m, *, duration: float, mass, R: float, velocity_weight: float = DEFAULT_VELOCITY_WEIGHT, substeps: int = 1
) -> ImpedanceGains:
    """Gains of the tool model for weights ``Q_m`` (T, 2, 2) [1/m^2] spread over ``duration`` [s].

    The T samples of Q_t are mapped uniformly onto [0, duration]. The tool model (eq. 10) is a
    point mass ``mass`` [kg] or, with ``mass`` (T, 2, 2), the time-varying A_t, B_t of a mass
    matrix per sample (the apparent mass of the pen tip along the plan). The recursion runs
    ``substeps`` LQR steps per sample interval (step ``duration / ((T - 1) substeps)``, Q_t and
    the mass linear in between), so that it can be designed at the rate the controller applies
    it; the gains are returned at the T samples. Input weight ``R * I`` [1/N^2], terminal weight Qbar_T.
    """
    Q_m = np.asarray(Q_m, dtype=float)
    T = Q_m.shape[0]
    if duration <= 0 or T < 2:
        raise UserError(f"need a positive writing duration and at least 2 samples, got {duration} s, {T}")
    if R <= 0:
        raise UserError(f"control_cost_R must be positive, got {R}")
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps}")
    substeps = int(substeps)
    masses = _refine(tool_mass_matrices(mass, T), substeps)
    Qbar = tool_cost(_refine(Q_m, substeps), velocity_weight)
    dt = duration / ((T - 1) * substeps)
    A, B = point_mass_model(dt, masses)
    L, S = finite_horizon_lqr(A, B, Qbar, R * np.eye(2), Qbar[-1])
    L, S = L[::substeps], S[:-1][::substeps]
    S = np.concatenate([S, S[-1:]])
    return ImpedanceGains(t=np.linspace(0.0, duration, T), K=-L[:, :, :2], D=-L[:, :, 2:], L=L, S=S)


def _sym(M) -> np.ndarray:
    return 0.5 * (M + np.swapaxes(M, -1, -2))


def stiffness_outside(gains: ImpedanceGains, k_max: float) -> dict:
    """What :func:`clip_stiffness` changes in ``gains`` at ``k_max`` [N/m]: the number of samples
    whose stiffness (the symmetric part of K_t) has an eigenvalue below 0 (``negative``) or above
    ``k_max`` (``above_max``), whose damping (symmetric part of D_t) has one below 0
    (``negative_damping``), and the eigenvalue range of the unclipped stiffness
    (``range_N_per_m``, [min, max])."""
    w = np.linalg.eigvalsh(_sym(gains.K))
    wd = np.linalg.eigvalsh(_sym(gains.D))
    return {"negative": int(np.sum(w[:, 0] < 0)), "above_max": int(np.sum(w[:, -1] > k_max)),
            "negative_damping": int(np.sum(wd[:, 0] < 0)), "range_N_per_m": [float(w.min()), float(w.max())]}


def clip_stiffness(gains: ImpedanceGains, k_max: float) -> ImpedanceGains:
    """The gains with the stiffness of every sample in [0, ``k_max``] [N/m] and its damping
    positive semi-definite (an impedance that is passive at every instant).

    A sample is changed when the symmetric part of K_t has an eigenvalue outside [0, k_max] or
    that of D_t one below 0 (:func:`stiffness_outside` counts them; the finite-horizon Riccati of
    an anisotropic tool mass and Q_t can give both, e.g. at its last, one-step sample). There
    K_t becomes the symmetric ``V clip(w, 0, k_max) V^T`` (w, V the eigenpairs of its symmetric
    part: its skew part, a force field that does work around loops, is dropped). The damping is
    scaled along the same eigenvectors by sqrt(k_max / k) where k > k_max, which keeps the damping
    ratio of each lowered direction (c / (2 sqrt(k m)) with m unchanged); where the symmetric part
    of the result has a negative eigenvalue, D_t becomes that symmetric part with its negative
    eigenvalues raised to 0. Gains with every sample inside are returned unchanged (the same object).
    """
    K = _sym(gains.K)
    w, V = np.linalg.eigh(K)
    wd = np.linalg.eigvalsh(_sym(gains.D))
    hit = (w[:, 0] < 0) | (w[:, -1] > k_max) | (wd[:, 0] < 0)
    if not np.any(hit):
        return gains
    scale = np.sqrt(np.minimum(1.0, k_max / np.maximum(w, 1e-300)))
    Kc = np.einsum("tij,tj,tkj->tik", V, np.clip(w, 0.0, k_max), V)
    S_ = np.einsum("tij,tj,tkj->tik", V, scale, V)
    Dc = S_ @ gains.D @ S_
    wD, VD = np.linalg.eigh(_sym(Dc))
    Dc = np.where((wD[:, 0] < 0)[:, None, None], np.einsum("tij,tj,tkj->tik", VD, np.maximum(wD, 0.0), VD), Dc)
    K_out = np.where(hit[:, None, None], Kc, gains.K)
    D_out = np.where(hit[:, None, None], Dc, gains.D)
    return ImpedanceGains(t=gains.t, K=K_out, D=D_out, L=-np.concatenate([K_out, D_out], axis=2), S=gains.S)


def finite_horizon_kalman(A, C, W, V, x0_cov, *, steps: int | None = None):
    """Forward Riccati recursion of a discrete time-varying Kalman filter (the dual of
    :func:`finite_horizon_lqr`).

    Model ``x_{k+1} = A_k x_k + B_k u_k + w_k``, ``y_k = C_k x_k + v_k`` with ``w ~ N(0, W_k)``,
    ``v ~ N(0, V_k)`` and a prior ``x_0 ~ N(xhat_0, x0_cov)``. At step k the measurement update is
    ``xhat_{k|k} = xhat_{k|k-1} + G_k (y_k - C_k xhat_{k|k-1})`` with the gain
    ``G_k = P_{k|k-1} C^T (C P_{k|k-1} C^T + V)^-1``, then the prediction
    ``P_{k+1|k} = A P_{k|k} A^T + W``.

    Args:
        A: (n, n) or (N, n, n); C: (p, n) or (N, p, n); W: (n, n) or (N, n, n); V: (p, p) or
            (N, p, p); x0_cov: (n, n) covariance of the prior at step 0.
        steps: N, needed when every matrix is constant.

    Returns:
        (G, P_prior, P_post): G (N, n, p) the gains; P_prior (N + 1, n, n) the covariances
        P_{k|k-1} (P_prior[0] = x0_cov); P_post (N, n, n) the covariances P_{k|k}.
    """
    A, C, W, V = (np.asarray(X, dtype=float) for X in (A, C, W, V))
    N = steps
    for X in (A, C, W, V):
        if X.ndim == 3:
            N = X.shape[0] if N is None else N
    if N is None:
        raise ValueError("steps is needed when A, C, W and V are all constant")
    n = A.shape[-1]
    p = C.shape[-2]
    A = _stack(A, N, (n, n), "A")
    C = _stack(C, N, (p, n), "C")
    W = _stack(W, N, (n, n), "W")
    V = _stack(V, N, (p, p), "V")
    P = np.asarray(x0_cov, dtype=float)
    if P.shape != (n, n):
        raise ValueError(f"x0_cov must be ({n}, {n}), got {P.shape}")
    G = np.empty((N, n, p))
    P_prior = np.empty((N + 1, n, n))
    P_post = np.empty((N, n, n))
    P_prior[0] = P
    for k in range(N):
        Gk, Pk = kalman_update_covariance(P_prior[k], C[k], V[k])
        G[k] = Gk
        P_post[k] = Pk
        P_prior[k + 1] = A[k] @ Pk @ A[k].T + W[k]
    return G, P_prior, P_post


def kalman_update_covariance(P, C, V):
    """One measurement update of a covariance: ``(G, P_post)`` from the prior ``P`` (..., n, n),
    ``C`` (..., p, n) and the measurement noise ``V`` (..., p, p) (batched over leading axes).

    Joseph form ``(I - G C) P (I - G C)^T + G V G^T``: symmetric and positive semi-definite in
    floating point (for one scalar measurement its equal ``P - s G G^T``, cheaper).
    """
    P = np.asarray(P, dtype=float)
    C = np.asarray(C, dtype=float)
    V = np.asarray(V, dtype=float)
    if P.ndim == 2 and C.shape[0] == 1:
        # One scalar measurement (the joint filter, every tick): with the optimal gain the Joseph
        # form equals P - s G G^T, s = C P C^T + V; no solve, no identity.
        PC = P @ C[0]
        s = float(C[0] @ PC + V[0, 0])
        G = PC / s
        return G[:, None], P - s * np.outer(G, G)
    Ct = np.swapaxes(C, -1, -2)
    S = C @ P @ Ct + V
    G = np.swapaxes(np.linalg.solve(S, C @ P), -1, -2)  # P C^T S^-1 (S, P symmetric)
    IGC = np.eye(P.shape[-1]) - G @ C
    P_post = IGC @ P @ np.swapaxes(IGC, -1, -2) + G @ V @ np.swapaxes(G, -1, -2)
    return G, 0.5 * (P_post + np.swapaxes(P_post, -1, -2))


def constant_gains_like(
    gains: ImpedanceGains, *, mass, R: float, velocity_weight: float = DEFAULT_VELOCITY_WEIGHT,
    stiffness: float | None = None, substeps: int = 1,
) -> ImpedanceGains:
    """Constant isotropic stiffness: by default the mean stiffness of ``gains``, else ``stiffness`` [N/m].

    The mean stiffness is the mean over time of trace(K_t) / 2. The constant gains are the LQR
    gains of a constant isotropic weight q I (found by bisection on log q) on the same tool
    model (``mass`` as in :func:`impedance_gains`), so their damping is the one the same tool
    model and R give; the recursion runs over the same horizon and its stiffness is matched at
    mid-horizon. K is then that constant; D_t follows the tool mass (with a point mass:
    constant), so the damping ratio is the design's along the whole letter.
    """
    T = gains.K.shape[0]
    duration = float(gains.t[-1])
    target = float(np.mean(np.trace(gains.K, axis1=1, axis2=2)) / 2) if stiffness is None else float(stiffness)

    def run(logq):
        Q = np.broadcast_to(np.exp(logq) * np.eye(2), (T, 2, 2))
        return impedance_gains(Q, duration=duration, mass=mass, R=R, velocity_weight=velocity_weight, substeps=substeps)

    lo, hi = -10.0, 40.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.trace(run(mid).K[T // 2]) / 2 < target:
            lo = mid
        else:
            hi = mid
    g = run(0.5 * (lo + hi))
    k = 0.5 * np.trace(g.K[T // 2])
    K = np.broadcast_to(k * np.eye(2), g.K.shape).copy()
    # The recursion's terminal transient is not the constant baseline: D where K has settled.
    settled = np.abs(np.trace(g.K, axis1=1, axis2=2) / 2 - k) <= 0.01 * k
    D = g.D.copy()
    last = int(np.nonzero(settled)[0].max()) if settled.any() else T // 2
    D[last:] = D[last]
    D[: T // 2][~settled[: T // 2]] = D[T // 2]
    L = -np.concatenate([K, D], axis=2)
    return ImpedanceGains(t=gains.t, K=K, D=D, L=L, S=g.S)
