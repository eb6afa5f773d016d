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
from ...numerics.frames import tangent_normal
from ..base import LetterPlan
from .config import AllegroRobot
from .kinematics import WritingHand, writing_hand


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
    """

    trajectory: JointTrajectory
    t: np.ndarray
    hand: WritingHand
    letter: LetterPlan
    decode_seconds: float | None = None


def plan_allegro(section: AllegroRobot, letter: LetterSource, *, seed: int, settle_s: float, writing_s: float,
                 progress: bool = False) -> AllegroPlan:
    """Load ``section.trajectory`` or decode the letter now (seeded), then time it: the decoded
    path is written in ``writing_s`` seconds starting at ``settle_s`` (its samples keep their
    phase, ``(t_i - t_0) / (t_T - t_0)``)."""
    hand = writing_hand()
    decode_seconds = None
    if section.trajectory:
        trajectory = JointTrajectory.load(section.trajectory)
    else:
        cost = load_cost(letter, seed, progress=progress)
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
    return AllegroPlan(
        trajectory=trajectory, t=t, hand=hand,
        letter=LetterPlan(t=t, reference=np.asarray(trajectory.reference, dtype=float), tangent=tangent @ plane.axes.T,
                          normal=normal @ plane.axes.T, plane=plane, letter_height_m=height, source=str(source)),
        decode_seconds=decode_seconds,
    )
