"""What the tripod grasp can transmit to the pen (issue 20, item 3); prints one JSON object.

    python benchmarks/allegro_grasp_capacity.py

At the nominal grasp (:func:`~cewrite_drake.robots.allegro.grasp.tripod_geometry`) with the
controller's split (the balance of the pen's weight and a 0.7 N paper reaction, the equal 1.5 N
squeeze's internal part, a task wrench about the pads' centre, as
``ObjectImpedanceController.command`` makes them), the largest force [N] along each world axis
and the largest moment [N m] about each axis the pads can add with every pad inside the cone
``friction`` and pressing at most ``max_normal`` (and at least ``min_normal``) [N]: the task
share of :meth:`~cewrite_drake.robots.allegro.grasp.ConeProgram.solve` for a task far beyond
it, times the task. A moment the orientation hold asks beyond it scales the whole task down
when force and moment share one scale (``robot.moment_after_force`` false).
"""

from __future__ import annotations

import json

import numpy as np

from _provenance import provenance
from cewrite_drake.robots.allegro import grasp

AXES = {"Fx": 0, "Fy": 1, "Fz": 2, "Mx": 3, "My": 4, "Mz": 5}
CASES = [(0.8, 5.0, 0.0), (0.4, 5.0, 0.0), (0.4, 5.0, 0.8), (0.4, 3.0, 0.8)]


def capacities(friction: float, max_normal: float, min_normal: float, *, paper_N: float = 0.7,
               squeeze_N: float = 1.5) -> dict:
    g = grasp.tripod_geometry()
    o = g.pad_centres.mean(axis=0)
    G = grasp.grasp_map(g.contacts, o)
    G_pinv = np.linalg.pinv(G)
    base = -(G_pinv @ grasp.pen_wrench(g, o, paper_force_N=paper_N)).reshape(3, 3)
    f_sq = grasp.squeeze_forces(g.normals, squeeze_N).reshape(-1)
    internal = (f_sq - G_pinv @ (G @ f_sq)).reshape(3, 3)
    basis = grasp.internal_force_basis(g.contacts)
    program = grasp.ConeProgram(3, 3)
    out = {}
    for name, i in AXES.items():
        for sign in (1.0, -1.0):
            big = 20.0 if i < 3 else 1.0
            w = np.zeros(6)
            w[i] = sign * big
            r = program.solve(base + internal, g.normals, basis, friction, max_normal,
                              task=(G_pinv @ w).reshape(3, 3), min_normal=min_normal)
            out[("+" if sign > 0 else "-") + name] = None if r is None else round(r[1] * big, 4)
    return out


def main() -> None:
    rows = [{"friction": mu, "max_normal_N": hi, "min_normal_N": lo, "capacity": capacities(mu, hi, lo)}
            for mu, hi, lo in CASES]
    print(json.dumps({"provenance": provenance(), "units": "force N, moment N m", "cases": rows}, indent=1))


if __name__ == "__main__":
    main()
