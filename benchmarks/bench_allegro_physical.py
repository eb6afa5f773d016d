"""Benchmark of the Allegro's physical pen (issue 10's targets); prints one JSON object.

    python benchmarks/bench_allegro_physical.py --cost runs/e.npz --trajectory runs/e_allegro.npz [--seeds 10]

Runs the shipped ``allegro_write_e`` scenario (the physical pen) with the given letter and
decoded trajectory (no recording):

* ``unpushed``: the whole "e" without pushes (the control of the push study);
* ``pushed``: the scenario's two pushes (0.3 N along the letter's normal on the pen tip, in a
  stiff and a compliant section of K_t); per push the deviation ALONG the push, the pushed run's
  tip minus the unpushed run's at the same times (largest over the window and 0.3 s after), and
  the measured stiffness F / deviation beside the design K_t along the push;
* ``random``: ``--seeds`` runs with a seeded Gaussian push (sigma 0.3 N along the normal, held
  50 ms) over 1.0-4.5 s: how many finish (no pen drop, no lost pad, no divergence);
* ``point``: the unpushed run with point contact (the quick-iteration option);
* ``virtual``: the same decoded joints replayed with the virtual pen (``robot.pen=virtual``, no pushes).
Whole-run wall and CPU times and the real-time factors are in each run's metrics.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from cewrite_drake.errors import UserError
from cewrite_drake.simulation.metrics import RECOVERY_S, json_safe
from cewrite_drake.simulation.runner import run
from cewrite_drake.simulation.scenario import load_scenario

KEYS = ("tracking_rmse_mm", "contour_rmse_mm", "plane_error_max_mm", "pen_slip_mm", "pen_slip_per_pad_mm",
        "pen_slip_path_mm", "pen_in_virtual_frame_mm", "pen_tilt_in_grasp_deg",
        "pen_estimate_error_max_mm", "pen_force_mean_N", "pen_force_std_N", "contact_fraction",
        "pen_force_in_band_fraction", "fingertip_contact_fraction", "fingertip_force_mean_N", "max_abs_actuation_Nm",
        "joint_limit_violations", "joint_tracking_rmse_rad", "decoded_tracking_rmse_mm", "tracking_rmse_ratio",
        "grasp_distance_error_mm", "stiffness_range_N_per_m", "stiffness_mean_N_per_m", "tool_mass_kg",
        "sim_seconds", "wall_seconds", "cpu_seconds", "realtime_factor", "realtime_factor_cpu")


def _run(name, overrides):
    scenario = load_scenario(name, overrides)
    try:
        result = run(scenario)
    except UserError as e:
        return None, {"error": str(e)}
    return result, {k: result.metrics.get(k) for k in KEYS}


def along_push(pushed, unpushed, scenario):
    """Per push: the largest deviation along the push [mm] of the pushed tip from the unpushed one."""
    out = []
    t = pushed.trace["time"]
    diff = pushed.trace["pen_tip"] - unpushed.trace["pen_tip"][: len(t)]
    for p, m in zip(scenario.perturbations, pushed.metrics["perturbations"]):
        sel = (t >= p.window[0]) & (t <= p.window[1] + RECOVERY_S)
        d = pushed.trace["push"][sel]
        unit = d[np.argmax(np.linalg.norm(d, axis=1))]
        unit = unit / np.linalg.norm(unit)
        dev = float(np.max(diff[sel] @ unit)) * 1e3
        k_design = m.get("stiffness_normal") if p.direction == "normal" else m.get("stiffness_tangent")
        out.append({"window": p.window, "magnitude_N": p.magnitude_N, "deviation_along_push_mm": dev,
                    "measured_stiffness_N_per_m": p.magnitude_N / (dev * 1e-3) if dev > 0 else None,
                    "design_stiffness_N_per_m": k_design, "push_deviation_mm": m["push_deviation_mm"]})
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cost", required=True)
    parser.add_argument("--trajectory", required=True)
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args(argv)
    base = [f"letter.artifact={os.path.abspath(args.cost)}", 'letter.shape=""',
            f"robot.trajectory={os.path.abspath(args.trajectory)}", "recording.enabled=false"]
    out = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "load": os.getloadavg()}}
    t0 = time.perf_counter()
    unpushed, out["unpushed"] = _run("allegro_write_e", base + ["perturbations=[]"])
    pushed, out["pushed"] = _run("allegro_write_e", base)
    if pushed is not None and unpushed is not None:
        out["pushed"]["pushes"] = along_push(pushed, unpushed, pushed.scenario)
        dev = [p["deviation_along_push_mm"] for p in out["pushed"]["pushes"]]
        out["pushed"]["compliant_over_stiff_deviation"] = dev[1] / dev[0] if dev[0] > 0 else None
    finished = []
    for seed in range(args.seeds):
        _, m = _run("allegro_write_e", base + [
            f"random_seed={seed}",
            "perturbations=[{window: [1.0, 4.5], direction: normal, magnitude_N: 0.3, profile: gaussian, hold_s: 0.05}]"])
        finished.append({"seed": seed, "error": m.get("error"), "contour_rmse_mm": m.get("contour_rmse_mm"),
                         "pen_slip_mm": m.get("pen_slip_mm"), "pen_in_virtual_frame_mm": m.get("pen_in_virtual_frame_mm"),
                         "realtime_factor_cpu": m.get("realtime_factor_cpu")})
    out["random"] = {"runs": finished, "finished": sum(r["error"] is None for r in finished)}
    _, out["point"] = _run("allegro_write_e", base + ["perturbations=[]", "plant_config.contact_model=point"])
    _, out["virtual"] = _run("allegro_write_e", base + ["perturbations=[]", "robot.pen=virtual"])
    out["bench_seconds"] = time.perf_counter() - t0
    print(json.dumps(json_safe(out), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
