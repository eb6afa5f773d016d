"""Sampling in the nullspace of linear point constraints (paper eqs. 7-8).

A constraint set ``C theta = b`` (for example "the trajectory starts at x_0 and ends at x_1",
which is linear in RBF weights) is kept exact for every sample ``theta + R delta`` when the
columns of R span the null space of C. R comes from the SVD of C.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def nullspace_basis(C, rtol: float = 1e-10) -> np.ndarray:
    """(P, P - rank C) matrix R with orthonormal columns and ``C @ R == 0``.

    ``C`` is (c, P). The rank is counted with singular values above ``rtol * s_max``.
    """
    C = np.atleast_2d(np.asarray(C, dtype=float))
    _, s, vt = np.linalg.svd(C, full_matrices=True)
    rank = int(np.sum(s > rtol * (s[0] if s.size else 1.0)))
    return vt[rank:].T.copy()


@dataclass(frozen=True)
class LinearConstraints:
    """Equality constraints ``C @ theta = b`` on a parameter vector theta (P,).

    ``C`` is (c, P), ``b`` (c,). :meth:`project` moves any theta to the nearest point that
    satisfies them; :meth:`projector` is the (P, P) orthogonal projector onto their null space,
    which turns any perturbation into one that keeps them.
    """

    C: np.ndarray
    b: np.ndarray

    def __post_init__(self):
        C = np.atleast_2d(np.asarray(self.C, dtype=float))
        b = np.asarray(self.b, dtype=float).reshape(-1)
        if C.shape[0] != b.shape[0]:
            raise ValueError(f"C has {C.shape[0]} rows but b has {b.shape[0]} values")
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "b", b)

    @property
    def n_params(self) -> int:
        return self.C.shape[1]

    def basis(self) -> np.ndarray:
        """(P, P - rank) orthonormal basis R of the null space (eq. 8)."""
        return nullspace_basis(self.C)

    def projector(self) -> np.ndarray:
        """(P, P) orthogonal projector R R^T onto the null space of C."""
        R = self.basis()
        return R @ R.T

    def project(self, theta) -> np.ndarray:
        """The point nearest to ``theta`` (..., P) with ``C theta = b`` (least-norm correction)."""
        theta = np.asarray(theta, dtype=float)
        residual = self.residual(theta)
        correction = np.linalg.lstsq(self.C, residual.reshape(-1, self.C.shape[0]).T, rcond=None)[0]
        return theta - correction.T.reshape(theta.shape)

    def residual(self, theta) -> np.ndarray:
        """(..., c) constraint violation ``C theta - b``."""
        return np.asarray(theta, dtype=float) @ self.C.T - self.b

    def sample(self, mean, sigma, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, P) samples ``mean + R R^T eps`` with eps ~ N(0, diag(sigma^2)); exact for every sample.

        ``mean`` is projected onto the constraint set first, so it need not satisfy them.
        """
        mean = self.project(mean)
        eps = rng.standard_normal((n, self.n_params)) * np.asarray(sigma, dtype=float)
        return mean + eps @ self.projector()
