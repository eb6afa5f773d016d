"""Metric functions on logged signals that both robots share, pure numpy (no Drake).

:mod:`cewrite_drake.simulation.metrics` re-exports them beside the schema (``SCHEMA`` defines the
keys they fill); they sit down here so that a robot package's own metrics can use them too.
"""

from __future__ import annotations

import numpy as np

#: Frequency above which the commanded force counts as chatter [Hz].
CHATTER_CUTOFF_HZ = 50.0
#: Share of the set pen force the pen must press with to count as writing (inking) [-].
CONTACT_FORCE_SHARE = 0.25


def pen_force_metrics(f_normal, mask, set_force: float) -> dict:
    """``pen_force_mean_N``, ``pen_force_std_N``, ``pen_force_min_N`` and ``contact_fraction`` (the
    share of samples pressing with at least :data:`CONTACT_FORCE_SHARE` of ``set_force``) of the
    normal contact force ``f_normal`` (N,) [N] over the samples of ``mask`` (N,) bool."""
    f = np.asarray(f_normal, dtype=float)[np.asarray(mask, dtype=bool)]
    if not f.size:
        return {k: float("nan") for k in ("pen_force_mean_N", "pen_force_std_N", "pen_force_min_N", "contact_fraction")}
    return {"pen_force_mean_N": float(f.mean()), "pen_force_std_N": float(f.std()), "pen_force_min_N": float(f.min()),
            "contact_fraction": float(np.mean(f >= CONTACT_FORCE_SHARE * set_force))}


def realised_cost(xbar, Qbar, mask, u, R, mask_u) -> dict:
    """The LQR's running cost as realised: the time mean over ``mask`` of ``xbar^T Qbar xbar`` plus
    the time mean over ``mask_u`` of ``u^T R u``, for uniformly sampled ``xbar`` (N, n),
    ``Qbar`` (N, n, n) and ``u`` (M, m) (its own, faster, samples), ``R`` (m, m).

    Returns ``realised_cost_per_s`` (their sum), ``realised_cost_state_per_s``, ``realised_cost_input_per_s``.
    """
    m, mu = np.asarray(mask, dtype=bool), np.asarray(mask_u, dtype=bool)
    if not m.any() or not mu.any():
        return {"realised_cost_per_s": float("nan"), "realised_cost_state_per_s": float("nan"),
                "realised_cost_input_per_s": float("nan")}
    xbar, u = np.asarray(xbar, dtype=float)[m], np.asarray(u, dtype=float)[mu]
    state = float(np.mean(np.einsum("ni,nij,nj->n", xbar, np.asarray(Qbar, dtype=float)[m], xbar)))
    effort = float(np.mean(np.einsum("ni,ij,nj->n", u, np.asarray(R, dtype=float), u)))
    return {"realised_cost_per_s": state + effort, "realised_cost_state_per_s": state, "realised_cost_input_per_s": effort}


def high_frequency_rms(t, F, mask, cutoff_hz: float = CHATTER_CUTOFF_HZ) -> float:
    """RMS [units of F] of the content of ``F`` (N,) or (N, k) above ``cutoff_hz`` over the uniformly
    sampled times ``t[mask]`` (one contiguous window): the FFT of each axis (mean removed) with the
    bins at or below the cutoff zeroed, Euclidean over the axes (Parseval)."""
    m = np.asarray(mask, dtype=bool)
    if m.sum() < 4:
        return float("nan")
    F = np.asarray(F, dtype=float)
    F = F[m].reshape(int(m.sum()), -1)
    dt = float(np.median(np.diff(np.asarray(t, dtype=float)[m])))
    spectrum = np.fft.rfft(F - F.mean(axis=0), axis=0)
    freqs = np.fft.rfftfreq(len(F), dt)
    spectrum[freqs <= cutoff_hz] = 0.0
    high = np.fft.irfft(spectrum, n=len(F), axis=0)
    return float(np.sqrt(np.mean(np.sum(high**2, axis=1))))
