"""The Allegro controller's per-tick time (issue 20, item 4); prints one JSON object.

    python benchmarks/bench_allegro_tick.py --cost runs/e.npz --trajectory runs/e_allegro.npz [--ticks 100000]

One run of a scenario (default ``allegro_write_e_real``, its pushes kept) records the inputs,
the time and the discrete state of ``object_impedance`` at every controller tick; the ticks are
then replayed, cycling through the record, into the controller alone (its own Context, set to
the tick's recorded inputs, time and state: every replayed tick is one of the run's, also after
the first pass through the record): each timed tick is what the controller does
once per status period on a real hand: the
command from the tick's inputs and state (the distribution's cone programs included), then the
periodic discrete update (the pen estimate, the tracker's fusion, the velocity filter) from the
same inputs and state, which re-uses the command's cache entries, and the new state stored. (The
simulator asks for the same work once per plant step, but evaluates the command one step after
the update that read the same encoder values, in the Context the update left: the pads'
kinematics, the rolling twist and the filtered velocity are computed for each;
``reports/allegro_speed.md``.) The
inputs and the state are set in the Context outside the timed part. Beside it, in the same loop, a peer: a
fixed numpy workload, whose tail is the machine's (load, scheduling), not the controller's. Prints
the histogram, median, p99, p99.9, max and how many ticks took over 1 and 2 ms, for both, in wall
time and in the thread's CPU time (the CPU time leaves out the time the thread waited for a
core); the controller's CPU time by how many cone programs the tick solved (0, 1 or 2); and the
recorded run's whole CPU real-time factor.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time

import numpy as np

from _provenance import provenance
from cewrite_drake.errors import DivergenceError, UserError
from cewrite_drake.robots.allegro import realtime
from cewrite_drake.robots.allegro.systems import ObjectImpedanceController
from cewrite_drake.robots.base import find_subsystem
from cewrite_drake.simulation.diagram import build_writing_diagram
from cewrite_drake.simulation.runner import plan_scenario, run
from cewrite_drake.simulation.scenario import load_scenario

EDGES_MS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 5.0, np.inf)


def stats(ms) -> dict:
    ms = np.asarray(ms)
    counts, _ = np.histogram(ms, bins=np.array(EDGES_MS))
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.quantile(ms, 0.99)),
            "p999_ms": float(np.quantile(ms, 0.999)), "max_ms": float(ms.max()),
            "over_1ms": int(np.sum(ms > 1.0)), "over_2ms": int(np.sum(ms > 2.0)),
            "histogram_ms": [{"from": lo, "to": (hi if np.isfinite(hi) else None), "ticks": int(c)}
                             for lo, hi, c in zip(EDGES_MS[:-1], EDGES_MS[1:], counts)]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cost", required=True)
    parser.add_argument("--trajectory", required=True)
    parser.add_argument("--scenario", default="allegro_write_e_real")
    parser.add_argument("--ticks", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        if args.ticks < 1:
            raise UserError("--ticks must be at least 1")
        for name in (args.cost, args.trajectory):
            if not os.path.isfile(name):
                raise UserError(f"no such file: {name}")
        scenario = load_scenario(args.scenario, [f"letter.artifact={os.path.abspath(args.cost)}", 'letter.shape=""',
                                                 f"robot.trajectory={os.path.abspath(args.trajectory)}",
                                                 "recording.enabled=false", f"random_seed={args.seed}"])
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    record = []
    record_times = []
    original = ObjectImpedanceController.UpdateEstimate

    def recording(self, context, discrete_state):
        record_times.append(context.get_time())
        record.append(([self.get_input_port(i).Eval(context).copy() for i in range(self.num_input_ports())],
                       [context.get_discrete_state(i).get_value().copy() for i in range(context.num_discrete_state_groups())]))
        return original(self, context, discrete_state)

    ObjectImpedanceController.UpdateEstimate = recording
    diverged = None
    try:
        result = run(scenario)
    except DivergenceError as e:  # the ticks recorded until then still replay
        result, diverged = None, str(e)
    finally:
        ObjectImpedanceController.UpdateEstimate = original
    controller = find_subsystem(build_writing_diagram(scenario, plan_scenario(scenario)).controller, "object_impedance")
    context = controller.CreateDefaultContext()
    actuation = controller.GetOutputPort("actuation")
    fixed = [controller.get_input_port(i).FixValue(context, record[0][0][i]) for i in range(controller.num_input_ports())]
    h = scenario.plant_config.time_step
    # How many cone programs each tick solved (the distribution's Clarabel solves: 0, 1 or 2; a program
    # answered in closed form is not one), counted by a wrapper of the solve the controller's
    # DirectConeProgram calls (a call and an increment a solve).
    solves = [0]
    solve = realtime.solve_conic

    def counted(*a, **k):
        solves[0] += 1
        return solve(*a, **k)

    realtime.solve_conic = counted
    n_solves = np.empty(args.ticks, dtype=int)
    rng = np.random.default_rng(0)
    A, b = rng.normal(size=(40, 40)), rng.normal(size=40)
    tick_ms, peer_ms = np.empty(args.ticks), np.empty(args.ticks)
    tick_cpu_ms, peer_cpu_ms = np.empty(args.ticks), np.empty(args.ticks)
    gc.disable()  # (a real-time loop does not collect mid-tick; collected between ticks below)
    try:
        for k in range(args.ticks):
            values, state = record[k % len(record)]
            for port_value, value in zip(fixed, values):
                port_value.GetMutableData().get_mutable_value().SetFromVector(value)
            for i, value in enumerate(state):  # the run's own state at this tick
                context.get_mutable_discrete_state(i).SetFromVector(value)
            context.SetTime(record_times[k % len(record)])
            solves[0] = 0
            c0, t0 = time.thread_time(), time.perf_counter()
            actuation.Eval(context)
            context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
            c1, t1 = time.thread_time(), time.perf_counter()
            n_solves[k] = solves[0]
            for _ in range(12):
                np.linalg.solve(A, b)
            c2, t2 = time.thread_time(), time.perf_counter()
            tick_ms[k], peer_ms[k] = (t1 - t0) * 1e3, (t2 - t1) * 1e3
            tick_cpu_ms[k], peer_cpu_ms[k] = (c1 - c0) * 1e3, (c2 - c1) * 1e3
            if k % 100 == 99:
                gc.collect(0)
    finally:
        gc.enable()
        realtime.solve_conic = solve
    out = {"provenance": provenance(), "scenario": args.scenario, "seed": args.seed, "ticks": args.ticks,
           "recorded_ticks": len(record), "status_period_ms": h * 1e3,
           "controller": stats(tick_ms), "peer_numpy": stats(peer_ms),
           "controller_cpu": stats(tick_cpu_ms), "peer_numpy_cpu": stats(peer_cpu_ms),
           "controller_cpu_by_cone_programs": {str(j): {"ticks": int(np.sum(n_solves == j)),
                                                        **({"median_ms": float(np.median(tick_cpu_ms[n_solves == j])),
                                                            "p999_ms": float(np.quantile(tick_cpu_ms[n_solves == j], 0.999)),
                                                            "max_ms": float(tick_cpu_ms[n_solves == j].max())}
                                                           if np.any(n_solves == j) else {})}
                                               for j in range(3)},
           "run_diverged": diverged}
    if result is not None:
        out.update({k: result.metrics[k] for k in ("realtime_factor_cpu", "cpu_seconds", "sim_seconds")})
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
