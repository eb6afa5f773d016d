"""The KUKA's own metrics of a writing run (keys and units in :data:`cewrite_drake.simulation.metrics.SCHEMA`)."""

from __future__ import annotations

import numpy as np

from .config import KukaRobot
from .plan import WritingPlan


def kuka_metrics(plan: WritingPlan, section: KukaRobot, trace: dict, info: dict) -> dict:
    """Pen force, contact and stiffness of a run from its ``trace`` (``contact_force``, ``in_contact``, ``writing``)."""
    w = trace["writing"]
    fz = trace["contact_force"][:, 2]
    K = plan.gains.K
    eig = np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, 1, 2)))
    return {
        "gains": section.gains,
        "friction_coefficient": info.get("friction_coefficient", float("nan")),
        "pen_force_command_N": section.pen_force_N,
        "pen_force_mean_N": float(fz[w].mean()) if w.any() else float("nan"),
        "pen_force_std_N": float(fz[w].std()) if w.any() else float("nan"),
        "contact_fraction": float(np.mean(trace["in_contact"][w] > 0.5)) if w.any() else float("nan"),
        "stiffness_range_N_per_m": [float(eig.min()), float(eig.max())],
        "stiffness_mean_N_per_m": float(np.mean(np.trace(K, axis1=1, axis2=2)) / 2),
    }


def window_metrics(plan: WritingPlan, t_mid: float) -> dict:
    """The local stiffness [N/m] along the reference's normal and tangent at a push's middle."""
    return {"stiffness_normal": plan.stiffness_normal(t_mid), "stiffness_tangent": plan.stiffness_tangent(t_mid)}
