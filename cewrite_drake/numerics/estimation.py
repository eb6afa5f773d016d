"""State estimation and identification helpers, pure numpy (no Drake).

* :func:`joint_filter_model`: the per-joint model of the KUKA's Kalman filter, state
  ``(q, v, d)`` (position, velocity, a disturbance acceleration) driven by a known acceleration
  (the arm's dynamics under the commanded torque) and white jerk on d.
* :func:`white_jerk_covariance`, :func:`process_noise_for_bandwidth`: its process noise, set by
  the filter's bandwidth.
* :func:`settled_kalman_gains`: the filter's time-varying gains from its prior until they settle
  (:func:`~cewrite_drake.numerics.lqr.finite_horizon_kalman`), and :func:`posterior_matrices`,
  the linear map (last posterior, known input, measurement) -> new posterior of each step.
* :func:`identify_second_order`: natural frequency and damping ratio of a sampled response to a
  known force (least squares on a discrete second-order model); :func:`undo_lowpass`: the input
  of a first-order low-pass from its output (a sensor's raw reading from its filtered one).

The time-varying Kalman recursion itself is :func:`cewrite_drake.numerics.lqr.finite_horizon_kalman`
(beside the Riccati recursion it is the dual of).
"""

from __future__ import annotations

import numpy as np

from .lqr import finite_horizon_kalman


def joint_filter_model(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A (3, 3), B (3,), C (1, 3))`` of one joint sampled every ``dt`` [s].

    State ``(q [rad], v [rad/s], d [rad/s^2])``; the known input is the model's joint
    acceleration a [rad/s^2] held over the step, the total acceleration is ``a + d``; the
    measurement is q.
    """
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")
    h = 0.5 * dt * dt
    A = np.array([[1.0, dt, h], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([h, dt, 0.0])
    C = np.array([[1.0, 0.0, 0.0]])
    return A, B, C


def white_jerk_covariance(dt: float, intensity: float) -> np.ndarray:
    """(3, 3) covariance over one step ``dt`` [s] of (q, v, d) driven by white jerk of spectral
    density ``intensity`` [rad^2/s^5] on d (the exact discretisation of a triple integrator)."""
    return intensity * np.array([
        [dt**5 / 20.0, dt**4 / 8.0, dt**3 / 6.0],
        [dt**4 / 8.0, dt**3 / 3.0, dt**2 / 2.0],
        [dt**3 / 6.0, dt**2 / 2.0, dt],
    ])


def measurement_variance(noise_std: float, step: float) -> float:
    """Variance [rad^2] of a measurement with white noise ``noise_std`` and quantisation ``step``
    (the uniform rounding error adds step^2 / 12); never zero (a floor of (1e-9 rad)^2)."""
    return max(noise_std**2 + step**2 / 12.0, 1e-18)


def process_noise_for_bandwidth(dt: float, bandwidth_hz: float, r: float) -> np.ndarray:
    """(3, 3) process noise of :func:`joint_filter_model` for a filter of bandwidth ``bandwidth_hz``.

    For a triple integrator measured in position with noise of variance ``r`` per sample
    (spectral density r dt), the steady-state Kalman filter's poles sit at about
    ``omega = (q / (r dt))^(1/6)`` for a jerk intensity q; so ``q = omega^6 r dt``.
    """
    omega = 2.0 * np.pi * bandwidth_hz
    return white_jerk_covariance(dt, omega**6 * r * dt)


def settled_kalman_gains(A, C, W, V, P_prior0, *, rtol: float = 1e-9, max_steps: int = 1 << 16):
    """The time-varying gains of a constant model from the prior covariance ``P_prior0``
    (P_{0|-1}) until they settle: ``(G (K, n, p), P_post (K, n, n))``, the first K steps of
    :func:`~cewrite_drake.numerics.lqr.finite_horizon_kalman`, K the first step from which every
    later gain is within ``rtol`` (relative, max norm) of the limit, so step k >= K uses G[-1].

    The covariance of a Kalman filter depends on no measurement: for a model known in advance
    the whole recursion can run before the filter does (as the LQR's Riccati recursion does).

    Raises:
        ValueError: if the gains have not settled after ``max_steps``.
    """
    steps = 64
    while True:
        G, _, P_post = finite_horizon_kalman(A, C, W, V, P_prior0, steps=steps)
        change = np.abs(G - G[-1]).reshape(steps, -1).max(axis=1) / max(np.abs(G[-1]).max(), 1e-300)
        moving = np.nonzero(change > rtol)[0]
        K = int(moving[-1]) + 2 if moving.size else 1
        if K <= steps // 2:
            return G[:K], P_post[:K]
        if steps >= max_steps:
            raise ValueError(f"the Kalman gains have not settled after {steps} steps")
        steps *= 2


def posterior_matrices(A, B, C, G):
    """The filter step as one linear map: ``x_{k|k} = F x_{k-1|k-1} + H_u u_k + H_y y_k``.

    With the prediction ``x_{k|k-1} = A x + B u`` and the update with gain G (n, p):
    ``F = (I - G C) A``, ``H_u = (I - G C) B``, ``H_y = G``. Batched over G's leading axes.

    Args:
        A: (n, n); B: (n, m); C: (p, n); G: (..., n, p).
    Returns:
        (F (..., n, n), H_u (..., n, m), H_y (..., n, p)).
    """
    A, B, C, G = (np.asarray(X, dtype=float) for X in (A, B, C, G))
    IGC = np.eye(A.shape[0]) - G @ C
    return IGC @ A, IGC @ B, G


def identify_second_order(t, x, f) -> dict:
    """Natural frequency and damping ratio of a response ``x`` (N,) to a force ``f`` (N,) sampled
    at the uniform times ``t`` (N,) [s].

    Least squares on the discrete model ``x_{k+1} = a1 x_k + a2 x_{k-1} + b1 f_k + b2 f_{k-1}``;
    the poles z of ``z^2 - a1 z - a2`` map to ``s = ln(z) / dt``, ``omega = |s|``,
    ``zeta = -Re(s) / |s|`` (an overdamped pair gives zeta > 1 from its two real poles:
    ``omega = sqrt(s1 s2)``, ``zeta = -(s1 + s2) / (2 omega)``). ``static_gain`` = x / f at rest [m/N].

    Returns:
        dict with ``omega_rad_per_s``, ``damping_ratio``, ``static_gain``, ``fit_rms`` (the
        one-step prediction residual relative to the RMS of x).
    """
    t, x, f = (np.asarray(a, dtype=float) for a in (t, x, f))
    dt = float(np.median(np.diff(t)))
    Phi = np.column_stack([x[1:-1], x[:-2], f[1:-1], f[:-2]])
    y = x[2:]
    theta, *_ = np.linalg.lstsq(Phi, y, rcond=None)
    a1, a2, b1, b2 = theta
    z = np.roots([1.0, -a1, -a2]).astype(complex)
    s = np.log(z) / dt
    if np.all(np.abs(s.imag) < 1e-9):  # two real poles
        s1, s2 = s.real
        omega = float(np.sqrt(max(s1 * s2, 0.0)))
        zeta = float(-(s1 + s2) / (2.0 * omega)) if omega > 0 else float("nan")
    else:
        omega = float(np.abs(s[0]))
        zeta = float(-s[0].real / omega)
    denom = 1.0 - a1 - a2
    gain = float((b1 + b2) / denom) if abs(denom) > 1e-12 else float("nan")
    residual = y - Phi @ theta
    scale = float(np.sqrt(np.mean(x**2)))
    return {"omega_rad_per_s": omega, "damping_ratio": zeta, "static_gain": gain,
            "fit_rms": float(np.sqrt(np.mean(residual**2)) / scale) if scale > 0 else float("nan")}


def undo_lowpass(y, a: float) -> np.ndarray:
    """The input u (N, ...) of the discrete low-pass ``y_k = a y_{k-1} + (1 - a) u_k`` from its
    output ``y`` (N, ...) sampled at every step: ``u_k = (y_k - a y_{k-1}) / (1 - a)`` (u_0 = y_0)."""
    y = np.asarray(y, dtype=float)
    if not 0.0 <= a < 1.0:
        raise ValueError(f"the low-pass coefficient must be in [0, 1), got {a}")
    u = y.copy()
    u[1:] = (y[1:] - a * y[:-1]) / (1.0 - a)
    return u
