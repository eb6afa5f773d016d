"""The Allegro's own metrics of a writing run (keys and units in :data:`cewrite_drake.simulation.metrics.SCHEMA`)."""

from __future__ import annotations

import numpy as np

from ...learning.decode import trajectory_metrics
from .config import AllegroRobot
from .decoding import AllegroPlan

#: A contact force above this counts as touching [N].
TOUCH_N = 1e-3


def allegro_metrics(plan: AllegroPlan, section: AllegroRobot, trace: dict, info: dict) -> dict:
    """Decoded vs executed pen path, grasp, joint tracking and torque, from a run's ``trace`` and
    its shared metrics in ``info``; for the physical pen also the pen's slip in the grasp, the
    paper's and the pads' contact and the gains, and the stiffness K_t along each push (added to
    ``info["perturbations"]``, the shared windows, in place). The keys that need the controller's
    own logs (``desired_state``, ``pen_estimate``) are absent from a station's run over a bus."""
    traj, hand = plan.trajectory, plan.hand
    n = len(hand.joint_names)
    # The decoded path as this hand writes it: kappa of the trajectory's joints, not the pen
    # path or the metrics stored in the file (a file's numbers are its own claims).
    pen, tips = hand.kappa(np.asarray(traj.q, dtype=float))
    _, tips0 = hand.kappa(hand.q0)
    pairs = [(a, b) for a in range(tips0.shape[0]) for b in range(a + 1, tips0.shape[0])]
    distances0 = [float(np.linalg.norm(tips0[a] - tips0[b])) for a, b in pairs]
    decoded = trajectory_metrics(pen, traj.reference, tips, traj.q, hand.lower, hand.upper, hand.plane,
                                 letter_height=plan.letter.letter_height_m, pairs=pairs, distances0=distances0)
    distances = trace["grasp_distances"]
    executed = info.get("tracking_rmse_mm", float("nan"))
    out = {
        "pen": plan.pen,
        "decoded_tracking_rmse_mm": decoded["pen_rmse_mm"],
        "tracking_rmse_ratio": executed / max(decoded["pen_rmse_mm"], 1e-12),
        "grasp_distance_error_mm": float(np.max(np.abs(distances - distances[0]))) * 1e3,
        "decoded_grasp_distance_error_mm": decoded["grasp_distance_error_mm"],
        "decoded_joint_limit_violations": decoded["joint_limit_violations"],
        "max_abs_actuation_Nm": float(np.max(np.abs(trace["actuation"]))),
        "effort_limit_Nm": section.effort_limit,
        "decode_seconds": plan.decode_seconds,
    }
    if "desired_state" in trace:
        q_des = trace["desired_state"][:, :n]
        out["joint_tracking_rmse_rad"] = float(np.sqrt(np.mean((trace["state"][:, :n] - q_des) ** 2)))
    if plan.pen != "physical":
        return out
    w = trace["writing"]
    for window in info.get("perturbations", []):  # the shared windows, in place (as the KUKA's)
        u = np.asarray(window.get("push_vector", [np.nan] * 3), dtype=float)
        t_mid = 0.5 * (window["window"][0] + window["window"][1])
        window["stiffness_along_push"] = plan.stiffness_along(t_mid, u) if np.all(np.isfinite(u)) else float("nan")
    pig = trace["pen_in_grasp"]
    in_v = np.linalg.norm(pig[:, :3] - pig[0, :3], axis=1) * 1e3
    slid = trace["pad_slip"]  # per pad the net slid displacement over the pen (3 x 3), then the path (3) [m]
    net = np.linalg.norm(slid[:, :9].reshape(-1, 3, 3), axis=2) * 1e3
    tilt = np.degrees(np.arccos(np.clip(np.einsum("nd,d->n", pig[:, 3:], pig[0, 3:]), -1.0, 1.0)))
    forces = trace["contact_forces"]
    f_paper = forces[:, 3]
    lo, hi = section.pen_force_band_N
    K = plan.gains.K
    eig = np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, 1, 2)))
    kappa_error = np.linalg.norm(trace["kappa_tip"] - trace["pen_tip"], axis=1) * 1e3
    if "pen_estimate" in trace:
        estimate_error = np.linalg.norm(trace["pen_estimate"][:, :3] - trace["pen_tip"], axis=1) * 1e3
        out["pen_estimate_error_max_mm"] = float(estimate_error.max())
        out["pen_estimate_error_final_mm"] = float(estimate_error[-1])
    out.update({
        "pen_slip_mm": float(net.max()),
        "pen_slip_per_pad_mm": [float(v) for v in net.max(axis=0)],
        "pen_slip_path_mm": [float(v) for v in slid[-1, 9:] * 1e3],
        "pen_in_virtual_frame_mm": float(in_v.max()),
        "pen_tilt_in_grasp_deg": float(tilt.max()),
        "kappa_pen_distance_max_mm": float(kappa_error.max()),
        "pen_force_command_N": section.pen_force_N,
        "pen_force_band_N": [float(lo), float(hi)],
        "pen_force_mean_N": float(f_paper[w].mean()) if w.any() else float("nan"),
        "pen_force_std_N": float(f_paper[w].std()) if w.any() else float("nan"),
        "contact_fraction": float(np.mean(f_paper[w] > TOUCH_N)) if w.any() else float("nan"),
        "pen_force_in_band_fraction": float(np.mean((f_paper[w] >= lo) & (f_paper[w] <= hi))) if w.any() else float("nan"),
        "fingertip_contact_fraction": [float(np.mean(forces[w, k] > TOUCH_N)) if w.any() else float("nan") for k in range(3)],
        "fingertip_force_mean_N": [float(forces[:, k].mean()) for k in range(3)],
        "tool_mass_kg": plan.tool_mass_kg,
        "hand_errors": info.get("hand_errors"),
        "stiffness_range_N_per_m": [float(eig.min()), float(eig.max())],
        "stiffness_mean_N_per_m": float(np.mean(np.trace(K, axis1=1, axis2=2)) / 2),
        "stiffness_clip": plan.stiffness_clip,
    })
    return out


def window_metrics(plan: AllegroPlan, t_mid: float) -> dict:
    """The physical pen's local stiffness [N/m] along the reference's normal and tangent at a
    push's middle (the virtual pen tracks joint positions: none)."""
    if plan.gains is None:
        return {}
    i = int(np.clip(np.searchsorted(plan.t, t_mid), 0, len(plan.t) - 1))
    return {"stiffness_normal": plan.stiffness_along(t_mid, plan.letter.normal[i]),
            "stiffness_tangent": plan.stiffness_along(t_mid, plan.letter.tangent[i])}
