"""Where a KUKA run's time goes: the CPU real-time factor of ``kuka_write_G_real`` and each of our
Python LeafSystems' share of the loop, against the plant alone (issue 19, item 7).

The letter is planned once; then the scenario runs ``--repeats`` times unobserved (the CPU
real-time factor, ``realtime_factor_cpu`` of metrics.json: simulated seconds per CPU second of the
loop), and once more with every callback of our LeafSystems wrapped in a timer that counts its
own CPU time (a callback's time minus that of the callbacks it evaluates, e.g. the controller's
tick without the sensors it reads; but with the C++ it triggers: a sensor that is the first to ask
for the plant's contact results pays for the contact solve the plant's step then reuses). What is not in a Python callback is Drake's C++: the plant's step,
the framework (events, cache invalidation, port evaluation) and Drake's C++ systems. The floor:
the same plant (station's MultibodyPlant and scene graph, Drake's gravity compensation in C++ on
its actuation) alone over the same simulated time. The timer's own cost (two ``process_time``
calls per callback, ~1.5 us each here) is the observed run's CPU over the unobserved median.

With ``--peer PATH`` (a checkout of another revision, e.g. ``git worktree add /tmp/main main``)
each repeat also runs the same scenario with that revision's code in a subprocess, right after
this one's (interleaved, so that both see the same load): ``peer_runs`` and the per-pair
``speedup_vs_peer`` (peer CPU / ours).

The diagram's systems are counted (``systems``: leaf systems by kind, ours in Python apart, and
the Python callbacks per plant step).

    python benchmarks/bench_kuka_speed.py --repeats 3 --out reports
    python benchmarks/bench_kuka_speed.py --repeats 3 --peer /tmp/main
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import time
from collections import Counter, defaultdict

import numpy as np

from _provenance import emit_json
from _study import load_now
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder, LeafSystem

import cewrite_drake.robots.kuka.sensing  # noqa: F401 (their LeafSystems are found as subclasses)
import cewrite_drake.robots.kuka.station  # noqa: F401
import cewrite_drake.robots.kuka.systems  # noqa: F401
import cewrite_drake.robots.plant_errors  # noqa: F401
import cewrite_drake.robots.sensors  # noqa: F401
import cewrite_drake.simulation.systems  # noqa: F401
from cewrite_drake.robots.kuka.model import make_controller_plant, start_posture
from cewrite_drake.robots.kuka.station import add_models
from cewrite_drake.simulation.runner import plan_scenario, run
from cewrite_drake.simulation.scenario import load_scenario

#: What a peer revision runs in its own process: the scenario (planned there) and its metrics' times.
PEER_SCRIPT = """
import json, sys
from cewrite_drake.simulation.runner import plan_scenario, run
from cewrite_drake.simulation.scenario import load_scenario
scenario = load_scenario(sys.argv[1], json.loads(sys.argv[2]))
m = run(scenario, plan=plan_scenario(scenario)).metrics
print(json.dumps({k: m[k] for k in ("cpu_seconds", "wall_seconds", "realtime_factor_cpu")}))
"""


def _our_leaf_systems() -> list[type]:
    out, todo = [], list(LeafSystem.__subclasses__())
    while todo:
        cls = todo.pop()
        todo += cls.__subclasses__()
        if cls.__module__.startswith("cewrite_drake."):
            out.append(cls)
    return out


class SelfTimer:
    """Wraps the callbacks (methods named ``Calc*``, ``_Calc*``, ``Update*``, ``Initialize*``) of
    our LeafSystem classes before a diagram is built, and sums each one's own CPU time (this
    process's, so that other processes on a loaded machine do not count)."""

    def __init__(self):
        self.seconds = defaultdict(float)
        self.calls = defaultdict(int)
        self._stack: list[float] = []
        self._saved = []

    def _wrap(self, name, f):
        stack, seconds, calls = self._stack, self.seconds, self.calls

        @functools.wraps(f)
        def timed(*args, **kwargs):
            t0 = time.process_time()
            stack.append(0.0)
            try:
                return f(*args, **kwargs)
            finally:
                dt = time.process_time() - t0
                seconds[name] += dt - stack.pop()
                calls[name] += 1
                if stack:
                    stack[-1] += dt
        return timed

    def __enter__(self):
        for cls in _our_leaf_systems():
            for attr, f in list(vars(cls).items()):
                if callable(f) and attr.lstrip("_").startswith(("Calc", "Update", "Initialize")):
                    self._saved.append((cls, attr, f))
                    setattr(cls, attr, self._wrap(f"{cls.__name__}.{attr.lstrip('_')}", f))
        return self

    def __exit__(self, *exc):
        for cls, attr, f in self._saved:
            setattr(cls, attr, f)


def plant_alone(scenario, end_s: float) -> float:
    """CPU seconds of the scenario's plant (its config, the arm, pen and table) with Drake's
    gravity compensation on its actuation, from the run's start posture, over ``end_s`` [s]."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(scenario.plant_config, builder)
    models = add_models(plant)
    plant.Finalize()
    arm = make_controller_plant()
    q0 = start_posture(arm, np.asarray(scenario.robot.center_xy), 0.0)
    gravity = builder.AddSystem(InverseDynamics(arm, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    builder.Connect(plant.get_state_output_port(models.iiwa), gravity.get_input_port_estimated_state())
    builder.Connect(gravity.get_output_port_generalized_force(), plant.get_actuation_input_port(models.iiwa))
    simulator = Simulator(builder.Build())
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), models.iiwa, q0)
    simulator.Initialize()
    c0 = time.process_time()
    simulator.AdvanceTo(end_s)
    return time.process_time() - c0


def leaf_systems(diagram) -> list:
    """Every leaf system inside ``diagram`` (depth first)."""
    out = []
    for system in diagram.GetSystems():
        out += leaf_systems(system) if hasattr(system, "GetSystems") else [system]
    return out


def count_systems(built, timer: SelfTimer, steps: int) -> dict:
    """The leaf systems of the built diagram by kind (ours, in Python, apart) and the Python
    callbacks per plant step (``steps`` plant steps)."""
    leaves = leaf_systems(built.diagram)
    ours = [s for s in leaves if type(s).__module__.startswith("cewrite_drake.")]
    return {"leaf_systems": len(leaves), "python_leaf_systems": len(ours),
            "by_kind": dict(sorted(Counter(type(s).__name__ for s in leaves).items(), key=lambda kv: -kv[1])),
            "python_callbacks_per_plant_step": sum(timer.calls.values()) / steps}


def run_peer(path: str, scenario_name: str, overrides: list[str]) -> dict:
    """One run of the scenario with the code at ``path`` (its own process, its own plan)."""
    env = {**os.environ, "PYTHONPATH": os.path.abspath(path)}
    out = subprocess.run([sys.executable, "-c", PEER_SCRIPT, scenario_name, json.dumps(overrides)], env=env,
                         cwd=path, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="kuka_write_G_real")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="", help="folder to write kuka_speed.json into")
    ap.add_argument("--peer", default="", help="a checkout of another revision to run interleaved (its folder)")
    args = ap.parse_args()
    overrides = args.set + ["recording.enabled=false"]
    scenario = load_scenario(args.scenario, overrides)
    load0 = load_now()
    plan = plan_scenario(scenario)
    runs, peer_runs = [], []
    for _ in range(args.repeats):
        m = run(scenario, plan=plan).metrics
        runs.append({"cpu_seconds": m["cpu_seconds"], "wall_seconds": m["wall_seconds"],
                     "realtime_factor_cpu": m["realtime_factor_cpu"]})
        if args.peer:
            peer_runs.append(run_peer(args.peer, args.scenario, overrides))
    sim_s = float(m["sim_seconds"])
    built = []
    with SelfTimer() as timer:
        observed = run(scenario, plan=plan, on_built=built.append).metrics
    floor = plant_alone(scenario, sim_s)
    cpu = observed["cpu_seconds"]
    python = sum(timer.seconds.values())
    systems = sorted(timer.seconds, key=timer.seconds.get, reverse=True)
    median_cpu = float(np.median([r["cpu_seconds"] for r in runs]))
    result = {
        "scenario": args.scenario, "overrides": args.set, "sim_seconds": sim_s,
        "load_average_1min": [load0, load_now()], "runs": runs,
        "realtime_factor_cpu_median": float(np.median([r["realtime_factor_cpu"] for r in runs])),
    }
    if peer_runs:
        result["peer"] = os.path.abspath(args.peer)
        result["peer_runs"] = peer_runs
        result["speedup_vs_peer"] = [p["cpu_seconds"] / r["cpu_seconds"] for p, r in zip(peer_runs, runs)]
        result["speedup_vs_peer_median"] = float(np.median(result["speedup_vs_peer"]))
    steps = int(round(sim_s / scenario.plant_config.time_step))
    result.update({
        "systems": count_systems(built[0], timer, steps),
        "observed_run": {
            "cpu_seconds": cpu, "timer_overhead_cpu_s": cpu - median_cpu, "python_callbacks_cpu_s": python,
            "drake_cpp_and_framework_cpu_s": cpu - python,
            "per_callback": [{"callback": k, "cpu_seconds": timer.seconds[k], "share": timer.seconds[k] / cpu,
                              "calls": timer.calls[k], "us_per_call": 1e6 * timer.seconds[k] / timer.calls[k]}
                             for k in systems],
        },
        "plant_alone_cpu_s": floor, "plant_alone_realtime_factor_cpu": sim_s / floor,
    })
    emit_json(result, args.out, "kuka_speed.json")


if __name__ == "__main__":
    main()
