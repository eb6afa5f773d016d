"""The writing plan of a scenario: the letter placed on the table, in metres, and its LQR gains.

Numpy on top of the cost-model artifact (no Drake): the diagram only reads a :class:`WritingPlan`.
The arm's apparent mass (the tool model of eq. 10) comes in as a function of the placed letter
(:mod:`.design` computes it with the arm's model).

The letter's demo coordinates (LASA: x right, y up, about mm) are scaled to ``letter_height_m``
and turned so that the letter's "up" points away from the robot (world +x) and its "right" to
the robot's right (world -y): ``p_W = center + s * R_WL (x - c)`` with ``R_WL = [[0, 1], [-1, 0]]``.
Weights transform as ``Q_W = R_WL Q R_WL^T / s^2`` (1/m^2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...artifacts import CostModel
from ...errors import UserError
from ...learning.letters import LetterSource, load_cost
from ...numerics.frames import WritingPlane, local_to_global, principal_axes, tangent_normal
from ...numerics.lqr import ImpedanceGains, clip_stiffness, constant_gains_like, impedance_gains, stiffness_outside
from ..base import LetterPlan
from .config import KukaRobot

#: World pose of the table model frame (its writing surface is 0.10 m above it).
TABLE_XY = (0.6, 0.0)
#: Height of the writing surface in the world [m].
SURFACE_Z = 0.10
#: Half extents of the table top [m] and the margin a letter keeps from its edges.
TABLE_HALF = (0.25, 0.35)
TABLE_MARGIN = 0.02
#: Reach of the pen tip from the shoulder (joint 2 axis, 0.36 m above the base) we allow [m].
SHOULDER_Z = 0.36
MAX_REACH = 0.78
MIN_RADIUS = 0.35

R_WL = np.array([[0.0, 1.0], [-1.0, 0.0]])


@dataclass(frozen=True)
class WritingPlan:
    """A letter on the table with its gains.

    Attributes:
        t: (T,) simulated time [s] of each reference sample (writing from t[0] to t[-1]).
        p_ref: (T, 2) reference pen tip in the world's xy plane [m].
        v_ref: (T, 2) its velocity [m/s]; a_ref: (T, 2) its acceleration [m/s^2].
        tangent, normal: (T, 2) the local frame of p_ref in the world.
        Q: (T, 2, 2) weights in the world frame [1/m^2]; q_local: (T, 2) principal weights, 1/m^2, along
            (tangent, normal) turned by the cost model's phi_local (unturned for local-diagonal).
        gains: the LQR impedance gains (K [N/m], D [N s/m]) on the same time grid.
        tool_mass: (T, 2, 2) the mass matrix of the tool model at each sample [kg] (in W's xy).
        surface_z: writing-surface height [m].
        scale: metres per demo unit of the letter.
        source: a short description of letter and weights.
        letter_height_m: the letter's height on the table [m].
        z_ref, zdot_ref, zddot_ref: (T,) the pen tip's planned height in the world [m, m/s, m/s^2]
            where the pen is up (the controller's height control reads it there only; the
            surface's height on the strokes), or None: a single stroke, never lifted.
        phase: (T,) the planned pen phase: 1 pen down (force regulator), 0 pen up (height
            control), 0.5 the guarded descent (pen up until the wrist sensor feels the paper);
            None: 1 throughout.
        segments: the strokes and transits in time order (:class:`~.text.Segment`; () for a letter).
        stiffness_clip: what the clip into [0, max_stiffness_N_per_m] changed in the LQR's gains
            (:func:`~cewrite_drake.numerics.lqr.stiffness_outside` of the unclipped gains: samples
            with a negative or too large stiffness eigenvalue, with a negative damping one, and the
            unclipped eigenvalue range [N/m]); with constant gains, of the learned gains they replace.
    """

    t: np.ndarray
    p_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray
    Q: np.ndarray
    q_local: np.ndarray
    gains: ImpedanceGains
    surface_z: float
    scale: float
    source: str
    letter_height_m: float
    tool_mass: np.ndarray
    z_ref: np.ndarray | None = None
    zdot_ref: np.ndarray | None = None
    zddot_ref: np.ndarray | None = None
    phase: np.ndarray | None = None
    segments: tuple = ()
    stiffness_clip: dict = field(default_factory=dict)

    @property
    def pen_up_intervals(self) -> tuple:
        """``((t0, t1), ...)`` [s]: each transit's span (see :attr:`LetterPlan.pen_up`)."""
        return tuple((s.t0, s.t1) for s in self.segments if s.kind == "transit")

    def _index(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.t, t), 0, len(self.t) - 1))

    def stiffness_along(self, t: float, direction) -> float:
        """u^T K u [N/m] at time ``t`` (nearest sample) along the unit in-plane ``direction`` (2,) or (3,)."""
        u = np.asarray(direction, dtype=float)[:2]
        u = u / np.linalg.norm(u)
        return float(u @ self.gains.K[self._index(t)] @ u)

    def stiffness_normal(self, t: float) -> float:
        """n^T K n [N/m] at time ``t`` (nearest sample), n the local normal of the reference."""
        return self.stiffness_along(t, self.normal[self._index(t)])

    def stiffness_tangent(self, t: float) -> float:
        """d^T K d [N/m] at time ``t`` (nearest sample), d the local tangent of the reference."""
        return self.stiffness_along(t, self.tangent[self._index(t)])

    @property
    def letter(self) -> LetterPlan:
        """The robot-independent view of this plan (3-D, on the table's surface)."""
        T = len(self.t)
        z = np.full((T, 1), self.surface_z)
        zero = np.zeros((T, 1))
        return LetterPlan(
            t=self.t, reference=np.hstack([self.p_ref, z]), tangent=np.hstack([self.tangent, zero]),
            normal=np.hstack([self.normal, zero]),
            # The paper's axes are the letter's (x right = world -y, y up = world +x), so that
            # in-plane coordinates read the letter upright.
            plane=WritingPlane(np.array([TABLE_XY[0], TABLE_XY[1], self.surface_z]), np.vstack([R_WL, np.zeros(2)])),
            letter_height_m=self.letter_height_m, source=self.source, pen_up=self.pen_up_intervals,
        )


def load_costs(section: KukaRobot, letter: LetterSource, *, seed: int, progress: bool = False):
    """The letter's cost model and the weights' (or None), loaded or encoded (seeded)."""
    cost = load_cost(letter, seed, progress=progress)
    weights = load_cost(section.weights_from, seed, progress=progress) if section.weights_from.given else None
    return cost, weights


def _height(x) -> float:
    h = float(np.ptp(x[:, 1]))
    if h <= 0:
        raise UserError("the letter has zero height")
    return h


def _resample(a, n: int) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    s = np.linspace(0.0, 1.0, len(a))
    s_new = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(s_new, s, a[:, j]) for j in range(a.shape[1])], axis=1)


def letter_to_world(section: KukaRobot, x_ref, x) -> np.ndarray:
    """Points ``x`` (..., 2) in the demo units of a letter whose reference is ``x_ref`` (T, 2), placed
    on the table as :func:`make_plan` places that letter [m]."""
    x_ref = np.asarray(x_ref, dtype=float)
    s = section.letter_height_m / _height(x_ref)
    c = 0.5 * (x_ref.min(axis=0) + x_ref.max(axis=0))
    return np.asarray(section.center_xy, dtype=float) + s * (np.asarray(x, dtype=float) - c) @ R_WL.T


def design_substeps(section: KukaRobot, writing_s: float, T: int) -> int:
    """LQR steps per letter sample so that the LQR step is the controller's period (at least 1)."""
    return max(1, int(round(writing_s / (T - 1) / section.controller_period)))


def make_plan(scenario: KukaRobot, letter: CostModel, weights: CostModel | None = None, *,
              settle_s: float, writing_s: float, mass_of=None) -> WritingPlan:
    """Place ``letter`` on the table as ``scenario`` (the KUKA section) says and compute its gains.

    Writing starts at ``settle_s`` and lasts ``writing_s`` [s] of simulated time. The reference
    starts and ends at rest (zero velocity and acceleration at its first and last sample), as
    the pen does before and after writing.

    ``weights`` (optional): a cost model whose local weights q_local (and angles phi_local)
    are applied along the letter's own frame (Fig. 14), scaled with that model's own letter height.

    ``mass_of(p_ref) -> (T, 2, 2)``: the tool model's mass matrix [kg] at the placed letter's
    samples p_ref (T, 2) [m] (needed with ``tool_model: apparent_mass``; see :mod:`.design`);
    with ``point_mass`` the mass is ``tool_mass_kg``. The LQR runs at the controller's period
    and its stiffness is clipped into [0, ``max_stiffness_N_per_m``], its damping made positive
    semi-definite (:func:`~cewrite_drake.numerics.lqr.clip_stiffness`; recorded in ``stiffness_clip``).
    """
    x = np.asarray(letter.x_ref, dtype=float)
    T = len(x)
    s = scenario.letter_height_m / _height(x)
    center = np.asarray(scenario.center_xy, dtype=float)
    p_ref = letter_to_world(scenario, x, x)
    check_fits(p_ref, where=f"letter of height {scenario.letter_height_m:g} m at {center.tolist()}")

    tan_d, nor_d = tangent_normal(x)
    if weights is None:
        q_local = np.asarray(letter.q_local, dtype=float) / s**2
        phi_local = np.asarray(letter.phi_local, dtype=float)
        source = letter.meta.get("source", "letter")
    else:
        s_w = scenario.letter_height_m / _height(np.asarray(weights.x_ref))
        q_local = _resample(weights.q_local, T) / s_w**2
        phi_local = _resample(np.asarray(weights.phi_local)[:, None], T)[:, 0]
        source = f"{letter.meta.get('source', 'letter')} with the weights of {weights.meta.get('source', 'another letter')}"
    tangent = tan_d @ R_WL.T
    normal = nor_d @ R_WL.T
    Q = local_to_global(q_local, *principal_axes(tangent, normal, phi_local))
    if weights is not None and scenario.weights_frame == "global":
        # The weights' own Q_t as world matrices (their letter placed as this one is), in time.
        Q_w = R_WL @ np.asarray(weights.Q, dtype=float) @ R_WL.T / s_w**2
        Q = _resample(Q_w.reshape(len(Q_w), 4), T).reshape(T, 2, 2)
        Q = 0.5 * (Q + np.swapaxes(Q, 1, 2))
        source += " in the global frame"

    t = settle_s + np.linspace(0.0, writing_s, T)
    v_ref = np.gradient(p_ref, t, axis=0)
    a_ref = np.gradient(v_ref, t, axis=0)
    v_ref[[0, -1]] = 0.0
    a_ref[[0, -1]] = 0.0
    if scenario.tool_model == "apparent_mass":
        if mass_of is None:
            raise ValueError("tool_model apparent_mass needs mass_of (the arm's apparent mass along the letter)")
        mass = np.asarray(mass_of(p_ref), dtype=float)
    else:
        mass = np.broadcast_to(scenario.tool_mass_kg * np.eye(2), (T, 2, 2))
    substeps = design_substeps(scenario, writing_s, T)
    design = dict(mass=mass, R=scenario.control_cost_R, velocity_weight=scenario.velocity_weight, substeps=substeps)
    raw = impedance_gains(Q, duration=writing_s, **design)
    clipped = stiffness_outside(raw, scenario.max_stiffness_N_per_m)
    gains = clip_stiffness(raw, scenario.max_stiffness_N_per_m)
    if scenario.gains == "constant":
        k = scenario.constant_stiffness_N_per_m
        gains = constant_gains_like(gains, stiffness=k if k > 0 else None, **design)
        source += f" (constant gains, {k:g} N/m)" if k > 0 else " (constant gains of the same mean stiffness)"
    gains = ImpedanceGains(t=t, K=gains.K, D=gains.D, L=gains.L, S=gains.S)
    return WritingPlan(
        t=t, p_ref=p_ref, v_ref=v_ref, a_ref=a_ref, tangent=tangent, normal=normal, Q=Q,
        q_local=q_local, gains=gains, surface_z=SURFACE_Z, scale=s, source=str(source),
        letter_height_m=scenario.letter_height_m, tool_mass=np.array(mass), stiffness_clip=clipped,
    )


def check_fits(p_W, where: str = "letter") -> None:
    """Raise :class:`UserError` if points ``p_W`` (N, 2) leave the table or the arm's reach."""
    p_W = np.asarray(p_W, dtype=float)
    lo = np.array(TABLE_XY) - np.array(TABLE_HALF) + TABLE_MARGIN
    hi = np.array(TABLE_XY) + np.array(TABLE_HALF) - TABLE_MARGIN
    if np.any(p_W < lo) or np.any(p_W > hi):
        raise UserError(
            f"{where} does not fit the table: it spans x [{p_W[:, 0].min():.3f}, {p_W[:, 0].max():.3f}] "
            f"y [{p_W[:, 1].min():.3f}, {p_W[:, 1].max():.3f}] m, the writing area is "
            f"x [{lo[0]:.2f}, {hi[0]:.2f}] y [{lo[1]:.2f}, {hi[1]:.2f}] m"
        )
    r = np.hypot(np.linalg.norm(p_W, axis=1), SHOULDER_Z - SURFACE_Z)
    radius = np.linalg.norm(p_W, axis=1)
    if np.any(r > MAX_REACH) or np.any(radius < MIN_RADIUS):
        raise UserError(
            f"{where} is out of the arm's reach: distance from the base {radius.min():.3f}-{radius.max():.3f} m "
            f"(allowed {MIN_RADIUS}-{np.sqrt(MAX_REACH**2 - (SHOULDER_Z - SURFACE_Z) ** 2):.2f} m)"
        )
