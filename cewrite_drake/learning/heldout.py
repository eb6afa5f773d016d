"""Held-out evaluation of per-time 2-D Gaussian models of a letter.

Every model compared on a held-out demonstration is reduced to the same object: a mean
``m_t`` and a covariance ``S_t`` per time step, :class:`PerTimeGaussian`. Scores:

* ``loglik_per_step``: ``(1/T) sum_t log N(x_t; m_t, S_t)`` of the held-out demo x (T, 2),
  nats per step (higher is better). Units: the log-density is of positions in the demos'
  units, so numbers of different letters are comparable only in differences between models.
* ``rmse``: ``sqrt((1/T) sum_t |x_t - m_t|^2)``, the demos' units.

The models built here:

* :func:`cost_model_gaussian` - our encoding: ``exp(-J) / Z`` with ``J = sum_t e_t^T Q_t e_t`` is
  the Gaussian of mean x_ref and covariance ``(2 Q_t)^-1`` (so its log-likelihood is minus
  :func:`~cewrite_drake.learning.encode.heldout_nll`);
* :func:`mean_covariance_model` - the plain per-time mean and (ML) covariance of the training demos;
* :func:`tangent_normal_model` - the closed-form ML estimate of the paper's own model family: the
  per-time mean and variances diagonal in the mean's (tangent, normal) frame.
* :func:`local_full_model` - the closed-form estimate of our default (local-full) encoding: the
  per-time mean and the encoding's regularised covariance.

The demos' spread goes to zero where they all meet (every LASA demo ends at the origin), where
an ML variance is 0 and a held-out demo has log-likelihood minus infinity. The estimators
therefore take a variance floor, by default the one our encoding uses (std ``min_std_fraction``
of the letter's scale, :func:`variance_floor`); with it each estimator is the ML estimate under
the constraint "every variance >= floor" (eigenvalues of S_t for the full covariance, the two
frame variances for the diagonal one), which for a Gaussian is the unconstrained estimate clipped
at the floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..artifacts import CostModel
from ..errors import UserError
from ..numerics.covariance import demo_covariance, floor_eigenvalues, gaussian_log_density, local_full_estimate
from ..numerics.frames import tangent_normal
from .data import Demos
from .encode import EncodeSettings, chosen_diagonal_shrinkage

@dataclass(frozen=True)
class PerTimeGaussian:
    """A per-time 2-D Gaussian model of a letter: x_t ~ N(mean_t, cov_t), independent over t.

    Attributes:
        mean: (T, 2) the demos' units.
        cov: (T, 2, 2) symmetric positive definite, the demos' units squared.
    """

    mean: np.ndarray
    cov: np.ndarray

    def __post_init__(self):
        mean = np.ascontiguousarray(self.mean, dtype=float)
        cov = np.ascontiguousarray(self.cov, dtype=float)
        if mean.ndim != 2 or mean.shape[1] != 2 or cov.shape != (len(mean), 2, 2):
            raise UserError(f"a per-time Gaussian needs mean (T, 2) and cov (T, 2, 2), got {mean.shape} and {cov.shape}")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
            raise UserError("a per-time Gaussian's mean and covariance must be finite")
        if np.any(np.linalg.eigvalsh(0.5 * (cov + np.swapaxes(cov, 1, 2))) <= 0):
            raise UserError("a per-time Gaussian's covariances must be positive definite")
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "cov", cov)

    @property
    def n_steps(self) -> int:
        return len(self.mean)

    def log_density(self, x) -> np.ndarray:
        """(T,) ``log N(x_t; mean_t, cov_t)`` of one trajectory x (T, 2)."""
        return gaussian_log_density(x, self.mean, self.cov)

    def loglik_per_step(self, x) -> float:
        """Mean over t of :meth:`log_density` (nats per step)."""
        return float(np.mean(self.log_density(x)))

    def rmse(self, x) -> float:
        """RMSE of this model's mean to the trajectory x (T, 2), see :func:`rmse`."""
        return rmse(self.mean, x)

    def scores(self, x) -> dict[str, float]:
        """``{"loglik_per_step": ..., "rmse": ...}`` of the held-out trajectory x (T, 2)."""
        return {"loglik_per_step": self.loglik_per_step(x), "rmse": self.rmse(x)}


def rmse(mean, x) -> float:
    """``sqrt((1/T) sum_t |x_t - mean_t|^2)`` of two (T, 2) trajectories (the demos' units)."""
    d = np.asarray(x, dtype=float) - np.asarray(mean, dtype=float)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=-1))))


def letter_scale(demos) -> float:
    """Half the largest extent of the demos (D, T, 2) over x and y: the scale s of the encoding's
    normalised coordinates (:class:`~cewrite_drake.learning.encode.EncodingProblem`)."""
    flat = np.asarray(demos, dtype=float).reshape(-1, 2)
    return float(0.5 * np.max(flat.max(axis=0) - flat.min(axis=0))) or 1.0


def variance_floor(demos, min_std_fraction: float = EncodeSettings.min_std_fraction) -> float:
    """``(min_std_fraction * s)^2``: the smallest variance our encoding can express (its upper
    bound on log q), the demos' units squared. The peers get the same floor, so that no model
    wins or loses a held-out step by a different floor."""
    return (min_std_fraction * letter_scale(demos)) ** 2


def cost_model_gaussian(cost: CostModel) -> PerTimeGaussian:
    """Our encoding as a per-time Gaussian: mean x_ref, covariance ``(2 Q_t)^-1``."""
    return PerTimeGaussian(cost.x_ref, np.linalg.inv(2.0 * np.asarray(cost.Q)))


def _checked_demos(demos) -> np.ndarray:
    x = np.asarray(demos.positions if isinstance(demos, Demos) else demos, dtype=float)
    if x.ndim != 3 or x.shape[2] != 2 or x.shape[0] < 1 or x.shape[1] < 2:
        raise UserError(f"expected training demos of shape (D >= 1, T >= 2, 2), got {x.shape}")
    return x


def _floor_of(x, floor):
    floor = variance_floor(x) if floor is None else float(floor)
    if not floor > 0:
        raise UserError(f"the variance floor must be positive, got {floor}")
    return floor


def mean_covariance_model(demos, floor: float | None = None) -> PerTimeGaussian:
    """The plain per-time mean and ML covariance (divided by D) of training demos (D, T, 2).

    The covariance's eigenvalues are clipped at ``floor`` (default :func:`variance_floor`): the
    ML covariance among those whose eigenvalues are all >= floor.
    """
    x = _checked_demos(demos)
    mean, cov = demo_covariance(x)
    return PerTimeGaussian(mean, floor_eigenvalues(cov, _floor_of(x, floor)))


def local_full_model(demos, settings: EncodeSettings = EncodeSettings()) -> PerTimeGaussian:
    """The closed-form estimate of the local-full encoding of training demos (D, T, 2): the
    per-time mean and the regularised covariance of ``settings`` (``diagonal_shrinkage``
    chosen by leave-one-demo-out as the encoder does), floored at :func:`variance_floor`.

    What the encoding's likelihood is maximised by when x_ref is the mean and q, phi may vary
    freely over time (the CEM's are RBF-smooth): the gap to the CEM's model is the optimiser's
    and the basis's, not the model's.
    """
    x = _checked_demos(demos)
    floor = variance_floor(x, settings.min_std_fraction)
    c = settings.covariance
    beta, _ = chosen_diagonal_shrinkage(x, c, floor)
    return PerTimeGaussian(*local_full_estimate(x, window=c["window"], shrinkage=c["shrinkage"],
                                                diagonal_shrinkage=beta, inflation=c["inflation"], floor=floor))


def tangent_normal_model(demos, floor: float | None = None) -> PerTimeGaussian:
    """The closed-form per-time estimator of the paper's model family, from demos (D, T, 2).

    Mean: the per-time mean m_t; covariance ``R_t diag(v_tan, v_nor) R_t^T`` in the (tangent,
    normal) frame R_t of m (:func:`~cewrite_drake.numerics.frames.tangent_normal`) with
    ``v = max(floor, (1/D) sum_d ((x_d,t - m_t) . axis)^2)``. For the frame held at the mean's,
    this is the ML fit of (m_t, v_tan, v_nor) under ``v >= floor``; in the weights of eq. (3),
    ``q = 1 / (2 v)``.
    """
    x = _checked_demos(demos)
    floor = _floor_of(x, floor)
    mean = x.mean(axis=0)
    tangent, normal = tangent_normal(mean)
    dev = x - mean
    v_tan = np.maximum(np.mean(np.sum(dev * tangent, axis=-1) ** 2, axis=0), floor)
    v_nor = np.maximum(np.mean(np.sum(dev * normal, axis=-1) ** 2, axis=0), floor)
    cov = (v_tan[:, None, None] * tangent[:, :, None] * tangent[:, None, :]
           + v_nor[:, None, None] * normal[:, :, None] * normal[:, None, :])
    return PerTimeGaussian(mean, cov)


def leave_one_out(demos: Demos, heldout: int) -> tuple[Demos, np.ndarray]:
    """``(training demos, held-out demo (T, 2))``: every demo but the one at position ``heldout``."""
    if not 0 <= int(heldout) < demos.n_demos:
        raise UserError(f"held-out demo {heldout} is out of range: {demos.source} has demos 0..{demos.n_demos - 1}")
    keep = [i for i in range(demos.n_demos) if i != int(heldout)]
    return demos.select(keep), demos.positions[int(heldout)].copy()
