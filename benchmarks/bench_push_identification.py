"""Why the push study's identified damping ratio differs from the design: the fit on plants that
differ from the model one thing at a time (issue 19, item 4); prints JSON, optionally a report.

    python benchmarks/bench_push_identification.py [--seed 0] [--pushes 12] [--variants WORD ...] [--set KEY=VALUE ...]
        [--report reports/kuka_push_identification.md]

One robot (``robot.plant.seed``), one pushed run (``--pushes`` times, normal and tangent
alternating, 6 N for 0.2 s; ``bench_push_study.schedule``) and one unpushed run with its own
noise per variant of ``kuka_write_G_real``: the plant that is its model with the exact state,
the same with the Kalman filter and the sensors' noise, then one error of the shipped plant at
a time (link and pen masses; joint friction, under the shipped controller's friction model and
under the controller before it), and the shipped plant at 2 ms with the exact state, with the
Kalman filter (the study's), and with the controller before (no friction model, no disturbance
observer, no state predictor). With the exact state the controller has neither observer nor
predictor (both act on the filter's estimate). Each push is fitted as the study
fits it (``studies.push_response_fit`` on the joint-torque force estimate, the wrist sensor beside
it; against the design loop at the controller's period, ``studies.design_response``); also the
equation-error fit (``numerics.estimation.identify_second_order``) on the same data, the fit the
study used before.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from _study import encode_once, finish_report, load_now, run_all, scratch, table
from bench_push_study import push_times, schedule
from cewrite_drake.errors import UserError
from cewrite_drake.numerics.estimation import identify_second_order, undo_lowpass
from cewrite_drake.robots.kuka.model import PEN_BODY, make_controller_plant
from cewrite_drake.simulation.runner import plan_scenario
from cewrite_drake.simulation.scenario import load_scenario
from cewrite_drake.studies import design_response, push_response_fit

SCENARIO = "kuka_write_G_real"
#: The shipped plant's errors switched off (the plant is the model, no delay), and the controller's
#: friction model the model files' (what that plant has: 0.5 N m s/rad, no Coulomb).
NOMINAL = ["robot.plant.link_mass_error=0", "robot.plant.link_inertia_error=0", "robot.plant.pen_mass_error=0",
           "robot.plant.coulomb_N_m=[]", "robot.plant.viscous_N_m_s_per_rad=[]", "robot.plant.friction_error=0",
           "robot.plant.actuation_jitter_s=0", "robot.plant.sensing_delay_s=0", "robot.plant.sensing_jitter_s=0",
           "robot.actuation_delay_s=0", "robot.friction_model.coulomb_N_m=[]", "robot.friction_model.viscous_N_m_s_per_rad=[]"]
#: The exact state: without the filter, no disturbance observer and no state predictor either.
PERFECT = ["robot.estimator=perfect", "robot.disturbance_compensation=0", "robot.predictor_delay_s=0"]
COULOMB = "robot.plant.coulomb_N_m=[0.8,0.8,0.5,0.5,0.3,0.2,0.2]"
VISCOUS = "robot.plant.viscous_N_m_s_per_rad=[1.0,1.0,0.6,0.6,0.3,0.2,0.2]"


def _listed(key: str, values) -> str:
    return f"{key}=[{','.join(f'{v:g}' for v in values)}]"


#: The shipped controller's friction model (for the variants whose plant has the joints' friction).
_SHIPPED_FRICTION = load_scenario(SCENARIO).robot.friction_model
FRICTION_MODEL = [_listed("robot.friction_model.coulomb_N_m", _SHIPPED_FRICTION.coulomb_N_m),
                  _listed("robot.friction_model.viscous_N_m_s_per_rad", _SHIPPED_FRICTION.viscous_N_m_s_per_rad)]
#: The controller before the friction compensation (2026-12-22, main b09908c): the model files'
#: damping cancelled, no Coulomb term, no disturbance observer, no state predictor.
BEFORE = ["robot.friction_model.coulomb_N_m=[]", "robot.friction_model.viscous_N_m_s_per_rad=[]",
          "robot.disturbance_compensation=0", "robot.predictor_delay_s=0"]
VARIANTS = {
    "model, exact state": NOMINAL + PERFECT,
    "model, Kalman filter and sensor noise": NOMINAL,
    "link and pen mass errors only, exact state": NOMINAL + [
        "robot.plant.link_mass_error=0.1", "robot.plant.link_inertia_error=0.1", "robot.plant.pen_mass_error=0.3"] + PERFECT,
    "joint friction only, exact state": NOMINAL + [COULOMB, VISCOUS, "robot.plant.friction_error=0.3"] + FRICTION_MODEL + PERFECT,
    "joint friction only, exact state, the controller before": NOMINAL + [COULOMB, VISCOUS, "robot.plant.friction_error=0.3"]
    + PERFECT + BEFORE,
    "shipped plant at 2 ms, exact state": PERFECT,
    "shipped plant at 2 ms, Kalman filter (the study's)": [],
    "shipped plant at 2 ms, Kalman filter, the controller before": BEFORE,
}
KEEP = ("time", "pen_tip", "push", "f_W", "pen_force_estimate")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="the robot (robot.plant.seed)")
    ap.add_argument("--pushes", type=int, default=12)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--variants", nargs="+", metavar="WORD",
                    help="only the variants whose name contains one of these words (default: all)")
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE", dest="overrides",
                    help="scenario overrides for every variant (e.g. a controller setting to try)")
    ap.add_argument("--report")
    args = ap.parse_args(argv)
    if not 2 <= args.pushes <= 13 or args.seed < 0 or args.workers < 1:
        print("error: need 2 <= --pushes <= 13, --seed >= 0, --workers >= 1", file=sys.stderr)
        return 2
    t_start, load0 = time.time(), load_now()
    g = encode_once("GShape", scratch(), load_scenario(SCENARIO).letter.precision)
    shipped = load_scenario(SCENARIO).robot
    period = shipped.controller_period
    a = float(np.exp(-2.0 * np.pi * shipped.sensors.ft_cutoff_hz * period))
    pen_mass = make_controller_plant().GetBodyByName(PEN_BODY).default_mass()
    base = ["letter.shape=''", f"letter.artifact={g}", f"log_period_s={period}", f"robot.plant.seed={args.seed}"]
    sched = schedule(push_times(args.pushes, args.seed), 0)
    pushes = [{"window": [t, t + 0.2], "direction": d, "magnitude_N": 6.0} for t, d in sched]
    variants = {name: o for name, o in VARIANTS.items() if not args.variants or any(w in name for w in args.variants)}
    if not variants:
        print(f"error: no variant's name contains any of {args.variants}; variants: {', '.join(VARIANTS)}", file=sys.stderr)
        return 2
    try:
        load_scenario(SCENARIO, base + args.overrides)  # a bad --set: one error line before the runs
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cases = []
    for overrides in variants.values():
        cases += [(SCENARIO, base + overrides + args.overrides + ["random_seed=1000"], pushes, KEEP),
                  (SCENARIO, base + overrides + args.overrides + ["random_seed=1009"], [], KEEP)]
    results = run_all(cases, args.workers)
    out = {"settings": vars(args), "machine": {"load_average_1min_at_start": load0}, "errors": [], "variants": {}}
    plan = plan_scenario(load_scenario(SCENARIO, base))
    for i, name in enumerate(variants):
        pushed, free = results[2 * i], results[2 * i + 1]
        if "trace" not in pushed or "trace" not in free:
            out["errors"].append({"case": name, "error": pushed.get("error") or free.get("error")})
            continue
        rows = []
        for t0, direction in sched:
            jt = push_response_fit(pushed["trace"], free["trace"], t0, lowpass_a=a)
            wr = push_response_fit(pushed["trace"], free["trace"], t0, lowpass_a=a, force="wrist", pen_mass=pen_mass)
            d = design_response(plan, t0 + 0.1, jt["u"], period=period)
            # The equation-error fit on the same data (the study's fit before), the raw estimate's input.
            tr, ft = pushed["trace"], free["trace"]
            t = tr["time"]
            sel = (t >= t0 - 0.02) & (t <= t0 + 0.5)
            x = (tr["pen_tip"][sel, :2] - ft["pen_tip"][sel, :2]) @ jt["u"]
            f = (undo_lowpass(tr["pen_force_estimate"][:, :2], a) - undo_lowpass(ft["pen_force_estimate"][:, :2], a))[sel] @ jt["u"]
            arx = identify_second_order(t[sel], x, f)
            rows.append({"t0": t0, "direction": direction, "design_damping_ratio": d["damping_ratio"],
                         "design_omega_rad_per_s": d["omega_rad_per_s"], "damping_ratio": jt["damping_ratio"],
                         "omega_rad_per_s": jt["omega_rad_per_s"], "damping_ratio_wrist": wr["damping_ratio"],
                         "damping_ratio_push_only": jt["damping_ratio_push_only"],
                         "damping_ratio_equation_error": arx["damping_ratio"], "fit_rms": jt["fit_rms"],
                         "stiffness_over_design": 1.0 / (jt["static_gain"] * d["stiffness_N_per_m"])})
        summary = {}
        for direction in ("normal", "tangent"):
            sel = [r for r in rows if r["direction"] == direction]
            ratio = lambda key: float(np.median([r[key] / r["design_damping_ratio"] for r in sel]))  # noqa: E731
            summary[direction] = {"zeta_over_design": ratio("damping_ratio"), "zeta_over_design_wrist": ratio("damping_ratio_wrist"),
                                  "zeta_over_design_push_only": ratio("damping_ratio_push_only"),
                                  "zeta_over_design_equation_error": ratio("damping_ratio_equation_error"),
                                  "omega_over_design": float(np.median([r["omega_rad_per_s"] / r["design_omega_rad_per_s"] for r in sel])),
                                  "stiffness_over_design": float(np.median([r["stiffness_over_design"] for r in sel])),
                                  "fit_rms_median": float(np.median([r["fit_rms"] for r in sel])), "pushes": len(sel)}
        out["variants"][name] = {"summary": summary, "pushes": rows}
        print(name, json.dumps(summary), flush=True)
    out["wall_seconds"] = time.time() - t_start
    if args.report:
        head = ["variant", "direction", "zeta / design", "wrist", "push only", "equation-error fit", "omega / design",
                "stiffness / design", "fit rms"]
        body = [[name, d, s[d]["zeta_over_design"], s[d]["zeta_over_design_wrist"], s[d]["zeta_over_design_push_only"],
                 s[d]["zeta_over_design_equation_error"], s[d]["omega_over_design"], s[d]["stiffness_over_design"],
                 s[d]["fit_rms_median"]]
                for name, v in out["variants"].items() for d, s in [(d, v["summary"]) for d in ("normal", "tangent")]]
        lines = ["# The push identification on plants that differ from the model one thing at a time", "",
                 f"One robot (robot.plant.seed={args.seed}), {args.pushes} push times, each pushed once (normal and "
                 "tangent alternating, 6 N, 0.2 s), against one unpushed run with its own noise, per variant of "
                 "kuka_write_G_real. Medians over the pushes of the identified damping ratio over the design's "
                 "(the discrete loop at the controller's period): the output-error fit on the joint-torque force "
                 "estimate (the study's), on the wrist sensor, on the push alone, and the equation-error fit on the "
                 "joint-torque estimate (the study's fit before); the natural frequency over the design's.", "",
                 table(body, head), ""]
        finish_report(args.report, lines, out)
    print(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
