"""Algorithm 2 for the Allegro hand, and the plan of an Allegro writing run.

:func:`decode_allegro` runs the generic decoder (:mod:`cewrite_drake.learning.decode`) through
the hand's batched kappa; :func:`plan_allegro` loads or decodes the joint trajectory of a
scenario before any diagram is built, and places it on the scenario's clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...artifacts import CostModel, JointTrajectory
from ...errors import UserError
from ...learning.budget import DECODE_BYTES_PER_SAMPLE_STEP, check_memory
from ...learning.decode import DecodeSettings, decode
from ...learning.letters import LetterSource, load_cost
from pydrake.multibody.tree import JacobianWrtVariable

from ...numerics.frames import tangent_normal
from ...numerics.lqr import ImpedanceGains, clip_stiffness, impedance_gains, stiffness_outside
from ..base import LetterPlan
from .config import AllegroRobot
from .grasp import (PAD_PRELOAD, PEN_MASS, PEN_RADIUS, friction_ratio, pen_wrench, static_forces,
                    tripod_geometry)
from .kinematics import TRIPOD_TIPS, WritingHand, writing_hand
from .model import hand_plant

#: A decoded path that misses the letter by more than this share of its height (RMS): out of reach.
UNREACHABLE_FRACTION = 0.10
#: The deepest a pad may be pressed into the pen at the grasp [m] (a thicker pen: bad input).
MAX_PRESS_M = 0.0015
#: A loaded trajectory whose reference differs from the scenario's letter's x_ref by more than this
#: share of its height (RMS, sample by sample, scaled and placed alike) was decoded for another
#: letter (heee encoded with seeds 0, 1, 2: 1.5-2.6 %; heee against GShape: 84 %).
LETTER_MISMATCH_FRACTION = 0.10


def decode_allegro(cost: CostModel, settings: DecodeSettings = DecodeSettings(), *, hand: WritingHand | None = None,
                   progress: bool = False) -> JointTrajectory:
    """Algorithm 2 for the Allegro hand: the 12 writing joints, the default grasp and pen."""
    hand = writing_hand() if hand is None else hand
    return decode(
        cost, hand.kappa, q0=hand.q0, active=hand.active, lower=hand.lower, upper=hand.upper,
        plane=hand.plane, joint_names=hand.joint_names,
        settings=settings, progress=progress,
        meta={"robot": "allegro", "p_VP": hand.p_VP.tolist(), "pen_length_m": hand.pen_length,
              "table_height_m": hand.table_height},
    )


def check_within_limits(trajectory: JointTrajectory, hand: WritingHand, *, where: str) -> None:
    """Raise :class:`UserError` if a sample of ``trajectory`` puts a joint outside the hand's
    position limits (an input the hand cannot execute, refused before any simulation)."""
    q = np.asarray(trajectory.q, dtype=float)
    over = np.maximum(hand.lower - q, q - hand.upper)  # (T, n_q) > 0 outside
    if np.max(over) > 1e-9:
        i, j = np.unravel_index(int(np.argmax(over)), over.shape)
        raise UserError(
            f"{where}: joint '{hand.joint_names[j]}' at sample {i} is {q[i, j]:.3f} rad, outside its limits "
            f"[{hand.lower[j]:.3f}, {hand.upper[j]:.3f}] rad"
        )


@dataclass(frozen=True)
class AllegroPlan:
    """A decoded letter on the scenario's clock.

    Attributes:
        trajectory: the decoded joint trajectory (its own times, as decoded or loaded).
        t: (T,) simulated time [s] of each of its samples: writing starts at ``t[0]``.
        hand: the hand it was decoded for.
        letter: the robot-independent view (reference pen path on the paper).
        decode_seconds: wall time of the decoding [s], or None if the trajectory was loaded.
        pen: ``physical`` or ``virtual`` (the section's).
        pen_radius_m: the physical pen's radius [m].
        gains: the object-level impedance's K_t, D_t [N/m, N s/m] in the paper's x, y on the
            same clock (the Riccati of the letter's Q_t with the hand-plus-pen tool model), or None
            for the virtual pen.
        tool_mass_kg: the tool model's mass: the pads' apparent mass at the grasp plus the pen [kg].
        stiffness_clip: what making K_t and D_t positive semi-definite changed
            (:func:`~cewrite_drake.numerics.lqr.stiffness_outside` of the Riccati's gains, no upper
            limit), or None for the virtual pen.
    """

    trajectory: JointTrajectory
    t: np.ndarray
    hand: WritingHand
    letter: LetterPlan
    decode_seconds: float | None = None
    pen: str = "virtual"
    pen_radius_m: float = PEN_RADIUS
    gains: ImpedanceGains | None = None
    tool_mass_kg: float | None = None
    stiffness_clip: dict | None = None

    def stiffness_along(self, t: float, direction) -> float:
        """d^T K_t d [N/m] at time ``t`` (nearest sample) for a unit in-plane ``direction`` (3,) in W."""
        if self.gains is None:
            return float("nan")
        i = int(np.clip(np.searchsorted(self.t, t), 0, len(self.t) - 1))
        d = np.asarray(direction, dtype=float)[:2]
        return float(d @ self.gains.K[i] @ d)


def tool_mass(hand: WritingHand, pen_mass: float = PEN_MASS) -> float:
    """The tool model's mass [kg]: the apparent translational mass of the three pads at the grasp,
    ``sum_i (J_i M^-1 J_i^T)^-1`` (the mean of its in-plane diagonal), plus the pen's."""
    plant = hand_plant()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, hand.q0)
    M = plant.CalcMassMatrix(ctx)
    W = plant.world_frame()
    Lam = np.zeros((3, 3))
    for tip in TRIPOD_TIPS:
        J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, plant.GetFrameByName(tip), np.zeros(3), W, W)
        Lam += np.linalg.inv(J @ np.linalg.solve(M, J.T))
    return float(np.mean(np.diag(Lam)[:2])) + pen_mass


def grasp_torques(hand: WritingHand, *, pen_force_N: float, squeeze_N: float, pen_radius_m: float = PEN_RADIUS):
    """(tau (16,) [N m], pad forces (3, 3) [N]) that hold the pen still at the grasp: the static
    balance of the pen's weight and ``pen_force_N`` at its tip with ``squeeze_N``, plus gravity."""
    plant = hand_plant()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, hand.q0)
    geometry = tripod_geometry(hand.pen_tip0, radius=pen_radius_m)
    origin = geometry.p_WCom
    f = static_forces(geometry.contacts, geometry.normals, origin,
                      pen_wrench(geometry, origin, paper_force_N=pen_force_N), squeeze_N)
    W = plant.world_frame()
    tau = -plant.CalcGravityGeneralizedForces(ctx)
    for tip, fi in zip(TRIPOD_TIPS, f):
        J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, plant.GetFrameByName(tip), np.zeros(3), W, W)
        tau += J.T @ fi
    return tau, f


def check_physical_grasp(hand: WritingHand, section: AllegroRobot) -> None:
    """Raise :class:`UserError` (before any simulation) if the grasp cannot hold ``section``'s pen:
    pads that would not touch a thinner pen or press more than 1.5 mm into a thicker one, or a
    pen force and squeeze whose static balance needs more than the torque limit or leaves a pad's
    friction cone (``friction_design``)."""
    press = PAD_PRELOAD + section.pen_radius_m - PEN_RADIUS
    if press <= 0:
        raise UserError(f"robot.pen_radius_m = {section.pen_radius_m:g} m: the fingertips do not touch the pen "
                        f"(the pads stop {-1e3 * press:.2f} mm short of it; the grasp holds a {1e3 * PEN_RADIUS:g} mm pen)")
    if press > MAX_PRESS_M:
        raise UserError(f"robot.pen_radius_m = {section.pen_radius_m:g} m: the pen is too thick for the grasp "
                        f"(the pads would press {1e3 * press:.2f} mm into it, more than {1e3 * MAX_PRESS_M:g} mm)")
    tau, f = grasp_torques(hand, pen_force_N=section.pen_force_N, squeeze_N=section.squeeze_N,
                           pen_radius_m=section.pen_radius_m)
    j = int(np.argmax(np.abs(tau)))
    if abs(tau[j]) > section.effort_limit:
        raise UserError(f"robot.pen_force_N = {section.pen_force_N:g} N with squeeze_N = {section.squeeze_N:g} N needs "
                        f"{abs(tau[j]):.2f} N m at {hand.joint_names[j]}, above the {section.effort_limit:g} N m limit")
    ratio = friction_ratio(f, tripod_geometry(hand.pen_tip0, radius=section.pen_radius_m).normals)
    if np.any(ratio > section.friction_design):
        raise UserError(f"robot.pen_force_N = {section.pen_force_N:g} N with squeeze_N = {section.squeeze_N:g} N: a pad "
                        f"force leaves its friction cone ({ratio.max():.2f} > friction_design {section.friction_design:g})")


def physical_gains(cost: CostModel, trajectory: JointTrajectory, hand: WritingHand, section: AllegroRobot, *,
                   writing_s: float, t) -> tuple[ImpedanceGains, float, dict]:
    """K_t, D_t of the object-level impedance on the clock ``t``, the tool model's mass [kg] and
    what the clip changed: the Riccati (:func:`~cewrite_drake.numerics.lqr.impedance_gains`) of the
    letter's Q_t scaled to the paper (1/m^2) and turned into its axes, made positive semi-definite
    (:func:`~cewrite_drake.numerics.lqr.clip_stiffness` without an upper limit)."""
    if len(cost.Q) != len(t):
        raise UserError(f"the letter's cost has {len(cost.Q)} samples, its decoded trajectory {len(t)}")
    s = float(trajectory.meta.get("scale_m_per_unit", section.letter_height_m / np.ptp(cost.x_ref[:, 1])))
    A = hand.plane.axes[:2, :]  # letter axes -> the paper's x, y (W)
    Q = np.einsum("ij,tjk,lk->til", A, np.asarray(cost.Q, dtype=float), A) / s**2
    mass = tool_mass(hand)
    raw = impedance_gains(Q, duration=writing_s, mass=mass, R=section.control_cost_R)
    gains = clip_stiffness(raw, np.inf)  # passive at every sample (a point mass: none measured negative)
    return (ImpedanceGains(t=np.asarray(t, dtype=float), K=gains.K, D=gains.D, L=gains.L, S=gains.S), mass,
            stiffness_outside(raw, np.inf))


def letter_name(letter: LetterSource) -> str | None:
    """The source a cost model of ``letter`` carries in its meta (``lasa:<shape>`` for a shape,
    the artifact's own for a file; None if it has none), without encoding it."""
    if letter.artifact:
        source = CostModel.load(letter.artifact).meta.get("source")
        return str(source) if source else None
    return f"lasa:{letter.shape}" if letter.shape else None


def check_decoded_for(trajectory: JointTrajectory, letter_source: str | None, *, where: str, cost: CostModel | None = None,
                      hand: WritingHand | None = None) -> None:
    """Raise :class:`UserError` naming both letters if the loaded ``trajectory`` was decoded for
    another letter than the scenario's: its meta's ``cost_source`` differs from ``letter_source``
    (when both are known), or, given the scenario's ``cost`` and ``hand``, its samples differ in
    number or its reference on the paper differs from the cost's x_ref (scaled and placed as the
    decoder places it) by more than :data:`LETTER_MISMATCH_FRACTION` of the letter's height."""
    decoded_for = trajectory.meta.get("cost_source") or None
    if decoded_for and letter_source and str(decoded_for) != letter_source:
        raise UserError(f"{where} was decoded for the letter {decoded_for}, the scenario's letter is {letter_source}: "
                        "decode the scenario's letter (cewrite decode) or give the trajectory's letter")
    if cost is None or hand is None:
        return
    names = f"the letter {decoded_for or '(unnamed)'} it was decoded for is not the scenario's letter {letter_source or '(unnamed)'}"
    x_ref = np.asarray(cost.x_ref, dtype=float)
    if len(x_ref) != len(trajectory.t):
        raise UserError(f"{where}: {names} (the letter's cost has {len(x_ref)} samples, the trajectory {len(trajectory.t)})")
    xy = (np.asarray(trajectory.reference, dtype=float) - hand.plane.origin) @ hand.plane.axes
    h_ref, h_xy = float(np.ptp(x_ref[:, 1])), float(np.ptp(xy[:, 1]))
    if not (h_ref > 0 and h_xy > 0):
        return  # a letter without height is refused where it is placed
    # The decoder's placement: reference = origin + scale (x_ref - x_ref[0]) axes^T.
    miss = (xy - xy[0]) / h_xy - (x_ref - x_ref[0]) / h_ref
    rms = float(np.sqrt(np.mean(np.sum(miss**2, axis=1))))
    if rms > LETTER_MISMATCH_FRACTION:
        raise UserError(f"{where}: {names} (its reference differs from the letter's x_ref by {100 * rms:.0f} % of "
                        f"the height RMS, more than {100 * LETTER_MISMATCH_FRACTION:g} %)")


def plan_allegro(section: AllegroRobot, letter: LetterSource, *, seed: int, settle_s: float, writing_s: float,
                 progress: bool = False) -> AllegroPlan:
    """Load ``section.trajectory`` or decode the letter now (seeded), then time it: the decoded
    path is written in ``writing_s`` seconds starting at ``settle_s`` (its samples keep their
    phase, ``(t_i - t_0) / (t_T - t_0)``)."""
    hand = writing_hand()
    physical = section.pen == "physical"
    if physical:
        check_physical_grasp(hand, section)
        if not letter.given:
            raise UserError("robot.pen = physical needs the letter's cost (letter: artifact or shape) for its Q_t")
    decode_seconds = None
    trajectory = JointTrajectory.load(section.trajectory) if section.trajectory else None
    if trajectory is not None and letter.given:
        # Decoded for another letter than the scenario's (the physical pen would write it with this
        # letter's Q_t): refused by name before any encoding, by shape once the cost is loaded.
        check_decoded_for(trajectory, letter_name(letter), where=section.trajectory)
    cost = load_cost(letter, seed, progress=progress) if (physical or trajectory is None) else None
    if trajectory is not None:
        if cost is not None:
            check_decoded_for(trajectory, cost.meta.get("source") or None, where=section.trajectory, cost=cost, hand=hand)
    else:
        check_memory("decoding", section.samples, cost.n_steps, DECODE_BYTES_PER_SAMPLE_STEP,
                     remedy="use fewer robot.samples, or decode with 'cewrite decode --max-memory-gb'")
        trajectory = decode_allegro(cost, section.decode_settings(seed=seed), hand=hand, progress=progress)
        decode_seconds = float(trajectory.meta["elapsed_seconds"])
    if list(trajectory.joint_names) != list(hand.joint_names):
        raise UserError("the decoded trajectory's joints do not match the Allegro model")
    check_within_limits(trajectory, hand, where=section.trajectory or "the decoded trajectory")
    phase = (trajectory.t - trajectory.t[0]) / trajectory.duration
    t = settle_s + writing_s * phase
    plane = hand.plane
    xy = (trajectory.reference - plane.origin) @ plane.axes  # (T, 2) on the paper
    tangent, normal = tangent_normal(xy)
    height = float(np.ptp(xy[:, 1]))  # the decoder scales the letter to this height (not read from 'meta')
    if not height > 0:
        raise UserError(f"{section.trajectory or 'the decoded trajectory'}: its reference has no height on the paper")
    source = trajectory.meta.get("cost_source") or "decoded letter"
    # The decoded path as this hand writes it (kappa of the joints, not the file's own numbers).
    miss = (hand.kappa.pen(np.asarray(trajectory.q, dtype=float)) - trajectory.reference) @ plane.axes
    rmse = 1e3 * float(np.sqrt(np.mean(np.sum(miss**2, axis=1))))
    if physical and rmse > 1e3 * UNREACHABLE_FRACTION * height:
        raise UserError(f"the letter is out of the hand's reach: its decoded pen path misses it by {rmse:.2f} mm RMS, "
                        f"more than {100 * UNREACHABLE_FRACTION:g} % of its {1e3 * height:g} mm height")
    gains = mass = clip = None
    if physical:
        gains, mass, clip = physical_gains(cost, trajectory, hand, section, writing_s=writing_s, t=t)
    return AllegroPlan(
        trajectory=trajectory, t=t, hand=hand,
        letter=LetterPlan(t=t, reference=np.asarray(trajectory.reference, dtype=float), tangent=tangent @ plane.axes.T,
                          normal=normal @ plane.axes.T, plane=plane, letter_height_m=height, source=str(source)),
        decode_seconds=decode_seconds, pen=section.pen, pen_radius_m=section.pen_radius_m, gains=gains,
        tool_mass_kg=mass, stiffness_clip=clip,
    )
