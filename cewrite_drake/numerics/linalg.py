"""Small dense linear algebra at a controller's tick rate.

- :func:`spd_solve`: ``A^-1 B`` for a small symmetric positive definite ``A`` through LAPACK's
  Cholesky solve (``dposv``) called directly: at the 6-7 unknowns of an arm's mass matrix or task
  inertia, numpy's ``solve`` spends about 4x as long in its Python wrapper as in LAPACK.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dposv


def spd_solve(A, B) -> np.ndarray:
    """``A^-1 B`` for a symmetric positive definite ``A`` (n, n) and ``B`` (n,) or (n, k)
    (Cholesky); numpy's LU solve if the Cholesky factorisation fails (``A`` not positive definite)."""
    _, X, info = dposv(A, B)
    return X if info == 0 else np.linalg.solve(A, B)
