"""What the tripod grasp can transmit to the pen (issue 20, item 3); prints one JSON object.

    python benchmarks/allegro_grasp_capacity.py

``cases``: at the nominal grasp (:func:`~cewrite_drake.robots.allegro.grasp.tripod_geometry`) with the
controller's split (the balance of the pen's weight and a 0.7 N paper reaction, the equal 1.5 N
squeeze's internal part, a task wrench about the pads' centre, as
``ObjectImpedanceController.command`` makes them), the largest force [N] along each world axis
and the largest moment [N m] about each axis the pads can add with every pad inside the cone
``friction`` and pressing at most ``max_normal`` (and at least ``min_normal``) [N]: the task
share of :meth:`~cewrite_drake.robots.allegro.grasp.ConeProgram.solve` for a task far beyond
it, times the task. A moment the orientation hold asks beyond it scales the whole task down
when force and moment share one scale (``robot.moment_after_force`` false). That share is the
controller's (its ``share_weight`` 1e3 trades the share against the internal force's size), not
the grasp's capacity; ``capacity`` is the share maximised
(:func:`~cewrite_drake.robots.allegro.grasp.grasp_capacity`), across the pen in the pen's frame
(Mpx about its upper side, Mpy about its left; -Mpy lifts the tip).

``paper``: the capacity with the paper's reaction at 0.35 N and 0 (the tip lifted): the tripod's
index pad is pressed by the paper's moment alone. ``postures``: the best of a grid of three-point
postures (heights and angles of thumb and middle round the barrel, the index on top), by the
smaller of the moments across the pen, at the paper's 0.7 N and at 0. ``fourth``: the shipped
tripod with a fourth contact on the barrel's upper side (the pen resting on the hand) at 70, 90
and 110 mm up the axis. ``gain_errors``: the net force [N] on the pen that the motors' gain errors
(uniform +-20 % per joint, 2000 draws, seed 0) leave from commanded pad forces, each finger's
static force ``(J J^T)^-1 J (1 + e) J^T f`` (its 3 x 4 Jacobian J from Drake at the grasp).
"""

from __future__ import annotations

import itertools
import json

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from _provenance import provenance
from cewrite_drake.robots.allegro import grasp
from cewrite_drake.robots.allegro.kinematics import TRIPOD_TIPS
from cewrite_drake.robots.allegro.model import DEFAULT_GRASP, hand_plant

AXES = {"Fx": 0, "Fy": 1, "Fz": 2, "Mx": 3, "My": 4, "Mz": 5}
CASES = [(0.8, 5.0, 0.0), (0.4, 5.0, 0.0), (0.4, 5.0, 0.8), (0.4, 3.0, 0.8)]
FRICTION, MAX_NORMAL = 0.4, 5.0  # the real scenario's design cone, the pads' bound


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


def pen_frame_capacity(g: grasp.TripodGeometry, *, paper_N: float, squeeze_N: float = 1.5,
                       friction: float = FRICTION, max_normal: float = MAX_NORMAL) -> dict:
    """The grasp's capacity (maximised share) for forces along W's axes [N] and moments across the
    pen [N m] about its upper side (Mpx) and its left (Mpy), both signs; None: no balance."""
    R = g.R_WPn
    out = {}
    for name, w in (("Fx", np.r_[1.0, 0, 0, 0, 0, 0]), ("Fy", np.r_[0, 1.0, 0, 0, 0, 0]), ("Fz", np.r_[0, 0, 1.0, 0, 0, 0]),
                    ("Mpx", np.r_[0, 0, 0, R[:, 0]]), ("Mpy", np.r_[0, 0, 0, R[:, 1]])):
        for sign, tag in ((1.0, "+"), (-1.0, "-")):
            c = grasp.grasp_capacity(g, sign * w, friction=friction, max_normal=max_normal, paper_force_N=paper_N,
                                     squeeze_N=squeeze_N)
            out[tag + name] = None if c is None else round(c, 4)
    return out


def weakest_moment(cap: dict) -> float | None:
    values = [cap[k] for k in ("+Mpx", "-Mpx", "+Mpy", "-Mpy")]
    return None if any(v is None for v in values) else min(values)


def postures() -> dict:
    """The best three-point postures of a grid, by the weakest moment across the pen."""
    rows = []
    for s_t, s_i, s_m in itertools.product((0.028, 0.042, 0.056), (0.028, 0.042), (0.028, 0.042, 0.056)):
        for a_t, a_m in itertools.product((90, 100, 120, 135), (90, 100, 120, 135)):
            g = grasp.tripod_geometry(contact_s=(s_t, s_i, s_m), contact_phi=np.deg2rad([a_t, 0.0, -a_m]))
            row = {"s_mm": [1e3 * s_t, 1e3 * s_i, 1e3 * s_m], "phi_deg": [a_t, 0, -a_m]}
            for paper in (0.7, 0.0):
                row[f"weakest_moment_paper_{paper:g}"] = weakest_moment(pen_frame_capacity(g, paper_N=paper))
            rows.append(row)

    def best(key):
        held = [r for r in rows if r[key] is not None]
        return {"of": len(rows), "balanced": len(held), "best": max(held, key=lambda r: r[key]) if held else None}

    return {"by_paper_0.7": best("weakest_moment_paper_0.7"), "by_paper_0": best("weakest_moment_paper_0")}


def gain_errors(draws: int = 2000, error: float = 0.2, seed: int = 0) -> list[dict]:
    plant = hand_plant()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, np.asarray(DEFAULT_GRASP, dtype=float))
    W = plant.world_frame()
    Js = [plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, plant.GetFrameByName(t), np.zeros(3), W, W)
          for t in TRIPOD_TIPS]
    cols = [np.flatnonzero(np.abs(J).sum(axis=0) > 0) for J in Js]
    g = grasp.tripod_geometry()
    rng = np.random.default_rng(seed)
    out = []
    for label, normal in (("equal squeeze 1.5 N", (1.5, 1.5, 1.5)), ("thumb, middle 5 N, index 0.3 N", (5.0, 0.3, 5.0))):
        f = -np.asarray(normal)[:, None] * g.normals
        net = np.zeros((draws, 3))
        for d in range(draws):
            e = rng.uniform(-error, error, plant.num_positions())
            for J, c, fi in zip(Js, cols, f):
                Jc = J[:, c]
                f_a = np.linalg.solve(Jc @ Jc.T, Jc @ ((1.0 + e[c]) * (Jc.T @ fi)))
                net[d] += f_a - fi
        size = np.linalg.norm(net, axis=1)
        out.append({"commanded": label, "median_N": round(float(np.median(size)), 3),
                    "p90_N": round(float(np.percentile(size, 90)), 3),
                    "share_above_paper_and_weight": round(float(np.mean(size > 0.7 + grasp.PEN_MASS * grasp.GRAVITY)), 3)})
    return out


def main() -> None:
    rows = [{"friction": mu, "max_normal_N": hi, "min_normal_N": lo, "capacity": capacities(mu, hi, lo)}
            for mu, hi, lo in CASES]
    g = grasp.tripod_geometry()
    fourth = {f"{s * 1e3:g} mm": {f"paper_{p:g}": pen_frame_capacity(
        grasp.tripod_geometry(contact_s=(*grasp.CONTACT_S, s), contact_phi=(*grasp.CONTACT_PHI, 0.0)), paper_N=p)
        for p in (0.7, 0.0)} for s in (0.07, 0.09, 0.11)}
    print(json.dumps({"provenance": provenance(), "units": "force N, moment N m",
                      "cases": rows, "friction": FRICTION, "max_normal_N": MAX_NORMAL,
                      "capacity": pen_frame_capacity(g, paper_N=0.7),
                      "paper": {f"{p:g} N": pen_frame_capacity(g, paper_N=p) for p in (0.35, 0.0)},
                      "postures": postures(), "fourth": fourth, "gain_errors": gain_errors()}, indent=1))


if __name__ == "__main__":
    main()
