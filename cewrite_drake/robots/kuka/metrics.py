"""The KUKA's own metrics of a writing run (keys and units in :data:`cewrite_drake.simulation.metrics.SCHEMA`).

The shared metric functions (pen force, realised cost, chatter) are :mod:`cewrite_drake.numerics.signals`.
"""

from __future__ import annotations

import numpy as np

from ...numerics.lqr import tool_cost
from ...numerics.signals import high_frequency_rms, pen_force_metrics, realised_cost
from .config import KukaRobot
from .plan import WritingPlan


def interpolate_rows(t_new, t, X) -> np.ndarray:
    """(N, ...) rows of ``X`` (T, ...) linear in time at ``t_new`` (N,), held outside ``t``."""
    X = np.asarray(X, dtype=float)
    flat = X.reshape(len(X), -1)
    out = np.stack([np.interp(t_new, t, flat[:, j]) for j in range(flat.shape[1])], axis=1)
    return out.reshape((len(t_new),) + X.shape[1:])


def lqr_signals(plan: WritingPlan, section: KukaRobot, trace: dict):
    """The LQR's running-cost signals: ``(writing (N,), xbar (N, 4), Qbar (N, 4, 4))`` at the log's
    samples, xbar the true pen tip's in-plane error (position [m], velocity [m/s] by central
    differences of the true tip: smooth, no need for the controller's rate), and
    ``(t_fast (M,), writing_fast (M,), u (M, 2))`` the commanded impedance force [N] at the
    controller's rate (where its noise is)."""
    t = trace["time"]
    p = trace["pen_tip"][:, :2]
    v = np.gradient(p, t, axis=0) if len(t) > 1 else np.zeros_like(p)
    xbar = np.hstack([p - interpolate_rows(t, plan.t, plan.p_ref), v - interpolate_rows(t, plan.t, plan.v_ref)])
    Qbar = tool_cost(interpolate_rows(t, plan.t, plan.Q), section.velocity_weight)
    t_fast = trace["impedance_force_fast_time"]
    u = trace["impedance_force_fast"]
    w_fast = plan.letter.pen_down(t_fast)
    return (trace["writing"], xbar, Qbar), (t_fast, w_fast, u)


def estimated_truth(trace: dict, section: KukaRobot, info: dict) -> np.ndarray:
    """(N, 14) the true state each logged estimate estimates.

    Drake's discrete plant steps before the discrete updates of a tick, and a log sample at t is
    taken before the updates at t: the estimate logged at t is the one of the last tick before t,
    t_k = ceil(t / period - 1) * period, which read the plant stepped to t_k + h (h the plant's
    step). The perfect estimator is the plant's state itself."""
    if section.estimator == "perfect":
        return trace["state"]
    t = trace["time"]
    period, h = info.get("controller_period", section.controller_period), info.get("plant_time_step", 0.0)
    t_est = np.maximum(np.ceil(t / period - 1.0 - 1e-9) * period + h, t[0])
    return interpolate_rows(t_est, t, trace["state"])


def kuka_metrics(plan: WritingPlan, section: KukaRobot, trace: dict, info: dict) -> dict:
    """Stiffness, estimator and sensor facts of a run from its ``trace`` (``state``,
    ``state_estimate``, ``f_W``, ``writing``); adds the stiffness along each push to
    ``info["perturbations"]`` (the shared windows) in place. The estimator's and the LQR cost's
    keys need the controller's logs: a station's run over a bus has them not."""
    w = trace["writing"]
    K = plan.gains.K
    eig = np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, 1, 2)))
    for window in info.get("perturbations", []):
        u = np.asarray(window.get("push_vector", [np.nan] * 3), dtype=float)
        t_mid = 0.5 * (window["window"][0] + window["window"][1])
        window["stiffness_along_push"] = plan.stiffness_along(t_mid, u) if np.all(np.isfinite(u)) else float("nan")
    out = {
        "gains": section.gains,
        "tool_model": section.tool_model,
        "estimator": section.estimator,
        "friction_coefficient": info.get("friction_coefficient", float("nan")),
        "pen_force_command_N": section.pen_force_N,
        "pen_force_sensor_mean_N": float(trace["f_W"][w, 2].mean()) if w.any() else float("nan"),
        "stiffness_range_N_per_m": [float(eig.min()), float(eig.max())],
        "stiffness_mean_N_per_m": float(np.mean(np.trace(K, axis1=1, axis2=2)) / 2),
        "stiffness_clip": dict(plan.stiffness_clip),
    }
    if "pen_force_estimate" in trace:  # the joint torque sensors' pen force, beside the wrist's
        out["pen_force_joint_torque_mean_N"] = float(trace["pen_force_estimate"][w, 2].mean()) if w.any() else float("nan")
    if "plant" in info:  # the drawn plant errors (the controller was never told them)
        out["plant"] = info["plant"]
    out["force_sensor"] = section.force_sensor
    # The normal force of the paper on the pen: Drake's contact force (the truth), z in W.
    out.update(pen_force_metrics(trace["contact_force"][:, 2], w, section.pen_force_N))
    if "state_estimate" not in trace:  # a station over a bus: the controller's logs are in its process
        return out
    err = trace["state_estimate"] - estimated_truth(trace, section, info)
    n = err.shape[1] // 2
    out["estimate_rmse_q_rad"] = float(np.sqrt(np.mean(err[w, :n] ** 2))) if w.any() else float("nan")
    out["estimate_rmse_v_rad_per_s"] = float(np.sqrt(np.mean(err[w, n:] ** 2))) if w.any() else float("nan")
    (w_log, xbar, Qbar), (t_fast, w_fast, u) = lqr_signals(plan, section, trace)
    out.update(realised_cost(xbar, Qbar, w_log, u, section.control_cost_R * np.eye(2), w_fast))
    out["force_chatter_N"] = high_frequency_rms(t_fast, u, w_fast)
    return out


def window_metrics(plan: WritingPlan, t_mid: float) -> dict:
    """The local stiffness [N/m] along the reference's normal and tangent at a push's middle."""
    return {"stiffness_normal": plan.stiffness_normal(t_mid), "stiffness_tangent": plan.stiffness_tangent(t_mid)}
