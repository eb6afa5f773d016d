"""Peer models of a letter for the held-out benchmark: GMR (``gmr``) and ProMP (``movement_primitives``).

Both are reduced to a :class:`~cewrite_drake.learning.heldout.PerTimeGaussian`, like our encoding
and the per-time estimators, and get the same variance floor
(:func:`~cewrite_drake.learning.heldout.variance_floor`, eigenvalues clipped), so that the
held-out scores compare the models, not their floors. The packages are in the ``bench`` extra
(not runtime dependencies); without them these peers raise a :class:`UserError` naming the extra.

* GMR: a Gaussian mixture on (phase, x, y) fitted by EM (``gmr.GMM.from_samples``), conditioned
  on the phase at every step (Calinon's Gaussian mixture regression) and moment-matched to one
  Gaussian per step. The phase is scaled to the letter's size so that EM's isotropic start
  treats time and space alike.
* ProMP: ``movement_primitives.promp.ProMP.imitate`` (EM over the weight distribution); the
  per-step Gaussian is the weight distribution mapped through the basis plus the learned
  observation noise (the predictive distribution of a demonstration).
"""

from __future__ import annotations

import importlib
import importlib.util

import numpy as np

from ..errors import UserError
from ..learning.heldout import PerTimeGaussian, letter_scale, variance_floor
from ..numerics.threads import one_blas_thread

#: Each peer's (module, class), from the bench extra. They are imported when a peer is first
#: fitted, not with this module: gmr pulls in scipy.stats, ~1 s that every cewrite command (the
#: CLI imports the sweep engine) would otherwise pay at start.
PEER_CLASSES = {"gmr": ("gmr", "GMM"), "promp": ("movement_primitives.promp", "ProMP")}

#: Mixture components of GMR (a usual choice for a LASA letter).
GMR_COMPONENTS = 10
#: Basis functions per coordinate of ProMP (as many as our x_ref's RBF basis).
PROMP_WEIGHTS = 30


def installed(peer: str) -> bool:
    """Whether the package of ``peer`` (a key of :data:`PEER_CLASSES`) is installed (not imported)."""
    return importlib.util.find_spec(PEER_CLASSES[peer][0].split(".")[0]) is not None


def peer_class(peer: str):
    """The class of ``peer`` (``gmr.GMM``, ``movement_primitives.promp.ProMP``), imported now."""
    module, name = PEER_CLASSES[peer]
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError:
        raise UserError(f"the {peer} peer needs its package: pip install 'cewrite-drake[bench]'") from None


def floored(mean, cov, floor: float) -> PerTimeGaussian:
    """A :class:`PerTimeGaussian` with the eigenvalues of ``cov`` (T, 2, 2) clipped at ``floor``."""
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    w, V = np.linalg.eigh(cov)
    return PerTimeGaussian(mean, np.einsum("tik,tk,tjk->tij", V, np.maximum(w, floor), V))


def gmr_condition(priors, means, covariances, s):
    """Moment-matched Gaussian of (x, y) given the first coordinate = s, for every s (T,).

    Args:
        priors: (K,) mixture weights; means: (K, 3); covariances: (K, 3, 3), coordinate 0 the input.
        s: (T,) inputs.

    Returns:
        mean (T, 2), cov (T, 2, 2).
    """
    mu_s, mu_y = means[:, 0], means[:, 1:]
    var_s = covariances[:, 0, 0]
    c_ys = covariances[:, 1:, 0]  # (K, 2)
    gain = c_ys / var_s[:, None]
    cond_cov = covariances[:, 1:, 1:] - np.einsum("ki,kj->kij", gain, c_ys)  # (K, 2, 2)
    d = s[:, None] - mu_s[None]  # (T, K)
    cond_mean = mu_y[None] + d[..., None] * gain[None]  # (T, K, 2)
    log_w = np.log(priors)[None] - 0.5 * d * d / var_s[None] - 0.5 * np.log(2 * np.pi * var_s)[None]
    log_w -= log_w.max(axis=1, keepdims=True)
    w = np.exp(log_w)
    w /= w.sum(axis=1, keepdims=True)
    mean = np.einsum("tk,tki->ti", w, cond_mean)
    second = np.einsum("tk,kij->tij", w, cond_cov) + np.einsum("tk,tki,tkj->tij", w, cond_mean, cond_mean)
    return mean, second - np.einsum("ti,tj->tij", mean, mean)


def gmr_model(demos, *, seed: int, n_components: int = GMR_COMPONENTS, floor: float | None = None) -> PerTimeGaussian:
    """GMR of demos (D, T, 2) conditioned on the phase, per step, floored."""
    GMM = peer_class("gmr")
    demos = np.asarray(demos, dtype=float)
    D, T, _ = demos.shape
    s = np.linspace(0.0, 1.0, T) * letter_scale(demos)
    X = np.column_stack([np.tile(s, D), demos.reshape(-1, 2)])
    gmm = GMM(n_components=n_components, random_state=int(seed))
    # EM's small products: a BLAS thread pool made it 10-30x slower on this loaded 2-core machine.
    with one_blas_thread():
        gmm.from_samples(X, n_iter=200)
    mean, cov = gmr_condition(gmm.priors, gmm.means, gmm.covariances, s)
    return floored(mean, cov, variance_floor(demos) if floor is None else floor)


def promp_model(demos, *, n_weights: int = PROMP_WEIGHTS, floor: float | None = None) -> PerTimeGaussian:
    """ProMP of demos (D, T, 2): per-step mean and covariance (weights plus observation noise), floored."""
    ProMP = peer_class("promp")
    demos = np.asarray(demos, dtype=float)
    D, T, _ = demos.shape
    t = np.linspace(0.0, 1.0, T)
    promp = ProMP(n_dims=2, n_weights_per_dim=n_weights)
    with one_blas_thread():
        promp.imitate(np.tile(t, (D, 1)), demos)
    mean = promp.mean_trajectory(t)
    full = promp.cov_trajectory(t)  # (2T, 2T), index d * T + step
    idx = np.arange(T)
    cov = np.empty((T, 2, 2))
    for i in range(2):
        for j in range(2):
            cov[:, i, j] = full[i * T + idx, j * T + idx]
    cov += promp.variance * np.eye(2)
    return floored(mean, cov, variance_floor(demos) if floor is None else floor)
