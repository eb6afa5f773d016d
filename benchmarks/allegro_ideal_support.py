"""Would a fourth contact where the ring finger reaches keep the pen? (issue 20, item 3); JSON.

    python benchmarks/allegro_ideal_support.py --cost runs/e.npz --trajectory runs/e_allegro.npz \\
        --seeds 44 8284 11 --force 0 0.5 --s 0.09 --phi-deg -136 0

Before a ring-finger controller is built: each run of ``allegro_write_e_real`` (seed S: the hand's
draws and the sensors' noise, the default pushes) gets an ideal support, a simulated force of
``--force`` N on the pen's barrel ``--s`` m up its axis, pressing towards the axis from the side
each ``--phi-deg`` round it (from the upper side at the grasp; -136 deg: below, where the ring's
tip can reach, ``benchmarks/allegro_fourth_contact.py``; 0: on top, where no finger reaches), its direction kept across the pen's present
axis (a finger that follows the barrel), applied from the end of the settle time. The controller
is not told of it (the pen's balance takes it: the push from below high up turns the tip onto the
paper). ``--force 0`` is the shipped run itself. Prints per run: how it ended, contour and slip.
The force is the simulator's (``sim.applied_generalized_force`` on the pen's free body), not a
finger's: an upper bound on what a force-controlled ring could give there.

``--stiffness K`` (N/m, > 0) makes the support a passive contact instead, one the decoding keeps on
the barrel (no finger of this hand can: the decoded pen turns up to 30 deg in the hand): a
one-sided spring from the decoded pen's barrel (the pen rigid in the virtual frame of the decoded
pads, :func:`~cewrite_drake.robots.allegro.reach.decoded_pen_poses`, linear between the plan's
samples) at the same place, pushing ``K (depth + --preload-m)`` along the decoded side's inward
normal where the pen's barrel is that deep past the decoded one, nothing where it is clear.

``--told``: the controller is told the support (its ``known_wrench``, in the pen's balance its cone
program splits over the three pads), computed from its own pen estimate and reference (the
support's depth as the estimate puts it; a constant force in its direction across the estimated
axis), as a force-controlled fourth finger's command would be known; the support then acts from
t = 0 (the controller has no clock to start it at the settle's end). Told a passive support, the
controller's estimate runs away (the estimated tip moves 1.4 mm in the first tick as the pads
close, the told force grows with it, 2 N by 8 ms, 33 N by 0.05 s at 1000 N/m): pen dropped at
0.04-0.05 s at 300 and 1000 N/m (seed 8284).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import resource

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from _provenance import provenance
from allegro_fourth_contact import Hand
from cewrite_drake.robots.allegro import controller as controller_module
from cewrite_drake.robots.allegro.systems import ObjectImpedanceController
from cewrite_drake.api import DivergenceError, find_subsystem, load_scenario, plan_scenario, run
from cewrite_drake.robots.allegro import grasp
from cewrite_drake.robots.allegro.model import DEFAULT_GRASP, PEN_BODY
from cewrite_drake.robots.allegro.reach import decoded_pen_poses


class IdealSupport(LeafSystem):
    """A force ``force_N`` [N] on the pen's barrel ``s`` [m] up its axis, pressing towards the axis
    along ``-u`` with ``u`` (3,) the unit direction fixed in W made perpendicular to the pen's
    present axis; from ``t_on`` [s]. Input ``body_poses`` (the plant's); output
    ``generalized_force`` (the plant's generalized forces, the pen's free body's entries only:
    [torque about its origin, the tip; force], both in W)."""

    def __init__(self, plant, *, s: float, u, force_N: float, radius: float, t_on: float, follow=None):
        super().__init__()
        self._follow = follow  # None, or (t (T,), the decoded barrel point (T, 3) [m], its side's unit normal (T, 3), K, preload)
        body = plant.GetBodyByName(PEN_BODY)
        self._index = int(body.index())
        self._v0 = body.floating_velocities_start_in_v()
        self._n = plant.num_velocities()
        self._s, self._u, self._F, self._r, self._t_on = float(s), np.asarray(u, dtype=float), float(force_N), float(radius), float(t_on)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareVectorOutputPort("generalized_force", self._n, self.Calc)

    def Calc(self, context, output: BasicVector):
        out = np.zeros(self._n)
        if self._follow is not None and context.get_time() >= self._t_on:
            ts, points, normals, k, preload = self._follow
            t = context.get_time()
            point = np.array([np.interp(t, ts, points[:, i]) for i in range(3)])
            n = np.array([np.interp(t, ts, normals[:, i]) for i in range(3)])
            n /= np.linalg.norm(n)
            X = self._poses.Eval(context)[self._index]
            z = X.rotation().matrix()[:, 2]
            axis_point = X.translation() + self._s * z  # the pen's axis this far up
            depth = float((axis_point - point) @ n) + preload  # > 0: pressed into the support
            if depth > 0:
                f = -k * depth * n
                out[self._v0:self._v0 + 3] = grasp.cross(self._s * z + self._r * n, f)
                out[self._v0 + 3:self._v0 + 6] = f
        elif context.get_time() >= self._t_on and self._F > 0:
            X = self._poses.Eval(context)[self._index]
            z = X.rotation().matrix()[:, 2]
            w = self._u - (self._u @ z) * z
            w /= np.linalg.norm(w)
            r = self._s * z + self._r * w  # the point on the barrel from the tip (the body's origin)
            f = -self._F * w
            out[self._v0:self._v0 + 3] = grasp.cross(r, f)
            out[self._v0 + 3:self._v0 + 6] = f
        output.SetFromVector(out)


def one_run(args, seed: int, force: float, phi_deg: float) -> dict:
    scenario = load_scenario("allegro_write_e_real", [f"letter={{artifact: {args.cost}}}",
                                                      f"robot.trajectory={args.trajectory}",
                                                      f"seeds.simulation={seed}", "recording.enabled=false"])
    g = grasp.tripod_geometry()
    phi = np.deg2rad(phi_deg)
    u = np.cos(phi) * g.R_WPn[:, 0] + np.sin(phi) * g.R_WPn[:, 1]

    follow = None
    if args.stiffness > 0 and force > 0:
        plan = plan_scenario(scenario)
        hand = Hand()
        tips = np.array([hand.tips(q) for q in np.asarray(plan.trajectory.q, dtype=float)])
        p, R = decoded_pen_poses(tips, hand.tips(np.asarray(DEFAULT_GRASP, dtype=float)), g.p_WTip, g.R_WPn)
        normals = np.cos(phi) * R[:, :, 0] + np.sin(phi) * R[:, :, 1]
        follow = (np.asarray(plan.t, dtype=float), p + args.s * R[:, :, 2], normals, args.stiffness, args.preload_m)

    def told(tip, R, tip_ref, R_ref, o):
        """The support's wrench about o as the controller can know it: from its pen estimate
        (tip, R) and its reference (tip_ref, R_ref), never the plant's."""
        z = R[:, 2]
        if follow is not None:
            n = R_ref @ np.array([np.cos(phi), np.sin(phi), 0.0])
            depth = float((tip + args.s * z - tip_ref - args.s * R_ref[:, 2]) @ n) + args.preload_m
            f = -args.stiffness * max(depth, 0.0) * n
        else:
            n = u - (u @ z) * z
            n /= np.linalg.norm(n)
            f = -force * n
        return np.concatenate([f, grasp.cross(tip + args.s * z + grasp.PEN_RADIUS * n - o, f)])

    # the scenario's controller is built by the driver's make_controller: the study hands its hook
    # to the constructor there (the package has no scenario key for a support this hand lacks)
    if args.told and force > 0:
        controller_module.ObjectImpedanceController = functools.partial(ObjectImpedanceController, known_wrench=told)
    else:
        controller_module.ObjectImpedanceController = ObjectImpedanceController

    def extend(builder, station, ports):
        support = builder.AddSystem(IdealSupport(find_subsystem(station, "plant"),
                                                 s=args.s, u=u, force_N=force, radius=grasp.PEN_RADIUS,
                                                 t_on=0.0 if args.told else scenario.timing.settle_s, follow=follow))
        builder.Connect(station.GetOutputPort("truth.body_poses"), support.get_input_port(0))
        builder.Connect(support.get_output_port(0), station.GetInputPort("sim.applied_generalized_force"))

    cpu0 = resource.getrusage(resource.RUSAGE_SELF).ru_utime
    row = {"seed": seed, "force_N": force, "phi_deg": phi_deg if force > 0 else None}
    try:
        result = run(scenario, extend=extend, end_time=args.end_s)
        m = result.metrics
        row.update(outcome="held", contour_mm=m.get("contour_rmse_mm"), slip_mm=m.get("pen_slip_mm"))
    except DivergenceError as e:
        row.update(outcome=f"{e.check} {e.t:.2f} s")
    row["cpu_s"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_utime - cpu0, 1)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cost", required=True)
    parser.add_argument("--trajectory", required=True)
    parser.add_argument("--seeds", type=int, nargs="+", default=[44, 8284, 11])
    parser.add_argument("--force", type=float, nargs="+", default=[0.0, 0.5])
    parser.add_argument("--s", type=float, default=0.09, help="m up the pen's axis")
    parser.add_argument("--phi-deg", type=float, nargs="+", default=[-136.0], help="round the axis from the upper side")
    parser.add_argument("--stiffness", type=float, default=0.0,
                        help="> 0: a passive support carried by the decoded pen, this stiff [N/m] (--force: on/off)")
    parser.add_argument("--preload-m", type=float, default=0.0005, help="its press at the decoded pen [m]")
    parser.add_argument("--told", action="store_true",
                        help="the controller is told the support's wrench (from its estimate), in its pen's balance")
    parser.add_argument("--end-s", type=float, default=None, help="stop the runs here [s] (default: the letter's end)")
    args = parser.parse_args()
    rows = []
    for seed in args.seeds:  # the run without a support once, then each side and force
        rows += [one_run(args, seed, 0.0, 0.0)] if 0.0 in args.force else []
        rows += [one_run(args, seed, force, phi) for phi in args.phi_deg for force in args.force if force > 0]
    print(json.dumps({"provenance": provenance(), "load_1min": os.getloadavg()[0], "s_m": args.s,
                      "stiffness_N_per_m": args.stiffness, "preload_m": args.preload_m, "told": args.told, "runs": rows}, indent=1))


if __name__ == "__main__":
    main()
