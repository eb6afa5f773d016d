"""How far the letter itself bounds the Monte Carlo's compliant/stiff push ratio (issue 19, item 5).

The per-task ratio of ``sweeps/kuka_real_monte_carlo.yaml`` is the deviation along the compliant
section's push (7.3-7.7 s) over the stiff section's (9.3-9.7 s), each along the local normal or
tangent at random. An impedance that yields exactly as its learned stiffness says gives at best
the ratio of the two stiffnesses along the pushes, ``u1^T K(t1) u1 / u0^T K(t0) u0`` (quasi-static;
the pushes last 0.2 s, so damping and the paper's friction shave it further). This computes that
learned ratio for every one of the spec's 200 draws from the plan alone (no simulation: the same
windows, directions and plan as the sweep's tasks, the direction at the window's middle), per
pair of push directions.

    python benchmarks/bench_kuka_mc_bound.py --report reports/kuka_real_monte_carlo_bound.md
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from _provenance import stamped
from _study import table
from cewrite_drake.files import atomic_write_text
from cewrite_drake.simulation.runner import plan_scenario
from cewrite_drake.simulation.scenario import load_scenario
from cewrite_drake.sweeps.spec import draw, load_spec


def learned_ratio(plan, windows, directions) -> float:
    """u1^T K u1 / u0^T K u0 at the two windows' middles along their directions (normal/tangent)."""
    k = [plan.stiffness_normal(0.5 * (t0 + t1)) if d == "normal" else plan.stiffness_tangent(0.5 * (t0 + t1))
         for (t0, t1), d in zip(windows, directions)]
    return k[1] / k[0]


def push_deviation(m: float, k: float, d: float, *, force: float = 4.0, duration: float = 0.2,
                   after: float = 0.3, dt: float = 1e-4) -> float:
    """The largest displacement [m] of ``m x'' + d x' + k x = f(t)`` (f = ``force`` for ``duration``
    seconds) from rest over ``duration + after`` seconds (semi-implicit Euler at ``dt``): the
    push metric's window on a mass-spring-damper."""
    x = v = best = 0.0
    for i in range(int(round((duration + after) / dt))):
        f = force if i * dt < duration else 0.0
        v += dt * (f - k * x - d * v) / m
        x += dt * v
        best = max(best, x)
    return best


def dynamic_ratio(plan, windows, directions) -> float:
    """The push-deviation ratio (compliant over stiff) of the plan's impedance along the pushes:
    a mass-spring-damper with u^T M u (the tool model's apparent mass), u^T K u, u^T D u at each
    window's middle (the gains held over the push)."""
    dev = []
    for (t0, t1), d in zip(windows, directions):
        t = 0.5 * (t0 + t1)
        i = int(np.argmin(np.abs(plan.t - t)))
        u = plan.normal[i] if d == "normal" else plan.tangent[i]
        dev.append(push_deviation(float(u @ plan.tool_mass[i] @ u), float(u @ plan.gains.K[i] @ u),
                                  float(u @ plan.gains.D[i] @ u)))
    return dev[0] / dev[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="kuka_real_monte_carlo")
    ap.add_argument("--report", default="")
    args = ap.parse_args()
    spec = load_spec(args.spec)
    plan = plan_scenario(load_scenario(spec.base, ["recording.enabled=false"]))
    rows = []
    for d in draw(spec):
        windows = [d["perturbations[0].window"], d["perturbations[1].window"]]
        directions = [d["perturbations[0].direction"], d["perturbations[1].direction"]]
        rows.append((tuple(directions), learned_ratio(plan, windows, directions),
                     dynamic_ratio(plan, windows, directions)))
    ratios = np.array([r for _, r, _ in rows])
    dynamic = np.array([r for _, _, r in rows])
    out = {"draws": len(rows), "learned_ratio_p5": float(np.percentile(ratios, 5)),
           "learned_ratio_min": float(ratios.min()), "below_2": int((ratios < 2).sum()),
           "below_2_over_0.95": int((ratios < 2 / 0.95).sum()),
           "dynamic_ratio_p5": float(np.percentile(dynamic, 5)), "dynamic_below_2": int((dynamic < 2).sum()),
           "pairs": {}}
    lines = []
    for pair in sorted({p for p, _, _ in rows}):
        r = np.array([x for p, x, _ in rows if p == pair])
        y = np.array([x for p, _, x in rows if p == pair])
        out["pairs"][", ".join(pair)] = s = {"draws": len(r), "min": float(r.min()), "median": float(np.median(r)),
                                            "max": float(r.max()), "below_2": int((r < 2).sum()),
                                            "dynamic_min": float(y.min()), "dynamic_median": float(np.median(y)),
                                            "dynamic_below_2": int((y < 2).sum())}
        lines.append([", ".join(pair), s["draws"], s["min"], s["median"], s["max"], s["below_2"],
                      s["dynamic_min"], s["dynamic_median"], s["dynamic_below_2"]])
    print(json.dumps(out, indent=1))
    if args.report:
        md = ["# The learned stiffness ratio along the Monte Carlo's pushes (all draws of the spec)", "",
              f"`sweeps/{args.spec}.yaml`, its {len(rows)} draws of the two push windows and directions, on the plan "
              "of its base scenario (the learned K_t of G, clipped at 5 kN/m): the ratio u1^T K u1 / u0^T K u0 of the "
              "stiff section's push (9.3-9.7 s) over the compliant section's (7.3-7.7 s), each along the local normal "
              "or tangent at the window's middle. A compliant arm that yields exactly as K_t says reaches this "
              "ratio of push deviations at best (quasi-static).", "",
              "The dynamic columns: the same ratio of push deviations for a mass-spring-damper along each push with "
              "the plan's own u^T M u (its tool model: the arm's apparent mass), u^T K u and u^T D u, a 4 N push for "
              "0.2 s, the largest displacement within 0.3 s after it (the sweep's metric window): what the learned "
              "impedance itself predicts, before any plant error, friction or delay.", "",
              table(lines, ["push directions (compliant, stiff)", "draws", "learned K ratio min", "median", "max",
                            "below 2", "dynamic ratio min", "dynamic median", "dynamic below 2"]), "",
              f"Over all draws: 5th percentile {out['learned_ratio_p5']:.3g}, minimum {out['learned_ratio_min']:.3g}; "
              f"{out['below_2']} of {len(rows)} draws have a learned ratio below 2 and {out['below_2_over_0.95']} "
              "below 2 / 0.95 = 2.11 (the measured ratio was 0.95 of the learned one at the median of the 12 tasks "
              "run, reports/sweep_kuka_real_monte_carlo.md). The dynamic ratio: 5th percentile "
              f"{out['dynamic_ratio_p5']:.3g}, {out['dynamic_below_2']} of {len(rows)} draws below 2.", ""]
        atomic_write_text(args.report, stamped("\n".join(md)))


if __name__ == "__main__":
    main()
