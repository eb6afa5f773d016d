"""The local-frame quadratic cost of the paper, eq. (3), and its closed-form partition function.

Two precision models share the cost's form ``Q_t = R(theta_t + phi_t) diag(q_1, q_2) R^T`` with
theta_t the direction of x_ref's tangent:

- ``local-diagonal`` (the paper): ``phi_t = 0``; q_1, q_2 are the weights along the tangent
  and the normal.
- ``local-full``: the principal axes of Q_t make a learned angle ``phi_t`` with the tangent;
  q_1, q_2 are the weights along them. Still relative to x_ref's frame, so a letter's Q_t
  transfers to another letter (Fig. 14) in both models.
"""

from __future__ import annotations

import numpy as np

from .frames import principal_axes, tangent_normal

PRECISION_MODELS = ("local-diagonal", "local-full")


def local_costs(x, x_ref, q_local, *, phi_local=None, frames=None) -> np.ndarray:
    """Per-time cost ``C_t = (x_t - x_ref_t)^T Q_t (x_t - x_ref_t)``, eq. (3).

    ``Q_t = R(theta_t + phi_t) diag(q_local_t) R(theta_t + phi_t)^T`` with theta_t the tangent's
    direction of ``x_ref``.

    Args:
        x: (..., T, 2) trajectories to evaluate (broadcast against ``x_ref``).
        x_ref: (..., T, 2) reference trajectories.
        q_local: (..., T, 2) positive principal weights.
        phi_local: (..., T) angle of the first principal axis from the tangent (rad); None: 0
            (the paper's weights along tangent and normal).
        frames: optional precomputed ``tangent_normal(x_ref)``.

    Returns:
        (..., T) costs, in the units of ``q_local`` times squared units of ``x``.
    """
    tangent, normal = principal_axes(*(tangent_normal(x_ref) if frames is None else frames), phi_local)
    e = np.asarray(x, dtype=float) - x_ref
    a = np.sum(e * tangent, axis=-1)
    b = np.sum(e * normal, axis=-1)
    return q_local[..., 0] * a * a + q_local[..., 1] * b * b


def trajectory_cost(x, x_ref, q_local, *, phi_local=None, frames=None) -> np.ndarray:
    """Accumulated cost ``J = sum_t C_t`` (...,) of :func:`local_costs`."""
    return local_costs(x, x_ref, q_local, phi_local=phi_local, frames=frames).sum(axis=-1)


def log_partition_closed_form(log_q_local) -> np.ndarray:
    """Exact ``log Z_t = log int exp(-C_t(x)) dx = log(pi) - (log q_1 + log q_2) / 2``.

    For the quadratic cost over an unconstrained x_t in R^2 (footnote 1 of the paper).
    ``log_q_local`` is (..., T, 2); returns (..., T). The trajectory's ``log Z`` is the sum
    over t because the cost has no coupling across time. The angle phi_t does not enter:
    det Q_t = q_1 q_2 in every frame.
    """
    log_q_local = np.asarray(log_q_local, dtype=float)
    return np.log(np.pi) - 0.5 * log_q_local.sum(axis=-1)
