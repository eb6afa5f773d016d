"""Per-time 2-D covariances of a few demonstrations: the regularised covariance the encoding's
likelihood sees, Gaussian log-densities, and the leave-one-demo-out choice of a regulariser.

Six demos give a noisy per-step covariance whose smallest eigenvalue is biased low; a demo that
was not in the training set then pays for it. :func:`regularised_covariance` pools neighbouring
steps, shrinks toward isotropic and toward the diagonal in a given frame (the tangent/normal
frame of the demos' mean: the paper's model family), and inflates. How much to shrink toward the
frame differs between letters (demos that spread along the tangent or the normal, or obliquely),
so :func:`select_diagonal_shrinkage` chooses it per letter from the training demos alone.
"""

from __future__ import annotations

import math

import numpy as np

from .frames import tangent_normal

LOG_2PI = math.log(2.0 * math.pi)


def demo_covariance(demos) -> tuple[np.ndarray, np.ndarray]:
    """``(mean (T, 2), covariance (T, 2, 2))`` of demos (D, T, 2): the per-time mean and the ML
    covariance (divided by D), in the demos' units (squared)."""
    demos = np.asarray(demos, dtype=float)
    mean = demos.mean(axis=0)
    dev = demos - mean
    return mean, np.einsum("dti,dtj->tij", dev, dev) / demos.shape[0]


def frame_diagonal(cov, tangent, normal) -> np.ndarray:
    """(T, 2, 2) ``cov`` (T, 2, 2) with its off-diagonal part in the frame (tangent, normal)
    (T, 2 each, orthonormal) removed: ``sum_u (u^T S u) u u^T``. The trace is kept."""
    return sum(np.einsum("ti,tij,tj->t", u, cov, u)[:, None, None] * u[:, :, None] * u[:, None, :]
               for u in (tangent, normal))


def regularised_covariance(cov, *, window: int = 1, shrinkage: float = 0.0, diagonal_shrinkage: float = 0.0,
                           frame=None, inflation: float = 1.0) -> np.ndarray:
    """(T, 2, 2) ``c ((1 - beta) S'_t + beta diag_frame(S'_t))``, ``S'_t = (1 - alpha) S_t + alpha tr(S_t) / 2 I``.

    ``S_t`` is the mean of ``cov`` (T, 2, 2) over the ``window`` (odd) steps centred on t, the
    first and last step repeated beyond the ends (so the spread at a converged end stays small,
    but not smaller than its neighbours'); ``alpha = shrinkage`` shrinks toward isotropic
    (Ledoit-Wolf style), ``beta = diagonal_shrinkage`` toward the diagonal in ``frame`` =
    (tangent, normal) (T, 2 each; :func:`frame_diagonal`), ``c = inflation``. All defaults return
    ``cov`` itself.
    """
    cov = np.asarray(cov, dtype=float)
    if window == 1 and shrinkage == 0.0 and diagonal_shrinkage == 0.0 and inflation == 1.0:
        return cov
    h = window // 2
    padded = np.concatenate([np.repeat(cov[:1], h, axis=0), cov, np.repeat(cov[-1:], h, axis=0)])
    c = np.concatenate([np.zeros((1, 2, 2)), np.cumsum(padded, axis=0)])
    pooled = (c[window:] - c[:-window]) / window
    iso = 0.5 * np.trace(pooled, axis1=1, axis2=2)[:, None, None] * np.eye(2)
    shrunk = (1.0 - shrinkage) * pooled + shrinkage * iso
    if diagonal_shrinkage > 0.0:
        if frame is None:
            raise ValueError("diagonal_shrinkage needs the frame (tangent, normal) to shrink toward")
        shrunk = (1.0 - diagonal_shrinkage) * shrunk + diagonal_shrinkage * frame_diagonal(shrunk, *frame)
    return inflation * shrunk


def floor_eigenvalues(cov, floor: float) -> np.ndarray:
    """(T, 2, 2) ``cov`` with its eigenvalues clipped at ``floor`` from below: for a Gaussian,
    the ML covariance under the constraint "every variance >= floor"."""
    w, V = np.linalg.eigh(cov)
    return np.einsum("tik,tk,tjk->tij", V, np.maximum(w, floor), V)


def gaussian_log_density(x, mean, cov) -> np.ndarray:
    """(..., T) log-density of 2-D points x (..., T, 2) under N(mean, cov), (T, 2) and (T, 2, 2).

    Closed form for 2 x 2: ``-log 2 pi - log det S / 2 - e^T S^-1 e / 2``.
    """
    e = np.asarray(x, dtype=float) - mean
    a, b, c = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
    det = a * c - b * b
    ex, ey = e[..., 0], e[..., 1]
    maha = (c * ex * ex - 2.0 * b * ex * ey + a * ey * ey) / det
    return -LOG_2PI - 0.5 * np.log(det) - 0.5 * maha


def local_full_estimate(demos, *, window: int, shrinkage: float, diagonal_shrinkage: float, inflation: float,
                        floor: float) -> tuple[np.ndarray, np.ndarray]:
    """``(mean (T, 2), covariance (T, 2, 2))``: the closed-form local-full model of demos (D, T, 2).

    The per-time mean and the :func:`regularised_covariance` of the demos (diagonal shrinkage in
    the mean's tangent/normal frame), eigenvalues floored at ``floor``: what the encoding's
    local-full likelihood is maximised by when x_ref is the mean (a fixed covariance: the ML
    x_ref of ``sum_d (x_d - x_ref)^T Q (x_d - x_ref)`` is the mean whatever Q is).
    """
    mean, cov = demo_covariance(demos)
    frame = tangent_normal(mean) if diagonal_shrinkage > 0 else None
    cov = regularised_covariance(cov, window=window, shrinkage=shrinkage, diagonal_shrinkage=diagonal_shrinkage,
                                 frame=frame, inflation=inflation)
    return mean, floor_eigenvalues(cov, floor)


def select_diagonal_shrinkage(demos, candidates, *, window: int, shrinkage: float, inflation: float,
                              floor: float) -> tuple[float, np.ndarray]:
    """Leave-one-demo-out choice of ``diagonal_shrinkage`` among ``candidates`` for demos (D, T, 2).

    For each demo d: :func:`local_full_estimate` of the other D - 1 demos at each candidate, and
    the log-likelihood per step of demo d under it. The score of a candidate is the median over
    the D held-out demos (one demo that lies off the others, e.g. at a converged end, does not
    decide it alone); the best score wins, the first candidate on ties. Deterministic.

    Returns:
        (the chosen candidate, scores (len(candidates),) in nats per step, the demos' units).
    """
    demos = np.asarray(demos, dtype=float)
    D = demos.shape[0]
    if D < 3:
        raise ValueError("choosing diagonal_shrinkage by leave-one-demo-out needs at least 3 demos")
    ll = np.empty((D, len(candidates)))
    for d in range(D):
        rest = np.delete(demos, d, axis=0)
        mean, cov = demo_covariance(rest)
        frame = tangent_normal(mean)
        for j, beta in enumerate(candidates):
            S = regularised_covariance(cov, window=window, shrinkage=shrinkage, diagonal_shrinkage=beta,
                                       frame=frame, inflation=inflation)
            ll[d, j] = np.mean(gaussian_log_density(demos[d], mean, floor_eigenvalues(S, floor)))
    scores = np.median(ll, axis=0)
    return float(candidates[int(np.argmax(scores))]), scores
