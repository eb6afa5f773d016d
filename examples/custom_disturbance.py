"""Add your own LeafSystem to the writing diagram: a joint tremor on the KUKA.

The package builds the writing diagram (plant, controller, reference, pushes, loggers) for you;
``run(scenario, extend=f)`` calls ``f(builder, station, ports)`` just before ``Build``, so that you
can add systems of your own and wire them to the station (the simulated robot: its ``sim.``
inputs are the simulator's own, free for you) or the robot's logged ports. Here ``f`` adds a
``Tremor``: a sinusoidal torque on every joint (physiological tremor is 8-12 Hz), connected to
the station's ``sim.applied_generalized_force`` input (the plant's applied generalized force),
which the package leaves free for this.

The same plan (letter, LQR gains) is run twice, without and with the tremor, and the tracking
errors are compared: the impedance controller rejects the tremor only as far as its stiffness
(the learned Q_t) allows. The scenario's pushes are removed so that the tremor is the only
disturbance.

Run it with::

    python examples/custom_disturbance.py --out runs/custom_disturbance [--amplitude 1 --frequency 8]
    python examples/custom_disturbance.py --short   # seconds: a 0.6 s horizon

It prints the tracking error [mm] of both runs and writes each run's outputs (``metrics.json``,
``trace.npz``, ``trace.png``, ``diagram.dot`` with the ``tremor`` system in it, ...) into
``--out``/undisturbed and ``--out``/tremor.
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
from pathlib import Path

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem

import cewrite_drake.api as cw

#: --short: GShape encoded with 20 CEM iterations and a 0.6 s horizon.
SHORT_OVERRIDES = [
    "letter.encode_iterations=20", "timing.settle_s=0.1", "timing.writing_s=0.5", "timing.hold_s=0",
]


def check_tremor(amplitude_Nm: float, frequency_Hz: float) -> None:
    """Raise :class:`~cewrite_drake.api.UserError` unless 0 <= amplitude [N m] and 0 < frequency [Hz], finite."""
    if not (math.isfinite(amplitude_Nm) and amplitude_Nm >= 0):
        raise cw.UserError(f"the tremor amplitude must be a finite non-negative torque [N m], got {amplitude_Nm}")
    if not (math.isfinite(frequency_Hz) and frequency_Hz > 0):
        raise cw.UserError(f"the tremor frequency must be a finite positive number [Hz], got {frequency_Hz}")


class Tremor(LeafSystem):
    """A sinusoidal generalized-force disturbance, tau(t) = A sin(2 pi f t) [N m] on each of n_v joints.

    The output is a function of the Context's time only (the constructor's constants are all
    that is kept on ``self``), so one Tremor serves any number of Contexts.

    Args:
        n_v: number of generalized velocities the force acts on (the robot's joints).
        amplitude_Nm: A [N m], the same on every joint.
        frequency_Hz: f [Hz].

    Output port ``generalized_force`` (n_v) [N m].
    """

    def __init__(self, n_v: int, amplitude_Nm: float, frequency_Hz: float):
        super().__init__()
        check_tremor(amplitude_Nm, frequency_Hz)
        self._amplitude = float(amplitude_Nm)
        self._omega = 2.0 * math.pi * float(frequency_Hz)  # [rad/s]
        # Only time: without this ticket Drake would recompute the output whenever any input changes.
        self.DeclareVectorOutputPort("generalized_force", int(n_v), self.CalcGeneralizedForce,
                                     prerequisites_of_calc={self.time_ticket()})

    def CalcGeneralizedForce(self, context: Context, output: BasicVector) -> None:
        tau = self._amplitude * math.sin(self._omega * context.get_time())
        output.SetFromVector(np.full(output.size(), tau))


def add_tremor(builder: DiagramBuilder, station, ports, *, amplitude_Nm: float, frequency_Hz: float) -> None:
    """``extend`` hook of :func:`cewrite_drake.api.run`: a :class:`Tremor` on the robot's joints."""
    plant = ports.plant
    n_v = plant.num_velocities(ports.model)
    # The plant's input spans every model's velocities; the table is welded, so they are the robot's.
    if n_v != plant.num_velocities():
        raise cw.UserError(f"the tremor drives the robot's {n_v} joints, the plant has {plant.num_velocities()}")
    tremor = builder.AddNamedSystem("tremor", Tremor(n_v, amplitude_Nm, frequency_Hz))
    builder.Connect(tremor.get_output_port(), station.GetInputPort("sim.applied_generalized_force"))


def compare_tremor(out_dir: Path, *, short: bool = False, amplitude_Nm: float = 1.0,
                   frequency_Hz: float = 8.0) -> dict:
    """Run ``kuka_write_G`` without and with the tremor; returns ``{"undisturbed": metrics,
    "tremor": metrics}`` and writes each run's outputs into ``out_dir/<name>/``."""
    check_tremor(amplitude_Nm, frequency_Hz)  # refused before any encoding or simulation
    overrides = ["perturbations=[]", "recording.enabled=false"] + (SHORT_OVERRIDES if short else [])
    scenario = cw.load_scenario("kuka_write_G", overrides)
    plan = cw.plan_scenario(scenario)  # one plan for both runs: only the tremor differs
    hooks = {
        "undisturbed": None,
        "tremor": functools.partial(add_tremor, amplitude_Nm=amplitude_Nm, frequency_Hz=frequency_Hz),
    }
    metrics = {}
    for name, extend in hooks.items():
        result = cw.run(scenario, plan=plan, extend=extend)
        cw.write_outputs(result, Path(out_dir) / name)
        metrics[name] = result.metrics
    return metrics


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/custom_disturbance"), help="output folder (default %(default)s)")
    parser.add_argument("--short", action="store_true", help="a 0.6 s horizon and a quick encoding (a smoke test)")
    parser.add_argument("--amplitude", type=float, default=1.0, help="tremor torque per joint [N m] (default %(default)s)")
    parser.add_argument("--frequency", type=float, default=8.0, help="tremor frequency [Hz] (default %(default)s)")
    args = parser.parse_args(argv)
    try:
        metrics = compare_tremor(args.out, short=args.short, amplitude_Nm=args.amplitude, frequency_Hz=args.frequency)
    except cw.UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for name, m in metrics.items():
        print(f"{name:<12} tracking_rmse_mm: {m['tracking_rmse_mm']:.3f}  contour_rmse_mm: {m['contour_rmse_mm']:.3f}")
    ratio = metrics["tremor"]["tracking_rmse_mm"] / metrics["undisturbed"]["tracking_rmse_mm"]
    print(f"a {args.amplitude:g} N m, {args.frequency:g} Hz tremor multiplies the tracking error by {ratio:.2f}")
    print(f"wrote {args.out}/undisturbed/ and {args.out}/tremor/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
