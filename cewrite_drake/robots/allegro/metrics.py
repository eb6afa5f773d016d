"""The Allegro's own metrics of a writing run (keys and units in :data:`cewrite_drake.simulation.metrics.SCHEMA`)."""

from __future__ import annotations

import numpy as np

from ...learning.decode import trajectory_metrics
from .config import AllegroRobot
from .decoding import AllegroPlan


def allegro_metrics(plan: AllegroPlan, section: AllegroRobot, trace: dict, info: dict) -> dict:
    """Decoded vs executed pen path, grasp, joint tracking and torque, from a run's ``trace``
    (``state``, ``desired_state``, ``grasp_distances``, ``actuation``) and its shared metrics in ``info``."""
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
    return {
        "decoded_tracking_rmse_mm": decoded["pen_rmse_mm"],
        "tracking_rmse_ratio": executed / max(decoded["pen_rmse_mm"], 1e-12),
        "grasp_distance_error_mm": float(np.max(np.abs(distances - distances[0]))) * 1e3,
        "decoded_grasp_distance_error_mm": decoded["grasp_distance_error_mm"],
        "decoded_joint_limit_violations": decoded["joint_limit_violations"],
        "joint_tracking_rmse_rad": float(np.sqrt(np.mean((trace["state"][:, :n] - trace["desired_state"][:, :n]) ** 2))),
        "max_abs_actuation_Nm": float(np.max(np.abs(trace["actuation"]))),
        "decode_seconds": plan.decode_seconds,
    }


def window_metrics(plan: AllegroPlan, t_mid: float) -> dict:
    """No local stiffness: the hand tracks joint positions."""
    return {}
