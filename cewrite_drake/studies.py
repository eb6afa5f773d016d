"""Code for studies, benchmarks and tests only: the product (CLI, runner, robots) never imports it.

Oracles and analyses that the reports' studies need beside the runs: Drake's own pen
kinematics one configuration at a time (the decoder's batched kinematics is checked against
it), the design model's push response and a second-order fit of a measured one (Fig. 13's
identified damping ratio), and the largest push a grasp can hold whatever the controller does.
``tests/test_repo.py`` checks that no module of the package imports this one.
"""

from __future__ import annotations

import math

import numpy as np

from .numerics.estimation import identify_second_order, undo_lowpass
from .robots.allegro.grasp import (TripodGeometry, forces_in_cones, grasp_map, null_space, pen_wrench,
                                   tip_push_wrench)
from .robots.allegro.kinematics import TRIPOD_TIPS
from .robots.kuka.plan import WritingPlan


class PlantPenKinematics:
    """The same pen tip from a MultibodyPlant, one configuration at a time (oracle/baseline)."""

    def __init__(self, plant, p_VP, tips=TRIPOD_TIPS, context=None):
        self.plant = plant
        self.context = plant.CreateDefaultContext() if context is None else context
        self.frames = [plant.GetFrameByName(t) for t in tips]
        self.world = plant.world_frame()
        self.p_VP = np.asarray(p_VP, dtype=float).reshape(3)
        self._p_VP = tuple(float(c) for c in self.p_VP)

    def tip_positions(self, q) -> np.ndarray:
        """(3, 3) fingertips (thumb, index, middle) in the world (m) for one configuration (n_q,)."""
        self.plant.SetPositions(self.context, q)
        zero = np.zeros(3)
        return np.array([self.plant.CalcPointsPositions(self.context, f, zero, self.world)[:, 0] for f in self.frames])

    def pen(self, q) -> np.ndarray:
        """(3,) pen tip in the world (m): the virtual frame of Fig. 10 on plain floats.

        Scalar Python arithmetic (not numpy on 3-vectors, which costs more per call than
        Drake's kinematics itself), so the baseline is not slowed down by its own glue.
        """
        (tx, ty, tz), (ix, iy, iz), (mx, my, mz) = self.tip_positions(q).tolist()
        ax, ay, az = ix - tx, iy - ty, iz - tz
        bx, by, bz = mx - tx, my - ty, mz - tz
        nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        la = math.sqrt(ax * ax + ay * ay + az * az)
        ln = math.sqrt(nx * nx + ny * ny + nz * nz)
        xx, xy, xz = ax / la, ay / la, az / la
        zx, zy, zz = nx / ln, ny / ln, nz / ln
        yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
        u, v, w = self._p_VP
        return np.array([
            (tx + ix + mx) / 3.0 + u * xx + v * yx + w * zx,
            (ty + iy + my) / 3.0 + u * xy + v * yy + w * zy,
            (tz + iz + mz) / 3.0 + u * xz + v * yz + w * zz,
        ])

    def pen_batch(self, q) -> np.ndarray:
        """(..., 3) by a Python loop over configurations (..., n_q)."""
        q = np.asarray(q, dtype=float)
        flat = q.reshape(-1, q.shape[-1])
        return np.array([self.pen(x) for x in flat]).reshape(q.shape[:-1] + (3,))


def design_response(plan: WritingPlan, t: float, direction) -> dict:
    """``plan``'s design model's closed loop along ``direction`` at time ``t``: the tool mass
    m = (u^T M^-1 u)^-1 [kg], stiffness k = u^T K u [N/m] and damping c = u^T D u [N s/m]
    seen along u, its natural frequency sqrt(k / m) [rad/s] and damping ratio c / (2 sqrt(k m))."""
    i = plan._index(t)
    u = np.asarray(direction, dtype=float)[:2]
    u = u / np.linalg.norm(u)
    m = 1.0 / float(u @ np.linalg.solve(plan.tool_mass[i], u))
    k = float(u @ plan.gains.K[i] @ u)
    c = float(u @ plan.gains.D[i] @ u)
    return {"mass_kg": m, "stiffness_N_per_m": k, "damping_N_s_per_m": c,
            "omega_rad_per_s": float(np.sqrt(k / m)), "damping_ratio": float(c / (2.0 * np.sqrt(k * m)))}


def push_response_fit(pushed: dict, free: dict, t0: float, *, lowpass_a: float, pen_mass: float,
                      duration: float = 0.2, window: float = 0.5) -> dict:
    """Second-order fits of a push response: the pen tip's displacement along the push (``pushed``
    minus ``free`` traces of the same seed, from ``t0 - 0.02`` to ``t0 + window`` [s]; the push
    acts on [t0, t0 + duration)) against the external in-plane force on the tool, and against
    the push alone (keys with ``_push_only``).

    The external force is what the wrist F/T sensor measures, pushed minus free (the same seed
    gives the same sensor noise and bias: they cancel), with its first-order low-pass of
    coefficient ``lowpass_a`` undone (the ``f_W`` log must hold every tick's reading) and the
    pen's own inertial force ``pen_mass x''`` added (the sensor sits between wrist and pen; the
    pen is part of the tool the design's mass includes): the push plus the change of the paper's
    friction. Fitted to the push alone, friction that turns with the sliding velocity reads as
    damping the loop does not have.

    Args:
        pushed, free: traces with ``time`` (N,), ``pen_tip`` (N, 3) [m], ``push`` (N, 3) [N] and
            ``f_W`` (N, 3) [N] on the same samples.
    Returns:
        :func:`~cewrite_drake.numerics.estimation.identify_second_order`'s keys, the same with
        ``_push_only``, and ``u`` (2,) the push's unit direction.
    """
    t = pushed["time"]
    f = pushed["push"][:, :2]
    u = f[(t >= t0) & (t < t0 + duration)].mean(axis=0)
    u = u / np.linalg.norm(u)
    sel = (t >= t0 - 0.02) & (t <= t0 + window)
    ts = t[sel]
    x = (pushed["pen_tip"][sel, :2] - free["pen_tip"][sel, :2]) @ u
    f_ext = (undo_lowpass(pushed["f_W"][:, :2], lowpass_a) - undo_lowpass(free["f_W"][:, :2], lowpass_a))[sel] @ u
    f_ext = f_ext + pen_mass * np.gradient(np.gradient(x, ts), ts)
    push_only = identify_second_order(ts, x, f[sel] @ u)
    return identify_second_order(ts, x, f_ext) | {f"{k}_push_only": v for k, v in push_only.items()} | {"u": u}


def push_capacity(geometry: TripodGeometry, direction, *, paper_force_N: float, friction: float,
                  max_normal: float, largest: float = 5.0, steps: int = 30) -> float:
    """The largest push [N] along ``direction`` (3,) on the pen's tip that pad forces can balance
    at the grasp (with the pen's weight and the paper's reaction ``paper_force_N``), every pad
    inside the cone ``friction`` and pressing at most ``max_normal`` [N]: bisection on the
    feasibility of :func:`forces_in_cones` over [0, ``largest``]. A push beyond it cannot be held
    by any choice of the pad forces, whatever the controller does."""
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    o = geometry.contacts.mean(axis=0)
    G = grasp_map(geometry.contacts, o)
    G_pinv, basis = np.linalg.pinv(G), null_space(G)
    weight_paper = pen_wrench(geometry, o, paper_force_N=paper_force_N)

    def holds(magnitude):
        w = weight_paper + tip_push_wrench(geometry, o, magnitude * d)
        return forces_in_cones(-(G_pinv @ w).reshape(-1, 3), geometry.normals, basis, friction, max_normal) is not None

    lo, hi = 0.0, float(largest)
    if holds(hi):
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return lo
