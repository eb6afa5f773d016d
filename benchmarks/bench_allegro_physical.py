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
  50 ms) over 1.0-4.5 s: how many finish (no pen drop, no lost pad, no divergence), and per draw
  its magnitude and the path the worst pad slid during it, binned by magnitude;
* ``band``: ``--seeds`` runs with pushes inside the issue's 0.2-0.5 N: per seed six 0.1 s pushes,
  one in each 0.58 s slot of 1.0-4.5 s (start jittered), magnitude uniform in 0.2-0.5 N, direction
  uniform in the paper's plane (numpy ``default_rng(seed)``); the gaussian study's sigma 0.3 N puts
  ~10 % of its 50 ms draws above 0.5 N (up to ~0.8 N) and steps of up to ~1.2 N between draws;
* ``point``: the unpushed run with point contact (the quick-iteration option);
* ``virtual``: the same decoded joints replayed with the virtual pen (``robot.pen=virtual``, no pushes);
* ``capacity``: the largest push on the pen's tip the grasp can hold at all (``studies.push_capacity``:
  the pads' mu 1.0, normal forces <= the scenario's max_pad_force_N) over 36 directions in the
  paper's plane, a static bound no controller can beat.
Whole-run wall and CPU times and the real-time factors are in each run's metrics.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

from cewrite_drake.errors import UserError
from cewrite_drake.robots.allegro.grasp import tripod_geometry
from cewrite_drake.studies import push_capacity
from cewrite_drake.simulation.metrics import json_safe, paired_push_deviations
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
    """Per push: the largest deviation along the push [mm] of the pushed tip from the unpushed one
    (:func:`~cewrite_drake.simulation.metrics.paired_push_deviations`)."""
    out = []
    deviations = paired_push_deviations(pushed.trace, unpushed.trace, [p.window for p in scenario.perturbations])
    for p, m, d in zip(scenario.perturbations, pushed.metrics["perturbations"], deviations):
        dev = d["paired_deviation_along_push_mm"]
        k_design = m.get("stiffness_normal") if p.direction == "normal" else m.get("stiffness_tangent")
        out.append({"window": p.window, "magnitude_N": p.magnitude_N, "deviation_along_push_mm": dev,
                    "measured_stiffness_N_per_m": p.magnitude_N / (dev * 1e-3) if dev > 0 else None,
                    "design_stiffness_N_per_m": k_design, "push_deviation_mm": m["push_deviation_mm"]})
    return out


BINS_N = (0.0, 0.2, 0.35, 0.5, 0.65, np.inf)


def slid_per_draw(result, *, start: float = 1.0, end: float = 4.5, hold: float = 0.05) -> list[tuple[float, float]]:
    """Per gaussian draw (each ``hold`` [s] of [start, end]): (|push| [N], the path the worst pad slid
    over the pen during it [mm]) from the run's logged push and ``pad_slip`` path lengths."""
    t, push, path = result.trace["time"], result.trace["push"], result.trace["pad_slip"][:, 9:12]
    out = []
    for w0 in np.arange(start, end - 1e-9, hold):
        i, j = np.searchsorted(t, [w0, w0 + hold])
        j = min(j, len(t) - 1)
        if j <= i:
            continue
        out.append((float(np.linalg.norm(push[(i + j) // 2])), float((path[j] - path[i]).max()) * 1e3))
    return out


def per_magnitude(draws) -> list[dict]:
    """The draws binned by |push| (:data:`BINS_N`): count and the worst pad's slid path per draw [mm]."""
    d = np.asarray(draws, dtype=float).reshape(-1, 2)
    rows = []
    for lo, hi in zip(BINS_N[:-1], BINS_N[1:]):
        s = d[(d[:, 0] >= lo) & (d[:, 0] < hi), 1]
        if len(s):
            rows.append({"push_N": [lo, hi if np.isfinite(hi) else None], "draws": int(len(s)),
                         "slid_mean_mm": float(s.mean()), "slid_p90_mm": float(np.quantile(s, 0.9)),
                         "slid_max_mm": float(s.max()), "slid_total_mm": float(s.sum())})
    return rows


def band_pushes(seed: int, *, count: int = 6, start: float = 1.0, end: float = 4.5, duration: float = 0.1,
                band=(0.2, 0.5)) -> list[dict]:
    """The band study's pushes for one seed: ``count`` pushes of ``duration`` [s], one per equal slot
    of [start, end] (start uniform in the slot less the duration), magnitude uniform in ``band`` [N],
    direction uniform in the paper's plane (a ``fixed`` world vector)."""
    rng = np.random.default_rng(seed)
    slot = (end - start) / count
    pushes = []
    for k in range(count):
        t0 = start + k * slot + rng.uniform(0.0, slot - duration)
        angle = rng.uniform(0.0, 2.0 * np.pi)
        pushes.append({"window": [round(t0, 4), round(t0 + duration, 4)], "direction": "fixed",
                       "vector": [float(np.cos(angle)), float(np.sin(angle)), 0.0],
                       "magnitude_N": round(float(rng.uniform(*band)), 4)})
    return pushes


def _flow(pushes: list[dict]) -> str:
    """A YAML flow sequence of push mappings (for a --set override)."""
    def item(p):
        return "{" + ", ".join(f"{k}: {json.dumps(v)}" for k, v in p.items()) + "}"
    return "[" + ", ".join(item(p) for p in pushes) + "]"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cost", required=True)
    parser.add_argument("--trajectory", required=True)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=0,
                        help="the push studies run seeds first-seed .. first-seed + seeds - 1 (a held-out set: 10)")
    parser.add_argument("--studies", default="unpushed,pushed,random,band,point,virtual,capacity",
                        help="comma-separated subset of the studies to run (default: all)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a scenario override for every run (as 'cewrite simulate --set'), e.g. plant_config.time_step=0.002")
    args = parser.parse_args(argv)
    base = [f"letter.artifact={os.path.abspath(args.cost)}", 'letter.shape=""',
            f"robot.trajectory={os.path.abspath(args.trajectory)}", "recording.enabled=false", *args.set]
    out = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "load": os.getloadavg()},
           "overrides": args.set}
    studies = set(args.studies.split(","))
    known = {"unpushed", "pushed", "random", "band", "point", "virtual", "capacity"}
    try:  # the files and every --set are checked once, before any run (one error line, exit 2)
        if studies - known or args.seeds < 1 or args.first_seed < 0:
            raise UserError(f"--studies takes {', '.join(sorted(known))}; --seeds >= 1, --first-seed >= 0")
        for name in (args.cost, args.trajectory):
            if not os.path.isfile(name):
                raise UserError(f"no such file: {name}")
        section = load_scenario("allegro_write_e", base).robot  # validated as loaded
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    unpushed = pushed = None
    if studies & {"unpushed", "pushed"}:
        unpushed, out["unpushed"] = _run("allegro_write_e", base + ["perturbations=[]"])
    if "pushed" in studies:
        pushed, out["pushed"] = _run("allegro_write_e", base)
    if pushed is not None and unpushed is not None:
        out["pushed"]["pushes"] = along_push(pushed, unpushed, pushed.scenario)
        dev = [p["deviation_along_push_mm"] for p in out["pushed"]["pushes"]]
        out["pushed"]["compliant_over_stiff_deviation"] = dev[1] / dev[0] if dev[0] > 0 else None
    for study in ("random", "band"):
        if study not in studies:
            continue
        finished, draws = [], []
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            if study == "random":
                pushes = ("[{window: [1.0, 4.5], direction: normal, magnitude_N: 0.3, profile: gaussian, "
                          "hold_s: 0.05}]")
            else:
                pushes = _flow(band_pushes(seed))
            result, m = _run("allegro_write_e", base + [f"random_seed={seed}", f"perturbations={pushes}"])
            if study == "random" and result is not None:
                draws.extend(slid_per_draw(result))
            finished.append({"seed": seed, "error": m.get("error"), "contour_rmse_mm": m.get("contour_rmse_mm"),
                             "pen_slip_mm": m.get("pen_slip_mm"),
                             "pen_in_virtual_frame_mm": m.get("pen_in_virtual_frame_mm"),
                             "realtime_factor_cpu": m.get("realtime_factor_cpu")})
        slips = [r["pen_slip_mm"] for r in finished if r["error"] is None]
        out[study] = {"runs": finished, "finished": sum(r["error"] is None for r in finished),
                      "pen_slip_median_mm": float(np.median(slips)) if slips else None,
                      "pen_slip_within_1mm": sum(x <= 1.0 for x in slips)}
        if draws:
            pushes_N = np.array([dr[0] for dr in draws])
            out[study]["draws"] = {"count": len(draws), "median_N": float(np.median(pushes_N)),
                                   "p90_N": float(np.quantile(pushes_N, 0.9)), "max_N": float(pushes_N.max()),
                                   "above_0.5N_fraction": float(np.mean(pushes_N > 0.5)),
                                   "slid_per_magnitude": per_magnitude(draws)}
    if "point" in studies:
        _, out["point"] = _run("allegro_write_e", base + ["perturbations=[]", "plant_config.contact_model=point"])
    if "virtual" in studies:
        _, out["virtual"] = _run("allegro_write_e", base + ["perturbations=[]", "robot.pen=virtual"])
    if "capacity" in studies:
        angles = np.linspace(0.0, 2.0 * np.pi, 36, endpoint=False)
        caps = np.array([push_capacity(tripod_geometry(), [np.cos(a), np.sin(a), 0.0], paper_force_N=section.pen_force_N,
                                       friction=1.0, max_normal=section.max_pad_force_N) for a in angles])
        out["capacity"] = {"min_N": float(caps.min()), "median_N": float(np.median(caps)), "max_N": float(caps.max()),
                           "weakest_direction_deg": float(np.rad2deg(angles[caps.argmin()])),
                           "friction": 1.0, "max_pad_force_N": section.max_pad_force_N}
    out["bench_seconds"] = time.perf_counter() - t0
    print(json.dumps(json_safe(out), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
