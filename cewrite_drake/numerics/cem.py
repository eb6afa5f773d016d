"""The cross-entropy method (CEM) with soft, exponentiated sample weights.

A Gaussian proposal N(mean, Sigma) is sampled, every sample is weighted by the normalised
exponential of its relative cost (as PI^BB does, Stulp & Oudeyer 2012, the paper's [8]), and the
mean and covariance are moved towards the weighted samples with a smoothing factor (de Boer et
al. 2005). Three additions make it usable on trajectories with a hundred and more parameters:

* **Local credit.** When the cost is a sum of local terms (a trajectory cost is a sum over
  time), the objective may return, besides the total cost (N,), a cost per parameter (N, P):
  the part of the total that parameter can influence. Each parameter is then updated with its
  own soft weights, like PI^2's per-time-step weighting. With a scalar cost only, every
  parameter shares one set of weights (the plain CEM).
* **Nullspace projection.** With a projector onto the null space of linear constraints (see
  :mod:`cewrite_drake.numerics.nullspace`), every sample and every mean step keeps the constraints.
* **Covariance floor.** The per-parameter standard deviation never falls below ``sigma_floor``,
  so a covariance that collapses early does not end the search.

Use it through :func:`minimize`, or drive it with :meth:`CrossEntropyMethod.ask` /
:meth:`CrossEntropyMethod.tell`. Every population is evaluated in one vectorised call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from tqdm import tqdm

from .fields import check_fields, integer, non_negative, one_of, real


def soft_weights(costs, temperature: float) -> np.ndarray:
    """Normalised exponential weights of costs, along axis 0.

    ``w_k = exp(-h (J_k - min J) / (max J - min J)) / sum_j (...)``: the best sample gets
    relative weight 1, the worst ``exp(-h)``. ``costs`` is (N,) or (N, P) (one weighting per
    column); equal costs give equal weights. Non-finite costs get weight 0.
    """
    costs = np.asarray(costs, dtype=float)
    finite = np.isfinite(costs)
    if not finite.any(axis=0).all():
        raise FloatingPointError("every sample of the population has a non-finite cost")
    big = np.where(finite, costs, -np.inf).max(axis=0)
    c = np.where(finite, costs, big)
    lo = c.min(axis=0)
    span = big - lo
    span = np.where(span > 0, span, 1.0)
    w = np.exp(-temperature * (c - lo) / span) * finite
    return w / w.sum(axis=0)


@dataclass
class CrossEntropyMethod:
    """Ask/tell CEM over a parameter vector of size P.

    The proposal is ``N(mean, step^2 C)``: C is the CEM covariance (the weighted covariance of
    the samples around the previous mean, smoothed), ``step`` a global scale. With
    ``step_size_control`` the scale follows cumulative step-size adaptation (Hansen's CSA):
    it grows while successive mean moves point the same way and shrinks when they cancel, so
    that a covariance shrinking faster than the mean moves does not stall the search. Without
    it, ``step`` stays 1 and this is the textbook CEM. CSA applies to the scalar-cost update
    only: with local credit each parameter is selected on its own cost, which biases the path
    that CSA measures, and the per-parameter weights already keep the variances from collapsing
    ahead of the mean.

    Args:
        mean: (P,) initial mean of the Gaussian proposal.
        sigma: initial standard deviation, scalar or (P,).
        rng: the random generator (seeded by the caller).
        n_samples: N, samples per iteration.
        temperature: h of :func:`soft_weights`; larger is greedier.
        smoothing: factor in (0, 1] on the mean and covariance update (1: no smoothing).
        covariance: ``"diagonal"`` (per-parameter variances, any P) or ``"full"``.
        step_size_control: adapt the global scale by CSA (see above).
        sigma_floor: lower bound of every standard deviation (scalar or (P,)).
        projector: optional (P, P) projector onto the null space of constraints the mean
            already satisfies; applied to every sample perturbation and every mean step.
        lower, upper: optional (P,) box; samples and mean are clipped into it.
    """

    mean: np.ndarray
    sigma: np.ndarray | float
    rng: np.random.Generator
    n_samples: int = 64
    temperature: float = 10.0
    smoothing: float = 1.0
    covariance: str = "diagonal"
    step_size_control: bool = True
    sigma_floor: np.ndarray | float = 0.0
    projector: np.ndarray | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    iteration: int = field(default=0, init=False)

    def __post_init__(self):
        self.mean = np.array(self.mean, dtype=float).reshape(-1)
        P = self.mean.size
        sigma = np.broadcast_to(np.asarray(self.sigma, dtype=float), (P,)).copy()
        check_fields(self, {"n_samples": integer(2), "smoothing": real(0, 1, low_open=True),
                            "temperature": non_negative(), "covariance": one_of("diagonal", "full")}, error=ValueError)
        if np.any(sigma <= 0) or not np.all(np.isfinite(sigma)):
            raise ValueError("the initial standard deviations must be positive and finite")
        self.sigma_floor = np.broadcast_to(np.asarray(self.sigma_floor, dtype=float), (P,)).copy()
        self.cov = np.diag(sigma**2) if self.covariance == "full" else sigma**2
        if self.projector is not None:
            self.projector = np.asarray(self.projector, dtype=float)
            if self.projector.shape != (P, P):
                raise ValueError(f"projector must be ({P}, {P}), got {self.projector.shape}")
        self.step = 1.0
        self._path = np.zeros(P)
        # CSA constants as in Hansen's tutorial, for the effective sample size set in tell().
        self._chi_n = math.sqrt(P) * (1.0 - 1.0 / (4.0 * P) + 1.0 / (21.0 * P * P))
        self._last = None

    @property
    def n_params(self) -> int:
        return self.mean.size

    @property
    def std(self) -> np.ndarray:
        """(P,) current standard deviations of the proposal (``step * sqrt(diag C)``)."""
        var = np.diag(self.cov) if self.covariance == "full" else self.cov
        return self.step * np.sqrt(var)

    def _sqrt_cov(self):
        if self.covariance == "full":
            # eigh tolerates the rank-deficient covariances that few weighted samples give.
            lam, V = np.linalg.eigh(self.cov)
            return V, np.sqrt(np.maximum(lam, 0.0))
        return None, np.sqrt(self.cov)

    def ask(self) -> np.ndarray:
        """(N, P) samples of the current proposal (constraints kept, clipped into the box)."""
        z = self.rng.standard_normal((self.n_samples, self.n_params))
        V, root = self._sqrt_cov()
        y = (z * root) @ V.T if V is not None else z * root
        self._last = (z, y)
        step = self.step * (y if self.projector is None else y @ self.projector)
        samples = self.mean + step
        if self.lower is not None or self.upper is not None:
            samples = np.clip(samples, self.lower, self.upper)
        return samples

    def tell(self, samples, costs, parameter_costs=None) -> None:
        """Update the proposal from the samples of the last :meth:`ask` and their costs.

        Args:
            samples: (N, P) the array :meth:`ask` returned.
            costs: (N,) total cost of each sample.
            parameter_costs: optional (N, P): the part of the cost each parameter influences
                (local credit); each parameter then gets its own soft weights.
        """
        samples = np.asarray(samples, dtype=float)
        if self._last is None or samples.shape != self._last[0].shape:
            raise ValueError("tell() needs the samples of the preceding ask()")
        z, y = self._last
        a = self.smoothing
        if parameter_costs is None:
            w = soft_weights(costs, self.temperature)[:, None]
        else:
            if self.covariance == "full":
                raise ValueError("per-parameter costs need covariance='diagonal'")
            w = soft_weights(parameter_costs, self.temperature)
        mu_eff = 1.0 / np.sum(w**2, axis=0)
        step = np.sum(w * (samples - self.mean), axis=0)
        if self.projector is not None:
            step = self.projector @ step
        if self.covariance == "full":
            cov_new = (y * w).T @ y
        else:
            cov_new = np.sum(w * y**2, axis=0)
        if self.step_size_control and parameter_costs is None:
            # The weighted mean of the standard-normal draws z is N(0, I / mu_eff) under random
            # selection; the path compares its accumulated length with that of a random walk.
            mu = float(np.mean(mu_eff))
            c_sigma = (mu + 2.0) / (self.n_params + mu + 5.0)
            d_sigma = 1.0 + 2.0 * max(0.0, math.sqrt((mu - 1.0) / (self.n_params + 1.0)) - 1.0) + c_sigma
            zbar = np.sum(w * z, axis=0) * np.sqrt(mu_eff)
            self._path = (1.0 - c_sigma) * self._path + math.sqrt(c_sigma * (2.0 - c_sigma)) * zbar
            self.step *= math.exp(
                (c_sigma / d_sigma) * (np.linalg.norm(self._path) / self._chi_n - 1.0)
            )
        self.mean = self.mean + a * step
        if self.lower is not None or self.upper is not None:
            self.mean = np.clip(self.mean, self.lower, self.upper)
        self.cov = (1.0 - a) * self.cov + a * cov_new
        floor = (self.sigma_floor / self.step) ** 2
        if self.covariance == "full":
            d = np.diag(self.cov)
            self.cov = self.cov + np.diag(np.maximum(floor - d, 0.0))
            self.cov = 0.5 * (self.cov + self.cov.T)
        else:
            self.cov = np.maximum(self.cov, floor)
        self._last = None
        self.iteration += 1


@dataclass
class CEMResult:
    """The outcome of :func:`minimize`.

    ``x`` (P,) is the final mean, ``fun`` its cost, ``history`` (iterations,) the cost of the
    mean after each iteration, ``std`` (P,) the final proposal's standard deviations,
    ``evaluations`` the number of cost evaluations used (the means' included), ``iterations``
    the number of iterations run.
    """

    x: np.ndarray
    fun: float
    history: np.ndarray
    std: np.ndarray
    evaluations: int
    iterations: int


def _split(values):
    if isinstance(values, tuple):
        total, local = values
        return np.asarray(total, dtype=float), np.asarray(local, dtype=float)
    return np.asarray(values, dtype=float), None


def minimize(
    fun: Callable[[np.ndarray], np.ndarray | tuple[np.ndarray, np.ndarray]],
    mean,
    sigma,
    *,
    iterations: int,
    rng: np.random.Generator,
    n_samples: int = 64,
    temperature: float = 10.0,
    smoothing: float = 1.0,
    covariance: str = "diagonal",
    step_size_control: bool = True,
    sigma_floor=0.0,
    projector=None,
    lower=None,
    upper=None,
    callback: Callable[[int, np.ndarray, np.ndarray, CrossEntropyMethod], None] | None = None,
    progress: bool = False,
    progress_label: str = "CEM",
) -> CEMResult:
    """Minimise ``fun`` by the cross-entropy method.

    ``fun(X)`` takes an (N, P) population and returns its costs (N,), or a tuple
    ``(costs (N,), parameter_costs (N, P))`` for local credit (see the module doc). The current
    mean is evaluated in the same call as the samples (it is the population's first row) so
    that ``history`` costs nothing extra in calls. ``callback(i, samples, costs, optimizer)``
    runs after each update.
    """
    if iterations < 0:
        raise ValueError(f"iterations must be non-negative, got {iterations}")
    opt = CrossEntropyMethod(
        mean=mean, sigma=sigma, rng=rng, n_samples=n_samples, temperature=temperature,
        smoothing=smoothing, covariance=covariance, step_size_control=step_size_control,
        sigma_floor=sigma_floor,
        projector=projector, lower=lower, upper=upper,
    )
    history = np.empty(iterations)
    evaluations = 0
    bar = None
    if progress:
        bar = tqdm(total=iterations, desc=progress_label, leave=False, dynamic_ncols=True)
    try:
        for i in range(iterations):
            samples = opt.ask()
            total, local = _split(fun(np.vstack([opt.mean[None, :], samples])))
            evaluations += len(total)
            if i > 0:
                history[i - 1] = total[0]
            opt.tell(samples, total[1:], None if local is None else local[1:])
            if callback is not None:
                callback(i, samples, total[1:], opt)
            if bar is not None:
                bar.update(1)
                if i % 10 == 0 and math.isfinite(total[0]):
                    bar.set_postfix(cost=f"{total[0]:.4g}")
        final = float(_split(fun(opt.mean[None, :]))[0][0])
        evaluations += 1
        if iterations > 0:
            history[-1] = final
    finally:
        if bar is not None:
            bar.close()
    return CEMResult(
        x=opt.mean.copy(), fun=final, history=history, std=opt.std,
        evaluations=evaluations, iterations=iterations,
    )
