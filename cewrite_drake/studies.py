"""Code for studies, benchmarks and tests only: the product (CLI, runner, robots) never imports it.

Oracles and analyses that the reports' studies need beside the runs: Drake's own pen
kinematics one configuration at a time (the decoder's batched kinematics is checked against
it), the design model's push response and a second-order fit of a measured one (Fig. 13's
identified damping ratio), and the largest push a grasp can hold whatever the controller does.
``tests/test_repo.py`` checks that no module of the package imports this one.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm
from scipy.optimize import least_squares

from .numerics.estimation import identify_second_order, undo_lowpass
from .robots.allegro.grasp import (TripodGeometry, forces_in_cones, grasp_map, null_space, pen_wrench,
                                   tip_push_wrench)
from .robots.allegro.kinematics import TRIPOD_TIPS
from .robots.kuka.plan import WritingPlan


class PlantPenKinematics:
    """The same pen tip from a MultibodyPlant, one configuration at a time (oracle/baseline)."""

    def __init__(self, plant, p_VP, tips=TRIPOD_TIPS, context=None):
        self.plant = plant
        self.context = plant.CreateDefaultContext() if context is None else context
        self.frames = [plant.GetFrameByName(t) for t in tips]
        self.world = plant.world_frame()
        self.p_VP = np.asarray(p_VP, dtype=float).reshape(3)
        self._p_VP = tuple(float(c) for c in self.p_VP)

    def tip_positions(self, q) -> np.ndarray:
        """(3, 3) fingertips (thumb, index, middle) in the world (m) for one configuration (n_q,)."""
        self.plant.SetPositions(self.context, q)
        zero = np.zeros(3)
        return np.array([self.plant.CalcPointsPositions(self.context, f, zero, self.world)[:, 0] for f in self.frames])

    def pen(self, q) -> np.ndarray:
        """(3,) pen tip in the world (m): the virtual frame of Fig. 10 on plain floats.

        Scalar Python arithmetic (not numpy on 3-vectors, which costs more per call than
        Drake's kinematics itself), so the baseline is not slowed down by its own glue.
        """
        (tx, ty, tz), (ix, iy, iz), (mx, my, mz) = self.tip_positions(q).tolist()
        ax, ay, az = ix - tx, iy - ty, iz - tz
        bx, by, bz = mx - tx, my - ty, mz - tz
        nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        la = math.sqrt(ax * ax + ay * ay + az * az)
        ln = math.sqrt(nx * nx + ny * ny + nz * nz)
        xx, xy, xz = ax / la, ay / la, az / la
        zx, zy, zz = nx / ln, ny / ln, nz / ln
        yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
        u, v, w = self._p_VP
        return np.array([
            (tx + ix + mx) / 3.0 + u * xx + v * yx + w * zx,
            (ty + iy + my) / 3.0 + u * xy + v * yy + w * zy,
            (tz + iz + mz) / 3.0 + u * xz + v * yz + w * zz,
        ])

    def pen_batch(self, q) -> np.ndarray:
        """(..., 3) by a Python loop over configurations (..., n_q)."""
        q = np.asarray(q, dtype=float)
        flat = q.reshape(-1, q.shape[-1])
        return np.array([self.pen(x) for x in flat]).reshape(q.shape[:-1] + (3,))


def design_response(plan: WritingPlan, t: float, direction, *, period: float | None = None) -> dict:
    """``plan``'s design model's closed loop along ``direction`` at time ``t``: the tool mass
    m = (u^T M^-1 u)^-1 [kg], stiffness k = u^T K u [N/m] and damping c = u^T D u [N s/m]
    seen along u, and the loop ``m x'' = f - k x - c x'``'s natural frequency and damping ratio.

    ``period`` None: the continuous loop, omega = sqrt(k / m) [rad/s], zeta = c / (2 sqrt(k m)).
    ``period`` [s] (the controller's): the loop the LQR was designed for, the force
    ``-k x_j - c v_j`` held over each period (the design's own zero-order-hold model
    ``A = [[1, T], [0, 1]]``, ``B = [T^2 / 2m, T / m]``), its discrete poles z mapped to
    s = ln(z) / T (omega = |s|, zeta = -Re s / |s|); at 2 ms and ~60 rad/s omega is ~4 % above
    the continuous one, zeta within 0.2 %. The continuous values are kept as
    ``continuous_omega_rad_per_s`` and ``continuous_damping_ratio``.
    """
    i = plan._index(t)
    u = np.asarray(direction, dtype=float)[:2]
    u = u / np.linalg.norm(u)
    m = 1.0 / float(u @ np.linalg.solve(plan.tool_mass[i], u))
    k = float(u @ plan.gains.K[i] @ u)
    c = float(u @ plan.gains.D[i] @ u)
    omega_c, zeta_c = float(np.sqrt(k / m)), float(c / (2.0 * np.sqrt(k * m)))
    out = {"mass_kg": m, "stiffness_N_per_m": k, "damping_N_s_per_m": c,
           "continuous_omega_rad_per_s": omega_c, "continuous_damping_ratio": zeta_c,
           "omega_rad_per_s": omega_c, "damping_ratio": zeta_c}
    if period is not None:
        T = float(period)
        A = np.array([[1.0, T], [0.0, 1.0]]) - np.outer([T * T / (2.0 * m), T / m], [k, c])
        out.update(_poles_to_second_order(np.linalg.eigvals(A).astype(complex), T))
    return out


def _poles_to_second_order(z, dt: float) -> dict:
    """``omega_rad_per_s`` and ``damping_ratio`` of two discrete poles ``z`` (2,) at step ``dt`` [s]
    (two real poles: omega = sqrt(s1 s2), zeta = -(s1 + s2) / (2 omega))."""
    s = np.log(np.asarray(z, dtype=complex)) / dt
    if np.all(np.abs(s.imag) < 1e-9):
        s1, s2 = s.real
        omega = float(np.sqrt(max(s1 * s2, 0.0)))
        return {"omega_rad_per_s": omega, "damping_ratio": float(-(s1 + s2) / (2.0 * omega)) if omega > 0 else float("nan")}
    omega = float(np.abs(s[0]))
    return {"omega_rad_per_s": omega, "damping_ratio": float(-s[0].real / omega)}


def second_order_response(omega: float, zeta: float, gain: float, f, dt: float) -> np.ndarray:
    """The response x (N,) [m] from rest of ``x'' + 2 zeta omega x' + omega^2 x = omega^2 gain f``
    to the force ``f`` (N,) [N] held over each step ``dt`` [s] (exact, matrix exponential)."""
    A = np.array([[0.0, 1.0], [-omega * omega, -2.0 * zeta * omega]])
    E = expm(np.block([[A * dt, np.array([[0.0], [gain * omega * omega * dt]])], [np.zeros((1, 3))]]))
    Ad, Bd = E[:2, :2], E[:2, 2]
    f = np.asarray(f, dtype=float)
    out = np.empty(len(f))
    x0 = x1 = 0.0
    a00, a01, a10, a11 = Ad.ravel().tolist()
    b0, b1 = Bd.tolist()
    for k, fk in enumerate(f.tolist()):
        out[k] = x0
        x0, x1 = a00 * x0 + a01 * x1 + b0 * fk, a10 * x0 + a11 * x1 + b1 * fk
    return out


def fit_second_order(t, x, f) -> dict:
    """Natural frequency, damping ratio and static gain of a response ``x`` (N,) [m] to a force
    ``f`` (N,) [N] on the uniform times ``t`` (N,) [s]: the output-error fit, i.e. the
    parameters (omega, zeta, gain) whose simulated response from rest
    (:func:`second_order_response`) is closest to x in least squares (Levenberg-Marquardt on their
    logarithms, started from the equation-error fit
    :func:`~cewrite_drake.numerics.estimation.identify_second_order`).

    The equation-error fit regresses x_{k+1} on the measured x_k, x_{k-1}, f_k, f_{k-1}; noise on
    the force (a joint-torque estimate of the tip force is noisy) and on x biases it (errors in
    variables: on the plant that is its model its damping ratio came out 0.79-0.84 x the design,
    this fit's 0.96-0.99 x, reports/kuka_push_identification.md). The output error compares x with
    the model's response to the whole force history, which the model's own low-pass averages, so
    white noise on f hardly biases it (tests/test_kuka_lqg.py).

    Returns:
        dict with ``omega_rad_per_s``, ``damping_ratio``, ``static_gain`` [m/N] and ``fit_rms``
        (the residual's RMS relative to the RMS of x).
    """
    t, x, f = (np.asarray(a, dtype=float) for a in (t, x, f))
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(f)) and len(t) >= 8):
        raise ValueError("a second-order fit needs at least 8 finite samples of x and f")
    dt = float(np.median(np.diff(t)))
    start = identify_second_order(t, x, f)
    w0, z0, g0 = start["omega_rad_per_s"], start["damping_ratio"], start["static_gain"]
    w0 = w0 if np.isfinite(w0) and w0 > 1.0 else 50.0
    z0 = min(max(z0, 0.05), 5.0) if np.isfinite(z0) else 0.7
    g0 = g0 if np.isfinite(g0) and g0 > 0 else float(np.max(np.abs(x)) / max(np.max(np.abs(f)), 1e-9))
    fit = least_squares(lambda p: second_order_response(*np.exp(p), f, dt) - x, np.log([w0, z0, g0]), method="lm")
    omega, zeta, gain = (float(v) for v in np.exp(fit.x))
    scale = float(np.sqrt(np.mean(x**2)))
    return {"omega_rad_per_s": omega, "damping_ratio": zeta, "static_gain": gain,
            "fit_rms": float(np.sqrt(np.mean(fit.fun**2)) / scale) if scale > 0 else float("nan")}


#: The trace key of each force input of :func:`push_response_fit`.
FORCE_INPUTS = {"joint_torque": "pen_force_estimate", "wrist": "f_W"}


def push_response_fit(pushed: dict, free: dict, t0: float, *, lowpass_a: float, force: str = "joint_torque",
                      pen_mass: float = 0.0, duration: float = 0.2, window: float = 0.5, baseline: float = 0.1,
                      latency_steps: int = 1) -> dict:
    """Second-order fits (:func:`fit_second_order`) of a push response: the pen tip's displacement
    along the push (``pushed`` minus ``free`` traces, from ``t0 - 0.02`` to ``t0 + window`` [s];
    the push acts on [t0, t0 + duration)) against the external in-plane force on the tool, and
    against the push alone (keys with ``_push_only``).

    The two runs are one robot with independent noise: before the push they differ by their
    noise and tracking (and the wrist sensor by its bias), so the displacement and the force are
    each taken relative to their mean over [t0 - ``baseline``, t0).

    The external force is what the robot's sensors measure, pushed minus free, with its known
    first-order low-pass of coefficient ``lowpass_a`` undone (the log must hold every tick) and
    its latency of ``latency_steps`` samples taken out (both sensors deliver the reading of their
    last tick: the undone reading of sample k + 1 is the force of sample k):

    * ``force="joint_torque"`` (the default; the iiwa's own sensors): the controller's estimate of
      the tip force from ``iiwa.torque_external`` (``pen_force_estimate``), the whole tool's
      external force (push + the change of the paper's friction);
    * ``force="wrist"``: the wrist F/T sensor (``f_W``), which sits between wrist and pen: the
      pen's own inertial force ``pen_mass x''`` [kg] is added (the design's mass includes the pen).

    Fitted to the push alone, friction that turns with the sliding velocity reads as damping
    the loop does not have.

    Args:
        pushed, free: traces with ``time`` (N,), ``pen_tip`` (N, 3) [m], ``push`` (N, 3) [N] and
            the force input's key (N, 3) [N] on the same samples.
    Returns:
        :func:`fit_second_order`'s keys, the same with ``_push_only``, and ``u`` (2,) the push's
        unit direction.
    """
    if force not in FORCE_INPUTS:
        raise ValueError(f"force must be one of {sorted(FORCE_INPUTS)}, got {force!r}")
    t = pushed["time"]
    f = pushed["push"][:, :2]
    u = f[(t >= t0) & (t < t0 + duration)].mean(axis=0)
    if not np.linalg.norm(u) > 0:
        raise ValueError(f"no push on the pen at t0 = {t0:g} s")
    u = u / np.linalg.norm(u)
    before = (t >= t0 - baseline) & (t < t0)
    sel = (t >= t0 - 0.02) & (t <= t0 + window)
    ts = t[sel]
    x_all = (pushed["pen_tip"][:, :2] - free["pen_tip"][:, :2]) @ u
    x = x_all[sel] - x_all[before].mean()
    key = FORCE_INPUTS[force]
    f_all = (undo_lowpass(pushed[key][:, :2], lowpass_a) - undo_lowpass(free[key][:, :2], lowpass_a)) @ u
    if latency_steps:  # the reading of sample k + latency is the force of sample k
        f_all = np.concatenate([f_all[latency_steps:], np.repeat(f_all[-1:], latency_steps)])
    f_ext = f_all[sel] - f_all[before].mean()
    if force == "wrist":
        f_ext = f_ext + pen_mass * np.gradient(np.gradient(x, ts), ts)
    push_only = fit_second_order(ts, x, f[sel] @ u)
    return fit_second_order(ts, x, f_ext) | {f"{k}_push_only": v for k, v in push_only.items()} | {"u": u}


def push_capacity(geometry: TripodGeometry, direction, *, paper_force_N: float, friction: float,
                  max_normal: float, largest: float = 5.0, steps: int = 30) -> float:
    """The largest push [N] along ``direction`` (3,) on the pen's tip that pad forces can balance
    at the grasp (with the pen's weight and the paper's reaction ``paper_force_N``), every pad
    inside the cone ``friction`` and pressing at most ``max_normal`` [N]: bisection on the
    feasibility of :func:`forces_in_cones` over [0, ``largest``]. A push beyond it cannot be held
    by any choice of the pad forces, whatever the controller does."""
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    o = geometry.contacts.mean(axis=0)
    G = grasp_map(geometry.contacts, o)
    G_pinv, basis = np.linalg.pinv(G), null_space(G)
    weight_paper = pen_wrench(geometry, o, paper_force_N=paper_force_N)

    def holds(magnitude):
        w = weight_paper + tip_push_wrench(geometry, o, magnitude * d)
        return forces_in_cones(-(G_pinv @ w).reshape(-1, 3), geometry.normals, basis, friction, max_normal) is not None

    lo, hi = 0.0, float(largest)
    if holds(hi):
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return lo
