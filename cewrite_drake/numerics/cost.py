"""The local-frame quadratic cost of the paper, eq. (3), and its closed-form partition function."""

from __future__ import annotations

import numpy as np

from .frames import tangent_normal


def local_costs(x, x_ref, q_local, *, frames=None) -> np.ndarray:
    """Per-time cost ``C_t = (x_t - x_ref_t)^T Q_t (x_t - x_ref_t)``, eq. (3).

    ``Q_t = R_t diag(q_local_t) R_t^T`` with R_t the (tangent, normal) frame of ``x_ref``.

    Args:
        x: (..., T, 2) trajectories to evaluate (broadcast against ``x_ref``).
        x_ref: (..., T, 2) reference trajectories.
        q_local: (..., T, 2) positive weights along (tangent, normal) of ``x_ref``.
        frames: optional precomputed ``tangent_normal(x_ref)``.

    Returns:
        (..., T) costs, in the units of ``q_local`` times squared units of ``x``.
    """
    tangent, normal = tangent_normal(x_ref) if frames is None else frames
    e = np.asarray(x, dtype=float) - x_ref
    a = np.sum(e * tangent, axis=-1)
    b = np.sum(e * normal, axis=-1)
    return q_local[..., 0] * a * a + q_local[..., 1] * b * b


def trajectory_cost(x, x_ref, q_local, *, frames=None) -> np.ndarray:
    """Accumulated cost ``J = sum_t C_t`` (...,) of :func:`local_costs`."""
    return local_costs(x, x_ref, q_local, frames=frames).sum(axis=-1)


def log_partition_closed_form(log_q_local) -> np.ndarray:
    """Exact ``log Z_t = log int exp(-C_t(x)) dx = log(pi) - (log q_tan + log q_nor) / 2``.

    For the quadratic cost over an unconstrained x_t in R^2 (footnote 1 of the paper).
    ``log_q_local`` is (..., T, 2); returns (..., T). The trajectory's ``log Z`` is the sum
    over t because the cost has no coupling across time.
    """
    log_q_local = np.asarray(log_q_local, dtype=float)
    return np.log(np.pi) - 0.5 * log_q_local.sum(axis=-1)
