"""Normalised radial basis function features over a phase t in [0, 1] (paper eq. 6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fields import check_fields, integer, positive


@dataclass(frozen=True)
class RBFBasis:
    """M normalised Gaussians with evenly spaced centres t_i = i / (M - 1).

    ``phi_i(t) = exp(-alpha (t - t_i)^2) / sum_j exp(-alpha (t - t_j)^2)``, eq. (6), with
    ``alpha = 1 / (2 (width * spacing)^2)``: ``width`` is the Gaussian's standard deviation in
    units of the centre spacing, so the overlap of neighbours does not depend on M.
    """

    n_basis: int
    width: float = 1.0

    def __post_init__(self):
        check_fields(self, {"n_basis": integer(2), "width": positive()}, error=ValueError)

    @property
    def centers(self) -> np.ndarray:
        """(M,) centres in [0, 1]."""
        return np.linspace(0.0, 1.0, self.n_basis)

    @property
    def alpha(self) -> float:
        spacing = 1.0 / (self.n_basis - 1)
        return 1.0 / (2.0 * (self.width * spacing) ** 2)

    def features(self, t) -> np.ndarray:
        """(T, M) feature matrix Phi with rows summing to one, for phases ``t`` (T,)."""
        t = np.asarray(t, dtype=float).reshape(-1)
        z = -self.alpha * (t[:, None] - self.centers[None, :]) ** 2
        # Subtracting the row maximum keeps far-from-every-centre rows finite.
        g = np.exp(z - z.max(axis=1, keepdims=True))
        return g / g.sum(axis=1, keepdims=True)

    def fit(self, t, values) -> np.ndarray:
        """Least-squares weights (M, ...) so that ``features(t) @ w`` approximates ``values`` (T, ...)."""
        phi = self.features(t)
        values = np.asarray(values, dtype=float)
        w, *_ = np.linalg.lstsq(phi, values.reshape(len(phi), -1), rcond=None)
        return w.reshape((self.n_basis,) + values.shape[1:])
